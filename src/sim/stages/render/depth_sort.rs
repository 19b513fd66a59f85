//! Stage **depth sort** (paper §7.1): every marker's camera depth as a
//! fixed-point key (farthest first; not-yet-emitted markers last), then the
//! portable radix sort of (key, marker index) pairs, so compositing draws back
//! to front. Exact: the GPU order equals the twin's.
//!
//! Kernel `wgsl/render/depth_keys.wgsl` and the radix sort; twin
//! [`depth_keys`] (then `prims::sort::radix_sort`); host [`DepthSortGpu`].

use super::{idot, render_q, Pipelines, RenderInputs, RenderParams};
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::sort::{radix_sort_with, SortPieces, SortPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::sim::gpu::MarkerRange;
use crate::sim::params::FrameParams;
use crate::split::{Layout, SplitBuffer};
use glam::Vec4;

pub const PRIM_KERNELS: &[&str] = &[
    "prims/radix_histogram.wgsl",
    "prims/scan_reduce.wgsl",
    "prims/scan_down.wgsl",
    "prims/radix_scatter.wgsl",
];

// ---- CPU twin ----

/// Twin of `depth_keys.wgsl`.
pub fn depth_keys(frame: &FrameParams, r: &RenderParams, positions: &[Vec4], keys: &mut [u32], order: &mut [u32]) {
    for i in 0..r.n_markers as usize {
        let p = positions[i].truncate();
        order[i] = i as u32;
        keys[i] = if i as u32 >= frame.n_emitted || !p.is_finite() {
            u32::MAX
        } else {
            !((idot(render_q(r, p), r.cam_f) + (1 << 29)) as u32)
        };
    }
}

/// The CPU executor's depth sort (in the scratch allocated with the render state).
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    if let Some(r) = &mut s.render {
        let pieces = SortPieces::one(r.rp.n_markers);
        depth_keys(fp, &r.rp, &s.marker_pos, &mut r.keys, &mut r.order);
        radix_sort_with(&mut r.keys, Some(&mut r.order), 32, pieces, &mut r.sort);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/render/depth_keys.wgsl`: one thread per marker slot of a range.
    pub struct DepthKeysBinds("render/depth_keys.wgsl", "wisp.depth_keys", WORKGROUP) {
        frame, rp, range, positions, keys, order
    }
}

pub const KERNELS: &[Kernel] = &[DepthKeysBinds::KERNEL];

#[derive(Debug)]
pub struct DepthSortGpu {
    /// Depth keys, sorted after the sort; then free until the next frame's
    /// depth keys (the compositor's gather window uses them in between).
    pub keys: SplitBuffer,
    /// Marker indices, back to front after the sort.
    pub order: SplitBuffer,
    sort: SortPlan,
    ranges: Vec<(u32, wgpu::BindGroup)>,
}

impl DepthSortGpu {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        inp: &RenderInputs<'_>,
        layout: &Layout,
        ranges: &[MarkerRange],
        rp: &RenderParams,
        ru: &wgpu::Buffer,
    ) -> Result<Self> {
        let keys = layout.buffer(ctx, "render.depth_keys", 4)?;
        let order = layout.buffer(ctx, "render.order", 4)?;
        let sort = SortPlan::split(pr, &keys, Some(&order), rp.n_markers, 32)?;
        let ranges = ranges
            .iter()
            .map(|r| {
                let bg = DepthKeysBinds {
                    frame: whole(inp.frame_uniform),
                    rp: whole(ru),
                    range: whole(&r.uniform),
                    positions: r.of(inp.positions),
                    keys: r.of(&keys),
                    order: r.of(&order),
                }
                .bind(ctx, &p.depth_keys);
                (r.rp.len, bg)
            })
            .collect();
        Ok(DepthSortGpu {
            keys,
            order,
            sort,
            ranges,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in &self.ranges {
            DepthKeysBinds::KERNEL.dispatch(enc, &p.depth_keys, bg, *len as usize);
        }
        self.sort.record(pr, enc);
    }
}
