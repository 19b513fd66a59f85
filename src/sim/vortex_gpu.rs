//! The vortex layer on the GPU: built only for scenes with `[turbulence]`.

use super::params::{RangeParams, SimParams};
use super::vortex::{vortex_count, VortexParams};
use crate::error::Result;
use crate::gpu::{dispatch, whole, GpuContext};
use crate::prims::binning::BinPlan;
use crate::prims::scan::ScanPlan;
use crate::prims::{groups, Primitives, WORKGROUP};
use crate::twin;
use glam::Vec4;

#[derive(Debug)]
pub struct VortexPipelines {
    spawn: wgpu::ComputePipeline,
    commit: wgpu::ComputePipeline,
    count: wgpu::ComputePipeline,
    splat: wgpu::ComputePipeline,
    combine: wgpu::ComputePipeline,
    pse: wgpu::ComputePipeline,
    spin: wgpu::ComputePipeline,
    keep: wgpu::ComputePipeline,
    compact: wgpu::ComputePipeline,
}

impl VortexPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let p = |f: &str| ctx.compute_pipeline(f, &[]);
        Ok(VortexPipelines {
            spawn: p("vortex_spawn.wgsl")?,
            commit: p("vortex_commit.wgsl")?,
            count: p("count_add.wgsl")?,
            splat: p("vortex_splat.wgsl")?,
            combine: p("combine.wgsl")?,
            pse: p("vortex_pse.wgsl")?,
            spin: p("vortex_spin.wgsl")?,
            keep: p("vortex_keep.wgsl")?,
            compact: p("vortex_compact.wgsl")?,
        })
    }
}

/// The buffers the GPU simulation shares with the vortex layer.
pub struct Shared<'a> {
    pub sim: &'a SimParams,
    pub sim_uniform: &'a wgpu::Buffer,
    pub frame_uniform: &'a wgpu::Buffer,
    pub counters: &'a wgpu::Buffer,
    pub marker_density: &'a wgpu::Buffer,
    pub control_velocity: &'a wgpu::Buffer,
    pub combined: &'a wgpu::Buffer,
    pub advect: &'a wgpu::ComputePipeline,
}

#[derive(Debug)]
pub struct VortexGpu {
    pipes: VortexPipelines,
    pub vp: VortexParams,
    /// Vortex positions (xyz; w = has previous velocity), NaN past the count.
    pub pos: wgpu::Buffer,
    /// Vorticity ω (xyz) and radius σ (w).
    pub omega: wgpu::Buffer,
    pub prev: wgpu::Buffer,
    omega_tmp: wgpu::Buffer,
    out: [wgpu::Buffer; 3],
    /// Vortex velocity, 3 × i32 per cell, fixed point (2^vel_bits per cell/s).
    pub vgrid: wgpu::Buffer,
    /// ½|u_v|² per cell.
    pub energy: wgpu::Buffer,
    energy_partials: wgpu::Buffer,
    spawn_flags: wgpu::Buffer,
    spawn_offsets: wgpu::Buffer,
    spawn_scan: ScanPlan,
    keep_flags: wgpu::Buffer,
    keep_offsets: wgpu::Buffer,
    keep_scan: ScanPlan,
    bins: BinPlan,
    bg_spawn: wgpu::BindGroup,
    bg_commit: wgpu::BindGroup,
    bg_count_spawn: wgpu::BindGroup,
    bg_splat: wgpu::BindGroup,
    bg_combine: wgpu::BindGroup,
    bg_pse: wgpu::BindGroup,
    bg_spin: wgpu::BindGroup,
    bg_advect: wgpu::BindGroup,
    bg_keep: wgpu::BindGroup,
    bg_compact: wgpu::BindGroup,
    bg_count_compact: wgpu::BindGroup,
    cells: u32,
}

