//! Scene tests: defaults, the grid, poses, shapes and emission; every refused
//! scene in one table (text, key, words); the key table against the checks
//! and against the docs.

use super::*;
use glam::{Quat, UVec3, Vec3};

const DOMAIN: &str = "[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n";
const EMITTER: &str = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 20000\n";
const TARGET: &str = "[[target]]\nshape = \"sphere\"\nradius = 0.5\n";

/// A scene from its parts; `top` holds top-level keys (which TOML wants
/// before any table), `rest` further tables after the target.
fn build(top: &str, domain: &str, emitters: &str, targets: &str, rest: &str) -> String {
    format!("{top}\n{domain}\n{emitters}\n{targets}\n{rest}")
}

/// The minimal scene with extra top-level keys and extra tables.
fn with(top: &str, rest: &str) -> String {
    build(top, DOMAIN, EMITTER, TARGET, rest)
}

fn parse(text: &str) -> Result<Scene> {
    Scene::parse(text, Path::new("x.toml"))
}

/// The message of a scene that must fail.
fn err(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("scene should have been rejected:\n{text}"),
        Err(e) => e.to_string(),
    }
}

/// Why a refused scene's message is wrong: it must start with `prefix` (the
/// file, with line and column where the parser has them), name `key` and
/// contain every `words` fragment (what the value may be).
fn wrong_refusal(text: &str, prefix: &str, key: &str, words: &[&str]) -> Option<String> {
    let m = match parse(text) {
        Ok(_) => return Some("accepted".into()),
        Err(e) => e.to_string(),
    };
    let missing: Vec<&str> = words.iter().copied().filter(|w| !m.contains(w)).collect();
    if !m.starts_with(prefix) {
        Some(format!("does not start with {prefix:?}: {m}"))
    } else if !m.contains(key) {
        Some(format!("does not name key {key:?}: {m}"))
    } else if !missing.is_empty() {
        Some(format!("does not say {missing:?}: {m}"))
    } else {
        None
    }
}

#[track_caller]
fn close(a: f32, b: f32) {
    assert!((a - b).abs() < 1e-5, "{a} != {b}");
}

#[track_caller]
fn close3(a: Vec3, b: Vec3) {
    assert!((a - b).abs().max_element() < 1e-5, "{a} != {b}");
}

// ---- a valid scene and its defaults ----

#[test]
fn minimal_scene_parses_and_fills_defaults() {
    let s = parse(&with("", "")).expect("minimal scene");
    assert_eq!(s.path, Path::new("x.toml"));
    assert_eq!(s.name, "");
    assert_eq!(s.seed, 1);
    assert_eq!(s.frames, 150);
    close(s.dt, 1.0 / 30.0);
    assert_eq!(s.domain.cells, 64);

    assert_eq!(s.emitters.len(), 1);
    let e = &s.emitters[0];
    assert_eq!(e.shape, EmitterShape::Sphere);
    assert_eq!(e.radius, Some(0.3));
    assert_eq!(e.size, None);
    assert_eq!(e.markers, 20_000);
    assert_eq!(e.start_frame, 0);
    assert_eq!(e.rate, 0);
    assert_eq!(s.total_markers(), 20_000);

    let c = &s.control;
    assert_eq!(c.count, 10_000);
    close(c.marker_radius, 0.1);
    close(c.control_radius, 0.1);
    assert_eq!(c.placement, Placement::Once);
    assert_eq!(c.darts, 200_000);
    close(c.density_ratio, 1.0);
    assert_eq!(c.swaps, 50_000);
    close(c.attraction, 30.0);
    close(c.attraction_offset, 0.0);
    close(c.attraction_ramp, 10.0);
    close(c.damping, 0.3);
    close(c.velocity_radius, 0.12);

    let r = &s.redistribute;
    assert!(r.enabled);
    assert_eq!(r.count, 400_000);
    close(r.epsilon, 0.01);
    assert_eq!(r.tries, 16);

    assert_eq!(s.targets.len(), 1);
    let t = &s.targets[0];
    assert_eq!(t.shape, TargetShape::Sphere);
    assert_eq!(t.from_frame, 0);
    assert_eq!(t.shape(), Shape::Sphere { radius: 0.5 });
    // No keyframes given: one at frame 0, at the origin, unrotated, scale 1.
    assert_eq!(
        t.keyframes,
        vec![Keyframe {
            frame: 0,
            position: [0.0; 3],
            rotation: [0.0; 3],
            scale: 1.0,
            strength: 1.0,
        }]
    );
    assert_eq!(
        t.pose(0),
        Pose {
            position: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: 1.0
        }
    );
    assert_eq!(s.target_at(0), 0);
    assert_eq!(s.target_at(149), 0);
}

#[test]
fn integers_are_accepted_where_floats_are_expected() {
    let text = build(
        "dt = 1",
        "[domain]\nmin = [-1, -1, -1]\nmax = [1, 1, 1]\n",
        "[[emitter]]\nshape = \"box\"\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\nmarkers = 20000\n",
        "[[target]]\nshape = \"sphere\"\nradius = 1\n",
        "",
    );
    let s = parse(&text).expect("integer floats");
    close(s.dt, 1.0);
    assert_eq!(s.emitters[0].size, Some([1.0; 3]));
}

#[test]
fn full_scene_parses() {
    let text = r#"
name = "full"
seed = 7
frames = 200
dt = 0.04

[domain]
min = [-2.0, 0.0, -1.0]
max = [2.0, 2.0, 1.0]
cells = 128

[[emitter]]
shape = "box"
center = [0.0, 0.25, 0.0]
size = [1.0, 0.5, 1.0]
markers = 300000

[[emitter]]
shape = "sphere"
center = [-1.0, 1.0, 0.0]
radius = 0.25
markers = 100000
start_frame = 10
rate = 5000

[control]
count = 8000
marker_radius = 0.08
control_radius = 0.06
placement = "every_frame"
darts = 100000
density_ratio = 1.5
swaps = 20000
attraction = 40.0
attraction_offset = 0.05
attraction_ramp = 5.0
damping = 0.25
velocity_radius = 0.1

[redistribute]
enabled = false
count = 200000
epsilon = 0.02
tries = 8

[[target]]
shape = "torus"
major_radius = 0.5
minor_radius = 0.15

[[target.keyframe]]
frame = 0
position = [0.0, 1.0, 0.0]

[[target.keyframe]]
frame = 60
position = [0.5, 1.0, 0.0]
rotation = [90.0, 0.0, 0.0]
scale = 1.2

[[target]]
shape = "capsule"
from_frame = 100
radius = 0.2
half_length = 0.4

[[target.keyframe]]
frame = 100
position = [0.0, 1.0, 0.0]
rotation = [0.0, 0.0, 90.0]

[[target]]
shape = "box"
from_frame = 150
size = [1.0, 0.5, 0.5]

[[target.keyframe]]
frame = 150
position = [0.0, 1.0, 0.0]
"#;
    let s = parse(text).expect("full scene");
    assert_eq!((s.name.as_str(), s.seed, s.frames), ("full", 7, 200));
    assert_eq!(s.domain.cells, 128);
    assert_eq!(s.emitters.len(), 2);
    assert_eq!(s.total_markers(), 400_000);
    assert_eq!(s.control.placement, Placement::EveryFrame);
    assert!(!s.redistribute.enabled);
    assert_eq!(s.redistribute.tries, 8);
    assert_eq!(s.targets.len(), 3);
    assert_eq!(s.targets[0].keyframes.len(), 2);
    assert_eq!(s.targets[2].keyframes.len(), 1);
    assert_eq!(
        s.targets[0].shape(),
        Shape::Torus {
            major: 0.5,
            minor: 0.15
        }
    );
    assert_eq!(
        s.targets[1].shape(),
        Shape::Capsule {
            half_length: 0.4,
            radius: 0.2
        }
    );
    assert_eq!(
        s.targets[2].shape(),
        Shape::Box {
            half: Vec3::new(0.5, 0.25, 0.25)
        }
    );
    assert_eq!(s.target_at(0), 0);
    assert_eq!(s.target_at(99), 0);
    assert_eq!(s.target_at(100), 1);
    assert_eq!(s.target_at(149), 1);
    assert_eq!(s.target_at(150), 2);
    assert_eq!(s.target_at(199), 2);
}

// ---- the grid ----

#[test]
fn grid_has_cubic_cells_and_cells_along_the_longest_axis() {
    let s = parse(&with("", "")).unwrap();
    let g = s.grid();
    close(g.cell, 2.0 / 64.0);
    assert_eq!(g.dims, UVec3::splat(64));
    close3(g.origin, Vec3::splat(-1.0));

    let text = build(
        "",
        "[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [4.0, 2.0, 1.0]\ncells = 32\n",
        "[[emitter]]\nshape = \"sphere\"\ncenter = [2.0, 0.5, 0.5]\nradius = 0.3\nmarkers = 20000\n",
        "[[target]]\nshape = \"sphere\"\nradius = 0.4\n[[target.keyframe]]\nframe = 0\nposition = [2.0, 1.0, 0.5]\n",
        "",
    );
    let s = parse(&text).unwrap();
    let g = s.grid();
    close(g.cell, 4.0 / 32.0);
    assert_eq!(g.dims, UVec3::new(32, 16, 8));
    // Radii in domain units become whole cells, 1 to 16.
    assert_eq!(s.radius_cells(0.25), 2);
    assert_eq!(s.radius_cells(0.001), 1);
    assert_eq!(s.radius_cells(100.0), 16);
}

// ---- parse errors ----

#[test]
fn type_errors_name_the_key() {
    // Unknown enum variant: the key is `shape`, not the value `cone`.
    let m = err(&build(
        "",
        DOMAIN,
        &EMITTER.replace("\"sphere\"", "\"cone\""),
        TARGET,
        "",
    ));
    assert!(!m.contains(": cone: "), "value reported as the key: {m}");
    assert!(m.contains("shape"), "key not named: {m}");
    // Wrong type / negative: the key is `count`.
    let m = err(&with("", "[control]\ncount = \"many\"\n"));
    assert!(m.contains("count"), "key not named: {m}");
    let m = err(&with("", "[control]\ncount = -1\n"));
    assert!(!m.contains(": -1: "), "value reported as the key: {m}");
    assert!(m.contains("count"), "key not named: {m}");
}

// ---- poses ----

