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

/// Smoke at x < 0, its target beyond a wall thinner than a cell (0.1) at
/// x = 0 (`wall`, with its mesh `files`): no marker or control particle on
/// or through the wall at any exported frame, none inside, and the control
/// particles held at it.
fn wall_holds_every_marker_back(wall: &str, files: &[(&str, &str)], test: &str) {
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 6000\n";
    let text = scene(emitter, "[0.55, 0.0, 0.0]", wall);
    for b in backends(test) {
        let out = run_with(files, &text, b, &format!("{test}-{b}"), 4);
        for f in (0..40).step_by(4).chain([39]) {
            let m = read_ply(&out.join(format!("markers/{f:05}.ply")));
            let c = read_ply(&out.join(format!("controls/{f:05}.ply")));
            let controls = c.iter().filter(|p| p.1 == 0);
            let through = m.iter().chain(controls).filter(|p| p.0[0] >= -0.015).count();
            assert_eq!(through, 0, "{b}: frame {f}: {through} particles on or through the wall");
        }
        assert_none_inside(
            &out,
            "collider_pushed_controls",
            &format!("{b}: nothing reached the wall"),
        );
    }
}

/// `inside_colliders` 0 on every frame of `out`'s stats, and the counter
/// `pushed` above 0 over the run (else `why`).
fn assert_none_inside(out: &Path, pushed: &str, why: &str) {
    let s = stats(out);
    assert!(s.iter().all(|l| l["inside_colliders"] == 0), "{why}: inside a collider");
    let n: u64 = s.iter().map(|l| l[pushed].as_u64().unwrap()).sum();
    assert!(n > 0, "{why}");
}

#[test]
fn a_wall_without_a_gap_holds_every_marker_back() {
    wall_holds_every_marker_back(WALL, &[], "wall");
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
        assert_none_inside(&out, "collider_pushed", &format!("{b}: the moving ball pushed nothing"));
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
    ("[[collider]]\nshape = \"mesh\"\nmesh = \"x.obj\"\n", "collider[0].mesh"),
    ("[[collider]]\nshape = \"mesh\"\n", "collider[0].mesh"),
    ("[[collider]]\nshape = \"sphere\"\nradius = 0.1\nsdf_cells = 32\n", "collider[0].sdf_cells"),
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
    refused(&d, emitter, cases);
}

