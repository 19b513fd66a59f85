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
