//! The parallel CPU backend against the single-threaded twins: the same
//! bytes (markers, controls, assignment, stats, frames) for every shipped
//! feature, at any thread count.

use glam::Vec4;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::{BackendKind, Simulation};

fn bits(v: &[Vec4]) -> Vec<[u32; 4]> {
    v.iter().map(|x| x.to_array().map(f32::to_bits)).collect()
}

/// Everything a run's files are made of, after `frames` frames.
#[derive(PartialEq, Debug)]
struct Outcome {
    stats: Vec<String>,
    markers: Vec<[u32; 4]>,
    controls: Vec<[u32; 4]>,
    targets: Vec<[u32; 4]>,
    assignment: Vec<u32>,
    image: Option<Vec<u8>>,
}

fn run(mut sim: Simulation, frames: u32) -> Outcome {
    let mut stats = Vec::new();
    for _ in 0..frames {
        sim.step().unwrap();
        // Everything but the backend's own name.
        let st = wisp::sim::FrameStats {
            backend: "",
            ..sim.stats().unwrap()
        };
        stats.push(serde_json::to_string(&st).unwrap());
    }
    let (c, t, a) = sim.controls().unwrap();
    Outcome {
        stats,
        markers: bits(&sim.markers().unwrap()),
        controls: bits(&c),
        targets: bits(&t),
        assignment: a,
        image: sim.image().unwrap().map(|i| i.rgba),
    }
}

fn small(name: &str, markers: u64) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
    let mut sc = wisp::bench::scaled(&Scene::load(&path).unwrap(), markers);
    sc.control.count = sc.control.count.min(2000);
    if let Some(r) = &mut sc.render {
        (r.width, r.height) = (200, 150);
    }
    for (k, t) in sc.targets.iter_mut().enumerate().skip(1) {
        t.from_frame = 3 * k as u32;
    }
    sc
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

#[test]
fn the_parallel_cpu_path_is_the_twin_bit_for_bit_at_any_thread_count() {
    // Rendering, turbulence, target switches, a mesh target, a mesh emitter
    // with velocities, a deforming mesh collider (its lattice built).
    for (name, frames) in [
        ("sphere-turbulent.toml", 6),
        ("morph.toml", 8),
        ("teapot.toml", 4),
        ("spout.toml", 4),
        ("walker.toml", 3),
    ] {
        let sc = small(name, 60_000);
        let twin = run(Simulation::twin(&sc).unwrap(), frames);
        assert!(twin.stats.len() == frames as usize && !twin.markers.is_empty());
        for threads in [1, 2, 3] {
            let sim = Simulation::cpu(&sc).unwrap();
            assert_eq!(sim.backend(), BackendKind::Cpu);
            let cpu = in_pool(threads, || run(sim, frames));
            assert!(cpu.stats == twin.stats, "{name}, {threads} threads: stats differ");
            assert!(cpu.markers == twin.markers, "{name}, {threads} threads: markers differ");
            assert!(
                cpu.controls == twin.controls && cpu.targets == twin.targets && cpu.assignment == twin.assignment,
                "{name}, {threads} threads: control particles differ"
            );
            assert!(cpu.image == twin.image, "{name}, {threads} threads: frames differ");
        }
    }
}

