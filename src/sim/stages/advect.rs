//! Stage **advect** (paper §6.1): markers (and vortices, with turbulence) move
//! through the trilinearly sampled velocity grid (u_c + u_v with turbulence,
//! else u_c) by second-order Adams–Bashforth, x ← x + dt·(3/2·u(x) −
//! 1/2·u_prev), Euler on a particle's first step; a particle inside the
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
use crate::sim::gpu::Core;
use crate::sim::params::{RangeParams, SimParams};
use crate::sim::shared::{sample_vec, v3};
use glam::{Vec3, Vec4};

// ---- CPU twin ----

/// Twin of `advect.wgsl` over one range.
pub fn advect(sim: &SimParams, rp: &RangeParams, velocity: &[Vec4], positions: &mut [Vec4], prev_vel: &mut [Vec4]) {
    for i in 0..rp.len as usize {
        advect_one(sim, velocity, &mut positions[i], &mut prev_vel[i]);
    }
}

/// One particle of [`advect`]: the kernel's thread.
fn advect_one(sim: &SimParams, velocity: &[Vec4], position: &mut Vec4, prev_vel: &mut Vec4) {
    let g = sim.grid();
    let p = *position;
    if !p.truncate().is_finite() {
        return;
    }
    let u = sample_vec(&g, velocity, p.truncate());
    let step = if p.w != 0.0 { 1.5 * u - 0.5 * v3(*prev_vel) } else { u };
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
pub fn advect_par(sim: &SimParams, rp: &RangeParams, velocity: &[Vec4], positions: &mut [Vec4], prev_vel: &mut [Vec4]) {
    use rayon::prelude::*;
    let n = rp.len as usize;
    positions[..n]
        .par_chunks_mut(8192)
        .zip(prev_vel[..n].par_chunks_mut(8192))
        .for_each(|(p, v)| {
            for (p, v) in p.iter_mut().zip(v) {
                advect_one(sim, velocity, p, v);
            }
        });
}

/// The CPU executor's advection: vortices first (with turbulence), then markers.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let sim = s.sim;
    let all = s.all_markers();
    let markers = if s.parallel { advect_par } else { advect };
    match &mut s.vortex {
        Some(v) => {
            let vr = RangeParams {
                first: 0,
                len: v.vp.capacity,
                _pad: 0,
                group_base: 0,
            };
            advect(&sim, &vr, &v.combined, &mut v.pos, &mut v.prev);
            markers(&sim, &all, &v.combined, &mut s.marker_pos, &mut s.marker_vel);
        }
        None => markers(&sim, &all, &s.velocity, &mut s.marker_pos, &mut s.marker_vel),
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

#[derive(Debug)]
pub struct Pipelines {
    pub advect: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            advect: AdvectBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Per marker range a bind group, and one for the vortices.
#[derive(Debug)]
pub struct AdvectGpu {
    markers: Vec<(u32, wgpu::BindGroup)>,
    vortices: Option<(u32, wgpu::BindGroup)>,
}

impl AdvectGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, vortex: Option<&VortexGpu>) -> Self {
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
                .bind(ctx, &p.advect);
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
            .bind(ctx, &p.advect);
            (cap, bg)
        });
        AdvectGpu { markers, vortices }
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in self.vortices.iter().chain(&self.markers) {
            AdvectBinds::KERNEL.dispatch(enc, &p.advect, bg, *len as usize);
        }
    }
}
