//! Stage **advect** (paper §6.1): markers (and vortices, with turbulence) move
//! through the trilinearly sampled velocity grid (u_c + u_v with turbulence,
//! else u_c) by the scene's `integrator`: the paper's second-order
//! Adams–Bashforth, x ← x + dt·(3/2·u(x) − 1/2·u_prev), Euler on a particle's
//! first step (the default); forward Euler; or the midpoint rule (RK2, two
//! samples), so the accuracy report can set the paper's choice against its
//! neighbours. Each integrator is its own pipeline (a WGSL override). A particle inside the
//! grid that a fast step would carry out of it stops at its boundary (outside, the velocity is zero and it would sit there until
//! redistributed). Markers are bound in ranges, so their count is not limited by one
//! storage binding.
//!
//! Kernel `wgsl/advect/advect.wgsl`; twin [`advect`]; host [`AdvectGpu`].

use super::vortices::VortexGpu;
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::scene::Integrator;
use crate::sim::gpu::Core;
use crate::sim::params::{RangeParams, SimParams};
use crate::sim::shared::{sample_vec, v3};
use glam::{Vec3, Vec4};

// ---- CPU twin ----

/// Twin of `advect.wgsl` over one range; `integrator` is the kernel's `INTEGRATOR` override.
pub fn advect(
    sim: &SimParams,
    rp: &RangeParams,
    velocity: &[Vec4],
    positions: &mut [Vec4],
    prev_vel: &mut [Vec4],
    integrator: Integrator,
) {
    for i in 0..rp.len as usize {
        advect_one(sim, velocity, &mut positions[i], &mut prev_vel[i], integrator);
    }
}

/// One particle of [`advect`]: the kernel's thread.
fn advect_one(sim: &SimParams, velocity: &[Vec4], position: &mut Vec4, prev_vel: &mut Vec4, integrator: Integrator) {
    let g = sim.grid();
    let p = *position;
    if !p.truncate().is_finite() {
        return;
    }
    let u = sample_vec(&g, velocity, p.truncate());
    let step = match integrator {
        Integrator::Ab2 if p.w != 0.0 => 1.5 * u - 0.5 * v3(*prev_vel),
        Integrator::Ab2 | Integrator::Euler => u,
        Integrator::Rk2 => sample_vec(&g, velocity, p.truncate() + (0.5 * sim.dt) * u),
    };
    let mut q = p.truncate() + sim.dt * step;
    let hi = Vec3::from_array(sim.grid.max);
    if p.truncate().cmpge(g.origin).all() && p.truncate().cmple(hi).all() {
        q = q.clamp(g.origin, hi);
    }
    *position = q.extend(1.0);
    *prev_vel = u.extend(0.0);
}

/// [`advect`] on every core: particles are independent, each moved as the
/// twin moves it (the same bits).
pub fn advect_par(
    sim: &SimParams,
    rp: &RangeParams,
    velocity: &[Vec4],
    positions: &mut [Vec4],
    prev_vel: &mut [Vec4],
    integrator: Integrator,
) {
    use rayon::prelude::*;
    let n = rp.len as usize;
    positions[..n]
        .par_chunks_mut(8192)
        .zip(prev_vel[..n].par_chunks_mut(8192))
        .for_each(|(p, v)| {
            for (p, v) in p.iter_mut().zip(v) {
                advect_one(sim, velocity, p, v, integrator);
            }
        });
}

/// The CPU executor's advection: vortices first (with turbulence), then markers.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let sim = s.sim;
    let all = s.all_markers();
    let markers = if s.parallel { advect_par } else { advect };
    let it = s.integrator;
    match &mut s.vortex {
        Some(v) => {
            let vr = RangeParams {
                first: 0,
                len: v.vp.capacity,
                _pad: 0,
                group_base: 0,
            };
            advect(&sim, &vr, &v.combined, &mut v.pos, &mut v.prev, it);
            markers(&sim, &all, &v.combined, &mut s.marker_pos, &mut s.marker_vel, it);
        }
        None => markers(&sim, &all, &s.velocity, &mut s.marker_pos, &mut s.marker_vel, it),
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/advect/advect.wgsl`: one thread per particle of a range.
    pub struct AdvectBinds("advect/advect.wgsl", "wisp.advect", WORKGROUP) {
        sim, rp, velocity, positions, prev_vel
    }
}

pub const KERNELS: &[Kernel] = &[AdvectBinds::KERNEL];

/// The advect kernel for one integrator (the `INTEGRATOR` override).
pub fn pipeline(ctx: &GpuContext, integrator: Integrator) -> Result<wgpu::ComputePipeline> {
    let k = AdvectBinds::KERNEL;
    match integrator {
        // The paper's: the kernel as it has always been built.
        Integrator::Ab2 => k.pipeline(ctx),
        _ => ctx.compute_pipeline(k.file, &[("INTEGRATOR", integrator.code() as f64)]),
    }
}

/// One pipeline per integrator, in [`Integrator::code`] order.
#[derive(Debug)]
pub struct Pipelines {
    pub advect: [wgpu::ComputePipeline; 3],
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            advect: [
                pipeline(ctx, Integrator::Ab2)?,
                pipeline(ctx, Integrator::Euler)?,
                pipeline(ctx, Integrator::Rk2)?,
            ],
        })
    }

    pub fn get(&self, integrator: Integrator) -> &wgpu::ComputePipeline {
        &self.advect[integrator.code() as usize]
    }
}

/// Per marker range a bind group, and one for the vortices.
#[derive(Debug)]
pub struct AdvectGpu {
    markers: Vec<(u32, wgpu::BindGroup)>,
    vortices: Option<(u32, wgpu::BindGroup)>,
    integrator: Integrator,
}

impl AdvectGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        core: &Core,
        vortex: Option<&VortexGpu>,
        integrator: Integrator,
    ) -> Self {
        let pl = p.get(integrator);
        let markers = core
            .ranges
            .iter()
            .map(|r| {
                let bg = AdvectBinds {
                    sim: whole(&core.sim_u),
                    rp: whole(&r.uniform),
                    velocity: whole(&core.advect_velocity),
                    positions: core.marker_pos_range(r),
                    prev_vel: core.marker_vel_range(r),
                }
                .bind(ctx, pl);
                (r.rp.len, bg)
            })
            .collect();
        let vortices = vortex.map(|v| {
            let cap = v.vp.capacity;
            let ru = ctx.uniform(
                "wisp.vortex.range",
                &RangeParams {
                    first: 0,
                    len: cap,
                    _pad: 0,
                    group_base: 0,
                },
            );
            let bg = AdvectBinds {
                sim: whole(&core.sim_u),
                rp: whole(&ru),
                velocity: whole(&core.advect_velocity),
                positions: whole(&v.pos),
                prev_vel: whole(&v.prev),
            }
            .bind(ctx, pl);
            (cap, bg)
        });
        AdvectGpu {
            markers,
            vortices,
            integrator,
        }
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in self.vortices.iter().chain(&self.markers) {
            AdvectBinds::KERNEL.dispatch(enc, p.get(self.integrator), bg, *len as usize);
        }
    }
}
