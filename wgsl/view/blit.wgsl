// The viewer's blit: wisp's rendered frame (Rgba8Unorm) over the whole window
// surface, one triangle. Texels are loaded, not filtered: at the frame's own
// size every pixel is its texel exactly, so the window shows the bytes of
// `wisp run`'s PNGs; at another size (a resize not yet re-rendered) the
// nearest texel. Host: src/view/blit.rs.

struct Blit {
    // Frame texels per surface pixel.
    scale: vec2<f32>,
    // 1: the surface stores linear values (a float format): decode the frame's
    // sRGB-encoded bytes, so the display's encoding gives them back.
    decode: u32,
    _pad: u32,
}

@group(0) @binding(0) var frame: texture_2d<f32>;
@group(0) @binding(1) var<uniform> blit: Blit;

@vertex
fn vs_main(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
    // (-1,-1) (3,-1) (-1,3): covers the screen.
    let x = f32((v << 1u) & 2u) * 2.0 - 1.0;
    let y = f32(v & 2u) * 2.0 - 1.0;
    return vec4<f32>(x, y, 0.0, 1.0);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

@fragment
fn fs_main(@builtin(position) pos: vec4<f32>) -> @location(0) vec4<f32> {
    let size = vec2<i32>(textureDimensions(frame));
    let t = clamp(vec2<i32>(floor(pos.xy * blit.scale)), vec2<i32>(0), size - vec2<i32>(1));
    var c = textureLoad(frame, t, 0).rgb;
    if (blit.decode == 1u) {
        c = srgb_to_linear(c);
    }
    return vec4<f32>(c, 1.0);
}
