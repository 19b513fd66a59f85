//! Stage **correspondence** (paper §4.3, Algorithm 1): each control particle i
//! has a target π(i), initially a random permutation; each frame C_opt swap
//! proposals, and a pair (i, j) swaps targets when that lowers
//! |c_i − t_π(i)|² + |c_j − t_π(j)|². Proposals come in conflict-free
//! batches: pair m of a batch is (perm(2m), perm(2m+1)) under a keyed
//! bijection that changes every batch, so no particle is in two pairs and no
//! atomics are needed. With `control.swap_pairs = "near"`, three batches in
//! four instead pair control particles close along a Morton curve of their
//! positions (ranks k and k + d of the curve order, sorted once a frame by the
//! radix sort), which the accuracy report compares with the exact optimum.
//! The test compares squared distances of fixed-point positions (integers),
//! and the pairs come from integer keys and hashes, so the GPU and the twin
//! reach the same assignment bit for bit.
//!
//! Kernels `wgsl/correspondence/{near_keys,swap}.wgsl` and the radix sort;
//! twins [`near_keys`], [`swap`]; host [`CorrespondenceGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::sort::{radix_sort, SortPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::rng::{hash, next};
use crate::scene::SwapPairs;
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::{below, dist2_q, permute, quantize, v3};
use glam::Vec4;

/// Mirrors WGSL `struct SwapParams` (swap.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct SwapParams {
    #[align(16)]
    pub pairs: u32,
    pub batch: u32,
    /// 1 when the scene proposes near pairs (`control.swap_pairs = "near"`).
    pub near: u32,
}

/// Swap batches of one frame: (pairs, batch) for `swaps` proposals over N
/// slots, uniform pairs (the paper's).
pub fn swap_batches(n_controls: u32, swaps: u32) -> Vec<SwapParams> {
    swap_batches_for(n_controls, swaps, SwapPairs::Uniform)
}

/// [`swap_batches`] for the scene's `swap_pairs`.
pub fn swap_batches_for(n_controls: u32, swaps: u32, pairs_from: SwapPairs) -> Vec<SwapParams> {
    let max_pairs = n_controls / 2;
    if max_pairs == 0 {
        return Vec::new();
    }
    let mut out = Vec::new();
    let mut left = swaps;
    let mut batch = 0;
    while left > 0 {
        let pairs = left.min(max_pairs);
        out.push(SwapParams {
            pairs,
            batch,
            near: (pairs_from == SwapPairs::Near) as u32,
        });
        left -= pairs;
        batch += 1;
    }
    out
}

/// The initial correspondence: a random permutation of the targets
/// (Fisher-Yates on the shared hash), identical on both backends.
pub fn initial_assignment(seed: u32, n: u32) -> Vec<u32> {
    let mut a: Vec<u32> = (0..n).collect();
    for i in (1..n as usize).rev() {
        let h = crate::rng::hash(seed, 0, crate::rng::stage::SWAPS, i as u32);
        let j = ((h as u64 * (i as u64 + 1)) >> 32) as usize;
        a.swap(i, j);
    }
    a
}

// ---- CPU twin ----

/// Twin of `near_keys.wgsl`: Morton keys of the live control particles (dead
/// ones u32::MAX, so they sort last) and their indices.
pub fn near_keys(sim: &SimParams, counters: &[u32], ctrl_pos: &[Vec4], keys: &mut [u32], vals: &mut [u32]) {
    let live = counters[0].min(sim.n_controls) as usize;
    for i in 0..sim.n_controls as usize {
        keys[i] = if i < live {
            super::target_switch::morton(sim, v3(ctrl_pos[i]))
        } else {
            u32::MAX
        };
        vals[i] = i as u32;
    }
}

/// The control particles in Morton order (near swap pairs): [`near_keys`],
/// then the radix sort, as the GPU host records them.
pub fn near_order(sim: &SimParams, counters: &[u32], ctrl_pos: &[Vec4]) -> Vec<u32> {
    let n = sim.n_controls as usize;
    let (mut keys, mut vals) = (vec![0u32; n], vec![0u32; n]);
    near_keys(sim, counters, ctrl_pos, &mut keys, &mut vals);
    radix_sort(&mut keys, Some(&mut vals), 32);
    vals
}

/// The pair thread `m` of batch `sp` proposes, or None (past the live
/// particles): the kernel's pair choice, uniform or near.
pub fn pair(
    sim: &SimParams,
    frame: &FrameParams,
    sp: &SwapParams,
    count: u32,
    order: &[u32],
    m: u32,
) -> Option<(u32, u32)> {
    let n = sim.n_controls;
    let key = hash(sim.seed, frame.frame, 4, sp.batch);
    let (i, j) = if sp.near != 0 && below(next(key, 8), 4) != 0 {
        let k = below(next(key, 9), 6);
        let d = (1 << k) + below(next(key, 10), 1 << k);
        let o = below(next(key, 11), 2 * d);
        let s = permute(m, n / 2, next(key, 12));
        let a = o + 2 * d * (s / d) + s % d;
        if a + d >= count {
            return None;
        }
        (order[a as usize], order[(a + d) as usize])
    } else {
        (permute(2 * m, n, key), permute(2 * m + 1, n, key))
    };
    (i < count && j < count).then_some((i, j))
}

