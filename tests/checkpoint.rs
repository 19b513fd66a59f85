//! Checkpoint and resume as a render farm uses them: a run stopped by a
//! signal mid-way and resumed writes the same bytes (stats, PLY, frames) as a
//! run never stopped, on each backend; a frame range started from a
//! checkpoint writes exactly those frames of the whole run; a checkpoint of
//! another scene, of another format version, truncated or damaged is refused
//! with a message.

mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const SCENE: &str = r#"
seed = 17
frames = 48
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
[[target]]
shape = "torus"
major_radius = 0.45
minor_radius = 0.15
from_frame = 26
"#;

fn wisp() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wisp"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-ckpt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ok(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{c:?} failed: {err}");
    err
}

/// Every file under `dir` but the checkpoints, relative path → bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if rel != "checkpoint" {
                    stack.push(p);
                }
            } else {
                v.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    v.sort();
    v
}

fn assert_same(a: &Path, b: &Path, what: &str) {
    let (fa, fb) = (files(a), files(b));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb), "{what}: the same files");
    for ((n, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "{what}: {n} differs");
    }
}

fn run_args<'a>(scene: &'a str, backend: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "run",
        scene,
        "--backend",
        backend,
        "--export",
        "ply",
        "--every",
        "5",
        "--no-timing",
        "--out",
        out,
    ]
}

