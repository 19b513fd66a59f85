// Compositing across pieces: one window of the back-to-front order gathered
// into sprites (xyz position, w shade) from one piece of the positions and
// shade. Dispatched once per (window, piece of positions); each sorted slot
// is filled by the piece holding its marker. The compositor then draws the
// window from sprites in order, and the next window reuses the buffer.
// Twin: none needed (a copy: composite() reads positions[order[j]] directly;
// the frames are compared).
#include "shared/common.wgsl"

struct GatherParams {
    // Slots in this window.
    window_len: u32,
    // The piece of markers bound: first marker and count.
    piece_first: u32,
    piece_len: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> gp: GatherParams;
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> shade: array<f32>;
@group(0) @binding(4) var<storage, read_write> sprites: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (t >= gp.window_len) {
        return;
    }
    // Unsigned: markers before the piece wrap past its length.
    let m = order[t] - gp.piece_first;
    if (m < gp.piece_len) {
        sprites[t] = vec4<f32>(positions[m].xyz, shade[m]);
    }
}
