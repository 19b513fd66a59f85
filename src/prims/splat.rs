//! Cloud-in-cell splat into a fixed-point `atomic<i32>` grid. Kernel:
//! `wgsl/prims/splat.wgsl`. The grid reaches f32 through the blur, whose x
//! pass converts it as it reads (`prims::blur::BlurPlan::from_fixed`).
//!
//! **Bound.** A plan is built for at most `max_particles` particles. Each
//! particle adds at most 2^s to any one cell, with s the largest integer (≤ 30)
//! such that `max_particles · 2^s ≤ 2^31 − 1`; so no cell can overflow while the
//! bound holds. Splatting more particles than the bound is refused by the plan;
//! an add that would still pass `i32::MAX` (only possible through a caller's
//! own dispatch) is counted in the status buffer rather than wrapped silently.

use super::{groups, Primitives, WORKGROUP as WG};
use crate::error::{Result, WispError};
use crate::gpu::{dispatch, whole};
use crate::grid::{Grid, GridGpu};
use crate::split::SplitBuffer;
use glam::{IVec3, Vec3, Vec4};

/// Threads per workgroup of `splat.wgsl`.
pub const WORKGROUP: u32 = WG;
/// Fractional bits of the fixed-point grid coordinate (WGSL `FRAC_BITS`).
pub const FRAC_BITS: u32 = 10;
const ONE: i32 = 1 << FRAC_BITS;

/// The fixed-point scale of a splat grid: one particle's total weight is 2^bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplatScale {
    /// log2 of one particle's total weight, 0 to 30.
    pub bits: u32,
}

impl SplatScale {
    /// The finest scale at which `max_particles` cannot overflow a cell.
    pub fn for_particles(max_particles: u64) -> Result<Self> {
        if max_particles == 0 || max_particles > i32::MAX as u64 {
            return Err(WispError::invalid(
                "max_particles",
                max_particles,
                "1 to 2^31 - 1 particles per splat",
            ));
        }
        let ratio = i32::MAX as u64 / max_particles;
        let bits = (63 - ratio.leading_zeros()).min(30);
        Ok(SplatScale { bits })
    }

    /// Right shift of a corner's 30-bit trilinear weight (three 10-bit
    /// fractions) to this scale: 30 − `bits`.
    pub fn shift(&self) -> u32 {
        30 - self.bits
    }

    /// Fixed-point units per particle.
    pub fn one(&self) -> f32 {
        (1u64 << self.bits) as f32
    }
}

/// Mirrors WGSL `struct SplatParams` (wgsl/prims/splat.wgsl).
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct SplatParams {
    /// The grid splatted into.
    pub grid: GridGpu,
    /// Points in this dispatch.
    pub n: u32,
    /// [`SplatScale::shift`].
    pub shift: u32,
    /// Half of 2^`shift` (0 when `shift` is 0): weights round to nearest.
    pub half: u32,
    /// Fixed-point coordinate units per domain unit: 2^[`FRAC_BITS`] / cell.
    pub qscale: f32,
}

impl SplatParams {
    /// The parameters of splatting `n` points into `grid` at `scale`.
    pub fn new(grid: &Grid, n: u32, scale: SplatScale) -> Self {
        let shift = scale.shift();
        SplatParams {
            grid: grid.gpu(),
            n,
            shift,
            half: if shift > 0 { 1 << (shift - 1) } else { 0 },
            // Exact: a power of two times inv_cell.
            qscale: ONE as f32 * grid.inv_cell(),
        }
    }
}

