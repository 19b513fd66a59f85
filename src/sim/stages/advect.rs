//! Stage **advect** (paper §6.1): markers (and vortices, with turbulence) move
//! through the trilinearly sampled velocity grid (u_c + u_v with turbulence,
//! else u_c) by the scene's `integrator`: the paper's second-order
//! Adams–Bashforth, x ← x + dt·(3/2·u(x) − 1/2·u_prev), Euler on a particle's
//! first step (the default); forward Euler; or the midpoint rule (RK2, two
//! samples), so the accuracy report can set the paper's choice against its
//! neighbours. Each integrator is its own pipeline (a WGSL override). A particle inside the
//! grid that a fast step would carry out of it stops at its boundary (outside, the velocity is zero and it would sit there until
//! redistributed). Markers are bound in ranges, so their count is not limited by one
//! storage binding. The kernel reads the velocity grid through a 3-D texture
//! (rgba32f, the same f32s), which `velocity_texture.wgsl` fills from the
//! grid's buffer first: on lavapipe a texel fetch serves all SIMD lanes at
//! once where a storage-buffer load is a loop over them, which halves the
//! stage there.
//!
//! Kernels `wgsl/advect/{velocity_texture,advect}.wgsl`; twins
//! [`velocity_texture`], [`advect`]; host [`AdvectGpu`].

use super::vortices::VortexGpu;
use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::scene::Integrator;
use crate::sim::core::Core;
use crate::sim::params::{RangeParams, SimParams};
use crate::sim::shared::{sample_vec, v3};
use glam::Vec4;

// ---- CPU twin ----

/// Twin of `velocity_texture.wgsl`: the grid's cells into the texture's
/// texels (x fastest, as the buffer holds them).
pub fn velocity_texture(sim: &SimParams, velocity: &[Vec4], texture: &mut [Vec4]) {
    let n = sim.grid.n_cells as usize;
    texture[..n].copy_from_slice(&velocity[..n]);
}

/// Twin of `advect.wgsl` over one range; `integrator` is the kernel's
/// `INTEGRATOR` override. `velocity` is the texture's texels in cell order.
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
    let hi = sim.grid.max();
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
                group_base: 0,
            };
            advect(&sim, &vr, &v.combined, &mut v.pos, &mut v.prev, it);
            markers(&sim, &all, &v.combined, &mut s.marker_pos, &mut s.marker_vel, it);
        }
        None => {
            // u_c, or u_c + the curl noise (its own grid).
            let grid = match s.forces.as_ref().and_then(|f| f.flow.as_ref()) {
                Some(flow) => flow,
                None => &s.velocity,
            };
            markers(&sim, &all, grid, &mut s.marker_pos, &mut s.marker_vel, it)
        }
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/advect/velocity_texture.wgsl`: one thread per cell.
    pub struct VelocityTextureBinds("advect/velocity_texture.wgsl", "wisp.velocity_texture", WORKGROUP) {
        sim, velocity, texture: view
    }
}

kernel! {
    /// `wgsl/advect/advect.wgsl`: one thread per particle of a range.
    pub struct AdvectBinds("advect/advect.wgsl", "wisp.advect", WORKGROUP) {
        sim, rp, velocity: view, positions, prev_vel
    }
}

pub const KERNELS: &[Kernel] = &[VelocityTextureBinds::KERNEL, AdvectBinds::KERNEL];

/// The velocity texture for a grid of `dims` cells (rgba32f; written by
/// `velocity_texture.wgsl`, read by `advect.wgsl`), or an error naming the
/// device's 3-D texture limit when the grid exceeds it.
pub fn velocity_texture_for(ctx: &GpuContext, dims: [u32; 3]) -> Result<wgpu::Texture> {
    let max = ctx.limits().max_texture_dimension_3d;
    let longest = dims.into_iter().max().unwrap_or(0);
    if longest > max {
        return Err(WispError::invalid(
            "domain.cells (the advect velocity texture)",
            longest,
            &format!("at most {max} cells a side, this device's max_texture_dimension_3d"),
        ));
    }
    ctx.texture(&wgpu::TextureDescriptor {
        label: Some("wisp.advect.velocity"),
        size: wgpu::Extent3d {
            width: dims[0],
            height: dims[1],
            depth_or_array_layers: dims[2],
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format: wgpu::TextureFormat::Rgba32Float,
        // COPY_SRC: readable like every buffer wisp owns.
        usage: wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::STORAGE_BINDING
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    })
}

/// The advect kernel for one integrator (the `INTEGRATOR` override).
pub fn pipeline(ctx: &GpuContext, integrator: Integrator) -> Result<wgpu::ComputePipeline> {
    let k = AdvectBinds::KERNEL;
    match integrator {
        // The paper's: the kernel as it has always been built.
        Integrator::Ab2 => k.pipeline(ctx),
        _ => ctx.compute_pipeline(k.file, &[("INTEGRATOR", integrator.code() as f64)]),
    }
}

/// The texture fill, and one advect pipeline per integrator, in
/// [`Integrator::code`] order.
#[derive(Debug)]
pub struct Pipelines {
    pub to_texture: wgpu::ComputePipeline,
    pub advect: [wgpu::ComputePipeline; 3],
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            to_texture: VelocityTextureBinds::KERNEL.pipeline(ctx)?,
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

/// The velocity texture and its fill, per marker range a bind group, and one
/// for the vortices.
#[derive(Debug)]
pub struct AdvectGpu {
    /// The advect velocity grid as a texture, refilled each frame.
    pub texture: wgpu::Texture,
    fill: wgpu::BindGroup,
    cells: u32,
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
    ) -> Result<Self> {
        let pl = p.get(integrator);
        let g = core.sim.grid;
        let texture = velocity_texture_for(ctx, g.dims.to_array())?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let fill = VelocityTextureBinds {
            sim: whole(&core.sim_u),
            velocity: whole(&core.advect_velocity),
            texture: &view,
        }
        .bind(ctx, &p.to_texture);
        let markers = core
            .ranges
            .iter()
            .map(|r| {
                let bg = AdvectBinds {
                    sim: whole(&core.sim_u),
                    rp: whole(&r.uniform),
                    velocity: &view,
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
                    group_base: 0,
                },
            );
            let bg = AdvectBinds {
                sim: whole(&core.sim_u),
                rp: whole(&ru),
                velocity: &view,
                positions: whole(&v.pos),
                prev_vel: whole(&v.prev),
            }
            .bind(ctx, pl);
            (cap, bg)
        });
        Ok(AdvectGpu {
            texture,
            fill,
            cells: g.n_cells,
            markers,
            vortices,
            integrator,
        })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        VelocityTextureBinds::KERNEL.dispatch(enc, &p.to_texture, &self.fill, self.cells as usize);
        for (len, bg) in self.vortices.iter().chain(&self.markers) {
            AdvectBinds::KERNEL.dispatch(enc, p.get(self.integrator), bg, *len as usize);
        }
    }
}
