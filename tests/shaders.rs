//! Every WGSL file parses and validates through naga with its includes, every
//! kernel's workgroup size matches the Rust constant that dispatches it, every
//! stage kernel's binding struct names its bindings in the kernel's order, the
//! folders of `wgsl/` mirror the stage modules, and every shared struct's Rust
//! size equals its WGSL size. No GPU needed.

use naga::valid::{Capabilities, ValidationFlags, Validator};
use std::collections::BTreeSet;

/// Every compute kernel and the workgroup size the Rust side dispatches it with.
fn all_kernels() -> Vec<(&'static str, u32)> {
    let mut v: Vec<_> = wisp::prims::KERNELS.to_vec();
    v.extend(wisp::sim::stages::kernels().iter().map(|k| (k.file, k.workgroup)));
    v.extend(wisp::volume::KERNELS.iter().map(|k| (k.file, k.workgroup)));
    v
}

/// The `@binding` variable names of a file, in binding order.
fn binding_names(file: &str) -> Vec<String> {
    let m = module(file);
    let mut b: Vec<(u32, String)> = m
        .global_variables
        .iter()
        .filter_map(|(_, g)| {
            g.binding
                .as_ref()
                .map(|r| (r.binding, g.name.clone().unwrap_or_default()))
        })
        .collect();
    b.sort();
    b.into_iter().map(|(_, n)| n).collect()
}

#[test]
fn binding_structs_name_the_kernels_bindings_in_order() {
    // The stage hosts and the twin tests bind through these structs, and the
    // twins take their buffers in the same order: this is what keeps the three in step.
    let mut seen = BTreeSet::new();
    for k in wisp::sim::stages::kernels()
        .into_iter()
        .chain(wisp::volume::KERNELS.iter().copied())
    {
        assert!(seen.insert(k.file), "{}: declared twice", k.file);
        assert_eq!(binding_names(k.file), k.bindings, "{}: binding struct fields", k.file);
        assert!(k.label.starts_with("wisp."), "{}: label {}", k.file, k.label);
    }
    let c = wisp::sim::stages::render::composite::BINDINGS;
    assert_eq!(binding_names(wisp::sim::stages::render::composite::SHADER), c);
    let count = wisp::prims::count::CountAddBinds::KERNEL;
    assert_eq!(binding_names(count.file), count.bindings);
}

