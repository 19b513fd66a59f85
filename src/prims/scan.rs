//! Exclusive prefix sum of u32 (wrapping), in place, reduce-then-scan.
//! Kernels: `wgsl/prims/scan_reduce.wgsl`, `wgsl/prims/scan_down.wgsl`.
//!
//! Each level reduces blocks of [`BLOCK`] elements to partial sums; the partials
//! are scanned recursively (the same two kernels); then each block is scanned
//! and offset. One dispatch per phase, no waiting between workgroups, no
//! subgroup operations: portable to lavapipe. Data larger than one storage
//! binding is processed in ranges, so the length is bounded by buffer size
//! (2^26 elements and beyond), not by the binding limit.

use super::{groups, Primitives, WORKGROUP as WG};
use crate::error::{Result, WispError};
use crate::gpu::{dispatch, range, whole, GpuContext};
use crate::split::SplitBuffer;

/// Threads per workgroup of both scan kernels.
pub const WORKGROUP: u32 = WG;
/// Elements each thread handles.
pub const ITEMS: u32 = 8;
/// Elements per workgroup.
pub const BLOCK: u32 = WORKGROUP * ITEMS;

/// Mirrors WGSL `struct ScanParams` (scan_reduce.wgsl and scan_down.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct ScanParams {
    #[align(16)]
    /// Elements in this range of the data.
    pub n: u32,
    /// Index of the range's first block among all the level's partials.
    pub block_base: u32,
}

/// Twin of `scan_reduce.wgsl`: block sums of one range into `partials`.
pub fn scan_reduce(params: &ScanParams, data: &[u32], partials: &mut [u32]) {
    let n = params.n as usize;
    for (b, chunk) in data[..n].chunks(BLOCK as usize).enumerate() {
        // Per-thread sums then a tree: wrapping addition is associative, so the
        // plain sum is the same bits.
        partials[params.block_base as usize + b] = chunk.iter().fold(0u32, |a, &x| a.wrapping_add(x));
    }
}

/// Twin of `scan_down.wgsl`: scan each block of one range and add its offset.
pub fn scan_down(params: &ScanParams, data: &mut [u32], offsets: &[u32]) {
    let n = params.n as usize;
    for (b, chunk) in data[..n].chunks_mut(BLOCK as usize).enumerate() {
        let mut acc = offsets[params.block_base as usize + b];
        for x in chunk {
            let v = *x;
            *x = acc;
            acc = acc.wrapping_add(v);
        }
    }
}

/// The whole scan on the CPU through the same levels as the GPU plan; returns the total.
pub fn exclusive_scan(data: &mut [u32]) -> u32 {
    let n = data.len();
    if n == 0 {
        return 0;
    }
    let nb = n.div_ceil(BLOCK as usize);
    let mut partials = vec![0u32; nb];
    let params = ScanParams {
        n: n as u32,
        block_base: 0,
    };
    scan_reduce(&params, data, &mut partials);
    let total = if nb == 1 {
        let t = partials[0];
        partials[0] = 0;
        t
    } else {
        exclusive_scan(&mut partials)
    };
    scan_down(&params, data, &partials);
    total
}

#[derive(Debug)]
struct Level {
    partials: wgpu::Buffer,
    /// (reduce bind group, down bind group, workgroups) per range of the data.
    ranges: Vec<(wgpu::BindGroup, wgpu::BindGroup, u32)>,
}

/// An in-place exclusive scan of the first `n` u32 of a caller's buffer.
#[derive(Debug)]
pub struct ScanPlan {
    /// Elements scanned.
    pub n: u64,
    /// The sum of all `n` elements (wrapping), one u32.
    pub total: wgpu::Buffer,
    levels: Vec<Level>,
}