fn two_keyframe_target() -> Target {
    let kfs = "[[target.keyframe]]\nframe = 10\nposition = [0.0, 0.0, 0.0]\nrotation = [0.0, 0.0, 0.0]\nscale = 1.0\n\
               [[target.keyframe]]\nframe = 20\nposition = [0.4, -0.2, 0.0]\nrotation = [0.0, 0.0, 90.0]\nscale = 0.5\n";
    let t = "[[target]]\nshape = \"sphere\"\nradius = 0.2\n";
    parse(&build("", DOMAIN, EMITTER, t, kfs))
        .expect("two keyframes")
        .targets[0]
        .clone()
}

#[test]
fn pose_interpolates_between_keyframes() {
    let t = two_keyframe_target();
    let mid = t.pose(15);
    close3(mid.position, Vec3::new(0.2, -0.1, 0.0));
    close(mid.scale, 0.75);
    // Slerp halfway from identity to 90 degrees about z is 45 degrees about z.
    assert!(
        mid.rotation.angle_between(Quat::from_rotation_z(45f32.to_radians())) < 1e-4,
        "{:?}",
        mid.rotation
    );
    close3(mid.rotation * Vec3::X, Vec3::new(0.5f32.sqrt(), 0.5f32.sqrt(), 0.0));

    // A quarter of the way.
    let q = t.pose(12);
    close3(q.position, Vec3::new(0.08, -0.04, 0.0));
    close(q.scale, 0.9);

    // Held before the first keyframe and after the last.
    assert_eq!(t.pose(0), t.pose(10));
    close3(t.pose(10).position, Vec3::ZERO);
    close(t.pose(10).scale, 1.0);
    assert_eq!(t.pose(20), t.pose(1000));
    close3(t.pose(20).position, Vec3::new(0.4, -0.2, 0.0));
    close(t.pose(20).scale, 0.5);
    close3(t.pose(20).rotation * Vec3::X, Vec3::Y);
}

#[test]
fn pose_maps_local_to_world_and_back() {
    let t = two_keyframe_target();
    let p = t.pose(20);
    // Local x, scaled by 0.5, turned 90 degrees about z, then moved.
    close3(p.to_world(Vec3::X), Vec3::new(0.4, 0.3, 0.0));
    let w = Vec3::new(0.1, 0.2, -0.3);
    close3(p.to_world(p.to_local(w)), w);
}

#[test]
fn euler_angles_apply_x_then_y_then_z() {
    // x by 90 takes y to z; then y by 90 takes z to x.
    close3(euler_deg([90.0, 90.0, 0.0]) * Vec3::Y, Vec3::X);
    // The other order would give z.
    close3(
        (Quat::from_rotation_x(90f32.to_radians()) * Quat::from_rotation_y(90f32.to_radians())) * Vec3::Y,
        Vec3::Z,
    );
    close3(euler_deg([0.0, 0.0, 90.0]) * Vec3::X, Vec3::Y);
    close3(euler_deg([0.0, 90.0, 0.0]) * Vec3::Z, Vec3::X);
    close3(euler_deg([90.0, 0.0, 0.0]) * Vec3::Y, Vec3::Z);
}

// ---- shapes ----

#[test]
fn sphere_sdf_signs() {
    let s = Shape::Sphere { radius: 0.5 };
    close(s.sdf(Vec3::ZERO), -0.5);
    assert!(s.sdf(Vec3::new(0.2, 0.1, -0.1)) < 0.0);
    assert!(s.sdf(Vec3::new(1.0, 0.0, 0.0)) > 0.0);
    close(s.sdf(Vec3::new(1.0, 0.0, 0.0)), 0.5);
    close(s.sdf(Vec3::new(0.0, 0.0, -0.5)), 0.0);
    close3(s.half_extents(), Vec3::splat(0.5));
}

#[test]
fn box_sdf_signs() {
    let s = Shape::Box {
        half: Vec3::new(0.5, 0.3, 0.2),
    };
    close(s.sdf(Vec3::ZERO), -0.2);
    assert!(s.sdf(Vec3::new(0.45, 0.25, 0.15)) < 0.0);
    assert!(s.sdf(Vec3::new(0.0, 0.35, 0.0)) > 0.0);
    close(s.sdf(Vec3::new(1.0, 0.0, 0.0)), 0.5);
    // Beyond a corner the distance is to the corner.
    close(s.sdf(Vec3::new(0.8, 0.7, 0.2)), 0.5);
    close(s.sdf(Vec3::new(0.5, 0.0, 0.0)), 0.0);
    close(s.sdf(Vec3::new(0.1, -0.3, 0.1)), 0.0);
    assert!(s.sdf(Vec3::new(0.4999, 0.0, 0.0)).abs() < 1e-3);
    close3(s.half_extents(), Vec3::new(0.5, 0.3, 0.2));
}

#[test]
fn torus_sdf_signs_ring_in_x_z() {
    let s = Shape::Torus { major: 0.5, minor: 0.2 };
    // Inside the tube, on the ring, in the x-z plane.
    close(s.sdf(Vec3::new(0.5, 0.0, 0.0)), -0.2);
    close(s.sdf(Vec3::new(0.0, 0.0, -0.5)), -0.2);
    assert!(s.sdf(Vec3::new(0.5, 0.1, 0.0)) < 0.0);
    // The hole and the y axis are outside; so is where an x-y ring would be.
    close(s.sdf(Vec3::ZERO), 0.3);
    assert!(s.sdf(Vec3::new(0.0, 0.5, 0.0)) > 0.0);
    assert!(s.sdf(Vec3::new(1.0, 0.0, 0.0)) > 0.0);
    // On the surface.
    close(s.sdf(Vec3::new(0.7, 0.0, 0.0)), 0.0);
    close(s.sdf(Vec3::new(0.3, 0.0, 0.0)), 0.0);
    close(s.sdf(Vec3::new(0.0, 0.2, 0.5)), 0.0);
    close3(s.half_extents(), Vec3::new(0.7, 0.2, 0.7));
}

#[test]
fn capsule_sdf_signs_along_y() {
    let s = Shape::Capsule {
        half_length: 0.3,
        radius: 0.2,
    };
    close(s.sdf(Vec3::ZERO), -0.2);
    // Along local y it reaches 0.5; across only 0.2.
    close(s.sdf(Vec3::new(0.0, 0.4, 0.0)), -0.1);
    assert!(s.sdf(Vec3::new(0.4, 0.0, 0.0)) > 0.0);
    close(s.sdf(Vec3::new(0.4, 0.0, 0.0)), 0.2);
    close(s.sdf(Vec3::new(0.0, 0.8, 0.0)), 0.3);
    // Surface: the cap's tip and the side.
    close(s.sdf(Vec3::new(0.0, -0.5, 0.0)), 0.0);
    close(s.sdf(Vec3::new(0.0, 0.0, 0.2)), 0.0);
    close(s.sdf(Vec3::new(0.2, 0.25, 0.0)), 0.0);
    close3(s.half_extents(), Vec3::new(0.2, 0.5, 0.2));
}

#[test]
fn target_shape_and_gpu_codes() {
    let s = parse(&build(
        "",
        DOMAIN,
        EMITTER,
        "[[target]]\nshape = \"box\"\nsize = [1.0, 0.6, 0.4]\n",
        "",
    ))
    .unwrap();
    let shape = s.targets[0].shape();
    assert_eq!(
        shape,
        Shape::Box {
            half: Vec3::new(0.5, 0.3, 0.2)
        }
    );
    assert_eq!(shape.gpu(), (1, [0.5, 0.3, 0.2, 0.0]));
    assert_eq!(Shape::Sphere { radius: 0.5 }.gpu(), (0, [0.5, 0.0, 0.0, 0.0]));
    assert_eq!(Shape::Torus { major: 0.5, minor: 0.2 }.gpu(), (2, [0.5, 0.2, 0.0, 0.0]));
    assert_eq!(
        Shape::Capsule {
            half_length: 0.3,
            radius: 0.2
        }
        .gpu(),
        (3, [0.3, 0.2, 0.0, 0.0])
    );
}

// ---- emission ----

fn two_emitters() -> Scene {
    let e = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 1000\nstart_frame = 3\n\n\
             [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.5, 0.0]\nsize = [0.5, 0.5, 0.5]\nmarkers = 1000\nstart_frame = 2\nrate = 300\n";
    parse(&build("frames = 20", DOMAIN, e, TARGET, "[control]\ncount = 500\n")).expect("two emitters")
}

#[test]
fn emission_all_at_once() {
    let s = two_emitters();
    assert_eq!(s.emission(0, 0), (0, 0));
    assert_eq!(s.emission(0, 2), (0, 0));
    assert_eq!(s.emission(0, 3), (0, 1000));
    assert_eq!(s.emission(0, 4), (1000, 0));
    assert_eq!(s.emission(0, 19), (1000, 0));
}

#[test]
fn emission_at_a_rate() {
    let s = two_emitters();
    // Emitter 1's markers follow emitter 0's: indices 1000..2000.
    assert_eq!(s.emission(1, 0), (1000, 0));
    assert_eq!(s.emission(1, 1), (1000, 0));
    assert_eq!(s.emission(1, 2), (1000, 300));
    assert_eq!(s.emission(1, 3), (1300, 300));
    assert_eq!(s.emission(1, 4), (1600, 300));
    assert_eq!(s.emission(1, 5), (1900, 100));
    assert_eq!(s.emission(1, 6), (2000, 0));
    assert_eq!(s.emission(1, 19), (2000, 0));
}

#[test]
fn emission_counts_sum_to_markers_and_ranges_are_contiguous() {
    let s = two_emitters();
    for (e, em) in s.emitters.iter().enumerate() {
        let base: u64 = s.emitters[..e].iter().map(|x| x.markers).sum();
        let mut next = base;
        let mut sum = 0;
        for f in 0..s.frames {
            let (first, count) = s.emission(e, f);
            assert_eq!(first, next, "emitter {e} frame {f}");
            next = first + count;
            sum += count;
        }
        assert_eq!(sum, em.markers, "emitter {e}");
    }
    assert_eq!(s.emitted_through(1), 0);
    assert_eq!(s.emitted_through(2), 300);
    assert_eq!(s.emitted_through(3), 1600);
    assert_eq!(s.emitted_through(5), 2000);
    assert_eq!(s.emitted_through(19), s.total_markers());
}

#[test]
fn emission_rate_that_does_not_divide_markers() {
    let e = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 10001\nrate = 1000\n";
    let s = parse(&build("", DOMAIN, e, TARGET, "")).unwrap();
    let counts: Vec<u64> = (0..s.frames).map(|f| s.emission(0, f).1).collect();
    assert_eq!(counts.iter().sum::<u64>(), 10001);
    assert_eq!(
        &counts[..12],
        &[1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1, 0]
    );
}

