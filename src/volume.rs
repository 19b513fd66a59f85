//! Volume export (`wisp run --export vdb`): the markers' density at the
//! export resolution, kept as the 8³ blocks that hold smoke, and written as an
//! OpenVDB file ([`crate::vdb`]).
//!
//! The density is the simulation's own marker-density kernel run on the
//! export grid: the fixed-point cloud-in-cell splat ([`SplatPlan`], exact on
//! both backends) and the separable tent blur ([`BlurPlan`]) of radius
//! `marker_radius`, in export voxels (rounded, 1 to 16). Then
//! `volume_blocks.wgsl` flags the blocks holding a non-zero value, a scan
//! numbers them, and `volume_gather.wgsl` packs just those blocks in OpenVDB's
//! leaf order, so only the smoke's blocks are read back. Each kernel has its
//! twin here; [`ActiveBlocks::from_dense`] runs the twins.
//!
//! **Scale.** A voxel's value is its marker count (after the blur) per cubic
//! world unit, divided by [`VolumeSpec::unit`]: the density of all the scene's
//! markers spread evenly through one eighth of the domain's volume, times
//! `[export] vdb_density_scale`. So 1.0 is "all the smoke in a box half the
//! domain's size on each axis"; a gathered shape reads about 1 to 3, which
//! Blender's default Principled Volume (density 1) shows as smoke that is
//! dense in its core and thin at its edges. Independent of the export
//! resolution and of the frame.

use glam::{UVec3, Vec3, Vec4};

use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::grid::{Grid, GridGpu};
use crate::prims::blur::{tent_blur_3d_fixed, BlurPlan};
use crate::prims::scan::{exclusive_scan, ScanPlan};
use crate::prims::splat::{self, SplatParams, SplatPlan, SplatScale};
use crate::prims::Primitives;
use crate::scene::Scene;
use crate::split::SplitBuffer;
use crate::vdb::{self, AnyGrid, GridClass, Meta, SparseGrid, LEAF_VOXELS};
use std::sync::Arc;

/// Threads per workgroup of `volume_blocks.wgsl` (one block each: 512 reads).
pub const BLOCKS_WORKGROUP: u32 = 64;
/// Threads per workgroup of `volume_gather.wgsl`.
pub const GATHER_WORKGROUP: u32 = 256;
/// Edge of a block: one OpenVDB leaf.
pub const BLOCK: u32 = 8;
/// Most voxels of an export grid, counted in whole blocks: every buffer of
/// the export then fits one 128 MiB storage binding (320³ fits).
pub const MAX_EXPORT_VOXELS: u64 = 1 << 25;

/// Mirrors WGSL `struct VolumeParams` (wgsl/volume_blocks.wgsl, wgsl/volume_gather.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq, encase::ShaderType)]
pub struct VolumeParams {
    pub dims: UVec3,
    pub n_blocks: u32,
    pub blocks: UVec3,
}

impl VolumeParams {
    pub fn new(grid: &Grid) -> Self {
        let blocks = blocks_of(grid);
        VolumeParams {
            dims: grid.dims,
            n_blocks: blocks.x * blocks.y * blocks.z,
            blocks,
        }
    }
}

/// Blocks per axis covering `grid`.
pub fn blocks_of(grid: &Grid) -> UVec3 {
    (grid.dims + UVec3::splat(BLOCK - 1)) / BLOCK
}

/// Voxels of `grid` rounded up to whole blocks (what the export's buffers hold).
pub fn padded_voxels(grid: &Grid) -> u64 {
    let b = blocks_of(grid).as_u64vec3();
    b.x * b.y * b.z * (BLOCK as u64).pow(3)
}

fn nonzero(v: f32) -> bool {
    // The kernels' test, on the bits: +0 and −0 are both empty.
    v.to_bits() & 0x7fff_ffff != 0
}

fn block_corner(params: &VolumeParams, b: u32) -> UVec3 {
    let nb = params.blocks;
    UVec3::new(b % nb[0], (b / nb[0]) % nb[1], b / (nb[0] * nb[1])) * BLOCK
}

/// Twin of `volume_blocks.wgsl`; buffers in binding order.
pub fn volume_blocks(params: &VolumeParams, density: &[f32], flags: &mut [u32], offsets: &mut [u32]) {
    let d = params.dims;
    for b in 0..params.n_blocks {
        let lo = block_corner(params, b);
        let hi = (lo + UVec3::splat(BLOCK)).min(d);
        let mut any = 0u32;
        for z in lo.z..hi.z {
            for y in lo.y..hi.y {
                for x in lo.x..hi.x {
                    if nonzero(density[(x + d.x * (y + d.y * z)) as usize]) {
                        any = 1;
                    }
                }
            }
        }
        flags[b as usize] = any;
        offsets[b as usize] = any;
    }
}

/// Twin of `volume_gather.wgsl`; buffers in binding order.
pub fn volume_gather(
    params: &VolumeParams,
    density: &[f32],
    flags: &[u32],
    offsets: &[u32],
    packed: &mut [f32],
    block_ids: &mut [u32],
) {
    let d = params.dims;
    for t in 0..params.n_blocks * LEAF_VOXELS as u32 {
        let b = t >> 9;
        if flags[b as usize] == 0 {
            continue;
        }
        let l = t & 511;
        let o = offsets[b as usize];
        let c = block_corner(params, b) + UVec3::new(l >> 6, (l >> 3) & 7, l & 7);
        let v = if c.cmplt(d).all() {
            density[(c.x + d.x * (c.y + d.y * c.z)) as usize]
        } else {
            0.0
        };
        packed[(o * 512 + l) as usize] = v;
        if l == 0 {
            block_ids[o as usize] = b;
        }
    }
}

