//! The turbulent sphere over many frames: finite, bounded, no splat overflow.
//! 1 000 frames on the path `--backend auto` takes (a hardware GPU, else the
//! parallel CPU path), and 150 frames of the GPU executor on whatever adapter
//! there is, lavapipe included. These were 2 000 and 300 until the whole CI run
//! neared its 45 minutes (this file alone took 7 of them on a 2-core machine);
//! the 10 000-frame soak is `cargo bench --bench soak`, with its figures in
//! docs/performance.md.

mod common;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::Simulation;

/// Stated bound on the kinetic energy of the vortex velocity grid
/// (Σ ½|u_v|² · cell³) for this scene: its peak over the first 150 frames is
/// about 0.014; ten times that means the layer is running away.
const VORTEX_ENERGY_BOUND: f64 = 0.15;

fn scene() -> Scene {
    let mut scene = Scene::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/sphere-turbulent.toml"
    )))
    .unwrap();
    // Stability of the simulation is the question here, not pictures.
    scene.render = None;
    scene
}

/// `frames` frames, checked every 25 (and the shape held at the end).
fn run_checked(mut sim: Simulation, frames: u32, what: &str) {
    let mut peak = 0.0f64;
    for f in 0..frames {
        sim.step().unwrap();
        if f % 25 == 24 || f + 1 == frames {
            let s = sim.stats().unwrap();
            assert_eq!(s.nan_count, 0, "{what}, frame {f}: {s:?}");
            assert_eq!(s.splat_overflows, Some(0), "{what}, frame {f}");
            let e = s.vortex_energy.unwrap();
            assert!(
                e.is_finite() && e <= VORTEX_ENERGY_BOUND,
                "{what}, frame {f}: vortex energy {e}"
            );
            assert!(s.mean_vorticity.unwrap() <= 16.0 + 1e-3, "{what}, frame {f}");
            peak = peak.max(e);
            if f + 1 == frames {
                assert!(s.inside_fraction >= 0.5, "{what}: {s:?}");
                eprintln!("{what}, {frames} frames: vortex energy peak {peak:.4}, last {s:?}");
            }
        }
    }
}

#[test]
fn a_thousand_turbulent_frames_stay_finite_and_bounded() {
    let scene = scene();
    let hardware = common::gpu("a_thousand_turbulent_frames_stay_finite_and_bounded")
        .filter(|g| !wisp::backend::is_software(&g.ctx.info));
    match hardware {
        Some(g) => run_checked(Simulation::gpu(&scene, &g.ctx).unwrap(), 1000, "gpu"),
        None => run_checked(Simulation::cpu(&scene).unwrap(), 1000, "cpu (no hardware GPU)"),
    }
}

#[test]
fn a_hundred_and_fifty_turbulent_frames_on_the_gpu_executor_stay_bounded() {
    let Some(g) = common::gpu("a_hundred_and_fifty_turbulent_frames_on_the_gpu_executor_stay_bounded") else {
        return;
    };
    run_checked(Simulation::gpu(&scene(), &g.ctx).unwrap(), 150, "gpu executor");
}
