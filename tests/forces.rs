//! What the forces and strengths do to the smoke, read back from the
//! markers and the stats, on the parallel CPU path (the kernels are held to
//! it by tests/twin_forces.rs and tests/twin_stages.rs) and, where a GPU is
//! present, on it: released smoke takes the wind's velocity; buoyancy raises
//! it as its acceleration says; curl noise moves it at about its amplitude and
//! keeps its density even; a target whose strength falls to 0 loses its
//! shape after that frame; a ramp strength map, and a mesh's vertex colours,
//! hold one half of a shape and not the other; a run's bytes repeat; bad
//! vertex colours are refused naming the key or the file.

mod common;
use glam::{Vec3, Vec4};
use std::path::Path;
use wisp::scene::Scene;
use wisp::Simulation;

const DT: f32 = 1.0 / 30.0;

/// A small scene: smoke in a box, a sphere target of strength `strength`,
/// redistribution off (so the markers move only with the flow), and `rest`.
fn scene(emitter: &str, strength: f32, rest: &str) -> Scene {
    let text = format!(
        "seed = 4\nframes = 80\ndt = {DT}\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 32\n\
         {emitter}\n[control]\ncount = 2000\nswaps = 5000\n[redistribute]\nenabled = false\n\
         [[target]]\nshape = \"sphere\"\nradius = 0.4\nstrength = {strength}\n{rest}\n"
    );
    Scene::parse(&text, Path::new("forces.toml")).unwrap()
}

const LOW_BOX: &str =
    "[[emitter]]\nshape = \"box\"\ncenter = [-0.4, -0.5, 0.0]\nsize = [0.5, 0.4, 0.5]\nmarkers = 20000\n";

/// Run `frames` frames; the markers after the last two.
fn run(sim: &mut Simulation, frames: u32) -> (Vec<Vec4>, Vec<Vec4>) {
    for _ in 0..frames - 1 {
        sim.step().unwrap();
    }
    let before = sim.markers().unwrap();
    sim.step().unwrap();
    (before, sim.markers().unwrap())
}

/// The markers' mean velocity over the last frame.
fn mean_velocity(before: &[Vec4], after: &[Vec4]) -> Vec3 {
    let n = before.len().min(after.len());
    let s: Vec3 = (0..n).map(|i| (after[i] - before[i]).truncate()).sum();
    s / (n as f32 * DT)
}

/// The CPU path, then the GPU's when there is one.
fn backends(sc: &Scene, test: &str) -> Vec<(&'static str, Simulation)> {
    let mut v = vec![("cpu", Simulation::cpu(sc).unwrap())];
    if let Some(g) = common::gpu(test) {
        v.push(("gpu", Simulation::gpu(sc, &g.ctx).unwrap()));
    }
    v
}

#[test]
fn wind_takes_released_smoke_to_its_velocity() {
    let wind = Vec3::new(0.9, 0.0, 0.3);
    let sc = scene(
        LOW_BOX,
        0.0,
        "[[force]]\nkind = \"wind\"\nvelocity = [0.9, 0.0, 0.3]\ndrag = 3.0\n",
    );
    for (b, mut sim) in backends(&sc, "wind_takes_released_smoke_to_its_velocity") {
        let (a, z) = run(&mut sim, 30);
        // v = w·(1 − e^(−k·t)) exactly for the control particles after t
        // (30 frames on the last); the markers move with their Shepard average
        // by AB2 steps, 3/2·u_n − 1/2·u_{n−1}.
        let v = |frames: f32| wind * (1.0 - (-3.0 * frames * DT).exp());
        let want = 1.5 * v(30.0) - 0.5 * v(29.0);
        let got = mean_velocity(&a, &z);
        assert!(
            (got - want).length() < 0.03 * wind.length(),
            "{b}: mean velocity {got}, wind's {want}"
        );
    }
    // Held (strength 1), the damping resists the same wind: the shape barely moves.
    let held = scene(
        LOW_BOX,
        1.0,
        "[[force]]\nkind = \"wind\"\nvelocity = [0.9, 0.0, 0.3]\ndrag = 3.0\n",
    );
    let (a, z) = run(&mut Simulation::cpu(&held).unwrap(), 60);
    let got = mean_velocity(&a, &z);
    assert!(got.length() < 0.2 * wind.length(), "held: mean velocity {got}");
}

