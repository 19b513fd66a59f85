//! GPU primitives, each a WGSL kernel with a CPU twin of the same name that
//! takes its buffers in the kernel's binding order.
//!
//! Pipelines are built once per device ([`Primitives::new`]); buffers and
//! bind groups belong to per-capacity plans (`ScanPlan`, `SortPlan`, ...),
//! which record into the caller's encoder any number of times.

pub mod binning;
pub mod blur;
pub mod scan;
pub mod sort;
pub mod splat;
pub mod testing;

use crate::error::Result;
use crate::gpu::GpuContext;

/// Threads per workgroup of every 1-D kernel here (WebGPU's default limit).
pub const WORKGROUP: u32 = 256;

/// Kernel file and the workgroup size the Rust side dispatches it with; a test
/// checks each against the shader's `@workgroup_size`.
pub const KERNELS: &[(&str, u32)] = &[
    ("rng_fill.wgsl", WORKGROUP),
    ("grid_sample.wgsl", WORKGROUP),
    ("splat.wgsl", splat::WORKGROUP),
    ("fixed_to_f32.wgsl", WORKGROUP),
    ("tent_blur.wgsl", blur::WORKGROUP),
    ("scan_reduce.wgsl", scan::WORKGROUP),
    ("scan_down.wgsl", scan::WORKGROUP),
    ("radix_histogram.wgsl", sort::WORKGROUP),
    ("radix_scatter.wgsl", sort::WORKGROUP),
    ("float_keys.wgsl", WORKGROUP),
    ("bin_keys.wgsl", WORKGROUP),
    ("bin_ranges.wgsl", WORKGROUP),
    ("emit.wgsl", WORKGROUP),
    ("place_potential.wgsl", WORKGROUP),
    ("place_darts.wgsl", WORKGROUP),
    ("place_commit.wgsl", WORKGROUP),
    ("count_add.wgsl", 1),
    ("target_sdf.wgsl", WORKGROUP),
    ("target_pick.wgsl", WORKGROUP),
    ("target_pose.wgsl", WORKGROUP),
    ("swap.wgsl", WORKGROUP),
    ("attract.wgsl", WORKGROUP),
    ("shepard.wgsl", WORKGROUP),
    ("advect.wgsl", WORKGROUP),
    ("control_bounds.wgsl", WORKGROUP),
    ("redistribute.wgsl", WORKGROUP),
    ("marker_stats.wgsl", WORKGROUP),
    ("control_stats.wgsl", WORKGROUP),
    ("switch_keys.wgsl", WORKGROUP),
    ("switch_assign.wgsl", WORKGROUP),
    ("mesh_pose.wgsl", WORKGROUP),
    ("mesh_refit.wgsl", WORKGROUP),
    ("mesh_sdf.wgsl", crate::mesh::bvh::SDF_WORKGROUP),
    ("target_embed.wgsl", WORKGROUP),
    ("target_pose_mesh.wgsl", WORKGROUP),
    ("vortex_spawn.wgsl", WORKGROUP),
    ("vortex_commit.wgsl", WORKGROUP),
    ("vortex_splat.wgsl", WORKGROUP),
    ("combine.wgsl", WORKGROUP),
    ("vortex_pse.wgsl", WORKGROUP),
    ("vortex_spin.wgsl", WORKGROUP),
    ("vortex_keep.wgsl", WORKGROUP),
    ("vortex_compact.wgsl", WORKGROUP),
    ("shadow_map.wgsl", WORKGROUP),
    ("occlusion.wgsl", WORKGROUP),
    ("depth_keys.wgsl", WORKGROUP),
    ("volume_blocks.wgsl", crate::volume::BLOCKS_WORKGROUP),
    ("volume_gather.wgsl", crate::volume::GATHER_WORKGROUP),
];

/// Workgroups for `n` items at `per_group` items each.
pub fn groups(n: usize, per_group: u32) -> u32 {
    n.div_ceil(per_group as usize) as u32
}

/// Every primitive pipeline, built once per device.
#[derive(Debug)]
pub struct Primitives {
    pub ctx: GpuContext,
    pub rng_fill: wgpu::ComputePipeline,
    pub grid_sample: wgpu::ComputePipeline,
    pub splat: wgpu::ComputePipeline,
    pub fixed_to_f32: wgpu::ComputePipeline,
    pub tent_blur: wgpu::ComputePipeline,
    pub scan_reduce: wgpu::ComputePipeline,
    pub scan_down: wgpu::ComputePipeline,
    pub radix_histogram: wgpu::ComputePipeline,
    pub radix_scatter: wgpu::ComputePipeline,
    pub radix_scatter_keys: wgpu::ComputePipeline,
    pub float_keys: wgpu::ComputePipeline,
    pub bin_keys: wgpu::ComputePipeline,
    pub bin_ranges: wgpu::ComputePipeline,
}

impl Primitives {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let p = |f: &str| ctx.compute_pipeline(f, &[]);
        Ok(Primitives {
            ctx: ctx.clone(),
            rng_fill: p("rng_fill.wgsl")?,
            grid_sample: p("grid_sample.wgsl")?,
            splat: p("splat.wgsl")?,
            fixed_to_f32: p("fixed_to_f32.wgsl")?,
            tent_blur: p("tent_blur.wgsl")?,
            scan_reduce: p("scan_reduce.wgsl")?,
            scan_down: p("scan_down.wgsl")?,
            radix_histogram: p("radix_histogram.wgsl")?,
            radix_scatter: p("radix_scatter.wgsl")?,
            radix_scatter_keys: ctx.compute_pipeline("radix_scatter.wgsl", &[("WITH_VALUES", 0.0)])?,
            float_keys: p("float_keys.wgsl")?,
            bin_keys: p("bin_keys.wgsl")?,
            bin_ranges: p("bin_ranges.wgsl")?,
        })
    }
}
