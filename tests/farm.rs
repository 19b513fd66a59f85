//! `wisp farm` and `wisp accuracy --farm` as the scheduler's own tool runs
//! them: the Open Job Description CLI (`openjd check`, then `openjd run`
//! step by step, the render chunks one task at a time in reverse order)
//! against straight `wisp run --set ...` runs of the same wedges, byte for
//! byte; and bad input refused before anything is written.
//!
//! The OpenJD CLI is found as `$WISP_OPENJD`, else `openjd` on PATH
//! (`.ci/run` installs openjd-cli from PyPI in a virtual environment). A
//! machine without it skips the job runs and says so, except under CI=true,
//! where that fails.

use std::path::{Path, PathBuf};
use std::process::Command;

const SCENE: &str = r#"
seed = 17
frames = 10
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 24
[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.0, 0.5, 1.0]
markers = 16000
rate = 800
[control]
count = 700
swaps = 3000
[redistribute]
count = 3000
[turbulence]
capacity = 300
radius = 0.15
spawn_darts = 60
[render]
width = 96
height = 72
shadow_resolution = 128
shadow_kernel = 3
[[target]]
shape = "sphere"
radius = 0.4
"#;

fn wisp() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wisp"));
    c.env("XDG_RUNTIME_DIR", scratch("xdg"));
    c
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-farm-{tag}-{}", std::process::id()));
    if tag != "xdg" {
        let _ = std::fs::remove_dir_all(&d);
    }
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{c:?} failed:\n{text}");
    text
}

/// The OpenJD CLI, or None after saying SKIPPED (a failure under CI=true).
fn openjd(test: &str) -> Option<PathBuf> {
    let cands: Vec<PathBuf> = std::env::var_os("WISP_OPENJD")
        .map(PathBuf::from)
        .into_iter()
        .chain([PathBuf::from("openjd")])
        .collect();
    for c in cands {
        if Command::new(&c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
        {
            return Some(c);
        }
    }
    let why = "the Open Job Description CLI was not found (WISP_OPENJD, or openjd on PATH); pip install openjd-cli";
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("{test}: {why} (CI=true: it is required)");
    }
    eprintln!("{test}: SKIPPED ({why})");
    None
}

/// `openjd run JOB --step STEP [extra]`, with the job's own params.json.
fn openjd_run(ojd: &Path, job: &Path, step: &str, extra: &[&str]) -> String {
    let params = format!("file://{}", job.join("params.json").display());
    let mut c = Command::new(ojd);
    c.arg("run")
        .arg(job.join("job.yaml"))
        .args(["-p", &params, "--step", step])
        .args(extra)
        .env("XDG_RUNTIME_DIR", scratch("xdg"));
    let text = ok(&mut c);
    assert!(text.contains("Session ended successfully"), "{step}: {text}");
    text
}

/// Every file under `dir`, relative path → bytes (sorted).
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().to_string();
                v.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    v.sort();
    v
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A job's wedge folders hold exactly the files of straight runs of each
/// wedge's overrides: frames, PLY, VDB, stats.jsonl, contact sheet, GIF.
fn same_as_straight(scene: &Path, job: &Path, straight_args: &[&str], root: &Path) {
    let m = json(&job.join("wedges.json"));
    for w in m["wedges"].as_array().unwrap() {
        let out = root.join(format!("straight-{}", w["index"]));
        let mut c = wisp();
        c.arg("run").arg(scene);
        for s in w["set"].as_array().unwrap() {
            c.args(["--set", s.as_str().unwrap()]);
        }
        c.args(straight_args)
            .arg("--out")
            .arg(&out)
            .arg("--contact-sheet")
            .arg("--preview")
            .arg(out.join("preview.gif"));
        ok(&mut c);
        let wdir = job.join(w["out"].as_str().unwrap());
        let mine: Vec<_> = files(&wdir)
            .into_iter()
            .filter(|(p, _)| !p.starts_with("chunks/") && !p.starts_with("simulate/"))
            .collect();
        let theirs = files(&out);
        let names = |v: &[(String, Vec<u8>)]| v.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(&mine), names(&theirs), "wedge {}: the files", w["index"]);
        for ((p, a), (_, b)) in mine.iter().zip(&theirs) {
            assert!(
                a == b,
                "wedge {} ({:?}): {p} differs from the straight run's",
                w["index"],
                w["set"]
            );
        }
    }
}

