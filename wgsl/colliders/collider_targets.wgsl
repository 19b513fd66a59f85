// Target particles inside a collider at the frame they are sampled are not
// kept: each takes the place (local and world position) of the first of up to
// 32 hash-chosen target particles that is outside every collider (one that is
// outside is never written, so threads never race). One thread per target
// particle. Twin: sim::stages::colliders::collider_targets.
#include "shared/collider.wgsl"

// Bindings 0, 1: cp, csdf (shared/collider.wgsl).
@group(0) @binding(2) var<uniform> sim: SimParams;
@group(0) @binding(3) var<uniform> frame: FrameParams;
@group(0) @binding(4) var<storage, read_write> target_local: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> target_world: array<vec4<f32>>;

const COLLIDER_TARGET_TRIES: u32 = 32u;
// rng stage of the picks (src/rng.rs `stage::COLLIDER_TARGETS`).
const STAGE_COLLIDER_TARGETS: u32 = 56u;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let n = sim.n_controls;
    if (i >= n) {
        return;
    }
    var which = 0u;
    if (union_sdf(target_world[i].xyz, &which).x >= 0.0) {
        return;
    }
    for (var t = 0u; t < COLLIDER_TARGET_TRIES; t++) {
        let j = wisp_hash(sim.seed, frame.frame, STAGE_COLLIDER_TARGETS, i * COLLIDER_TARGET_TRIES + t) % n;
        let w = target_world[j];
        if (union_sdf(w.xyz, &which).x >= 0.0) {
            target_local[i] = target_local[j];
            target_world[i] = w;
            return;
        }
    }
}