#[test]
fn emission_with_a_huge_rate_does_not_overflow() {
    let e = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 20000\nrate = 9223372036854775807\n";
    // The key table allows any rate (docs/scene-format.md): accepted, and
    // emission copes with it: everything on the first frame, then nothing.
    let s = parse(&build("", DOMAIN, e, TARGET, "")).unwrap();
    assert_eq!(s.emission(0, 0), (0, 20000));
    assert_eq!(s.emission(0, 2), (20000, 0));
    assert_eq!(s.emission(0, u32::MAX), (20000, 0));
}

// ---- the documentation ----

/// The ```toml blocks of docs/scene-format.md, in order.
fn doc_blocks() -> Vec<String> {
    let doc = include_str!("../../docs/scene-format.md");
    let mut blocks = Vec::new();
    let mut cur: Option<String> = None;
    for line in doc.lines() {
        match (&mut cur, line.trim()) {
            (None, "```toml") => cur = Some(String::new()),
            (Some(b), "```") => {
                blocks.push(std::mem::take(b));
                cur = None;
            }
            (Some(b), _) => {
                b.push_str(line);
                b.push('\n');
            }
            _ => {}
        }
    }
    blocks
}

#[test]
fn the_documented_examples_parse() {
    let blocks = doc_blocks();
    assert_eq!(blocks.len(), 3, "a minimal, a full and a turbulent example");
    for b in &blocks {
        if let Err(e) = Scene::parse(b, Path::new("x.toml")) {
            panic!("documented example rejected: {e}\n{b}");
        }
    }
    let full = Scene::parse(&blocks[1], Path::new("x.toml")).unwrap();
    assert_eq!(full.grid().dims, UVec3::new(128, 64, 64));
    assert_eq!(full.radius_cells(full.control.marker_radius), 3);
    assert_eq!(full.radius_cells(full.control.control_radius), 2);
    assert_eq!(full.emission(1, 10), (300_000, 5000));
    assert_eq!(full.target_at(120), 1);
}

#[test]
fn turbulence_and_render_tables_are_optional() {
    let minimal = &doc_blocks()[0];
    let s = Scene::parse(&format!("{minimal}\n[turbulence]\n[render]\n"), Path::new("x.toml")).unwrap();
    assert_eq!(
        s.turbulence,
        Some(Turbulence::default()),
        "an empty table means the defaults"
    );
    assert_eq!(s.render, Some(Render::default()));
    let s = Scene::parse(minimal, Path::new("x.toml")).unwrap();
    assert!(s.turbulence.is_none() && s.render.is_none());
}

// ---- every refused scene ----

/// A scene that must be refused, and what its message must say.
struct No {
    text: String,
    prefix: &'static str,
    key: &'static str,
    words: &'static [&'static str],
}

fn no(text: impl Into<String>, key: &'static str, words: &'static [&'static str]) -> No {
    No {
        text: text.into(),
        prefix: "x.toml",
        key,
        words,
    }
}

/// Refused with the parser's line and column.
fn no_at(prefix: &'static str, text: impl Into<String>, key: &'static str, words: &'static [&'static str]) -> No {
    No {
        prefix,
        ..no(text, key, words)
    }
}

/// The minimal scene with one line of a table replaced (or added).
fn edit(part: &str, line: &str, new: &str) -> String {
    if part.contains(line) {
        part.replace(line, new)
    } else {
        format!("{part}{new}\n")
    }
}

fn with_domain(line: &str, new: &str) -> String {
    build("", &edit(DOMAIN, line, new), EMITTER, TARGET, "")
}
fn with_emitter(line: &str, new: &str) -> String {
    build("", DOMAIN, &edit(EMITTER, line, new), TARGET, "")
}
fn with_target(target: &str) -> String {
    build("", DOMAIN, EMITTER, target, "")
}
fn with_keyframes(kfs: &str) -> String {
    with("", kfs)
}

