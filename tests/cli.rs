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
    assert!(s.contains("no-such-gpu-xyz"), "{s}");
}
