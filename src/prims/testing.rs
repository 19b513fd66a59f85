//! Kernels that exist to prove shared WGSL against its Rust twin: the random
//! hash and the grid's trilinear sampling and cell lookup.

use super::{groups, Primitives, WORKGROUP};
use crate::error::Result;
use crate::gpu::{dispatch, whole};
use crate::grid::{Grid, GridGpu};
use crate::rng;
use crate::twin;
use glam::Vec4;

/// Mirrors WGSL `struct RngParams` (wgsl/prims/rng_fill.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct RngParams {
    #[align(16)]
    pub seed: u32,
    pub n: u32,
}

/// Twin of `rng_fill.wgsl`; buffers in binding order.
pub fn rng_fill(params: &RngParams, hashes: &mut [u32], nexts: &mut [u32], unit: &mut [f32]) {
    for i in 0..params.n {
        let h = rng::hash(
            params.seed.wrapping_add(i >> 20),
            i >> 12,
            i & 15,
            i.wrapping_mul(0x9e37_79b1),
        );
        hashes[i as usize] = h;
        nexts[i as usize] = rng::next(h, i & 7);
        unit[i as usize] = rng::u01(h);
    }
}

/// Run `rng_fill.wgsl` on `n` counters; outputs poisoned first.
pub fn rng_fill_gpu(p: &Primitives, seed: u32, n: u32) -> Result<(Vec<u32>, Vec<u32>, Vec<f32>)> {
    let ctx = &p.ctx;
    let params = RngParams { seed, n };
    let u = ctx.uniform("rng.params", &params);
    let bytes = n as u64 * 4;
    let h = ctx.storage_buffer("rng.hashes", bytes)?;
    let x = ctx.storage_buffer("rng.nexts", bytes)?;
    let f = ctx.storage_buffer("rng.unit", bytes)?;
    for b in [&h, &x, &f] {
        twin::poison(ctx, b);
    }
    let bg = ctx.bind("rng_fill", &p.rng_fill, &[whole(&u), whole(&h), whole(&x), whole(&f)]);
    let mut enc = ctx.encoder("wisp.rng_fill");
    dispatch(
        &mut enc,
        "wisp.rng_fill",
        &p.rng_fill,
        &bg,
        groups(n as usize, WORKGROUP),
        None,
    );
    ctx.submit_and_wait(enc)?;
    Ok((
        twin::read(ctx, &h, n as usize)?,
        twin::read(ctx, &x, n as usize)?,
        twin::read(ctx, &f, n as usize)?,
    ))
}

/// Mirrors WGSL `struct SampleParams` (wgsl/prims/grid_sample.wgsl).
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct SampleParams {
    pub grid: GridGpu,
    pub n: u32,
}

/// Twin of `grid_sample.wgsl`; buffers in binding order.
pub fn grid_sample(grid: &Grid, points: &[Vec4], values: &[f32], samples: &mut [f32], cells: &mut [u32]) {
    for (i, p) in points.iter().enumerate() {
        samples[i] = grid.sample(values, p.truncate());
        cells[i] = grid.cell_of(p.truncate());
    }
}

/// Run `grid_sample.wgsl`; outputs poisoned first.
pub fn grid_sample_gpu(p: &Primitives, grid: &Grid, points: &[Vec4], values: &[f32]) -> Result<(Vec<f32>, Vec<u32>)> {
    let ctx = &p.ctx;
    let n = points.len();
    let params = SampleParams {
        grid: grid.gpu(),
        n: n as u32,
    };
    let u = ctx.uniform("sample.params", &params);
    let pts = twin::upload(ctx, "sample.points", points)?;
    let vals = twin::upload(ctx, "sample.values", values)?;
    let s = ctx.storage_buffer("sample.out", n as u64 * 4)?;
    let c = ctx.storage_buffer("sample.cells", n as u64 * 4)?;
    twin::poison(ctx, &s);
    twin::poison(ctx, &c);
    let bg = ctx.bind(
        "grid_sample",
        &p.grid_sample,
        &[whole(&u), whole(&pts), whole(&vals), whole(&s), whole(&c)],
    );
    let mut enc = ctx.encoder("wisp.grid_sample");
    dispatch(
        &mut enc,
        "wisp.grid_sample",
        &p.grid_sample,
        &bg,
        groups(n, WORKGROUP),
        None,
    );
    ctx.submit_and_wait(enc)?;
    Ok((twin::read(ctx, &s, n)?, twin::read(ctx, &c, n)?))
}
