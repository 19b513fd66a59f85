//! The command line as a user meets it.

use std::process::Command;

fn wisp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wisp"))
}

#[test]
fn info_names_an_adapter_or_says_there_is_none() {
    let out = wisp().arg("info").output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("wisp would use:"), "{s}");
    assert!(s.contains("max storage binding size") || s.contains("CPU twin"), "{s}");
    if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") {
        assert!(
            s.contains("max storage binding size"),
            "WISP_REQUIRE_GPU=1 but no adapter: {s}"
        );
    }
}

#[test]
fn info_with_no_vulkan_driver_says_no_adapter() {
    let out = wisp()
        .arg("info")
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .env("VK_DRIVER_FILES", "/nonexistent")
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("adapters: none found"), "{s}");
    assert!(s.contains("no GPU adapter found"), "{s}");
}

#[test]
fn unknown_adapter_name_is_a_clear_error() {
    let out = wisp()
        .arg("info")
        .env("WGPU_ADAPTER_NAME", "no-such-gpu-xyz")
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    // info reports, it does not fail; but past the echoed variable it must
    // say that the name matched nothing (listing what there is), and that
    // auto falls back to the CPU path.
    assert!(out.status.success(), "{s}");
    let after_echo = s.split_once('\n').map_or("", |(_, rest)| rest);
    assert!(
        after_echo.contains("WGPU_ADAPTER_NAME=no-such-gpu-xyz matches none of")
            || after_echo.contains("no adapter on backends"),
        "{s}"
    );
    assert!(s.contains("--backend auto chooses cpu"), "{s}");
    // A command that needs the GPU fails with exit 2 and the same words.
    let dir = std::env::temp_dir().join(format!("wisp-cli-adapter-{}", std::process::id()));
    let out = wisp()
        .args([
            "run",
            "scenes/sphere.toml",
            "--backend",
            "gpu",
            "--frames",
            "1",
            "--no-render",
            "--out",
        ])
        .arg(&dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("WGPU_ADAPTER_NAME", "no-such-gpu-xyz")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("WGPU_ADAPTER_NAME=no-such-gpu-xyz matches none of") || err.contains("no adapter on backends"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Output to a closed pipe or a full disk, and arguments out of their range:
/// a quiet exit or a clear error, never a panic.
#[test]
fn closed_stdout_full_disk_and_bad_counts_are_handled() {
    let dir = env!("CARGO_MANIFEST_DIR");
    // `wisp plan ... | head -1` where head has already gone: the pipe's read
    // end is closed before wisp writes a byte. (Reading one line first and
    // then closing races: `plan`'s few lines fit the pipe's buffer, so wisp
    // can finish before the close and rightly exit 0.)
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = wisp()
        .current_dir(dir)
        .args(["plan", "scenes/sphere.toml"])
        .env("WGPU_BACKEND", "vulkan")
        .env("VK_ICD_FILENAMES", "/nonexistent")
        .stdout(writer)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.is_empty(), "a closed pipe is no error to report: {err}");
    assert_eq!(
        out.status.code(),
        Some(141),
        "quiet, as a tool stopped by SIGPIPE: {err}"
    );
    // stdout on a full disk.
    if std::path::Path::new("/dev/full").exists() {
        let out = wisp()
            .current_dir(dir)
            .args(["plan", "scenes/sphere.toml"])
            .env("WGPU_BACKEND", "vulkan")
            .env("VK_ICD_FILENAMES", "/nonexistent")
            .stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains("standard output") && !err.contains("panicked"), "{err}");
    }
    for (args, needle) in [
        (
            &["run", "scenes/sphere.toml", "--export", "ply", "--every", "0"][..],
            "--every",
        ),
        (&["bench", "scenes/sphere.toml", "--markers", "1.5"][..], "whole number"),
        (&["bench", "scenes/sphere.toml", "--markers", "0"][..], "--markers"),
        (&["run", "scenes/sphere.toml", "--frames", "0"][..], "--frames"),
    ] {
        let out = wisp().current_dir(dir).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && !err.contains("panicked"), "{args:?}: {err}");
    }
}

/// Mesa's drivers complain on stderr when XDG_RUNTIME_DIR is unset (a farm
/// node, a container, SSH); wisp needs no display and keeps them quiet.
#[test]
fn no_xdg_runtime_dir_gives_no_driver_noise() {
    for args in [&["info"][..], &["plan", "scenes/sphere.toml"][..]] {
        let out = wisp()
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env_remove("XDG_RUNTIME_DIR")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {err}");
        assert!(!err.contains("XDG_RUNTIME_DIR"), "{args:?}: {err}");
    }
}

