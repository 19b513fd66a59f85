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