fn refused() -> Vec<No> {
    let box_target = "[[target]]\nshape = \"box\"\nsize = [1.9, 1.9, 0.2]\n";
    let tall = "[domain]\nmin = [-0.5, -1.0, -0.5]\nmax = [0.5, 1.0, 0.5]\n";
    let small_emitter = EMITTER.replace("radius = 0.3", "radius = 0.2");
    let capsule = "[[target]]\nshape = \"capsule\"\nradius = 0.1\nhalf_length = 0.8\n";
    let second = "[[target]]\nshape = \"sphere\"\nradius = 0.4\n";
    let turning = "frames = 30\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 5000\n[control]\ncount = 100\n[[target]]\nshape = \"box\"\nsize = [1.5, 1.5, 0.2]\n[[target.keyframe]]\nframe = 0\n[[target.keyframe]]\nframe = 20\nrotation = [0.0, 0.0, 90.0]\n";
    let mut seventeen = String::from(TARGET);
    for i in 1..=16 {
        seventeen.push_str(&format!("\n{TARGET}from_frame = {i}\n"));
    }
    let big = EMITTER.replace("markers = 20000", "markers = 200000000");
    let ramp =
        "[target.strength_map]\nkind = \"ramp\"\naxis = [0.0, 0.0, 0.0]\nfrom = -0.5\nto = 0.5\nvalues = [1.0, 0.0]\n";
    let wind = "[[force]]\nkind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]\n";
    vec![
        // Syntax: the parser's line and column.
        no_at("x.toml:3:", "name = \"a\"\nframes = 10\n[control\ncount = 5\n", "", &[]),
        no_at("x.toml:2:", with("frames = 10\nframes = 11", ""), "", &["duplicate"]),
        // Unknown keys, in every table, with the keys the table takes.
        no_at("x.toml:1:", with("bogus = 1", ""), "bogus", &["unknown field", "expected one of", "`frames`"]),
        no(with("", "[control]\nbogus = 1\n"), "control.bogus", &["unknown field", "`marker_radius`", "`damping`"]),
        no(build("", &format!("{DOMAIN}colour = 1\n"), EMITTER, TARGET, ""), "colour", &["unknown field", "`cells`"]),
        no(build("", DOMAIN, &format!("{EMITTER}speed = 1\n"), TARGET, ""), "emitter[0].speed", &["unknown field", "`rate`"]),
        no(with("", "[redistribute]\nbogus = 1\n"), "bogus", &["unknown field", "`epsilon`"]),
        no(with_target(&format!("{TARGET}texture = \"a.png\"\n")), "texture", &["unknown field", "`from_frame`"]),
        no(with_target(&format!("{TARGET}mesh = \"a.obj\"\n")), "target[0].mesh", &["a sphere target has no mesh"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nspin = 1\n"), "target[0].keyframe[0].spin", &["unknown field", "`rotation`"]),
        no(with("", "[turbulence]\nvortices = 10\n"), "vortices", &["unknown field"]),
        no(with("", "[render]\nwidht = 640\n"), "widht", &["unknown field", "`width`"]),
        // Missing keys.
        no(build("", "", EMITTER, TARGET, ""), "domain", &["missing field"]),
        no(build("", "[domain]\nmin = [-1.0, -1.0, -1.0]\n", EMITTER, TARGET, ""), "max", &["missing field"]),
        no(with_emitter("markers = 20000\n", ""), "markers", &["missing field"]),
        no(with_emitter("center = [0.0, 0.0, 0.0]\n", ""), "emitter[0].center", &["needs center"]),
        no(build("", DOMAIN, "", TARGET, ""), "emitter", &["missing field"]),
        no(build("", DOMAIN, EMITTER, "", ""), "target", &["missing field"]),
        no(with_target("[[target]]\nradius = 0.5\n"), "shape", &["missing field"]),
        no(with_keyframes("[[target.keyframe]]\nposition = [0.0, 0.0, 0.0]\n"), "frame", &["missing field"]),
        // Unknown choices, with the choices (line 7: the scene starts with an empty line of top-level keys).
        no_at("x.toml:7:9:", with_emitter("\"sphere\"", "\"cone\""), "emitter[0].shape", &["`box`, `sphere`, `mesh`"]),
        no(with("", "[control]\nplacement = \"sometimes\"\n"), "control.placement", &["`once` or `every_frame`"]),
        // Wrong types, named by key.
        no(with("", "[control]\ncount = \"many\"\n"), "control.count", &["invalid type"]),
        no(with("", "[control]\ncount = -1\n"), "control.count", &["invalid value"]),
        no(with("", "[control]\ndamping = \"nan\"\n"), "control.damping", &["invalid type: string"]),
        no(with("seed = 1.5", ""), "seed", &["invalid type"]),
        no(with("frames = 9223372036854775807", ""), "frames", &["invalid value"]),
        // A table given as something else (serde would fill a struct from an array).
        no(with("control = []", ""), "control", &["expected a table"]),
        no(with("render = []", ""), "render", &["expected a table"]),
        no(with("turbulence = []", ""), "turbulence", &["expected a table"]),
        no(with("redistribute = [1, 2]", ""), "redistribute", &["expected a table"]),
        no(build("domain = 3", "", EMITTER, TARGET, ""), "domain", &["expected a table"]),
        no(build("domain = [[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]", "", EMITTER, TARGET, ""), "domain", &["expected a table"]),
        no(build("emitter = [1]", DOMAIN, "", TARGET, ""), "emitter", &["expected a table"]),
        no(build("emitter = {}", DOMAIN, "", TARGET, ""), "emitter", &["expected a sequence"]),
        no(with_target(&format!("{TARGET}keyframe = [[5]]\n")), "target[0].keyframe", &["expected a table"]),
        // Vectors: exactly three numbers.
        no(with_domain("max = [1.0, 1.0, 1.0]", "max = [1, 1, 1, 1]"), "domain.max", &["3 numbers", "found 4"]),
        no(with_domain("max = [1.0, 1.0, 1.0]", "max = [1, 1]"), "domain.max", &["3 numbers", "found 2"]),
        no(with_domain("max = [1.0, 1.0, 1.0]", "max = [1, 1, 1, \"x\", true]"), "domain.max", &["3 numbers", "a string"]),
        no(with_domain("min = [-1.0, -1.0, -1.0]", "min = [-1, -1, \"-1\"]"), "domain.min", &["3 numbers", "a string"]),
        no(with_emitter("center = [0.0, 0.0, 0.0]", "center = []"), "emitter[0].center", &["3 numbers", "found 0"]),
        no(with_target("[[target]]\nshape = \"box\"\nsize = [1, 1, 1, 1]\n"), "target[0].size", &["3 numbers"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nrotation = [0, 0, 90, 0]\n"), "target[0].keyframe[0].rotation", &["3 numbers"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nposition = [0, [0], 0]\n"), "target[0].keyframe[0].position", &["3 numbers", "an array"]),
        no(with("", "[render]\ncamera_position = [0, 0, 3, 1]\n"), "render.camera_position", &["3 numbers"]),
        no(with("", "[render]\ncamera_look_at = [0, 0]\n"), "render.camera_look_at", &["3 numbers"]),
        no(with("", "[render]\nlight_direction = [0, -1, 0, 0, 0]\n"), "render.light_direction", &["3 numbers"]),
        no(with("", "[render]\ncolor = [1, 1, 1, {}]\n"), "render.color", &["3 numbers", "a table"]),
        // Ranges of the top level.
        no(with("frames = 0", ""), "frames", &["out of range", "1 to 1000000"]),
        no(with("frames = 1000001", ""), "frames", &["1 to 1000000"]),
        no(with("dt = 0.0", ""), "dt", &["out of range", "greater than 0", "at most 1"]),
        no(with("dt = -1.0", ""), "dt", &["out of range", "greater than 0"]),
        no(with("dt = 1.5", ""), "dt", &["at most 1"]),
        no(with("dt = nan", ""), "dt", &["out of range"]),
        no(with("dt = inf", ""), "dt", &["out of range"]),
        // [control].
        no(with("", "[control]\ncount = 0\n"), "control.count", &["out of range", "1 to 1048576"]),
        no(with("", "[control]\ncount = 1048577\n"), "control.count", &["1 to 1048576"]),
        // 20000 markers in the minimal scene.
        no(with("", "[control]\ncount = 20001\n"), "control.count", &["more than the 20000 markers"]),
        no(with("", "[control]\ndamping = 2.0\n"), "control.damping", &["out of range", "0 to 1"]),
        no(with("", "[control]\ndamping = -0.1\n"), "control.damping", &["0 to 1"]),
        no(with("", "[control]\ndensity_ratio = 0.0\n"), "control.density_ratio", &["0.001 to 1000"]),
        no(with("", "[control]\nattraction = -1.0\n"), "control.attraction", &["0 to 10000"]),
        // attraction_offset: 0 to the domain's longest extent (2).
        no(with("", "[control]\nattraction_offset = 2.5\n"), "control.attraction_offset", &["0 to 2"]),
        no(with("", "[control]\nattraction_ramp = 0.0\n"), "control.attraction_ramp", &["0.001 to 1000000"]),
        // A spring too stiff for 1024 substeps a frame (dt 1/30 in the test scenes).
        no(
            with("", "[control]\nattraction = 10000.0\nattraction_ramp = 1000000.0\n"),
            "control.attraction_ramp",
            &["at most 1024", "substeps"],
        ),
        // velocity_radius: half a cell (1/64) to half the longest extent (1).
        no(with("", "[control]\nvelocity_radius = 0.01\n"), "control.velocity_radius", &["0.015625 to 1"]),
        no(with("", "[control]\nvelocity_radius = 1.5\n"), "control.velocity_radius", &["0.015625 to 1", "half a cell"]),
        no(with("", "[control]\nvelocity_radius = 3.4e38\n"), "control.velocity_radius", &["0.015625 to 1"]),
        no(with("", "[control]\ndarts = 100000001\n"), "control.darts", &["0 to 100000000"]),
        no(with("", "[control]\nswaps = 100000001\n"), "control.swaps", &["0 to 100000000"]),
        // One cell is 2/64 = 0.03125 units; 16 cells = 0.5.
        no(with("", "[control]\nmarker_radius = 0.6\n"), "control.marker_radius", &["out of range", "at most 16 cells", "0.5 domain units"]),
        no(with("", "[control]\ncontrol_radius = 0.6\n"), "control.control_radius", &["at most 16 cells"]),
        no(with("", "[control]\nmarker_radius = 0.0\n"), "control.marker_radius", &["greater than 0"]),
        no(with("", "[control]\ncontrol_radius = -0.1\n"), "control.control_radius", &["greater than 0"]),
        no(with("", "[control]\ncontrol_radius = -inf\n"), "control.control_radius", &["greater than 0"]),
        // [redistribute].
        no(with("", "[redistribute]\ntries = 0\n"), "redistribute.tries", &["out of range", "1 to 256"]),
        no(with("", "[redistribute]\ntries = 257\n"), "redistribute.tries", &["1 to 256"]),
        no(with("", "[redistribute]\nepsilon = -0.5\n"), "redistribute.epsilon", &["0 to 1000"]),
        no(with("", "[redistribute]\nepsilon = 1001.0\n"), "redistribute.epsilon", &["0 to 1000"]),
        // [turbulence]: a range derived from other keys is checked after them,
        // and a key that empties another's range is the one named.
        no(with("", "[turbulence]\nradius_spread = 1e30\n"), "turbulence.radius_spread", &["out of range", "0 to 0.9"]),
        no(with("", "[turbulence]\nradius = 0.3\n"), "turbulence.radius", &["0.015625 to 0.19", "8 cells / (1 + radius_spread)"]),
        no(with("", "[turbulence]\nmagnitude = 300\n"), "turbulence.magnitude", &["leaves turbulence.max_magnitude no valid value", "390"]),
        no(with("", "[turbulence]\nmax_magnitude = 4\n"), "turbulence.max_magnitude", &["5.2 to 256"]),
        no(with("", "[turbulence]\nmax_magnitude = 1\nmagnitude = 0\nremove_magnitude = 2\n"), "turbulence.remove_magnitude", &["0 to 1"]),
        no(with("", "[turbulence]\ncapacity = 0\n"), "turbulence.capacity", &["1 to 1048576"]),
        no(with("", "[turbulence]\nspawn_darts = 10000001\n"), "turbulence.spawn_darts", &["0 to 10000000"]),
        no(with("", "[turbulence]\npse_distance = nan\n"), "turbulence.pse_distance", &["out of range"]),
        // The defaults on the test grid are safe at 14 bits (σ_max 4.16 cells).
        no(with("", "[turbulence]\nvelocity_bits = 15\n"), "turbulence.velocity_bits", &["more than the largest safe value, 14"]),
        no(with("", "[turbulence]\nvelocity_bits = 36\n"), "turbulence.velocity_bits", &["0 to 35"]),
        no(with("", "[render]\ndepth_bits = 7\n"), "render.depth_bits", &["8 to 32"]),
        no(with("", "[render]\ndepth_bits = 33\n"), "render.depth_bits", &["8 to 32"]),
        no(with("", "[control]\nswap_pairs = \"far\"\n"), "control.swap_pairs", &["unknown variant", "uniform", "near"]),
        no(with("integrator = \"rk4\"\n", ""), "integrator", &["unknown variant", "ab2", "euler", "rk2"]),
        // [render].
        no(with("", "[render]\ncamera_fov = 200\n"), "render.camera_fov", &["1 to 170 degrees"]),
        no(with("", "[render]\nshadow_kernel = 8\n"), "render.shadow_kernel", &["not allowed", "an odd number from 1 to 15"]),
        no(with("", "[render]\nshadow_resolution = 1000\n"), "render.shadow_resolution", &["a power of two from 64 to 4096"]),
        no(with("", "[render]\ncamera_look_at = [0.0, 0.4, 3.4]\n"), "render.camera_look_at", &["looks nowhere"]),
        no(with("", "[render]\ncamera_position = [nan, 0, 0]\n"), "render.camera_position", &["finite"]),
        no(with("", "[render]\ncamera_position = [1e30, 0, 0]\n"), "render.camera_position", &["at most 1000 × the longest extent"]),
        no(with("", "[render]\ncamera_look_at = [0, -3e4, 0]\n"), "render.camera_look_at", &["at most 1000 × the longest extent (2000)"]),
        no(with("", "[render]\nlight_direction = [0, 0, 0]\n"), "render.light_direction", &["non-zero"]),
        no(with("", "[render]\nlight_direction = [3e38, 3e38, 0]\n"), "render.light_direction", &["finite"]),
        no(with("", "[render]\ncolor = [1.5, 0, 0]\n"), "render.color", &["every channel must be 0 to 1"]),
        no(with("", "[render]\nbackground = [0, -inf, 0]\n"), "render.background", &["0 to 1"]),
        no(with("", "[render]\nparticle_size = 0.3\n"), "render.particle_size", &["0.00001 to 0.2", "0.1 × the longest extent"]),
        no(with("", "[render]\nwidth = 100000\n"), "render.width", &["16 to 8192 pixels"]),
        // [domain]: bounded, non-empty, and cells that f32 positions resolve.
        no(with_domain("cells", "cells = 7"), "domain.cells", &["8 to 512"]),
        no(with_domain("cells", "cells = 513"), "domain.cells", &["8 to 512"]),
        no(with_domain("max = [1.0, 1.0, 1.0]", "max = [1.0, -1.0, 1.0]"), "domain", &["empty or inverted", "max[1] = -1 must be greater than min[1] = -1"]),
        no(build("", "[domain]\nmin = [1.0, -1.0, -1.0]\nmax = [-1.0, 1.0, 1.0]\n", EMITTER, TARGET, ""), "domain", &["empty or inverted", "max[0] = -1 must be greater than min[0] = 1"]),
        no(with_domain("min = [-1.0, -1.0, -1.0]", "min = [nan, -1.0, -1.0]"), "domain.min", &["finite"]),
        no(with_domain("max = [1.0, 1.0, 1.0]", "max = [inf, 1.0, 1.0]"), "domain.max", &["-100000 to 100000"]),
        no(
            build("", "[domain]\nmin = [1e7, 1e7, 1e7]\nmax = [10000002.0, 10000002.0, 10000002.0]\n", EMITTER, TARGET, ""),
            "domain.min",
            &["-100000 to 100000"],
        ),
        no(
            build("", "[domain]\nmin = [-3e38, -1, -1]\nmax = [3e38, 1, 1]\n", EMITTER, TARGET, ""),
            "domain.min",
            &["-100000 to 100000"],
        ),
        no(
            build("", "[domain]\nmin = [90000, 0, 0]\nmax = [90002, 2, 2]\n", EMITTER, TARGET, ""),
            "domain.cells",
            &["too fine for coordinates as large as 90002", "1/32768 of the largest coordinate", "nearer the origin"],
        ),
        no(
            build("", "[domain]\nmin = [1000, 0, 0]\nmax = [1002, 2, 2]\ncells = 512\n", EMITTER, TARGET, ""),
            "domain.cells",
            &["too fine", "use at most 65 cells"],
        ),
        no(
            build("", "[domain]\nmin = [0, 0, 0]\nmax = [1e-4, 1e-4, 1e-4]\n", EMITTER, TARGET, ""),
            "domain.max",
            &["at least 0.001"],
        ),
        // [[emitter]].
        no(with_emitter("markers = 20000", "markers = 0"), "emitter[0].markers", &["out of range", "1 to 268435456"]),
        no(with_emitter("markers = 20000", "markers = 268435457"), "emitter[0].markers", &["1 to 268435456"]),
        // Each emitter in range, the sum not.
        no(build("", DOMAIN, &format!("{big}\n{big}"), TARGET, ""), "emitter", &["400000000 markers in all", "at most 268435456"]),
        no(build("", DOMAIN, &[EMITTER; 9].join("\n"), TARGET, ""), "emitter", &["9 emitters", "1 to 8"]),
        no(with_emitter("center = [0.0, 0.0, 0.0]", "center = [0.8, 0.0, 0.0]"), "emitter[0].center", &["outside the domain"]),
        no(with_emitter("center = [0.0, 0.0, 0.0]", "center = [nan, 0.0, 0.0]"), "emitter[0].center", &["finite"]),
        no(with_emitter("radius = 0.3", "radius = 3.4e38"), "emitter[0].center", &["outside the domain"]),
        no(build("", DOMAIN, "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [2.5, 0.5, 0.5]\nmarkers = 20000\n", TARGET, ""), "emitter[0].center", &["outside the domain"]),
        no(build("", DOMAIN, "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nmarkers = 20000\n", TARGET, ""), "emitter[0].size", &["needs size"]),
        no(build("", DOMAIN, "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\nradius = 0.5\nmarkers = 20000\n", TARGET, ""), "emitter[0].radius", &["takes size, not radius"]),
        no(build("", DOMAIN, "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 0.0, 1.0]\nmarkers = 20000\n", TARGET, ""), "emitter[0].size", &["every extent must be positive"]),
        no(build("", DOMAIN, "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 3.4e38, 1.0]\nmarkers = 20000\n", TARGET, ""), "emitter[0].center", &["outside the domain"]),
        no(with_emitter("radius = 0.3\n", ""), "emitter[0].radius", &["needs radius"]),
        no(with_emitter("markers", "size = [1.0, 1.0, 1.0]\nmarkers"), "emitter[0].size", &["takes radius, not size"]),
        no(with_emitter("radius = 0.3", "radius = -0.3"), "emitter[0].radius", &["must be positive"]),
        no(with_emitter("start_frame", "start_frame = 150"), "emitter[0].start_frame", &["not before the last frame (frames = 150)"]),
        // [[target]] and its keyframes.
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nposition = [0.7, 0.0, 0.0]\n"), "target[0].keyframe[0].position", &["outside the domain", "its box is"]),
        // The second keyframe moves it out.
        no(with_keyframes("[[target.keyframe]]\nframe = 0\n[[target.keyframe]]\nframe = 10\nposition = [0.0, 0.0, -0.6]\n"), "target[0].keyframe[1].position", &["outside the domain"]),
        // Scaled up out of the domain.
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nscale = 2.5\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        // 45 degrees about z: its x-y corners reach sqrt(2) * 0.95 = 1.34 > 1.
        no(with_target(&format!("{box_target}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 45.0]\n")), "target[0].keyframe[0].position", &["outside the domain"]),
        // A capsule along local y fits a tall domain upright, not laid along x.
        no(build("", tall, &small_emitter, &format!("{capsule}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 90.0]\n"), ""), "target[0].keyframe[0].position", &["outside the domain"]),
        // Sizes whose boxes overflow f32 (0 · inf in the rotated box is NaN): outside.
        no(with_target("[[target]]\nshape = \"sphere\"\nradius = 3.4e38\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        no(with_target("[[target]]\nshape = \"box\"\nsize = [3.4e38, 3.4e38, 3.4e38]\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        no(with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 3.4e38\nminor_radius = 0.1\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        no(with_target("[[target]]\nshape = \"capsule\"\nradius = 0.2\nhalf_length = 3.4e38\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nposition = [0, 0, 0]\nrotation = [inf, 0, 0]\n"), "target[0].keyframe[0].rotation", &["finite"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nposition = [3.4e38, 0, 0]\n"), "target[0].keyframe[0].position", &["outside the domain"]),
        no(with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.3\n"), "target[0].minor_radius", &["smaller than major_radius"]),
        no(with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.4\n"), "target[0].minor_radius", &["smaller than major_radius"]),
        no(with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\n"), "target[0].minor_radius", &["a torus target needs minor_radius"]),
        no(with_target("[[target]]\nshape = \"torus\"\nminor_radius = 0.1\n"), "target[0].major_radius", &["a torus target needs major_radius"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 10\n[[target.keyframe]]\nframe = 10\n"), "target[0].keyframe[1].frame", &["increasing frame order"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 10\n[[target.keyframe]]\nframe = 20\n[[target.keyframe]]\nframe = 5\n"), "target[0].keyframe[2].frame", &["increasing frame order"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nscale = 0.0\n"), "target[0].keyframe[0].scale", &["greater than 0, at most 100"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nscale = -1.0\n"), "target[0].keyframe[0].scale", &["greater than 0, at most 100"]),
        no(with_target(&format!("{TARGET}\n{second}")), "target[1].from_frame", &["increasing from_frame"]),
        no(with_target(&format!("{TARGET}\n{second}from_frame = 0\n")), "target[1].from_frame", &["increasing from_frame"]),
        no(with_target(&format!("{TARGET}\n{second}from_frame = 50\n\n{second}from_frame = 40\n")), "target[2].from_frame", &["increasing from_frame"]),
        no(with_target(&format!("{TARGET}from_frame = 5\n")), "target[0].from_frame", &["first target must start at frame 0"]),
        no(with_target(&seventeen), "target", &["17 targets", "1 to 16"]),
        no(with_target("[[target]]\nshape = \"box\"\n"), "target[0].size", &["a box target needs size"]),
        no(with_target("[[target]]\nshape = \"box\"\nsize = [0.5, -0.5, 0.5]\n"), "target[0].size", &["every extent must be positive"]),
        no(with_target("[[target]]\nshape = \"sphere\"\n"), "target[0].radius", &["a sphere target needs radius"]),
        no(with_target("[[target]]\nshape = \"capsule\"\nradius = 0.2\n"), "target[0].half_length", &["a capsule target needs half_length"]),
        no(with_target("[[target]]\nshape = \"capsule\"\nhalf_length = 0.2\n"), "target[0].radius", &["a capsule target needs radius"]),
        no(with_target("[[target]]\nshape = \"sphere\"\nradius = 0.0\n"), "target[0].radius", &["must be positive"]),
        no(with_target("[[target]]\nshape = \"sphere\"\nradius = nan\n"), "target[0].radius", &["must be positive"]),
        no(with_target(&format!("{TARGET}size = [1.0, 1.0, 1.0]\n")), "target[0].size", &["sphere target has no size"]),
        // One cell is 0.03125; a sphere of radius 0.01 is 0.02 across.
        no(with_target("[[target]]\nshape = \"sphere\"\nradius = 0.01\n"), "target[0].radius", &["thinner than one grid cell"]),
        no(with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 0.5\nminor_radius = 0.01\n"), "target[0].minor_radius", &["thinner than one grid cell"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nscale = 1e-30\n"), "target[0].keyframe[0].scale", &["thinner than one grid cell"]),
        // Square across: fits at 0 and 90 degrees, not at 45.
        no(turning, "target[0].keyframe", &["between keyframes", "at frame"]),
        // Strengths and strength maps.
        no(with_target(&format!("{TARGET}strength = -1.0\n")), "target[0].strength", &["0 to 100"]),
        no(with_keyframes("[[target.keyframe]]\nframe = 0\nstrength = -0.5\n"), "target[0].keyframe[0].strength", &["0 to 100"]),
        no(with_target(&format!("{TARGET}{ramp}")), "target[0].strength_map.axis", &["non-zero"]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("[0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]").replace("to = 0.5", "to = -0.5"))), "target[0].strength_map.to", &["equals from", "non-zero"]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("[0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]").replace("[1.0, 0.0]", "[1.0, 0.5, 0.0]"))), "target[0].strength_map.values", &["3 numbers", "takes two"]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("[0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]").replace("[1.0, 0.0]", "[1.0, -2.0]"))), "target[0].strength_map.values", &["-2", "0 to 100"]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("[0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]").replace("from = -0.5\n", ""))), "target[0].strength_map.from", &["needs from"]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("\"ramp\"", "\"vertex_color\""))), "target[0].strength_map.kind", &["a sphere target has no vertex colours", "kind = \"ramp\""]),
        no(with_target(&format!("{TARGET}{}", ramp.replace("\"ramp\"", "\"stripes\""))), "target[0].strength_map.kind", &["unknown variant", "ramp", "vertex_color"]),
        no(with_target(&format!("{TARGET}{}bogus = 1\n", ramp)), "bogus", &["unknown field", "`values`"]),
        // Forces.
        no(with("", &"[[force]]\nkind = \"buoyancy\"\nacceleration = [0.0, 1.0, 0.0]\n".repeat(17)), "force", &["17 forces", "0 to 16"]),
        no(with("", "[[force]]\nkind = \"wind\"\n"), "force[0].velocity", &["a wind force needs velocity"]),
        no(with("", "[[force]]\nkind = \"buoyancy\"\n"), "force[0].acceleration", &["a buoyancy force needs acceleration"]),
        no(with("", &format!("{wind}amplitude = 1.0\n")), "force[0].amplitude", &["a wind force has no amplitude", "velocity, drag"]),
        no(with("", "[[force]]\nkind = \"curl_noise\"\ndrag = 1.0\n"), "force[0].drag", &["a curl_noise force has no drag", "amplitude, scale, speed"]),
        no(with("", "[[force]]\nkind = \"gust\"\n"), "force[0].kind", &["unknown variant", "wind", "buoyancy", "curl_noise"]),
        no(with("", &format!("{wind}gust = 1.0\n")), "gust", &["unknown field", "`drag`"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\n")), "force[0].region.size", &["needs size"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 0.0, 1.0]\n")), "force[0].region.size", &["every extent must be positive"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.0\n")), "force[0].region.radius", &["must be positive"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.5\nsize = [1.0, 1.0, 1.0]\n")), "force[0].region.size", &["takes radius, not size"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"sphere\"\ncenter = [1e9, 0.0, 0.0]\nradius = 0.5\n")), "force[0].region.center", &["at most 10 × the longest extent"]),
        no(with("", &format!("{wind}[force.region]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.5\nsoft = 1\n")), "soft", &["unknown field", "`falloff`"]),
        no(with("", &format!("{wind}[[force.keyframe]]\nframe = 5\n[[force.keyframe]]\nframe = 5\n")), "force[0].keyframe[1].frame", &["increasing frame order"]),
        no(with("", &format!("{wind}[[force.keyframe]]\nframe = 5\nstrength = -1.0\n")), "force[0].keyframe[0].strength", &["0 to 1000"]),
        // 64 cells over 2 units: two cells are 0.0625.
        no(with("", "[[force]]\nkind = \"curl_noise\"\nscale = 0.05\n"), "force[0].scale", &["0.0625", "2 cells"]),
        // The default scale, 0.25, is under two cells of a coarse grid (8 cells over 2 units).
        no(build("", &edit(DOMAIN, "cells", "cells = 8"), EMITTER, TARGET, "[control]\nvelocity_radius = 0.3\n[[force]]\nkind = \"curl_noise\"\n"), "force[0].scale", &["0.5", "2 cells"]),
        no(with("frames = 1000000\ndt = 1.0", "[[force]]\nkind = \"curl_noise\"\nspeed = 100.0\n"), "force[0].speed", &["below 2^24"]),
        // Mesh paths that are not files (a directory; on Unix, an endless device).
        no(with_target("[[target]]\nshape = \"mesh\"\nmesh = \".\"\n"), "target[0].mesh", &["not a regular file"]),
        #[cfg(unix)]
        no(with_target("[[target]]\nshape = \"mesh\"\nmesh = \"/dev/zero\"\n"), "target[0].mesh", &["not a regular file"]),
    ]
}

