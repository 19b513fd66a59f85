//! Separable tent blur of an f32 grid: x, then y, then z. Kernel: `wgsl/prims/tent_blur.wgsl`.
//!
//! Radius r (1 to 16 cells): weights (r + 1 − |k|)/(r + 1)² for |k| ≤ r, which
//! sum to one; cells outside the grid count as zero.
//!
//! The x pass can read a splat's fixed-point grid instead
//! ([`BlurPlan::from_fixed`], [`tent_blur_3d_fixed`]): each i32 becomes
//! `f32(v) · scale` as it is read, the conversion a separate pass would
//! make, so the blur is the same to the bit without that pass and its grid.

use super::{groups, Primitives, WORKGROUP as WG};
use crate::error::{Result, WispError};
use crate::gpu::{dispatch, whole};
use glam::UVec3;

/// Threads per workgroup of `tent_blur.wgsl`.
pub const WORKGROUP: u32 = WG;
/// Largest blur radius, in cells.
pub const MAX_RADIUS: u32 = 16;
/// Cells along the axis each kernel invocation blurs (`RUN` in the kernel).
pub const BLUR_RUN: u32 = 8;

/// Invocations one axis pass dispatches: every line along `axis` cut into
/// runs of [`BLUR_RUN`] cells.
pub fn blur_threads(dims: UVec3, axis: usize) -> usize {
    let mut d = dims;
    d[axis] = d[axis].div_ceil(BLUR_RUN);
    (d.x * d.y * d.z) as usize
}

/// Mirrors WGSL `struct BlurParams` (wgsl/prims/tent_blur.wgsl).
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct BlurParams {
    /// Cells along x, y and z.
    pub dims: UVec3,
    /// The axis this pass blurs along: 0 x, 1 y, 2 z.
    pub axis: u32,
    /// Radius r in cells, 1 to [`MAX_RADIUS`].
    pub radius: u32,
    /// Cells in all.
    pub n_cells: u32,
    /// 1 / (r + 1)², the weights' normalisation.
    pub norm: f32,
    /// 0 for an f32 source. Otherwise the source holds i32 fixed-point values,
    /// each read as `v as f32 * fixed_scale`.
    pub fixed_scale: f32,
}

impl BlurParams {
    /// The pass along `axis` of an f32 grid of `dims` at `radius`; a radius
    /// outside 1 to [`MAX_RADIUS`] is an error.
    pub fn new(dims: UVec3, axis: u32, radius: u32) -> Result<Self> {
        check_radius(radius)?;
        let r1 = (radius + 1) as f32;
        Ok(BlurParams {
            dims,
            axis,
            radius,
            n_cells: dims.x * dims.y * dims.z,
            norm: 1.0 / (r1 * r1),
            fixed_scale: 0.0,
        })
    }

    /// The same pass reading an i32 fixed-point source at `scale` per unit
    /// (finite and non-zero; 0 is the plain f32 source).
    pub fn reading_fixed(self, scale: f32) -> Self {
        BlurParams {
            fixed_scale: scale,
            ..self
        }
    }
}

/// Refuse a blur radius outside 1 to [`MAX_RADIUS`] cells.
pub fn check_radius(radius: u32) -> Result<()> {
    if radius == 0 || radius > MAX_RADIUS {
        return Err(WispError::invalid("blur radius", radius, "1 to 16 cells"));
    }
    Ok(())
}

/// Twin of `tent_blur.wgsl` (one axis); buffers in binding order. `src` is
/// the source's bits: f32, or i32 fixed point when `params.fixed_scale` is set.
pub fn tent_blur(params: &BlurParams, src: &[u32], dst: &mut [f32]) {
    for i in 0..params.n_cells {
        dst[i as usize] = tent_blur_cell(params, src, i);
    }
}

