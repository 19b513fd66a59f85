// Vortex-layer parameters and fixed-point helpers; twins in src/sim/stages/vortices.rs.
#include "shared/sim.wgsl"

struct VortexParams {
    // PSE neighbour bins (cells at least d_max wide).
    bins: Grid,
    capacity: u32,
    spawn_darts: u32,
    // The vortex velocity grid holds u * 2^vel_bits / cell in i32; products
    // of the fixed-point kernel come in 2^-36 cell units, so shift by 36 - vel_bits.
    vel_bits: u32,
    spinning: u32,
    radius: f32,
    radius_spread: f32,
    magnitude: f32,
    magnitude_spread: f32,
    max_magnitude: f32,
    spawn_density: f32,
    spawn_energy: f32,
    remove_density: f32,
    remove_magnitude: f32,
    pse_strength: f32,
    pse_distance: f32,
    // cell * 2^-vel_bits: world velocity per grid unit.
    inv_vel_scale: f32,
}

// Fixed-point units per cell of vortex positions and radii.
const VQ: f32 = 256.0;
const VQ_I: i32 = 256;
const MAX_SIGMA_Q: u32 = 2047u;

// 32 x 32 -> 64-bit product as (hi, lo), from 16-bit halves (WGSL has no u64).
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, lo);
}

// (a * b) >> sh for 1 <= sh <= 63, saturating at 2^31 - 1.
fn mul_shift(a: u32, b: u32, sh: u32) -> u32 {
    let w = mul_wide(a, b);
    var r: u32;
    var over: bool;
    if (sh >= 32u) {
        r = w.x >> (sh - 32u);
        over = false;
    } else {
        r = (w.y >> sh) | (w.x << (32u - sh));
        over = (w.x >> sh) != 0u;
    }
    if (over || r > 0x7fffffffu) {
        return 0x7fffffffu;
    }
    return r;
}

// Integer vorticity: round(w * 256), each component clamped to the maximum.
fn omega_q(v: VortexParams, w: vec3<f32>) -> vec3<i32> {
    let lim = v.max_magnitude * VQ;
    return vec3<i32>(clamp(round(w * VQ), vec3<f32>(-lim), vec3<f32>(lim)));
}
