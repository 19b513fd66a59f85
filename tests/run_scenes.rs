//! `wisp run`, `wisp plan` and the scenes as a user runs them.

mod common;
use std::path::{Path, PathBuf};
use std::process::Command;

fn wisp() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wisp"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn stats(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("stats.jsonl")).expect("stats.jsonl");
    text.lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect()
}

fn run_ok(args: &[&str]) -> String {
    let out = wisp().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "wisp {args:?} failed: {err}");
    err
}

#[test]
fn sphere_forms_on_both_backends_and_their_energies_agree() {
    let Some(_) = common::gpu("sphere_forms_on_both_backends_and_their_energies_agree") else {
        return;
    };
    let (g, c) = (tmp("sphere-gpu"), tmp("sphere-cpu"));
    let said = run_ok(&[
        "run",
        "scenes/sphere.toml",
        "--backend",
        "gpu",
        "--no-render",
        "--out",
        g.to_str().unwrap(),
    ]);
    assert!(said.contains("GPU adapter"), "{said}");
    let said = run_ok(&[
        "run",
        "scenes/sphere.toml",
        "--backend",
        "twin",
        "--no-render",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(said.contains("CPU twin"), "{said}");
    let (sg, sc) = (stats(&g), stats(&c));
    assert_eq!(sg.len(), 90);
    assert_eq!(sg.len(), sc.len());
    for key in [
        "frame",
        "markers",
        "controls",
        "energy",
        "inside_fraction",
        "mean_abs_sdf",
        "nan_count",
        "redistribute_misses",
        "stage_ms",
    ] {
        assert!(sg[0].get(key).is_some(), "stats.jsonl lacks {key}");
    }
    for (a, b) in sg.iter().zip(&sc) {
        let (ea, eb) = (a["energy"].as_f64().unwrap(), b["energy"].as_f64().unwrap());
        assert!(
            (ea - eb).abs() <= 0.01 * eb.abs().max(1e-9),
            "frame {}: energy GPU {ea} CPU {eb}",
            a["frame"]
        );
        assert_eq!(a["controls"], b["controls"]);
    }
    for s in [&sg, &sc] {
        let last = s.last().unwrap();
        assert!(last["inside_fraction"].as_f64().unwrap() >= 0.9, "{last}");
        assert_eq!(last["nan_count"].as_u64(), Some(0));
        assert!(!last["stage_ms"].as_object().unwrap().is_empty());
    }
    // The smoke started outside the sphere: it moved there.
    assert!(sg[0]["inside_fraction"].as_f64().unwrap() < 0.5);
    let _ = std::fs::remove_dir_all(&g);
    let _ = std::fs::remove_dir_all(&c);
}

#[test]
fn two_gpu_runs_with_one_seed_write_identical_ply() {
    let Some(_) = common::gpu("two_gpu_runs_with_one_seed_write_identical_ply") else {
        return;
    };
    let dirs = [tmp("ply-a"), tmp("ply-b")];
    for d in &dirs {
        run_ok(&[
            "run",
            "scenes/torus.toml",
            "--backend",
            "gpu",
            "--no-render",
            "--frames",
            "12",
            "--seed",
            "9",
            "--export",
            "ply",
            "--every",
            "5",
            "--out",
            d.to_str().unwrap(),
        ]);
    }
    for sub in ["markers", "controls"] {
        let mut names: Vec<_> = std::fs::read_dir(dirs[0].join(sub))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        let want: Vec<String> = ["00000.ply", "00005.ply", "00010.ply", "00011.ply"]
            .map(String::from)
            .to_vec();
        assert_eq!(
            names
                .iter()
                .map(|n| n.to_string_lossy().to_string())
                .collect::<Vec<_>>(),
            want,
            "{sub}"
        );
        for n in &names {
            let a = std::fs::read(dirs[0].join(sub).join(n)).unwrap();
            let b = std::fs::read(dirs[1].join(sub).join(n)).unwrap();
            assert!(a == b, "{sub}/{n:?} differs between runs");
        }
    }
    let pts = wisp::export::read_ply_vertices(&std::fs::read(dirs[0].join("markers/00011.ply")).unwrap()).unwrap();
    assert_eq!(pts.len(), 200_000);
    for d in &dirs {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn morph_changes_target_and_follows_it() {
    // The CPU backend (the twin's results bit for bit): the scene logic
    // (target sequence, re-sampling, carrying the correspondence on) is
    // backend-independent and the CPU runs anywhere.
    let d = tmp("morph");
    run_ok(&[
        "run",
        "scenes/morph.toml",
        "--backend",
        "cpu",
        "--no-render",
        "--out",
        d.to_str().unwrap(),
    ]);
    let s = stats(&d);
    let inside = |f: usize| s[f]["inside_fraction"].as_f64().unwrap();
    let energy = |f: usize| s[f]["energy"].as_f64().unwrap();
    assert!(inside(59) > 0.9, "sphere formed");
    assert!(
        energy(60) > 100.0 * energy(59),
        "targets re-sampled for the torus at frame 60"
    );
    assert!(inside(60) < 0.6, "the torus is a new shape");
    assert!(inside(119) > 0.9, "torus formed");
    assert!(inside(179) > 0.9, "box formed");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn plan_lists_stages_buffers_and_memory() {
    let out = wisp().args(["plan", "scenes/sphere.toml"]).output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    for stage in [
        "emit",
        "marker density",
        "place",
        "target sampling",
        "target pose",
        "correspondence",
        "attraction",
        "control velocity",
        "advect",
        "redistribute",
    ] {
        assert!(s.contains(&format!("  {stage} ")), "plan lacks stage {stage}: {s}");
    }
    assert!(
        !s.to_lowercase().contains("vortex"),
        "a scene without turbulence lists no vortex stage: {s}"
    );
    if common::gpu("plan_lists_stages_buffers_and_memory").is_some() {
        // Every buffer that grows with the marker count, rendering's included
        // (it was 32: only the two simulation buffers were counted).
        assert!(
            s.contains("markers.pos") && s.contains("bytes per marker: 52.31"),
            "{s}"
        );
        assert!(s.contains("total device memory") && s.contains("fits"), "{s}");
        assert!(
            s.contains("largest marker count for this scene on this adapter: "),
            "{s}"
        );
    }
}

fn write_scene(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const GOOD: &str = r#"frames = 3
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.3
markers = 5000
[control]
count = 500
[[target]]
shape = "sphere"
radius = 0.4
"#;

#[test]
fn broken_scenes_exit_2_naming_the_mistake() {
    let d = tmp("broken");
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "malformed.toml",
            "frames = 3\n[domain\nmin = [0,0,0]\n",
            &["malformed.toml:2:"],
        ),
        (
            "unknown.toml",
            &GOOD.replace("frames = 3", "frames = 3\nframe_rate = 30"),
            &["frame_rate", "unknown field"],
        ),
        ("typo.toml", &GOOD.replace("radius = 0.4", "raduis = 0.4"), &["raduis"]),
        (
            "zero.toml",
            &GOOD.replace("markers = 5000", "markers = 0"),
            &["emitter[0].markers", "1 to"],
        ),
        ("negative.toml", &GOOD.replace("count = 500", "count = -5"), &["count"]),
        (
            "dt.toml",
            &GOOD.replace("frames = 3", "frames = 3\ndt = 0"),
            &["dt", "greater than 0"],
        ),
        (
            "inverted.toml",
            &GOOD.replace("max = [1.0, 1.0, 1.0]", "max = [1.0, -2.0, 1.0]"),
            &["domain", "inverted"],
        ),
        (
            "empty.toml",
            &GOOD.replace("max = [1.0, 1.0, 1.0]", "max = [-1.0, -1.0, -1.0]"),
            &["domain", "empty"],
        ),
        (
            "outside.toml",
            &format!("{GOOD}[[target.keyframe]]\nframe = 0\nposition = [3.0, 0.0, 0.0]\n"),
            &["target[0].keyframe[0].position", "outside the domain"],
        ),
        (
            "shape.toml",
            &GOOD.replace("shape = \"sphere\"\nradius = 0.4", "shape = \"cone\"\nradius = 0.4"),
            &["shape", "cone"],
        ),
    ];
    for (name, text, needles) in cases {
        let p = write_scene(&d, name, text);
        let out_dir = d.join(format!("out-{name}"));
        let out = wisp()
            .args([
                "run",
                p.to_str().unwrap(),
                "--backend",
                "cpu",
                "--out",
                out_dir.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{name}: message lacks {n:?}: {err}");
        }
        assert!(err.contains(name), "{name}: message names the file: {err}");
        assert!(!out_dir.exists(), "{name}: nothing written for a bad scene");
    }
    let out = wisp().args(["run", "no/such/scene.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/scene.toml"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn unwritable_output_is_exit_2_and_leaves_nothing_half_written() {
    let d = tmp("unwritable");
    let p = write_scene(&d, "good.toml", GOOD);
    // A file where the output directory should be.
    let blocker = d.join("blocker");
    std::fs::write(&blocker, b"x").unwrap();
    let out = wisp()
        .args([
            "run",
            p.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            blocker.join("out").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("blocker"));
    // A good run leaves exactly stats.jsonl (no temporary files).
    let good = d.join("ok");
    run_ok(&[
        "run",
        p.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        good.to_str().unwrap(),
    ]);
    let names: Vec<String> = std::fs::read_dir(&good)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(names, vec!["stats.jsonl".to_string()]);
    assert_eq!(stats(&good).len(), 3);
    let _ = std::fs::remove_dir_all(&d);
}

fn mean_over(s: &[serde_json::Value], key: &str, from: usize) -> f64 {
    let v: Vec<f64> = s[from..].iter().map(|x| x[key].as_f64().unwrap()).collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn turbulent_sphere_holds_its_shape_and_keeps_rolling_on_both_backends() {
    let gpu = common::gpu("turbulent_sphere_holds_its_shape_and_keeps_rolling_on_both_backends").is_some();
    let backends: &[&str] = if gpu { &["gpu", "cpu"] } else { &["cpu"] };
    for b in backends {
        let (t, c) = (tmp(&format!("turb-{b}")), tmp(&format!("calm-{b}")));
        run_ok(&[
            "run",
            "scenes/sphere-turbulent.toml",
            "--backend",
            b,
            "--no-render",
            "--out",
            t.to_str().unwrap(),
        ]);
        run_ok(&[
            "run",
            "scenes/sphere.toml",
            "--backend",
            b,
            "--no-render",
            "--frames",
            "150",
            "--out",
            c.to_str().unwrap(),
        ]);
        let (st, sc) = (stats(&t), stats(&c));
        assert_eq!(st.len(), 150);
        for key in [
            "vortices",
            "mean_vorticity",
            "vortex_energy",
            "splat_overflows",
            "mean_marker_speed",
        ] {
            assert!(st[0].get(key).is_some(), "stats.jsonl lacks {key}");
        }
        assert!(sc[0].get("vortices").is_none(), "no vortex stats without turbulence");
        // After convergence (frames 100..150): the shape holds...
        for s in &st[100..] {
            assert!(s["inside_fraction"].as_f64().unwrap() >= 0.8, "{b}: {s}");
            assert_eq!(s["nan_count"].as_u64(), Some(0));
            assert_eq!(s["splat_overflows"].as_u64(), Some(0));
        }
        // ...and the smoke keeps moving, where without turbulence it settles.
        let (vt, vc) = (
            mean_over(&st, "mean_marker_speed", 100),
            mean_over(&sc, "mean_marker_speed", 100),
        );
        assert!(
            vt >= 5.0 * vc,
            "{b}: mean marker speed {vt} with turbulence vs {vc} without"
        );
        assert!(st[149]["vortices"].as_u64().unwrap() > 100);
        let _ = std::fs::remove_dir_all(&t);
        let _ = std::fs::remove_dir_all(&c);
    }
}

#[test]
fn plan_of_a_turbulent_scene_lists_the_vortex_layer() {
    let out = wisp().args(["plan", "scenes/sphere-turbulent.toml"]).output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("  vortices ") && s.contains("vortex_splat") && s.contains("  vortex removal "),
        "{s}"
    );
    if common::gpu("plan_of_a_turbulent_scene_lists_the_vortex_layer").is_some() {
        assert!(
            s.contains("vortex.pos") && s.contains("grid.vortex_velocity") && s.contains("grid.combined"),
            "{s}"
        );
    }
    let out = wisp().args(["plan", "scenes/sphere.toml"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("  advect "), "{s}");
    assert!(
        !s.contains("vortex") && !s.contains("grid.combined"),
        "no vortex stage or buffer without turbulence: {s}"
    );
}

fn decode_png(p: &Path) -> wisp::image::Image {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0u8; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    wisp::image::Image {
        width: info.width,
        height: info.height,
        rgba: buf,
    }
}

#[test]
fn rendered_frames_contact_sheet_and_preview() {
    let gpu = common::gpu("rendered_frames_contact_sheet_and_preview").is_some();
    let backends: &[&str] = if gpu { &["gpu", "cpu"] } else { &["cpu"] };
    let mut last = Vec::new();
    for b in backends {
        let d = tmp(&format!("render-{b}"));
        let gif = d.join("preview.gif");
        run_ok(&[
            "run",
            "scenes/sphere.toml",
            "--backend",
            b,
            "--frames",
            "12",
            "--contact-sheet",
            "--preview",
            gif.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ]);
        for f in 0..12 {
            let img = decode_png(&d.join(format!("frames/{f:05}.png")));
            assert_eq!((img.width, img.height), (640, 480));
        }
        let sheet = decode_png(&d.join("contact-sheet.png"));
        assert!(
            sheet.width > 640 && sheet.height > 240,
            "{}x{}",
            sheet.width,
            sheet.height
        );
        let g = std::fs::read(&gif).unwrap();
        assert!(g.starts_with(b"GIF89a") && g.len() > 10_000);
        let names: Vec<String> = std::fs::read_dir(d.join("frames"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        assert!(
            names.iter().all(|n| n.ends_with(".png") && !n.starts_with('.')),
            "no temporary files: {names:?}"
        );
        last.push(decode_png(&d.join("frames/00011.png")));
        let _ = std::fs::remove_dir_all(&d);
    }
    let img = &last[0];
    // The smoke is visible: many pixels well above the background.
    let bright = img.rgba.chunks(4).filter(|p| p[0] > 80).count();
    assert!(bright > 5_000, "{bright} bright pixels");
    if last.len() == 2 {
        let diff = last[0].mean_abs_diff(&last[1]);
        assert!(
            diff < 1.0,
            "GPU and CPU frames differ by {diff}/255 mean absolute per channel"
        );
    }
}

#[test]
fn render_flags_need_a_render_table() {
    let d = tmp("norender");
    let p = write_scene(&d, "good.toml", GOOD);
    let out = wisp()
        .args([
            "run",
            p.to_str().unwrap(),
            "--backend",
            "cpu",
            "--contact-sheet",
            "--out",
            d.join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("[render]"));
    let _ = std::fs::remove_dir_all(&d);
}