#[test]
fn wgsl_folders_mirror_the_stage_modules() {
    use wisp::sim::Stage;
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/");
    let mut folders = BTreeSet::new();
    for s in Stage::ALL {
        assert!(
            std::path::Path::new(&format!("{src}{}", s.module())).is_file(),
            "{s}: module {} does not exist",
            s.module()
        );
        for k in s.kernels() {
            assert!(wisp::shaders::source(k).is_some(), "{s}: kernel {k} is not under wgsl/");
            let folder = k.split('/').next().unwrap();
            if folder != "prims" {
                folders.insert(folder.to_string());
                // A stage's own kernels sit in the folder named after its module
                // (render stages under wgsl/render/ beside src/sim/stages/render/).
                let module = s.module().trim_start_matches("src/sim/stages/");
                assert!(
                    module.starts_with(folder) || (folder == "mesh_targets" && module == "targets.rs"),
                    "{s}: kernel {k} is not in the folder of {module}"
                );
            }
        }
    }
    // Mesh targets are part of target sampling/pose; stats are not a stage of
    // the frame; `view` is `wisp view`'s blit to a window (src/view/blit.rs).
    folders.insert("mesh_targets".into());
    folders.insert("stats".into());
    folders.insert("view".into());
    // `volume` is the VDB export's density and block search (src/volume.rs),
    // run on exported frames only.
    folders.insert("volume".into());
    let on_disk: BTreeSet<String> = std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/wgsl"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n != "shared" && n != "prims")
        .collect();
    assert_eq!(on_disk, folders, "wgsl/ folders and the stage modules disagree");
}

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
    let files = all_kernels()
        .into_iter()
        .map(|(f, _)| f)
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
    for folder in std::fs::read_dir(dir).unwrap() {
        let folder = folder.unwrap().path();
        assert!(folder.is_dir(), "{}: kernels live in folders", folder.display());
        let sub = folder.file_name().unwrap().to_string_lossy().to_string();
        for e in std::fs::read_dir(&folder).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "wgsl") {
                on_disk.insert(format!("{sub}/{}", p.file_name().unwrap().to_string_lossy()));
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
    let all = all_kernels();
    let kernels: BTreeSet<&str> = all.iter().map(|(f, _)| *f).collect();
    for (name, _) in wisp::shaders::SOURCES {
        if !name.starts_with("shared/") && !wisp::shaders::RENDER_SHADERS.contains(name) {
            assert!(
                kernels.contains(name),
                "kernel {name} has no dispatch constant (prims::KERNELS or a stage's kernel! declaration)"
            );
        }
    }
    for (file, wg) in &all {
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
    use wisp::sim::stages as S;
    let cases: &[(&str, &str, usize)] = &[
        ("prims/grid_sample.wgsl", "Grid", size_of::<wisp::grid::GridGpu>()),
        ("prims/rng_fill.wgsl", "RngParams", size_of::<testing::RngParams>()),
        (
            "prims/grid_sample.wgsl",
            "SampleParams",
            size_of::<testing::SampleParams>(),
        ),
        ("prims/splat.wgsl", "SplatParams", size_of::<splat::SplatParams>()),
        ("prims/tent_blur.wgsl", "BlurParams", size_of::<blur::BlurParams>()),
        ("prims/scan_reduce.wgsl", "ScanParams", size_of::<scan::ScanParams>()),
        ("prims/scan_down.wgsl", "ScanParams", size_of::<scan::ScanParams>()),
        (
            "prims/radix_histogram.wgsl",
            "RadixParams",
            size_of::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter.wgsl",
            "RadixParams",
            size_of::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter_subgroup.wgsl",
            "RadixParams",
            size_of::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter_serial.wgsl",
            "RadixParams",
            size_of::<sort::RadixParams>(),
        ),
        (
            "prims/float_keys.wgsl",
            "FloatKeyParams",
            size_of::<sort::FloatKeyParams>(),
        ),
        ("prims/bin_keys.wgsl", "BinParams", size_of::<binning::BinParams>()),
        (
            "prims/bin_ranges.wgsl",
            "RangeParams",
            size_of::<binning::RangeParams>(),
        ),
        ("emit/emit.wgsl", "SimParams", size_of::<P::SimParams>()),
        ("emit/emit.wgsl", "FrameParams", size_of::<P::FrameParams>()),
        ("emit/emit.wgsl", "TargetFrame", size_of::<P::TargetFrame>()),
        ("emit/emit.wgsl", "EmitterGpu", size_of::<S::emit::EmitterGpu>()),
        (
            "mesh_targets/mesh_sdf.wgsl",
            "MeshParams",
            size_of::<wisp::mesh::bvh::MeshParams>(),
        ),
        (
            "mesh_targets/mesh_refit.wgsl",
            "BvhNode",
            size_of::<wisp::mesh::bvh::BvhNode>(),
        ),
        (
            "mesh_targets/target_embed.wgsl",
            "Locator",
            size_of::<wisp::mesh::LocatorGpu>(),
        ),
        ("emit/emit.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        (
            "render/shadow_map.wgsl",
            "RenderParams",
            size_of::<S::render::RenderParams>(),
        ),
        (
            "render/composite_gather.wgsl",
            "GatherParams",
            size_of::<S::render::composite::GatherParams>(),
        ),
        ("advect/advect.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        (
            "redistribute/redistribute.wgsl",
            "RangeParams",
            size_of::<P::RangeParams>(),
        ),
        ("stats/marker_stats.wgsl", "RangeParams", size_of::<P::RangeParams>()),
        (
            "place/place_darts.wgsl",
            "BatchParams",
            size_of::<S::place::BatchParams>(),
        ),
        (
            "place/place_commit.wgsl",
            "BatchParams",
            size_of::<S::place::BatchParams>(),
        ),
        (
            "correspondence/swap.wgsl",
            "SwapParams",
            size_of::<S::correspondence::SwapParams>(),
        ),
        ("prims/count_add.wgsl", "CountParams", size_of::<count::CountParams>()),
        (
            "vortices/vortex_splat.wgsl",
            "VortexParams",
            size_of::<S::vortices::VortexParams>(),
        ),
        (
            "volume/blocks.wgsl",
            "VolumeParams",
            size_of::<wisp::volume::VolumeParams>(),
        ),
        (
            "volume/gather.wgsl",
            "VolumeParams",
            size_of::<wisp::volume::VolumeParams>(),
        ),
    ];
    for &(file, name, rust) in cases {
        assert_eq!(wgsl_struct_size(file, name) as usize, rust, "{file}: struct {name}");
    }
    assert_eq!(size_of::<wisp::grid::GridGpu>(), 48);
}
