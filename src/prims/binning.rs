//! Binning: particles → cell keys → stable radix sort → each cell's range of
//! sorted particles. The structure behind the Shepard gather and the vortex
//! neighbour search. Kernels: `wgsl/prims/bin_keys.wgsl`, the sort, `wgsl/prims/bin_ranges.wgsl`.

use super::sort::{bits_for, SortPlan};
use super::{groups, Primitives, WORKGROUP};
use crate::error::Result;
use crate::gpu::{dispatch, range, whole};
use crate::grid::{Grid, GridGpu};
use glam::Vec4;

/// Mirrors WGSL `struct BinParams` (wgsl/prims/bin_keys.wgsl).
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct BinParams {
    /// The grid binned on.
    pub grid: GridGpu,
    /// Particles to bin.
    pub n: u32,
}

/// Mirrors WGSL `struct RangeParams` (wgsl/prims/bin_ranges.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct RangeParams {
    #[align(16)]
    /// Sorted keys.
    pub n: u32,
    /// Cells of the grid (keys at or above it are outside and skipped).
    pub n_cells: u32,
}

/// Twin of `bin_keys.wgsl`.
pub fn bin_keys(params: &BinParams, grid: &Grid, points: &[Vec4], keys: &mut [u32], values: &mut [u32]) {
    for i in 0..params.n as usize {
        keys[i] = grid.cell_of(points[i].truncate());
        values[i] = i as u32;
    }
}

/// Twin of `bin_ranges.wgsl`: `ranges[2c..2c+2] = [start, end)`; the caller zeroes it.
pub fn bin_ranges(params: &RangeParams, keys: &[u32], ranges: &mut [u32]) {
    let n = params.n as usize;
    for i in 0..n {
        let k = keys[i];
        if k >= params.n_cells {
            continue;
        }
        if i == 0 || keys[i - 1] != k {
            ranges[2 * k as usize] = i as u32;
        }
        if i + 1 == n || keys[i + 1] != k {
            ranges[2 * k as usize + 1] = i as u32 + 1;
        }
    }
}

/// The result of binning on the CPU.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Bins {
    /// Cell key of each sorted particle (`n_cells` for those outside).
    pub keys: Vec<u32>,
    /// Original index of each sorted particle.
    pub order: Vec<u32>,
    /// `[start, end)` of each cell in sorted order, interleaved.
    pub ranges: Vec<u32>,
}

/// The whole binning on the CPU through the same kernels' twins.
pub fn bin(grid: &Grid, points: &[Vec4]) -> Bins {
    let n = points.len();
    let n_cells = grid.n_cells() as u32;
    let mut keys = vec![0u32; n];
    let mut order = vec![0u32; n];
    bin_keys(
        &BinParams {
            grid: grid.gpu(),
            n: n as u32,
        },
        grid,
        points,
        &mut keys,
        &mut order,
    );
    super::sort::radix_sort(&mut keys, Some(&mut order), bits_for(n_cells));
    let mut ranges = vec![0u32; 2 * n_cells as usize];
    bin_ranges(&RangeParams { n: n as u32, n_cells }, &keys, &mut ranges);
    Bins { keys, order, ranges }
}

/// Binning of the first `n` points (vec4, xyz) of a caller's buffer on `grid`.
#[derive(Debug)]
pub struct BinPlan {
    /// The grid binned on.
    pub grid: Grid,
    /// Points binned (the first `n` of the buffer).
    pub n: u32,
    /// Sorted cell keys (u32 each).
    pub keys: wgpu::Buffer,
    /// Original particle index of each sorted slot (u32 each).
    pub order: wgpu::Buffer,
    /// Per cell `[start, end)` into the sorted order (2 × u32 each).
    pub ranges: wgpu::Buffer,
    keys_bg: wgpu::BindGroup,
    ranges_bg: wgpu::BindGroup,
    sort: SortPlan,
}

impl BinPlan {
    /// Allocate the keys, order, ranges and sort for binning the first `n`
    /// points of `points` on `grid`.
    pub fn new(p: &Primitives, grid: &Grid, points: &wgpu::Buffer, n: u32) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("BinPlan::new", || Self::build(p, grid, points, n))
    }

    fn build(p: &Primitives, grid: &Grid, points: &wgpu::Buffer, n: u32) -> Result<Self> {
        let ctx = &p.ctx;
        let n_cells = grid.n_cells() as u32;
        let keys = ctx.storage_buffer("wisp.bin.keys", n as u64 * 4)?;
        let order = ctx.storage_buffer("wisp.bin.order", n as u64 * 4)?;
        let ranges = ctx.storage_buffer("wisp.bin.ranges", n_cells as u64 * 8)?;
        let kp = ctx.uniform("wisp.bin_keys.params", &BinParams { grid: grid.gpu(), n });
        let pts = range(points, 0, (n as u64 * 16).max(16).min(points.size()));
        let keys_bg = ctx.bind(
            "wisp.bin_keys",
            &p.bin_keys,
            &[whole(&kp), pts, whole(&keys), whole(&order)],
        );
        let rp = ctx.uniform("wisp.bin_ranges.params", &RangeParams { n, n_cells });
        let ranges_bg = ctx.bind(
            "wisp.bin_ranges",
            &p.bin_ranges,
            &[whole(&rp), whole(&keys), whole(&ranges)],
        );
        // Keys run up to n_cells (the "outside" key), so sort on just those bits.
        let sort = SortPlan::new(p, &keys, Some(&order), n, bits_for(n_cells))?;
        Ok(BinPlan {
            grid: *grid,
            n,
            keys,
            order,
            ranges,
            keys_bg,
            ranges_bg,
            sort,
        })
    }

    /// Record the binning: keys, the sort, then the ranges (cleared first).
    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        let g = groups(self.n as usize, WORKGROUP);
        dispatch(enc, "wisp.bin_keys", &p.bin_keys, &self.keys_bg, g, None);
        self.sort.record(p, enc);
        enc.clear_buffer(&self.ranges, 0, None);
        dispatch(enc, "wisp.bin_ranges", &p.bin_ranges, &self.ranges_bg, g, None);
    }
}
