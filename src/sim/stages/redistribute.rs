//! Stage **redistribute** (paper §6.2, Algorithm 2): C_redist markers chosen at
//! random among those emitted (distinct within a frame, by a keyed bijection, so threads never race
//! on one marker); a marker where the control density is below ε moves to a
//! random point of the control particles' bounding box whose control density
//! is at least ε (the paper's listing says "< ε" on the retry: a typo). Tries
//! are bounded, and misses counted.
//!
//! Kernels `wgsl/redistribute/{control_bounds,redistribute}.wgsl`; twins
//! [`control_bounds`], [`redistribute`]; host [`RedistributeGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::sort::{float_to_key, key_to_float};
use crate::prims::WORKGROUP;
use crate::rng::{hash, next, u01};
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, RangeParams, SimParams};
use crate::sim::shared::{below, emitted_slot, permute};
use glam::{UVec3, Vec3, Vec4};

// ---- CPU twins ----

/// Twin of `control_bounds.wgsl`: `bounds` = [~min keys; max keys].
pub fn control_bounds(_sim: &SimParams, counters: &[u32], ctrl_pos: &[Vec4], bounds: &mut [u32]) {
    for p in &ctrl_pos[..counters[0] as usize] {
        let p = p.truncate();
        if !p.is_finite() {
            continue;
        }
        for a in 0..3 {
            let k = float_to_key(p[a]);
            bounds[a] = bounds[a].max(!k);
            bounds[3 + a] = bounds[3 + a].max(k);
        }
    }
}

/// Twin of `redistribute.wgsl` over one range.
#[allow(clippy::too_many_arguments)]
pub fn redistribute(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    counters: &[u32],
    density: &[f32],
    bounds: &[u32],
    positions: &mut [Vec4],
    prev_vel: &mut [Vec4],
    misses: &mut [u32],
) {
    if counters[0] == 0 {
        return;
    }
    let g = sim.grid();
    let n_cells = g.n_cells() as u32;
    let key = hash(sim.seed, frame.frame, 5, u32::MAX);
    let lo = Vec3::new(
        key_to_float(!bounds[0]),
        key_to_float(!bounds[1]),
        key_to_float(!bounds[2]),
    );
    let hi = Vec3::new(
        key_to_float(bounds[3]),
        key_to_float(bounds[4]),
        key_to_float(bounds[5]),
    );
    // The box's corner cells, clamped per axis in cell space: a position
    // clamped into the grid can still round onto its far face where f32
    // steps are coarse (a domain far from the origin), and fall off it.
    let top = (g.dims - UVec3::ONE).as_vec3();
    let cell_at = |p: Vec3| {
        ((p - g.origin) * g.inv_cell())
            .floor()
            .clamp(Vec3::ZERO, top)
            .as_uvec3()
    };
    let (clo, chi) = (cell_at(lo), cell_at(hi));
    let ext = chi - clo + UVec3::ONE;
    'picks: for k in 0..frame.redistribute_count {
        let m = emitted_slot(frame, permute(k, frame.n_emitted, key));
        if m < rp.first || m >= rp.first + rp.len {
            continue;
        }
        let i = (m - rp.first) as usize;
        let c = g.cell_of(positions[i].truncate());
        if c < n_cells && density[c as usize] >= sim.epsilon {
            continue;
        }
        for t in 0..sim.tries {
            let h = hash(sim.seed, frame.frame, 5, k * sim.tries + t);
            let q = clo
                + UVec3::new(
                    below(next(h, 0), ext.x),
                    below(next(h, 1), ext.y),
                    below(next(h, 2), ext.z),
                );
            if density[g.index(q)] >= sim.epsilon {
                let u = Vec3::new(u01(next(h, 3)), u01(next(h, 4)), u01(next(h, 5)));
                positions[i] = (g.origin + (q.as_vec3() + u) * g.cell).extend(0.0);
                prev_vel[i] = Vec4::ZERO;
                continue 'picks;
            }
        }
        misses[0] += 1;
    }
}

/// The CPU executor's redistribution.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    let all = s.all_markers();
    let mut bounds = [0u32; 6];
    let mut misses = [0u32];
    control_bounds(&sim, &s.counters, &s.control_pos, &mut bounds);
    redistribute(
        &sim,
        fp,
        &all,
        &s.counters,
        &s.control_density,
        &bounds,
        &mut s.marker_pos,
        &mut s.marker_vel,
        &mut misses,
    );
    s.misses = misses[0];
}

// ---- GPU host ----

kernel! {
    /// `wgsl/redistribute/control_bounds.wgsl`: one thread per control particle.
    pub struct BoundsBinds("redistribute/control_bounds.wgsl", "wisp.control_bounds", WORKGROUP) {
        sim, counters, ctrl_pos, bounds
    }
}

kernel! {
    /// `wgsl/redistribute/redistribute.wgsl`: one thread per pick, per marker range.
    pub struct RedistributeBinds("redistribute/redistribute.wgsl", "wisp.redistribute", WORKGROUP) {
        sim, frame, rp, counters, density, bounds, positions, prev_vel, misses
    }
}

pub const KERNELS: &[Kernel] = &[BoundsBinds::KERNEL, RedistributeBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub bounds: wgpu::ComputePipeline,
    pub redistribute: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            bounds: BoundsBinds::KERNEL.pipeline(ctx)?,
            redistribute: RedistributeBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

#[derive(Debug)]
pub struct RedistributeGpu {
    bounds: wgpu::Buffer,
    bounds_bg: wgpu::BindGroup,
    ranges: Vec<wgpu::BindGroup>,
    n: u32,
}

impl RedistributeGpu {
    /// `control_density` is the blurred control density.
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, control_density: &wgpu::Buffer) -> Result<Self> {
        let bounds = ctx.storage_buffer("redistribute.bounds", 32)?;
        let bounds_bg = BoundsBinds {
            sim: whole(&core.sim_u),
            counters: whole(&core.counters),
            ctrl_pos: whole(&core.control_pos),
            bounds: whole(&bounds),
        }
        .bind(ctx, &p.bounds);
        let ranges = core
            .ranges
            .iter()
            .map(|r| {
                RedistributeBinds {
                    sim: whole(&core.sim_u),
                    frame: whole(&core.frame_u),
                    rp: whole(&r.uniform),
                    counters: whole(&core.counters),
                    density: whole(control_density),
                    bounds: whole(&bounds),
                    positions: core.marker_pos_range(r),
                    prev_vel: core.marker_vel_range(r),
                    misses: whole(&core.misses),
                }
                .bind(ctx, &p.redistribute)
            })
            .collect();
        Ok(RedistributeGpu {
            bounds,
            bounds_bg,
            ranges,
            n: core.sim.n_controls,
        })
    }

    /// The bounds, then the picks (the frame's start cleared the misses).
    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder, fp: &FrameParams) {
        enc.clear_buffer(&self.bounds, 0, None);
        BoundsBinds::KERNEL.dispatch(enc, &p.bounds, &self.bounds_bg, self.n as usize);
        for bg in &self.ranges {
            RedistributeBinds::KERNEL.dispatch(enc, &p.redistribute, bg, fp.redistribute_count as usize);
        }
    }
}
