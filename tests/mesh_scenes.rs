//! Mesh targets end to end: meshes no one here made (a scan, an open teapot,
//! a scan broken on purpose) fill with smoke; Ψ turns into Ω; the creature's
//! smoke follows its walk. On the GPU (lavapipe in CI), else the CPU twin.

mod common;

use glam::{Vec3, Vec4Swizzles};
use std::path::{Path, PathBuf};
use wisp::mesh::bvh::{self, Bvh};
use wisp::scene::Scene;
use wisp::sim::Simulation;

fn load(name: &str) -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

/// The deforming path (tetrahedral embedding, posed vertices, SDF for the
/// stats) on both backends: the same energies and inside fractions.
#[test]
fn the_creature_runs_alike_on_both_backends() {
    let mut sc = lighter(load("creature.toml"), 20_000);
    sc.frames = 24;
    // Vortices make the runs chaotic, so the backends drift apart in the last bits; the mesh path is the question.
    sc.turbulence = None;
    let Some(g) = common::gpu("the_creature_runs_alike_on_both_backends") else {
        return;
    };
    let mut a = Simulation::gpu(&sc, &g.ctx).unwrap();
    let mut b = Simulation::twin(&sc).unwrap();
    for f in 0..sc.frames {
        a.step().unwrap();
        b.step().unwrap();
        if f % 6 == 5 {
            let (x, y) = (a.stats().unwrap(), b.stats().unwrap());
            let rel = (x.energy - y.energy).abs() / y.energy.max(1e-12);
            assert!(rel < 1e-3, "frame {f}: energy GPU {} CPU {}", x.energy, y.energy);
            assert!(
                (x.inside_fraction - y.inside_fraction).abs() < 2e-3,
                "frame {f}: inside GPU {} CPU {}",
                x.inside_fraction,
                y.inside_fraction
            );
            let (_, ta, _) = a.controls().unwrap();
            let (_, tb, _) = b.controls().unwrap();
            wisp::twin::assert_close_abs(&format!("frame {f}: target particles"), &ta, &tb, 1e-4);
        }
    }
}

fn sim(scene: &Scene, test: &str) -> Simulation {
    match common::gpu(test) {
        Some(g) => Simulation::gpu(scene, &g.ctx).unwrap(),
        None => Simulation::cpu(scene).unwrap(),
    }
}

/// Fewer markers than the shipped scene (CI runs on a CPU); no pictures.
fn lighter(mut sc: Scene, markers: u64) -> Scene {
    sc.render = None;
    sc.emitters[0].markers = markers;
    sc.redistribute.count = sc.redistribute.count.min(markers as u32 / 4);
    sc
}

fn fill(sc: Scene, frames: u32, test: &str) -> f32 {
    let mut s = sim(&sc, test);
    for _ in 0..frames {
        s.step().unwrap();
    }
    let st = s.stats().unwrap();
    assert_eq!(st.nan_count, 0);
    eprintln!("{test}: {st:?}");
    st.inside_fraction as f32
}

#[test]
fn a_scanned_mesh_fills() {
    let f = fill(lighter(load("bunny.toml"), 100_000), 60, "a_scanned_mesh_fills");
    assert!(f >= 0.85, "inside fraction {f}");
}

#[test]
fn an_open_mesh_with_holes_fills() {
    let sc = load("teapot.toml");
    let r = &sc.targets[0].loaded.as_ref().unwrap().mesh.report;
    assert!(r.holes > 0 && r.boundary_edges > 0, "{r}");
    let f = fill(lighter(sc, 100_000), 60, "an_open_mesh_with_holes_fills");
    assert!(f >= 0.85, "inside fraction {f}");
}

