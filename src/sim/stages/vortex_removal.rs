//! Stage **vortex removal** (paper §5.5; scenes with `[turbulence]` only),
//! after advection: vortices that left the smoke (marker density below
//! `remove_density`) or faded (|ω| below `remove_magnitude`) are dropped by a
//! scan-based compaction, so the count stays bounded and the live vortices
//! stay a prefix.
//!
//! Kernels `wgsl/vortex_removal/{vortex_keep,vortex_compact}.wgsl`, the scan
//! and `count_add` primitives; twins [`vortex_keep`], [`vortex_compact`]; host
//! [`RemovalGpu`].

use super::vortices::{vortex_count, VortexCpu, VortexGpu, VortexParams};
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::count::{self, count_add};
use crate::prims::scan::{exclusive_scan, ScanPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::sim::core::Core;
use crate::sim::params::SimParams;
use glam::Vec4;

pub const PRIM_KERNELS: &[&str] = &["prims/scan_reduce.wgsl", "prims/scan_down.wgsl", "prims/count_add.wgsl"];

// ---- CPU twins ----

/// Twin of `vortex_keep.wgsl`.
pub fn vortex_keep(
    sim: &SimParams,
    vp: &VortexParams,
    counters: &[u32],
    marker_density: &[f32],
    vpos: &[Vec4],
    vomega: &[Vec4],
    flags: &mut [u32],
) {
    let g = sim.grid();
    for i in 0..vp.capacity as usize {
        let mut keep = false;
        if i < counters[1] as usize {
            let c = g.cell_of(vpos[i].truncate());
            let w = vomega[i].truncate();
            keep = (c as usize) < g.n_cells()
                && marker_density[c as usize] >= vp.remove_density
                && w.is_finite()
                && w.length() >= vp.remove_magnitude;
        }
        flags[i] = keep as u32;
    }
}

/// Twin of `vortex_compact.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn vortex_compact(
    vp: &VortexParams,
    offsets: &[u32],
    total: &[u32],
    vpos: &[Vec4],
    vomega: &[Vec4],
    vprev: &[Vec4],
    out_pos: &mut [Vec4],
    out_omega: &mut [Vec4],
    out_prev: &mut [Vec4],
) {
    let n = vp.capacity as usize;
    for i in 0..n {
        let next = if i + 1 < n { offsets[i + 1] } else { total[0] };
        if offsets[i] < next {
            let d = offsets[i] as usize;
            out_pos[d] = vpos[i];
            out_omega[d] = vomega[i];
            out_prev[d] = vprev[i];
        }
        if i as u32 >= total[0] {
            out_pos[i] = Vec4::splat(f32::NAN);
            out_omega[i] = Vec4::ZERO;
            out_prev[i] = Vec4::ZERO;
        }
    }
}

impl VortexCpu {
    /// Keep flags, scan, compaction, count (the GPU's [`RemovalGpu::record`]).
    pub fn removal(&mut self, sim: &SimParams, marker_density: &[f32], counters: &mut [u32; 4]) {
        let vp = self.vp;
        let cap = vp.capacity as usize;
        let mut flags = vec![0u32; cap];
        vortex_keep(sim, &vp, counters, marker_density, &self.pos, &self.omega, &mut flags);
        let mut offsets = flags;
        let total = exclusive_scan(&mut offsets);
        let (mut op, mut ow, mut ov) = (vec![Vec4::ZERO; cap], vec![Vec4::ZERO; cap], vec![Vec4::ZERO; cap]);
        vortex_compact(
            &vp,
            &offsets,
            &[total],
            &self.pos,
            &self.omega,
            &self.prev,
            &mut op,
            &mut ow,
            &mut ov,
        );
        count_add(&vortex_count(&vp, false), &[total], counters);
        self.pos = op;
        self.omega = ow;
        self.prev = ov;
    }
}

