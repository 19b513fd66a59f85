// The grid the markers move on, near the colliders: at each cell centre
// within `band` of a collider (or inside it; a mesh: within its lattice), relative to the collider's
// velocity, free slip removes the velocity into the surface, stick all of it;
// colliders in the order listed. One thread per cell.
// Twin: sim::stages::colliders::collider_flow.
#include "shared/collider.wgsl"

// Bindings 0, 1: cp, csdf (shared/collider.wgsl).
@group(0) @binding(2) var<uniform> sim: SimParams;
@group(0) @binding(3) var<storage, read_write> velocity: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let g = sim.grid;
    if (i >= g.n_cells) {
        return;
    }
    let x = grid_cell_centre(g, grid_coord(g, i));
    var u = velocity[i].xyz;
    for (var k = 0u; k < cp.count.x; k++) {
        let d = collider_sdf(k, x);
        if (d.x < cp.tune.x && collider_in_reach(k, x)) {
            u = collider_slip(k, x, d.yzw, u);
        }
    }
    velocity[i] = vec4<f32>(u, velocity[i].w);
}
