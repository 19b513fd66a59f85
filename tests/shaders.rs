//! Every WGSL file parses and validates through naga with its includes, every
//! kernel's workgroup size matches the Rust constant that dispatches it, and
//! every shared struct's Rust size equals its WGSL size. No GPU needed.

use naga::valid::{Capabilities, ValidationFlags, Validator};
use std::collections::BTreeSet;

fn module(name: &str) -> naga::Module {
    module_info(name).0
}

fn module_info(name: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let src = wisp::shaders::assemble(name).unwrap_or_else(|e| panic!("{e}"));
    let m = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
    let info = Validator::new(ValidationFlags::all(), Capabilities::all())
        .validate(&m)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
    (m, info)
}

#[test]
fn every_declared_binding_is_used_and_bindings_are_dense() {
    // Pipelines use automatic layouts, which drop unused bindings; the Rust side
    // binds buffers in binding order 0..n. So every kernel's bindings must be
    // exactly 0..n and all used, or bind-group creation fails at run time.
    let files = wisp::prims::KERNELS
        .iter()
        .map(|(f, _)| *f)
        .chain(wisp::shaders::RENDER_SHADERS.iter().copied());
    for file in files {
        let (m, info) = module_info(file);
        let mut bindings = Vec::new();
        for (h, g) in m.global_variables.iter() {
            if let Some(b) = &g.binding {
                assert_eq!(b.group, 0, "{file}: group");
                let used = (0..m.entry_points.len()).any(|e| !info.get_entry_point(e)[h].is_empty());
                assert!(
                    used,
                    "{file}: binding {} ({:?}) is declared but never used",
                    b.binding, g.name
                );
                bindings.push(b.binding);
            }
        }
        bindings.sort();
        assert_eq!(
            bindings,
            (0..bindings.len() as u32).collect::<Vec<_>>(),
            "{file}: bindings must be 0..n"
        );
    }
}

#[test]
fn every_wgsl_file_is_embedded_and_validates() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/wgsl");
    let mut on_disk = BTreeSet::new();
    for sub in ["", "shared/"] {
        for e in std::fs::read_dir(format!("{dir}/{sub}")).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "wgsl") {
                on_disk.insert(format!("{sub}{}", p.file_name().unwrap().to_string_lossy()));
            }
        }
    }
    let embedded: BTreeSet<String> = wisp::shaders::SOURCES.iter().map(|(n, _)| n.to_string()).collect();
    assert_eq!(on_disk, embedded, "wgsl/ and shaders::SOURCES disagree");
    for name in &embedded {
        module(name);
    }
}

#[test]
fn workgroup_sizes_match_dispatch_constants() {
    let kernels: BTreeSet<&str> = wisp::prims::KERNELS.iter().map(|(f, _)| *f).collect();
    for (name, _) in wisp::shaders::SOURCES {
        if !name.starts_with("shared/") && !wisp::shaders::RENDER_SHADERS.contains(name) {
            assert!(
                kernels.contains(name),
                "kernel {name} has no dispatch constant in prims::KERNELS"
            );
        }
    }
    for (file, wg) in wisp::prims::KERNELS {
        let m = module(file);
        let eps: Vec<_> = m
            .entry_points
            .iter()
            .filter(|e| e.stage == naga::ShaderStage::Compute)
            .collect();
        assert_eq!(eps.len(), 1, "{file}: one kernel per file");
        assert_eq!(eps[0].name, "main", "{file}");
        assert_eq!(eps[0].workgroup_size, [*wg, 1, 1], "{file}");
    }
}

fn wgsl_struct_size(file: &str, name: &str) -> u32 {
    let m = module(file);
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).unwrap();
    let (h, _) = m
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("{file}: no struct {name}"));
    layouter[h].size
}

#[test]
fn shared_struct_sizes_match() {
    use std::mem::size_of;
    use wisp::prims::*;
    use wisp::sim::params as P;
    let cases: &[(&str, &str, usize)] = &[
        ("grid_sample.wgsl", "Grid", size_of::<wisp::grid::GridGpu>()),
        ("rng_fill.wgsl", "RngParams", size_of::<testing::RngParams>()),
        ("grid_sample.wgsl", "SampleParams", size_of::<testing::SampleParams>()),
        ("splat.wgsl", "SplatParams", size_of::<splat::SplatParams>()),
        ("fixed_to_f32.wgsl", "FixedParams", size_of::<splat::FixedParams>()),
        ("tent_blur.wgsl", "BlurParams", size_of::<blur::BlurParams>()),
        ("scan_reduce.wgsl", "ScanParams", size_of::<scan::ScanParams>()),
        ("scan_down.wgsl", "ScanParams", size_of::<scan::ScanParams>()),
        ("radix_histogram.wgsl", "RadixParams", size_of::<sort::RadixParams>()),
        ("radix_scatter.wgsl", "RadixParams", size_of::<sort::RadixParams>()),
        ("float_keys.wgsl", "FloatKeyParams", size_of::<sort::FloatKeyParams>()),
        ("bin_keys.wgsl", "BinParams", size_of::<binning::BinParams>()),
        ("bin_ranges.wgsl", "RangeParams", size_of::<binning::RangeParams>()),
        ("emit.wgsl", "SimParams", size_of::<P::SimParams>()),
        ("emit.wgsl", "FrameParams", size_of::<P::FrameParams>()),
        ("emit.wgsl", "TargetFrame", size_of::<P::TargetFrame>()),
        ("emit.wgsl", "EmitterGpu", size_of::<P::EmitterGpu>()),
        ("mesh_sdf.wgsl", "MeshParams", size_of::<wisp::mesh::bvh::MeshParams>()),
        ("mesh_refit.wgsl", "BvhNode", size_of::<wisp::mesh::bvh::BvhNode>()),
        ("target_embed.wgsl", "Locator", size_of::<wisp::mesh::LocatorGpu>()),
        ("emit.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        ("advect.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        ("redistribute.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        ("marker_stats.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        ("place_darts.wgsl", "BatchParams", size_of::<P::BatchParams>()),
        ("place_commit.wgsl", "BatchParams", size_of::<P::BatchParams>()),
        ("swap.wgsl", "SwapParams", size_of::<P::SwapParams>()),
        ("count_add.wgsl", "CountParams", size_of::<P::CountParams>()),
        (
            "vortex_splat.wgsl",
            "VortexParams",
            size_of::<wisp::sim::vortex::VortexParams>(),
        ),
        (
            "volume_blocks.wgsl",
            "VolumeParams",
            size_of::<wisp::volume::VolumeParams>(),
        ),
        (
            "volume_gather.wgsl",
            "VolumeParams",
            size_of::<wisp::volume::VolumeParams>(),
        ),
    ];
    for &(file, name, rust) in cases {
        assert_eq!(wgsl_struct_size(file, name) as usize, rust, "{file}: struct {name}");
    }
    assert_eq!(size_of::<wisp::grid::GridGpu>(), 48);
}
