//! `wisp accuracy` as CI runs it: the quick report of the sphere scene on the
//! GPU adapter (lavapipe in CI; the CPU path where there is no adapter and
//! none is required), and its refusals.

use std::path::Path;
use std::process::Command;

fn wisp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wisp"))
}

fn backend() -> &'static str {
    match wisp::GpuContext::headless() {
        Ok(_) => "gpu",
        Err(e) if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("no GPU adapter and WISP_REQUIRE_GPU=1: {e}")
        }
        Err(e) => {
            eprintln!("accuracy: no GPU adapter ({e}); the quick report runs on the CPU path");
            "cpu"
        }
    }
}

#[test]
fn quick_report_of_the_sphere_writes_three_files_with_finite_figures_that_theory_orders() {
    let dir = std::env::temp_dir().join(format!("wisp-accuracy-{}", std::process::id()));
    let t0 = std::time::Instant::now();
    let out = wisp()
        .args([
            "accuracy",
            "scenes/sphere.toml",
            "--quick",
            "--backend",
            backend(),
            "--out",
        ])
        .arg(&dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    eprintln!("accuracy --quick: {:.0} s", t0.elapsed().as_secs_f64());
    for f in ["accuracy.json", "accuracy.md", "accuracy.png"] {
        assert!(
            std::fs::metadata(dir.join(f)).map(|m| m.len() > 100).unwrap_or(false),
            "{f}"
        );
    }
    let png = std::fs::read(dir.join("accuracy.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("accuracy.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    let mut knobs: Vec<&str> = rows.iter().map(|r| r["knob"].as_str().unwrap()).collect();
    knobs.dedup();
    let with_three = knobs
        .iter()
        .filter(|k| rows.iter().filter(|r| r["knob"] == **k).count() >= 3)
        .count();
    assert!(with_three >= 8, "{with_three} knobs with three values: {knobs:?}");
    for r in rows {
        for f in ["error", "stage_ms", "frame_ms"] {
            let x = r[f].as_f64().unwrap_or(f64::NAN);
            assert!(x.is_finite() && x >= 0.0, "{}={}: {f} = {x}", r["knob"], r["value"]);
        }
        assert!(r["frame_ms"].as_f64().unwrap() > 0.0);
        assert!(r["adapter"].as_str().is_some_and(|a| !a.is_empty()));
    }
    // Each knob has its scene's own value marked once.
    for k in &knobs {
        let own = rows
            .iter()
            .filter(|r| r["knob"] == *k && r["scene_value"] == true)
            .count();
        assert_eq!(own, 1, "{k}");
    }
    // Where theory says so, the most accurate setting beats the least.
    for k in [
        "swaps",
        "swaps_near",
        "density_cells",
        "velocity_cells",
        "shadow_kernel",
        "dt",
    ] {
        let mut kr: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r["knob"] == k)
            .map(|r| {
                (
                    r["value"].as_str().unwrap().parse::<f64>().unwrap(),
                    r["error"].as_f64().unwrap(),
                )
            })
            .collect();
        kr.sort_by(|a, b| a.0.total_cmp(&b.0));
        let finer_is_larger = k != "dt";
        let (fine, coarse) = match finer_is_larger {
            true => (kr.last().unwrap(), kr.first().unwrap()),
            false => (kr.first().unwrap(), kr.last().unwrap()),
        };
        assert!(
            fine.1 < coarse.1,
            "{k}: {} at {} is not below {} at {}",
            fine.1,
            fine.0,
            coarse.1,
            coarse.0
        );
    }
    let md = std::fs::read_to_string(dir.join("accuracy.md")).unwrap();
    assert!(md.contains("## `swaps`") && md.contains("**6250**"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_knob_names_and_values_exit_2_listing_the_knobs() {
    let dir = std::env::temp_dir().join(format!("wisp-accuracy-bad-{}", std::process::id()));
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sphere.toml");
    for knobs in ["bogus", "swaps=12:x", "dt=-1", "shadow_kernel=8", "velocity_bits"] {
        let out = wisp()
            .args(["accuracy", "--backend", "cpu", "--knobs", knobs, "--out"])
            .arg(&dir)
            .arg(&scene)
            .output()
            .unwrap();
        let s = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{knobs}: {s}");
        for k in [
            "swaps",
            "density_cells",
            "integrator",
            "shadow_kernel",
            "depth_bits",
            "markers",
        ] {
            assert!(s.contains(k), "{knobs}: the list lacks {k}: {s}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The curl-noise knob on a scene with curl noise: a finer grid follows the
/// analytic flow more closely and is closer to divergence-free.
#[test]
fn curl_noise_knob_orders_error_and_divergence_by_cells() {
    let (j, rows) = knob_rows("noise", "scenes/trail.toml", "curl_noise_cells", "16:32");
    let rows: Vec<&serde_json::Value> = rows.iter().collect();
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    let (coarse, fine) = (rows[0], rows[1]);
    assert!(f(fine, "error") < f(coarse, "error") && f(fine, "error") > 0.0, "{j}");
    let div = |r: &serde_json::Value| r["extra"]["divergence"].as_f64().unwrap_or(f64::NAN);
    assert!(div(fine) < div(coarse) && div(fine) < 0.2, "{j}");
}

/// `wisp accuracy SCENE --quick --knobs KNOB=VALUES` on the test backend:
/// the whole report and the knob's rows.
fn knob_rows(tag: &str, scene: &str, knob: &str, values: &str) -> (serde_json::Value, Vec<serde_json::Value>) {
    let dir = std::env::temp_dir().join(format!("wisp-accuracy-{tag}-{}", std::process::id()));
    let out = wisp()
        .args(["accuracy", scene, "--quick", "--knobs"])
        .arg(format!("{knob}={values}"))
        .args(["--backend", backend(), "--out"])
        .arg(&dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("accuracy.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let rows: Vec<serde_json::Value> = j["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["knob"] == knob)
        .cloned()
        .collect();
    assert_eq!(rows.len(), values.split(':').count(), "{j}");
    (j, rows)
}

/// The mesh collider knob on the walker: a finer lattice leaves fewer
/// markers, and none deeper, inside the exact mesh after the push-out.
#[test]
fn collider_sdf_knob_orders_depth_by_cells() {
    let (j, rows) = knob_rows("collider", "scenes/walker.toml", "collider_sdf", "20:40");
    let f = |r: &serde_json::Value, k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    let inside = |r: &serde_json::Value| r["extra"]["inside"].as_f64().unwrap_or(f64::NAN);
    let (coarse, fine) = (&rows[0], &rows[1]);
    assert!(f(coarse, "error") > 0.0 && f(fine, "error") < f(coarse, "error"), "{j}");
    assert!(inside(fine) < inside(coarse) && inside(coarse) < 0.5, "{j}");
}