/// Twin of `swap.wgsl`; `order` is read by near batches only.
#[allow(clippy::too_many_arguments)]
pub fn swap(
    sim: &SimParams,
    frame: &FrameParams,
    sp: &SwapParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    order: &[u32],
    assign: &mut [u32],
) {
    let g = sim.grid();
    let s = sim.quant_scale;
    for m in 0..sp.pairs {
        let Some((i, j)) = pair(sim, frame, sp, counters[0], order, m) else {
            continue;
        };
        let (i, j) = (i as usize, j as usize);
        let a = quantize(&g, s, v3(ctrl_pos[i]));
        let b = quantize(&g, s, v3(ctrl_pos[j]));
        let (pa, pb) = (assign[i], assign[j]);
        let ta = quantize(&g, s, v3(targets[pa as usize]));
        let tb = quantize(&g, s, v3(targets[pb as usize]));
        let d_old = dist2_q(a, ta) + dist2_q(b, tb);
        let d_new = dist2_q(a, tb) + dist2_q(b, ta);
        if d_new < d_old {
            assign[i] = pb;
            assign[j] = pa;
        }
    }
}

/// The CPU executor's correspondence: the curve order (near pairs), then the
/// same batches, in order.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let order = match s.swaps.first() {
        Some(sp) if sp.near != 0 => near_order(&s.sim, &s.counters, &s.control_pos),
        _ => Vec::new(),
    };
    for sp in &s.swaps {
        swap(
            &s.sim,
            fp,
            sp,
            &s.counters,
            &s.control_pos,
            &s.target_world,
            &order,
            &mut s.assignment,
        );
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/correspondence/near_keys.wgsl`: one thread per control slot (near pairs only).
    pub struct NearKeysBinds("correspondence/near_keys.wgsl", "wisp.near_keys", WORKGROUP) {
        sim, counters, ctrl_pos, keys, vals
    }
}

kernel! {
    /// `wgsl/correspondence/swap.wgsl`: one thread per proposed pair of a batch.
    pub struct SwapBinds("correspondence/swap.wgsl", "wisp.swap", WORKGROUP) {
        sim, frame, sp, counters, ctrl_pos, targets, order, assign
    }
}

pub const KERNELS: &[Kernel] = &[NearKeysBinds::KERNEL, SwapBinds::KERNEL];
/// The primitives near pairs record (the curve order's radix sort).
pub const PRIM_KERNELS: &[&str] = &["prims/radix_histogram.wgsl", "prims/radix_scatter.wgsl"];

#[derive(Debug)]
pub struct Pipelines {
    pub near_keys: wgpu::ComputePipeline,
    pub swap: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            near_keys: NearKeysBinds::KERNEL.pipeline(ctx)?,
            swap: SwapBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Near pairs: the keys' bind group and the sort that leaves the curve order in `vals`.
#[derive(Debug)]
struct NearGpu {
    keys_bg: wgpu::BindGroup,
    sort: SortPlan,
}

/// One bind group per swap batch of the frame (and, for near pairs, the
/// curve order recorded before them).
#[derive(Debug)]
pub struct CorrespondenceGpu {
    near: Option<NearGpu>,
    batches: Vec<(u32, wgpu::BindGroup)>,
    n: u32,
}

impl CorrespondenceGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        core: &Core,
        swaps: u32,
        pairs_from: SwapPairs,
    ) -> Result<Self> {
        let n = core.sim.n_controls;
        // Uniform batches never read `order`: a one-word stand-in is bound.
        let words = if pairs_from == SwapPairs::Near { n.max(1) } else { 1 };
        let order = ctx.storage_buffer("correspondence.order", words as u64 * 4)?;
        let near = match pairs_from {
            SwapPairs::Uniform => None,
            SwapPairs::Near => {
                let keys = ctx.storage_buffer("correspondence.keys", n.max(1) as u64 * 4)?;
                let keys_bg = NearKeysBinds {
                    sim: whole(&core.sim_u),
                    counters: whole(&core.counters),
                    ctrl_pos: whole(&core.control_pos),
                    keys: whole(&keys),
                    vals: whole(&order),
                }
                .bind(ctx, &p.near_keys);
                let sort = SortPlan::new(pr, &keys, Some(&order), n, 32)?;
                Some(NearGpu { keys_bg, sort })
            }
        };
        let batches = swap_batches_for(n, swaps, pairs_from)
            .iter()
            .map(|s| {
                let su = ctx.uniform("wisp.swap.batch", s);
                let bg = SwapBinds {
                    sim: whole(&core.sim_u),
                    frame: whole(&core.frame_u),
                    sp: whole(&su),
                    counters: whole(&core.counters),
                    ctrl_pos: whole(&core.control_pos),
                    targets: whole(&core.target_world),
                    order: whole(&order),
                    assign: whole(&core.assignment),
                }
                .bind(ctx, &p.swap);
                (s.pairs, bg)
            })
            .collect();
        Ok(CorrespondenceGpu { near, batches, n })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        if let Some(nr) = &self.near {
            NearKeysBinds::KERNEL.dispatch(enc, &p.near_keys, &nr.keys_bg, self.n as usize);
            nr.sort.record(pr, enc);
        }
        for (pairs, bg) in &self.batches {
            SwapBinds::KERNEL.dispatch(enc, &p.swap, bg, *pairs as usize);
        }
    }
}
