// SmokeRenderer's draw: the markers, gathered back to front into sprites
// (composite_gather.wgsl: xyz position, w smoothed shadow), drawn into the
// app's own render pass with the app's view and projection. The same sprite
// as composite.wgsl (one triangle around a disc, coverage inside the unit
// disc, alpha = opacity (1 - r^2), colour × (1 - strength × shadow)), but:
// - its size comes from projecting one particle radius across in view space,
//   so any projection the app uses (perspective or orthographic, either
//   handedness) sizes it;
// - it keeps the projection's depth, so the pass's depth test hides it behind
//   the app's geometry (it writes no depth: smoke does not occlude);
// - colours are linear values, as an app's own shaders write them: an sRGB
//   target encodes them (and blends in linear light), so it holds the same
//   picture as a linear target up to the transfer function.
// Coloured scenes draw with vs_color: each sprite's fully lit colour is its
// marker's (sprite_colors[j], gathered beside sprites[j] by
// composite_gather_color.wgsl) instead of dp.color.rgb.
// Twin: sim::stages::render::composite::composite, which draws the same
// sprites for wisp's own camera; tests/renderer.rs holds the two pictures
// to each other.
#include "shared/common.wgsl"
#include "shared/color.wgsl"

struct DrawParams {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // rgb (linear: an sRGB target encodes it) and peak opacity.
    color: vec4<f32>,
    // The target's size in pixels.
    viewport: vec2<f32>,
    particle_size: f32,
    strength: f32,
    // 1: the projection maps depth to [-1, 1] (OpenGL's), remapped to wgpu's [0, 1].
    clip_gl: u32,
}

@group(0) @binding(0) var<uniform> dp: DrawParams;
@group(0) @binding(1) var<storage, read> sprites: array<vec4<f32>>;
// RGBA8 per sprite (vs_color only).
@group(0) @binding(2) var<storage, read> sprite_colors: array<u32>;

struct Sprite {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) @interpolate(flat) rgb: vec3<f32>,
}

@vertex
fn vs_main(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    return sprite(v, j, dp.color.rgb);
}

@vertex
fn vs_color(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    return sprite(v, j, wisp_unpack_rgb(sprite_colors[j]));
}

// Sprite j's corner v, fully lit in `base`.
fn sprite(v: u32, j: u32, base: vec3<f32>) -> Sprite {
    var out: Sprite;
    var corners = array<vec2<f32>, 3>(vec2(0.0, 2.01), vec2(-1.7407, -1.005), vec2(1.7407, -1.005));
    let k = corners[v];
    out.uv = k;
    out.rgb = vec3<f32>(0.0);
    let s = sprites[j];
    let e = dp.view * vec4<f32>(s.xyz, 1.0);
    let c = dp.proj * e;
    let side = dp.proj * (e + vec4<f32>(dp.particle_size, 0.0, 0.0, 0.0));
    // Not emitted, behind the camera, or a non-finite projection: no sprite.
    if (!wisp_is_finite3(s.xyz) || !(c.w > 1e-6) || !(side.w > 1e-6) || !wisp_is_finite3(c.xyz)
        || !wisp_is_finite(c.w) || !wisp_is_finite(side.x)) {
        out.clip = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        return out;
    }
    let r = clamp(abs(side.x / side.w - c.x / c.w) * 0.5 * dp.viewport.x, 0.5, 64.0);
    let off = k * r * 2.0 / dp.viewport * c.w;
    var z = c.z;
    if (dp.clip_gl == 1u) {
        z = 0.5 * (c.z + c.w);
    }
    out.clip = vec4<f32>(c.xy + off, z, c.w);
    out.rgb = base * (1.0 - dp.strength * select(0.0, s.w, wisp_is_finite(s.w)));
    return out;
}

@fragment
fn fs_main(in: Sprite) -> @location(0) vec4<f32> {
    let r2 = dot(in.uv, in.uv);
    if (r2 >= 1.0) {
        discard;
    }
    return vec4<f32>(in.rgb, dp.color.a * (1.0 - r2));
}
