//! Runs that survive `kill -9`, a second run in the same folder, and a full
//! disk. A run is killed with SIGKILL at two dozen moments spread over it
//! (between frames, and in the middle of writing a checkpoint, a PNG, a PLY,
//! a VDB and stats.jsonl: the run halts itself there through
//! `WISP_TEST_HALT`, so each moment is certain on any machine), and resumed
//! each time as a user would; after every kill each file under its final
//! name is whole (the uninterrupted run's bytes), and the finished run is
//! byte for byte the uninterrupted one. On `cpu` and on `gpu`.

mod common;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const SCENE: &str = r#"
seed = 5
frames = 24
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 20
[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.0, 0.5, 1.0]
markers = 12000
rate = 1500
[control]
count = 500
swaps = 2000
[redistribute]
count = 2000
[turbulence]
capacity = 200
radius = 0.15
spawn_darts = 50
[render]
width = 64
height = 48
shadow_resolution = 64
shadow_kernel = 3
[export]
vdb_cells = 24
[[target]]
shape = "sphere"
radius = 0.4
"#;

fn wisp() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_wisp"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-crash-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_args(scene: &Path, backend: &str, out: &Path) -> Vec<String> {
    let mut v: Vec<String> = ["run"].map(String::from).to_vec();
    v.push(scene.display().to_string());
    for a in [
        "--backend",
        backend,
        "--export",
        "ply,vdb",
        "--every",
        "2",
        "--checkpoint-every",
        "4",
        "--no-timing",
        "--out",
    ] {
        v.push(a.into());
    }
    v.push(out.display().to_string());
    v
}

/// Files under their final names (temporaries and the lock left out), by
/// path relative to `dir`; the checkpoints apart.
fn final_files(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if p.is_dir() {
                stack.push(p);
            } else if !name.starts_with('.') {
                v.push((p.strip_prefix(dir).unwrap().display().to_string(), p));
            }
        }
    }
    v.sort();
    v
}

/// After a kill: every file under its final name is the uninterrupted run's
/// (so whole), every checkpoint is whole, stats.jsonl is a prefix of the
/// whole run's lines.
fn all_whole(cut: &Path, whole: &Path, what: &str) {
    let want_stats = std::fs::read_to_string(whole.join("stats.jsonl")).unwrap();
    for (rel, p) in final_files(cut) {
        let bytes = std::fs::read(&p).unwrap();
        if rel.starts_with("checkpoint") {
            assert!(
                wisp::checkpoint::verify(&p).is_ok(),
                "{what}: {rel} is under its final name but not whole"
            );
        } else if rel == "stats.jsonl" {
            let got = String::from_utf8(bytes).unwrap();
            assert!(
                want_stats.starts_with(&got) && (got.is_empty() || got.ends_with('\n')),
                "{what}: stats.jsonl is not whole lines of the run's"
            );
        } else {
            let want =
                std::fs::read(whole.join(&rel)).unwrap_or_else(|_| panic!("{what}: {rel} is not a file of the run"));
            assert!(bytes == want, "{what}: {rel} differs from the uninterrupted run's");
        }
    }
}

/// `wisp run --resume DIR`, which must succeed: its stderr.
fn resume_ok(dir: &Path) -> String {
    let o = wisp()
        .args(["run", "--resume", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    err
}

fn assert_same(a: &Path, b: &Path, what: &str) {
    let strip = |v: Vec<(String, PathBuf)>| -> Vec<(String, Vec<u8>)> {
        v.into_iter()
            .filter(|(r, _)| !r.starts_with("checkpoint"))
            .map(|(r, p)| (r, std::fs::read(p).unwrap()))
            .collect()
    };
    let (fa, fb) = (strip(final_files(a)), strip(final_files(b)));
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&fa), names(&fb), "{what}: the same files");
    for ((n, x), (_, y)) in fa.iter().zip(&fb) {
        assert!(x == y, "{what}: {n} differs");
    }
    // Nothing half-written left behind either, and no lock.
    let hidden: Vec<String> = std::fs::read_dir(b)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(hidden.is_empty(), "{what}: left behind {hidden:?}");
}

