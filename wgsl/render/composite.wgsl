// Compositing: the sorted markers drawn back to front as point sprites
// (instanced quads) with "over" blending, each shaded by its smoothed shadow.
// Coverage: pixel centres inside the sprite's square; alpha = opacity (1 - r^2)
// inside the unit disc. Twin: sim::stages::render::composite::composite (a CPU rasteriser with the
// same rules).
#include "shared/render.wgsl"

@group(0) @binding(0) var<uniform> rp: RenderParams;
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> shade: array<f32>;

struct Sprite {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) @interpolate(flat) rgb: vec3<f32>,
}

@vertex
fn vs_main(@builtin(vertex_index) v: u32, @builtin(instance_index) j: u32) -> Sprite {
    var out: Sprite;
    let m = order[j];
    let p = positions[m].xyz;
    let c = rp.view_proj * vec4<f32>(p, 1.0);
    // Two triangles: corners (-1,-1) (1,-1) (-1,1) / (-1,1) (1,-1) (1,1).
    var corners = array<vec2<f32>, 6>(vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(-1.0, 1.0),
                                      vec2(-1.0, 1.0), vec2(1.0, -1.0), vec2(1.0, 1.0));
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
    let s = shade[m];
    let lit = 1.0 - rp.strength * select(0.0, s, wisp_is_finite(s));
    out.rgb = rp.color.rgb * lit;
    return out;
}

@fragment
fn fs_main(in: Sprite) -> @location(0) vec4<f32> {
    let r2 = dot(in.uv, in.uv);
    if (r2 >= 1.0) {
        discard;
    }
    return vec4<f32>(in.rgb, rp.color.a * (1.0 - r2));
}
