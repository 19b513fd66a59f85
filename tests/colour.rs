//! Coloured smoke (`[[emitter]] color`), read back from what a run writes:
//! the PLY (by a reader written here from the PLY format, not wisp's),
//! the frames, and checkpoints.
//!
//! - Every marker keeps its emitter's colour in the PLY through many frames
//!   in which redistribution moves markers, on the CPU and the GPU alike.
//! - The frames show the colours: where the red smoke is the pixels are
//!   red-dominant, where the blue is blue-dominant.
//! - Emitters coloured as `render.color` look as without colours.
//! - A coloured run stopped and resumed from its checkpoint writes the same
//!   bytes as one never stopped (the colours are in the checkpoint).
//! - Markers in several bindings (the gathered compositing path) draw the
//!   same coloured frames.
//! - Bad colours are refused with the key named.

mod common;
use std::path::{Path, PathBuf};
use std::process::Command;
use wisp::scene::Scene;
use wisp::sim::{Simulation, Stage};

/// Red smoke on the left (x < 0), blue on the right, a third emitter with
/// no colour (render.color) in the middle, pulled into one sphere.
const SCENE: &str = r#"
seed = 5
frames = 40
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 24
[[emitter]]
shape = "sphere"
center = [-0.55, 0.0, 0.0]
radius = 0.3
markers = 9000
color = [0.9, 0.1, 0.05]
[[emitter]]
shape = "sphere"
center = [0.55, 0.0, 0.0]
radius = 0.3
markers = 9000
rate = 3000
color = [0.05, 0.2, 0.95]
[[emitter]]
shape = "box"
center = [0.0, -0.6, 0.0]
size = [0.3, 0.2, 0.3]
markers = 2000
start_frame = 2
[control]
count = 600
swaps = 3000
[redistribute]
count = 6000
[[target]]
shape = "sphere"
radius = 0.35
[render]
width = 128
height = 96
shadow_resolution = 128
shadow_kernel = 3
camera_position = [0.0, 0.0, 2.8]
camera_look_at = [0.0, 0.0, 0.0]
color = [0.8, 0.8, 0.8]
particle_size = 0.02
opacity = 0.3
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-colour-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn wisp(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_wisp")).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "wisp {args:?}: {err}");
    err
}

/// A binary little-endian PLY's vertices as (x, y, z, [r, g, b]), read from
/// the format's own rules: the header must declare exactly x, y, z as float
/// and red, green, blue as uchar, in that order.
fn read_colored_ply(path: &Path) -> Vec<([f32; 3], [u8; 3])> {
    let b = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let h = b.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&b[..h]).unwrap();
    let mut lines = header.lines();
    assert_eq!(lines.next(), Some("ply"));
    let mut count = None;
    let mut props = Vec::new();
    for l in lines {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, "1.0"] => assert_eq!(*f, "binary_little_endian"),
            ["element", "vertex", n] => count = Some(n.parse::<usize>().unwrap()),
            ["element", e, _] => panic!("unexpected element {e}"),
            ["property", ty, name] => props.push(format!("{ty} {name}")),
            _ => {}
        }
    }
    assert_eq!(
        props,
        [
            "float x",
            "float y",
            "float z",
            "uchar red",
            "uchar green",
            "uchar blue"
        ],
        "{path:?}"
    );
    let n = count.unwrap();
    let body = &b[h..];
    assert_eq!(body.len(), n * 15, "{path:?}: 15 bytes a vertex");
    body.chunks_exact(15)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
            ([f(0), f(1), f(2)], [r[12], r[13], r[14]])
        })
        .collect()
}

fn u8c(c: [f32; 3]) -> [u8; 3] {
    c.map(|x| (x * 255.0).round() as u8)
}

fn backend() -> &'static str {
    if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") {
        "gpu"
    } else {
        "auto"
    }
}