#[test]
fn buoyancy_raises_released_smoke_as_its_acceleration_says() {
    let sc = scene(
        LOW_BOX,
        0.0,
        "[[force]]\nkind = \"buoyancy\"\nacceleration = [0.0, 1.5, 0.0]\n",
    );
    for (b, mut sim) in backends(&sc, "buoyancy_raises_released_smoke_as_its_acceleration_says") {
        let (a, z) = run(&mut sim, 20);
        // v gains a·dt each frame before the frame's advection, so on the
        // 20th frame u = 20·a·dt and the frame before 19·a·dt; AB2 steps a
        // marker by 3/2·u_n − 1/2·u_{n−1} = 20.5·a·dt.
        let want = 1.5 * 20.5 * DT;
        let got = mean_velocity(&a, &z);
        assert!(
            (got.y - want).abs() < 0.02 * want,
            "{b}: mean vertical velocity {}, a·t = {want}",
            got.y
        );
        assert!(got.x.abs() < 0.01 && got.z.abs() < 0.01, "{b}: {got}");
    }
}

#[test]
fn curl_noise_moves_smoke_at_its_amplitude_and_keeps_it_even() {
    let fill = "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.6, 1.6, 1.6]\nmarkers = 40000\n";
    let sc = scene(
        fill,
        0.0,
        "[[force]]\nkind = \"curl_noise\"\namplitude = 0.3\nscale = 0.35\nspeed = 0.5\n",
    );
    // Marker counts in 4³ bins of the middle of the smoke (where no smoke comes in from outside).
    let bins = |m: &[Vec4]| -> f64 {
        let mut c = [0f64; 64];
        for p in m {
            let q = ((p.truncate() + Vec3::splat(0.5)) / 0.25).floor();
            if q.cmpge(Vec3::ZERO).all() && q.cmplt(Vec3::splat(4.0)).all() {
                c[(q.x + 4.0 * (q.y + 4.0 * q.z)) as usize] += 1.0;
            }
        }
        let mean = c.iter().sum::<f64>() / 64.0;
        (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 64.0).sqrt() / mean
    };
    for (b, mut sim) in backends(&sc, "curl_noise_moves_smoke_at_its_amplitude_and_keeps_it_even") {
        sim.step().unwrap();
        let start = bins(&sim.markers().unwrap());
        let (a, z) = run(&mut sim, 20);
        let n = a.len();
        let rms = ((0..n)
            .map(|i| ((z[i] - a[i]).truncate() / DT).length_squared() as f64)
            .sum::<f64>()
            / n as f64)
            .sqrt();
        assert!((rms - 0.3).abs() < 0.06, "{b}: RMS speed {rms}, amplitude 0.3");
        let end = bins(&z);
        // Poisson noise alone is about 1/√(600) = 4%; a flow that bunched the
        // smoke would raise it far above.
        assert!(end < start + 0.03, "{b}: density spread {start} → {end}");
    }
}

/// Strength keyframes: full until frame 30, 0 from frame 31 on, and a wind
/// from then: the shape holds until the release and is gone after it.
#[test]
fn a_target_released_at_frame_30_loses_its_shape_after_it() {
    let release = "[[target.keyframe]]\nframe = 30\nstrength = 1.0\n[[target.keyframe]]\nframe = 31\nstrength = 0.0\n";
    let wind = "[[force]]\nkind = \"wind\"\nvelocity = [1.2, 0.0, 0.0]\ndrag = 4.0\n[[force.keyframe]]\nframe = 30\nstrength = 0.0\n[[force.keyframe]]\nframe = 31\nstrength = 1.0\n";
    let centre = "[[emitter]]\nshape = \"sphere\"\ncenter = [-0.2, 0.0, 0.0]\nradius = 0.45\nmarkers = 20000\n";
    let sc = scene(centre, 1.0, &format!("{release}{wind}"));
    for (b, mut sim) in backends(&sc, "a_target_released_at_frame_30_loses_its_shape_after_it") {
        let mut inside = Vec::new();
        for _ in 0..55 {
            sim.step().unwrap();
            inside.push(sim.stats().unwrap().inside_fraction);
        }
        assert!(inside[30] > 0.9, "{b}: held until frame 30: {}", inside[30]);
        assert!(
            inside[54] < 0.2,
            "{b}: released at 31, blown away by 54: {}",
            inside[54]
        );
    }
    // The same wind without the release: the pull holds the shape.
    let held = scene(centre, 1.0, wind);
    let mut sim = Simulation::cpu(&held).unwrap();
    for _ in 0..55 {
        sim.step().unwrap();
    }
    let f = sim.stats().unwrap().inside_fraction;
    assert!(f > 0.85, "held against the wind: {f}");
}

