// One axis of the separable tent filter: weights (r + 1 - |k|) / (r + 1)^2 for
// |k| <= r, zero outside the grid (no renormalisation at the boundary).
// Three dispatches (x, then y, then z) make the 3-D blur. Twin: prims::blur::tent_blur.
#include "shared/common.wgsl"

struct BlurParams {
    dims: vec3<u32>,
    axis: u32,
    radius: u32,
    n_cells: u32,
    // 1 / (radius + 1)^2, from the host.
    norm: f32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> params: BlurParams;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n_cells) {
        return;
    }
    let d = params.dims;
    let c = vec3<u32>(i % d.x, (i / d.x) % d.y, i / (d.x * d.y));
    var pos: i32;
    var len: i32;
    var stride: i32;
    if (params.axis == 0u) {
        pos = i32(c.x); len = i32(d.x); stride = 1;
    } else if (params.axis == 1u) {
        pos = i32(c.y); len = i32(d.y); stride = i32(d.x);
    } else {
        pos = i32(c.z); len = i32(d.z); stride = i32(d.x * d.y);
    }
    let r = i32(params.radius);
    var acc = 0.0;
    for (var k = -r; k <= r; k++) {
        let j = pos + k;
        if (j >= 0 && j < len) {
            acc += f32(r + 1 - abs(k)) * src[u32(i32(i) + k * stride)];
        }
    }
    dst[i] = acc * params.norm;
}