/// Twin of `splat.wgsl`: buffers in binding order. `grid` accumulates (the
/// caller clears it); `status[0]` counts overflowing adds, `status[1]`
/// particles skipped for a non-finite position.
pub fn splat(params: &SplatParams, points: &[Vec4], grid: &mut [i32], status: &mut [u32; 2]) {
    let g = &params.grid;
    let origin = g.origin;
    let dims = g.dims.as_ivec3();
    for p in &points[..params.n as usize] {
        let p = p.truncate();
        if !p.is_finite() {
            status[1] += 1;
            continue;
        }
        let u = (p - origin) * params.qscale;
        let lim = dims.as_vec3() * ONE as f32 + ONE as f32;
        if u.cmple(Vec3::splat(-(ONE as f32))).any() || u.cmpge(lim).any() {
            continue;
        }
        let q = crate::grid::floor3(u).as_ivec3() - IVec3::splat(ONE / 2);
        let base = q >> FRAC_BITS as i32;
        let f = q & IVec3::splat(ONE - 1);
        if base.cmpge(IVec3::ZERO).all() && (base + IVec3::ONE).cmplt(dims).all() {
            // All eight corners inside (nearly every particle): the loop
            // below without its bounds tests, corners in the same order.
            let (sy, sz) = (dims.x as usize, (dims.x * dims.y) as usize);
            let i0 = (base.x + dims.x * (base.y + dims.y * base.z)) as usize;
            let (lo, hi) = ((IVec3::splat(ONE) - f).as_uvec3(), f.as_uvec3());
            for k in 0..8usize {
                let wx = if k & 1 == 1 { hi.x } else { lo.x };
                let wy = if k & 2 == 2 { hi.y } else { lo.y };
                let wz = if k & 4 == 4 { hi.z } else { lo.z };
                let contrib = (wx * wy * wz + params.half) >> params.shift;
                if contrib == 0 {
                    continue;
                }
                let idx = i0 + (k & 1) + ((k >> 1) & 1) * sy + (k >> 2) * sz;
                let old = grid[idx];
                grid[idx] = old.wrapping_add(contrib as i32);
                if old < 0 || old > i32::MAX - contrib as i32 {
                    status[0] += 1;
                }
            }
            continue;
        }
        for k in 0..8u32 {
            let o = IVec3::new((k & 1) as i32, ((k >> 1) & 1) as i32, ((k >> 2) & 1) as i32);
            let c = base + o;
            if c.cmplt(IVec3::ZERO).any() || c.cmpge(dims).any() {
                continue;
            }
            let w = IVec3::select(o.cmpeq(IVec3::ONE), f, IVec3::splat(ONE) - f).as_uvec3();
            let contrib = (w.x * w.y * w.z + params.half) >> params.shift;
            if contrib == 0 {
                continue;
            }
            let idx = (c.x + dims.x * (c.y + dims.y * c.z)) as usize;
            let old = grid[idx];
            grid[idx] = old.wrapping_add(contrib as i32);
            if old < 0 || old > i32::MAX - contrib as i32 {
                status[0] += 1;
            }
        }
    }
}

/// A splat of up to `max_particles` points (vec4, xyz used) from the caller's
/// buffer into a fixed-point grid this plan owns.
/// Points are bound in ranges no larger than the device's storage-binding
/// limit, so the particle count is bounded by memory, not by one binding.
#[derive(Debug)]
pub struct SplatPlan {
    /// The grid splatted into.
    pub grid: Grid,
    /// The fixed-point scale, from `max_particles`.
    pub scale: SplatScale,
    /// `n_cells` i32, fixed point, 2^scale.bits per particle.
    pub fixed: wgpu::Buffer,
    /// [overflowing adds, non-finite particles].
    pub status: wgpu::Buffer,
    n: u32,
    splat_groups: Vec<(wgpu::BindGroup, u32)>,
}

impl SplatPlan {
    /// A splat of the first `n` points of a caller's buffer, for at most
    /// `max_particles` (more than that is an error).
    pub fn new(p: &Primitives, grid: &Grid, points: &wgpu::Buffer, n: u32, max_particles: u32) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("SplatPlan::new", || {
            let split = SplitBuffer::wrap(&ctx, "wisp.splat.points", points, 16, n as u64, 1)?;
            Self::build(p, grid, &split, n, max_particles)
        })
    }

    /// A splat of the first `n` points of a split buffer (one dispatch per piece).
    pub fn split(p: &Primitives, grid: &Grid, points: &SplitBuffer, n: u32, max_particles: u32) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("SplatPlan::split", || Self::build(p, grid, points, n, max_particles))
    }

    fn build(p: &Primitives, grid: &Grid, points: &SplitBuffer, n: u32, max_particles: u32) -> Result<Self> {
        let ctx = &p.ctx;
        if n > max_particles {
            return Err(WispError::TooLarge {
                what: "splat particle count".into(),
                needed: n as u64,
                limit: max_particles as u64,
            });
        }
        let scale = SplatScale::for_particles(max_particles.max(1) as u64)?;
        let cells = grid.n_cells() as u64;
        let fixed = ctx.storage_buffer("wisp.splat.fixed", cells * 4)?;
        let status = ctx.storage_buffer("wisp.splat.status", 8)?;
        let splat_groups = points
            .pieces()
            .map(|pc| (pc.first, pc.len.min((n as u64).saturating_sub(pc.first))))
            .filter(|&(_, len)| len > 0)
            .map(|(first, len)| {
                let u = ctx.uniform("wisp.splat.params", &SplatParams::new(grid, len as u32, scale));
                let bg = ctx.bind(
                    "wisp.splat",
                    &p.splat,
                    &[whole(&u), points.binding(first, len), whole(&fixed), whole(&status)],
                );
                (bg, len as u32)
            })
            .collect();
        Ok(SplatPlan {
            grid: *grid,
            scale,
            fixed,
            status,
            n,
            splat_groups,
        })
    }

    /// Points splatted.
    pub fn len(&self) -> u32 {
        self.n
    }

    /// Whether it splats no point.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Clear the grid and status, then splat every point.
    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        enc.clear_buffer(&self.fixed, 0, None);
        enc.clear_buffer(&self.status, 0, None);
        for (bg, len) in &self.splat_groups {
            dispatch(enc, "wisp.splat", &p.splat, bg, groups(*len as usize, WORKGROUP), None);
        }
    }
}

