//! Marker counts limited by memory, not by one binding: every marker-sized
//! buffer is cut to fit the adapter, and nothing a scene produces depends on
//! where the cuts fall.
//!
//! - On a device requested with a 1 MiB storage binding and a 4 MiB buffer,
//!   a scaled-down `sphere-turbulent` gives the same markers (PLY bytes),
//!   statistics and frames as at the adapter's own limits, and frames within
//!   1/255 of the CPU twin.
//! - The radix sort orders keys in many pieces as one stable sequence.
//! - Every device buffer that grows with the marker count is one `wisp plan`
//!   counts.
//! - 10 million rendered markers (more than one 128 MiB binding of vec4) run
//!   on lavapipe and on the twin and agree.
//! - A scene larger than the process may allocate ends with a message and
//!   exit status 2, on both backends, not with a kill.

mod common;
use glam::Vec4;
use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;
use wisp::export::markers_ply;
use wisp::prims::sort::{radix_sort_pieces, SortPlan};
use wisp::scene::Scene;
use wisp::sim::stages::render::{depth_sort, RenderParams};
use wisp::sim::{memory, Simulation};
use wisp::{GpuContext, Layout, Primitives};

const MIB: u64 = 1 << 20;

fn scene_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere-turbulent.toml")).unwrap()
}

/// `sphere-turbulent` with `markers` markers and its text edited by `edits`.
fn scene(markers: u64, edits: &[(&str, &str)]) -> Scene {
    let mut text = scene_text();
    for (a, b) in edits {
        assert!(text.contains(a), "the scene has {a}");
        text = text.replace(a, b);
    }
    let mut sc = Scene::parse(&text, Path::new("scenes/sphere-turbulent.toml")).unwrap();
    sc.emitters[0].markers = markers;
    sc
}

/// Small enough for a 1 MiB binding: a 32³ grid (512 KiB of vec4) and a 256²
/// shadow map; 300 000 markers are 4.8 MB of positions (five 1 MiB pieces in
/// two 4 MiB buffers) and 1.2 MB of each 4-byte render buffer (two pieces).
fn small(markers: u64) -> Scene {
    scene(
        markers,
        &[
            ("cells = 64", "cells = 32"),
            ("shadow_resolution = 1024", "shadow_resolution = 256"),
        ],
    )
}

fn low_limits() -> GpuContext {
    GpuContext::headless_with_limits(|mut l| {
        l.max_storage_buffer_binding_size = MIB;
        l.max_buffer_size = 4 * MIB;
        l
    })
    .expect("a device with lowered limits")
}