impl VortexGpu {
    pub fn new(ctx: &GpuContext, prims: &Primitives, vp: VortexParams, s: &Shared<'_>) -> Result<Self> {
        let pipes = VortexPipelines::new(ctx)?;
        let cap = vp.capacity as u64;
        let cells = s.sim.grid.n_cells as u64;
        let sb = |l: &str, b: u64| ctx.storage_buffer(l, b);
        let pos = sb("vortex.pos", cap * 16)?;
        crate::sim::gpu::fill_nan(ctx, &pos);
        let omega = sb("vortex.omega", cap * 16)?;
        let prev = sb("vortex.prev_vel", cap * 16)?;
        let omega_tmp = sb("vortex.omega_pse", cap * 16)?;
        let out = [
            sb("vortex.compact_pos", cap * 16)?,
            sb("vortex.compact_omega", cap * 16)?,
            sb("vortex.compact_prev", cap * 16)?,
        ];
        let vgrid = sb("grid.vortex_velocity", cells * 12)?;
        let energy = sb("grid.turbulent_energy", cells * 4)?;
        let energy_partials = sb("stats.energy_partials", cells.div_ceil(WORKGROUP as u64) * 4)?;
        let darts = vp.spawn_darts.max(1) as u64;
        let spawn_flags = sb("vortex.spawn_flags", darts * 4)?;
        let spawn_offsets = sb("vortex.spawn_offsets", darts * 4)?;
        let dart_pos = sb("vortex.dart_pos", darts * 16)?;
        let dart_omega = sb("vortex.dart_omega", darts * 16)?;
        let spawn_scan = ScanPlan::new(prims, &spawn_offsets, vp.spawn_darts as u64)?;
        let keep_flags = sb("vortex.keep_flags", cap * 4)?;
        let keep_offsets = sb("vortex.keep_offsets", cap * 4)?;
        let keep_scan = ScanPlan::new(prims, &keep_offsets, cap)?;
        let bins = BinPlan::new(prims, &vp.bins(), &pos, vp.capacity)?;
        let vpu = ctx.uniform("wisp.vortex", &vp);
        let b = |l: &str, p: &wgpu::ComputePipeline, e: &[&wgpu::Buffer]| {
            ctx.bind(l, p, &e.iter().map(|x| whole(x)).collect::<Vec<_>>())
        };
        let bg_spawn = b(
            "wisp.vortex_spawn",
            &pipes.spawn,
            &[
                s.sim_uniform,
                s.frame_uniform,
                &vpu,
                s.marker_density,
                &energy,
                s.counters,
                &spawn_flags,
                &dart_pos,
                &dart_omega,
            ],
        );
        let bg_commit = b(
            "wisp.vortex_commit",
            &pipes.commit,
            &[
                &vpu,
                &spawn_flags,
                &spawn_offsets,
                &dart_pos,
                &dart_omega,
                s.counters,
                &pos,
                &omega,
                &prev,
            ],
        );
        let cadd = ctx.uniform("wisp.vortex.count_add", &vortex_count(&vp, true));
        let cset = ctx.uniform("wisp.vortex.count_set", &vortex_count(&vp, false));
        let bg_count_spawn = b("wisp.count_add", &pipes.count, &[&cadd, &spawn_scan.total, s.counters]);
        let bg_count_compact = b("wisp.count_add", &pipes.count, &[&cset, &keep_scan.total, s.counters]);
        let bg_splat = b(
            "wisp.vortex_splat",
            &pipes.splat,
            &[s.sim_uniform, &vpu, s.counters, &pos, &omega, &vgrid],
        );
        let bg_combine = b(
            "wisp.combine",
            &pipes.combine,
            &[
                s.sim_uniform,
                &vpu,
                s.control_velocity,
                &vgrid,
                s.combined,
                &energy,
                &energy_partials,
            ],
        );
        let bg_pse = b(
            "wisp.vortex_pse",
            &pipes.pse,
            &[&vpu, s.counters, &bins.ranges, &bins.order, &pos, &omega, &omega_tmp],
        );
        let bg_spin = b(
            "wisp.vortex_spin",
            &pipes.spin,
            &[s.sim_uniform, &vpu, s.counters, s.combined, &pos, &omega],
        );
        let ru = ctx.uniform(
            "wisp.vortex.range",
            &RangeParams {
                first: 0,
                len: vp.capacity,
                _pad: 0,
                group_base: 0,
            },
        );
        let bg_advect = b("wisp.advect", s.advect, &[s.sim_uniform, &ru, s.combined, &pos, &prev]);
        let bg_keep = b(
            "wisp.vortex_keep",
            &pipes.keep,
            &[
                s.sim_uniform,
                &vpu,
                s.counters,
                s.marker_density,
                &pos,
                &omega,
                &keep_flags,
            ],
        );
        let bg_compact = b(
            "wisp.vortex_compact",
            &pipes.compact,
            &[
                &vpu,
                &keep_offsets,
                &keep_scan.total,
                &pos,
                &omega,
                &prev,
                &out[0],
                &out[1],
                &out[2],
            ],
        );
        Ok(VortexGpu {
            pipes,
            vp,
            pos,
            omega,
            prev,
            omega_tmp,
            out,
            vgrid,
            energy,
            energy_partials,
            spawn_flags,
            spawn_offsets,
            spawn_scan,
            keep_flags,
            keep_offsets,
            keep_scan,
            bins,
            bg_spawn,
            bg_commit,
            bg_count_spawn,
            bg_splat,
            bg_combine,
            bg_pse,
            bg_spin,
            bg_advect,
            bg_keep,
            bg_compact,
            bg_count_compact,
            cells: cells as u32,
        })
    }

