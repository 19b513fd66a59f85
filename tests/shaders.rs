//! Every WGSL file parses and validates through naga with its includes, every
//! kernel's workgroup size matches the Rust constant that dispatches it, every
//! stage kernel's binding struct names its bindings in the kernel's order, the
//! folders of `wgsl/` mirror the stage modules, and every shared struct's Rust
//! size (encase's, for the parameter structs) equals its WGSL size. No GPU needed.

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
                // (render stages under wgsl/render/ beside src/sim/stages/render/;
                // the collider sdf refits its tree with the mesh targets' refit).
                let module = s.module().trim_start_matches("src/sim/stages/");
                let mesh = matches!(module, "targets.rs" | "colliders.rs");
                assert!(
                    module.starts_with(folder) || (folder == "mesh_targets" && mesh),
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

/// encase's size of `T` as a uniform: the uniform address space's layout
/// rules hold (encase panics otherwise), and the size is the one
/// `gpu::uniform_bytes` writes.
fn uniform_size<T: encase::ShaderType + encase::ShaderSize>() -> usize {
    T::assert_uniform_compat();
    T::SHADER_SIZE.get() as usize
}

/// encase's size of `T` as a storage array element (its stride: every
/// element size is a multiple of its alignment).
fn storage_size<T: encase::ShaderType + encase::ShaderSize>() -> usize {
    T::SHADER_SIZE.get() as usize
}

#[test]
fn shared_struct_sizes_match() {
    // The parameter structs are laid out by encase (gpu::uniform_bytes and
    // storage_bytes write them), so it is encase's size that must be WGSL's;
    // BvhNode, bulk storage data, is bytemuck Pod and its Rust size counts.
    use wisp::prims::*;
    use wisp::sim::params as P;
    use wisp::sim::stages as S;
    let cases: &[(&str, &str, usize)] = &[
        ("prims/grid_sample.wgsl", "Grid", uniform_size::<wisp::grid::GridGpu>()),
        ("prims/rng_fill.wgsl", "RngParams", uniform_size::<testing::RngParams>()),
        (
            "prims/grid_sample.wgsl",
            "SampleParams",
            uniform_size::<testing::SampleParams>(),
        ),
        ("prims/splat.wgsl", "SplatParams", uniform_size::<splat::SplatParams>()),
        ("prims/tent_blur.wgsl", "BlurParams", uniform_size::<blur::BlurParams>()),
        (
            "prims/scan_reduce.wgsl",
            "ScanParams",
            uniform_size::<scan::ScanParams>(),
        ),
        ("prims/scan_down.wgsl", "ScanParams", uniform_size::<scan::ScanParams>()),
        (
            "prims/radix_histogram.wgsl",
            "RadixParams",
            uniform_size::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter.wgsl",
            "RadixParams",
            uniform_size::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter_subgroup.wgsl",
            "RadixParams",
            uniform_size::<sort::RadixParams>(),
        ),
        (
            "prims/radix_scatter_serial.wgsl",
            "RadixParams",
            uniform_size::<sort::RadixParams>(),
        ),
        (
            "prims/float_keys.wgsl",
            "FloatKeyParams",
            uniform_size::<sort::FloatKeyParams>(),
        ),
        ("prims/bin_keys.wgsl", "BinParams", uniform_size::<binning::BinParams>()),
        (
            "prims/bin_ranges.wgsl",
            "RangeParams",
            uniform_size::<binning::RangeParams>(),
        ),
        (
            "prims/count_add.wgsl",
            "CountParams",
            uniform_size::<count::CountParams>(),
        ),
        (
            "render/smoke_draw.wgsl",
            "DrawParams",
            uniform_size::<S::render::DrawParams>(),
        ),
        ("emit/emit.wgsl", "SimParams", uniform_size::<P::SimParams>()),
        ("emit/emit.wgsl", "FrameParams", uniform_size::<P::FrameParams>()),
        ("emit/emit.wgsl", "TargetFrame", uniform_size::<P::TargetFrame>()),
        (
            "forces/control_forces.wgsl",
            "Force",
            uniform_size::<S::forces::ForceGpu>(),
        ),
        (
            "forces/control_forces.wgsl",
            "ForceParams",
            uniform_size::<S::forces::ForceParams>(),
        ),
        ("emit/emit.wgsl", "EmitterGpu", storage_size::<S::emit::EmitterGpu>()),
        ("emit/emit_mesh.wgsl", "EmitterFrame", uniform_size::<P::EmitterFrame>()),
        (
            "emit/emit_mesh.wgsl",
            "EmitMeshParams",
            uniform_size::<S::emit::EmitMeshParams>(),
        ),
        (
            "emit/emit_velocity.wgsl",
            "EmitVelParams",
            uniform_size::<S::emit::EmitVelParams>(),
        ),
        (
            "place/place_commit.wgsl",
            "EmitVelParams",
            uniform_size::<S::emit::EmitVelParams>(),
        ),
        ("emit/emit.wgsl", "RangeParams", uniform_size::<P::RangeParams>()),
        ("advect/advect.wgsl", "RangeParams", uniform_size::<P::RangeParams>()),
        (
            "redistribute/redistribute.wgsl",
            "RangeParams",
            uniform_size::<P::RangeParams>(),
        ),
        (
            "stats/marker_stats.wgsl",
            "RangeParams",
            uniform_size::<P::RangeParams>(),
        ),
        (
            "mesh_targets/mesh_sdf.wgsl",
            "MeshParams",
            uniform_size::<wisp::mesh::bvh::MeshParams>(),
        ),
        (
            "mesh_targets/mesh_refit.wgsl",
            "BvhNode",
            std::mem::size_of::<wisp::mesh::bvh::BvhNode>(),
        ),
        (
            "mesh_targets/target_embed.wgsl",
            "Locator",
            uniform_size::<wisp::mesh::LocatorGpu>(),
        ),
        (
            "render/shadow_map.wgsl",
            "RenderParams",
            uniform_size::<S::render::RenderParams>(),
        ),
        (
            "render/composite_gather.wgsl",
            "GatherParams",
            uniform_size::<S::render::composite::GatherParams>(),
        ),
        (
            "place/place_darts.wgsl",
            "BatchParams",
            uniform_size::<S::place::BatchParams>(),
        ),
        (
            "place/place_commit.wgsl",
            "BatchParams",
            uniform_size::<S::place::BatchParams>(),
        ),
        (
            "correspondence/swap.wgsl",
            "SwapParams",
            uniform_size::<S::correspondence::SwapParams>(),
        ),
        (
            "vortices/vortex_splat.wgsl",
            "VortexParams",
            uniform_size::<S::vortices::VortexParams>(),
        ),
        (
            "volume/blocks.wgsl",
            "VolumeParams",
            uniform_size::<wisp::volume::VolumeParams>(),
        ),
        (
            "volume/gather.wgsl",
            "VolumeParams",
            uniform_size::<wisp::volume::VolumeParams>(),
        ),
        #[cfg(feature = "view")]
        ("view/blit.wgsl", "Blit", uniform_size::<wisp::view::blit::BlitParams>()),
    ];
    for &(file, name, rust) in cases {
        assert_eq!(wgsl_struct_size(file, name) as usize, rust, "{file}: struct {name}");
    }
    assert_eq!(uniform_size::<wisp::grid::GridGpu>(), 48);
}
