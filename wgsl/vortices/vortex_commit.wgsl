// Vortex spawning, step 2: accepted darts become vortices in slots
// count + (exclusive scan of the flags), in dart order, up to capacity.
// Twin: sim::stages::vortices::vortex_commit.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> vp: VortexParams;
@group(0) @binding(1) var<storage, read> flags: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;
@group(0) @binding(3) var<storage, read> dart_pos: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> dart_omega: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> counters: array<u32>;
@group(0) @binding(6) var<storage, read_write> vpos: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> vomega: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> vprev: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= vp.spawn_darts || flags[k] == 0u) {
        return;
    }
    let slot = counters[1] + offsets[k];
    if (slot >= vp.capacity) {
        return;
    }
    vpos[slot] = dart_pos[k];
    vomega[slot] = dart_omega[k];
    vprev[slot] = vec4<f32>(0.0);
}