/// Start a run with checkpoints, stop it with SIGTERM after frame 9 (the
/// run halts itself there through `WISP_TEST_HALT`, so the moment is the
/// same on any machine), resume it, and compare everything with a run never
/// stopped.
fn stopped_and_resumed_equals_uninterrupted(backend: &str) {
    let d = tmp(backend);
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let scene = scene.to_str().unwrap().to_string();
    let whole = d.join("whole");
    ok(wisp().args(run_args(&scene, backend, whole.to_str().unwrap())));
    let cut = d.join("cut");
    // Every checkpoint kept: the frame range below starts from the one at 18.
    let mut child = wisp()
        .args(run_args(&scene, backend, cut.to_str().unwrap()))
        .args(["--checkpoint-every", "6", "--keep-checkpoints", "0"])
        .env("WISP_TEST_HALT", "frame:9")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    assert!(
        common::wait_stopped(&mut child, Duration::from_secs(600)),
        "the run did not halt after frame 9"
    );
    assert!(
        cut.join("checkpoint").join("00006.ckpt").exists(),
        "no checkpoint after 6 frames"
    );
    // Pending while the process is stopped; delivered when it continues.
    common::signal(child.id(), "TERM");
    common::signal(child.id(), "CONT");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(128 + 15), "{err}");
    assert!(err.contains("--resume") && !err.contains("panicked"), "{err}");
    assert!(err.contains("after frame 9"), "{err}");
    let stats = std::fs::read_to_string(cut.join("stats.jsonl")).unwrap();
    let done = stats.lines().count();
    assert_eq!(done, 10, "stopped after frame 9, its frames on disk whole");
    assert!(
        cut.join("checkpoint").join("00010.ckpt").exists(),
        "the stop's checkpoint"
    );
    // The command it printed, run exactly as printed (the checkpoint brings
    // the backend, the scene and every option).
    let printed = err
        .split('`')
        .nth(1)
        .unwrap_or_else(|| panic!("no command in backticks: {err}"));
    let words: Vec<&str> = printed.split_whitespace().collect();
    assert_eq!(&words[..3], ["wisp", "run", "--resume"], "{printed}");
    let said = ok(wisp().args(&words[1..]));
    assert!(said.contains("resumed from"), "{said}");
    assert!(
        said.contains(&format!(
            "running on {}",
            if backend == "gpu" { "the GPU" } else { "the CPU" }
        )),
        "{said}"
    );
    assert_same(
        &whole,
        &cut,
        &format!("{backend}: stopped after {done} frames and resumed"),
    );

    // A frame range from a checkpoint: exactly those frames of the whole run.
    let part = d.join("part");
    ok(wisp().args([
        "run",
        "--resume",
        cut.to_str().unwrap(),
        "--frames",
        "20..=31",
        "--backend",
        backend,
        "--no-timing",
        "--out",
        part.to_str().unwrap(),
    ]));
    let lines: Vec<String> = std::fs::read_to_string(whole.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    let got: Vec<String> = std::fs::read_to_string(part.join("stats.jsonl"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(got, lines[20..32].to_vec(), "{backend}: the range's stats lines");
    for (name, bytes) in files(&part) {
        if name == "stats.jsonl" {
            continue;
        }
        let frame: u32 = Path::new(&name).file_stem().unwrap().to_str().unwrap().parse().unwrap();
        assert!((20..32).contains(&frame), "{backend}: {name} is outside the range");
        assert!(
            std::fs::read(whole.join(&name)).unwrap() == bytes,
            "{backend}: {name} differs"
        );
    }
    assert!(part.join("frames/00020.png").exists() && part.join("frames/00031.png").exists());
    assert!(part.join("markers/00025.ply").exists() && part.join("markers/00030.ply").exists());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_stopped_gpu_run_resumes_to_the_same_bytes() {
    if common::gpu("a_stopped_gpu_run_resumes_to_the_same_bytes").is_none() {
        return;
    }
    stopped_and_resumed_equals_uninterrupted("gpu");
}

/// A GPU run's checkpoint on a machine with no adapter: `--resume` refuses,
/// saying which backend wrote it and why only that one continues it.
#[test]
fn a_gpu_checkpoint_without_an_adapter_is_refused_with_the_reason() {
    if common::gpu("a_gpu_checkpoint_without_an_adapter_is_refused_with_the_reason").is_none() {
        return;
    }
    let d = tmp("noadapter");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = d.join("run");
    ok(wisp()
        .args(run_args(scene.to_str().unwrap(), "gpu", out.to_str().unwrap()))
        .args(["--frames", "..4"]));
    let o = wisp()
        .args(["run", "--resume", out.to_str().unwrap()])
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("00004.ckpt") && err.contains("written by the gpu backend") && err.contains("no GPU adapter"),
        "{err}"
    );
    // With an adapter it goes on, on the GPU.
    let said = ok(wisp().args(["run", "--resume", out.to_str().unwrap()]));
    assert!(said.contains("running on the GPU"), "{said}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_stopped_cpu_run_resumes_to_the_same_bytes() {
    stopped_and_resumed_equals_uninterrupted("cpu");
}

#[test]
fn foreign_old_truncated_and_damaged_checkpoints_are_refused() {
    let d = tmp("refused");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE.replace("frames = 48", "frames = 8")).unwrap();
    let out = d.join("run");
    ok(wisp().args([
        "run",
        scene.to_str().unwrap(),
        "--backend",
        "cpu",
        "--no-render",
        "--checkpoint-every",
        "4",
        "--out",
        out.to_str().unwrap(),
    ]));
    let ck = out.join("checkpoint").join("00004.ckpt");
    let good = std::fs::read(&ck).unwrap();
    let resume = |needle: &str, what: &str| {
        let o = wisp()
            .args(["run", "--resume", out.to_str().unwrap(), "--backend", "cpu"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains(needle) && err.contains("00004.ckpt"), "{what}: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
    };
    // The scene changed since.
    std::fs::write(
        &scene,
        SCENE
            .replace("frames = 48", "frames = 8")
            .replace("seed = 17", "seed = 18"),
    )
    .unwrap();
    resume("another scene", "a changed scene");
    std::fs::write(&scene, SCENE.replace("frames = 48", "frames = 8")).unwrap();
    // Another format version.
    let mut old = good.clone();
    old[8] = 0;
    std::fs::write(&ck, &old).unwrap();
    resume("format version", "an older format");
    // Truncated.
    std::fs::write(&ck, &good[..good.len() / 2]).unwrap();
    resume("truncated", "a truncated file");
    // One byte of the state flipped.
    let mut bad = good.clone();
    let k = bad.len() - 100;
    bad[k] ^= 0x40;
    std::fs::write(&ck, &bad).unwrap();
    resume("checksum", "a damaged file");
    // Intact again: it resumes, on the backend that wrote it (or the twin, the same bits).
    std::fs::write(&ck, &good).unwrap();
    ok(wisp().args(["run", "--resume", out.to_str().unwrap(), "--backend", "twin"]));
    // Not a checkpoint directory at all.
    let o = wisp()
        .args(["run", "--resume", d.to_str().unwrap(), "--backend", "cpu"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no checkpoint"));
    let _ = std::fs::remove_dir_all(&d);
}

/// A mesh scene resumes too (the scene is reloaded by its absolute path, its
/// meshes found from there: the fingerprint is of their contents).
#[test]
fn a_mesh_scene_resumes() {
    let d = tmp("mesh");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/teapot.toml");
    let text = std::fs::read_to_string(&scene).unwrap();
    // The mesh found relative to the scene file, the scene named relative to the working directory.
    std::fs::create_dir_all(d.join("meshes")).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/teapot.obj"),
        d.join("meshes/teapot.obj"),
    )
    .unwrap();
    let path = d.join("teapot.toml");
    std::fs::write(&path, text.replace("markers = 200000", "markers = 20000")).unwrap();
    let whole = d.join("whole");
    let cut = d.join("cut");
    let args = |out: &Path| {
        vec![
            "run".to_string(),
            "teapot.toml".into(),
            "--backend".into(),
            "cpu".into(),
            "--no-render".into(),
            "--no-timing".into(),
            "--frames".into(),
            "6".into(),
            "--checkpoint-every".into(),
            "3".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]
    };
    ok(wisp().current_dir(&d).args(args(&whole)));
    ok(wisp().current_dir(&d).args(args(&cut)));
    // Drop the end of the run and resume it from its checkpoint at frame 3.
    let lines: Vec<String> = std::fs::read_to_string(cut.join("stats.jsonl"))
        .unwrap()
        .lines()
        .take(3)
        .map(String::from)
        .collect();
    std::fs::write(cut.join("stats.jsonl"), lines.join("\n") + "\n").unwrap();
    let said = ok(wisp().args([
        "run",
        "--resume",
        cut.to_str().unwrap(),
        "--backend",
        "cpu",
        "--no-timing",
    ]));
    assert!(said.contains("frame 3"), "{said}");
    assert_same(&whole, &cut, "teapot resumed");
    let _ = std::fs::remove_dir_all(&d);
}
