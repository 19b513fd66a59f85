// Control velocity on the grid by Shepard interpolation, as a gather: each
// cell centre reads the control particles binned in the 3x3x3 bins around it
// (bins are at least r_v wide), copied into bin order by bin_gather.wgsl.
// w = (r_v^2 - d^2)^3 inside r_v; zero velocity where no particle reaches.
// Twin: sim::stages::control_velocity::shepard.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> sorted_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> sorted_vel: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> velocity: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let g = sim.grid;
    if (i >= g.n_cells) {
        return;
    }
    let x = grid_cell_centre(g, grid_coord(g, i));
    let b = sim.bins;
    let bc = vec3<i32>(clamp(floor((x - b.origin) * b.inv_cell), vec3<f32>(0.0), vec3<f32>(b.dims - vec3<u32>(1u))));
    let r2 = sim.velocity_radius * sim.velocity_radius;
    var sum_w = 0.0;
    var sum_v = vec3<f32>(0.0);
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let q = bc + vec3<i32>(dx, dy, dz);
                if (!grid_in(b, q)) {
                    continue;
                }
                let bi = grid_index(b, vec3<u32>(q));
                for (var s = ranges[2u * bi]; s < ranges[2u * bi + 1u]; s++) {
                    let e = x - sorted_pos[s].xyz;
                    let d2 = dot(e, e);
                    if (d2 < r2) {
                        let a = r2 - d2;
                        let w = a * a * a;
                        sum_w += w;
                        sum_v += w * sorted_vel[s].xyz;
                    }
                }
            }
        }
    }
    var u = vec3<f32>(0.0);
    if (sum_w > 0.0) {
        u = sum_v / sum_w;
    }
    velocity[i] = vec4<f32>(u, 0.0);
}
