//! The statistics a frame reports (not a stage of the frame: run only when the
//! caller asks for stats): per-workgroup partial sums over the markers
//! (inside the target, NaN, |SDF|, speed) and the control particles (the
//! correspondence energy Σ|c − t_π(c)|²), reduced on the host.
//!
//! Kernels `wgsl/stats/{marker_stats,control_stats}.wgsl`; twins
//! [`marker_stats`], [`control_stats`], [`sdf_sample`]; host [`StatsGpu`].

use super::vortices::vortex_stats;
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::grid::Grid;
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, RangeParams, SimParams, TARGET_MESH};
use crate::sim::shared::v3;
use crate::sim::FrameStats;
use crate::twin;
use glam::{UVec3, Vec3, Vec4};

// ---- CPU twins ----

/// WGSL `sdf_sample` (marker_stats.wgsl): trilinear in the SDF grid at p
/// clamped to the cell centres, plus the distance from p to the clamped point.
pub fn sdf_sample(g: &Grid, sdf: &[f32], p: Vec3) -> f32 {
    let lo = g.cell_centre(UVec3::ZERO);
    let hi = g.cell_centre(g.dims - UVec3::ONE);
    let q = p.clamp(lo, hi);
    let u = (q - g.origin) * g.inv_cell() - Vec3::splat(0.5);
    let top = (g.dims - UVec3::ONE).as_vec3();
    let b = crate::grid::floor3(u).min((top - Vec3::ONE).max(Vec3::ZERO));
    let f = (u - b).clamp(Vec3::ZERO, Vec3::ONE);
    let base = b.as_uvec3();
    let mut s = 0.0f32;
    for k in 0..8u32 {
        let o = UVec3::new(k & 1, (k >> 1) & 1, (k >> 2) & 1);
        let c = (base + o).min(g.dims - UVec3::ONE);
        let w = Vec3::select(o.cmpeq(UVec3::ONE), f, Vec3::ONE - f);
        s += sdf[g.index(c)] * (w.x * w.y * w.z);
    }
    s + (p - q).length()
}

/// Twin of `marker_stats.wgsl` over one range: one partial per 256 markers.
#[allow(clippy::too_many_arguments)]
pub fn marker_stats(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    positions: &[Vec4],
    prev_vel: &[Vec4],
    partials: &mut [Vec4],
    sdf: &[f32],
) {
    let groups = rp.len.div_ceil(256);
    for wg in 0..groups {
        let mut acc = Vec4::ZERO;
        for lid in 0..256 {
            let i = wg * 256 + lid;
            if i < rp.len && positions[i as usize].w.is_finite() {
                let p = positions[i as usize].truncate();
                acc += if p.is_finite() {
                    let d = if frame.target.kind == TARGET_MESH {
                        sdf_sample(&sim.grid(), sdf, p)
                    } else {
                        frame.target.sdf(p)
                    };
                    Vec4::new(
                        if d < sim.grid.cell { 1.0 } else { 0.0 },
                        0.0,
                        d.abs(),
                        prev_vel[i as usize].truncate().length(),
                    )
                } else {
                    Vec4::new(0.0, 1.0, 0.0, 0.0)
                };
            }
        }
        partials[(rp.group_base + wg) as usize] = acc;
    }
}

/// Twin of `control_stats.wgsl`.
pub fn control_stats(
    sim: &SimParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    assign: &[u32],
    partials: &mut [Vec4],
) {
    let groups = sim.n_controls.div_ceil(256);
    for wg in 0..groups {
        let mut acc = Vec4::ZERO;
        for lid in 0..256 {
            let i = wg * 256 + lid;
            if i < counters[0] {
                let d = v3(ctrl_pos[i as usize]) - v3(targets[assign[i as usize] as usize]);
                acc += Vec4::new(d.dot(d), 1.0, v3(ctrl_pos[i as usize]).length(), 0.0);
            }
        }
        partials[wg as usize] = acc;
    }
}

/// Reduce the per-workgroup partials both backends produce.
pub fn summarise(
    fp: &FrameParams,
    marker_partials: &[Vec4],
    control_partials: &[Vec4],
    controls: u32,
    misses: u32,
) -> FrameStats {
    let mut m = [0f64; 4];
    for p in marker_partials {
        for (a, v) in m.iter_mut().zip(p.to_array()) {
            *a += v as f64;
        }
    }
    let energy: f64 = control_partials.iter().map(|p| p.x as f64).sum();
    let live = (fp.n_emitted as f64 - m[1]).max(0.0);
    FrameStats {
        frame: fp.frame,
        backend: "",
        markers: fp.n_emitted,
        controls,
        energy,
        inside_fraction: if fp.n_emitted > 0 {
            m[0] / fp.n_emitted as f64
        } else {
            0.0
        },
        mean_abs_sdf: if live > 0.0 { m[2] / live } else { 0.0 },
        nan_count: m[1] as u64,
        redistribute_misses: misses,
        mean_marker_speed: if live > 0.0 { m[3] / live } else { 0.0 },
        vortices: None,
        mean_vorticity: None,
        vortex_energy: None,
        splat_overflows: None,
        vortex_clamped: None,
        inside_colliders: None,
        collider_pushed: None,
        collider_pushed_controls: None,
        stage_ms: Default::default(),
    }
}