/// A ramp along x, full pull at x ≤ −0.05 and none at x ≥ 0.05, and a wind:
/// the −x half of the sphere keeps its smoke, the +x half loses it.
#[test]
fn a_ramp_map_holds_one_half_and_not_the_other() {
    let centre = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.45\nmarkers = 20000\n";
    let map = "[target.strength_map]\nkind = \"ramp\"\naxis = [1.0, 0.0, 0.0]\nfrom = -0.05\nto = 0.05\nvalues = [1.0, 0.0]\n";
    let wind = "[[force]]\nkind = \"wind\"\nvelocity = [0.0, 1.0, 0.0]\ndrag = 4.0\n";
    let sc = scene(centre, 1.0, &format!("{map}{wind}"));
    for (b, mut sim) in backends(&sc, "a_ramp_map_holds_one_half_and_not_the_other") {
        for _ in 0..40 {
            sim.step().unwrap();
        }
        let m = sim.markers().unwrap();
        // Markers inside the sphere's left and right halves.
        let half = |left: bool| {
            m.iter()
                .filter(|p| p.truncate().length() < 0.4 && (p.x < -0.1) == left && (p.x > 0.1) != left)
                .count()
        };
        let (l, r) = (half(true), half(false));
        assert!(l > 6000, "{b}: the held half keeps its smoke: {l}");
        assert!(r < l / 5, "{b}: the free half is blown away: {r} left of {l}");
    }
}

