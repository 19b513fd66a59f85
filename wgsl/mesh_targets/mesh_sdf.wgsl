// A mesh's signed distance at every cell centre: the generalized winding
// number through the tree (far nodes by their dipole) decides inside (> 1/2),
// a branch-and-bound search gives the distance (exact up to mp.band, clamped there). Twin: sim::stages::mesh_targets::mesh_sdf.
#include "shared/sim.wgsl"
#include "shared/mesh_tree.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> mp: MeshParams;
@group(0) @binding(6) var<storage, read_write> sdf: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 64u + lid;
    let g = sim.grid;
    if (i >= g.n_cells || mp.n_tris == 0u) {
        return;
    }
    let q = grid_cell_centre(g, grid_coord(g, i));
    let w = winding(q);
    let d = sqrt(mesh_nearest(q, mp.band * mp.band).d2);
    sdf[i] = select(d, -d, w > 0.5);
}
