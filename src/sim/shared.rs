//! Twins of the helpers in `wgsl/shared/sim.wgsl` that several stages use
//! (bounded integers, the keyed bijection, fixed-point positions, trilinear
//! velocity sampling), and host helpers the stage hosts share.

use super::params::QUANT_BITS;
use crate::gpu::GpuContext;
use crate::grid::Grid;
use crate::rng::{mix, next};
use glam::{IVec3, Vec3, Vec4};

/// WGSL `wisp_below`: uniform integer in [0, n), n <= 65536.
pub fn below(h: u32, n: u32) -> u32 {
    ((h >> 16) * n) >> 16
}

/// WGSL `wisp_permute`: keyed bijection of [0, n) (Feistel + cycle walking).
pub fn permute(x_in: u32, n: u32, key: u32) -> u32 {
    let mut bits = 2u32;
    while (1u32 << bits) < n {
        bits += 2;
    }
    let half = bits / 2;
    let mask = (1u32 << half) - 1;
    let mut x = x_in;
    loop {
        let mut l = x >> half;
        let mut r = x & mask;
        for round in 0..4 {
            let f = mix(r ^ next(key, round)) & mask;
            let t = l ^ f;
            l = r;
            r = t;
        }
        x = (l << half) | r;
        if x < n {
            return x;
        }
    }
}

/// WGSL `emitted_slot`: the slot of the j-th emitted marker (j < n_emitted),
/// emitter by emitter (each emitter's emitted markers start its slot range).
pub fn emitted_slot(frame: &super::params::FrameParams, j: u32) -> u32 {
    let mut left = j;
    for em in &frame.emit {
        if left < em[3] {
            return em[0] + em[1] - em[3] + left;
        }
        left -= em[3];
    }
    j
}

/// WGSL `quantize`.
pub fn quantize(g: &Grid, scale: f32, p: Vec3) -> IVec3 {
    let u = crate::grid::floor3((p - g.origin) * scale);
    u.clamp(Vec3::ZERO, Vec3::splat((1u32 << QUANT_BITS) as f32)).as_ivec3()
}

/// WGSL `dist2_q`.
pub fn dist2_q(a: IVec3, b: IVec3) -> u32 {
    let d = (a - b).abs().as_uvec3();
    d.x * d.x + d.y * d.y + d.z * d.z
}

pub(crate) fn v3(v: Vec4) -> Vec3 {
    v.truncate()
}

/// Trilinear sample of a vec4 grid's xyz (the loop over `grid_corner_weight` in
/// `advect.wgsl` and `vortex_spin.wgsl`); zero
/// outside the grid and for non-finite points.
pub fn sample_vec(g: &Grid, values: &[Vec4], p: Vec3) -> Vec3 {
    let u = (p - g.origin) * g.inv_cell() - Vec3::splat(0.5);
    if !(p.is_finite() && u.cmpgt(Vec3::splat(-1.0)).all() && u.cmplt(g.dims.as_vec3()).all()) {
        return Vec3::ZERO;
    }
    let fl = crate::grid::floor3(u);
    let base = fl.as_ivec3();
    let f = u - fl;
    let mut acc = Vec3::ZERO;
    if base.cmpge(IVec3::ZERO).all() && (base + IVec3::ONE).as_uvec3().cmplt(g.dims).all() {
        // All eight corners inside (nearly every sample): the loop below
        // without its bounds tests, corners in the same order, the same
        // products, the same sum.
        let (sy, sz) = (g.dims.x as usize, (g.dims.x * g.dims.y) as usize);
        let i0 = g.index(base.as_uvec3());
        let (lo, hi) = (Vec3::ONE - f, f);
        for k in 0..8usize {
            let wx = if k & 1 == 1 { hi.x } else { lo.x };
            let wy = if k & 2 == 2 { hi.y } else { lo.y };
            let wz = if k & 4 == 4 { hi.z } else { lo.z };
            let w = wx * wy * wz;
            if w != 0.0 {
                acc += w * v3(values[i0 + (k & 1) + ((k >> 1) & 1) * sy + (k >> 2) * sz]);
            }
        }
        return acc;
    }
    for k in 0..8u32 {
        let o = IVec3::new((k & 1) as i32, ((k >> 1) & 1) as i32, ((k >> 2) & 1) as i32);
        let c = base + o;
        if c.cmplt(IVec3::ZERO).any() || c.as_uvec3().cmpge(g.dims).any() {
            continue;
        }
        let w = Vec3::select(o.cmpeq(IVec3::ONE), f, Vec3::ONE - f);
        let w = w.x * w.y * w.z;
        if w != 0.0 {
            acc += w * v3(values[g.index(c.as_uvec3())]);
        }
    }
    acc
}

/// Fill a buffer with quiet NaNs (not-yet-live particles, which every kernel skips).
pub fn fill_nan(ctx: &GpuContext, buf: &wgpu::Buffer) {
    let words = (buf.size() / 4) as usize;
    const CHUNK: usize = 1 << 20;
    let chunk = vec![f32::NAN.to_bits(); CHUNK.min(words)];
    let mut at = 0;
    while at < words {
        let k = CHUNK.min(words - at);
        ctx.queue
            .write_buffer(buf, (at * 4) as u64, bytemuck::cast_slice(&chunk[..k]));
        at += k;
    }
}
