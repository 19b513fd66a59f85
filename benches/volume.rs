//! The volume export of a gathered sphere (`scenes/sphere.toml` after 60
//! frames on the GPU) at several export resolutions: the GPU path (splat,
//! blur, block flags, scan, gather and the readback of the active blocks,
//! through one reused plan, as the exporter runs it) beside the CPU twins,
//! the readback it saves, and the file's size (zlib, raw, half floats with
//! zlib) and zlib encoding time.
//!
//! `cargo bench --bench volume` (resolutions: `WISP_BENCH_CELLS=64,128,256`).

use std::path::Path;
use std::time::Instant;
use wisp::scene::Scene;
use wisp::sim::Simulation;
use wisp::vdb::{self, Compression};
use wisp::volume::{self, ActiveBlocks, DensityPlan, VolumePipelines, VolumeSpec};
use wisp::{GpuContext, Primitives};

fn best_ms(mut f: impl FnMut() -> f64) -> f64 {
    f();
    (0..3).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn main() {
    let cells: Vec<u32> = std::env::var("WISP_BENCH_CELLS")
        .unwrap_or_else(|_| "64,128,256".into())
        .split(',')
        .map(|s| s.trim().parse().expect("WISP_BENCH_CELLS: numbers like 64,128"))
        .collect();
    let ctx = GpuContext::headless().unwrap_or_else(|e| {
        eprintln!("volume bench: {e}");
        std::process::exit(1)
    });
    println!(
        "adapter: {} ({:?}, {:?}); wall clock around a waited submit and the readback",
        ctx.info.name, ctx.info.backend, ctx.info.device_type
    );
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere.toml"));
    let mut scene = Scene::load(path).expect("scene");
    scene.render = None;
    let mut sim = Simulation::gpu(&scene, &ctx).expect("simulation");
    for _ in 0..60 {
        sim.step().expect("step");
    }
    let _ = sim.stats().expect("stats");
    let view = sim.view().expect("GPU simulation");
    let slots = sim.marker_slots().expect("markers");
    let prims = Primitives::new(&ctx).expect("pipelines");
    let pipes = VolumePipelines::new(&ctx).expect("volume pipelines");
    println!("scene sphere.toml, frame 59, {} markers", slots.len());
    println!(
        "{:>6} {:>12} {:>7} {:>8} {:>8} {:>9} {:>9} {:>8} {:>8} {:>8} {:>8}",
        "cells", "grid", "blocks", "GPU ms", "twin ms", "readback", "dense", "zlib B", "raw B", "half B", "zlib ms"
    );
    for &c in &cells {
        let mut s = scene.clone();
        s.export.vdb_cells = Some(c);
        let spec = VolumeSpec::from_scene(&s);
        let g = spec.grid;
        // As the exporter does: one plan, run once per exported frame.
        let plan = DensityPlan::new(
            &ctx,
            &prims,
            &pipes,
            view.markers.positions,
            slots.len() as u32,
            &g,
            spec.radius,
        )
        .expect("GPU plan");
        let mut gpu = None;
        let gpu_ms = best_ms(|| {
            let t = Instant::now();
            gpu = Some(plan.run(&ctx, &prims, &pipes).expect("GPU export"));
            t.elapsed().as_secs_f64() * 1e3
        });
        drop(plan);
        let t = Instant::now();
        let dense = volume::density_cpu(&g, spec.radius, &slots).expect("twin");
        let cpu = ActiveBlocks::from_dense(&g, &dense).expect("twin blocks");
        let cpu_ms = t.elapsed().as_secs_f64() * 1e3;
        let gpu = gpu.expect("ran");
        assert_eq!(gpu.ids, cpu.ids, "GPU and twin blocks differ");
        let grid = spec.density_grid(&gpu).expect("grid");
        let mut zlib = Vec::new();
        let zlib_ms = best_ms(|| {
            let t = Instant::now();
            zlib = vdb::encode(&[grid.clone().into()], Compression::Zlib).expect("encode");
            t.elapsed().as_secs_f64() * 1e3
        });
        let raw = vdb::encode(&[grid.clone().into()], Compression::None).expect("encode");
        let mut half_grid = grid.clone();
        half_grid.save_half = true;
        let half = vdb::encode(&[half_grid.into()], Compression::Zlib).expect("encode");
        println!(
            "{:>6} {:>12} {:>7} {:>8.1} {:>8.1} {:>7.2}MB {:>7.2}MB {:>8} {:>8} {:>8} {:>8.1}",
            c,
            format!("{}x{}x{}", g.dims.x, g.dims.y, g.dims.z),
            gpu.ids.len(),
            gpu_ms,
            cpu_ms,
            (gpu.values.len() * 4) as f64 / 1e6,
            (g.n_cells() * 4) as f64 / 1e6,
            zlib.len(),
            raw.len(),
            half.len(),
            zlib_ms
        );
    }
}
