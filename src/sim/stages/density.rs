//! Stages **marker density** and **control density** (paper §4.1): particles
//! splatted into a fixed-point count grid, then blurred with the separable
//! tent filter of radius r_m (markers) or r_c (control particles), the blur's
//! first pass reading the fixed-point counts as f32. The control density runs after the control particles move, so
//! redistribution uses it this frame and dart throwing the next.
//!
//! Kernels: the primitives `wgsl/prims/splat.wgsl` and `tent_blur.wgsl`; twins [`density`] (through `prims::splat` and
//! `prims::blur`); host [`DensityGpu`].

use crate::error::Result;
use crate::grid::Grid;
use crate::prims::blur::{tent_blur_3d_fixed, tent_blur_3d_fixed_par, BlurPlan};
use crate::prims::splat::{self, SplatParams, SplatPlan, SplatScale};
use crate::prims::Primitives;
use crate::split::SplitBuffer;
use glam::Vec4;

/// The primitive kernels this stage records.
pub const PRIM_KERNELS: &[&str] = &["prims/splat.wgsl", "prims/tent_blur.wgsl"];

// ---- CPU twin ----

/// Splat, then blur (read as f32): the blurred density of `points` on `grid`.
pub fn density(grid: &Grid, points: &[Vec4], radius: u32) -> Result<Vec<f32>> {
    let scale = SplatScale::for_particles(points.len().max(1) as u64)?;
    let mut fixed = vec![0i32; grid.n_cells()];
    let mut status = [0u32; 2];
    splat::splat(
        &SplatParams::new(grid, points.len() as u32, scale),
        points,
        &mut fixed,
        &mut status,
    );
    tent_blur_3d_fixed(grid.dims, radius, &fixed, 1.0 / scale.one())
}

/// [`density`] on every core (the parallel CPU backend): the same splat,
/// and blur, each bit for bit the twin's.
pub fn density_par(grid: &Grid, points: &[Vec4], radius: u32) -> Result<Vec<f32>> {
    let scale = SplatScale::for_particles(points.len().max(1) as u64)?;
    let mut fixed = vec![0i32; grid.n_cells()];
    splat::splat_par(&SplatParams::new(grid, points.len() as u32, scale), points, &mut fixed);
    tent_blur_3d_fixed_par(grid.dims, radius, &fixed, 1.0 / scale.one())
}

// ---- GPU host ----

/// A density field on the device: splat, then blur (reading the fixed-point
/// grid) into `blurred`.
#[derive(Debug)]
pub struct DensityGpu {
    pub splat: SplatPlan,
    pub blur: BlurPlan,
    /// The blurred density, f32 per cell.
    pub blurred: wgpu::Buffer,
}

impl DensityGpu {
    pub fn new(p: &Primitives, label: &str, grid: &Grid, points: &SplitBuffer, n: u32, radius: u32) -> Result<Self> {
        let splat = SplatPlan::split(p, grid, points, n, n.max(1))?;
        let blurred = p.ctx.storage_buffer(label, grid.n_cells() as u64 * 4)?;
        let blur = BlurPlan::from_fixed(p, grid.dims, radius, &splat.fixed, 1.0 / splat.scale.one(), &blurred)?;
        Ok(DensityGpu { splat, blur, blurred })
    }

    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        self.splat.record(p, enc);
        self.blur.record(p, enc);
    }
}

/// The CPU executor's marker density (twin, or on every core).
pub fn run_cpu_markers(s: &mut crate::sim::cpu::CpuSim) -> Result<()> {
    let f = if s.parallel { density_par } else { density };
    s.marker_density = f(&s.sim.grid(), &s.marker_pos, s.marker_radius)?;
    Ok(())
}

/// The CPU executor's control density (twin, or on every core).
pub fn run_cpu_controls(s: &mut crate::sim::cpu::CpuSim) -> Result<()> {
    let f = if s.parallel { density_par } else { density };
    s.control_density = f(&s.sim.grid(), &s.control_pos, s.sim.control_radius_cells)?;
    Ok(())
}