#[test]
fn a_wedge_job_run_by_openjd_writes_the_straight_runs_bytes() {
    let Some(ojd) = openjd("a_wedge_job_run_by_openjd_writes_the_straight_runs_bytes") else {
        return;
    };
    let root = scratch("wedges");
    let scene = root.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let job = root.join("job");
    // Overrides of every type: a float, a string, an array, an integer;
    // 10 frames in chunks of 4 (4, 4, 2).
    ok(wisp().arg("farm").arg(&scene).arg("--out").arg(&job).args([
        "--chunk",
        "4",
        "--wedge",
        "control.attraction=10,20.5",
        "--wedge",
        r#"integrator="euler","rk2""#,
        "--set",
        "emitter[0].center=[0.0, -0.4, 0.0]",
        "--set",
        "redistribute.count=2000",
        "--backend",
        "cpu",
        "--export",
        "ply",
        "--no-timing",
    ]));
    let check = ok(Command::new(&ojd).arg("check").arg(job.join("job.yaml")));
    assert!(check.contains("passes validation"), "{check}");
    let m = json(&job.join("wedges.json"));
    assert_eq!(m["wedges"].as_array().unwrap().len(), 4);
    assert_eq!(m["wedges"][3]["set"][3], r#"integrator="rk2""#);
    let chunks: Vec<(u64, String)> = m["chunks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["index"].as_u64().unwrap(), format!("{}..{}", c["first"], c["end"])))
        .collect();
    assert_eq!(
        chunks,
        vec![(0, "0..4".into()), (1, "4..8".into()), (2, "8..10".into())]
    );

    openjd_run(&ojd, &job, "simulate", &[]);
    // The scene moves (as another node mounts it elsewhere): the render
    // tasks take it from the job's Scene parameter.
    let moved = root.join("elsewhere/scene.toml");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&scene, &moved).unwrap();
    let scene = moved;
    let scene_param = format!("Scene={}", scene.display());
    // The render tasks one at a time, last chunk first.
    for w in m["wedges"].as_array().unwrap().iter().rev() {
        let value = |k: usize| {
            let o = w["overrides"][k].as_str().unwrap();
            o.split_once('=').unwrap().1.to_string()
        };
        for (c, frames) in chunks.iter().rev() {
            let task = serde_json::json!([{
                "Wedge": w["index"], "Set0": value(0), "Set1": value(1), "Chunk": c, "Frames": frames
            }]);
            openjd_run(
                &ojd,
                &job,
                "render",
                &["-p", &scene_param, "--tasks", &task.to_string()],
            );
        }
    }
    let text = openjd_run(&ojd, &job, "assemble", &["-p", &scene_param]);
    assert!(text.contains("wisp: assembled"), "{text}");
    same_as_straight(
        &scene,
        &job,
        &["--backend", "cpu", "--export", "ply", "--no-timing"],
        &root,
    );
    // The wedge sheet: the four last frames in a 2 × 2 grid with their labels.
    let sheet = wisp::image::Image::from_png(&std::fs::read(job.join("wedge-sheet.png")).unwrap()).unwrap();
    assert!(
        sheet.width >= 2 * 96 && sheet.height >= 2 * 72,
        "{}x{}",
        sheet.width,
        sheet.height
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_gpu_job_with_volumes_matches_a_straight_gpu_run() {
    if std::env::var("WISP_REQUIRE_GPU").as_deref() != Ok("1") && wisp::GpuContext::headless().is_err() {
        eprintln!("a_gpu_job_with_volumes_matches_a_straight_gpu_run: SKIPPED (no adapter)");
        return;
    }
    let Some(ojd) = openjd("a_gpu_job_with_volumes_matches_a_straight_gpu_run") else {
        return;
    };
    let root = scratch("gpu");
    let scene = root.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let job = root.join("job");
    // No wedges: one run, 7 frames in chunks of 3 (3, 3, 1), VDB every other frame.
    ok(wisp().arg("farm").arg(&scene).arg("--out").arg(&job).args([
        "--chunk",
        "3",
        "--frames",
        "7",
        "--backend",
        "gpu",
        "--export",
        "ply,vdb",
        "--every",
        "2",
        "--no-timing",
    ]));
    let check = ok(Command::new(&ojd).arg("check").arg(job.join("job.yaml")));
    assert!(check.contains("passes validation"), "{check}");
    // The whole job in one go, as a user runs it.
    let params = format!("file://{}", job.join("params.json").display());
    let text = ok(Command::new(&ojd)
        .arg("run")
        .arg(job.join("job.yaml"))
        .args(["-p", &params])
        .env("XDG_RUNTIME_DIR", scratch("xdg")));
    assert!(text.contains("Session ended successfully"), "{text}");
    same_as_straight(
        &scene,
        &job,
        &[
            "--backend",
            "gpu",
            "--frames",
            "7",
            "--export",
            "ply,vdb",
            "--every",
            "2",
            "--no-timing",
        ],
        &root,
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_accuracy_ladder_as_a_job_gives_wisp_accuracys_report() {
    let Some(ojd) = openjd("the_accuracy_ladder_as_a_job_gives_wisp_accuracys_report") else {
        return;
    };
    let root = scratch("accuracy");
    let scene = root.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let job = root.join("job");
    let args = ["--quick", "--backend", "cpu", "--knobs", "dt,velocity_radius"];
    ok(wisp().arg("accuracy").arg(&scene).args(args).arg("--farm").arg(&job));
    let check = ok(Command::new(&ojd).arg("check").arg(job.join("job.yaml")));
    assert!(check.contains("passes validation"), "{check}");
    let ladder = json(&job.join("ladder.json"));
    assert_eq!(ladder["tasks"].as_array().unwrap().len(), 6, "{ladder}");
    openjd_run(&ojd, &job, "measure", &[]);
    openjd_run(&ojd, &job, "assemble", &[]);
    let here = root.join("here");
    ok(wisp().arg("accuracy").arg(&scene).args(args).arg("--out").arg(&here));
    // Timings aside (any key with `ms` in it), the same report.
    fn untimed(v: &serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Object(m) => m
                .iter()
                .filter(|(k, _)| !k.contains("ms"))
                .map(|(k, v)| (k.clone(), untimed(v)))
                .collect(),
            serde_json::Value::Array(a) => a.iter().map(untimed).collect(),
            v => v.clone(),
        }
    }
    let (a, b) = (json(&job.join("accuracy.json")), json(&here.join("accuracy.json")));
    assert_eq!(untimed(&a), untimed(&b));
    for f in ["accuracy.md", "accuracy.png"] {
        assert!(std::fs::metadata(job.join(f)).unwrap().len() > 100, "{f}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn bad_farm_input_is_refused_with_its_name_and_nothing_written() {
    let root = scratch("bad");
    let scene = root.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let ro = root.join("read-only");
    std::fs::create_dir_all(&ro).unwrap();
    let mut perms = std::fs::metadata(&ro).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o555);
    std::fs::set_permissions(&ro, perms).unwrap();
    // Root ignores permissions: only check the unwritable root where they hold.
    let probe = ro.join("probe");
    let ro_holds = std::fs::write(&probe, b"").is_err();
    let _ = std::fs::remove_file(&probe);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--set", "control.atraction=20"], "control.atraction"),
        (vec!["--set", "control.attraction=\"strong\""], "control.attraction"),
        (vec!["--set", "domain.cells=100000"], "domain.cells"),
        (vec!["--wedge", "control.attraction="], "--wedge"),
        (vec!["--wedge", "control.attraction=10,,20"], "--wedge"),
        (vec!["--wedge", "control.attraction=10,-5"], "control.attraction=-5"),
        (vec!["--wedge", "domain.cells=24,2000000"], "domain.cells=2000000"),
        (vec!["--wedge", "nope.key=1,2"], "nope.key"),
        (vec!["--wedge", "seed=1,2", "--wedge", "seed=3"], "seed"),
        (vec!["--chunk", "0"], "--chunk"),
    ];
    for (args, named) in cases {
        let job = root.join("job");
        let out = wisp()
            .arg("farm")
            .arg(&scene)
            .arg("--out")
            .arg(&job)
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: the message names {named}: {err}");
        assert!(
            !job.join("job.yaml").exists() && !job.join("wedges.json").exists(),
            "{args:?}: wrote a job"
        );
    }
    if ro_holds {
        let out = wisp()
            .arg("farm")
            .arg(&scene)
            .arg("--out")
            .arg(ro.join("job"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("read-only"), "{err}");
    }
    // The accuracy job: an unknown knob, and a value the scene refuses.
    for (knob, named) in [("nope", "nope"), ("dt=5", "dt=5")] {
        let job = root.join("acc");
        let out = wisp()
            .arg("accuracy")
            .arg(&scene)
            .args(["--quick", "--knobs", knob, "--farm"])
            .arg(&job)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{knob}: {err}");
        assert!(err.contains(named), "{knob}: {err}");
        assert!(!job.join("job.yaml").exists(), "{knob}: wrote a job");
    }
    // Assembling before the render tasks ran says which chunk is missing.
    let job = root.join("early");
    ok(wisp()
        .arg("farm")
        .arg(&scene)
        .arg("--out")
        .arg(&job)
        .args(["--chunk", "5", "--backend", "cpu"]));
    let out = wisp().arg("assemble").arg(&job).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("chunk 0 of wedge 0 (frames 0..5)"), "{err}");
    let mut perms = std::fs::metadata(&ro).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o755);
    std::fs::set_permissions(&ro, perms).unwrap();
    let _ = std::fs::remove_dir_all(&root);
}