#[test]
fn only_regular_files_are_read() {
    let e = Scene::load(Path::new(".")).unwrap_err().to_string();
    assert!(e.contains("not a regular file"), "{e}");
    #[cfg(unix)]
    {
        let e = Scene::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(e.starts_with("/dev/zero") && e.contains("not a regular file"), "{e}");
    }
}

/// Scenes at the edges of what is allowed, accepted.
fn accepted() -> Vec<String> {
    let box_target = "[[target]]\nshape = \"box\"\nsize = [1.9, 1.9, 0.2]\n";
    let tall = "[domain]\nmin = [-0.5, -1.0, -0.5]\nmax = [0.5, 1.0, 0.5]\n";
    let small_emitter = EMITTER.replace("radius = 0.3", "radius = 0.2");
    let capsule = "[[target]]\nshape = \"capsule\"\nradius = 0.1\nhalf_length = 0.8\n";
    let second = "[[target]]\nshape = \"sphere\"\nradius = 0.4\n";
    vec![
        with("frames = 1", ""),
        with("dt = 1.0", ""),
        with("", "[control]\ncount = 20000\n"),
        with("", "[control]\ndamping = 1.0\n"),
        with("", "[control]\ndarts = 0\nswaps = 0\n"),
        with("", "[redistribute]\ntries = 256\nepsilon = 0.0\n"),
        with("", "[turbulence]\nradius = 0.19\n"),
        with("", "[render]\ncamera_position = [0, 0, 1999]\n"),
        // Touching the boundary is inside.
        build(
            "",
            DOMAIN,
            "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [2.0, 2.0, 2.0]\nmarkers = 20000\n",
            TARGET,
            "",
        ),
        with_emitter("start_frame", "start_frame = 149"),
        with_target(&format!("{box_target}[[target.keyframe]]\nframe = 0\n")),
        // 90 degrees about z swaps x and y, which fits again.
        with_target(&format!(
            "{box_target}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 90.0]\n"
        )),
        build("", tall, &small_emitter, capsule, ""),
        with_target("[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.1\n"),
        with_target(&format!("{TARGET}\n{second}from_frame = 50\n")),
        // Integers where floats are meant, in vectors too.
        with_domain("max = [1.0, 1.0, 1.0]", "max = [1, 1, 1]"),
        // Far from the origin, with cells f32 still resolves (1/32768 of 1002 is 0.031).
        build(
            "",
            "[domain]\nmin = [1000, 0, 0]\nmax = [1002, 2, 2]\n",
            "[[emitter]]\nshape = \"sphere\"\ncenter = [1001, 1, 1]\nradius = 0.3\nmarkers = 20000\n",
            "[[target]]\nshape = \"sphere\"\nradius = 0.5\n[[target.keyframe]]\nframe = 0\nposition = [1001, 1, 1]\n",
            "",
        ),
    ]
}

