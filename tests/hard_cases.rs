//! The catalogue of hard cases that break particle methods, each a scene run
//! on both backends with what must hold: every statistic finite, no marker
//! turned NaN, every marker finite and inside the grid (advection stops a
//! marker at the grid's boundary), control
//! particles finite, the correspondence energy bounded by the domain's size,
//! and the GPU and the twin in step (same control counts, energies within the
//! tolerance the scene runs use). Cases a scene may not express are refused
//! with a message naming the key; that is tested too.

mod common;
use glam::{Vec3, Vec4};
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::{FrameStats, Simulation};

const BASE: &str = r#"
seed = 4
frames = 400
dt = {dt}
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 24
{emitters}
[control]
count = 800
marker_radius = 0.1
control_radius = 0.1
darts = 20000
swaps = 4000
{control}
[redistribute]
count = 4000
{turbulence}
{targets}
"#;

struct Case<'a> {
    name: &'a str,
    dt: &'a str,
    emitters: &'a str,
    control: &'a str,
    turbulence: &'a str,
    targets: &'a str,
    frames: u32,
}

impl Case<'_> {
    fn text(&self) -> String {
        BASE.replace("{dt}", self.dt)
            .replace("{emitters}", self.emitters)
            .replace("{control}", self.control)
            .replace("{turbulence}", self.turbulence)
            .replace("{targets}", self.targets)
    }
    fn scene(&self) -> Scene {
        Scene::parse(&self.text(), Path::new(&format!("{}.toml", self.name)))
            .unwrap_or_else(|e| panic!("{}: {e}", self.name))
    }
}

const BOX: &str = r#"[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.2, 0.6, 1.2]
markers = 30000"#;

const SPHERE_TARGET: &str = r#"[[target]]
shape = "sphere"
radius = 0.45"#;

fn finite(s: &FrameStats) -> bool {
    [s.energy, s.inside_fraction, s.mean_abs_sdf, s.mean_marker_speed]
        .iter()
        .chain(s.mean_vorticity.iter())
        .chain(s.vortex_energy.iter())
        .all(|x| x.is_finite())
}

/// Run the case on one backend; check the invariants every frame; return the stats.
fn run(case: &Case, sim: &mut Simulation) -> Vec<FrameStats> {
    let sc = sim.scene().clone();
    let g = sc.grid();
    let (lo, hi) = (g.origin, g.max_corner());
    let n = sc.control.count as f64;
    let bound = n * (2.0 * (hi - lo).length() as f64).powi(2);
    let what = format!("{} ({:?})", case.name, sim.backend());
    let mut out = Vec::new();
    for f in 0..case.frames {
        sim.step().unwrap_or_else(|e| panic!("{what} frame {f}: {e}"));
        let s = sim.stats().unwrap();
        assert!(finite(&s), "{what} frame {f}: non-finite stats {s:?}");
        assert_eq!(s.nan_count, 0, "{what} frame {f}: markers turned NaN");
        assert!(s.energy <= bound, "{what} frame {f}: energy {} above {bound}", s.energy);
        assert_eq!(
            s.splat_overflows.unwrap_or(0),
            0,
            "{what} frame {f}: vortex splat overflowed"
        );
        out.push(s);
    }
    let markers = sim.markers().unwrap();
    for (i, p) in markers.iter().enumerate() {
        let q = p.truncate();
        assert!(q.is_finite(), "{what}: marker {i} is {p}");
        // Emitted inside, a marker stops at the grid's boundary rather than leave it.
        assert!(
            q.cmpge(lo).all() && q.cmple(hi).all(),
            "{what}: marker {i} at {q} outside the grid {lo} .. {hi}"
        );
    }
    let (c, t, a) = sim.controls().unwrap();
    assert!(
        c.iter().chain(&t).all(|p: &Vec4| p.truncate().is_finite()),
        "{what}: controls"
    );
    let mut sorted = a.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), a.len(), "{what}: the assignment is not injective");
    out
}

