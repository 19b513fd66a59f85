//! Stage **target switch** (scenes with more than one target; on the frame a
//! later target takes over, after its sampling): the correspondence restarts
//! from where the control particles are instead of carrying a permutation that
//! is random with respect to the new samples. Controls and new targets get
//! 30-bit Morton keys of their fixed-point positions, both are radix-sorted,
//! and the k-th live control in curve order gets the target of rank
//! ⌊k·N/L⌋ (the rest go to the not-yet-placed controls): a bijection, exact
//! in 32-bit integer steps, so the GPU and the twin agree bit for bit.
//!
//! Kernels `wgsl/target_switch/{switch_keys,switch_assign}.wgsl` and the radix
//! sort; twins [`switch_keys`], [`switch_assign`]; host [`SwitchGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::sort::{radix_sort, SortPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::sim::core::Core;
use crate::sim::params::{SimParams, QUANT_BITS};
use crate::sim::shared::{quantize, v3};
use glam::{UVec3, Vec3, Vec4};

// ---- CPU twins ----

/// WGSL `spread3`: the low 10 bits of x to every third bit.
pub fn spread3(x: u32) -> u32 {
    let mut x = x & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

/// WGSL `morton` (switch_keys.wgsl): 30-bit Morton key of a fixed-point position.
pub fn morton(sim: &SimParams, p: Vec3) -> u32 {
    let q = quantize(&sim.grid(), sim.quant_scale, p).as_uvec3() >> (QUANT_BITS - 10);
    let c = q.min(UVec3::splat(1023));
    spread3(c.x) | (spread3(c.y) << 1) | (spread3(c.z) << 2)
}

/// Twin of `switch_keys.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn switch_keys(
    sim: &SimParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    ckeys: &mut [u32],
    cvals: &mut [u32],
    tkeys: &mut [u32],
    tvals: &mut [u32],
) {
    let live = counters[0].min(sim.n_controls) as usize;
    for i in 0..sim.n_controls as usize {
        ckeys[i] = if i < live {
            morton(sim, v3(ctrl_pos[i]))
        } else {
            u32::MAX
        };
        cvals[i] = i as u32;
        tkeys[i] = morton(sim, v3(targets[i]));
        tvals[i] = i as u32;
    }
}

/// WGSL `mul_div` (switch_assign.wgsl): floor(a b / n) and the remainder,
/// in 32-bit steps exactly as the kernel does them (a, b, n < 2^20).
pub fn mul_div(a: u32, b: u32, n: u32) -> (u32, u32) {
    let x = a * (b >> 10);
    let (qa, ra) = (x / n, x % n);
    let y = (ra << 10) + a * (b & 1023);
    ((qa << 10) + y / n, y % n)
}

/// Twin of `switch_assign.wgsl`.
pub fn switch_assign(sim: &SimParams, counters: &[u32], cvals: &[u32], tvals: &[u32], assign: &mut [u32]) {
    let n = sim.n_controls;
    let live = counters[0].min(n);
    for r in 0..n {
        let mut c = r;
        if live > 0 {
            let (q, rem) = mul_div(r, live, n);
            let k = q + (rem != 0) as u32;
            c = if k < live && mul_div(k, n, live).0 == r {
                k
            } else {
                live + (r - k)
            };
        }
        assign[cvals[c as usize] as usize] = tvals[r as usize];
    }
}

/// The CPU executor's switch.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let sim = s.sim;
    let n = sim.n_controls as usize;
    let (mut ck, mut cv, mut tk, mut tv) = (vec![0u32; n], vec![0u32; n], vec![0u32; n], vec![0u32; n]);
    switch_keys(
        &sim,
        &s.counters,
        &s.control_pos,
        &s.target_world,
        &mut ck,
        &mut cv,
        &mut tk,
        &mut tv,
    );
    radix_sort(&mut ck, Some(&mut cv), 32);
    radix_sort(&mut tk, Some(&mut tv), 32);
    switch_assign(&sim, &s.counters, &cv, &tv, &mut s.assignment);
}

// ---- GPU host ----

kernel! {
    /// `wgsl/target_switch/switch_keys.wgsl`: one thread per control/target slot.
    pub struct KeysBinds("target_switch/switch_keys.wgsl", "wisp.switch_keys", WORKGROUP) {
        sim, counters, ctrl_pos, targets, ckeys, cvals, tkeys, tvals
    }
}

kernel! {
    /// `wgsl/target_switch/switch_assign.wgsl`: one thread per target rank.
    pub struct AssignBinds("target_switch/switch_assign.wgsl", "wisp.switch_assign", WORKGROUP) {
        sim, counters, cvals, tvals, assign
    }
}

pub const KERNELS: &[Kernel] = &[KeysBinds::KERNEL, AssignBinds::KERNEL];
pub const PRIM_KERNELS: &[&str] = &["prims/radix_histogram.wgsl", "prims/radix_scatter.wgsl"];

#[derive(Debug)]
pub struct Pipelines {
    pub keys: wgpu::ComputePipeline,
    pub assign: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            keys: KeysBinds::KERNEL.pipeline(ctx)?,
            assign: AssignBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Keys, two sorts and the rank matching on the device.
#[derive(Debug)]
pub struct SwitchGpu {
    keys_bg: wgpu::BindGroup,
    csort: SortPlan,
    tsort: SortPlan,
    assign_bg: wgpu::BindGroup,
    n: u32,
}

impl SwitchGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, pr: &Primitives, core: &Core) -> Result<Self> {
        let n = core.sim.n_controls;
        let b = |l: &str| ctx.storage_buffer(l, n as u64 * 4);
        let (ck, cv, tk, tv) = (
            b("switch.control_keys")?,
            b("switch.control_order")?,
            b("switch.target_keys")?,
            b("switch.target_order")?,
        );
        let keys_bg = KeysBinds {
            sim: whole(&core.sim_u),
            counters: whole(&core.counters),
            ctrl_pos: whole(&core.control_pos),
            targets: whole(&core.target_world),
            ckeys: whole(&ck),
            cvals: whole(&cv),
            tkeys: whole(&tk),
            tvals: whole(&tv),
        }
        .bind(ctx, &p.keys);
        let csort = SortPlan::new(pr, &ck, Some(&cv), n, 32)?;
        let tsort = SortPlan::new(pr, &tk, Some(&tv), n, 32)?;
        let assign_bg = AssignBinds {
            sim: whole(&core.sim_u),
            counters: whole(&core.counters),
            cvals: whole(&cv),
            tvals: whole(&tv),
            assign: whole(&core.assignment),
        }
        .bind(ctx, &p.assign);
        Ok(SwitchGpu {
            keys_bg,
            csort,
            tsort,
            assign_bg,
            n,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        KeysBinds::KERNEL.dispatch(enc, &p.keys, &self.keys_bg, self.n as usize);
        self.csort.record(pr, enc);
        self.tsort.record(pr, enc);
        AssignBinds::KERNEL.dispatch(enc, &p.assign, &self.assign_bg, self.n as usize);
    }
}
