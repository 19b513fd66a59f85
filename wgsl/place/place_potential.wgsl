// Dart throwing, step 0: the blurred control density as a fixed-point
// potential, so dart footprints can be added by integer atomics (order-free).
// Twin: sim::stages::place::place_potential.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read_write> potential: array<i32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= sim.grid.n_cells) {
        return;
    }
    potential[i] = i32(clamp(floor(density[i] * sim.potential_scale + 0.5), 0.0, 1073741824.0));
}