    /// Spawn, splat, combine, exchange and spin: after the control velocity,
    /// before advection. Leaves the combined velocity in the shared grid.
    pub fn record_field(&self, prims: &Primitives, counters: &wgpu::Buffer, enc: &mut wgpu::CommandEncoder) {
        let p = &self.pipes;
        let cap = self.vp.capacity as usize;
        // Per-frame counts: splat overflows and clamped magnitudes.
        enc.clear_buffer(counters, 8, Some(8));
        if self.vp.spawn_darts > 0 {
            let g = groups(self.vp.spawn_darts as usize, WORKGROUP);
            dispatch(enc, "wisp.vortex_spawn", &p.spawn, &self.bg_spawn, g, None);
            enc.copy_buffer_to_buffer(&self.spawn_flags, 0, &self.spawn_offsets, 0, self.spawn_flags.size());
            self.spawn_scan.record(prims, enc);
            dispatch(enc, "wisp.vortex_commit", &p.commit, &self.bg_commit, g, None);
            dispatch(enc, "wisp.count_add", &p.count, &self.bg_count_spawn, 1, None);
        }
        enc.clear_buffer(&self.vgrid, 0, None);
        dispatch(
            enc,
            "wisp.vortex_splat",
            &p.splat,
            &self.bg_splat,
            groups(cap, WORKGROUP),
            None,
        );
        dispatch(
            enc,
            "wisp.combine",
            &p.combine,
            &self.bg_combine,
            groups(self.cells as usize, WORKGROUP),
            None,
        );
        self.bins.record(prims, enc);
        dispatch(
            enc,
            "wisp.vortex_pse",
            &p.pse,
            &self.bg_pse,
            groups(cap, WORKGROUP),
            None,
        );
        enc.copy_buffer_to_buffer(&self.omega_tmp, 0, &self.omega, 0, self.omega.size());
        dispatch(
            enc,
            "wisp.vortex_spin",
            &p.spin,
            &self.bg_spin,
            groups(cap, WORKGROUP),
            None,
        );
    }

    /// AB2 advection of the vortices on the combined grid (the markers' kernel).
    pub fn record_advect(&self, advect: &wgpu::ComputePipeline, enc: &mut wgpu::CommandEncoder) {
        dispatch(
            enc,
            "wisp.advect",
            advect,
            &self.bg_advect,
            groups(self.vp.capacity as usize, WORKGROUP),
            None,
        );
    }

    /// Remove vortices that left the smoke or faded, by scan-based compaction.
    pub fn record_removal(&self, prims: &Primitives, enc: &mut wgpu::CommandEncoder) {
        let p = &self.pipes;
        let g = groups(self.vp.capacity as usize, WORKGROUP);
        dispatch(enc, "wisp.vortex_keep", &p.keep, &self.bg_keep, g, None);
        enc.copy_buffer_to_buffer(&self.keep_flags, 0, &self.keep_offsets, 0, self.keep_flags.size());
        self.keep_scan.record(prims, enc);
        dispatch(enc, "wisp.vortex_compact", &p.compact, &self.bg_compact, g, None);
        dispatch(enc, "wisp.count_add", &p.count, &self.bg_count_compact, 1, None);
        for (src, dst) in self.out.iter().zip([&self.pos, &self.omega, &self.prev]) {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, dst.size());
        }
    }

    /// (vortex ω, energy partials) for the stats.
    pub fn read_stats(&self, ctx: &GpuContext) -> Result<(Vec<Vec4>, Vec<f32>)> {
        Ok((
            twin::read(ctx, &self.omega, self.vp.capacity as usize)?,
            twin::read(ctx, &self.energy_partials, self.cells.div_ceil(WORKGROUP) as usize)?,
        ))
    }
}
