// Compositing: the sorted markers drawn back to front as point sprites
// (one instanced triangle each, drawn around the sprite's disc) with "over"
// blending, each shaded by its smoothed shadow. Coverage: pixel centres
// inside the unit disc (the twin walks the disc's square and keeps the
// same pixels); alpha = opacity (1 - r^2). One triangle rather than a quad's
// two: a software rasteriser's cost is per triangle at these sizes (lavapipe
// 860 -> 660 ms at 10^6 sprites). Twin: sim::stages::render::composite::composite (a CPU
// rasteriser with the same rules).
//
// Two ways to fetch a sprite, one vertex computation:
// - vs_direct: positions[order[j]] when every marker buffer is one binding;
// - vs_sprites: sprites[j], a window of the sorted order gathered piece by
//   piece (composite_gather.wgsl) when positions span several bindings (a
//   vertex shader cannot index across bindings without binding arrays, which
//   are not portable). The same floats reach sprite(), so both draw the same.
// Coloured scenes draw with vs_direct_color / vs_sprites_color: each sprite's
// base colour is its marker's (colors[m], RGBA8) instead of rp.color.rgb, lit
// the same way (colour x light). Their pipelines exist only in such scenes;
// the uncoloured entry points read neither colour binding.
#include "shared/render.wgsl"
#include "shared/color.wgsl"

@group(0) @binding(0) var<uniform> rp: RenderParams;
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> shade: array<f32>;
// xyz position, w shade, in sorted order (one window).
@group(0) @binding(4) var<storage, read> sprites: array<vec4<f32>>;
// RGBA8 per marker (vs_direct_color).
@group(0) @binding(5) var<storage, read> colors: array<u32>;
// The window's colours in sorted order (vs_sprites_color; composite_gather_color.wgsl).
@group(0) @binding(6) var<storage, read> sprite_colors: array<u32>;

struct Sprite {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) @interpolate(flat) rgb: vec3<f32>,
}

fn sprite(p: vec3<f32>, s: f32, v: u32) -> Sprite {
    return sprite_rgb(p, s, rp.color.rgb, v);
}

// A sprite whose fully lit colour is `base`.
fn sprite_rgb(p: vec3<f32>, s: f32, base: vec3<f32>, v: u32) -> Sprite {
    var out: Sprite;
    let c = rp.view_proj * vec4<f32>(p, 1.0);
    // An equilateral triangle around the unit disc, its inradius just over
    // 1.004 (1.7407 / sqrt(3)), so that no centre inside the disc falls
    // outside it by rounding (pixels outside the disc are discarded below).
    var corners = array<vec2<f32>, 3>(vec2(0.0, 2.01), vec2(-1.7407, -1.005), vec2(1.7407, -1.005));
    let k = corners[v];
    // Not emitted, behind the camera, or a non-finite projection (a camera
    // far away in f32): no sprite.
    if (!wisp_is_finite3(p) || !(c.w > 1e-4) || !wisp_is_finite3(c.xyz) || !wisp_is_finite(c.w)) {
        out.clip = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        out.uv = k;
        out.rgb = vec3<f32>(0.0);
        return out;
    }
    let r = clamp(rp.particle_size * rp.px_scale / c.w, 0.5, 64.0);
    let off = vec2<f32>(k.x * r * 2.0 / f32(rp.width), k.y * r * 2.0 / f32(rp.height)) * c.w;
    out.clip = vec4<f32>(c.xy + off, 0.5 * c.w, c.w);
    out.uv = k;
    let lit = 1.0 - rp.strength * select(0.0, s, wisp_is_finite(s));
    out.rgb = base * lit;
    return out;
}

@vertex
fn vs_direct(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    let m = order[j];
    return sprite(positions[m].xyz, shade[m], v);
}

@vertex
fn vs_sprites(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    let s = sprites[j];
    return sprite(s.xyz, s.w, v);
}

@vertex
fn vs_direct_color(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    let m = order[j];
    return sprite_rgb(positions[m].xyz, shade[m], wisp_unpack_rgb(colors[m]), v);
}

@vertex
fn vs_sprites_color(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    let s = sprites[j];
    return sprite_rgb(s.xyz, s.w, wisp_unpack_rgb(sprite_colors[j]), v);
}

@fragment
fn fs_main(in: Sprite) -> @location(0) vec4<f32> {
    let r2 = dot(in.uv, in.uv);
    if (r2 >= 1.0) {
        discard;
    }
    return vec4<f32>(in.rgb, rp.color.a * (1.0 - r2));
}