/// The blocks of an export grid that hold smoke: block indices (x fastest,
/// ascending) and, per block, its 512 values in OpenVDB leaf order.
#[derive(Clone, Debug, PartialEq)]
pub struct ActiveBlocks {
    pub grid: Grid,
    pub ids: Vec<u32>,
    pub values: Vec<f32>,
}

impl ActiveBlocks {
    /// The CPU reference: the two kernels' twins around the scan's twin.
    pub fn from_dense(grid: &Grid, density: &[f32]) -> Result<Self> {
        if density.len() != grid.n_cells() {
            return Err(WispError::invalid(
                "volume density",
                format!("{} values", density.len()),
                &format!("one per cell of the {} export grid", grid.dims),
            ));
        }
        let p = VolumeParams::new(grid);
        let nb = p.n_blocks as usize;
        let mut flags = vec![0u32; nb];
        let mut offsets = vec![0u32; nb];
        volume_blocks(&p, density, &mut flags, &mut offsets);
        let count = exclusive_scan(&mut offsets) as usize;
        let mut values = vec![0f32; count * LEAF_VOXELS];
        let mut ids = vec![0u32; count];
        volume_gather(&p, density, &flags, &offsets, &mut values, &mut ids);
        Ok(ActiveBlocks {
            grid: *grid,
            ids,
            values,
        })
    }

    /// Index-space origin of block `id` (its corner voxel).
    pub fn block_origin(&self, id: u32) -> [i32; 3] {
        let c = block_corner(&VolumeParams::new(&self.grid), id);
        [c.x as i32, c.y as i32, c.z as i32]
    }

    /// A sparse grid of these blocks with every value multiplied by `factor`
    /// (in f32, the same on both backends); zeros after scaling are inactive.
    /// Voxel (x, y, z) is the export grid's cell (x, y, z).
    pub fn to_sparse(&self, name: &str, class: GridClass, factor: f32) -> Result<SparseGrid<f32>> {
        let c = self.grid.cell_centre(UVec3::ZERO);
        let mut g = SparseGrid::new(name, class, self.grid.cell as f64, [c.x as f64, c.y as f64, c.z as f64])?;
        let mut leaf = [0f32; LEAF_VOXELS];
        for (k, &id) in self.ids.iter().enumerate() {
            let src = &self.values[k * LEAF_VOXELS..(k + 1) * LEAF_VOXELS];
            for (d, s) in leaf.iter_mut().zip(src) {
                *d = s * factor;
            }
            g.insert_leaf(self.block_origin(id), &leaf)?;
        }
        Ok(g)
    }
}

/// Blurred marker counts per voxel of `grid` (the CPU twin of the GPU chain:
/// splat, then the tent blur of `radius` voxels reading the fixed-point grid). `markers` are vec4
/// slots, xyz used; NaN slots (not emitted) are skipped.
pub fn density_cpu(grid: &Grid, radius: u32, markers: &[Vec4]) -> Result<Vec<f32>> {
    let n = u32::try_from(markers.len())
        .map_err(|_| WispError::invalid("volume markers", markers.len(), "at most 2^31 - 1 markers"))?;
    let scale = SplatScale::for_particles(n.max(1) as u64)?;
    let mut fixed = vec![0i32; grid.n_cells()];
    let mut status = [0u32; 2];
    splat::splat(&SplatParams::new(grid, n, scale), markers, &mut fixed, &mut status);
    tent_blur_3d_fixed(grid.dims, radius, &fixed, 1.0 / scale.one())
}

crate::kernel::kernel! {
    /// `wgsl/volume/blocks.wgsl`: one thread per 8³ block of the export grid.
    pub struct BlocksBinds("volume/blocks.wgsl", "wisp.volume_blocks", BLOCKS_WORKGROUP) {
        params, density, flags, offsets
    }
}

crate::kernel::kernel! {
    /// `wgsl/volume/gather.wgsl`: one thread per voxel of the blocks.
    pub struct GatherBinds("volume/gather.wgsl", "wisp.volume_gather", GATHER_WORKGROUP) {
        params, density, flags, offsets, packed, block_ids
    }
}

crate::kernel::kernel! {
    /// `wgsl/volume/color_splat.wgsl`: one thread per marker slot of a piece.
    pub struct ColorSplatBinds("volume/color_splat.wgsl", "wisp.volume_color_splat", crate::prims::WORKGROUP) {
        params, points, colors, grid, status
    }
}

/// The export's kernels (not a stage of the frame: run only on exported frames).
pub const KERNELS: &[crate::kernel::Kernel] = &[BlocksBinds::KERNEL, GatherBinds::KERNEL, ColorSplatBinds::KERNEL];

// ---- colour (`[export] vdb_color`) ----
//
// The `color` grid is the mean colour of the markers near each voxel, weighted
// as the density is: the sums Σ c (per channel, of the 8-bit colours) and Σ 255
// of the markers in each voxel, each blurred with the tent filter, then
// divided voxel by voxel. A nearest-cell splat (exact integer sums) followed
// by a blur one voxel wider than the density's covers every voxel the
// density's cloud-in-cell splat reaches, so every active density voxel has a
// colour. It is written where the density is active, 0 to 1 per channel.

