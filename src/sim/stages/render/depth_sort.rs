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
use crate::prims::sort::{radix_sort, SortPlan};
use crate::prims::{Primitives, WORKGROUP};
use glam::Vec4;

pub const PRIM_KERNELS: &[&str] = &["prims/radix_histogram.wgsl", "prims/radix_scatter.wgsl"];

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

/// The CPU executor's depth sort: keys, then the stable sort (the twin's
/// radix sort on `depth_bits` bits, or on every core the sort of (key, index)
/// pairs, which gives the same order: live keys fit in `depth_bits` bits and
/// the unemitted slots' u32::MAX sorts last either way).
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let parallel = s.parallel;
    if let Some(r) = &mut s.render {
        let m = r.rp.n_markers as usize;
        let mut keys = vec![0u32; m];
        r.order.clear();
        r.order.resize(m, 0);
        if parallel {
            depth_keys_par(&r.rp, &s.marker_pos, &mut keys, &mut r.order);
            crate::prims::sort::sort_indexed_par(&mut keys, &mut r.order);
        } else {
            depth_keys(&r.rp, &s.marker_pos, &mut keys, &mut r.order);
            radix_sort(&mut keys, Some(&mut r.order), r.rp.depth_bits);
        }
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/render/depth_keys.wgsl`: one thread per marker slot.
    pub struct DepthKeysBinds("render/depth_keys.wgsl", "wisp.depth_keys", WORKGROUP) {
        rp, positions, keys, order
    }
}

pub const KERNELS: &[Kernel] = &[DepthKeysBinds::KERNEL];

#[derive(Debug)]
pub struct DepthSortGpu {
    pub keys: wgpu::Buffer,
    /// Marker indices, back to front after the sort.
    pub order: wgpu::Buffer,
    sort: SortPlan,
    bg: wgpu::BindGroup,
    n_markers: u32,
}

impl DepthSortGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        inp: &RenderInputs<'_>,
        rp: &RenderParams,
        ru: &wgpu::Buffer,
    ) -> Result<Self> {
        let n = rp.n_markers as u64;
        let keys = ctx.storage_buffer("render.depth_keys", n * 4)?;
        let order = ctx.storage_buffer("render.order", n * 4)?;
        let sort = SortPlan::new(pr, &keys, Some(&order), rp.n_markers, rp.depth_bits)?;
        let bg = DepthKeysBinds {
            rp: whole(ru),
            positions: whole(inp.positions),
            keys: whole(&keys),
            order: whole(&order),
        }
        .bind(ctx, &p.depth_keys);
        Ok(DepthSortGpu {
            keys,
            order,
            sort,
            bg,
            n_markers: rp.n_markers,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        DepthKeysBinds::KERNEL.dispatch(enc, &p.depth_keys, &self.bg, self.n_markers as usize);
        self.sort.record(pr, enc);
    }
}
