//! A particle count grown (or set) by a scan's total, capped: one thread.
//! `counters[slot] = min(cap, (add ? counters[slot] : 0) + total)`. Used after
//! every scan-based append or compaction (control placement, vortex spawning
//! and removal). Kernel: `wgsl/prims/count_add.wgsl`.

use crate::gpu::whole;
use crate::kernel::kernel;

/// Mirrors WGSL `struct CountParams` (wgsl/prims/count_add.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct CountParams {
    #[align(16)]
    /// The counter updated (index into `counters`).
    pub slot: u32,
    /// The most it may hold.
    pub cap: u32,
    /// Non-zero: add the total to the counter; zero: set it to the total.
    pub add: u32,
}

/// Twin of `count_add.wgsl`.
pub fn count_add(cp: &CountParams, total: &[u32], counters: &mut [u32]) {
    let base = if cp.add != 0 { counters[cp.slot as usize] } else { 0 };
    counters[cp.slot as usize] = cp.cap.min(base + total[0]);
}

kernel! {
    /// `wgsl/prims/count_add.wgsl`: one thread.
    pub struct CountAddBinds("prims/count_add.wgsl", "wisp.count_add", 1) {
        cp, total, counters
    }
}

/// Bind `count_add` for a count uniform, a scan total and the counters.
pub fn bind(
    p: &super::Primitives,
    cp: &wgpu::Buffer,
    total: &wgpu::Buffer,
    counters: &wgpu::Buffer,
) -> wgpu::BindGroup {
    CountAddBinds {
        cp: whole(cp),
        total: whole(total),
        counters: whole(counters),
    }
    .bind(&p.ctx, &p.count_add)
}

/// Record the one-thread update.
pub fn record(p: &super::Primitives, enc: &mut wgpu::CommandEncoder, bg: &wgpu::BindGroup) {
    CountAddBinds::KERNEL.dispatch(enc, &p.count_add, bg, 1);
}