/// Mirrors WGSL `struct ColorSplatParams` (wgsl/volume/color_splat.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct ColorSplatParams {
    pub grid: GridGpu,
    /// Marker slots in this dispatch.
    pub n: u32,
    /// 0, 1, 2: red, green, blue; 3: the weight (255 a marker).
    pub channel: u32,
    /// Right shift of every value ([`color_shift`]).
    pub shift: u32,
}

/// The shift that keeps `markers` values of at most 255 >> shift within
/// i32: the smallest with markers · (255 >> shift) ≤ 2³¹ − 1 (0 up to 8 421 504
/// markers, so full 8-bit precision there).
pub fn color_shift(markers: u64) -> u32 {
    (0..8)
        .find(|&s| markers.saturating_mul(255 >> s) <= i32::MAX as u64)
        .unwrap_or(8)
}

/// Twin of `color_splat.wgsl`: buffers in binding order. `grid` accumulates
/// (the caller clears it); `status[0]` counts overflowing adds.
pub fn color_splat(params: &ColorSplatParams, points: &[Vec4], colors: &[u32], grid: &mut [i32], status: &mut [u32]) {
    let g = &params.grid;
    let geo = Grid {
        origin: g.origin,
        cell: g.cell,
        dims: g.dims,
    };
    for i in 0..params.n as usize {
        let cell = geo.cell_of(points[i].truncate());
        if cell >= g.n_cells {
            continue;
        }
        let v = match params.channel {
            c @ 0..=2 => (colors[i] >> (8 * c)) & 255,
            _ => 255,
        };
        let add = (v >> params.shift) as i32;
        if add == 0 {
            continue;
        }
        let old = grid[cell as usize];
        grid[cell as usize] = old.wrapping_add(add);
        if old < 0 || old > i32::MAX - add {
            status[0] += 1;
        }
    }
}

/// The colour blur's radius: one voxel wider than the density's (at most 16).
pub fn color_radius(radius: u32) -> u32 {
    (radius + 1).min(16)
}

/// The four channels (red, green, blue, weight) of the markers' colour sums
/// on `grid`, blurred, packed like `density`'s active blocks (the CPU twin of
/// [`ColorPlan`]). `markers` and `colors` are slots (NaN positions skipped).
pub fn color_channels_cpu(
    density: &ActiveBlocks,
    radius: u32,
    markers: &[Vec4],
    colors: &[u32],
) -> Result<[Vec<f32>; 4]> {
    let grid = &density.grid;
    let n = markers.len().min(colors.len());
    let n32 = u32::try_from(n).map_err(|_| WispError::invalid("volume markers", n, "at most 2^31 - 1 markers"))?;
    let shift = color_shift(n as u64);
    let r = color_radius(radius);
    let mut out: [Vec<f32>; 4] = Default::default();
    for (ch, o) in out.iter_mut().enumerate() {
        let mut fixed = vec![0i32; grid.n_cells()];
        let p = ColorSplatParams {
            grid: grid.gpu(),
            n: n32,
            channel: ch as u32,
            shift,
        };
        color_splat(&p, markers, colors, &mut fixed, &mut [0]);
        let blurred = tent_blur_3d_fixed(grid.dims, r, &fixed, 1.0)?;
        *o = density.gather(&blurred);
    }
    Ok(out)
}

impl ActiveBlocks {
    /// `dense`'s values (one per cell of this grid) in these blocks, in their
    /// order (what `volume_gather.wgsl` packs with these blocks' flags).
    pub fn gather(&self, dense: &[f32]) -> Vec<f32> {
        let p = VolumeParams::new(&self.grid);
        let d = p.dims;
        let mut out = Vec::with_capacity(self.ids.len() * LEAF_VOXELS);
        for &b in &self.ids {
            let lo = block_corner(&p, b);
            for l in 0..LEAF_VOXELS as u32 {
                let c = lo + UVec3::new(l >> 6, (l >> 3) & 7, l & 7);
                out.push(match c.cmplt(d).all() {
                    true => dense[(c.x + d.x * (c.y + d.y * c.z)) as usize],
                    false => 0.0,
                });
            }
        }
        out
    }
}

/// The `color` grid (vec3, 0 to 1) where `density` is active: the blurred
/// channel sums over the blurred weight. A voxel with density but no colour
/// weight (possible only where the blur radius is clamped at 16) takes
/// `fallback`.
pub fn color_grid(density: &ActiveBlocks, channels: &[Vec<f32>; 4], fallback: [f32; 3], half: bool) -> Result<SparseGrid<[f32; 3]>> {
    let c = density.grid.cell_centre(UVec3::ZERO);
    let mut g = SparseGrid::new(
        "color",
        GridClass::Unknown,
        density.grid.cell as f64,
        [c.x as f64, c.y as f64, c.z as f64],
    )?;
    g.save_half = half;
    let mut leaf = [[0f32; 3]; LEAF_VOXELS];
    for (k, &id) in density.ids.iter().enumerate() {
        for (l, v) in leaf.iter_mut().enumerate() {
            let i = k * LEAF_VOXELS + l;
            *v = if !nonzero(density.values[i]) {
                [0.0; 3]
            } else if channels[3][i] > 0.0 {
                [0, 1, 2].map(|ch| (channels[ch][i] / channels[3][i]).clamp(0.0, 1.0))
            } else {
                fallback
            };
        }
        g.insert_leaf(density.block_origin(id), &leaf)?;
    }
    Ok(g)
}

