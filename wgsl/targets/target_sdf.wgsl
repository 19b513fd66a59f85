// Target sampling, step 1: the posed target's signed distance at every cell
// centre (a mesh target's was written by mesh_sdf.wgsl just before), and a sort key per cell: inside cells get a random 31-bit key (so a
// sort puts them first, in random order), outside cells 0xffffffff.
// Twin: sim::stages::targets::target_sdf.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<storage, read_write> sdf: array<f32>;
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> cells: array<u32>;
@group(0) @binding(5) var<storage, read_write> inside: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let g = sim.grid;
    if (i >= g.n_cells) {
        return;
    }
    var d = 0.0;
    if (frame.tgt.kind == TARGET_MESH) {
        d = sdf[i];
    } else {
        d = target_sdf(frame.tgt, grid_cell_centre(g, grid_coord(g, i)));
        sdf[i] = d;
    }
    cells[i] = i;
    if (d < 0.0) {
        keys[i] = wisp_hash(sim.seed, frame.tgt.target_id, 3u, i) >> 1u;
        atomicAdd(&inside[0], 1u);
    } else {
        keys[i] = 0xffffffffu;
    }
}
