//! Stage **depth sort** (paper §7.1): every marker's camera depth as a
//! fixed-point key (farthest first; unemitted slots, which are NaN, last), then the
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
use crate::sim::core::MarkerRange;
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
pub fn depth_keys(r: &RenderParams, positions: &[Vec4], keys: &mut [u32], order: &mut [u32]) {
    for i in 0..r.n_markers as usize {
        (keys[i], order[i]) = depth_key(r, positions, i);
    }
}

/// One marker of [`depth_keys`]: the kernel's thread.
fn depth_key(r: &RenderParams, positions: &[Vec4], i: usize) -> (u32, u32) {
    let p = positions[i].truncate();
    let key = if !p.is_finite() {
        u32::MAX
    } else {
        depth_key_bits(!((idot(render_q(r, p), r.cam_f) + (1 << 29)) as u32), r.depth_bits)
    };
    (key, i as u32)
}

/// A live marker's 32-bit key cut to `bits` (WGSL `depth_keys`): below 32,
/// the top `bits` of its 30 varying bits (the depth plus 2^29 lies in
/// (2^28, 3·2^28), so a live key's top two bits are always set). The dead
/// markers' u32::MAX is then the largest `bits`-bit key too, and no live key
/// reaches it.
pub fn depth_key_bits(key: u32, bits: u32) -> u32 {
    if bits >= 32 {
        key
    } else {
        (key & 0x3fff_ffff) >> (30 - bits.min(30))
    }
}

/// [`depth_keys`] on every core (the same keys).
pub fn depth_keys_par(r: &RenderParams, positions: &[Vec4], keys: &mut [u32], order: &mut [u32]) {
    use rayon::prelude::*;
    const BLOCK: usize = 16_384;
    let n = r.n_markers as usize;
    keys[..n]
        .par_chunks_mut(BLOCK)
        .zip(order[..n].par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(b, (k, o))| {
            for (j, (k, o)) in k.iter_mut().zip(o).enumerate() {
                (*k, *o) = depth_key(r, positions, b * BLOCK + j);
            }
        });
}

/// The CPU executor's depth sort, in the scratch allocated with the render
/// state: keys, then the stable sort (the twin's radix sort on `depth_bits`
/// bits, or on every core the sort of (key, index) pairs, which gives the same
/// order: live keys fit in `depth_bits` bits and the unemitted slots'
/// u32::MAX sorts last either way).
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let parallel = s.parallel;
    if let Some(r) = &mut s.render {
        if parallel {
            depth_keys_par(&r.rp, &s.marker_pos, &mut r.keys, &mut r.order);
            crate::prims::sort::sort_indexed_par(&mut r.keys, &mut r.order);
        } else {
            let pieces = SortPieces::one(r.rp.n_markers);
            depth_keys(&r.rp, &s.marker_pos, &mut r.keys, &mut r.order);
            radix_sort_with(&mut r.keys, Some(&mut r.order), r.rp.depth_bits, pieces, &mut r.sort);
        }
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/render/depth_keys.wgsl`: one thread per marker slot of a range.
    pub struct DepthKeysBinds("render/depth_keys.wgsl", "wisp.depth_keys", WORKGROUP) {
        rp, range, positions, keys, order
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
        let sort = SortPlan::split(pr, &keys, Some(&order), rp.n_markers, rp.depth_bits)?;
        let ranges = ranges
            .iter()
            .map(|r| {
                let bg = DepthKeysBinds {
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

    /// Device bytes of the sort's own scratch.
    pub fn scratch_bytes(&self) -> u64 {
        self.sort.scratch_bytes()
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in &self.ranges {
            DepthKeysBinds::KERNEL.dispatch(enc, &p.depth_keys, bg, *len as usize);
        }
        self.sort.record(pr, enc);
    }
}