#[test]
fn the_parallel_primitives_are_the_twins_at_sizes_that_split() {
    use wisp::prims::{blur, sort, splat};
    let grid = wisp::Grid::cube(-1.0, 2.0, 48).unwrap();
    let mut s = wisp::rng::Stream::new(3, 0);
    let pts: Vec<Vec4> = (0..300_000)
        .map(|_| Vec4::new(s.range(-1.1, 1.1), s.range(-1.1, 1.1), s.range(-1.1, 1.1), 0.0))
        .collect();
    let sp = splat::SplatParams::new(
        &grid,
        pts.len() as u32,
        splat::SplatScale::for_particles(300_000).unwrap(),
    );
    let mut a = vec![0i32; grid.n_cells()];
    splat::splat(&sp, &pts, &mut a, &mut [0; 2]);
    for threads in [1, 2, 5] {
        let mut b = vec![0i32; grid.n_cells()];
        in_pool(threads, || splat::splat_par(&sp, &pts, &mut b));
        assert_eq!(a, b, "splat, {threads} threads");
    }
    let f: Vec<f32> = a.iter().map(|&v| v as f32 / 1024.0).collect();
    let t = blur::tent_blur_3d(grid.dims, 3, &f).unwrap();
    let p = in_pool(3, || blur::tent_blur_3d_par(grid.dims, 3, &f).unwrap());
    assert!(t.iter().zip(&p).all(|(x, y)| x.to_bits() == y.to_bits()), "blur");
    // Many equal keys: the stable order must come out of the parallel sort too.
    let keys: Vec<u32> = (0..400_000u32).map(|i| wisp::rng::mix(i) % 5000).collect();
    let (mut k1, mut v1) = (keys.clone(), (0..keys.len() as u32).collect::<Vec<_>>());
    sort::radix_sort(&mut k1, Some(&mut v1), 32);
    let (mut k2, mut v2) = (keys, (0..k1.len() as u32).collect::<Vec<_>>());
    in_pool(3, || sort::sort_indexed_par(&mut k2, &mut v2));
    assert!(k1 == k2 && v1 == v2, "sort");
}

/// The bin-by-bin Shepard gather of the parallel path against the twin's
/// cell-by-cell one, bit for bit: bins of 4–5 cells a side (the shipped
/// scenes' shape), of 10–11 (many rounds of eight cells a bin), narrower
/// than a cell (a bin holds one cell or none), and on a flat domain (64 × 32
/// × 64 cells: bins as wide as the widest axis needs, the last ones short)
/// and of 32 cells a side (two bins a side), at 1 and 3 threads.
#[test]
fn the_parallel_shepard_gather_is_the_twin() {
    use wisp::sim::stages::control_velocity as cv;
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sphere-turbulent.toml");
    let flat = ([-1.0, -0.45, -1.0], [1.0, 0.55, 1.0]);
    for (count, radius, domain) in [
        (20_000u32, 0.15f32, None),
        (2_000, 0.3, None),
        (20_000, 0.02, None),
        (20_000, 0.15, Some(flat)),
        (1_000, 0.9, None),
    ] {
        let mut sc = Scene::load(&path).unwrap();
        sc.control.count = count;
        sc.control.velocity_radius = radius;
        if let Some((min, max)) = domain {
            (sc.domain.min, sc.domain.max) = (min, max);
        }
        let sim = wisp::sim::params::SimParams::from_scene(&sc);
        if domain.is_some() {
            assert_eq!(sim.grid().dims, glam::UVec3::new(64, 32, 64), "the flat domain's grid");
        }
        let n = count as usize;
        let mut s = wisp::rng::Stream::new(count ^ radius.to_bits(), 0);
        let mut r = |lo: f32, hi: f32| Vec4::new(s.range(lo, hi), s.range(lo, hi), s.range(lo, hi), 0.0);
        let mut cp: Vec<Vec4> = (0..n).map(|_| r(-0.6, 0.5)).collect();
        let cvel: Vec<Vec4> = (0..n).map(|_| r(-2.0, 2.0)).collect();
        for p in cp.iter_mut().skip(n - n / 40) {
            *p = Vec4::splat(f32::NAN); // not yet placed
        }
        let bins = wisp::prims::binning::bin(&sim.bins(), &cp);
        let (mut sp, mut sv) = (vec![Vec4::ZERO; n], vec![Vec4::ZERO; n]);
        cv::bin_gather(&sim, &bins.order, &cp, &cvel, &mut sp, &mut sv);
        let cells = sim.grid().n_cells();
        let mut twin = vec![Vec4::ZERO; cells];
        cv::shepard(&sim, &bins.ranges, &sp, &sv, &mut twin);
        let nonzero = twin.iter().filter(|v| **v != Vec4::ZERO).count();
        assert!(
            nonzero > 10_000 && nonzero < cells,
            "r_v {radius}: {nonzero} cells reached"
        );
        for threads in [1, 3] {
            let mut par = vec![Vec4::splat(f32::NAN); cells];
            in_pool(threads, || cv::shepard_par(&sim, &bins.ranges, &sp, &sv, &mut par));
            assert!(
                bits(&par) == bits(&twin),
                "r_v {radius}, {threads} threads: differs from the twin"
            );
        }
    }
}