/// The scan broken as scans come: patches of faces cut out (holes), four tenths
/// of the faces wound the other way, some faces twice, some degenerate, and
/// every vertex repeated per face (no shared indices).
#[test]
fn a_broken_scan_still_fills() {
    let dir = std::env::temp_dir().join(format!("wisp-broken-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/bunny.obj");
    let (pos, tris, _) = wisp::mesh::read_obj(&src).unwrap();
    let mut out = String::from("# the bunny, broken on purpose by tests/mesh_scenes.rs\n");
    let mut k = 0;
    let mut h = wisp::rng::Stream::new(9, wisp::rng::stage::TEST);
    for (i, t) in tris.iter().enumerate() {
        // Holes: drop the faces near three of the scan's own vertices.
        let c = (pos[t[0] as usize] + pos[t[1] as usize] + pos[t[2] as usize]) / 3.0;
        let holes = [pos[100], pos[900], pos[1500]];
        if holes.iter().any(|&q| (c - q).length() < 0.7) {
            continue;
        }
        let mut t = *t;
        // Enough that without re-winding the winding number inside would fall below ½.
        if h.f32() < 0.4 {
            t.swap(1, 2);
        }
        let copies = if i % 37 == 0 { 2 } else { 1 };
        for _ in 0..copies {
            for &v in &t {
                let p = pos[v as usize];
                out.push_str(&format!("v {} {} {}\n", p.x, p.y, p.z));
            }
            out.push_str(&format!("f {} {} {}\n", k + 1, k + 2, k + 3));
            k += 3;
        }
        if i % 53 == 0 {
            out.push_str(&format!("f {} {} {}\n", k, k, k - 1));
        }
    }
    let mesh_path: PathBuf = dir.join("broken.obj");
    std::fs::write(&mesh_path, out).unwrap();
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bunny.toml"))
        .unwrap()
        .replace("meshes/bunny.obj", mesh_path.to_str().unwrap());
    let sc = Scene::parse(&text, &dir.join("broken.toml")).unwrap();
    let r = sc.targets[0].loaded.as_ref().unwrap().mesh.report.clone();
    eprintln!("broken scan: {r}");
    assert!(
        r.holes >= 2 && r.flipped > 0 && r.duplicate > 0 && r.degenerate > 0,
        "{r}"
    );
    let f = fill(lighter(sc, 100_000), 60, "a_broken_scan_still_fills");
    assert!(f >= 0.85, "inside fraction {f}");
}

/// Fraction of `points` inside the letter mesh of target `t` posed at `frame`.
fn inside(sc: &Scene, t: usize, frame: u32, points: &[glam::Vec4]) -> f32 {
    let m = sc.targets[t].loaded.as_ref().unwrap();
    let pose = sc.targets[t].pose(frame);
    let world: Vec<glam::Vec4> = m.mesh.positions.iter().map(|&p| pose.to_world(p).extend(0.0)).collect();
    let b = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let nodes = bvh::refit_all(&b, &world);
    let n = points
        .iter()
        .step_by(7)
        .filter(|p| bvh::winding(p.xyz(), &world, &b.tris, &b.topo, &nodes) > 0.5)
        .count();
    n as f32 / points.iter().step_by(7).count() as f32
}

#[test]
fn psi_turns_into_omega() {
    let sc = lighter(load("psi-omega.toml"), 100_000);
    let switch = sc.targets[1].from_frame;
    let mut s = sim(&sc, "psi_turns_into_omega");
    let energy_before;
    loop {
        s.step().unwrap();
        if s.frame() == switch {
            let st = s.stats().unwrap();
            let m = s.markers().unwrap();
            let (psi, omega) = (inside(&sc, 0, switch - 1, &m), inside(&sc, 1, switch, &m));
            eprintln!("frame {switch}: {st:?}; inside psi {psi}, inside omega {omega}");
            assert!(st.inside_fraction >= 0.85, "Psi not formed: {st:?}");
            // It reads as Psi, not Omega: the arms and stem lie outside the ring.
            assert!(psi > omega + 0.2, "inside psi {psi}, inside omega {omega}");
            energy_before = st.energy;
            break;
        }
    }
    // Across the switch the control particles stay where they are and keep
    // their assignment (no re-placement, no fresh random permutation): the
    // swaps carry on from there and bring the energy down again.
    let (c0, _, a0) = s.controls().unwrap();
    s.step().unwrap();
    let (c1, t1, a1) = s.controls().unwrap();
    let jump = c0
        .iter()
        .zip(&c1)
        .map(|(a, b)| (a.xyz() - b.xyz()).length())
        .fold(0.0f32, |m, d| if d.is_nan() { f32::INFINITY } else { m.max(d) });
    assert!(jump < 0.05, "a control particle jumped {jump} at the switch");
    // Not reset to the run's initial random permutation: the swaps of the
    // switch frame start from a0 and improve it against the new samples.
    let initial = wisp::sim::stages::correspondence::initial_assignment(sc.seed, sc.control.count);
    let back = a1.iter().zip(&initial).filter(|(x, y)| x == y).count();
    assert!(back * 10 < a1.len(), "{back} assignments back at their initial value");
    assert_ne!(a0, a1, "no swaps against the new target");
    let at_switch = s.stats().unwrap().energy;
    // Against what a random correspondence with the new samples would cost.
    let random: f64 = c1
        .iter()
        .zip(&initial)
        .map(|(c, &j)| (c.xyz() - t1[j as usize].xyz()).length_squared() as f64)
        .sum();
    eprintln!("just after the switch: energy {at_switch}, a random assignment's {random}");
    assert!(
        at_switch < 0.25 * random,
        "the switch started near random: {at_switch} vs {random}"
    );
    for _ in 0..40 {
        s.step().unwrap();
    }
    let settled = s.stats().unwrap().energy;
    eprintln!("energy: {energy_before} before the switch, {at_switch} just after, {settled} 40 frames on");
    assert!(
        at_switch > 10.0 * energy_before.max(1e-9),
        "the new target did not take over"
    );
    assert!(
        settled < 0.05 * at_switch,
        "the correspondence did not converge on Omega"
    );
    while s.frame() < sc.frames {
        s.step().unwrap();
    }
    let st = s.stats().unwrap();
    let m = s.markers().unwrap();
    let (psi, omega) = (inside(&sc, 0, sc.frames - 1, &m), inside(&sc, 1, sc.frames - 1, &m));
    eprintln!("end: {st:?}; inside psi {psi}, inside omega {omega}");
    assert!(st.inside_fraction >= 0.85, "Omega not formed: {st:?}");
    assert!(omega > psi + 0.2, "inside psi {psi}, inside omega {omega}");
}

/// Area-weighted centroid of the creature's surface at `frame`, posed on the
/// CPU from the keyframe files (independent of the embedding under test).
fn mesh_centroid(sc: &Scene, frame: u32) -> Vec3 {
    let t = &sc.targets[0];
    let m = t.loaded.as_ref().unwrap();
    let (a, b, w) = m.blend(frame);
    let slots = m.slots();
    let n = m.mesh.positions.len();
    let pose = t.pose(frame);
    let p = |v: u32| {
        let l = slots[a as usize * n + v as usize]
            .xyz()
            .lerp(slots[b as usize * n + v as usize].xyz(), w);
        pose.to_world(l)
    };
    let (mut sum, mut area) = (Vec3::ZERO, 0.0);
    for tri in &m.mesh.triangles {
        let [x, y, z] = tri.map(p);
        let ar = (y - x).cross(z - x).length() * 0.5;
        sum += (x + y + z) / 3.0 * ar;
        area += ar;
    }
    sum / area
}

/// Stated tracking distance: after 60 frames of settling the marker centroid
/// stays within this of the mesh's centroid while the creature walks 1.1
/// (measured on lavapipe: at most 0.043, at frame 80).
const TRACK: f32 = 0.08;

#[test]
fn the_creatures_smoke_follows_its_walk() {
    let sc = lighter(load("creature.toml"), 150_000);
    let mut s = sim(&sc, "the_creatures_smoke_follows_its_walk");
    let (mut first, mut last) = (None, Vec3::ZERO);
    let mut worst = 0.0f32;
    while s.frame() < sc.frames {
        s.step().unwrap();
        let f = s.frame() - 1;
        if f >= 60 && f % 20 == 0 {
            let m = s.markers().unwrap();
            let c = m.iter().map(|p| p.xyz()).sum::<Vec3>() / m.len() as f32;
            let mc = mesh_centroid(&sc, f);
            let d = (c - mc).length();
            let st = s.stats().unwrap();
            eprintln!(
                "frame {f}: markers at {c}, mesh at {mc}, {d:.3} apart; inside {:.3}",
                st.inside_fraction
            );
            assert!(st.nan_count == 0);
            worst = worst.max(d);
            first.get_or_insert(c);
            last = c;
            if f >= 100 {
                assert!(st.inside_fraction >= 0.6, "frame {f}: {st:?}");
            }
        }
    }
    assert!(worst <= TRACK, "marker centroid strayed {worst} from the mesh's");
    let moved = last.x - first.unwrap().x;
    assert!(moved > 0.6, "the smoke moved only {moved} along the walk");
}

// ---- mesh emitters and emitter velocities, end to end through `wisp run` ----

const TEAPOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/meshes/teapot.obj");

/// A small scene with one emitter (`emitter` its body) that nothing moves
/// (no attraction, no redistribution) unless `control` says otherwise.
fn emitter_scene(emitter: &str, control: &str) -> String {
    let control = if control.contains("count") {
        control.to_string()
    } else {
        format!("count = 400\n{control}")
    };
    format!(
        r#"
seed = 4
frames = 12
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
{emitter}
[control]
attraction = 0.0
{control}
[redistribute]
enabled = false
[[target]]
shape = "sphere"
radius = 0.3
"#
    )
}

/// The backends to run on: the GPU when there is one (lavapipe in CI), and the CPU path.
fn backends(test: &str) -> Vec<&'static str> {
    match common::gpu(test) {
        Some(_) => vec!["gpu", "cpu"],
        None => vec!["cpu"],
    }
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-emit-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `wisp run` of scene `text` on `backend` for `frames` frames; each frame's markers (PLY).
fn run_ply(text: &str, backend: &str, frames: u32, name: &str) -> (Scene, Vec<Vec<Vec3>>) {
    let d = temp(&format!("{name}-{backend}"));
    let file = d.join("scene.toml");
    std::fs::write(&file, text).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_wisp"))
        .args([
            "run",
            file.to_str().unwrap(),
            "--backend",
            backend,
            "--no-render",
            "--no-timing",
        ])
        .args(["--frames", &frames.to_string(), "--export", "ply", "--out"])
        .arg(d.join("out"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plys = (0..frames)
        .map(|f| {
            let b = std::fs::read(d.join(format!("out/markers/{f:05}.ply"))).unwrap();
            let v = wisp::export::read_ply_vertices(&b).unwrap();
            v.into_iter().map(Vec3::from_array).collect()
        })
        .collect();
    (Scene::load(&file).unwrap(), plys)
}

/// The emitter's mesh posed at `frame` (world vertices) with its tree.
fn posed_mesh(sc: &Scene, frame: u32) -> (Vec<glam::Vec4>, Bvh, Vec<bvh::BvhNode>) {
    let e = &sc.emitters[0];
    let m = e.loaded.as_ref().unwrap();
    let pose = e.pose(frame);
    let world: Vec<glam::Vec4> = m.mesh.positions.iter().map(|&p| pose.to_world(p).extend(0.0)).collect();
    let b = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let nodes = bvh::refit_all(&b, &world);
    (world, b, nodes)
}

fn mean(ps: &[Vec3]) -> Vec3 {
    ps.iter().copied().sum::<Vec3>() / ps.len() as f32
}

fn distance(p: Vec3, (world, b, nodes): &(Vec<glam::Vec4>, Bvh, Vec<bvh::BvhNode>)) -> f32 {
    bvh::nearest2(p, 1.0, world, &b.tris, &b.topo, nodes).sqrt()
}

/// Frame 0 of a surface emitter: every marker on the (posed) teapot; of a
/// volume emitter: inside it (winding number above ½); a keyframed emitter's
/// markers of frame 4 on the mesh at frame 4's pose, far from frame 0's.
#[test]
fn mesh_emitters_emit_on_and_inside_their_mesh_and_follow_their_pose() {
    for backend in backends("mesh_emitters_emit_on_and_inside_their_mesh_and_follow_their_pose") {
        let pose =
            "[[emitter.keyframe]]\nframe = 0\nposition = [0.1, -0.2, 0.05]\nrotation = [20.0, 30.0, 0.0]\nscale = 0.03";
        let surface = format!("shape = \"mesh\"\nmesh = \"{TEAPOT}\"\nfrom = \"surface\"\nmarkers = 6000\n{pose}");
        let (sc, f) = run_ply(&emitter_scene(&surface, ""), backend, 1, "surface");
        let mesh = posed_mesh(&sc, 0);
        assert_eq!(f[0].len(), 6000);
        let worst = f[0].iter().map(|&p| distance(p, &mesh)).fold(0.0, f32::max);
        assert!(worst < 1e-4, "{backend}: a surface marker is {worst} from the teapot");

        let volume = surface.replace("from = \"surface\"", "from = \"volume\"");
        let (sc, f) = run_ply(&emitter_scene(&volume, ""), backend, 1, "volume");
        let (world, b, nodes) = posed_mesh(&sc, 0);
        let inside = f[0]
            .iter()
            .filter(|&&p| bvh::winding(p, &world, &b.tris, &b.topo, &nodes) > 0.5)
            .count();
        assert!(
            inside * 1000 >= f[0].len() * 999,
            "{backend}: {inside} of {} inside",
            f[0].len()
        );
        // Not all near the surface: a volume fill.
        let deep = f[0]
            .iter()
            .filter(|&&p| distance(p, &(world.clone(), b.clone(), nodes.clone())) > 0.02)
            .count();
        assert!(deep * 4 > f[0].len(), "{backend}: {deep} deep markers");

        let moving = format!(
            "shape = \"mesh\"\nmesh = \"{TEAPOT}\"\nfrom = \"surface\"\nmarkers = 6000\nrate = 500\n\
             [[emitter.keyframe]]\nframe = 0\nposition = [-0.4, 0.0, 0.0]\nscale = 0.02\n\
             [[emitter.keyframe]]\nframe = 8\nposition = [0.4, 0.2, 0.0]\nrotation = [0.0, 90.0, 0.0]\nscale = 0.025"
        );
        let (sc, f) = run_ply(&emitter_scene(&moving, ""), backend, 5, "moving");
        let (at4, at0) = (posed_mesh(&sc, 4), posed_mesh(&sc, 0));
        let new = &f[4][2000..2500];
        let worst = new.iter().map(|&p| distance(p, &at4)).fold(0.0, f32::max);
        assert!(
            worst < 1e-4,
            "{backend}: frame 4's markers are up to {worst} from the mesh at frame 4"
        );
        let off = new.iter().filter(|&&p| distance(p, &at0) > 0.02).count();
        assert!(
            off * 10 > new.len() * 9,
            "{backend}: {off} of frame 4's markers off frame 0's pose"
        );
        let shift = mean(new) - mean(&f[0][..500]);
        assert!(
            (shift - Vec3::new(0.4, 0.1, 0.0)).length() < 0.05,
            "{backend}: moved {shift}"
        );
    }
}

/// No damping, and control particles enough that the Shepard field covers the smoke.
const CALM: &str = "damping = 0.0\ncount = 2000\nvelocity_radius = 0.1";

/// `velocity` moves the new smoke as it says: with nothing else acting, the
/// markers' mean moves by velocity · time; without it, not at all.
#[test]
fn emitter_velocity_moves_the_new_smoke() {
    for backend in backends("emitter_velocity_moves_the_new_smoke") {
        let e = "shape = \"box\"\ncenter = [-0.3, 0.0, 0.0]\nsize = [0.4, 0.4, 0.4]\nmarkers = 8000";
        let (sc, f) = run_ply(
            &emitter_scene(&format!("{e}\nvelocity = [0.6, 0.0, -0.3]"), CALM),
            backend,
            10,
            "velocity",
        );
        let moved = mean(&f[9]) - mean(&f[0]);
        let want = Vec3::new(0.6, 0.0, -0.3) * 9.0 * sc.dt;
        // Along the velocity, and as far as it says but for the smoke within a
        // cell of the cloud's edge, where the grid's field falls off.
        let (along, ratio) = (moved.normalize().dot(want.normalize()), moved.length() / want.length());
        assert!(
            along > 0.999 && (0.8..1.02).contains(&ratio),
            "{backend}: the smoke moved {moved}, velocity · time is {want}"
        );
        let (_, f) = run_ply(&emitter_scene(e, CALM), backend, 10, "still");
        let still = mean(&f[9]) - mean(&f[0]);
        assert!(
            still.length() < 1e-3,
            "{backend}: without velocity the smoke moved {still}"
        );
    }
}

/// Bad mesh-emitter and velocity input: exit 2, naming the key.
#[test]
fn bad_emitter_input_is_refused_naming_the_key() {
    let d = temp("bad");
    let open = d.join("quad.obj");
    std::fs::write(&open, "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3 4\n").unwrap();
    let open = open.to_str().unwrap();
    let mesh = |from: &str, extra: &str| {
        format!("shape = \"mesh\"\nmesh = \"{TEAPOT}\"\nfrom = \"{from}\"\nmarkers = 1000\n{extra}\n[[emitter.keyframe]]\nframe = 0\nscale = 0.02")
    };
    let ball = "shape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.2\nmarkers = 1000";
    let cases: Vec<(String, &str, &str)> = vec![
        (format!("{ball}\nspeed = 1.0"), "emitter[0]", "speed"),
        (mesh("edges", ""), "emitter[0].from", "edges"),
        (format!("{ball}\nfrom = \"surface\""), "emitter[0].from", "no faces"),
        (
            format!(
                "shape = \"mesh\"\nmesh = \"{open}\"\nmarkers = 1000\n[[emitter.keyframe]]\nframe = 0\nscale = 0.2"
            ),
            "emitter[0].from",
            "inside",
        ),
        (mesh("surface", "normal_speed = -1.0"), "emitter[0].normal_speed", ""),
        (mesh("surface", "normal_speed = nan"), "emitter[0].normal_speed", ""),
        (
            mesh("volume", "normal_speed = 1.0"),
            "emitter[0].normal_speed",
            "surface",
        ),
        (format!("{ball}\nvelocity = [nan, 0.0, 0.0]"), "emitter[0].velocity", ""),
        (format!("{ball}\nvelocity = [1e9, 0.0, 0.0]"), "emitter[0].velocity", ""),
        (mesh("surface", "center = [0.0, 0.0, 0.0]"), "emitter[0].center", "mesh"),
        (format!("{ball}\nmesh = \"{TEAPOT}\""), "emitter[0].mesh", "sphere"),
        (
            mesh("surface", "").replace("scale = 0.02", "scale = 0.02\nstrength = 2.0"),
            "emitter[0].keyframe[0]",
            "strength",
        ),
        (
            mesh("surface", "").replace("scale = 0.02", "scale = 0.2"),
            "emitter[0]",
            "outside the domain",
        ),
    ];
    for (i, (emitter, key, word)) in cases.iter().enumerate() {
        let file = d.join(format!("bad{i}.toml"));
        std::fs::write(&file, emitter_scene(emitter, "")).unwrap();
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_wisp"))
            .args([
                "run",
                file.to_str().unwrap(),
                "--backend",
                "cpu",
                "--frames",
                "1",
                "--no-render",
                "--out",
            ])
            .arg(d.join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {i} ({emitter}): {err}");
        assert!(
            err.contains(key) && err.contains(word) && !err.contains("panicked"),
            "case {i}: {err}"
        );
    }
}