/// The colour channels of one export grid on the GPU: per channel, the
/// splat over every piece of the markers, the blur, and the gather of the
/// density's active blocks (its flags and offsets, so the same blocks in the
/// same order); bind groups built once.
#[derive(Debug)]
pub struct ColorPlan {
    fixed: wgpu::Buffer,
    status: wgpu::Buffer,
    blur: BlurPlan,
    packed: wgpu::Buffer,
    /// Per channel: (bind group, markers) per piece.
    splats: Vec<Vec<(wgpu::BindGroup, u32)>>,
    gather: wgpu::BindGroup,
    n_blocks: u32,
    splat_pipe: wgpu::ComputePipeline,
}

impl ColorPlan {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        prims: &Primitives,
        pipes: &VolumePipelines,
        positions: &SplitBuffer,
        colors: &SplitBuffer,
        count: u32,
        density: &DensityPlan,
        radius: u32,
    ) -> Result<Self> {
        ctx.scoped("volume ColorPlan::new", || {
            let grid = density.blocks.grid;
            if count as u64 > positions.len().min(colors.len()) || colors.elem() != 4 {
                return Err(WispError::TooLarge {
                    what: "volume export colour slots (RGBA8)".into(),
                    needed: count as u64,
                    limit: colors.len(),
                });
            }
            let cells = grid.n_cells() as u64;
            let fixed = ctx.storage_buffer("wisp.volume.color_fixed", cells * 4)?;
            let status = ctx.storage_buffer("wisp.volume.color_status", 16)?;
            let blurred = ctx.storage_buffer("wisp.volume.color_blurred", cells * 4)?;
            let blur = BlurPlan::from_fixed(prims, grid.dims, color_radius(radius), &fixed, 1.0, &blurred)?;
            let p = VolumeParams::new(&grid);
            let nb = p.n_blocks as u64;
            let packed = ctx.storage_buffer("wisp.volume.color_packed", nb * LEAF_VOXELS as u64 * 4)?;
            let ids = ctx.storage_buffer("wisp.volume.color_block_ids", nb * 4)?;
            let u = ctx.uniform("wisp.volume.params", &p);
            let gather = GatherBinds {
                params: whole(&u),
                density: whole(&blurred),
                flags: whole(&density.blocks.flags),
                offsets: whole(&density.blocks.offsets),
                packed: whole(&packed),
                block_ids: whole(&ids),
            }
            .bind(ctx, &pipes.gather);
            let splat_pipe = ColorSplatBinds::KERNEL.pipeline(ctx)?;
            let shift = color_shift(count as u64);
            // Positions and colours are cut at the same marker indices (one
            // layout), so a position piece's range is bound from both.
            let splats = (0..4u32)
                .map(|channel| {
                    positions
                        .pieces()
                        .map(|pc| (pc.first, pc.len.min((count as u64).saturating_sub(pc.first))))
                        .filter(|&(_, len)| len > 0)
                        .map(|(first, len)| {
                            let u = ctx.uniform(
                                "wisp.volume.color_splat",
                                &ColorSplatParams {
                                    grid: grid.gpu(),
                                    n: len as u32,
                                    channel,
                                    shift,
                                },
                            );
                            let bg = ColorSplatBinds {
                                params: whole(&u),
                                points: positions.binding(first, len),
                                colors: colors.binding(first, len),
                                grid: whole(&fixed),
                                status: whole(&status),
                            }
                            .bind(ctx, &splat_pipe);
                            (bg, len as u32)
                        })
                        .collect()
                })
                .collect();
            Ok(ColorPlan {
                fixed,
                status,
                blur,
                packed,
                splats,
                gather,
                n_blocks: p.n_blocks,
                splat_pipe,
            })
        })
    }

    /// The four channels of the frame last run, packed as `density`'s
    /// active blocks (read after [`DensityPlan::run`], whose flags they use).
    pub fn run(&self, ctx: &GpuContext, prims: &Primitives, pipes: &VolumePipelines, active: usize) -> Result<[Vec<f32>; 4]> {
        let mut out: [Vec<f32>; 4] = Default::default();
        for (ch, o) in out.iter_mut().enumerate() {
            let mut enc = ctx.encoder("wisp.volume_color");
            enc.clear_buffer(&self.fixed, 0, None);
            enc.clear_buffer(&self.status, 0, None);
            for (bg, len) in &self.splats[ch] {
                ColorSplatBinds::KERNEL.dispatch(&mut enc, &self.splat_pipe, bg, *len as usize);
            }
            self.blur.record(prims, &mut enc);
            GatherBinds::KERNEL.dispatch(&mut enc, &pipes.gather, &self.gather, self.n_blocks as usize * LEAF_VOXELS);
            ctx.scoped("volume colour", || ctx.submit_and_wait(enc))?;
            if crate::twin::read::<u32>(ctx, &self.status, 1)?[0] != 0 {
                return Err(WispError::TooLarge {
                    what: "volume colour splat fixed-point sums (overflowing adds)".into(),
                    needed: 1,
                    limit: 0,
                });
            }
            *o = crate::twin::read(ctx, &self.packed, active * LEAF_VOXELS)?;
        }
        Ok(out)
    }
}

