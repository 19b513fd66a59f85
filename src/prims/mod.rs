//! GPU primitives, each a WGSL kernel with a CPU twin of the same name that
//! takes its buffers in the kernel's binding order.
//!
//! Pipelines are built once per device ([`Primitives::new`]); buffers and
//! bind groups belong to per-capacity plans (`ScanPlan`, `SortPlan`, ...),
//! which record into the caller's encoder any number of times.

pub mod binning;
pub mod blur;
pub mod count;
pub mod scan;
pub mod sort;
pub mod splat;
crate::internal! {
    mod testing;
}

use crate::error::Result;
use crate::gpu::GpuContext;

/// Threads per workgroup of every 1-D kernel here (WebGPU's default limit).
pub const WORKGROUP: u32 = 256;

/// Kernel file and the workgroup size the Rust side dispatches it with; a test
/// checks each against the shader's `@workgroup_size`. (The stages' kernels
/// are declared in their modules: `sim::stages::kernels()`.)
pub const KERNELS: &[(&str, u32)] = &[
    ("prims/rng_fill.wgsl", WORKGROUP),
    ("prims/grid_sample.wgsl", WORKGROUP),
    ("prims/splat.wgsl", splat::WORKGROUP),
    ("prims/tent_blur.wgsl", blur::WORKGROUP),
    ("prims/scan_reduce.wgsl", scan::WORKGROUP),
    ("prims/scan_down.wgsl", scan::WORKGROUP),
    ("prims/radix_histogram.wgsl", sort::WORKGROUP),
    ("prims/radix_scatter.wgsl", sort::WORKGROUP),
    ("prims/radix_scatter_subgroup.wgsl", sort::SUBGROUP_WORKGROUP),
    ("prims/radix_scatter_serial.wgsl", sort::SERIAL_WORKGROUP),
    ("prims/float_keys.wgsl", WORKGROUP),
    ("prims/bin_keys.wgsl", WORKGROUP),
    ("prims/bin_ranges.wgsl", WORKGROUP),
    ("prims/count_add.wgsl", 1),
];

pub use crate::gpu::groups;

/// Every primitive pipeline, built once per device.
#[derive(Debug)]
pub struct Primitives {
    /// The device they were built on.
    pub ctx: GpuContext,
    /// `prims/rng_fill.wgsl`: the shared hash over a range of counters (a
    /// test kernel).
    pub rng_fill: wgpu::ComputePipeline,
    /// `prims/grid_sample.wgsl`: trilinear sampling and cell lookup of the
    /// shared grid code (a test kernel).
    pub grid_sample: wgpu::ComputePipeline,
    /// `prims/splat.wgsl`: particles into a fixed-point count grid.
    pub splat: wgpu::ComputePipeline,
    /// `prims/tent_blur.wgsl`: one axis of the separable tent blur.
    pub tent_blur: wgpu::ComputePipeline,
    /// `prims/scan_reduce.wgsl`: the reduce phase of the prefix sum.
    pub scan_reduce: wgpu::ComputePipeline,
    /// `prims/scan_down.wgsl`: the scan phase of the prefix sum.
    pub scan_down: wgpu::ComputePipeline,
    /// `prims/radix_histogram.wgsl`: per-block digit counts of a radix pass.
    pub radix_histogram: wgpu::ComputePipeline,
    /// How the radix scatter ranks keys on this device (both give the same order).
    pub ranking: sort::Ranking,
    /// The radix pass's stable scatter of keys and values, in `ranking`'s kernel.
    pub radix_scatter: wgpu::ComputePipeline,
    /// The same scatter of keys alone (`WITH_VALUES` off).
    pub radix_scatter_keys: wgpu::ComputePipeline,
    /// `prims/float_keys.wgsl`: f32 values to order-preserving u32 sort keys.
    pub float_keys: wgpu::ComputePipeline,
    /// `prims/bin_keys.wgsl`: each particle's cell key for binning.
    pub bin_keys: wgpu::ComputePipeline,
    /// `prims/bin_ranges.wgsl`: each cell's range of the sorted particles.
    pub bin_ranges: wgpu::ComputePipeline,
    /// `prims/count_add.wgsl`: a particle count grown by a scan's total, capped.
    pub count_add: wgpu::ComputePipeline,
}

impl Primitives {
    /// The device's primitives, built on first use and shared (see
    /// [`GpuContext::cached`]).
    pub fn shared(ctx: &GpuContext) -> Result<std::sync::Arc<Self>> {
        ctx.cached(Primitives::new)
    }

    /// Build every primitive pipeline (tests and tools that want their own set;
    /// simulations share [`Primitives::shared`]).
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Self::with_ranking(ctx, sort::Ranking::for_device(ctx))
    }

    /// [`Primitives::new`] with the radix scatter's ranking chosen by the
    /// caller (tests run both on one device), whatever `WISP_SORT_RANKING`
    /// says. `Subgroup` on a device without subgroups of 8 or more is an
    /// error. (It builds every primitive pipeline, not only the scatters.)
    pub fn with_ranking(ctx: &GpuContext, ranking: sort::Ranking) -> Result<Self> {
        ranking.check(ctx.features(), &ctx.info)?;
        let p = |f: &str| ctx.compute_pipeline(&format!("prims/{f}"), &[]);
        let scatter = ranking.kernel();
        Ok(Primitives {
            ctx: ctx.clone(),
            rng_fill: p("rng_fill.wgsl")?,
            grid_sample: p("grid_sample.wgsl")?,
            splat: p("splat.wgsl")?,
            tent_blur: p("tent_blur.wgsl")?,
            scan_reduce: p("scan_reduce.wgsl")?,
            scan_down: p("scan_down.wgsl")?,
            radix_histogram: p("radix_histogram.wgsl")?,
            ranking,
            radix_scatter: ctx.compute_pipeline(scatter, &[])?,
            radix_scatter_keys: ctx.compute_pipeline(scatter, &[("WITH_VALUES", 0.0)])?,
            float_keys: p("float_keys.wgsl")?,
            bin_keys: p("bin_keys.wgsl")?,
            bin_ranges: p("bin_ranges.wgsl")?,
            count_add: p("count_add.wgsl")?,
        })
    }
}