/// Fill the vortex fields from counters [controls, vortices, overflows, clamped].
pub fn add_vortex_stats(s: &mut FrameStats, counters: &[u32], omega: &[Vec4], energy_partials: &[f32], cell: f32) {
    let (n, mean, e) = vortex_stats(counters, omega, energy_partials, cell);
    s.vortices = Some(n);
    s.mean_vorticity = Some(mean);
    s.vortex_energy = Some(e);
    s.splat_overflows = Some(counters[2]);
    s.vortex_clamped = Some(counters[3]);
}

/// The collider counts of the frame ([markers stopped or pushed, markers
/// inside, controls stopped or pushed, vortices]; see `colliders::collide`).
pub fn add_collider_stats(s: &mut FrameStats, counts: &[u32]) {
    s.inside_colliders = Some(counts[1]);
    s.collider_pushed = Some(counts[0]);
    s.collider_pushed_controls = Some(counts[2]);
}

// ---- GPU host ----

kernel! {
    /// `wgsl/stats/marker_stats.wgsl`: one thread per marker of a range.
    pub struct MarkerStatsBinds("stats/marker_stats.wgsl", "wisp.marker_stats", WORKGROUP) {
        sim, frame, rp, positions, prev_vel, partials, sdf
    }
}

kernel! {
    /// `wgsl/stats/control_stats.wgsl`: one thread per control slot.
    pub struct ControlStatsBinds("stats/control_stats.wgsl", "wisp.control_stats", WORKGROUP) {
        sim, counters, ctrl_pos, targets, assign, partials
    }
}

pub const KERNELS: &[Kernel] = &[MarkerStatsBinds::KERNEL, ControlStatsBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub markers: wgpu::ComputePipeline,
    pub controls: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            markers: MarkerStatsBinds::KERNEL.pipeline(ctx)?,
            controls: ControlStatsBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

#[derive(Debug)]
pub struct StatsGpu {
    marker_partials: wgpu::Buffer,
    control_partials: wgpu::Buffer,
    ranges: Vec<(u32, wgpu::BindGroup)>,
    control_bg: wgpu::BindGroup,
    n_markers: u32,
    n_controls: u32,
}

impl StatsGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core) -> Result<Self> {
        let (m, n) = (core.sim.n_markers, core.sim.n_controls);
        let max_groups = m.div_ceil(WORKGROUP) as u64 + 8;
        let marker_partials = ctx.storage_buffer("stats.marker_partials", max_groups * 16)?;
        let control_partials = ctx.storage_buffer("stats.control_partials", n.div_ceil(WORKGROUP) as u64 * 16)?;
        let ranges = core
            .ranges
            .iter()
            .map(|r| {
                let bg = MarkerStatsBinds {
                    sim: whole(&core.sim_u),
                    frame: whole(&core.frame_u),
                    rp: whole(&r.uniform),
                    positions: core.marker_pos_range(r),
                    prev_vel: core.marker_vel_range(r),
                    partials: whole(&marker_partials),
                    sdf: whole(&core.sdf),
                }
                .bind(ctx, &p.markers);
                (r.rp.len, bg)
            })
            .collect();
        let control_bg = ControlStatsBinds {
            sim: whole(&core.sim_u),
            counters: whole(&core.counters),
            ctrl_pos: whole(&core.control_pos),
            targets: whole(&core.target_world),
            assign: whole(&core.assignment),
            partials: whole(&control_partials),
        }
        .bind(ctx, &p.controls);
        Ok(StatsGpu {
            marker_partials,
            control_partials,
            ranges,
            control_bg,
            n_markers: m,
            n_controls: n,
        })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in &self.ranges {
            MarkerStatsBinds::KERNEL.dispatch(enc, &p.markers, bg, *len as usize);
        }
        ControlStatsBinds::KERNEL.dispatch(enc, &p.controls, &self.control_bg, self.n_controls as usize);
    }

    /// What [`StatsGpu::read`] reads, as (buffer, bytes), for a readback that
    /// does not wait.
    pub fn partial_buffers(&self) -> [(&wgpu::Buffer, u64); 2] {
        [
            (&self.marker_partials, self.n_markers.div_ceil(WORKGROUP) as u64 * 16),
            (&self.control_partials, self.n_controls.div_ceil(WORKGROUP) as u64 * 16),
        ]
    }

    /// (marker partials, control partials), after [`StatsGpu::record`] was submitted.
    pub fn read(&self, ctx: &GpuContext) -> Result<(Vec<Vec4>, Vec<Vec4>)> {
        Ok((
            twin::read(ctx, &self.marker_partials, self.n_markers.div_ceil(WORKGROUP) as usize)?,
            twin::read(
                ctx,
                &self.control_partials,
                self.n_controls.div_ceil(WORKGROUP) as usize,
            )?,
        ))
    }
}