/// The two volume kernels, built once per device (see [`VolumePipelines::shared`]).
#[derive(Debug)]
pub struct VolumePipelines {
    pub blocks: wgpu::ComputePipeline,
    pub gather: wgpu::ComputePipeline,
}

impl VolumePipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(VolumePipelines {
            blocks: BlocksBinds::KERNEL.pipeline(ctx)?,
            gather: GatherBinds::KERNEL.pipeline(ctx)?,
        })
    }

    /// The device's pipelines, compiled on first use.
    pub fn shared(ctx: &GpuContext) -> Result<std::sync::Arc<Self>> {
        ctx.cached(Self::new)
    }
}

fn check_size(ctx: &GpuContext, grid: &Grid) -> Result<()> {
    let padded = padded_voxels(grid);
    let limit = MAX_EXPORT_VOXELS.min(ctx.max_binding() / 4);
    if padded > limit {
        return Err(WispError::TooLarge {
            what: format!("volume export grid {} (voxels in whole 8^3 blocks)", grid.dims),
            needed: padded,
            limit,
        });
    }
    Ok(())
}

/// The block search of one export grid over a caller's density buffer:
/// flags, their scan, and the packed blocks, with the bind groups built once.
#[derive(Debug)]
pub struct BlocksPlan {
    pub grid: Grid,
    /// Per block: 1 where it holds a non-zero value.
    pub flags: wgpu::Buffer,
    /// Per block: its slot among the active blocks (the scanned flags).
    pub offsets: wgpu::Buffer,
    /// 512 values per active block, in slot order.
    pub packed: wgpu::Buffer,
    /// The block index of each slot.
    pub block_ids: wgpu::Buffer,
    scan: ScanPlan,
    n_blocks: u32,
    bg_blocks: wgpu::BindGroup,
    bg_gather: wgpu::BindGroup,
}

impl BlocksPlan {
    pub fn new(
        ctx: &GpuContext,
        prims: &Primitives,
        pipes: &VolumePipelines,
        density: &wgpu::Buffer,
        grid: &Grid,
    ) -> Result<Self> {
        ctx.scoped("volume BlocksPlan::new", || {
            check_size(ctx, grid)?;
            let p = VolumeParams::new(grid);
            let nb = p.n_blocks as u64;
            let flags = ctx.storage_buffer("wisp.volume.flags", nb * 4)?;
            let offsets = ctx.storage_buffer("wisp.volume.offsets", nb * 4)?;
            let packed = ctx.storage_buffer("wisp.volume.packed", nb * LEAF_VOXELS as u64 * 4)?;
            let block_ids = ctx.storage_buffer("wisp.volume.block_ids", nb * 4)?;
            let scan = ScanPlan::new(prims, &offsets, nb)?;
            let u = ctx.uniform("wisp.volume.params", &p);
            let bg_blocks = BlocksBinds {
                params: whole(&u),
                density: whole(density),
                flags: whole(&flags),
                offsets: whole(&offsets),
            }
            .bind(ctx, &pipes.blocks);
            let bg_gather = GatherBinds {
                params: whole(&u),
                density: whole(density),
                flags: whole(&flags),
                offsets: whole(&offsets),
                packed: whole(&packed),
                block_ids: whole(&block_ids),
            }
            .bind(ctx, &pipes.gather);
            Ok(BlocksPlan {
                grid: *grid,
                flags,
                offsets,
                packed,
                block_ids,
                scan,
                n_blocks: p.n_blocks,
                bg_blocks,
                bg_gather,
            })
        })
    }

    /// Flag, scan and pack (three kernels and the scan's passes).
    pub fn record(&self, prims: &Primitives, pipes: &VolumePipelines, enc: &mut wgpu::CommandEncoder) {
        let nb = self.n_blocks as usize;
        BlocksBinds::KERNEL.dispatch(enc, &pipes.blocks, &self.bg_blocks, nb);
        self.scan.record(prims, enc);
        GatherBinds::KERNEL.dispatch(enc, &pipes.gather, &self.bg_gather, nb * LEAF_VOXELS);
    }

    /// Read back the active blocks only (after the recorded work ran).
    pub fn read(&self, ctx: &GpuContext) -> Result<ActiveBlocks> {
        let count = crate::twin::read::<u32>(ctx, &self.scan.total, 1)?[0] as usize;
        Ok(ActiveBlocks {
            grid: self.grid,
            ids: crate::twin::read(ctx, &self.block_ids, count)?,
            values: crate::twin::read(ctx, &self.packed, count * LEAF_VOXELS)?,
        })
    }
}

/// The blocks of `density` (a device buffer of `grid.n_cells()` f32) that
/// hold a non-zero value, found and packed on the GPU; reads back only those.
pub fn blocks_gpu(
    ctx: &GpuContext,
    prims: &Primitives,
    pipes: &VolumePipelines,
    density: &wgpu::Buffer,
    grid: &Grid,
) -> Result<ActiveBlocks> {
    let plan = BlocksPlan::new(ctx, prims, pipes, density, grid)?;
    let mut enc = ctx.encoder("wisp.volume");
    plan.record(prims, pipes, &mut enc);
    ctx.scoped("volume blocks", || ctx.submit_and_wait(enc))?;
    plan.read(ctx)
}

