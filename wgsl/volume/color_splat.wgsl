// Volume export of marker colours, step 1 (coloured scenes with
// [export] vdb_color): one channel of the markers' colours added to the
// cell holding each marker, in fixed point (atomic<i32>: integer sums do not
// depend on order, so the grid is the twin's bit for bit). Channels 0..2
// add the marker's red, green or blue byte, channel 3 its weight (255): the
// blurred sums divided by the blurred weight are the mean colour near each
// voxel. Every value is shifted right by `shift`, chosen on the host so
// that n * (255 >> shift) <= 2^31 - 1: no cell can overflow, and an add that
// would pass i32::MAX anyway is counted in status[0], not wrapped.
// Twin: volume::color_splat.
#include "shared/grid.wgsl"

struct ColorSplatParams {
    grid: Grid,
    // Markers bound (slots; NaN positions are not emitted and skipped).
    n: u32,
    // 0, 1, 2: red, green, blue; 3: the weight.
    channel: u32,
    shift: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: ColorSplatParams;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> colors: array<u32>;
@group(0) @binding(3) var<storage, read_write> grid: array<atomic<i32>>;
// [0]: adds that overflowed.
@group(0) @binding(4) var<storage, read_write> status: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    let cell = grid_cell_of(params.grid, points[i].xyz);
    if (cell >= params.grid.n_cells) {
        return;
    }
    var v = 255u;
    if (params.channel < 3u) {
        v = (colors[i] >> (8u * params.channel)) & 255u;
    }
    let add = i32(v >> params.shift);
    if (add == 0) {
        return;
    }
    let old = atomicAdd(&grid[cell], add);
    if (old < 0 || old > 0x7fffffff - add) {
        atomicAdd(&status[0], 1u);
    }
}