/// Each (what is added to a valid scene written in `d`, the key the error
/// must name): `wisp plan` exits 2 naming the key, without a panic.
fn refused<'a>(d: &Path, emitter: &str, cases: impl IntoIterator<Item = (String, &'a str)>) {
    for (i, (extra, key)) in cases.into_iter().enumerate() {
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

// ---- mesh colliders ----

/// A convex mesh as OBJ text, each face turned to face away from `centre`,
/// and its face planes (unit normal, offset): the exact signed distance of a
/// point inside is the largest n·x − d (negative inside).
struct Convex {
    obj: String,
    planes: Vec<(glam::DVec3, f64)>,
}

fn convex(verts: &[glam::DVec3], tris: &[[usize; 3]], centre: glam::DVec3) -> Convex {
    let mut obj = String::new();
    for v in verts {
        obj += &format!("v {} {} {}\n", v.x, v.y, v.z);
    }
    let mut planes = Vec::new();
    for &[a, b, c] in tris {
        let (pa, pb, pc) = (verts[a], verts[b], verts[c]);
        let mut n = (pb - pa).cross(pc - pa);
        let (b, c) = if n.dot((pa + pb + pc) / 3.0 - centre) < 0.0 {
            n = -n;
            (c, b)
        } else {
            (b, c)
        };
        let n = n.normalize();
        planes.push((n, n.dot(pa)));
        obj += &format!("f {} {} {}\n", a + 1, b + 1, c + 1);
    }
    Convex { obj, planes }
}

/// A UV sphere of radius `r` about `c` (`n` rings).
fn ball(c: glam::DVec3, r: f64, n: usize) -> Convex {
    use std::f64::consts::PI;
    let mut v = vec![c + glam::DVec3::Y * r, c - glam::DVec3::Y * r];
    let seg = 2 * n;
    for i in 1..n {
        let t = PI * i as f64 / n as f64;
        for j in 0..seg {
            let p = 2.0 * PI * j as f64 / seg as f64;
            v.push(c + glam::DVec3::new(t.sin() * p.cos(), t.cos(), t.sin() * p.sin()) * r);
        }
    }
    let at = |i: usize, j: usize| 2 + (i - 1) * seg + j % seg;
    let mut f = Vec::new();
    for j in 0..seg {
        f.push([0, at(1, j), at(1, j + 1)]);
        f.push([1, at(n - 1, j + 1), at(n - 1, j)]);
        for i in 1..n - 1 {
            f.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            f.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    convex(&v, &f, c)
}

/// A box about `c` with full extents `s`.
fn cuboid(c: glam::DVec3, s: glam::DVec3) -> Convex {
    let v: Vec<glam::DVec3> = (0..8)
        .map(|k| c + (glam::DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64) - 0.5) * s)
        .collect();
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let f: Vec<[usize; 3]> = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    convex(&v, &f, c)
}

impl Convex {
    /// The exact signed distance inside (the largest plane distance; a
    /// positive value is outside, and a lower bound of the distance there).
    fn depth(&self, p: [f32; 3]) -> f64 {
        let x = glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        self.planes.iter().map(|(n, d)| n.dot(x) - d).fold(f64::MIN, f64::max)
    }
}

/// `text` with its mesh files written beside it, run on `backend`.
fn run_with(files: &[(&str, &str)], text: &str, backend: &str, tag: &str, every: u32) -> PathBuf {
    let d = tmp(&format!("{tag}-files"));
    for (name, body) in files {
        std::fs::write(d.join(name), body).unwrap();
    }
    let text = text.replace("MESHDIR", d.to_str().unwrap());
    run(&text, backend, tag, every)
}

#[test]
fn a_mesh_wall_without_a_gap_holds_every_marker_back() {
    // The wall as an OBJ box, thinner than a grid cell (0.1) at x = 0; its
    // lattice resolves the thickness (two lattice cells across it).
    let wall = cuboid(glam::DVec3::ZERO, glam::DVec3::new(0.03, 2.0, 2.0));
    let col = "[[collider]]\nshape = \"mesh\"\nmesh = \"MESHDIR/wall.obj\"\nsdf_cells = 128\n";
    wall_holds_every_marker_back(col, &[("wall.obj", &wall.obj)], "mwall");
}

/// A mesh ball keyframed through a formed cloud, and a deforming one that
/// grows in the middle of it: at every exported frame no marker is inside
/// its lattice's field (the stats) nor inside the exact mesh at that frame
/// (its pose, and its vertex blend) by more than the interpolation allows.
#[test]
fn mesh_colliders_moving_and_deforming_leave_no_marker_inside() {
    let emitter = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.45\nmarkers = 8000\n";
    let o = glam::DVec3::ZERO;
    let moving = "[[collider]]\nshape = \"mesh\"\nmesh = \"MESHDIR/ball.obj\"\nsdf_cells = 32\n[[collider.keyframe]]\nframe = 4\n\
                  position = [-0.7, 0.05, 0.0]\n[[collider.keyframe]]\nframe = 28\nposition = [0.7, -0.05, 0.1]\n";
    // A coarse lattice for the growing ball: it is rebuilt on 22 frames,
    // and on lavapipe a rebuild of this one costs about 80 µs a node.
    let growing =
        "[[collider]]\nshape = \"mesh\"\nmesh = \"MESHDIR/small.obj\"\nsdf_cells = 16\n[[collider.mesh_keyframe]]\nframe = 5\n\
                   file = \"MESHDIR/small.obj\"\n[[collider.mesh_keyframe]]\nframe = 25\nfile = \"MESHDIR/big.obj\"\n";
    let (b25, small, big) = (ball(o, 0.25, 10), ball(o, 0.05, 10), ball(o, 0.3, 10));
    let files = [
        ("ball.obj", b25.obj.as_str()),
        ("small.obj", &small.obj),
        ("big.obj", &big.obj),
    ];
    for (tag, col) in [("moving", moving), ("growing", growing)] {
        let text = scene(emitter, "[0.0, 0.0, 0.0]", col);
        for b in backends("mesh_colliders_moving_and_deforming_leave_no_marker_inside") {
            let out = run_with(&files, &text, b, &format!("m{tag}-{b}"), 1);
            let (mut near, mut worst) = (0usize, f64::MIN);
            // The lattice's spacing: its box's longest side over sdf_cells.
            let h = if tag == "moving" { 0.5 / 32.0 } else { 0.6 / 16.0 };
            for f in 0..40u32 {
                // The exact mesh at f: the ball moved, or the blend of the two balls' radii.
                let radius = match tag {
                    "moving" => 0.25,
                    _ => 0.05 + (0.3 - 0.05) * ((f as f64 - 5.0) / 20.0).clamp(0.0, 1.0),
                };
                // Trilinear interpolation follows a ball of radius r to about
                // h² / (8 r): allow four times that inside the exact mesh.
                let allowed = h * h / (2.0 * radius);
                let depth = |p: [f32; 3]| -> f64 {
                    if tag == "moving" {
                        let sc_pose = |k: u32| {
                            let t = ((k as f64 - 4.0) / 24.0).clamp(0.0, 1.0);
                            glam::DVec3::new(-0.7, 0.05, 0.0).lerp(glam::DVec3::new(0.7, -0.05, 0.1), t)
                        };
                        let c = sc_pose(f);
                        b25.depth([p[0] - c.x as f32, p[1] - c.y as f32, p[2] - c.z as f32])
                    } else {
                        let t = ((f as f64 - 5.0) / 20.0).clamp(0.0, 1.0);
                        // Blending two UV spheres of the same topology: a UV sphere of the blended radius.
                        let r = 0.05 + (0.3 - 0.05) * t;
                        big.depth([
                            p[0] * (0.3 / r) as f32,
                            p[1] * (0.3 / r) as f32,
                            p[2] * (0.3 / r) as f32,
                        ]) * (r / 0.3)
                    }
                };
                for (p, _) in read_ply(&out.join(format!("markers/{f:05}.ply"))) {
                    let d = depth(p);
                    worst = worst.max(-d / allowed);
                    near += (d.abs() < 0.05) as usize;
                }
            }
            assert!(near > 0, "{tag} {b}: the collider never met the smoke");
            assert!(
                worst <= 1.0,
                "{tag} {b}: a marker {worst} x h²/(2r) inside the exact mesh"
            );
            assert_none_inside(
                &out,
                "collider_pushed",
                &format!("{tag} {b}: the collider pushed nothing"),
            );
        }
    }
}

#[test]
fn bad_mesh_colliders_exit_2_naming_the_key() {
    let emitter = "[[emitter]]\nshape = \"box\"\ncenter = [-0.55, 0.0, 0.0]\nsize = [0.6, 0.8, 0.8]\nmarkers = 600\n";
    let d = tmp("badmesh");
    let o = glam::DVec3::ZERO;
    let cube = cuboid(o, glam::DVec3::splat(0.2));
    std::fs::write(d.join("cube.obj"), &cube.obj).unwrap();
    std::fs::write(d.join("ball.obj"), ball(o, 0.1, 6).obj).unwrap();
    // A flat square: no inside.
    std::fs::write(
        d.join("flat.obj"),
        "v 0 0 0\nv 0.2 0 0\nv 0.2 0.2 0\nv 0 0.2 0\nf 1 2 3\nf 1 3 4\n",
    )
    .unwrap();
    // The emitter's box as a mesh: it fills the emitter.
    let over = cuboid(glam::DVec3::new(-0.55, 0.0, 0.0), glam::DVec3::splat(0.95));
    std::fs::write(d.join("over.obj"), &over.obj).unwrap();
    let col = |rest: &str| format!("[[collider]]\nshape = \"mesh\"\n{rest}");
    // Three 160-cell lattices of a small cube: (160 + 1 + 2 × 8)³ nodes, 89 MiB
    // each, so the second is over the 128 MiB all of them may take.
    let mut huge = String::new();
    for _ in 0..3 {
        huge += &col("mesh = \"cube.obj\"\nsdf_cells = 160\n");
    }
    let cases: Vec<(String, &str)> = vec![
        (col("mesh = \"missing.obj\"\n"), "collider[0].mesh"),
        (col("mesh = \"flat.obj\"\n"), "collider[0].mesh"),
        (col("mesh = \"cube.obj\"\nsdf_cells = 4\n"), "collider[0].sdf_cells"),
        (col("mesh = \"cube.obj\"\nsdf_cells = 100000\n"), "collider[0].sdf_cells"),
        (col("mesh = \"cube.obj\"\nradius = 0.2\n"), "collider[0].radius"),
        (col("mesh = \"cube.obj\"\n[[collider.mesh_keyframe]]\nframe = 0\nfile = \"ball.obj\"\n"), "collider[0].mesh_keyframe[0].file"),
        (col("mesh = \"cube.obj\"\n[[collider.mesh_keyframe]]\nframe = 3\nfile = \"cube.obj\"\n[[collider.mesh_keyframe]]\nframe = 3\nfile = \"cube.obj\"\n"), "collider[0].mesh_keyframe[1].frame"),
        (col("mesh = \"cube.obj\"\n[[collider.mesh_keyframe]]\nframe = 3\n"), "file"),
        (huge, "collider[1].sdf_cells"),
        (col("mesh = \"over.obj\"\n"), "emitter[0]"),
    ];
    refused(&d, emitter, cases);
}
