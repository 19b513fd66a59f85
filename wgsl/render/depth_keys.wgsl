// Camera depth keys for the back-to-front sort: the integer depth along the
// camera's forward axis, inverted so an ascending radix sort puts the farthest
// first; slots not yet emitted (NaN) get the largest key and sort last. With
// fewer than 32 depth bits the key is the top depth_bits of its 30 varying bits
// (a live key's top two are always set: the depth plus 2^29 lies in
// (2^28, 3 2^28)), so the sort, on depth_bits bits, takes fewer passes.
// Dispatched once per range of markers: keys and order are written at the
// range's piece, order holding each marker's index in the whole array.
// Twin: sim::stages::render::depth_sort::depth_keys.
#include "shared/render.wgsl"

@group(0) @binding(0) var<uniform> rp: RenderParams;
@group(0) @binding(1) var<uniform> range: RangeParams;
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> order: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let li = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let i = range.first + li;
    if (li >= range.len || i >= rp.n_markers) {
        return;
    }
    let p = positions[li].xyz;
    order[li] = i;
    if (!wisp_is_finite3(p)) {
        keys[li] = 0xffffffffu;
        return;
    }
    var k = ~u32(idot(render_q(rp, p), rp.cam_f) + (1 << 29u));
    if (rp.depth_bits < 32u) {
        k = (k & 0x3fffffffu) >> (30u - min(rp.depth_bits, 30u));
    }
    keys[li] = k;
}