/// A closed box mesh of half-size 0.4, cut at x = ±0.05, each vertex's
/// colour `v x y z r g b` with red 1 at x < 0 and 0 at x > 0 (`colors`
/// false: plain `v x y z`).
fn split_box_obj(colors: bool) -> String {
    let xs = [-0.4f32, -0.05, 0.05, 0.4];
    let mut v: Vec<[f32; 3]> = Vec::new();
    let mut f: Vec<[usize; 4]> = Vec::new();
    let mut quad = |a: [f32; 3], b: [f32; 3], c: [f32; 3], d: [f32; 3]| {
        let i = v.len() + 1;
        v.extend([a, b, c, d]);
        f.push([i, i + 1, i + 2, i + 3]);
    };
    let h = 0.4f32;
    for w in xs.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        // The four sides around x, outward.
        quad([x0, -h, -h], [x1, -h, -h], [x1, -h, h], [x0, -h, h]);
        quad([x0, h, -h], [x0, h, h], [x1, h, h], [x1, h, -h]);
        quad([x0, -h, -h], [x0, h, -h], [x1, h, -h], [x1, -h, -h]);
        quad([x0, -h, h], [x1, -h, h], [x1, h, h], [x0, h, h]);
    }
    quad([-h, -h, -h], [-h, -h, h], [-h, h, h], [-h, h, -h]);
    quad([h, -h, -h], [h, h, -h], [h, h, h], [h, -h, h]);
    let mut obj = String::new();
    for p in &v {
        let red = if p[0] < 0.0 { 1.0 } else { 0.0 };
        obj += &format!("v {} {} {}", p[0], p[1], p[2]);
        obj += &if colors {
            format!(" {red} 0.5 0.5\n")
        } else {
            "\n".into()
        };
    }
    for q in &f {
        obj += &format!("f {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    obj
}

/// A fresh folder for one test's files.
fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-forces-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The scene of [`scene`] with the split box as a mesh target (written to
/// `dir`) instead of the sphere, and `map`.
fn painted_scene(dir: &Path, obj: &str, map: &str, rest: &str) -> Result<Scene, String> {
    std::fs::write(dir.join("split.obj"), obj).unwrap();
    let text = format!(
        "seed = 4\nframes = 80\ndt = {DT}\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 32\n\
         [[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.45\nmarkers = 20000\n\
         [control]\ncount = 2000\nswaps = 5000\n[redistribute]\nenabled = false\n\
         [[target]]\nshape = \"mesh\"\nmesh = \"split.obj\"\n{map}{rest}"
    );
    let path = dir.join("painted.toml");
    std::fs::write(&path, text).unwrap();
    Scene::load(&path).map_err(|e| e.to_string())
}

/// The box's vertex reds (1 on the −x half, 0 on the +x half) and a wind:
/// the −x half keeps its smoke, the +x half loses it, as the ramp does.
#[test]
fn a_vertex_color_map_holds_the_red_half_and_not_the_other() {
    let dir = scratch("holds");
    let map = "[target.strength_map]\nkind = \"vertex_color\"\n";
    let wind = "[[force]]\nkind = \"wind\"\nvelocity = [0.0, 1.0, 0.0]\ndrag = 4.0\n";
    let sc = painted_scene(&dir, &split_box_obj(true), map, wind).unwrap();
    for (b, mut sim) in backends(&sc, "a_vertex_color_map_holds_the_red_half_and_not_the_other") {
        for _ in 0..40 {
            sim.step().unwrap();
        }
        let m = sim.markers().unwrap();
        let half = |left: bool| {
            m.iter()
                .filter(|p| p.truncate().abs().max_element() < 0.4 && (p.x < -0.1) == left && (p.x > 0.1) != left)
                .count()
        };
        let (l, r) = (half(true), half(false));
        assert!(l > 6000, "{b}: the red half keeps its smoke: {l}");
        assert!(r < l / 5, "{b}: the other half is blown away: {r} left of {l}");
    }
}

/// Vertex colour maps that cannot work are refused, naming the key (or the
/// mesh file and its line).
#[test]
fn bad_vertex_color_maps_are_refused() {
    let dir = scratch("refused");
    let map = "[target.strength_map]\nkind = \"vertex_color\"\n";
    let colored = split_box_obj(true);
    let mut mixed = split_box_obj(false);
    mixed = mixed.replacen("v -0.4 -0.4 -0.4\n", "v -0.4 -0.4 -0.4 1 0 0\n", 1);
    let cases: Vec<(String, String, &[&str])> = vec![
        (
            split_box_obj(false),
            map.into(),
            &["target[0].strength_map.kind", "split.obj has no vertex colours"],
        ),
        (
            mixed,
            map.into(),
            &["target[0].mesh", "line 1 gives a vertex colour", "gives none"],
        ),
        (
            colored.replace(" 1 0.5 0.5", " 255 0.5 0.5"),
            map.into(),
            &["target[0].mesh", "red of 255", "0 to 1"],
        ),
        (
            colored.clone(),
            format!("{map}axis = [1.0, 0.0, 0.0]\n"),
            &["target[0].strength_map.axis", "vertex_color strength map has no axis"],
        ),
        (
            colored.clone(),
            format!("{map}values = [1.0]\n"),
            &["target[0].strength_map.values", "1 numbers", "takes two"],
        ),
        (
            colored.clone(),
            format!("{map}values = [0.0, -1.0]\n"),
            &["target[0].strength_map.values", "0 to 100"],
        ),
    ];
    for (obj, map, want) in cases {
        let e = painted_scene(&dir, &obj, &map, "").expect_err(&map);
        for w in want {
            assert!(e.contains(w), "{map}: {e:?} should say {w:?}");
        }
    }
}

/// The same scene twice on a backend: the same bytes (the noise comes from
/// the seed's hash); and another seed, another flow.
#[test]
fn forces_repeat_their_bytes() {
    let rest = "[[force]]\nkind = \"curl_noise\"\namplitude = 0.3\nscale = 0.3\n[[force]]\nkind = \"wind\"\nvelocity = [0.3, 0.0, 0.0]\n[force.region]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nfalloff = 0.2\n";
    let sc = scene(LOW_BOX, 0.5, rest);
    let bits = |m: Vec<Vec4>| m.iter().map(|v| v.to_array().map(f32::to_bits)).collect::<Vec<_>>();
    let mut runs = Vec::new();
    for _ in 0..2 {
        for (b, mut sim) in backends(&sc, "forces_repeat_their_bytes") {
            for _ in 0..8 {
                sim.step().unwrap();
            }
            runs.push((b, bits(sim.markers().unwrap())));
        }
    }
    let k = runs.len() / 2;
    for i in 0..k {
        assert!(runs[i].1 == runs[i + k].1, "{}: two runs differ", runs[i].0);
    }
    let mut other = sc.clone();
    other.seed = 5;
    let mut sim = Simulation::cpu(&other).unwrap();
    for _ in 0..8 {
        sim.step().unwrap();
    }
    assert!(bits(sim.markers().unwrap()) != runs[0].1, "the seed decides the flow");
}
