//! The long run of the hard-case catalogue: a turbulent morph for 10 000
//! frames (too slow for CI), with what must hold checked every frame — finite
//! stats, no NaN marker, no splat overflow, the energy bounded, the vortex
//! count under its capacity — and the figures that show it stays put: energy,
//! inside fraction, vortices and mean vorticity over the run, and the time a
//! frame takes. Exits non-zero when an invariant breaks.
//!
//! `cargo bench --bench soak` (defaults: `scenes/morph-turbulent.toml`, 20 000
//! markers, 10 000 frames, the parallel CPU path, no rendering);
//! `cargo bench --bench soak -- --frames 2000 --markers 1e5 --backend gpu`.

use std::path::Path;
use std::time::Instant;
use wisp::scene::Scene;
use wisp::sim::{FrameStats, Simulation};

fn arg(args: &[String], name: &str, default: &str) -> String {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
        .unwrap_or_else(|| default.to_string())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let frames: u32 = arg(&args, "--frames", "10000").parse().expect("--frames: a count");
    let markers = arg(&args, "--markers", "2e4")
        .parse::<f64>()
        .expect("--markers: a count") as u64;
    let backend = arg(&args, "--backend", "cpu");
    let scene_path = arg(
        &args,
        "--scene",
        concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/morph-turbulent.toml"),
    );
    let mut scene = Scene::load(Path::new(&scene_path)).expect("scene");
    scene.render = None;
    let mut scene = wisp::bench::scaled(&scene, markers);
    scene.frames = frames;
    let mut sim = match backend.as_str() {
        "gpu" => Simulation::gpu(&scene, &wisp::GpuContext::headless().expect("a GPU adapter")),
        "twin" => Simulation::twin(&scene),
        _ => Simulation::cpu(&scene),
    }
    .expect("simulation");
    let capacity = scene.turbulence.as_ref().map_or(0, |t| t.capacity);
    let g = scene.grid();
    let n = scene.control.count as f64;
    let bound = n * (2.0 * (g.max_corner() - g.origin).length() as f64).powi(2);
    println!(
        "soak: {} ({} markers, {} control particles, vortex capacity {capacity}), {frames} frames, backend {backend}",
        scene_path,
        scene.total_markers(),
        scene.control.count
    );
    println!(
        "{:>6} {:>12} {:>8} {:>8} {:>10} {:>12} {:>10}",
        "frame", "energy/ctrl", "inside", "vortices", "|ω| mean", "vortex E", "ms/frame"
    );
    let t0 = Instant::now();
    let mut window = Instant::now();
    let mut broken = Vec::new();
    let mut rows: Vec<FrameStats> = Vec::new();
    for f in 0..frames {
        sim.step().expect("step");
        let s = sim.stats().expect("stats");
        let finite = [s.energy, s.inside_fraction, s.mean_abs_sdf, s.mean_marker_speed]
            .iter()
            .chain(s.mean_vorticity.iter())
            .chain(s.vortex_energy.iter())
            .all(|x| x.is_finite());
        if !finite || s.nan_count > 0 || s.splat_overflows.unwrap_or(0) > 0 || s.energy > bound {
            broken.push(format!("frame {f}: {s:?}"));
        }
        if s.vortices.unwrap_or(0) > capacity {
            broken.push(format!(
                "frame {f}: {} vortices over capacity {capacity}",
                s.vortices.unwrap_or(0)
            ));
        }
        if f % 500 == 499 || f + 1 == frames {
            let ms = window.elapsed().as_secs_f64() * 1e3 / if f % 500 == 499 { 500.0 } else { (f % 500 + 1) as f64 };
            window = Instant::now();
            println!(
                "{:>6} {:>12.3e} {:>8.3} {:>8} {:>10.3} {:>12.4} {:>10.2}",
                f,
                s.energy / s.controls.max(1) as f64,
                s.inside_fraction,
                s.vortices.unwrap_or(0),
                s.mean_vorticity.unwrap_or(0.0),
                s.vortex_energy.unwrap_or(0.0),
                ms
            );
        }
        rows.push(s);
    }
    // The second half (the last target held): how much the shape wanders.
    let half = &rows[rows.len() / 2..];
    let range = |f: &dyn Fn(&FrameStats) -> f64| {
        half.iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
    };
    let (ilo, ihi) = range(&|s| s.inside_fraction);
    let (elo, ehi) = range(&|s| s.energy / s.controls.max(1) as f64);
    let (vlo, vhi) = range(&|s| s.vortices.unwrap_or(0) as f64);
    println!(
        "second half: inside {ilo:.3} to {ihi:.3}; energy/ctrl {elo:.3e} to {ehi:.3e}; vortices {vlo} to {vhi}; \
         {:.1} s in all ({:.2} ms a frame)",
        t0.elapsed().as_secs_f64(),
        t0.elapsed().as_secs_f64() * 1e3 / frames as f64
    );
    if broken.is_empty() {
        println!("invariants held on every frame");
    } else {
        for b in broken.iter().take(10) {
            println!("BROKEN {b}");
        }
        std::process::exit(1);
    }
}