/// The export density of the first `count` vec4 slots of a caller's marker
/// buffer (xyz; NaN = not live) on one export grid: splat, blur and block
/// search, buffers and bind groups built once and reused every frame.
#[derive(Debug)]
pub struct DensityPlan {
    pub splat: SplatPlan,
    pub blur: BlurPlan,
    /// The blurred density, `grid.n_cells()` f32 (marker counts per voxel).
    pub density: wgpu::Buffer,
    pub blocks: BlocksPlan,
}

impl DensityPlan {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        prims: &Primitives,
        pipes: &VolumePipelines,
        positions: &SplitBuffer,
        count: u32,
        grid: &Grid,
        radius: u32,
    ) -> Result<Self> {
        ctx.scoped("volume DensityPlan::new", || {
            check_size(ctx, grid)?;
            if count as u64 > positions.len() || positions.elem() != 16 {
                return Err(WispError::TooLarge {
                    what: "volume export marker slots (vec4 positions)".into(),
                    needed: count as u64,
                    limit: positions.len(),
                });
            }
            // Split like the simulation's marker buffers: one splat per piece.
            let splat = SplatPlan::split(prims, grid, positions, count, count.max(1))?;
            let density = ctx.storage_buffer("wisp.volume.density", grid.n_cells() as u64 * 4)?;
            let blur = BlurPlan::from_fixed(
                prims,
                grid.dims,
                radius,
                &splat.fixed,
                1.0 / splat.scale.one(),
                &density,
            )?;
            let blocks = BlocksPlan::new(ctx, prims, pipes, &density, grid)?;
            Ok(DensityPlan {
                splat,
                blur,
                density,
                blocks,
            })
        })
    }

    pub fn record(&self, prims: &Primitives, pipes: &VolumePipelines, enc: &mut wgpu::CommandEncoder) {
        self.splat.record(prims, enc);
        self.blur.record(prims, enc);
        self.blocks.record(prims, pipes, enc);
    }

    /// Record, submit, wait and read back the active blocks.
    pub fn run(&self, ctx: &GpuContext, prims: &Primitives, pipes: &VolumePipelines) -> Result<ActiveBlocks> {
        let mut enc = ctx.encoder("wisp.volume");
        self.record(prims, pipes, &mut enc);
        ctx.scoped("volume density", || ctx.submit_and_wait(enc))?;
        let status = crate::twin::read::<u32>(ctx, &self.splat.status, 2)?;
        if status[0] != 0 {
            // Cannot happen while the plan's bound holds; say so rather than write wrong data.
            return Err(WispError::TooLarge {
                what: "volume splat fixed-point sums (overflowing adds)".into(),
                needed: status[0] as u64,
                limit: 0,
            });
        }
        self.blocks.read(ctx)
    }
}

/// The markers' export density on the GPU: splat the first `count` vec4
/// slots of `positions` (xyz; NaN = not live) into `grid`, blur by `radius`
/// voxels, and read back the blocks that hold smoke. Matches
/// [`density_cpu`] + [`ActiveBlocks::from_dense`]: the same blocks, values
/// within the blur's float rounding (the splat itself is exact). Builds a
/// [`DensityPlan`] for one use; keep the plan to export many frames.
pub fn density_blocks_gpu(
    ctx: &GpuContext,
    prims: &Primitives,
    pipes: &VolumePipelines,
    positions: &SplitBuffer,
    count: u32,
    grid: &Grid,
    radius: u32,
) -> Result<ActiveBlocks> {
    DensityPlan::new(ctx, prims, pipes, positions, count, grid, radius)?.run(ctx, prims, pipes)
}

/// The export grid of a scene: the domain box with `[export] vdb_cells`
/// cubic voxels along its longest axis (default: the domain's `cells`, so
/// the simulation's own grid).
pub fn export_grid(scene: &Scene) -> Grid {
    let cells = scene.export.vdb_cells.unwrap_or(scene.domain.cells);
    let min = Vec3::from_array(scene.domain.min);
    let ext = Vec3::from_array(scene.domain.max) - min;
    let cell = ext.max_element() / cells as f32;
    let dims = (ext / cell).round().max(Vec3::ONE).as_uvec3();
    Grid {
        origin: min,
        cell,
        dims: dims.min(UVec3::splat(crate::grid::MAX_DIM)),
    }
}

/// What a scene's volume export writes.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSpec {
    pub grid: Grid,
    /// Blur radius in export voxels.
    pub radius: u32,
    /// Markers per cubic world unit that read as density 1 (before `vdb_density_scale`).
    pub unit: f64,
    /// Value per (blurred) marker in a voxel.
    pub factor: f32,
    pub velocity: bool,
    /// Write the `color` grid (`[export] vdb_color`; coloured scenes only).
    pub color: bool,
    /// The colour of a voxel with density but no colour weight: `render.color`.
    pub fallback_color: [f32; 3],
    pub compression: vdb::Compression,
    /// Half-float values.
    pub half: bool,
}