/// Through the CLI on `backend`: every exported frame's PLY holds each
/// marker with its emitter's colour (emitter by emitter, in slot order), while
/// redistribution teleports markers between frames.
fn colours_survive_redistribution(backend: &str, tag: &str) -> PathBuf {
    let d = tmp(tag);
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = d.join("out");
    wisp(&[
        "run",
        scene.to_str().unwrap(),
        "--backend",
        backend,
        "--frames",
        "24",
        "--export",
        "ply",
        "--every",
        "1",
        "--no-timing",
        "--out",
        out.to_str().unwrap(),
    ]);
    let sc = Scene::parse(SCENE, Path::new("scene.toml")).unwrap();
    let want: Vec<[u8; 3]> = (0..3).map(|e| u8c(sc.emitter_color(e))).collect();
    assert_eq!(want[2], u8c([0.8, 0.8, 0.8]), "no color: render.color");
    let mut prev: Option<Vec<([f32; 3], [u8; 3])>> = None;
    let mut jumps = 0usize;
    for f in 0..24u32 {
        let v = read_colored_ply(&out.join(format!("markers/{f:05}.ply")));
        assert_eq!(v.len() as u64, sc.emitted_through(f), "frame {f}");
        // Slot order: each emitter's emitted markers, emitter by emitter.
        let mut at = 0usize;
        for (e, &c) in want.iter().enumerate() {
            let (first, count) = sc.emission(e, f);
            let base: u64 = sc.emitters[..e].iter().map(|x| x.markers).sum();
            let n = (first + count - base) as usize;
            let bad = v[at..at + n].iter().filter(|m| m.1 != c).count();
            assert_eq!(bad, 0, "frame {f}: emitter {e}: {bad} of {n} markers lost their colour");
            at += n;
        }
        // Redistribution moves markers by far more than a step's advection.
        if let Some(p) = &prev {
            jumps += p
                .iter()
                .zip(&v)
                .filter(|(a, b)| {
                    let d: f32 = (0..3).map(|k| (a.0[k] - b.0[k]).powi(2)).sum();
                    d.sqrt() > 0.3
                })
                .count();
        }
        prev = Some(v);
    }
    assert!(jumps > 1000, "redistribution moved markers far: {jumps} jumps");
    // At the end the red and blue smoke have mixed into the one target:
    // markers of both colours within it.
    let last = prev.unwrap();
    let inside = |c: [u8; 3]| {
        last.iter()
            .filter(|m| m.1 == c && (m.0[0].powi(2) + m.0[1].powi(2) + m.0[2].powi(2)).sqrt() < 0.4)
            .count()
    };
    assert!(
        inside(want[0]) > 2000 && inside(want[1]) > 2000,
        "both colours in the target"
    );
    d
}

#[test]
fn cpu_markers_keep_their_colours_through_redistribution() {
    let d = colours_survive_redistribution("cpu", "cpu");
    let _ = std::fs::remove_dir_all(d);
}

#[test]
fn gpu_markers_keep_their_colours_and_match_the_cpu() {
    if common::gpu("gpu_markers_keep_their_colours_and_match_the_cpu").is_none() {
        return;
    }
    let d = colours_survive_redistribution(backend(), "gpu");
    // The same colour stage on both backends: the same colour bytes.
    let sc = Scene::parse(SCENE, Path::new("scene.toml")).unwrap();
    let mut c = Simulation::cpu(&sc).unwrap();
    for _ in 0..24 {
        c.step().unwrap();
    }
    let g = read_colored_ply(&d.join("out/markers/00023.ply"));
    let mut cpu = Vec::new();
    c.colored_markers_chunks(|_, col| {
        cpu.extend(col.iter().map(|x| wisp::sim::stages::color::bytes(*x)));
        Ok(())
    })
    .unwrap();
    assert!(g.iter().map(|m| m.1).eq(cpu), "GPU and CPU colours");
    let _ = std::fs::remove_dir_all(d);
}

/// Pixels whose colour stands out from the background, in the image's left
/// and right thirds: (red-dominant, blue-dominant) counts.
fn dominance(img: &wisp::image::Image, third: usize) -> (usize, usize) {
    let w = img.width as usize;
    let (mut red, mut blue) = (0, 0);
    for (i, p) in img.rgba.chunks(4).enumerate() {
        let x = i % w;
        if x / (w / 3) != third || (p[0] as u32 + p[2] as u32) < 60 {
            continue;
        }
        if p[0] as i32 > p[2] as i32 + 20 {
            red += 1;
        }
        if p[2] as i32 > p[0] as i32 + 20 {
            blue += 1;
        }
    }
    (red, blue)
}

fn frames_show_the_colours(sim: &mut Simulation) {
    // Frame 0: the red ball on the left, the blue one (at a rate) on the right.
    sim.step().unwrap();
    let img = sim.image().unwrap().unwrap();
    let (lr, lb) = dominance(&img, 0);
    let (rr, rb) = dominance(&img, 2);
    assert!(
        lr > 200 && lr > 20 * lb.max(1),
        "left third: {lr} red, {lb} blue pixels"
    );
    assert!(
        rb > 100 && rb > 20 * rr.max(1),
        "right third: {rr} red, {rb} blue pixels"
    );
}

#[test]
fn cpu_frames_show_the_colours() {
    let sc = Scene::parse(SCENE, Path::new("scene.toml")).unwrap();
    frames_show_the_colours(&mut Simulation::cpu(&sc).unwrap());
}

