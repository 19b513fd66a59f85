// Target sampling, step 2: exactly N samples. Sample j jitters the j-th inside
// cell of the random order (stratified: one per cell); when there are fewer
// inside cells than N, the rest jitter random inside cells. Stored in the
// target's local frame, so a rigid motion moves them. Twin: sim::stages::targets::target_pick.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<storage, read> cells: array<u32>;
@group(0) @binding(3) var<storage, read> inside: array<u32>;
@group(0) @binding(4) var<storage, read_write> local_pos: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let j = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (j >= sim.n_controls) {
        return;
    }
    let n0 = inside[0];
    let t = frame.tgt;
    if (n0 == 0u) {
        local_pos[j] = vec4<f32>(0.0);
        return;
    }
    let h = wisp_hash(sim.seed, t.target_id, 4u, j);
    var s = j;
    if (j >= n0) {
        // n0 may exceed 65536: draw the index from two 16-bit halves.
        s = (wisp_below(wisp_next(h, 0u), 65536u) * 65536u + wisp_below(wisp_next(h, 1u), 65536u)) % n0;
    }
    let g = sim.grid;
    let u = vec3<f32>(wisp_u01(wisp_next(h, 2u)), wisp_u01(wisp_next(h, 3u)), wisp_u01(wisp_next(h, 4u)));
    let p = g.origin + (vec3<f32>(grid_coord(g, cells[s])) + u) * g.cell;
    local_pos[j] = vec4<f32>(target_to_local(t, p), 0.0);
}