#[test]
fn every_refused_scene_names_its_key_and_what_is_allowed() {
    let cases = refused();
    let bad: Vec<String> = cases
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            wrong_refusal(&c.text, c.prefix, c.key, c.words).map(|why| format!("case {i} ({}): {why}", c.key))
        })
        .collect();
    assert!(
        bad.is_empty(),
        "{} of {} cases:\n{}",
        bad.len(),
        cases.len(),
        bad.join("\n")
    );
}

#[test]
fn scenes_at_the_edges_are_accepted() {
    for text in accepted() {
        if let Err(e) = parse(&text) {
            panic!("refused: {e}\n{text}");
        }
    }
    let s = parse(&with("", "[control]\nmarker_radius = 0.5\ncontrol_radius = 0.001\n"))
        .expect("16 cells and under one cell");
    assert_eq!(s.radius_cells(s.control.marker_radius), 16);
    assert_eq!(s.radius_cells(s.control.control_radius), 1);
    let turning = "frames = 30\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 5000\n[control]\ncount = 100\n[[target]]\nshape = \"box\"\nsize = [1.3, 1.3, 0.2]\n[[target.keyframe]]\nframe = 0\n[[target.keyframe]]\nframe = 20\nrotation = [0.0, 0.0, 90.0]\n";
    assert!(parse(turning).is_ok());
}

// ---- the key table ----

/// `part` with its line for key `name` replaced by `new` (or `new` added).
fn set_line(part: &str, name: &str, new: &str) -> String {
    let prefix = format!("{name} =");
    if part.lines().any(|l| l.starts_with(&prefix)) {
        let lines: Vec<&str> = part
            .lines()
            .map(|l| if l.starts_with(&prefix) { new } else { l })
            .collect();
        lines.join("\n") + "\n"
    } else {
        format!("{part}{new}\n")
    }
}

