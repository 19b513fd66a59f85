// Test kernel: trilinear sampling and cell lookup of the shared grid code.
// Twin: prims::testing::grid_sample.
#include "shared/grid.wgsl"

struct SampleParams {
    grid: Grid,
    n: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: SampleParams;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> values: array<f32>;
@group(0) @binding(3) var<storage, read_write> samples: array<f32>;
@group(0) @binding(4) var<storage, read_write> cells: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    let g = params.grid;
    let p = points[i].xyz;
    let t = grid_trilinear(g, p);
    var acc = 0.0;
    for (var k = 0u; k < 8u; k++) {
        var c = 0u;
        let w = grid_corner_weight(g, t, k, &c);
        if (w != 0.0) {
            acc += w * values[c];
        }
    }
    samples[i] = acc;
    cells[i] = grid_cell_of(g, p);
}
