//! What colliders do, read from the CLI's PLY files and stats on the CPU path
//! and, where a GPU is present, on it (the kernels are held to their twins
//! by tests/twin_colliders.rs): a wall thinner than a cell with no gap holds
//! every marker back; a sphere keyframed through a formed cloud has no marker
//! inside it at any exported frame, by the exact sphere at that frame's pose;
//! `inside_colliders` is 0 throughout; bad `[[collider]]` input exits 2 naming
//! the key; a scene without colliders has no collider stage or stat.

mod common;
use std::path::{Path, PathBuf};
use std::process::Command;
use wisp::scene::Scene;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-colliders-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small scene: smoke in `emitter`, a sphere target, and `rest`.
fn scene(emitter: &str, target: &str, rest: &str) -> String {
    format!(
        "seed = 7\nframes = 40\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 20\n\
         {emitter}\n[control]\ncount = 600\ndarts = 20000\nswaps = 4000\nmarker_radius = 0.15\ncontrol_radius = 0.15\n\
         velocity_radius = 0.2\n[redistribute]\ncount = 1000\n[[target]]\nshape = \"sphere\"\nradius = 0.3\n\
         [[target.keyframe]]\nframe = 0\nposition = {target}\n{rest}\n"
    )
}

/// Run `text` through the CLI on `backend`, every `every`-th frame exported;
/// the output directory.
fn run(text: &str, backend: &str, tag: &str, every: u32) -> PathBuf {
    let d = tmp(tag);
    let path = d.join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let out = d.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args([
            "run",
            path.to_str().unwrap(),
            "--backend",
            backend,
            "--export",
            "ply",
            "--every",
        ])
        .arg(every.to_string())
        .args(["--no-timing", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// A binary little-endian PLY's vertices: (x, y, z) and, where the vertex
/// has one, its `kind` (controls' files: 0 a control particle, 1 a target).
fn read_ply(path: &Path) -> Vec<([f32; 3], u8)> {
    let b = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let h = b.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&b[..h]).unwrap();
    assert!(header.contains("binary_little_endian"));
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    // The vertex element's properties: floats x, y, z first, then uchars.
    let props: Vec<&str> = header
        .lines()
        .skip_while(|l| !l.starts_with("element vertex"))
        .skip(1)
        .take_while(|l| l.starts_with("property"))
        .collect();
    assert!(props[..3].iter().all(|p| p.starts_with("property float")), "{header}");
    let stride = 12 + props[3..].len();
    (0..n)
        .map(|i| {
            let o = h + i * stride;
            let f = |k: usize| f32::from_le_bytes(b[o + 4 * k..o + 4 * k + 4].try_into().unwrap());
            ([f(0), f(1), f(2)], if stride > 12 { b[o + 12] } else { 0 })
        })
        .collect()
}

/// Every line of stats.jsonl as JSON.
fn stats(out: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn backends(test: &str) -> Vec<&'static str> {
    let mut v = vec!["cpu"];
    if common::gpu(test).is_some() {
        v.push("gpu");
    }
    v
}

const WALL: &str = "[[collider]]\nshape = \"box\"\nsize = [0.03, 2.0, 2.0]\n";

#[test]
fn a_wall_without_a_gap_holds_every_marker_back() {
    // Smoke at x < 0, its target beyond a wall thinner than a cell (0.1) at x = 0.
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 6000\n";
    let text = scene(emitter, "[0.55, 0.0, 0.0]", WALL);
    for b in backends("a_wall_without_a_gap_holds_every_marker_back") {
        let out = run(&text, b, &format!("wall-{b}"), 4);
        for f in (0..40).step_by(4).chain([39]) {
            let m = read_ply(&out.join(format!("markers/{f:05}.ply")));
            let c = read_ply(&out.join(format!("controls/{f:05}.ply")));
            let controls = c.iter().filter(|p| p.1 == 0);
            let through = m.iter().chain(controls).filter(|p| p.0[0] >= -0.015).count();
            assert_eq!(through, 0, "{b}: frame {f}: {through} particles on or through the wall");
        }
        let s = stats(&out);
        assert!(s.iter().all(|l| l["inside_colliders"] == 0), "{b}");
        // The control particles were held at the wall: the wall did something.
        let pushed: u64 = s.iter().map(|l| l["collider_pushed_controls"].as_u64().unwrap()).sum();
        assert!(pushed > 0, "{b}: nothing reached the wall");
    }
}

#[test]
fn a_sphere_through_a_cloud_has_no_marker_inside_at_any_frame() {
    let emitter = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.45\nmarkers = 8000\n";
    let ball = "[[collider]]\nshape = \"sphere\"\nradius = 0.25\n[[collider.keyframe]]\nframe = 4\n\
                position = [-0.7, 0.05, 0.0]\n[[collider.keyframe]]\nframe = 28\nposition = [0.7, -0.05, 0.1]\n";
    let text = scene(emitter, "[0.0, 0.0, 0.0]", ball);
    let sc = Scene::parse(&text, Path::new("ball.toml")).unwrap();
    for b in backends("a_sphere_through_a_cloud_has_no_marker_inside_at_any_frame") {
        let out = run(&text, b, &format!("ball-{b}"), 1);
        let mut near = 0usize;
        for f in 0..40u32 {
            let c = sc.colliders[0].pose(f).position.as_dvec3();
            for (p, _) in read_ply(&out.join(format!("markers/{f:05}.ply"))) {
                let d = glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64).distance(c) - 0.25;
                assert!(d >= 0.0, "{b}: frame {f}: a marker {d} inside the ball");
                near += (d < 0.05) as usize;
            }
        }
        assert!(near > 0, "{b}: the ball never met the smoke");
        let s = stats(&out);
        assert!(s.iter().all(|l| l["inside_colliders"] == 0), "{b}");
        let pushed: u64 = s.iter().map(|l| l["collider_pushed"].as_u64().unwrap()).sum();
        assert!(pushed > 0, "{b}: the moving ball pushed nothing");
    }
}

/// (what is added to a valid scene, the key the error must name).
const BAD: &[(&str, &str)] = &[
    ("[[collider]]\nshape = \"sphere\"\nradius = 0.1\ncolour = 1\n", "colour"),
    ("[[collider]]\nshape = \"sphere\"\n", "collider[0].radius"),
    ("[[collider]]\nshape = \"sphere\"\nradius = -0.1\n", "collider[0].radius"),
    ("[[collider]]\nshape = \"sphere\"\nradius = 0.1\nsize = [1.0, 1.0, 1.0]\n", "collider[0].size"),
    ("[[collider]]\nshape = \"box\"\n", "collider[0].size"),
    ("[[collider]]\nshape = \"torus\"\nmajor_radius = 0.2\nminor_radius = 0.3\n", "collider[0].minor_radius"),
    ("[[collider]]\nshape = \"mesh\"\nmesh = \"x.obj\"\n", "collider[0].shape"),
    ("[[collider]]\nshape = \"cone\"\n", "collider"),
    ("[[collider]]\nshape = \"sphere\"\nradius = 0.1\nslip = \"glue\"\n", "slip"),
    (
        "[[collider]]\nshape = \"sphere\"\nradius = 0.1\n[[collider.keyframe]]\nframe = 5\n[[collider.keyframe]]\nframe = 5\n",
        "collider[0].keyframe[1].frame",
    ),
    (
        "[[collider]]\nshape = \"sphere\"\nradius = 0.1\n[[collider.keyframe]]\nframe = 0\nscale = 0.0\n",
        "collider[0].keyframe[0].scale",
    ),
    (
        "[[collider]]\nshape = \"sphere\"\nradius = 0.1\n[[collider.keyframe]]\nframe = 0\nstrength = 2.0\n",
        "strength",
    ),
    // Fills the whole domain, the emitter, the target.
    ("[[collider]]\nshape = \"box\"\nsize = [3.0, 3.0, 3.0]\n", "collider[0]"),
    (
        "[[collider]]\nshape = \"box\"\nsize = [0.9, 0.9, 0.9]\n[[collider.keyframe]]\nframe = 0\nposition = [-0.55, 0.0, 0.0]\n",
        "emitter[0]",
    ),
    (
        "[[collider]]\nshape = \"sphere\"\nradius = 0.35\n[[collider.keyframe]]\nframe = 0\nposition = [0.55, 0.0, 0.0]\n",
        "target[0]",
    ),
];

#[test]
fn bad_colliders_exit_2_naming_the_key() {
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 600\n";
    let d = tmp("bad");
    let mut many = String::new();
    for _ in 0..17 {
        many += "[[collider]]\nshape = \"sphere\"\nradius = 0.05\n";
    }
    let cases = BAD.iter().map(|(a, k)| (a.to_string(), *k)).chain([(many, "collider")]);
    for (i, (extra, key)) in cases.enumerate() {
        let path = d.join(format!("bad{i}.toml"));
        std::fs::write(&path, scene(emitter, "[0.55, 0.0, 0.0]", &extra)).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args(["plan", path.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra}: {err}");
        assert!(err.contains(key), "{extra}: the error does not name {key}: {err}");
        assert!(!err.contains("panick"), "{err}");
    }
}

#[test]
fn colliders_show_in_the_plan_only_when_the_scene_has_them() {
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 600\n";
    let plain = Scene::parse(&scene(emitter, "[0.55, 0.0, 0.0]", ""), Path::new("a.toml")).unwrap();
    let walled = Scene::parse(&scene(emitter, "[0.55, 0.0, 0.0]", WALL), Path::new("b.toml")).unwrap();
    let names = |s: &Scene| wisp::sim::plan::FramePlan::new(s, 3).names();
    assert!(!names(&plain).iter().any(|n| n.contains("collider")));
    let w = names(&walled);
    let at = |n: &str| w.iter().position(|x| *x == n).unwrap();
    assert!(
        at("collider flow") + 1 == at("advect") && at("colliders") > at("redistribute"),
        "{w:?}"
    );
    let mut sim = wisp::Simulation::cpu(&plain).unwrap();
    sim.step().unwrap();
    let s = serde_json::to_string(&sim.stats().unwrap()).unwrap();
    assert!(!s.contains("collider"), "{s}");
}

#[test]
fn target_particles_inside_a_collider_are_not_sampled() {
    // A ball over the middle of the target at frame 0.
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 3000\n";
    let ball = "[[collider]]\nshape = \"sphere\"\nradius = 0.2\n[[collider.keyframe]]\nframe = 0\nposition = [0.5, 0.0, 0.0]\n";
    let sc = Scene::parse(&scene(emitter, "[0.55, 0.0, 0.0]", ball), Path::new("t.toml")).unwrap();
    let mut sims = vec![("cpu", wisp::Simulation::cpu(&sc).unwrap())];
    if let Some(g) = common::gpu("target_particles_inside_a_collider_are_not_sampled") {
        sims.push(("gpu", wisp::Simulation::gpu(&sc, &g.ctx).unwrap()));
    }
    for (b, mut sim) in sims {
        sim.step().unwrap();
        let (_, targets, _) = sim.controls().unwrap();
        assert_eq!(targets.len(), 600);
        let c = glam::Vec3::new(0.5, 0.0, 0.0);
        let inside = targets.iter().filter(|t| (t.truncate() - c).length() < 0.2).count();
        assert_eq!(inside, 0, "{b}: {inside} target particles inside the ball");
    }
}