/// The minimal scene with `key` (dotted, `[]` for index 0) set to `value`,
/// in a table and target that have it.
/// A teapot surface emitter, small, with one keyframe holding `keyframe_line`.
fn mesh_emitter(keyframe_line: &str) -> String {
    format!(
        "[[emitter]]\nshape = \"mesh\"\nmesh = \"{}/scenes/meshes/teapot.obj\"\nfrom = \"surface\"\nmarkers = 20000\n\
         [[emitter.keyframe]]\nframe = 0\nscale = 0.02\n{keyframe_line}\n",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn set(key: &str, value: &str) -> String {
    let line = |k: &str| format!("{k} = {value}");
    let with_domain = |name: &str, new: &str| build("", &set_line(DOMAIN, name, new), EMITTER, TARGET, "");
    let with_emitter = |name: &str, new: &str| build("", DOMAIN, &set_line(EMITTER, name, new), TARGET, "");
    let edit = set_line;
    let (table, name) = key.rsplit_once('.').unwrap_or(("", key));
    match table {
        "" => with(&line(name), ""),
        "domain" => with_domain(name, &line(name)),
        "emitter[]" if name == "size" => build(
            "",
            DOMAIN,
            &format!(
                "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nmarkers = 20000\n{}\n",
                line(name)
            ),
            TARGET,
            "",
        ),
        "emitter[]" => with_emitter(name, &line(name)),
        "emitter[].keyframe[]" => build(
            "",
            DOMAIN,
            &mesh_emitter(&line(name)).replace("scale = 0.02\nscale", "scale"),
            TARGET,
            "",
        ),
        "target[]" => {
            let shape = match name {
                "size" => "shape = \"box\"",
                "major_radius" | "minor_radius" => "shape = \"torus\"\nmajor_radius = 0.5\nminor_radius = 0.1",
                "half_length" => "shape = \"capsule\"\nradius = 0.1\nhalf_length = 0.3",
                _ => "shape = \"sphere\"\nradius = 0.5",
            };
            with_target(&edit(&format!("[[target]]\n{shape}\n"), name, &line(name)))
        }
        "target[].keyframe[]" => with_keyframes(&format!("[[target.keyframe]]\nframe = 0\n{}\n", line(name))),
        "target[].strength_map" => with_target(&edit(
            &format!("{TARGET}[target.strength_map]\nkind = \"ramp\"\naxis = [1.0, 0.0, 0.0]\nfrom = -0.5\nto = 0.5\nvalues = [1.0, 0.0]\n"),
            name,
            &line(name),
        )),
        "force[]" => {
            let force = match name {
                "acceleration" => "kind = \"buoyancy\"\nacceleration = [0.0, 1.0, 0.0]",
                "amplitude" | "scale" | "speed" => "kind = \"curl_noise\"",
                _ => "kind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]",
            };
            with("", &edit(&format!("[[force]]\n{force}\n"), name, &line(name)))
        }
        // A small ball near a corner, clear of the emitter and the target.
        "collider[]" | "collider[].keyframe[]" => {
            let shape = match name {
                "size" => "shape = \"box\"",
                "major_radius" | "minor_radius" => "shape = \"torus\"\nmajor_radius = 0.1\nminor_radius = 0.05",
                "half_length" => "shape = \"capsule\"\nradius = 0.05\nhalf_length = 0.1",
                "sdf_cells" => &format!(
                    "shape = \"mesh\"\nmesh = \"{}/scenes/meshes/teapot.obj\"",
                    env!("CARGO_MANIFEST_DIR")
                ),
                _ => "shape = \"sphere\"\nradius = 0.1",
            };
            // (A teapot is 32 units wide: scaled to a small one.)
            let pose = match name {
                "sdf_cells" => "[[collider.keyframe]]\nframe = 0\nposition = [0.8, 0.8, 0.8]\nscale = 0.005\n",
                _ => "[[collider.keyframe]]\nframe = 0\nposition = [0.8, 0.8, 0.8]\n",
            };
            let text = match table {
                "collider[]" => edit(&format!("[[collider]]\n{shape}\n"), name, &line(name)) + pose,
                _ => format!("[[collider]]\n{shape}\n{}", edit(pose, name, &line(name))),
            };
            with("", &text)
        }
        "force[].region" => {
            let region = match name {
                "size" => "shape = \"box\"\ncenter = [0.0, 0.0, 0.0]",
                _ => "shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3",
            };
            let text = format!("[[force]]\nkind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]\n[force.region]\n{region}\n");
            with("", &edit(&text, name, &line(name)))
        }
        "force[].keyframe[]" => with(
            "",
            &format!("[[force]]\nkind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]\n[[force.keyframe]]\nframe = 0\n{}\n", line(name)),
        ),
        t => with("", &format!("[{t}]\n{}\n", line(name))),
    }
}

/// Values just outside a range (or breaking its form), as TOML.
fn outside(k: &spec::Key, cx: &spec::Ctx) -> Vec<String> {
    use spec::{Bound, Form, Lo, Valid};
    let Valid::Range { lo, hi, form } = k.valid else {
        return Vec::new();
    };
    let int = k.ty.starts_with("integer");
    let mut v: Vec<f64> = Vec::new();
    match lo {
        Lo::AtLeast(b) => v.push(
            b.value(cx) as f64
                - if int {
                    1.0
                } else {
                    1e-3 * (b.value(cx).abs() as f64).max(1.0)
                },
        ),
        Lo::Above(b) => v.push(b.value(cx) as f64),
        Lo::Free => {}
    }
    match hi {
        Some(Bound::WholeCells(n)) => v.push((n as f64 + 0.6) * cx.cell() as f64),
        Some(b) => v.push(b.value(cx) as f64 * if int { 1.0 } else { 1.001 } + if int { 1.0 } else { 1e-3 }),
        None => {}
    }
    if let (Form::PowerOfTwo | Form::Odd, Lo::AtLeast(b)) = (form, lo) {
        v.push(b.value(cx) as f64 + 1.0);
    }
    let mut out: Vec<String> = v
        .into_iter()
        .filter(|x| !(int && *x < 0.0))
        .map(|x| if int { format!("{}", x as u64) } else { format!("{x:?}") })
        .collect();
    if !int {
        out.extend(["nan", "inf", "-inf"].map(String::from));
    }
    if k.ty.starts_with('`') {
        // One bad component, the others from the default (or a valid size).
        let ok = match k.default {
            spec::Def::Vec3(d) => d,
            _ if k.key.starts_with("domain.m") => [if k.key.ends_with("min") { -1.0 } else { 1.0 }; 3],
            _ => [0.5; 3],
        };
        out = out
            .into_iter()
            .map(|x| format!("[{x}, {:?}, {:?}]", ok[1], ok[2]))
            .collect();
    }
    out
}

/// Every key with a range is checked against it: a value just outside each
/// end (and NaN and ±inf for floats) is refused with the key and the range
/// as the key table states it.
#[test]
fn every_range_in_the_key_table_is_checked() {
    let base = parse(&with("", "[turbulence]\n[render]\n")).unwrap();
    let cx = spec::Ctx {
        scene: &base,
        grid: Some(base.grid()),
    };
    let mut bad = Vec::new();
    let mut tried = 0;
    for k in spec::ALL {
        // Counts of tables are checked by the table counts above; the seed takes any u32.
        if matches!(k.key, "emitter" | "target" | "force" | "collider" | "seed") {
            continue;
        }
        for v in outside(k, &cx) {
            tried += 1;
            let text = set(k.key, &v);
            let key = k.at(&[0, 0]);
            let range = k.range_msg(&cx);
            if let Some(why) = wrong_refusal(&text, "x.toml", &key, &[&range]) {
                bad.push(format!("{key} = {v}: {why}"));
            }
        }
    }
    assert!(tried > 150, "only {tried} values tried");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn defaults_come_from_the_key_table() {
    let forces = "[[force]]\nkind = \"wind\"\nvelocity = [1.0, 0.0, 0.0]\n[force.region]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\n[[force.keyframe]]\nframe = 0\n[[force]]\nkind = \"curl_noise\"\n";
    let s = parse(&with("", &format!("[turbulence]\n[render]\n{forces}"))).unwrap();
    let (wind, curl) = (&s.forces[0], &s.forces[1]);
    let json = |k: &spec::Key| -> String {
        match k.default {
            spec::Def::Int(v) => v.to_string(),
            spec::Def::Float(v) | spec::Def::FloatShown(v, _) => format!("{v:?}"),
            spec::Def::Vec3(v) => format!("{v:?}"),
            spec::Def::Bool(v) => v.to_string(),
            spec::Def::Word(w) => w.to_string(),
            _ => String::new(),
        }
    };
    let t = s.turbulence.as_ref().unwrap();
    let r = s.render.as_ref().unwrap();
    let kf = &s.targets[0].keyframes[0];
    let me = parse(&build("", DOMAIN, &mesh_emitter(""), TARGET, "")).unwrap();
    let ekf = me.emitters[0].keyframes[0];
    let e0 = &s.emitters[0];
    let mut have: Vec<(&spec::Key, String)> = vec![
        (
            &spec::EMITTER_VELOCITY,
            format!("{:?}", e0.velocity.unwrap_or(spec::EMITTER_VELOCITY.vec3())),
        ),
        (
            &spec::EMITTER_NORMAL_SPEED,
            format!("{:?}", e0.normal_speed.unwrap_or(spec::EMITTER_NORMAL_SPEED.float())),
        ),
        (
            &spec::EMITTER_FROM,
            format!("{:?}", e0.from_or_default()).to_lowercase(),
        ),
        (&spec::EMITTER_KEYFRAME_POSITION, format!("{:?}", ekf.position)),
        (&spec::EMITTER_KEYFRAME_ROTATION, format!("{:?}", ekf.rotation)),
        (&spec::EMITTER_KEYFRAME_SCALE, "1.0".to_string()),
        (&spec::NAME, s.name.clone()),
        (&spec::SEED, s.seed.to_string()),
        (&spec::FRAMES, s.frames.to_string()),
        (&spec::DT, format!("{:?}", s.dt)),
        (&spec::INTEGRATOR, s.integrator.name().to_string()),
        (&spec::DOMAIN_CELLS, s.domain.cells.to_string()),
        (&spec::EMITTER_START_FRAME, s.emitters[0].start_frame.to_string()),
        (&spec::EMITTER_RATE, s.emitters[0].rate.to_string()),
        (&spec::CONTROL_COUNT, s.control.count.to_string()),
        (&spec::CONTROL_MARKER_RADIUS, format!("{:?}", s.control.marker_radius)),
        (&spec::CONTROL_CONTROL_RADIUS, format!("{:?}", s.control.control_radius)),
        (
            &spec::CONTROL_PLACEMENT,
            format!("{:?}", s.control.placement).to_lowercase(),
        ),
        (&spec::CONTROL_DARTS, s.control.darts.to_string()),
        (&spec::CONTROL_DENSITY_RATIO, format!("{:?}", s.control.density_ratio)),
        (&spec::CONTROL_SWAPS, s.control.swaps.to_string()),
        (&spec::CONTROL_SWAP_PAIRS, s.control.swap_pairs.name().to_string()),
        (&spec::CONTROL_ATTRACTION, format!("{:?}", s.control.attraction)),
        (
            &spec::CONTROL_ATTRACTION_OFFSET,
            format!("{:?}", s.control.attraction_offset),
        ),
        (
            &spec::CONTROL_ATTRACTION_RAMP,
            format!("{:?}", s.control.attraction_ramp),
        ),
        (&spec::CONTROL_DAMPING, format!("{:?}", s.control.damping)),
        (
            &spec::CONTROL_VELOCITY_RADIUS,
            format!("{:?}", s.control.velocity_radius),
        ),
        (&spec::REDISTRIBUTE_ENABLED, s.redistribute.enabled.to_string()),
        (&spec::REDISTRIBUTE_COUNT, s.redistribute.count.to_string()),
        (&spec::REDISTRIBUTE_EPSILON, format!("{:?}", s.redistribute.epsilon)),
        (&spec::REDISTRIBUTE_TRIES, s.redistribute.tries.to_string()),
        (&spec::TURBULENCE_CAPACITY, t.capacity.to_string()),
        (&spec::TURBULENCE_RADIUS, format!("{:?}", t.radius)),
        (&spec::TURBULENCE_RADIUS_SPREAD, format!("{:?}", t.radius_spread)),
        (&spec::TURBULENCE_MAGNITUDE, format!("{:?}", t.magnitude)),
        (&spec::TURBULENCE_MAGNITUDE_SPREAD, format!("{:?}", t.magnitude_spread)),
        (&spec::TURBULENCE_MAX_MAGNITUDE, format!("{:?}", t.max_magnitude)),
        (&spec::TURBULENCE_SPAWN_DARTS, t.spawn_darts.to_string()),
        (&spec::TURBULENCE_SPAWN_DENSITY, format!("{:?}", t.spawn_density)),
        (&spec::TURBULENCE_SPAWN_ENERGY, format!("{:?}", t.spawn_energy)),
        (&spec::TURBULENCE_REMOVE_DENSITY, format!("{:?}", t.remove_density)),
        (&spec::TURBULENCE_REMOVE_MAGNITUDE, format!("{:?}", t.remove_magnitude)),
        (&spec::TURBULENCE_PSE_STRENGTH, format!("{:?}", t.pse_strength)),
        (&spec::TURBULENCE_PSE_DISTANCE, format!("{:?}", t.pse_distance)),
        (&spec::TURBULENCE_SPINNING, t.spinning.to_string()),
        (&spec::TARGET_FROM_FRAME, s.targets[0].from_frame.to_string()),
        (&spec::KEYFRAME_POSITION, format!("{:?}", kf.position)),
        (&spec::KEYFRAME_ROTATION, format!("{:?}", kf.rotation)),
        (&spec::KEYFRAME_SCALE, format!("{:?}", kf.scale)),
        (&spec::KEYFRAME_STRENGTH, format!("{:?}", kf.strength)),
        (&spec::TARGET_STRENGTH, format!("{:?}", s.targets[0].strength)),
        (&spec::FORCE_DRAG, format!("{:?}", wind.drag_or_default())),
        (&spec::FORCE_AMPLITUDE, format!("{:?}", curl.amplitude_or_default())),
        (&spec::FORCE_SCALE, format!("{:?}", curl.scale_or_default())),
        (&spec::FORCE_SPEED, format!("{:?}", curl.speed_or_default())),
        (
            &spec::REGION_FALLOFF,
            format!("{:?}", wind.region.as_ref().unwrap().falloff),
        ),
        (
            &spec::FORCE_KEYFRAME_STRENGTH,
            format!("{:?}", wind.keyframes[0].strength),
        ),
        (&spec::RENDER_WIDTH, r.width.to_string()),
        (&spec::RENDER_HEIGHT, r.height.to_string()),
        (&spec::RENDER_CAMERA_POSITION, format!("{:?}", r.camera_position)),
        (&spec::RENDER_CAMERA_LOOK_AT, format!("{:?}", r.camera_look_at)),
        (&spec::RENDER_CAMERA_FOV, format!("{:?}", r.camera_fov)),
        (&spec::RENDER_LIGHT_DIRECTION, format!("{:?}", r.light_direction)),
        (&spec::RENDER_SHADOW_RESOLUTION, r.shadow_resolution.to_string()),
        (&spec::RENDER_SHADOW_KERNEL, r.shadow_kernel.to_string()),
        (&spec::RENDER_DEPTH_BITS, r.depth_bits.to_string()),
        (&spec::RENDER_SHADOW_SMOOTHING, format!("{:?}", r.shadow_smoothing)),
        (&spec::RENDER_SHADOW_STRENGTH, format!("{:?}", r.shadow_strength)),
        (&spec::RENDER_PARTICLE_SIZE, format!("{:?}", r.particle_size)),
        (&spec::RENDER_OPACITY, format!("{:?}", r.opacity)),
        (&spec::RENDER_COLOR, format!("{:?}", r.color)),
        (&spec::RENDER_BACKGROUND, format!("{:?}", r.background)),
        (&spec::EXPORT_VDB_VELOCITY, s.export.vdb_velocity.to_string()),
        (
            &spec::EXPORT_VDB_DENSITY_SCALE,
            format!("{:?}", s.export.vdb_density_scale),
        ),
        (
            &spec::EXPORT_VDB_COMPRESSION,
            format!("{:?}", s.export.vdb_compression).to_lowercase(),
        ),
        (&spec::EXPORT_VDB_HALF, s.export.vdb_half.to_string()),
        (&spec::EXPORT_VDB_COLOR, s.export.vdb_color.to_string()),
    ];
    // Colliders: a sphere without keyframes rests at the key table's pose.
    let c = parse(&with("", "[[collider]]\nshape = \"sphere\"\nradius = 0.1\n")).unwrap();
    let (col, kf) = (&c.colliders[0], c.colliders[0].keyframes[0]);
    have.extend([
        (&spec::COLLIDER_SLIP, format!("{:?}", col.slip).to_lowercase()),
        (&spec::COLLIDER_SDF_CELLS, col.sdf_cells_or_default().to_string()),
        (&spec::COLLIDER_KEYFRAME_POSITION, format!("{:?}", kf.position)),
        (&spec::COLLIDER_KEYFRAME_ROTATION, format!("{:?}", kf.rotation)),
        (&spec::COLLIDER_KEYFRAME_SCALE, format!("{:?}", kf.scale)),
    ]);
    for (k, v) in &have {
        assert_eq!(&json(k), v, "{}", k.key);
    }
    // Every key with a value default is compared above.
    let with_value = spec::ALL
        .iter()
        .filter(|k| !matches!(k.default, spec::Def::Required | spec::Def::Text(_)))
        .count();
    assert_eq!(have.len(), with_value);
}

/// The key tables of docs/scene-format.md: (dotted key, row) for every row
/// under a `| key | type | default | valid | meaning |` header, the section
/// heading giving the table (`[[target.keyframe]]` → `target[].keyframe[].`).
fn doc_rows(doc: &str) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    let mut prefix: Option<String> = None;
    let mut in_table = false;
    for line in doc.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            in_table = false;
            prefix = if h.starts_with("Top-level keys") {
                Some(String::new())
            } else if let Some(t) = h.strip_prefix("`[[").and_then(|t| t.strip_suffix("]]`")) {
                Some(t.split('.').map(|p| format!("{p}[].")).collect())
            } else {
                // `[force.region]`: a table inside each entry of an array of tables.
                h.strip_prefix("`[")
                    .and_then(|t| t.strip_suffix("]`"))
                    .map(|t| match t.rsplit_once('.') {
                        Some((array, name)) => format!("{array}[].{name}."),
                        None => format!("{t}."),
                    })
            };
            continue;
        }
        if line.starts_with("| key | type | default | valid | meaning |") {
            in_table = prefix.is_some();
            continue;
        }
        if !line.starts_with('|') {
            in_table = false;
            continue;
        }
        if in_table && !line.starts_with("|---") {
            let name = line.split('`').nth(1).unwrap_or("");
            rows.push((format!("{}{name}", prefix.as_deref().unwrap_or("")), line.to_string()));
        }
    }
    rows
}