impl ScanPlan {
    /// The scan of the first `n` u32 of `data` (at most 2³² − 1, and within
    /// the buffer).
    pub fn new(p: &Primitives, data: &wgpu::Buffer, n: u64) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("ScanPlan::new", || {
            if n > u32::MAX as u64 || n * 4 > data.size() {
                return Err(WispError::TooLarge {
                    what: "scan length (elements)".into(),
                    needed: n,
                    limit: (data.size() / 4).min(u32::MAX as u64),
                });
            }
            let split = SplitBuffer::wrap(&ctx, "wisp.scan", data, 4, n, BLOCK as u64)?;
            Self::build(p, &split)
        })
    }

    /// Scan every element of a split buffer as one sequence; its pieces (all
    /// but the last) must be whole scan blocks.
    pub fn split(p: &Primitives, data: &SplitBuffer) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("ScanPlan::split", || Self::build(p, data))
    }

    fn build(p: &Primitives, data: &SplitBuffer) -> Result<Self> {
        let ctx = &p.ctx;
        let n = data.len();
        if n > u32::MAX as u64 || data.elem() != 4 || (data.n_pieces() > 1 && data.piece_len() % BLOCK as u64 != 0) {
            return Err(WispError::invalid(
                "scan data",
                data.label(),
                "at most 2^32 u32 in pieces of whole scan blocks",
            ));
        }
        let total = ctx.storage_buffer("wisp.scan.total", 4)?;
        let mut levels = Vec::new();
        if n == 0 {
            return Ok(ScanPlan { n, total, levels });
        }
        // Level 0 runs over the caller's pieces; the partials of each level
        // are one buffer, scanned in binding ranges by the next level.
        let level0: Vec<_> = data
            .pieces()
            .filter(|pc| pc.len > 0)
            .map(|pc| (data.binding(pc.first, pc.len), pc.first, pc.len))
            .collect();
        let mut nb = n.div_ceil(BLOCK as u64);
        levels.push(Self::level(p, level0, nb)?);
        while nb > 1 {
            let below = levels.last().map(|l: &Level| l.partials.clone()).expect("a level");
            let len = nb;
            nb = len.div_ceil(BLOCK as u64);
            let ranges: Vec<_> = block_ranges(ctx, len)
                .into_iter()
                .map(|(first, count)| (range(&below, first * 4, count * 4), first, count))
                .collect();
            levels.push(Self::level(p, ranges, nb)?);
        }
        Ok(ScanPlan { n, total, levels })
    }

    /// One level: reduce and down-sweep bind groups per (binding, first, count)
    /// range of its data, into `n_blocks` partials.
    fn level(p: &Primitives, ranges: Vec<(wgpu::BufferBinding<'_>, u64, u64)>, n_blocks: u64) -> Result<Level> {
        let ctx = &p.ctx;
        let partials = ctx.storage_buffer("wisp.scan.partials", n_blocks * 4)?;
        let ranges = ranges
            .into_iter()
            .map(|(binding, first, count)| {
                let params = ScanParams {
                    n: count as u32,
                    block_base: (first / BLOCK as u64) as u32,
                };
                let u = ctx.uniform("wisp.scan.params", &params);
                let r = ctx.bind(
                    "wisp.scan_reduce",
                    &p.scan_reduce,
                    &[whole(&u), binding.clone(), whole(&partials)],
                );
                let d = ctx.bind("wisp.scan_down", &p.scan_down, &[whole(&u), binding, whole(&partials)]);
                (r, d, groups(count as usize, BLOCK))
            })
            .collect();
        Ok(Level { partials, ranges })
    }

    /// Record the scan: every level's reduce, the total, then the
    /// down-sweeps from the top level back.
    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        let Some(top) = self.levels.last() else {
            enc.clear_buffer(&self.total, 0, None);
            return;
        };
        for level in &self.levels {
            for (r, _, g) in &level.ranges {
                dispatch(enc, "wisp.scan_reduce", &p.scan_reduce, r, *g, None);
            }
        }
        // The top level has one block: its sum is the total and its offset is zero.
        enc.copy_buffer_to_buffer(&top.partials, 0, &self.total, 0, 4);
        enc.clear_buffer(&top.partials, 0, Some(4));
        for level in self.levels.iter().rev() {
            for (_, d, g) in &level.ranges {
                dispatch(enc, "wisp.scan_down", &p.scan_down, d, *g, None);
            }
        }
    }
}

/// Ranges (first, count) of at most one storage binding each, in whole blocks.
fn block_ranges(ctx: &GpuContext, n: u64) -> Vec<(u64, u64)> {
    ctx.binding_ranges(n, 4, BLOCK as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twin_matches_a_plain_scan() {
        for n in [0usize, 1, 2, 2047, 2048, 2049, 100_000, (BLOCK * BLOCK + 5) as usize] {
            let mut s = crate::rng::Stream::new(n as u32, 0);
            let orig: Vec<u32> = (0..n).map(|_| s.next_u32()).collect();
            let mut d = orig.clone();
            let total = exclusive_scan(&mut d);
            let mut acc = 0u32;
            for i in 0..n {
                assert_eq!(d[i], acc, "n={n} i={i}");
                acc = acc.wrapping_add(orig[i]);
            }
            assert_eq!(total, acc);
        }
    }
}
