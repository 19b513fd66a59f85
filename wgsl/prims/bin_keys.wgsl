// Binning phase 1: each particle's cell key (n_cells when outside the grid or
// not finite, so such particles sort last) and its index as the sort value.
// Twin: prims::binning::bin_keys.
#include "shared/grid.wgsl"

struct BinParams {
    grid: Grid,
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: BinParams;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> keys: array<u32>;
@group(0) @binding(3) var<storage, read_write> values: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    keys[i] = grid_cell_of(params.grid, points[i].xyz);
    values[i] = i;
}