/// The docs' key tables are the key table: the same keys, and each row as
/// the key table writes it. `WISP_BLESS_DOCS=1` rewrites the docs' rows from
/// the key table (then review the diff).
#[test]
fn the_docs_key_tables_are_the_key_table() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/scene-format.md");
    let mut doc = std::fs::read_to_string(path).unwrap();
    if std::env::var_os("WISP_BLESS_DOCS").is_some() {
        for (key, row) in doc_rows(&doc.clone()) {
            if let Some(k) = spec::key(&key) {
                doc = doc.replace(&row, &k.doc_row());
            }
        }
        std::fs::write(path, &doc).unwrap();
    }
    let rows = doc_rows(&doc);
    let mut bad = Vec::new();
    for (key, row) in &rows {
        match spec::key(key) {
            None => bad.push(format!("the docs have {key}, the key table does not")),
            Some(k) if k.doc_row() != *row => bad.push(format!("{key}:\n  docs: {row}\n  spec: {}", k.doc_row())),
            Some(_) => {}
        }
    }
    for k in spec::ALL {
        if !rows.iter().any(|(key, _)| key == k.key) {
            bad.push(format!("the key table has {}, the docs do not", k.key));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// The few limits the key table states in words are its constants' values.
#[test]
fn the_key_tables_words_match_its_constants() {
    let steps = (1.0 / (spec::CELL_STEPS * f32::EPSILON)).round();
    assert!(
        spec::DOMAIN_CELLS.also.contains(&format!("1/{steps}")),
        "{}",
        spec::DOMAIN_CELLS.also
    );
    assert!(spec::DOMAIN_MAX
        .also
        .contains(&format!("at least {}", spec::MIN_EXTENT)));
    assert!(spec::RENDER_CAMERA_LOOK_AT.doc.contains("10⁻⁶") && spec::MIN_LENGTH == 1e-6);
    let doc = include_str!("../../docs/scene-format.md")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    assert!(doc.contains(&format!("1/{steps} of the")), "the grid's precision rule");
    assert!(doc.contains("at most 10⁵ in magnitude") && spec::MAX_COORD == 1e5);
    assert!(doc.contains(&format!("within {} longest extents", spec::CAMERA_REACH)));
    assert!(doc.contains("a scene at most 64 MiB") && spec::MAX_SCENE_BYTES == 64 << 20);
}

// ---- --set overrides ----

fn with_set(text: &str, set: &[&str]) -> Result<Scene> {
    Scene::parse_with(text, Path::new("x.toml"), &Override::parse_all(set)?)
}

fn set_err(text: &str, set: &[&str]) -> String {
    match with_set(text, set) {
        Ok(_) => panic!("--set {set:?} should have been refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn overrides_give_the_scene_an_edited_file_gives() {
    let base = with(
        "seed = 3",
        "[render]\nwidth = 64\nheight = 64\n[[target.keyframe]]\nframe = 0\n",
    );
    let edited = base
        .replace("seed = 3", "seed = 9")
        .replace("markers = 20000", "markers = 30000")
        .replace("position = ", "x = ")
        .replace(
            "[[target.keyframe]]\nframe = 0\n",
            "[[target.keyframe]]\nframe = 0\nposition = [0, 0.1, 0]\n",
        )
        + "\n[control]\nattraction = 20.0\n";
    let edited = edited.replace("width = 64", "width = 64\ncamera_fov = 30");
    let a = with_set(
        &base,
        &[
            "seed=9",
            "emitter[0].markers=30000",
            "control.attraction=20",
            "target[0].keyframe[0].position=[0,0.1,0]",
            "render.camera_fov=30",
        ],
    )
    .unwrap();
    let b = parse(&edited).unwrap();
    assert_eq!(format!("{:?}", a), format!("{:?}", b));
    // The last of a key wins; a table the file lacks is made.
    let s = with_set(&base, &["seed=1", "seed=2", "turbulence.capacity=64"]).unwrap();
    assert_eq!(s.seed, 2);
    assert_eq!(s.turbulence.unwrap().capacity, 64);
    // A count written as a float is that count; a float key stays a float.
    let s = with_set(
        &base,
        &[
            "emitter[0].markers=3e4",
            "control.count=1.5e3",
            "control.attraction=2e1",
        ],
    )
    .unwrap();
    assert_eq!((s.emitters[0].markers, s.control.count), (30_000, 1500));
    assert_eq!(s.control.attraction, 20.0);
}

#[test]
fn bad_overrides_name_the_override() {
    let base = with("", "[control]\ncount = 500\n");
    let cases: &[(&str, &[&str])] = &[
        ("control.attraction=abc", &["not a TOML value", "quoted"]),
        ("control.attraction=\"abc\"", &["invalid type", "string"]),
        ("control.atraction=3", &["unknown field `atraction`"]),
        ("nope=3", &["unknown field `nope`"]),
        ("control.damping=2", &["damping"]),
        ("emitter[1].markers=5", &["index out of range", "1 emitter entry"]),
        ("emitter.markers=5", &["array of 1 tables", "emitter[0]"]),
        ("seed.x=1", &["invalid type: map, expected u32"]),
        ("control.count.x=1", &["control.count is integer, not a table"]),
        (
            "target[0].keyframe[0].scale=1",
            &["target[0].keyframe[0]: the scene has no [[target.keyframe]] table there"],
        ),
        ("domain.max=[1,1]", &["3 numbers"]),
        // A whole number as a float is that integer; a fraction is not.
        ("emitter[0].markers=2.5", &["invalid type: floating point"]),
        ("emitter[0].markers=1e30", &["invalid type: floating point"]),
        ("render={width=3}", &["render.width: "]),
    ];
    for (arg, words) in cases {
        let e = set_err(&base, &[arg]);
        assert!(e.starts_with(&format!("--set {arg}: ")), "{arg}: {e}");
        for w in *words {
            assert!(e.contains(w), "{arg}: {e} lacks {w:?}");
        }
    }
    // A file error stays the file's, by line.
    let e = set_err(&with("seed = -1", ""), &["control.attraction=3"]);
    assert!(e.starts_with("x.toml:1:"), "{e}");
    // Without overrides, nothing changes.
    assert_eq!(
        err(&with("seed = -1", "")),
        with_set(&with("seed = -1", ""), &[]).unwrap_err().to_string()
    );
}