#[test]
fn gpu_frames_show_the_colours_as_the_cpu_draws_them() {
    let Some(g) = common::gpu("gpu_frames_show_the_colours_as_the_cpu_draws_them") else {
        return;
    };
    let sc = Scene::parse(SCENE, Path::new("scene.toml")).unwrap();
    let mut gs = Simulation::gpu(&sc, &g.ctx).unwrap();
    frames_show_the_colours(&mut gs);
    let mut cs = Simulation::twin(&sc).unwrap();
    cs.step().unwrap();
    for f in 1..6 {
        let (gi, ci) = (gs.image().unwrap().unwrap(), cs.image().unwrap().unwrap());
        let d = gi.mean_abs_diff(&ci);
        assert!(d < 1.0, "frame {}: GPU and twin frames differ by {d}/255", f - 1);
        gs.step().unwrap();
        cs.step().unwrap();
    }
}

/// Coloured markers in several bindings (1 MiB storage bindings): the
/// compositor gathers windows of sprites and their colours, and draws the
/// frame the single-binding path draws, byte for byte.
#[test]
fn gathered_compositing_draws_the_same_coloured_frames() {
    let Some(g) = common::gpu("gathered_compositing_draws_the_same_coloured_frames") else {
        return;
    };
    let low = wisp::GpuContext::headless_with_limits(|mut l| {
        l.max_storage_buffer_binding_size = 1 << 20;
        l.max_buffer_size = 4 << 20;
        l
    })
    .unwrap();
    // 101 000 markers: positions in two 1 MiB pieces, the 4-byte buffers
    // in one (a window of a quarter of them, 25 250, is not aligned: the
    // compositor rounds its windows down to 64 slots).
    let text = SCENE
        .replace("markers = 9000\ncolor", "markers = 90000\ncolor")
        .replace("rate = 3000", "rate = 30000");
    let sc = Scene::parse(&text, Path::new("scene.toml")).unwrap();
    let mut a = Simulation::gpu(&sc, &low).unwrap();
    let mut b = Simulation::gpu(&sc, &g.ctx).unwrap();
    let pieces = a.view().unwrap().markers.positions.n_pieces();
    assert!(
        pieces >= 2,
        "positions in {pieces} pieces ({} markers)",
        sc.total_markers()
    );
    for f in 0..2 {
        a.step().unwrap();
        b.step().unwrap();
        let (ia, ib) = (a.image().unwrap().unwrap(), b.image().unwrap().unwrap());
        assert!(ia == ib, "frame {f}: gathered and direct coloured frames differ");
        let (lr, _) = dominance(&ia, 0);
        assert!(lr > 200, "frame {f}: red smoke drawn ({lr} pixels)");
    }
}

/// Every emitter coloured as render.color: the frames are those of the
/// scene without colours, up to the 8-bit rounding of the colour (a
/// channel's stored value is within 1/510 of the asked one).
#[test]
fn emitters_coloured_as_render_color_look_as_without() {
    let plain = SCENE
        .replace("color = [0.9, 0.1, 0.05]\n", "")
        .replace("color = [0.05, 0.2, 0.95]\n", "");
    let same = plain
        .replace("markers = 9000\n", "markers = 9000\ncolor = [0.8, 0.8, 0.8]\n")
        .replace(
            "size = [0.3, 0.2, 0.3]\n",
            "size = [0.3, 0.2, 0.3]\ncolor = [0.8, 0.8, 0.8]\n",
        );
    let a = Scene::parse(&plain, Path::new("plain.toml")).unwrap();
    let b = Scene::parse(&same, Path::new("same.toml")).unwrap();
    assert!(!a.colored() && b.colored());
    let (mut sa, mut sb) = (Simulation::cpu(&a).unwrap(), Simulation::cpu(&b).unwrap());
    for f in 0..3 {
        sa.step().unwrap();
        sb.step().unwrap();
        let (ia, ib) = (sa.image().unwrap().unwrap(), sb.image().unwrap().unwrap());
        let worst = ia.rgba.iter().zip(&ib.rgba).map(|(x, y)| x.abs_diff(*y)).max().unwrap();
        assert!(worst <= 2, "frame {f}: a channel differs by {worst}");
        assert!(ia.mean_abs_diff(&ib) < 0.2, "frame {f}");
        assert_eq!(
            sa.stats().unwrap(),
            sb.stats().unwrap(),
            "frame {f}: the same simulation"
        );
    }
}