// ---- --set KEY=VALUE ----

/// Overrides that make scenes/sphere.toml small and fast, and the same
/// edits made to its text (a key the file lacks added to its table).
const SETS: &[(&str, &str, &str)] = &[
    ("emitter[0].markers=20000", "markers = 200000", "markers = 20000"),
    ("control.count=2000", "count = 8000", "count = 2000"),
    ("control.darts=20000", "darts = 200000", "darts = 20000"),
    ("control.swaps=5000", "swaps = 50000", "swaps = 5000"),
    ("control.attraction=20", "attraction = 30.0", "attraction = 20"),
    (
        "control.attraction_offset=0.05",
        "[control]\n",
        "[control]\nattraction_offset = 0.05\n",
    ),
    (
        "target[0].keyframe[0].position=[0,0.2,0]",
        "position = [0.0, 0.1, 0.0]",
        "position = [0, 0.2, 0]",
    ),
    ("render.width=64", "width = 640", "width = 64"),
    ("render.height=48", "height = 480", "height = 48"),
    ("render.camera_fov=30", "camera_fov = 40.0", "camera_fov = 30"),
];

fn set_args() -> Vec<String> {
    SETS.iter()
        .flat_map(|(s, _, _)| ["--set".to_string(), s.to_string()])
        .collect()
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-cli-set-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn files_under(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for sub in ["frames", "markers", "controls"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        for p in names {
            out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
        }
    }
    out
}

/// The `"set"` field each stats line gains, taken off again.
fn without_set(stats: &str) -> String {
    stats
        .lines()
        .map(|l| match l.find(",\"set\":[") {
            Some(i) => format!("{}}}\n", &l[..i]),
            None => format!("{l}\n"),
        })
        .collect()
}

#[test]
fn set_gives_the_bytes_of_an_edited_scene_file() {
    let root = env!("CARGO_MANIFEST_DIR");
    let tmp = scratch("same");
    let mut text = std::fs::read_to_string(format!("{root}/scenes/sphere.toml")).unwrap();
    for (_, from, to) in SETS {
        assert_eq!(text.matches(from).count(), 1, "{from}");
        text = text.replacen(from, to, 1);
    }
    let edited = tmp.join("sphere.toml");
    std::fs::write(&edited, text).unwrap();
    let common = [
        "--backend",
        "cpu",
        "--frames",
        "2",
        "--no-timing",
        "--export",
        "ply",
        "--out",
    ];
    let a = wisp()
        .current_dir(root)
        .args(["run", "scenes/sphere.toml"])
        .args(set_args())
        .args(common)
        .arg(tmp.join("a"))
        .output()
        .unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    let b = wisp()
        .arg("run")
        .arg(&edited)
        .args(common)
        .arg(tmp.join("b"))
        .output()
        .unwrap();
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (fa, fb) = (files_under(&tmp.join("a")), files_under(&tmp.join("b")));
    assert_eq!(fa.len(), 6);
    for ((na, a), (nb, b)) in fa.iter().zip(&fb) {
        assert!(a == b, "{na} differs from {nb}");
    }
    let sa = std::fs::read_to_string(tmp.join("a/stats.jsonl")).unwrap();
    let sb = std::fs::read_to_string(tmp.join("b/stats.jsonl")).unwrap();
    // Every line records the overrides; none are there without them.
    let recorded = format!(
        ",\"set\":[{}]}}",
        SETS.iter()
            .map(|(s, _, _)| format!("\"{s}\""))
            .collect::<Vec<_>>()
            .join(",")
    );
    assert!(sa.lines().all(|l| l.ends_with(&recorded)), "{sa}");
    assert!(!sb.contains("\"set\""), "{sb}");
    assert_eq!(without_set(&sa), sb);
    // `wisp plan` says what was overridden, and sees the overridden scene.
    let plan = |args: &[String], scene: &std::path::Path| {
        let out = wisp()
            .current_dir(root)
            .arg("plan")
            .arg(scene)
            .args(args)
            .env("WGPU_BACKEND", "vulkan")
            .env("VK_ICD_FILENAMES", "/nonexistent")
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let pa = plan(&set_args(), std::path::Path::new("scenes/sphere.toml"));
    let pb = plan(&[], &edited);
    assert!(
        pa.contains("overrides (in order, the last of a key winning): --set 'emitter[0].markers=20000' --set control.count=2000"),
        "{pa}"
    );
    assert!(pa.contains("20000 markers, 2000 control particles"), "{pa}");
    // (Less the first line, which names the file, and what varies with free memory.)
    let body = |p: &str| {
        p.lines()
            .skip(1)
            .filter(|l| !l.starts_with("overrides") && !l.starts_with("host memory"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(body(&pa), body(&pb));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn bad_set_is_exit_2_naming_it_and_writes_nothing() {
    let root = env!("CARGO_MANIFEST_DIR");
    let tmp = scratch("bad");
    for (arg, words) in [
        ("control.atraction=20", "unknown field `atraction`"),
        ("render.camera_fov=\"wide\"", "invalid type: string"),
        ("control.attraction=abc", "not a TOML value"),
        ("control.damping=1.5", "out of range"),
        ("render.width=3", "out of range"),
        (
            "emitter[2].markers=10",
            "index out of range: the scene has 1 emitter entry",
        ),
        ("target[0].keyframe[0].position=[0,1]", "3 numbers"),
        ("control.attraction", "expected KEY=VALUE"),
        ("=20", "no key"),
        ("control..attraction=20", "an empty part"),
        ("emitter[x].markers=20", "not a whole number"),
    ] {
        for cmd in ["run", "plan", "bench", "accuracy"] {
            let out_dir = tmp.join("out");
            let mut c = wisp();
            c.current_dir(root).args([cmd, "scenes/sphere.toml", "--set", arg]);
            match cmd {
                "run" => c.args(["--backend", "cpu", "--out"]).arg(&out_dir),
                "accuracy" => c.args(["--backend", "cpu", "--out"]).arg(&out_dir),
                "bench" => c.args(["--backend", "cpu"]),
                _ => &mut c,
            };
            let out = c.env("VK_ICD_FILENAMES", "/nonexistent").output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} --set {arg}: {err}");
            assert!(
                err.starts_with(&format!("wisp: --set {arg}: ")),
                "{cmd} --set {arg}: {err}"
            );
            assert!(err.contains(words), "{cmd} --set {arg}: {err} lacks {words:?}");
            assert!(!out_dir.exists(), "{cmd} --set {arg} wrote {}", out_dir.display());
            assert!(out.stdout.is_empty(), "{cmd} --set {arg}");
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn resume_with_other_set_is_refused() {
    let root = env!("CARGO_MANIFEST_DIR");
    let tmp = scratch("resume");
    let dir = tmp.join("run");
    // Two frames in all, the first run stopping after one.
    let mut base: Vec<String> = set_args();
    base.extend(["--set".into(), "frames=2".into()]);
    let out = wisp()
        .current_dir(root)
        .args([
            "run",
            "scenes/sphere.toml",
            "--backend",
            "cpu",
            "--no-timing",
            "--frames",
            "..1",
            "--out",
        ])
        .arg(&dir)
        .args(&base)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let resume = |set: &[String]| {
        wisp()
            .current_dir(root)
            .args(["run", "--resume"])
            .arg(&dir)
            .args(set)
            .output()
            .unwrap()
    };
    let mut other = base.clone();
    other.extend(["--set".into(), "control.attraction=25".into()]);
    for (set, words) in [
        (&[][..], "control.attraction: the checkpoint's 20, here not set"),
        (&other[..], "control.attraction: the checkpoint's 20, here 25"),
        (
            &["--set".to_string(), "seed=4".to_string()][..],
            "seed: not set in the checkpoint's run, here 4",
        ),
    ] {
        let out = resume(set);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set:?}: {err}");
        assert!(err.contains("--set") && err.contains(words), "{set:?}: {err}");
    }
    // The same overrides go on; a key repeated counts once, its last value.
    let mut same = base.clone();
    same.splice(0..0, ["--set".to_string(), "control.attraction=3".to_string()]);
    let out = resume(&same);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stats = std::fs::read_to_string(dir.join("stats.jsonl")).unwrap();
    assert_eq!(stats.lines().count(), 2);
    assert!(
        stats
            .lines()
            .all(|l| l.contains("\"set\":[\"emitter[0].markers=20000\"")),
        "{stats}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
