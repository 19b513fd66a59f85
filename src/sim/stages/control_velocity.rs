//! Stage **control velocity** (paper §4.4, Shepard interpolation): at each
//! cell centre x, u_c(x) = Σ w_i v_i / Σ w_i with w_i = (r_v² − |x − c_i|²)³
//! for |x − c_i| < r_v, else 0; u_c = 0 where Σ w_i = 0. A gather: control
//! particles are binned by cell of a grid at least r_v wide (sorted by bin
//! key), so each cell reads only the 3×3×3 bins around it.
//!
//! Kernel `wgsl/control_velocity/shepard.wgsl`, and the binning primitives
//! (`bin_keys`, radix sort, `bin_ranges`); twin [`shepard`]; host
//! [`ControlVelocityGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::binning::{self, BinPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::sim::gpu::Core;
use crate::sim::params::SimParams;
use crate::sim::shared::v3;
use glam::{IVec3, UVec3, Vec3, Vec4};

pub const PRIM_KERNELS: &[&str] = &[
    "prims/bin_keys.wgsl",
    "prims/radix_histogram.wgsl",
    "prims/radix_scatter.wgsl",
    "prims/bin_ranges.wgsl",
];

// ---- CPU twin ----

/// Twin of `shepard.wgsl`.
pub fn shepard(
    sim: &SimParams,
    ranges: &[u32],
    order: &[u32],
    ctrl_pos: &[Vec4],
    ctrl_vel: &[Vec4],
    velocity: &mut [Vec4],
) {
    let g = sim.grid();
    for (i, out) in velocity.iter_mut().enumerate().take(g.n_cells()) {
        *out = shepard_cell(sim, ranges, order, ctrl_pos, ctrl_vel, i);
    }
}

/// One cell of [`shepard`]: the kernel's thread.
fn shepard_cell(
    sim: &SimParams,
    ranges: &[u32],
    order: &[u32],
    ctrl_pos: &[Vec4],
    ctrl_vel: &[Vec4],
    i: usize,
) -> Vec4 {
    gather_cell(sim, ranges, i, |s| {
        let p = order[s] as usize;
        (v3(ctrl_pos[p]), v3(ctrl_vel[p]))
    })
}

/// The Shepard sum of cell `i` over the particles of the 27 bins around it,
/// `particle(s)` giving the (position, velocity) of sorted slot `s`.
#[inline(always)]
fn gather_cell(sim: &SimParams, ranges: &[u32], i: usize, particle: impl Fn(usize) -> (Vec3, Vec3)) -> Vec4 {
    let g = sim.grid();
    let b = sim.bins();
    let r2 = sim.velocity_radius * sim.velocity_radius;
    let bmax = (b.dims - UVec3::ONE).as_vec3();
    let x = g.cell_centre(g.coord(i));
    let bc = crate::grid::floor3((x - b.origin) * b.inv_cell())
        .clamp(Vec3::ZERO, bmax)
        .as_ivec3();
    let mut sum_w = 0.0f32;
    let mut sum_v = Vec3::ZERO;
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                let q = bc + IVec3::new(dx, dy, dz);
                if q.cmplt(IVec3::ZERO).any() || q.as_uvec3().cmpge(b.dims).any() {
                    continue;
                }
                let bi = b.index(q.as_uvec3());
                for s in ranges[2 * bi]..ranges[2 * bi + 1] {
                    let (p, v) = particle(s as usize);
                    let e = x - p;
                    let d2 = e.dot(e);
                    if d2 < r2 {
                        let a = r2 - d2;
                        let w = a * a * a;
                        sum_w += w;
                        sum_v += w * v;
                    }
                }
            }
        }
    }
    let u = if sum_w > 0.0 { sum_v / sum_w } else { Vec3::ZERO };
    u.extend(0.0)
}

/// [`shepard`] on every core: cells are independent, each gathered as the
/// twin gathers it, so the field is the twin's bit for bit. The control
/// particles are first copied into their sorted order, so a bin's particles
/// are read in sequence instead of through `order` (the same particles in the
/// same order, so the same sums).
pub fn shepard_par(
    sim: &SimParams,
    ranges: &[u32],
    order: &[u32],
    ctrl_pos: &[Vec4],
    ctrl_vel: &[Vec4],
    velocity: &mut [Vec4],
) {
    use rayon::prelude::*;
    const BLOCK: usize = 4096;
    let n = sim.grid.n_cells as usize;
    let sorted: Vec<(Vec3, Vec3)> = order
        .iter()
        .map(|&p| (v3(ctrl_pos[p as usize]), v3(ctrl_vel[p as usize])))
        .collect();
    velocity[..n].par_chunks_mut(BLOCK).enumerate().for_each(|(b, out)| {
        for (k, o) in out.iter_mut().enumerate() {
            *o = gather_cell(sim, ranges, b * BLOCK + k, |s| sorted[s]);
        }
    });
}

/// The CPU executor's control velocity: bin, then gather.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let bins = binning::bin(&s.sim.bins(), &s.control_pos);
    let f = if s.parallel { shepard_par } else { shepard };
    f(
        &s.sim,
        &bins.ranges,
        &bins.order,
        &s.control_pos,
        &s.control_vel,
        &mut s.velocity,
    );
}

// ---- GPU host ----

kernel! {
    /// `wgsl/control_velocity/shepard.wgsl`: one thread per cell.
    pub struct ShepardBinds("control_velocity/shepard.wgsl", "wisp.shepard", WORKGROUP) {
        sim, ranges, order, ctrl_pos, ctrl_vel, velocity
    }
}

pub const KERNELS: &[Kernel] = &[ShepardBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub shepard: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            shepard: ShepardBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

#[derive(Debug)]
pub struct ControlVelocityGpu {
    pub bins: BinPlan,
    bg: wgpu::BindGroup,
    n_cells: u32,
}

impl ControlVelocityGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, pr: &Primitives, core: &Core) -> Result<Self> {
        let bins = BinPlan::new(pr, &core.sim.bins(), &core.control_pos, core.sim.n_controls)?;
        let bg = ShepardBinds {
            sim: whole(&core.sim_u),
            ranges: whole(&bins.ranges),
            order: whole(&bins.order),
            ctrl_pos: whole(&core.control_pos),
            ctrl_vel: whole(&core.control_vel),
            velocity: whole(&core.velocity),
        }
        .bind(ctx, &p.shepard);
        Ok(ControlVelocityGpu {
            bins,
            bg,
            n_cells: core.sim.grid.n_cells,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        self.bins.record(pr, enc);
        ShepardBinds::KERNEL.dispatch(enc, &p.shepard, &self.bg, self.n_cells as usize);
    }
}