/// Both backends (the GPU when there is one), and the two kept in step.
fn both(case: &Case) -> Vec<FrameStats> {
    let sc = case.scene();
    let cpu = run(case, &mut Simulation::cpu(&sc).unwrap());
    if let Some(g) = common::gpu(case.name) {
        let gpu = run(case, &mut Simulation::gpu(&sc, &g.ctx).unwrap());
        for (a, b) in gpu.iter().zip(&cpu) {
            assert_eq!(
                a.controls, b.controls,
                "{}: frame {}: control counts",
                case.name, a.frame
            );
            assert_eq!(a.markers, b.markers);
        }
        // The trajectories are chaotic over long runs; the early frames agree closely.
        for (a, b) in gpu.iter().zip(&cpu).take(10) {
            let tol = 0.01 * b.energy.abs().max(1e-6) + 1e-9;
            assert!(
                (a.energy - b.energy).abs() <= tol,
                "{}: frame {}: energy GPU {} CPU {}",
                case.name,
                a.frame,
                a.energy,
                b.energy
            );
        }
    }
    cpu
}

fn case<'a>(name: &'a str) -> Case<'a> {
    Case {
        name,
        dt: "0.0333333",
        emitters: BOX,
        control: "",
        turbulence: "",
        targets: SPHERE_TARGET,
        frames: 40,
    }
}

#[test]
fn all_markers_in_one_cell() {
    let s = both(&Case {
        emitters: r#"[[emitter]]
shape = "box"
center = [0.04, 0.04, 0.04]
size = [0.0001, 0.0001, 0.0001]
markers = 30000"#,
        ..case("all_markers_in_one_cell")
    });
    assert!(s[0].controls >= 1, "a control particle is placed in the one cell");
}

#[test]
fn markers_on_the_domain_faces_and_corners() {
    both(&Case {
        emitters: r#"[[emitter]]
shape = "box"
center = [0.0, 0.0, 0.0]
size = [2.0, 2.0, 2.0]
markers = 20000
[[emitter]]
shape = "box"
center = [0.9999995, 0.9999995, 0.9999995]
size = [0.000001, 0.000001, 0.000001]
markers = 2000
[[emitter]]
shape = "box"
center = [-0.9999995, -0.9999995, -0.9999995]
size = [0.000001, 0.000001, 0.000001]
markers = 2000"#,
        ..case("markers_on_the_domain_faces_and_corners")
    });
}

