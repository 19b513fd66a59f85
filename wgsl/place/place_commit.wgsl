// Dart throwing, step 2 of a batch: accepted darts become control particles in
// slots count + (exclusive scan of the accept flags), in coarse-cell order, up
// to N; each adds its integer tent footprint to the potential. Integer atomic
// sums do not depend on order. Twin: sim::stages::place::place_commit.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> bp: BatchParams;
@group(0) @binding(2) var<storage, read> flags: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read> darts: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> counters: array<u32>;
@group(0) @binding(6) var<storage, read_write> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> ctrl_vel: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> potential: array<atomic<i32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= bp.count || flags[k] == 0u) {
        return;
    }
    let slot = counters[0] + offsets[k];
    if (slot >= sim.n_controls) {
        return;
    }
    let d = darts[k];
    ctrl_pos[slot] = vec4<f32>(d.xyz, 0.0);
    ctrl_vel[slot] = vec4<f32>(0.0);
    let g = sim.grid;
    let c = vec3<i32>(grid_coord(g, bitcast<u32>(d.w)));
    let r = i32(sim.control_radius_cells);
    let r1 = u32(r + 1);
    let norm = r1 * r1 * r1 * r1 * r1 * r1;
    let scale = u32(sim.potential_scale);
    for (var dz = -r; dz <= r; dz++) {
        for (var dy = -r; dy <= r; dy++) {
            for (var dx = -r; dx <= r; dx++) {
                let q = c + vec3<i32>(dx, dy, dz);
                if (!grid_in(g, q)) {
                    continue;
                }
                let w = (r1 - u32(abs(dx))) * (r1 - u32(abs(dy))) * (r1 - u32(abs(dz)));
                atomicAdd(&potential[grid_index(g, vec3<u32>(q))], i32(w * scale / norm));
            }
        }
    }
}