/// The CPU executor's vortex removal.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let sim = s.sim;
    if let Some(v) = &mut s.vortex {
        v.removal(&sim, &s.marker_density, &mut s.counters);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/vortex_removal/vortex_keep.wgsl`: one thread per vortex slot.
    pub struct KeepBinds("vortex_removal/vortex_keep.wgsl", "wisp.vortex_keep", WORKGROUP) {
        sim, vp, counters, marker_density, vpos, vomega, flags
    }
}

kernel! {
    /// `wgsl/vortex_removal/vortex_compact.wgsl`: one thread per vortex slot.
    pub struct CompactBinds("vortex_removal/vortex_compact.wgsl", "wisp.vortex_compact", WORKGROUP) {
        vp, offsets, total, vpos, vomega, vprev, out_pos, out_omega, out_prev
    }
}

pub const KERNELS: &[Kernel] = &[KeepBinds::KERNEL, CompactBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub keep: wgpu::ComputePipeline,
    pub compact: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            keep: KeepBinds::KERNEL.pipeline(ctx)?,
            compact: CompactBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Keep flags, their scan, the compacted copies and the count on the device.
#[derive(Debug)]
pub struct RemovalGpu {
    keep_flags: wgpu::Buffer,
    keep_offsets: wgpu::Buffer,
    keep_scan: ScanPlan,
    out: [wgpu::Buffer; 3],
    live: [wgpu::Buffer; 3],
    bg_keep: wgpu::BindGroup,
    bg_compact: wgpu::BindGroup,
    bg_count: wgpu::BindGroup,
    cap: u32,
}

impl RemovalGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        core: &Core,
        v: &VortexGpu,
        marker_density: &wgpu::Buffer,
    ) -> Result<Self> {
        let cap = v.vp.capacity as u64;
        let sb = |l: &str, b: u64| ctx.storage_buffer(l, b);
        let out = [
            sb("vortex.compact_pos", cap * 16)?,
            sb("vortex.compact_omega", cap * 16)?,
            sb("vortex.compact_prev", cap * 16)?,
        ];
        let keep_flags = sb("vortex.keep_flags", cap * 4)?;
        let keep_offsets = sb("vortex.keep_offsets", cap * 4)?;
        let keep_scan = ScanPlan::new(pr, &keep_offsets, cap)?;
        let bg_keep = KeepBinds {
            sim: whole(&core.sim_u),
            vp: whole(&v.vp_u),
            counters: whole(&core.counters),
            marker_density: whole(marker_density),
            vpos: whole(&v.pos),
            vomega: whole(&v.omega),
            flags: whole(&keep_flags),
        }
        .bind(ctx, &p.keep);
        let bg_compact = CompactBinds {
            vp: whole(&v.vp_u),
            offsets: whole(&keep_offsets),
            total: whole(&keep_scan.total),
            vpos: whole(&v.pos),
            vomega: whole(&v.omega),
            vprev: whole(&v.prev),
            out_pos: whole(&out[0]),
            out_omega: whole(&out[1]),
            out_prev: whole(&out[2]),
        }
        .bind(ctx, &p.compact);
        let cset = ctx.uniform("wisp.vortex.count_set", &vortex_count(&v.vp, false));
        let bg_count = count::bind(pr, &cset, &keep_scan.total, &core.counters);
        Ok(RemovalGpu {
            keep_flags,
            keep_offsets,
            keep_scan,
            out,
            live: [v.pos.clone(), v.omega.clone(), v.prev.clone()],
            bg_keep,
            bg_compact,
            bg_count,
            cap: v.vp.capacity,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        let n = self.cap as usize;
        KeepBinds::KERNEL.dispatch(enc, &p.keep, &self.bg_keep, n);
        enc.copy_buffer_to_buffer(&self.keep_flags, 0, &self.keep_offsets, 0, self.keep_flags.size());
        self.keep_scan.record(pr, enc);
        CompactBinds::KERNEL.dispatch(enc, &p.compact, &self.bg_compact, n);
        count::record(pr, enc, &self.bg_count);
        for (src, dst) in self.out.iter().zip(&self.live) {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, dst.size());
        }
    }
}
