// Compositing across pieces, coloured scenes: the colours of one window of
// the back-to-front order gathered from one piece of the marker colours,
// beside composite_gather.wgsl's sprites (same window, same pieces), so that
// vs_sprites_color reads sprite_colors[j] for sprites[j].
// Twin: sim::stages::render::composite::composite_gather_color.
#include "shared/common.wgsl"

struct GatherParams {
    window_len: u32,
    piece_first: u32,
    piece_len: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> gp: GatherParams;
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> colors: array<u32>;
@group(0) @binding(3) var<storage, read_write> sprite_colors: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (t >= gp.window_len) {
        return;
    }
    let m = order[t] - gp.piece_first;
    if (m < gp.piece_len) {
        sprite_colors[t] = colors[m];
    }
}