/// Host memory the parallel splat may spend on per-chunk grids.
const PAR_GRID_BUDGET: usize = 256 << 20;

/// [`splat`] on every core (the parallel CPU backend): the points in chunks,
/// each splatted into a grid of its own, the grids summed. Integer sums do
/// not depend on order, so `grid` is the twin's bit for bit for any number of
/// chunks or threads. (The overflow counts are the twin's business: the scale
/// is chosen so that nothing overflows.)
pub fn splat_par(params: &SplatParams, points: &[Vec4], grid: &mut [i32]) {
    use rayon::prelude::*;
    let n = params.n as usize;
    let cells = grid.len();
    let parts = rayon::current_num_threads()
        .min((PAR_GRID_BUDGET / (cells * 4).max(1)).max(1))
        .min(n / 16_384 + 1);
    if parts <= 1 {
        splat(params, points, grid, &mut [0; 2]);
        return;
    }
    let chunk = n.div_ceil(parts);
    let partials: Vec<Vec<i32>> = (0..parts)
        .into_par_iter()
        .map(|k| {
            let lo = (k * chunk).min(n);
            let hi = ((k + 1) * chunk).min(n);
            let mut g = vec![0i32; cells];
            let sub = SplatParams {
                n: (hi - lo) as u32,
                ..*params
            };
            splat(&sub, &points[lo..hi], &mut g, &mut [0; 2]);
            g
        })
        .collect();
    const BLOCK: usize = 1 << 16;
    grid.par_chunks_mut(BLOCK).enumerate().for_each(|(b, out)| {
        for p in &partials {
            for (o, v) in out.iter_mut().zip(&p[b * BLOCK..]) {
                *o = o.wrapping_add(*v);
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bound_holds() {
        for n in [1u64, 2, 3, 1000, 1_000_000, 4_000_000, i32::MAX as u64] {
            let s = SplatScale::for_particles(n).unwrap();
            assert!(n * (1u64 << s.bits) <= i32::MAX as u64, "{n}");
            assert!(s.bits == 30 || n * (1u64 << (s.bits + 1)) > i32::MAX as u64, "{n}");
        }
        assert!(SplatScale::for_particles(0).is_err());
        assert!(SplatScale::for_particles(1 << 31).is_err());
    }

    #[test]
    fn one_particle_weighs_one_and_lands_on_its_cells() {
        let g = Grid::cube(0.0, 1.0, 4).unwrap();
        let scale = SplatScale::for_particles(10).unwrap();
        // At a cell centre, everything goes to that one cell.
        let c = g.cell_centre(glam::UVec3::new(1, 2, 3));
        let mut grid = vec![0i32; g.n_cells()];
        let mut st = [0u32; 2];
        splat(&SplatParams::new(&g, 1, scale), &[c.extend(0.0)], &mut grid, &mut st);
        assert_eq!(grid[g.index(glam::UVec3::new(1, 2, 3))], 1 << scale.bits);
        assert_eq!(grid.iter().filter(|&&v| v != 0).count(), 1);
        // Between centres, the weights still sum to one particle (up to rounding).
        let mut grid = vec![0i32; g.n_cells()];
        let p = Vec3::new(0.41, 0.52, 0.63).extend(0.0);
        splat(&SplatParams::new(&g, 1, scale), &[p], &mut grid, &mut st);
        let total: i64 = grid.iter().map(|&v| v as i64).sum();
        assert!((total - (1i64 << scale.bits)).abs() <= 8, "{total}");
        assert_eq!(st, [0, 0]);
    }

    #[test]
    fn overflow_is_counted_not_silent() {
        let g = Grid::cube(0.0, 1.0, 2).unwrap();
        let scale = SplatScale::for_particles(4).unwrap();
        let c = g.cell_centre(glam::UVec3::ZERO).extend(0.0);
        let pts = vec![c; 8]; // twice the bound
        let mut grid = vec![0i32; g.n_cells()];
        let mut st = [0u32; 2];
        splat(&SplatParams::new(&g, 8, scale), &pts, &mut grid, &mut st);
        assert!(st[0] > 0);
    }
}