#[test]
fn small_limits_split_every_marker_buffer_and_change_nothing() {
    let Some(g) = common::gpu("small_limits_split_every_marker_buffer_and_change_nothing") else {
        return;
    };
    let t0 = Instant::now();
    let low = low_limits();
    assert_eq!(low.max_binding(), MIB);
    let sc = small(300_000);
    let mut a = Simulation::gpu(&sc, &low).unwrap();
    let mut b = Simulation::gpu(&sc, &g.ctx).unwrap();
    let mut c = Simulation::cpu(&sc).unwrap();
    // The cuts are real: positions in several bindings and buffers, the
    // render buffers in several pieces, and compositing gathers windows.
    {
        let v = a.view().unwrap();
        let pos = v.markers.positions;
        assert!(
            pos.n_pieces() >= 5 && pos.buffers().len() >= 2,
            "{} pieces",
            pos.n_pieces()
        );
        let r = v.render.unwrap();
        assert!(r.order.n_pieces() >= 2, "order in {} pieces", r.order.n_pieces());
        for (label, bytes) in low.allocations() {
            assert!(bytes <= 4 * MIB, "{label}: {bytes} bytes in one buffer");
        }
    }
    // Two frames: emission and placement, then a frame that smooths the
    // shade of the previous one and steps with Adams-Bashforth.
    for f in 0..2 {
        for s in [&mut a, &mut b, &mut c] {
            s.step().unwrap();
        }
        let (sa, sb) = (a.stats().unwrap(), b.stats().unwrap());
        assert_eq!(sa, sb, "frame {f}: statistics differ between the limits");
        let (ma, mb) = (a.markers().unwrap(), b.markers().unwrap());
        assert!(
            markers_ply(&ma) == markers_ply(&mb),
            "frame {f}: PLY differs between the limits"
        );
        // Every slot bit for bit, dead ones (NaN) included, not only the
        // live markers the PLY holds.
        let bits = |m: &[Vec4]| m.iter().map(|p| p.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        assert!(
            bits(&ma) == bits(&mb),
            "frame {f}: marker slots differ between the limits"
        );
        let (ia, ib, ic) = (
            a.image().unwrap().unwrap(),
            b.image().unwrap().unwrap(),
            c.image().unwrap().unwrap(),
        );
        // Exactly: the windows of the gathered path are drawn in the sort's order.
        assert!(ia == ib, "frame {f}: frames differ between the limits");
        for (what, i) in [("small limits", &ia), ("adapter limits", &ib)] {
            let d = i.mean_abs_diff(&ic);
            assert!(d < 1.0, "frame {f}, {what}: GPU and CPU frames differ by {d}/255");
        }
        let lit = ia.rgba.chunks(4).filter(|p| p[0] > 60).count();
        assert!(
            lit > 2_000,
            "frame {f}: the frame shows the smoke ({lit} bright pixels)"
        );
        let mc = c.markers().unwrap();
        wisp::twin::assert_close_abs(&format!("frame {f}: GPU and twin markers"), &ma, &mc, 1e-4);
        // The depth sort over pieces: the twin's keys and sort of the GPU's
        // own positions give the GPU's back-to-front order exactly.
        let n = sc.total_markers();
        let (va, vb) = (a.view().unwrap(), b.view().unwrap());
        let oa: Vec<u32> = va.render.unwrap().order.read(&low, 0, n).unwrap();
        let ob: Vec<u32> = vb.render.unwrap().order.read(&g.ctx, 0, n).unwrap();
        assert!(oa == ob, "frame {f}: the order differs between the limits");
        let rp = RenderParams::from_scene(&sc, sc.render.as_ref().unwrap());
        let mut all = ma.clone();
        all.resize(n as usize, Vec4::splat(f32::NAN));
        let (mut keys, mut order) = (vec![0u32; n as usize], vec![0u32; n as usize]);
        depth_sort::depth_keys(&rp, &all, &mut keys, &mut order);
        wisp::prims::sort::radix_sort(&mut keys, Some(&mut order), 32);
        assert!(order == oa, "frame {f}: the GPU's order over pieces is not the twin's");
    }
    eprintln!("small limits: {:.1} s", t0.elapsed().as_secs_f64());
}

#[test]
fn the_sort_orders_many_pieces_as_one_stable_sequence() {
    let Some(_) = common::gpu("the_sort_orders_many_pieces_as_one_stable_sequence") else {
        return;
    };
    let low = low_limits();
    // Every ranking the device runs: the windows of a piece scatter are the
    // kernel's to get right.
    let own = wisp::prims::sort::Ranking::for_device(&low);
    let all: Vec<Primitives> = wisp::prims::sort::Ranking::runnable(own, low.features(), &low.info)
        .into_iter()
        .map(|r| Primitives::with_ranking(&low, r).unwrap())
        .collect();
    // 1.5 M keys: six 1 MiB pieces in two 4 MiB buffers.
    let n = 1_500_003usize;
    let layout = Layout::new(&low, n as u64).unwrap();
    let mut s = wisp::rng::Stream::new(17, 0);
    let sets: Vec<(&str, Vec<u32>)> = vec![
        ("random", (0..n).map(|_| s.next_u32()).collect()),
        // One top byte everywhere: every piece's run of each digit is long.
        (
            "one top digit",
            (0..n).map(|_| 0xdf00_0000 | (s.next_u32() >> 12)).collect(),
        ),
        ("descending", (0..n as u32).rev().collect()),
        ("three keys", (0..n).map(|_| s.next_u32() % 3).collect()),
    ];
    for (prims, (name, keys)) in all.iter().flat_map(|p| sets.iter().map(move |s| (p, s))) {
        let name = format!("{name}, {} ranking", prims.ranking.name());
        let kb = wisp::SplitBuffer::upload(&low, "keys", &layout, keys).unwrap();
        let idx: Vec<u32> = (0..n as u32).collect();
        let vb = wisp::SplitBuffer::upload(&low, "values", &layout, &idx).unwrap();
        assert!(kb.n_pieces() >= 6 && kb.buffers().len() >= 2);
        let plan = SortPlan::split(prims, &kb, Some(&vb), n as u32, 32).unwrap();
        plan.hist.fill_u32(&low, wisp::twin::POISON);
        let mut enc = low.encoder("sort");
        plan.record(prims, &mut enc);
        low.submit_and_wait(enc).unwrap();
        let gk: Vec<u32> = kb.read(&low, 0, n as u64).unwrap();
        let gv: Vec<u32> = vb.read(&low, 0, n as u64).unwrap();
        let mut want: Vec<(u32, u32)> = keys.iter().copied().zip(0..).collect();
        want.sort_by_key(|&(k, _)| k);
        let got: Vec<(u32, u32)> = gk.iter().copied().zip(gv.iter().copied()).collect();
        assert!(got == want, "{name}: the GPU sort in pieces is not the stable sort");
        // The twin through the same pieces.
        let (mut tk, mut tv) = (keys.clone(), idx.clone());
        radix_sort_pieces(&mut tk, Some(&mut tv), 32, kb.piece_len() as usize);
        assert!(tk == gk && tv == gv, "{name}: twin and GPU differ");
    }
}

#[test]
fn dispatches_past_65535_workgroups_cover_every_item() {
    let Some(g) = common::gpu("dispatches_past_65535_workgroups_cover_every_item") else {
        return;
    };
    use wisp::prims::testing::{rng_fill, rng_fill_gpu, RngParams};
    // Past the per-dimension limit: split over x and y, every item once.
    assert_eq!(wisp::gpu::dispatch_dims(65_535), (65_535, 1));
    assert_eq!(wisp::gpu::dispatch_dims(65_536), (32_768, 2));
    assert_eq!(wisp::gpu::dispatch_dims(200_001), (50_001, 4));
    let n = 65_535 * 256 + 70_001u32; // 65 809 workgroups of 256
    let (h, x, f) = rng_fill_gpu(&g.prims, 4, n).unwrap();
    let (mut ch, mut cx, mut cf) = (vec![0u32; n as usize], vec![0u32; n as usize], vec![0f32; n as usize]);
    rng_fill(&RngParams { seed: 4, n }, &mut ch, &mut cx, &mut cf);
    assert!(h == ch && x == cx, "hashes differ past 65 535 workgroups");
    assert!(f.iter().zip(&cf).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn every_buffer_that_grows_with_the_markers_is_counted() {
    let Some(_) = common::gpu("every_buffer_that_grows_with_the_markers_is_counted") else {
        return;
    };
    // A device of its own: the allocation log is per device, and other tests
    // allocate on the shared one meanwhile.
    let own = GpuContext::headless().unwrap();
    let ctx = &own;
    let build = |m: u64| {
        let before = ctx.allocations().len();
        let sim = Simulation::gpu(&small(m), ctx).unwrap();
        drop(sim);
        let mut by: BTreeMap<String, u64> = BTreeMap::new();
        for (l, b) in &ctx.allocations()[before..] {
            *by.entry(l.clone()).or_default() += b;
        }
        by
    };
    let (n1, n2) = (200_000u64, 600_000u64);
    let (a, b) = (build(n1), build(n2));
    let list = memory::device(&small(n1));
    // Every label: allocated at either size, or declared (a declared buffer
    // never allocated, or one only at the smaller size, is caught too).
    let mut labels: Vec<String> = a.keys().chain(b.keys()).cloned().collect();
    labels.extend(list.iter().map(|p| p.label.to_string()));
    labels.sort();
    labels.dedup();
    for label in &labels {
        let bytes = *b.get(label).unwrap_or(&0);
        let slope = (bytes as f64 - *a.get(label).unwrap_or(&0) as f64) / (n2 - n1) as f64;
        let declared = list.iter().find(|p| p.label == label).map_or(0.0, |p| p.bytes);
        assert!(
            (slope - declared).abs() < 0.01,
            "{label}: grows by {slope} bytes a marker, `wisp plan` counts {declared}"
        );
    }
    let measured: f64 = b
        .iter()
        .map(|(l, &v)| (v as f64 - *a.get(l).unwrap_or(&0) as f64) / (n2 - n1) as f64)
        .sum();
    assert!((measured - memory::per_marker(&list)).abs() < 0.02, "{measured}");
    // The simulation keeps no occluder counts: 4 bytes a marker the next frame does not need.
    assert!(!b.contains_key("render.occluders"));
}

#[test]
fn ten_million_rendered_markers_run_on_lavapipe_and_the_twin() {
    let Some(g) = common::gpu("ten_million_rendered_markers_run_on_lavapipe_and_the_twin") else {
        return;
    };
    // A smaller picture keeps the twin's rasteriser (CI's cost) down; the
    // markers are the point.
    let n = 10_000_000u64;
    let sc = scene(n, &[("width = 640", "width = 320"), ("height = 480", "height = 240")]);
    let t0 = Instant::now();
    let mut a = Simulation::gpu(&sc, &g.ctx).unwrap();
    {
        let v = a.view().unwrap();
        let pos = v.markers.positions;
        if n * 16 > g.ctx.max_binding() {
            assert!(pos.n_pieces() >= 2, "positions beyond one binding are cut");
        }
        assert_eq!(pos.len(), n);
    }
    for _ in 0..2 {
        a.step().unwrap();
    }
    let sa = a.stats().unwrap();
    let ma = a.markers().unwrap();
    let ia = a.image().unwrap().unwrap();
    drop(a);
    let t1 = Instant::now();
    let mut c = Simulation::cpu(&sc).unwrap();
    for _ in 0..2 {
        c.step().unwrap();
    }
    let sc_ = c.stats().unwrap();
    let ic = c.image().unwrap().unwrap();
    let mc = c.markers().unwrap();
    eprintln!(
        "10M markers, 2 frames: GPU {:.1} s, CPU twin {:.1} s",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    assert_eq!(ma.len(), n as usize);
    // Dead slots (NaN) must be dead on both, live ones close.
    wisp::twin::assert_close_abs("GPU and twin markers", &ma, &mc, 1e-4);
    assert_eq!(sa.markers, sc_.markers);
    assert_eq!(sa.nan_count, sc_.nan_count);
    let rel = (sa.energy - sc_.energy).abs() / sc_.energy.max(1e-12);
    assert!(rel < 1e-3, "energy GPU {} CPU {}", sa.energy, sc_.energy);
    assert!((sa.inside_fraction - sc_.inside_fraction).abs() < 2e-3);
    let d = ia.mean_abs_diff(&ic);
    assert!(d < 1.0, "GPU and CPU frames differ by {d}/255");
    let lit = ia.rgba.chunks(4).filter(|p| p[0] > 60).count();
    assert!(lit > 2_000, "the frame shows the smoke ({lit} bright pixels)");
}

#[test]
fn a_scene_larger_than_memory_ends_with_a_message_not_a_kill() {
    if !cfg!(target_os = "linux") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("wisp-test-{}-oom", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.toml");
    std::fs::write(&path, scene_text().replace("markers = 200000", "markers = 200000000")).unwrap();
    let gpu = common::gpu("a_scene_larger_than_memory_ends_with_a_message_not_a_kill").is_some();
    let backends: &[&str] = if gpu { &["cpu", "gpu"] } else { &["cpu"] };
    for b in backends {
        // 6 GB of address space (ulimit -v counts KiB).
        let out = std::process::Command::new("bash")
            .arg("-c")
            .arg(format!(
                "ulimit -v 5859375 && exec \"$0\" run \"$1\" --backend {b} --frames 1 --out \"$2\""
            ))
            .arg(env!("CARGO_BIN_EXE_wisp"))
            .arg(&path)
            .arg(dir.join(format!("out-{b}")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{b}: exit status {:?}: {err}", out.status);
        for needle in ["200000000 markers", "markers.pos", "bytes of host memory", "ulimit -v"] {
            assert!(err.contains(needle), "{b}: the message lacks {needle:?}: {err}");
        }
    }
    // 8·10⁷ markers: within what the twin's arrays need (56 bytes a marker,
    // 4.5 GB), past what the parallel path holds while it composites (118):
    // refused by the check of the backend that runs, not killed. `bench`
    // checks before it allocates too.
    std::fs::write(&path, scene_text().replace("markers = 200000", "markers = 80000000")).unwrap();
    let cmds: [&str; 2] = [
        "run \"$1\" --backend cpu --frames 1 --out \"$2\"",
        "bench \"$1\" --markers 8e7 --backend cpu --warmup 0 --frames 1",
    ];
    for cmd in cmds {
        let out = std::process::Command::new("bash")
            .arg("-c")
            .arg(format!("ulimit -v 5859375 && exec \"$0\" {cmd}"))
            .arg(env!("CARGO_BIN_EXE_wisp"))
            .arg(&path)
            .arg(dir.join("out-8e7"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{cmd}: exit status {:?}: {err}", out.status);
        assert!(
            err.contains("parallel CPU path")
                && err.contains("bytes of host memory")
                && err.contains("render.band_sprites"),
            "{cmd}: {err}"
        );
    }
    // wisp plan says it for each backend, and what a checkpoint weighs.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_wisp"))
        .arg("plan")
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for needle in [
        "host memory on --backend cpu (parallel)",
        "host memory on --backend twin",
        "a checkpoint: ",
    ] {
        assert!(text.contains(needle), "plan lacks {needle:?}: {text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_writes_json_rows_with_a_frame_row_per_count_and_backend() {
    let gpu = common::gpu("bench_writes_json_rows_with_a_frame_row_per_count_and_backend").is_some();
    let dir = std::env::temp_dir().join(format!("wisp-test-{}-bench", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("bench.json");
    let backends = if gpu { "gpu,cpu" } else { "cpu" };
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_wisp"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "bench",
            "scenes/sphere.toml",
            "--markers",
            "4e3,1e4",
            "--backend",
            backends,
        ])
        .args(["--warmup", "1", "--frames", "1", "--json", json.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ns/m"), "the table has time per marker: {text}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert!(v["adapter"].is_string());
    let rows = v["rows"].as_array().unwrap();
    for b in backends.split(',') {
        for m in [4000u64, 10_000] {
            let set: Vec<_> = rows
                .iter()
                .filter(|r| r["backend"] == b && r["markers"].as_u64() == Some(m))
                .collect();
            let frames: Vec<_> = set.iter().filter(|r| r["stage"] == "frame").collect();
            assert_eq!(frames.len(), 1, "{b} {m}: one frame row");
            let per_frame: f64 = set
                .iter()
                .filter(|r| r["stage"] != "frame" && r.get("warmup_only").is_none())
                .map(|r| r["ms"].as_f64().unwrap())
                .sum();
            let frame = frames[0]["ms"].as_f64().unwrap();
            assert!(
                frame > 0.0 && (frame - per_frame).abs() < 1e-6 * frame.max(1.0),
                "{b} {m}"
            );
            for stage in ["advect", "depth sort", "composite"] {
                assert!(set.iter().any(|r| r["stage"] == stage), "{b} {m}: no {stage} row");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