/// One cell of [`tent_blur`]: the kernel's thread.
fn tent_blur_cell(params: &BlurParams, src: &[u32], i: u32) -> f32 {
    // The source's kind chosen once a cell, not once a term.
    if params.fixed_scale != 0.0 {
        let s = params.fixed_scale;
        tent_blur_terms(params, i, |j| src[j] as i32 as f32 * s)
    } else {
        tent_blur_terms(params, i, |j| f32::from_bits(src[j]))
    }
}

/// The tent sum of cell `i`, `value(j)` the source's cell j as f32.
#[inline(always)]
fn tent_blur_terms(params: &BlurParams, i: u32, value: impl Fn(usize) -> f32) -> f32 {
    let [dx, dy, dz] = params.dims.to_array();
    let r = params.radius as i32;
    let c = [i % dx, (i / dx) % dy, i / (dx * dy)];
    let (pos, len, stride) = match params.axis {
        0 => (c[0] as i32, dx as i32, 1),
        1 => (c[1] as i32, dy as i32, dx as i32),
        _ => (c[2] as i32, dz as i32, (dx * dy) as i32),
    };
    let mut acc = 0.0f32;
    for k in -r..=r {
        let j = pos + k;
        if j >= 0 && j < len {
            acc += (r + 1 - k.abs()) as f32 * value((i as i32 + k * stride) as usize);
        }
    }
    acc * params.norm
}

/// [`tent_blur`] on every core: cells are independent, each computed as the
/// twin computes it, so the result is the twin's bit for bit.
pub fn tent_blur_par(params: &BlurParams, src: &[u32], dst: &mut [f32]) {
    use rayon::prelude::*;
    const BLOCK: usize = 1 << 14;
    dst[..params.n_cells as usize]
        .par_chunks_mut(BLOCK)
        .enumerate()
        .for_each(|(b, out)| {
            for (k, o) in out.iter_mut().enumerate() {
                *o = tent_blur_cell(params, src, (b * BLOCK + k) as u32);
            }
        });
}

/// The whole 3-D blur on the CPU: `src` → `out`, three passes like the GPU plan.
pub fn tent_blur_3d(dims: UVec3, radius: u32, src: &[f32]) -> Result<Vec<f32>> {
    blur_3d_with(dims, radius, bytemuck::cast_slice(src), 0.0, tent_blur)
}

/// [`tent_blur_3d`] on every core (the same bits).
pub fn tent_blur_3d_par(dims: UVec3, radius: u32, src: &[f32]) -> Result<Vec<f32>> {
    blur_3d_with(dims, radius, bytemuck::cast_slice(src), 0.0, tent_blur_par)
}

/// The 3-D blur of a fixed-point grid read at `scale` per unit, as
/// [`BlurPlan::from_fixed`] runs it: [`tent_blur_3d`] of the grid converted
/// to f32 (`v as f32 * scale`), bit for bit.
pub fn tent_blur_3d_fixed(dims: UVec3, radius: u32, fixed: &[i32], scale: f32) -> Result<Vec<f32>> {
    blur_3d_with(dims, radius, bytemuck::cast_slice(fixed), scale, tent_blur)
}

/// [`tent_blur_3d_fixed`] on every core (the same bits).
pub fn tent_blur_3d_fixed_par(dims: UVec3, radius: u32, fixed: &[i32], scale: f32) -> Result<Vec<f32>> {
    blur_3d_with(dims, radius, bytemuck::cast_slice(fixed), scale, tent_blur_par)
}

fn blur_3d_with(
    dims: UVec3,
    radius: u32,
    src: &[u32],
    fixed_scale: f32,
    pass: fn(&BlurParams, &[u32], &mut [f32]),
) -> Result<Vec<f32>> {
    let n = (dims.x * dims.y * dims.z) as usize;
    let mut a = vec![0.0; n];
    let mut b = vec![0.0; n];
    pass(
        &BlurParams::new(dims, 0, radius)?.reading_fixed(fixed_scale),
        src,
        &mut a,
    );
    pass(&BlurParams::new(dims, 1, radius)?, bytemuck::cast_slice(&a), &mut b);
    pass(&BlurParams::new(dims, 2, radius)?, bytemuck::cast_slice(&b), &mut a);
    Ok(a)
}

