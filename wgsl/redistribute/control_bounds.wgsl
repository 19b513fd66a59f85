// Bounding box of the live control particles, by integer atomics on
// order-preserving keys (minima stored inverted, so a zero-cleared buffer
// starts both). Order-free, hence exact. Twin: sim::stages::redistribute::control_bounds.
#include "shared/sim.wgsl"
#include "shared/float_key.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> bounds: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= min(counters[0], sim.n_controls)) {
        return;
    }
    let p = ctrl_pos[i].xyz;
    if (!wisp_is_finite3(p)) {
        return;
    }
    for (var a = 0u; a < 3u; a++) {
        let k = wisp_float_to_key(p[a]);
        atomicMax(&bounds[a], ~k);
        atomicMax(&bounds[3u + a], k);
    }
}