impl VolumeSpec {
    pub fn from_scene(scene: &Scene) -> Self {
        let grid = export_grid(scene);
        let radius = (scene.control.marker_radius / grid.cell).round().clamp(1.0, 16.0) as u32;
        let ext = Vec3::from_array(scene.domain.max) - Vec3::from_array(scene.domain.min);
        let volume = ext.x as f64 * ext.y as f64 * ext.z as f64;
        let unit = scene.total_markers() as f64 / (volume / 8.0);
        let voxel = (grid.cell as f64).powi(3);
        VolumeSpec {
            grid,
            radius,
            unit,
            factor: (scene.export.vdb_density_scale as f64 / (voxel * unit)) as f32,
            velocity: scene.export.vdb_velocity,
            color: scene.export.vdb_color && scene.colored(),
            fallback_color: scene.render.as_ref().map_or(crate::scene::spec::RENDER_COLOR.vec3(), |r| r.color),
            compression: scene.export.vdb_compression,
            half: scene.export.vdb_half,
        }
    }

    /// The `density` grid from the export's blocks, with the scale in its metadata.
    pub fn density_grid(&self, blocks: &ActiveBlocks) -> Result<SparseGrid<f32>> {
        let mut g = blocks.to_sparse("density", GridClass::FogVolume, self.factor)?;
        g.save_half = self.half;
        g.meta
            .push(("wisp_markers_per_unit".into(), Meta::Float(self.unit as f32)));
        g.meta
            .push(("wisp_density_per_marker".into(), Meta::Float(self.factor)));
        Ok(g)
    }
}

/// A `vel` grid (vec3, world units per second) from a velocity field on the
/// simulation grid (one vec4 per cell, xyz used); zero vectors are inactive.
pub fn velocity_grid(grid: &Grid, velocity: &[Vec4]) -> Result<SparseGrid<[f32; 3]>> {
    let v: Vec<[f32; 3]> = velocity.iter().map(|v| v.truncate().to_array()).collect();
    SparseGrid::from_dense("vel", GridClass::Unknown, grid, &v)
}

/// Writes a simulation's frames as VDB files: the GPU path when the
/// simulation runs on a GPU (its plan bound to that simulation's marker
/// buffer, reused every frame), the CPU twins otherwise. Use it with the
/// simulation it was made for.
pub struct VolumeExporter {
    pub spec: VolumeSpec,
    gpu: Option<(GpuContext, Arc<Primitives>, Arc<VolumePipelines>, DensityPlan)>,
    /// The GPU colour plan (`vdb_color` on the GPU backend).
    color: Option<ColorPlan>,
}

impl VolumeExporter {
    pub fn new(sim: &crate::sim::Simulation) -> Result<Self> {
        let spec = VolumeSpec::from_scene(sim.scene());
        let gpu = match (sim.gpu_context(), sim.view()) {
            (Some(ctx), Some(view)) => {
                check_size(ctx, &spec.grid)?;
                let prims = Primitives::shared(ctx)?;
                let pipes = VolumePipelines::shared(ctx)?;
                // Every slot, not just a prefix: emitters fill their own ranges.
                let plan = DensityPlan::new(
                    ctx,
                    &prims,
                    &pipes,
                    view.markers.positions,
                    view.markers.capacity,
                    &spec.grid,
                    spec.radius,
                )?;
                Some((ctx.clone(), prims, pipes, plan))
            }
            _ => None,
        };
        let color = match (&gpu, sim.view(), spec.color) {
            (Some((ctx, prims, pipes, plan)), Some(view), true) => {
                let colors = sim
                    .gpu_sim()
                    .and_then(|g| g.core.marker_color.as_ref())
                    .ok_or_else(|| WispError::invalid("export.vdb_color", "true", "a scene with emitter colours"))?;
                Some(ColorPlan::new(
                    ctx,
                    prims,
                    pipes,
                    view.markers.positions,
                    colors,
                    view.markers.capacity,
                    plan,
                    spec.radius,
                )?)
            }
            _ => None,
        };
        Ok(VolumeExporter { spec, gpu, color })
    }

    /// The export density of the frame last run, as blocks.
    pub fn blocks(&self, sim: &crate::sim::Simulation) -> Result<ActiveBlocks> {
        let s = &self.spec;
        match &self.gpu {
            Some((ctx, p, v, plan)) => plan.run(ctx, p, v),
            _ => ActiveBlocks::from_dense(&s.grid, &density_cpu(&s.grid, s.radius, &sim.marker_slots()?)?),
        }
    }