/// A coloured run resumed from a checkpoint writes what a run never stopped
/// writes: without the colours in the checkpoint, the markers emitted before
/// it would come back uncoloured.
#[test]
fn a_coloured_run_resumes_to_the_same_bytes() {
    let d = tmp("resume");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let (whole, cut) = (d.join("whole"), d.join("cut"));
    for out in [&whole, &cut] {
        wisp(&[
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "cpu",
            "--frames",
            "8",
            "--export",
            "ply",
            "--every",
            "1",
            "--no-timing",
            "--checkpoint-every",
            "4",
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    // Drop the run's end and resume it from its checkpoint at frame 4.
    let stats = std::fs::read_to_string(cut.join("stats.jsonl")).unwrap();
    let head: Vec<&str> = stats.lines().take(4).collect();
    std::fs::write(cut.join("stats.jsonl"), head.join("\n") + "\n").unwrap();
    for f in 4..8 {
        for sub in ["markers", "controls", "frames"] {
            let ext = if sub == "frames" { "png" } else { "ply" };
            let _ = std::fs::remove_file(cut.join(format!("{sub}/{f:05}.{ext}")));
        }
    }
    let said = wisp(&[
        "run",
        "--resume",
        cut.to_str().unwrap(),
        "--backend",
        "cpu",
        "--no-timing",
    ]);
    assert!(said.contains("frame 4"), "{said}");
    for f in 4..8 {
        for (sub, ext) in [("markers", "ply"), ("frames", "png")] {
            let p = format!("{sub}/{f:05}.{ext}");
            let (x, y) = (
                std::fs::read(whole.join(&p)).unwrap(),
                std::fs::read(cut.join(&p)).unwrap(),
            );
            assert!(x == y, "{p} differs after the resume");
        }
    }
    assert_eq!(
        std::fs::read(whole.join("stats.jsonl")).unwrap(),
        std::fs::read(cut.join("stats.jsonl")).unwrap()
    );
    let v = read_colored_ply(&cut.join("markers/00007.ply"));
    assert!(v.iter().take(9000).all(|m| m.1 == u8c([0.9, 0.1, 0.05])));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn only_coloured_scenes_plan_the_color_stage() {
    let sc = Scene::parse(SCENE, Path::new("scene.toml")).unwrap();
    let plain = SCENE
        .replace("color = [0.9, 0.1, 0.05]\n", "")
        .replace("color = [0.05, 0.2, 0.95]\n", "");
    let p = Scene::parse(&plain, Path::new("plain.toml")).unwrap();
    let has = |s: &Scene| wisp::sim::schedule(s).iter().any(|i| i.stage == Stage::Color);
    assert!(has(&sc) && !has(&p));
    // Frames that emit colour their markers; the others do not run the stage.
    let plan = |f| wisp::sim::FramePlan::new(&sc, f);
    assert!(plan(0).runs(Stage::Color) && plan(1).runs(Stage::Color));
    assert!(!plan(5).runs(Stage::Color), "the blue emitter is done by frame 3");
    // Only coloured scenes hold the colour section in a checkpoint.
    let names = |s: &Scene| {
        Simulation::twin(s)
            .unwrap()
            .state_sections()
            .into_iter()
            .map(|x| x.name)
            .collect::<Vec<_>>()
    };
    assert!(names(&sc).contains(&"markers.color".to_string()));
    assert!(!names(&p).contains(&"markers.color".to_string()));
}

#[test]
fn bad_colours_are_refused_naming_the_key() {
    let with = |emitter: &str, export: &str, plain: bool| {
        let base = if plain {
            SCENE
                .replace("color = [0.9, 0.1, 0.05]\n", "")
                .replace("color = [0.05, 0.2, 0.95]\n", "")
        } else {
            SCENE.to_string()
        };
        let text = base.replace("markers = 2000\n", &format!("markers = 2000\n{emitter}\n")) + export;
        Scene::parse(&text, Path::new("bad.toml"))
            .map(|_| ())
            .map_err(|e| e.to_string())
    };
    for (line, key, allowed) in [
        ("color = [1.5, 0.0, 0.0]", "emitter[2].color", "0 to 1"),
        ("color = [0.5, -0.1, 0.0]", "emitter[2].color", "0 to 1"),
        ("color = [0.5, nan, 0.0]", "emitter[2].color", "0 to 1"),
        ("color = [0.5, 0.5]", "color", "3 numbers"),
        ("color = [0.5, 0.5, 0.5, 1.0]", "color", "3 numbers"),
        ("color = \"red\"", "color", "3 numbers"),
        ("colour = [0.5, 0.5, 0.5]", "colour", "color"),
    ] {
        let e = with(line, "", false).expect_err(line);
        assert!(e.starts_with("bad.toml"), "{line}: {e}");
        assert!(e.contains(key) && e.contains(allowed), "{line}: {e}");
        assert!(!e.contains("panick"), "{line}: {e}");
    }
    let e = with("", "[export]\nvdb_color = true\n", true).unwrap_err();
    assert!(
        e.contains("export.vdb_color") && e.contains("no [[emitter]] has a color"),
        "{e}"
    );
    assert!(with("", "[export]\nvdb_color = true\n", false).is_ok());
    assert!(with("color = [0.0, 1.0, 0.25]", "", false).is_ok());
}