/// The moments, in the order a run reaches them (files of frame f: the VDB,
/// the PLYs, the PNG; then `frame:f`; then the checkpoint after frames
/// 4k-1, then stats.jsonl).
const MOMENTS: [&str; 24] = [
    "write:00001.png",
    "frame:2",
    "write:00004.ckpt",
    "write:00004.vdb",
    "write:00004.ply",
    "frame:5",
    "write:00006.png",
    "write:00008.ckpt",
    "write:00008.vdb",
    "frame:9",
    "write:00010.ply",
    "write:stats.jsonl",
    "write:00012.png",
    "write:00014.vdb",
    "frame:15",
    "write:00016.ckpt",
    "write:00016.ply",
    "write:00018.png",
    "frame:19",
    "write:00020.ckpt",
    "write:00020.vdb",
    "write:00022.ply",
    "write:00023.png",
    "frame:23",
];

fn killed_at_every_moment_and_resumed(backend: &str) {
    let d = tmp(backend);
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let whole = d.join("whole");
    let o = wisp().args(run_args(&scene, backend, &whole)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cut = d.join("cut");
    let mut passed_over = 0;
    for (k, moment) in MOMENTS.iter().enumerate() {
        // As a user would: resume when there is a checkpoint, else start again.
        let have = !wisp::checkpoint::list(&cut).is_empty();
        let args = match have {
            true => vec!["run".to_string(), "--resume".into(), cut.display().to_string()],
            false => run_args(&scene, backend, &cut),
        };
        let mut child = wisp()
            .args(&args)
            .env("WISP_TEST_HALT", moment)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        if !common::wait_stopped(&mut child, Duration::from_secs(600)) {
            let out = child.wait_with_output().unwrap();
            panic!(
                "{backend}: kill {k} ({moment}): the run never reached the moment: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        common::signal(child.id(), "KILL");
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{err}");
        passed_over += err.matches("passing over").count();
        all_whole(&cut, &whole, &format!("{backend}: after kill {k} ({moment})"));
    }
    // A checkpoint killed mid-write never reached its final name, so none
    // was ever passed over; the last resume runs to the end.
    assert_eq!(passed_over, 0);
    let err = resume_ok(&cut);
    assert!(
        err.contains("taking over the lock"),
        "the killed run's lock is taken over: {err}"
    );
    assert_same(
        &whole,
        &cut,
        &format!("{backend}: killed {} times and resumed", MOMENTS.len()),
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_cpu_run_killed_at_two_dozen_moments_resumes_to_the_same_bytes() {
    killed_at_every_moment_and_resumed("cpu");
}

#[test]
fn a_gpu_run_killed_at_two_dozen_moments_resumes_to_the_same_bytes() {
    if common::gpu("a_gpu_run_killed_at_two_dozen_moments_resumes_to_the_same_bytes").is_none() {
        return;
    }
    killed_at_every_moment_and_resumed("gpu");
}

/// A damaged newest checkpoint (a crash of the machine, not of wisp, can
/// leave one) is passed over for the one before it, and said.
#[test]
fn a_damaged_newest_checkpoint_is_passed_over_for_the_one_before() {
    let d = tmp("damaged");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let whole = d.join("whole");
    let run = |out: &Path, extra: &[&str]| {
        let o = wisp().args(run_args(&scene, "cpu", out)).args(extra).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run(&whole, &[]);
    let cut = d.join("cut");
    run(&cut, &["--frames", "..13"]);
    let ck = wisp::checkpoint::list(&cut);
    let names: Vec<u32> = ck.iter().map(|(f, _)| *f).collect();
    assert_eq!(names, [12, 13], "the newest two kept: {names:?}");
    let newest = &ck[1].1;
    let bytes = std::fs::read(newest).unwrap();
    std::fs::write(newest, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let err = resume_ok(&cut);
    assert!(
        err.contains("passing over") && err.contains("00013.ckpt") && err.contains("truncated"),
        "{err}"
    );
    assert!(err.contains("00012.ckpt (frame 12)"), "{err}");
    assert_same(&whole, &cut, "resumed past a damaged checkpoint");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_second_run_into_a_live_runs_folder_is_refused_and_a_dead_runs_lock_is_taken_over() {
    let d = tmp("lock");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let out = d.join("out");
    let mut first = wisp()
        .args(run_args(&scene, "cpu", &out))
        .env("WISP_TEST_HALT", "frame:5")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    assert!(common::wait_stopped(&mut first, Duration::from_secs(600)));
    let pid = first.id();
    for args in [
        run_args(&scene, "cpu", &out),
        vec!["run".into(), "--resume".into(), out.display().to_string()],
    ] {
        let o = wisp().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("in use by another wisp run") && err.contains(&format!("process {pid}")),
            "{args:?}: {err}"
        );
    }
    common::signal(pid, "KILL");
    first.wait().unwrap();
    let o = wisp()
        .args(["run", "--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!("taking over the lock left by process {pid}")),
        "{err}"
    );
    assert!(!out.join(".wisp.lock").exists(), "a finished run removes its lock");
    let _ = std::fs::remove_dir_all(&d);
}

/// A disk that fills while a checkpoint is written (a small tmpfs, which
/// needs root: CI runs as root): exit 2 naming the checkpoint, the earlier
/// checkpoints whole, and once there is room `--resume` finishes the run to
/// the uninterrupted bytes.
#[test]
fn a_full_disk_during_a_checkpoint_ends_the_run_and_resume_works_from_what_is_there() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        assert!(std::env::var("CI").is_err(), "CI runs as root and must run this test");
        eprintln!("a_full_disk_during_a_checkpoint...: SKIPPED (mounting a small tmpfs needs root)");
        return;
    }
    let d = tmp("full");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    // Checkpoints and stats only, so a checkpoint is what fills the disk.
    let args = |out: &Path| {
        let mut v: Vec<String> = vec!["run".into(), scene.display().to_string()];
        v.extend(
            [
                "--backend",
                "cpu",
                "--no-render",
                "--checkpoint-every",
                "4",
                "--no-timing",
                "--out",
            ]
            .map(String::from),
        );
        v.push(out.display().to_string());
        v
    };
    let whole = d.join("whole");
    let o = wisp().args(args(&whole)).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ck_size = std::fs::metadata(&wisp::checkpoint::list(&whole).last().unwrap().1)
        .unwrap()
        .len();
    let disk = d.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    // Room for two checkpoints and the stats, not for a third beside them
    // (the oldest goes only once the newest is whole).
    let size = 2 * ck_size + 64 * 1024;
    let mount = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(&disk)
        .status()
        .unwrap();
    assert!(mount.success(), "mount a tmpfs of {size} bytes");
    let umount = || {
        let _ = Command::new("umount").arg(&disk).status();
    };
    let out = disk.join("out");
    let o = wisp().args(args(&out)).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let ok = o.status.code() == Some(2)
        && err.contains("00012.ckpt")
        && (err.contains("No space left") || err.contains("space"))
        && !err.contains("panicked");
    let kept = wisp::checkpoint::list(&out);
    let all_whole = kept.iter().all(|(_, p)| wisp::checkpoint::verify(p).is_ok());
    // Room again: resume from what is there.
    let grown = Command::new("mount")
        .args(["-o", "remount,size=256m"])
        .arg(&disk)
        .status()
        .unwrap()
        .success();
    let resumed = wisp()
        .args(["run", "--resume", out.to_str().unwrap()])
        .output()
        .unwrap();
    let same = resumed.status.success() && {
        let r = std::panic::catch_unwind(|| assert_same(&whole, &out, "resumed after a full disk"));
        r.is_ok()
    };
    let resumed_err = String::from_utf8_lossy(&resumed.stderr).to_string();
    umount();
    assert!(ok, "the full disk: {:?}: {err}", o.status);
    let frames: Vec<u32> = kept.iter().map(|(f, _)| *f).collect();
    assert!(
        frames == [4, 8] && all_whole,
        "the two checkpoints before stay whole: {kept:?}"
    );
    assert!(grown, "remount");
    assert!(same, "resumed to the uninterrupted bytes: {resumed_err}");
    let _ = std::fs::remove_dir_all(&d);
}
