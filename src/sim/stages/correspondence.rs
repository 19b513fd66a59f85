//! Stage **correspondence** (paper §4.3, Algorithm 1): each control particle i
//! has a target π(i), initially a random permutation; each frame C_opt swap
//! proposals, and a pair (i, j) swaps targets when that lowers
//! |c_i − t_π(i)|² + |c_j − t_π(j)|². Proposals come in conflict-free
//! batches: pair m of a batch is (perm(2m), perm(2m+1)) under a keyed
//! bijection that changes every batch, so no particle is in two pairs and no
//! atomics are needed. The test compares squared distances of fixed-point
//! positions (integers), so the GPU and the twin reach the same assignment
//! bit for bit.
//!
//! Kernel `wgsl/correspondence/swap.wgsl`; twin [`swap`]; host
//! [`CorrespondenceGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::hash;
use crate::sim::gpu::Core;
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::{dist2_q, permute, quantize, v3};
use glam::Vec4;

/// Mirrors WGSL `struct SwapParams` (swap.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SwapParams {
    pub pairs: u32,
    pub batch: u32,
    pub _pad: [u32; 2],
}

/// Swap batches of one frame: (pairs, batch) for `swaps` proposals over N slots.
pub fn swap_batches(n_controls: u32, swaps: u32) -> Vec<SwapParams> {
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
            _pad: [0; 2],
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

/// Twin of `swap.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn swap(
    sim: &SimParams,
    frame: &FrameParams,
    sp: &SwapParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    assign: &mut [u32],
) {
    let n = sim.n_controls;
    let key = hash(sim.seed, frame.frame, 4, sp.batch);
    let g = sim.grid();
    let s = sim.quant_scale;
    for m in 0..sp.pairs {
        let i = permute(2 * m, n, key) as usize;
        let j = permute(2 * m + 1, n, key) as usize;
        let count = counters[0] as usize;
        if i >= count || j >= count {
            continue;
        }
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

/// The CPU executor's correspondence: the same batches, in order.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    for sp in &s.swaps {
        swap(
            &s.sim,
            fp,
            sp,
            &s.counters,
            &s.control_pos,
            &s.target_world,
            &mut s.assignment,
        );
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/correspondence/swap.wgsl`: one thread per proposed pair of a batch.
    pub struct SwapBinds("correspondence/swap.wgsl", "wisp.swap", WORKGROUP) {
        sim, frame, sp, counters, ctrl_pos, targets, assign
    }
}

pub const KERNELS: &[Kernel] = &[SwapBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub swap: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            swap: SwapBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// One bind group per swap batch of the frame.
#[derive(Debug)]
pub struct CorrespondenceGpu {
    batches: Vec<(u32, wgpu::BindGroup)>,
}

impl CorrespondenceGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, swaps: u32) -> Self {
        let batches = swap_batches(core.sim.n_controls, swaps)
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
                    assign: whole(&core.assignment),
                }
                .bind(ctx, &p.swap);
                (s.pairs, bg)
            })
            .collect();
        CorrespondenceGpu { batches }
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (pairs, bg) in &self.batches {
            SwapBinds::KERNEL.dispatch(enc, &p.swap, bg, *pairs as usize);
        }
    }
}