#[test]
fn an_emitter_partly_outside_the_domain_is_refused_naming_it() {
    let c = Case {
        emitters: r#"[[emitter]]
shape = "sphere"
center = [0.9, 0.0, 0.0]
radius = 0.3
markers = 1000"#,
        ..case("partly_outside")
    };
    let e = Scene::parse(&c.text(), Path::new("partly_outside.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("emitter[0]") && e.contains("outside the domain"), "{e}");
}

#[test]
fn zero_markers_for_a_while() {
    let s = both(&Case {
        emitters: r#"[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.2, 0.6, 1.2]
markers = 20000
start_frame = 12
rate = 2000"#,
        ..case("zero_markers_for_a_while")
    });
    assert!(s[..12]
        .iter()
        .all(|f| f.markers == 0 && f.controls == 0 && f.inside_fraction == 0.0));
    assert!(s[20].markers > 0 && s[20].controls > 0);
}

#[test]
fn the_smallest_and_the_largest_target_the_scene_allows() {
    // One cell is 2/24 wide: a sphere of radius just over one cell.
    let s = both(&Case {
        targets: r#"[[target]]
shape = "sphere"
radius = 0.09"#,
        ..case("smallest_target")
    });
    // (Finite stats are checked every frame by `both`.) The tiny target is
    // sampled and pulls: some smoke ends inside it.
    let last = s.last().unwrap();
    assert!(
        last.inside_fraction > 0.0,
        "nothing reached the one-cell sphere: {last:?}"
    );
    both(&Case {
        targets: r#"[[target]]
shape = "box"
size = [2.0, 2.0, 2.0]"#,
        ..case("largest_target")
    });
}

#[test]
fn strongest_attraction_without_damping() {
    let s = both(&Case {
        control: "attraction = 10000.0\ndamping = 0.0",
        frames: 60,
        ..case("strongest_attraction_without_damping")
    });
    // The control particles reach their targets and stay near them.
    let last = s.last().unwrap();
    assert!(last.energy / last.controls as f64 <= 0.05, "{last:?}");
}

/// Control particles with no markers near them: pulled hard to a target far
/// across the domain, they outrun the smoke and the marker density at them
/// falls to zero (the Shepard weights, the density-ratio test and the
/// redistribution then see empty cells); the density ratio at both ends of
/// its range, so placement accepts almost nothing or almost everything.
#[test]
fn control_particles_with_no_markers_near_them() {
    for ratio in ["0.001", "1000.0"] {
        let control = format!("attraction = 10000.0\ndamping = 0.0\ndensity_ratio = {ratio}");
        let s = both(&Case {
            control: &control,
            targets: "[[target]]\nshape = \"sphere\"\nradius = 0.2\n[[target.keyframe]]\nframe = 0\nposition = [0.7, 0.7, 0.7]",
            frames: 40,
            ..case("control_particles_with_no_markers_near_them")
        });
        assert!(s.iter().all(|f| f.markers == 30_000), "ratio {ratio}: markers kept");
        assert!(s.last().unwrap().controls > 0, "ratio {ratio}: {:?}", s.last());
    }
}

#[test]
fn the_longest_time_step() {
    both(&Case {
        dt: "1.0",
        frames: 30,
        ..case("the_longest_time_step")
    });
}

#[test]
fn vortices_at_one_point_with_the_smallest_radius() {
    // One cell is 2/24 wide: radius at its minimum of half a cell.
    let s = both(&Case {
        emitters: r#"[[emitter]]
shape = "box"
center = [0.04, 0.04, 0.04]
size = [0.0001, 0.0001, 0.0001]
markers = 30000"#,
        turbulence: "[turbulence]\ncapacity = 400\nradius = 0.041667\nradius_spread = 0.0\nmagnitude = 16.0\nmagnitude_spread = 0.0\nspawn_darts = 4000\nspawn_density = 0.0",
        ..case("vortices_at_one_point")
    });
    assert!(s.iter().any(|f| f.vortices.unwrap() > 0), "vortices spawned");
}

#[test]
fn a_switch_to_a_disjoint_target_across_the_domain() {
    let s = both(&Case {
        targets: r#"[[target]]
shape = "sphere"
radius = 0.25
[[target.keyframe]]
frame = 0
position = [-0.65, -0.65, -0.65]
[[target]]
shape = "box"
size = [0.4, 0.4, 0.4]
from_frame = 20
[[target.keyframe]]
frame = 0
position = [0.7, 0.7, 0.7]"#,
        frames: 70,
        ..case("switch_across_the_domain")
    });
    // The smoke crossed over: more inside the second target at the end than at the switch.
    assert!(s[69].inside_fraction > s[20].inside_fraction, "{:?} {:?}", s[20], s[69]);
}

#[test]
fn a_needle_mesh_and_a_sliver_mesh() {
    let dir = std::env::temp_dir().join(format!("wisp-hard-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A needle along x (1.6 long, 0.18 thick: about two cells) and a sliver
    // plate (1.4 x 1.4 x 0.18).
    for (name, size) in [("needle", [1.6f32, 0.18, 0.18]), ("sliver", [1.4, 0.18, 1.4])] {
        let h = Vec3::from_array(size) * 0.5;
        let mut obj = String::new();
        for k in 0..8 {
            let s = |b: u32| if k & b != 0 { 1.0 } else { -1.0 };
            obj += &format!("v {} {} {}\n", s(1) * h.x, s(2) * h.y, s(4) * h.z);
        }
        for f in [
            [1, 3, 4, 2],
            [5, 6, 8, 7],
            [1, 2, 6, 5],
            [3, 7, 8, 4],
            [1, 5, 7, 3],
            [2, 4, 8, 6],
        ] {
            obj += &format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]);
        }
        let path = dir.join(format!("{name}.obj"));
        std::fs::write(&path, obj).unwrap();
        let target = format!("[[target]]\nshape = \"mesh\"\nmesh = \"{}\"", path.display());
        let s = both(&Case {
            targets: &target,
            frames: 40,
            ..case(name)
        });
        assert!(
            s.last().unwrap().inside_fraction > s[0].inside_fraction,
            "{name}: {:?}",
            s.last()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Several emitters at rates: each fills its own slot range, so the emitted
/// markers are not one prefix. Stats, exports, redistribution and rendering
/// must follow the emitted ranges (no unemitted slot counted as NaN or moved
/// into the smoke, every emitted marker drawn).
#[test]
fn emitters_at_rates_fill_their_own_ranges() {
    let c = Case {
        emitters: r#"[[emitter]]
shape = "box"
center = [-0.4, -0.5, 0.0]
size = [0.5, 0.4, 0.5]
markers = 12000
rate = 700
[[emitter]]
shape = "sphere"
center = [0.4, -0.4, 0.0]
radius = 0.25
markers = 9000
start_frame = 3
rate = 1100"#,
        frames: 12,
        ..case("emitters_at_rates")
    };
    let s = both(&c);
    assert!(
        s[8].markers > 12_000 / 2 && s[8].markers < 21_000,
        "partly emitted: {}",
        s[8].markers
    );
    // The exports hold exactly the emitted markers, all finite, from both emitters.
    let text = c.text() + "\n[render]\nwidth = 120\nheight = 90\nshadow_resolution = 128\nshadow_kernel = 3\n";
    let sc = Scene::parse(&text, Path::new("rates.toml")).unwrap();
    let mut sims = vec![Simulation::twin(&sc).unwrap()];
    if let Some(g) = common::gpu("emitters_at_rates_fill_their_own_ranges") {
        sims.push(Simulation::gpu(&sc, &g.ctx).unwrap());
    }
    let mut images = Vec::new();
    for sim in &mut sims {
        for _ in 0..8 {
            sim.step().unwrap();
        }
        let st = sim.stats().unwrap();
        let m = sim.markers().unwrap();
        assert_eq!(m.len() as u32, st.markers, "{:?}", sim.backend());
        assert!(m.iter().all(|p| p.is_finite()), "only emitted markers are exported");
        assert!(
            m.iter().any(|p| p.x > 0.1) && m.iter().any(|p| p.x < -0.1),
            "both emitters' markers"
        );
        assert_eq!(st.nan_count, 0);
        let r = sim.emitted_ranges();
        assert_eq!(r.len(), 2, "{r:?}");
        assert_eq!(r.iter().map(|r| r.len() as u32).sum::<u32>(), st.markers);
        images.push(sim.image().unwrap().unwrap());
    }
    // The second emitter's smoke is drawn (the right half is not background).
    let img = &images[0];
    let bg = &img.rgba[..4];
    let right_lit = (0..img.height as usize)
        .flat_map(|y| (img.width as usize / 2..img.width as usize).map(move |x| (y, x)))
        .filter(|&(y, x)| img.rgba[(y * img.width as usize + x) * 4..][..3] != bg[..3])
        .count();
    assert!(
        right_lit > 50,
        "the sphere emitter's markers are drawn: {right_lit} pixels"
    );
    if images.len() == 2 {
        let d = images[0].mean_abs_diff(&images[1]);
        assert!(d < 1.0, "GPU and twin frames differ by {d}/255");
    }
}
