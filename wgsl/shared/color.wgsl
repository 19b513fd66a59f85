// Marker colours: RGBA8 in a u32, red in the low byte (what pack4x8unorm
// packs). Decoded as k * INV_255, a product (correctly rounded in WGSL, as in
// Rust), not k / 255.0 (a quotient WGSL allows 2.5 ulp): the twin
// sim::stages::color::unpack computes the same bits.
const INV_255: f32 = 0.003921568859368563;

fn wisp_unpack_rgb(c: u32) -> vec3<f32> {
    return vec3<f32>(f32(c & 255u), f32((c >> 8u) & 255u), f32((c >> 16u) & 255u)) * INV_255;
}
