// Camera depth keys for the back-to-front sort: the integer depth along the
// camera's forward axis, inverted so an ascending radix sort puts the farthest
// first; markers not yet live get the largest key and sort last. Dispatched
// once per range of markers: keys and order are written at the range's
// piece, order holding each marker's index in the whole array.
// Twin: sim::stages::render::depth_sort::depth_keys.
#include "shared/render.wgsl"

@group(0) @binding(0) var<uniform> frame: FrameParams;
@group(0) @binding(1) var<uniform> rp: RenderParams;
@group(0) @binding(2) var<uniform> range: RangeParams;
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> keys: array<u32>;
@group(0) @binding(5) var<storage, read_write> order: array<u32>;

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
    if (i >= frame.n_emitted || !wisp_is_finite3(p)) {
        keys[li] = 0xffffffffu;
        return;
    }
    keys[li] = ~u32(idot(render_q(rp, p), rp.cam_f) + (1 << 29u));
}
