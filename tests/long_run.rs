//! 2 000 frames of the turbulent sphere: finite, bounded, no splat overflow.

mod common;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::Simulation;

/// Stated bound on the kinetic energy of the vortex velocity grid
/// (Σ ½|u_v|² · cell³) for this scene: its peak over the first 150 frames is
/// about 0.014; ten times that means the layer is running away.
const VORTEX_ENERGY_BOUND: f64 = 0.15;

#[test]
fn two_thousand_turbulent_frames_stay_finite_and_bounded() {
    let mut scene = Scene::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenes/sphere-turbulent.toml"
    )))
    .unwrap();
    // Stability of the simulation is the question here, not pictures.
    scene.render = None;
    let mut sim = match common::gpu("two_thousand_turbulent_frames_stay_finite_and_bounded") {
        Some(g) => Simulation::gpu(&scene, &g.ctx).unwrap(),
        None => Simulation::cpu(&scene).unwrap(),
    };
    let mut peak = 0.0f64;
    for f in 0..2000 {
        sim.step().unwrap();
        if f % 25 == 24 {
            let s = sim.stats().unwrap();
            assert_eq!(s.nan_count, 0, "frame {f}: {s:?}");
            assert_eq!(s.splat_overflows, Some(0), "frame {f}");
            let e = s.vortex_energy.unwrap();
            assert!(
                e.is_finite() && e <= VORTEX_ENERGY_BOUND,
                "frame {f}: vortex energy {e}"
            );
            assert!(s.mean_vorticity.unwrap() <= 16.0 + 1e-3);
            peak = peak.max(e);
            if f == 1999 {
                assert!(s.inside_fraction >= 0.5, "{s:?}");
                eprintln!("2000 frames: vortex energy peak {peak:.4}, last {s:?}");
            }
        }
    }
}