    /// The VDB file of the frame last run: `density`, and `vel` when the scene asks.
    pub fn frame_file(&self, sim: &crate::sim::Simulation) -> Result<Vec<u8>> {
        let blocks = self.blocks(sim)?;
        let mut grids: Vec<AnyGrid> = vec![self.spec.density_grid(&blocks)?.into()];
        if self.spec.color {
            let s = &self.spec;
            let channels = match (&self.gpu, &self.color) {
                (Some((ctx, p, v, _)), Some(c)) => c.run(ctx, p, v, blocks.ids.len())?,
                _ => color_channels_cpu(&blocks, s.radius, &sim.marker_slots()?, &sim.marker_color_slots()?)?,
            };
            grids.push(color_grid(&blocks, &channels, s.fallback_color, s.half)?.into());
        }
        if self.spec.velocity {
            let mut v = velocity_grid(&sim.scene().grid(), &sim.advect_velocity()?)?;
            v.save_half = self.spec.half;
            grids.push(v.into());
        }
        vdb::encode(&grids, self.spec.compression)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sparse_density(grid: &Grid, seed: u32) -> Vec<f32> {
        let mut s = crate::rng::Stream::new(seed, crate::rng::stage::TEST);
        (0..grid.n_cells())
            .map(|i| {
                let c = grid.coord(i);
                // A ball of smoke, a few stray cells, and −0.0 (empty).
                let r = (c.as_vec3() - grid.dims.as_vec3() * 0.4).length();
                if r < 6.0 {
                    s.range(0.1, 5.0)
                } else if s.next_u32() % 997 == 0 {
                    1e-3
                } else if i % 2 == 0 {
                    -0.0
                } else {
                    0.0
                }
            })
            .collect()
    }

    #[test]
    fn blocks_hold_exactly_the_nonzero_cells() {
        for dims in [UVec3::splat(24), UVec3::new(19, 8, 33), UVec3::new(1, 1, 1)] {
            let grid = Grid::new(Vec3::new(-1.0, 0.5, 2.0), 0.1, dims).unwrap();
            let d = sparse_density(&grid, dims.x);
            let b = ActiveBlocks::from_dense(&grid, &d).unwrap();
            assert!(b.ids.windows(2).all(|w| w[0] < w[1]), "ascending block order");
            assert_eq!(b.values.len(), b.ids.len() * LEAF_VOXELS);
            // Through the blocks or straight from the dense array: one grid.
            let via_blocks = b.to_sparse("density", GridClass::FogVolume, 1.0).unwrap();
            let direct = SparseGrid::from_dense("density", GridClass::FogVolume, &grid, &d).unwrap();
            assert_eq!(via_blocks, direct, "dims {dims}");
            let nonzero = d.iter().filter(|v| **v != 0.0).count() as u64;
            assert_eq!(direct.active_voxel_count(), nonzero);
        }
    }

    #[test]
    fn export_grid_defaults_to_the_simulation_grid() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere.toml")).unwrap();
        let s = Scene::parse(&text, std::path::Path::new("sphere.toml")).unwrap();
        assert_eq!(export_grid(&s), s.grid());
        let spec = VolumeSpec::from_scene(&s);
        assert_eq!(spec.radius, s.radius_cells(s.control.marker_radius));
        // 200 000 markers in one eighth of a 2³ domain: 200 000 per cubic unit.
        assert!((spec.unit - 200_000.0).abs() < 1e-6);
        assert_eq!(spec.compression, vdb::Compression::Zlib);
        assert!(!spec.velocity && !spec.half);
    }

    fn sphere_with(export: &str) -> crate::Result<Scene> {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere.toml")).unwrap();
        Scene::parse(&format!("{text}\n[export]\n{export}\n"), std::path::Path::new("x.toml"))
    }

    #[test]
    fn export_table_is_read_and_checked() {
        let s =
            sphere_with("vdb_cells = 200\nvdb_velocity = true\nvdb_density_scale = 2.5\nvdb_compression = \"none\"\nvdb_half = true")
                .unwrap();
        let spec = VolumeSpec::from_scene(&s);
        assert_eq!(spec.grid.dims, UVec3::splat(200));
        assert_eq!(spec.grid.origin, Vec3::splat(-1.0));
        assert_eq!(spec.grid.cell, 0.01);
        assert_eq!(spec.radius, 10, "marker_radius 0.1 in 0.01 voxels");
        assert!(spec.velocity && spec.half);
        assert_eq!(spec.compression, vdb::Compression::None);
        // value = count / (voxel volume · unit) · scale
        let want = 2.5 / (1e-6 * 200_000.0);
        assert!((spec.factor as f64 - want).abs() < 1e-6 * want, "{}", spec.factor);
        // A very fine grid clamps the blur radius at 16 voxels.
        assert_eq!(
            VolumeSpec::from_scene(&sphere_with("vdb_cells = 320").unwrap()).radius,
            16
        );
        for (bad, key, allowed) in [
            ("vdb_cells = 4", "export.vdb_cells", "8 to 1024"),
            ("vdb_cells = 1025", "export.vdb_cells", "8 to 1024"),
            ("vdb_cells = 400", "export.vdb_cells", "at most 2^25 voxels"),
            ("vdb_density_scale = 0.0", "export.vdb_density_scale", "greater than 0"),
            ("vdb_density_scale = nan", "export.vdb_density_scale", "greater than 0"),
            ("vdb_compression = \"blosc\"", "vdb_compression", "zlib"),
            ("vdb_celss = 64", "vdb_celss", "vdb_cells"),
        ] {
            let e = sphere_with(bad).expect_err(bad).to_string();
            assert!(e.starts_with("x.toml"), "{bad}: {e}");
            assert!(e.contains(key) && e.contains(allowed), "{bad}: {e}");
        }
        // 320 cubed is 40^3 blocks of 512 voxels: 2^25 less a little, allowed.
        assert!(sphere_with("vdb_cells = 320").is_ok());
    }

    #[test]
    fn density_twin_conserves_markers_inside() {
        let grid = Grid::cube(-1.0, 2.0, 40).unwrap();
        let mut s = crate::rng::Stream::new(3, crate::rng::stage::TEST);
        let mut pts: Vec<Vec4> = (0..20_000)
            .map(|_| Vec4::new(s.range(-0.5, 0.5), s.range(-0.5, 0.5), s.range(-0.5, 0.5), 0.0))
            .collect();
        pts.push(Vec4::splat(f32::NAN));
        let d = density_cpu(&grid, 3, &pts).unwrap();
        let total: f64 = d.iter().map(|&v| v as f64).sum();
        assert!((total - 20_000.0).abs() < 1.0, "{total}");
    }
}
