// One axis of the separable tent filter: weights (r + 1 - |k|) / (r + 1)^2 for
// |k| <= r, zero outside the grid (no renormalisation at the boundary).
// Three dispatches (x, then y, then z) make the 3-D blur. Twin: prims::blur::tent_blur.
// The source is bits: f32, or (fixed_scale != 0, the x pass over a splat's
// grid) i32 fixed point read as f32(v) * fixed_scale.
//
// Each invocation takes a run of RUN consecutive cells along the axis and
// loads each source cell of their windows once (RUN + 2r loads, not
// RUN (2r + 1)): on drivers whose invocations are CPU lanes every load is a
// loop over the lanes, so loads are the cost. Each output still adds its
// terms in the twin's order, k = -r..r; a term outside an output's window
// adds a selected +0, which leaves a sum that starts at +0 unchanged.
#include "shared/common.wgsl"

// Cells per invocation; prims::blur::BLUR_RUN on the host.
const RUN: i32 = 8;

struct BlurParams {
    dims: vec3<u32>,
    axis: u32,
    radius: u32,
    n_cells: u32,
    // 1 / (radius + 1)^2, from the host.
    norm: f32,
    fixed_scale: f32,
}

@group(0) @binding(0) var<uniform> params: BlurParams;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let d = params.dims;
    let a = params.axis;
    let len = i32(d[a]);
    // The runs' grid: the cell grid with the axis cut into runs of RUN.
    var td = d;
    td[a] = u32((len + RUN - 1) / RUN);
    if (t >= td.x * td.y * td.z) {
        return;
    }
    var c = vec3<u32>(t % td.x, (t / td.x) % td.y, t / (td.x * td.y));
    let pos = i32(c[a]) * RUN;
    c[a] = u32(pos);
    let base = i32(c.x + d.x * (c.y + d.y * c.z));
    let stride = select(select(i32(d.x * d.y), i32(d.x), a == 1u), 1, a == 0u);
    let r = i32(params.radius);
    var lo = vec4<f32>(0.0);
    var hi = vec4<f32>(0.0);
    for (var m = -r; m < RUN + r; m++) {
        let j = pos + m;
        if (j < 0 || j >= len) {
            continue;
        }
        let bits = src[u32(base + m * stride)];
        let s = select(bitcast<f32>(bits), f32(bitcast<i32>(bits)) * params.fixed_scale, params.fixed_scale != 0.0);
        // Output o takes this cell at k = m - o.
        let klo = abs(vec4<i32>(m) - vec4<i32>(0, 1, 2, 3));
        let khi = abs(vec4<i32>(m) - vec4<i32>(4, 5, 6, 7));
        let wlo = vec4<f32>(vec4<i32>(r + 1) - klo);
        let whi = vec4<f32>(vec4<i32>(r + 1) - khi);
        lo += select(vec4<f32>(0.0), wlo * s, klo <= vec4<i32>(r));
        hi += select(vec4<f32>(0.0), whi * s, khi <= vec4<i32>(r));
    }
    for (var o = 0; o < RUN; o++) {
        if (pos + o < len) {
            let acc = select(hi[o & 3], lo[o & 3], o < 4);
            dst[u32(base + o * stride)] = acc * params.norm;
        }
    }
}