/// A 3-D blur from the caller's `src` grid into `out`, through a scratch grid
/// this plan owns (x: src → out, y: out → scratch, z: scratch → out).
#[derive(Debug)]
pub struct BlurPlan {
    /// Cells along x, y and z.
    pub dims: UVec3,
    /// Radius in cells.
    pub radius: u32,
    /// The intermediate grid (f32 per cell) between the y and z passes.
    pub scratch: wgpu::Buffer,
    passes: [wgpu::BindGroup; 3],
}

impl BlurPlan {
    /// The blur of the f32 grid `src` of `dims` at `radius` into `out`.
    pub fn new(p: &Primitives, dims: UVec3, radius: u32, src: &wgpu::Buffer, out: &wgpu::Buffer) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("BlurPlan::new", || Self::build(p, dims, radius, src, 0.0, out))
    }

    /// The blur of a splat's fixed-point grid (`fixed`, i32 at `scale` per
    /// unit, e.g. `1 / SplatScale::one()`), converted as the x pass reads it.
    pub fn from_fixed(
        p: &Primitives,
        dims: UVec3,
        radius: u32,
        fixed: &wgpu::Buffer,
        scale: f32,
        out: &wgpu::Buffer,
    ) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("BlurPlan::from_fixed", || {
            if scale == 0.0 || !scale.is_finite() {
                return Err(WispError::invalid(
                    "fixed-point blur scale",
                    scale,
                    "finite and non-zero",
                ));
            }
            Self::build(p, dims, radius, fixed, scale, out)
        })
    }

    fn build(
        p: &Primitives,
        dims: UVec3,
        radius: u32,
        src: &wgpu::Buffer,
        fixed_scale: f32,
        out: &wgpu::Buffer,
    ) -> Result<Self> {
        let ctx = &p.ctx;
        let n = (dims.x * dims.y * dims.z) as u64;
        let scratch = ctx.storage_buffer("wisp.blur.scratch", n * 4)?;
        let io = [(src, out), (out, &scratch), (&scratch, out)];
        let mut passes = Vec::with_capacity(3);
        for (axis, (a, b)) in io.into_iter().enumerate() {
            let bp = BlurParams::new(dims, axis as u32, radius)?;
            let bp = if axis == 0 { bp.reading_fixed(fixed_scale) } else { bp };
            let u = ctx.uniform("wisp.blur.params", &bp);
            passes.push(ctx.bind("wisp.tent_blur", &p.tent_blur, &[whole(&u), whole(a), whole(b)]));
        }
        Ok(BlurPlan {
            dims,
            radius,
            scratch,
            passes: passes.try_into().expect("three passes"),
        })
    }

    /// Record the three passes.
    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        for (axis, bg) in self.passes.iter().enumerate() {
            let n = blur_threads(self.dims, axis);
            dispatch(enc, "wisp.tent_blur", &p.tent_blur, bg, groups(n, WORKGROUP), None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_mass_away_from_the_boundary_and_spreads_a_spike() {
        let dims = UVec3::splat(16);
        let n = 16 * 16 * 16;
        let mut src = vec![0.0f32; n];
        src[8 + 16 * (8 + 16 * 8)] = 1.0;
        let out = tent_blur_3d(dims, 3, &src).unwrap();
        let total: f32 = out.iter().sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        // Peak weight (1/4)^3 at the centre; zero beyond the radius.
        assert!((out[8 + 16 * (8 + 16 * 8)] - 1.0 / 64.0).abs() < 1e-7);
        assert_eq!(out[12 + 16 * (8 + 16 * 8)], 0.0);
        assert!(out[11 + 16 * (8 + 16 * 8)] > 0.0);
    }

    #[test]
    fn radius_is_checked() {
        assert!(check_radius(0).is_err());
        assert!(check_radius(17).is_err());
        assert!(check_radius(16).is_ok());
    }
}
