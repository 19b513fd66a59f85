//! wisp's VDB files read by OpenVDB's own tools — `vdb_print` (Debian's
//! libopenvdb-tools) and the Python bindings (python3-openvdb, through
//! tests/openvdb/read_vdb.py) — never by a reader written here.
//!
//! Without the tools a test says SKIPPED loudly and passes, except under
//! `CI=true`, where it fails: `.ci/run` installs them.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{UVec3, Vec3, Vec4};
use serde_json::Value;
use wisp::vdb::{self, AnyGrid, Compression, GridClass, SparseGrid};
use wisp::Grid;

struct Tools {
    python: String,
}

/// OpenVDB's tools, or None after saying SKIPPED (a failure under CI=true).
fn tools(test: &str) -> Option<Tools> {
    let print_ok = Command::new("vdb_print")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    // Debian's bindings are built for Debian's python, not a pyenv one first on PATH.
    let python = ["/usr/bin/python3", "python3"].into_iter().find(|p| {
        Command::new(p)
            .args([
                "-c",
                "import numpy\ntry:\n import pyopenvdb\nexcept ImportError:\n import openvdb",
            ])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    match (print_ok, python) {
        (true, Some(p)) => Some(Tools { python: p.to_string() }),
        _ => {
            let why = format!(
                "OpenVDB tools not found (vdb_print: {}, python bindings: {}); \
                 apt-get install libopenvdb-tools python3-openvdb",
                if print_ok { "yes" } else { "no" },
                if python.is_some() { "yes" } else { "no" }
            );
            if std::env::var("CI").as_deref() == Ok("true") {
                panic!("{test}: {why} (CI=true: the tools are required)");
            }
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr().lock(), "{test}: SKIPPED ({why})");
            None
        }
    }
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-vdb-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `vdb_print ARGS FILE`: stdout; fails the test if OpenVDB logged an error
/// (vdb_print reports a file it cannot read on stderr and still exits 0).
fn vdb_print(args: &[&str], file: &Path) -> String {
    let out = Command::new("vdb_print").args(args).arg(file).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && err.trim().is_empty(),
        "vdb_print {args:?} {file:?}: {err}"
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// (active voxels, active tiles) of each grid in `vdb_print -l` output.
fn printed_counts(text: &str) -> Vec<(u64, u64)> {
    let num = |key: &str| -> Vec<u64> {
        text.lines()
            .filter_map(|l| l.trim().strip_prefix(key))
            .map(|v| v.trim().replace(',', "").parse().unwrap())
            .collect()
    };
    let v = num("Number of active voxels:");
    let t = num("Number of active tiles:");
    assert_eq!(v.len(), t.len(), "{text}");
    v.into_iter().zip(t).collect()
}

/// The file as pyopenvdb sees it (see tests/openvdb/read_vdb.py).
fn py_read(t: &Tools, file: &Path, mode: &str) -> Value {
    let dir = file.with_extension("py");
    std::fs::create_dir_all(&dir).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/openvdb/read_vdb.py");
    let out = Command::new(&t.python)
        .arg(script)
        .arg(file)
        .arg(&dir)
        .arg(mode)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "read_vdb.py {file:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn grid_named<'a>(desc: &'a Value, name: &str) -> &'a Value {
    desc["grids"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["name"] == name)
        .unwrap_or_else(|| panic!("no grid {name} in {desc}"))
}

fn f32s(path: &Value) -> Vec<f32> {
    let b = std::fs::read(path.as_str().unwrap()).unwrap();
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn ivec(v: &Value) -> [i32; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|k| a[k].as_i64().unwrap() as i32)
}

fn dvec(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|k| a[k].as_f64().unwrap())
}

/// Active voxels as read by `iterOnValues`: (ijk, values).
fn voxels(g: &Value, comps: usize) -> Vec<([i32; 3], Vec<f32>)> {
    let b = std::fs::read(g["file"].as_str().unwrap()).unwrap();
    let w = 12 + 4 * comps;
    assert_eq!(b.len() % w, 0);
    b.chunks_exact(w)
        .map(|r| {
            let i = |k: usize| i32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
            let v = (0..comps)
                .map(|k| f32::from_le_bytes(r[12 + 4 * k..16 + 4 * k].try_into().unwrap()))
                .collect();
            ([i(0), i(1), i(2)], v)
        })
        .collect()
}

/// The dense dump over the active bbox (x slowest, z fastest) as a map ijk → value.
fn dense_values(g: &Value) -> (Vec<f32>, [i32; 3], [i32; 3]) {
    let lo = ivec(&g["bbox"][0]);
    let hi = ivec(&g["bbox"][1]);
    (f32s(&g["file"]), lo, hi)
}

fn dense_at(vals: &[f32], lo: [i32; 3], hi: [i32; 3], ijk: [i32; 3]) -> f32 {
    if (0..3).any(|k| ijk[k] < lo[k] || ijk[k] > hi[k]) {
        return 0.0;
    }
    let n = [0, 1, 2].map(|k| (hi[k] - lo[k] + 1) as usize);
    let l = [0, 1, 2].map(|k| (ijk[k] - lo[k]) as usize);
    vals[(l[0] * n[1] + l[1]) * n[2] + l[2]]
}

/// What every wisp density grid must look like to OpenVDB.
fn check_density_grid(g: &Value, grid: &Grid) {
    assert_eq!(g["value_type"], "float");
    assert_eq!(g["class"], "fog volume");
    assert_eq!(g["background"].as_f64().unwrap(), 0.0);
    assert_eq!(g["transform_type"], "UniformScaleTranslateMap");
    for v in dvec(&g["voxel_size"]) {
        assert_eq!(v, grid.cell as f64);
    }
    let c = grid.cell_centre(UVec3::ZERO);
    let w0 = dvec(&g["world_000"]);
    let w1 = dvec(&g["world_123"]);
    for k in 0..3 {
        assert_eq!(w0[k], c[k] as f64, "voxel (0,0,0) sits at the first cell's centre");
        let want = c[k] as f64 + [1.0, 2.0, 3.0][k] * grid.cell as f64;
        assert!((w1[k] - want).abs() < 1e-12, "{w1:?}");
    }
    assert_eq!(g["meta"]["class"], "fog volume");
    assert_eq!(g["meta"]["is_saved_as_half_float"], false);
    assert_eq!(g["tiles"].as_u64().unwrap_or(0), 0);
}

fn test_grid() -> (Grid, Vec<f32>) {
    // Dims not multiples of 8, an origin off zero, values of every size and zeros.
    let grid = Grid::new(Vec3::new(-1.3, 0.2, 5.0), 0.05, UVec3::new(37, 20, 45)).unwrap();
    let mut s = wisp::rng::Stream::new(7, wisp::rng::stage::TEST);
    let vals = (0..grid.n_cells())
        .map(|i| {
            let c = grid.coord(i).as_vec3();
            let r = (c - Vec3::new(18.0, 9.0, 20.0)).length();
            if r < 9.0 {
                (9.0 - r) * s.range(0.5, 1.5)
            } else if s.next_u32() % 301 == 0 {
                s.range(1e-30, 1e-20)
            } else if s.next_u32() % 401 == 0 {
                -s.range(0.0, 1e6)
            } else {
                0.0
            }
        })
        .collect();
    (grid, vals)
}

#[test]
fn dense_density_reads_back_exactly_in_openvdb() {
    let Some(t) = tools("dense_density_reads_back_exactly_in_openvdb") else {
        return;
    };
    let dir = scratch("dense");
    let (grid, vals) = test_grid();
    let nonzero = vals.iter().filter(|v| **v != 0.0).count() as u64;
    for (c, tag) in [(Compression::None, "none"), (Compression::Zlib, "zlib")] {
        let file = dir.join(format!("{tag}.vdb"));
        vdb::write_density(&file, &grid, &vals, c).unwrap();
        let text = vdb_print(&["-l", "-m"], &file);
        assert!(text.contains("VDB version: 10.0/224"), "{text}");
        assert!(text.contains("Name: density"), "{text}");
        assert!(text.contains("Type: Tree_float_5_4_3"), "{text}");
        assert!(text.contains("class: fog volume"), "{text}");
        assert!(text.contains("Background value: 0\n"), "{text}");
        assert!(text.contains("voxel size: 0.05\n"), "{text}");
        assert_eq!(printed_counts(&text), vec![(nonzero, 0)], "{text}");
        let short = vdb_print(&["-m"], &file);
        assert!(short.contains("density"), "{short}");
        assert!(
            short.contains(&format!(
                "file_compression: {}",
                if tag == "none" {
                    "active values"
                } else {
                    "zip + active values"
                }
            )),
            "{short}"
        );

        let desc = py_read(&t, &file, "dense");
        assert_eq!(desc["file_format"], 224);
        let g = grid_named(&desc, "density");
        check_density_grid(g, &grid);
        assert_eq!(g["active_voxel_count"].as_u64().unwrap(), nonzero);
        assert_eq!(g["active_leaf_voxel_count"].as_u64().unwrap(), nonzero);
        let (dv, lo, hi) = dense_values(g);
        let mut seen_lo = [i32::MAX; 3];
        let mut seen_hi = [i32::MIN; 3];
        for (i, &v) in vals.iter().enumerate() {
            let c = grid.coord(i);
            let ijk = [c.x as i32, c.y as i32, c.z as i32];
            let got = dense_at(&dv, lo, hi, ijk);
            assert_eq!(got.to_bits(), if v == 0.0 { 0 } else { v.to_bits() }, "voxel {ijk:?}");
            if v != 0.0 {
                for k in 0..3 {
                    seen_lo[k] = seen_lo[k].min(ijk[k]);
                    seen_hi[k] = seen_hi[k].max(ijk[k]);
                }
            }
        }
        assert_eq!((lo, hi), (seen_lo, seen_hi), "active bounding box");
    }
    let raw = std::fs::metadata(dir.join("none.vdb")).unwrap().len();
    let zip = std::fs::metadata(dir.join("zlib.vdb")).unwrap().len();
    // Random floats barely compress: zlib is kept only where it is smaller, so
    // it costs at most its 8-byte size field per node.
    assert!(zip <= raw + raw / 100, "zlib {zip} bytes, raw {raw}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn half_float_density_reads_back_rounded_in_openvdb() {
    let Some(t) = tools("half_float_density_reads_back_rounded_in_openvdb") else {
        return;
    };
    let dir = scratch("half");
    let (grid, vals) = test_grid();
    // Within the half range (65504); the tiniest values round to 0 and stay active.
    let vals: Vec<f32> = vals.iter().map(|v| v.clamp(-6e4, 6e4)).collect();
    let nonzero = vals.iter().filter(|v| **v != 0.0).count() as u64;
    for (c, tag) in [(Compression::None, "none"), (Compression::Zlib, "zlib")] {
        let mut g = SparseGrid::from_dense("density", GridClass::FogVolume, &grid, &vals).unwrap();
        g.save_half = true;
        let file = dir.join(format!("{tag}.vdb"));
        vdb::write_file(&file, &[g.into()], c).unwrap();
        let text = vdb_print(&["-l", "-m"], &file);
        assert!(text.contains("is_saved_as_half_float: true"), "{text}");
        assert_eq!(printed_counts(&text), vec![(nonzero, 0)], "{text}");
        let desc = py_read(&t, &file, "dense");
        let gd = grid_named(&desc, "density");
        assert_eq!(gd["active_voxel_count"].as_u64().unwrap(), nonzero);
        let (dv, lo, hi) = dense_values(gd);
        for (i, &v) in vals.iter().enumerate() {
            let p = grid.coord(i);
            let ijk = [p.x as i32, p.y as i32, p.z as i32];
            let want = if v == 0.0 { 0.0 } else { vdb::VoxelValue::to_half(&v) };
            assert_eq!(
                dense_at(&dv, lo, hi, ijk).to_bits(),
                want.to_bits(),
                "voxel {ijk:?} ({v})"
            );
        }
    }
    let full = {
        let file = dir.join("full.vdb");
        vdb::write_density(&file, &grid, &vals, Compression::None).unwrap();
        std::fs::metadata(&file).unwrap().len()
    };
    let half = std::fs::metadata(dir.join("none.vdb")).unwrap().len();
    assert!(half < full, "half {half} bytes, full {full}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sparse_voxels_across_tree_nodes_read_back_exactly() {
    let Some(t) = tools("sparse_voxels_across_tree_nodes_read_back_exactly") else {
        return;
    };
    let dir = scratch("sparse");
    // Voxels in several root children (4096-voxel nodes), lower nodes and
    // leaves, negative coordinates, and explicit zeros (active, value 0).
    let mut s = wisp::rng::Stream::new(9, wisp::rng::stage::TEST);
    let mut want = std::collections::BTreeMap::new();
    let centres = [
        [0, 0, 0],
        [-1, -1, -1],
        [4095, 4096, -4097],
        [127, 128, 129],
        [-9000, 300, 12_345],
        [100_000, -70_000, 7],
    ];
    for c in centres {
        for _ in 0..700 {
            let ijk = [0, 1, 2].map(|k| c[k] + (s.next_u32() % 40) as i32 - 20);
            let v = if s.next_u32() % 9 == 0 { 0.0 } else { s.range(-3.0, 3.0) };
            want.insert(ijk, v);
        }
    }
    for (c, tag) in [(Compression::None, "none"), (Compression::Zlib, "zlib")] {
        let file = dir.join(format!("{tag}.vdb"));
        vdb::write_density_sparse(&file, 0.01, [1.0, -2.0, 3.0], want.iter().map(|(k, v)| (*k, *v)), c).unwrap();
        let text = vdb_print(&["-l"], &file);
        assert_eq!(printed_counts(&text), vec![(want.len() as u64, 0)], "{text}");
        let desc = py_read(&t, &file, "voxels");
        let g = grid_named(&desc, "density");
        assert_eq!(g["tiles"], 0);
        assert_eq!(g["active_voxel_count"].as_u64().unwrap(), want.len() as u64);
        let got: std::collections::BTreeMap<[i32; 3], f32> =
            voxels(g, 1).into_iter().map(|(ijk, v)| (ijk, v[0])).collect();
        assert_eq!(got.len(), want.len());
        for (k, v) in &want {
            assert_eq!(got[k].to_bits(), v.to_bits(), "voxel {k:?}");
        }
        assert_eq!(dvec(&g["world_000"]), [1.0, -2.0, 3.0]);
        let mut lg = SparseGrid::<f32>::new("density", GridClass::FogVolume, 0.01, [0.0; 3]).unwrap();
        for (k, v) in &want {
            lg.set(*k, *v).unwrap();
        }
        assert_eq!(g["leaf_count"].as_u64().unwrap(), lg.leaf_count() as u64);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn density_and_velocity_in_one_file() {
    let Some(t) = tools("density_and_velocity_in_one_file") else {
        return;
    };
    let dir = scratch("two");
    let sim = Grid::cube(-1.0, 2.0, 24).unwrap();
    let vel: Vec<Vec4> = (0..sim.n_cells())
        .map(|i| {
            let p = sim.cell_centre(sim.coord(i));
            if p.length() < 0.7 {
                Vec4::new(-p.y, p.x, 0.25 * p.z, 0.0)
            } else {
                Vec4::ZERO
            }
        })
        .collect();
    let (dgrid, dens) = test_grid();
    let d = SparseGrid::from_dense("density", GridClass::FogVolume, &dgrid, &dens).unwrap();
    let v = wisp::volume::velocity_grid(&sim, &vel).unwrap();
    let file = dir.join("two.vdb");
    vdb::write_file(&file, &[AnyGrid::from(d), v.clone().into()], Compression::Zlib).unwrap();
    let text = vdb_print(&["-l", "-m"], &file);
    assert!(text.contains("Name: density") && text.contains("Name: vel"), "{text}");
    assert!(text.contains("Type: Tree_vec3s_5_4_3"), "{text}");
    assert!(text.contains("Background value: [0, 0, 0]"), "{text}");
    assert_eq!(printed_counts(&text)[1], (v.active_voxel_count(), 0), "{text}");
    let desc = py_read(&t, &file, "voxels");
    check_density_grid(grid_named(&desc, "density"), &dgrid);
    let g = grid_named(&desc, "vel");
    assert_eq!(g["value_type"], "vec3s");
    assert_eq!(g["meta"]["vector_type"], "invariant");
    assert_eq!(dvec(&g["voxel_size"])[0], sim.cell as f64);
    let got = voxels(g, 3);
    assert_eq!(got.len() as u64, v.active_voxel_count());
    for (ijk, val) in got {
        let cell = sim.index(UVec3::new(ijk[0] as u32, ijk[1] as u32, ijk[2] as u32));
        let want = vel[cell].truncate().to_array();
        assert_eq!(val, want, "vel at {ijk:?}");
    }

    // The velocity as half floats too (Vec3H on disk).
    let mut vh = v.clone();
    vh.save_half = true;
    let file = dir.join("vel-half.vdb");
    vdb::write_file(&file, &[vh.into()], Compression::Zlib).unwrap();
    let text = vdb_print(&["-l", "-m"], &file);
    assert!(text.contains("is_saved_as_half_float: true"), "{text}");
    let desc = py_read(&t, &file, "voxels");
    let got = voxels(grid_named(&desc, "vel"), 3);
    assert_eq!(got.len() as u64, v.active_voxel_count());
    for (ijk, val) in got {
        let cell = sim.index(UVec3::new(ijk[0] as u32, ijk[1] as u32, ijk[2] as u32));
        let want = vdb::VoxelValue::to_half(&vel[cell].truncate().to_array());
        assert_eq!(val, want, "half vel at {ijk:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Markers from a PLY written by `--export ply`.
fn ply_markers(path: &Path) -> Vec<Vec4> {
    let b = std::fs::read(path).unwrap();
    wisp::export::read_ply_vertices(&b)
        .unwrap()
        .into_iter()
        .map(|p| Vec4::new(p[0], p[1], p[2], 0.0))
        .collect()
}

fn run_wisp(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_wisp")).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "wisp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Frame `f` of a run: the VDB's density against wisp's own density of the
/// same frame's markers (from the PLY), voxel for voxel; `exact` for the CPU
/// twin, else within the blur's float rounding (GPU).
fn check_frame(t: &Tools, out: &Path, scene: &wisp::scene::Scene, f: u32, exact: bool) -> Value {
    let file = out.join(format!("volumes/{f:05}.vdb"));
    let text = vdb_print(&["-l", "-m"], &file);
    assert!(text.contains("Name: density"), "{text}");
    let desc = py_read(t, &file, "dense");
    let spec = wisp::volume::VolumeSpec::from_scene(scene);
    let g = grid_named(&desc, "density");
    check_density_grid(g, &spec.grid);
    let markers = ply_markers(&out.join(format!("markers/{f:05}.ply")));
    let dense = wisp::volume::density_cpu(&spec.grid, spec.radius, &markers).unwrap();
    let blocks = wisp::volume::ActiveBlocks::from_dense(&spec.grid, &dense).unwrap();
    let want = spec.density_grid(&blocks).unwrap();
    assert_eq!(g["active_voxel_count"].as_u64().unwrap(), want.active_voxel_count());
    let (dv, lo, hi) = dense_values(g);
    let (wlo, whi) = want.active_bbox().unwrap();
    assert_eq!((lo, hi), (wlo, whi), "frame {f}: active bounding box");
    let dims = spec.grid.dims.as_ivec3().to_array();
    assert!(
        (0..3).all(|k| lo[k] >= 0 && hi[k] < dims[k]),
        "frame {f}: active region inside the domain"
    );
    let mut total = 0f64;
    for (ijk, w) in want.active_voxels() {
        let v = dense_at(&dv, lo, hi, ijk);
        assert!(v.is_finite() && v > 0.0, "frame {f}: {v} at {ijk:?}");
        if exact {
            assert_eq!(v.to_bits(), w.to_bits(), "frame {f}: voxel {ijk:?}");
        } else {
            assert!(
                (v - w).abs() <= 1e-5 * w.abs().max(1e-3),
                "frame {f}: voxel {ijk:?}: {v} vs {w}"
            );
        }
        total += v as f64;
    }
    // The scale: Σ density · voxel volume · markers-per-unit = markers in the
    // domain, less what the splat and blur push past its faces.
    let inside = markers
        .iter()
        .filter(|p| {
            let q = p.truncate();
            q.cmpge(spec.grid.origin).all() && q.cmplt(spec.grid.max_corner()).all()
        })
        .count() as f64;
    let counted = total * (spec.grid.cell as f64).powi(3) * spec.unit;
    assert!(
        counted <= inside * 1.0001 && counted >= inside * 0.95,
        "frame {f}: density totals {counted:.1} markers, {inside} inside the domain"
    );
    desc
}

#[test]
fn cli_sphere_frames_read_by_openvdb() {
    let Some(t) = tools("cli_sphere_frames_read_by_openvdb") else {
        return;
    };
    let out = scratch("cli");
    let scene_path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere.toml");
    run_wisp(&[
        "run",
        scene_path,
        "--frames",
        "5",
        "--backend",
        "cpu",
        "--no-render",
        "--no-timing",
        "--export",
        "ply,vdb",
        "--out",
        out.to_str().unwrap(),
    ]);
    let scene = wisp::scene::Scene::load(Path::new(scene_path)).unwrap();
    for f in 0..5 {
        let desc = check_frame(&t, &out, &scene, f, true);
        assert_eq!(desc["grids"].as_array().unwrap().len(), 1, "density only by default");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn cli_finer_export_with_velocity_every_other_frame() {
    let Some(t) = tools("cli_finer_export_with_velocity_every_other_frame") else {
        return;
    };
    let out = scratch("fine");
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/sphere.toml")).unwrap();
    let scene_path = out.join("sphere-fine.toml");
    std::fs::write(
        &scene_path,
        format!("{base}\n[export]\nvdb_cells = 100\nvdb_velocity = true\nvdb_compression = \"none\"\n"),
    )
    .unwrap();
    // The GPU path when there is an adapter (required under WISP_REQUIRE_GPU=1).
    let backend = if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") {
        "gpu"
    } else {
        "auto"
    };
    run_wisp(&[
        "run",
        scene_path.to_str().unwrap(),
        "--frames",
        "4",
        "--backend",
        backend,
        "--no-render",
        "--no-timing",
        "--export",
        "vdb,ply",
        "--every",
        "2",
        "--out",
        out.join("run").to_str().unwrap(),
    ]);
    let run = out.join("run");
    let listed: Vec<String> = {
        let mut v: Vec<String> = std::fs::read_dir(run.join("volumes"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        listed,
        ["00000.vdb", "00002.vdb", "00003.vdb"],
        "every 2nd frame and the last"
    );
    let scene = wisp::scene::Scene::load(&scene_path).unwrap();
    assert_eq!(wisp::volume::export_grid(&scene).dims, UVec3::splat(100));
    for f in [0, 2, 3] {
        let desc = check_frame(&t, &run, &scene, f, false);
        let v = grid_named(&desc, "vel");
        assert_eq!(v["value_type"], "vec3s");
        assert_eq!(dvec(&v["voxel_size"])[0], scene.grid().cell as f64);
        assert!(v["active_voxel_count"].as_u64().unwrap() > 0);
        let dims = scene.grid().dims.as_ivec3().to_array();
        let (lo, hi) = (ivec(&v["bbox"][0]), ivec(&v["bbox"][1]));
        assert!((0..3).all(|k| lo[k] >= 0 && hi[k] < dims[k]));
        assert!(f32s(&v["file"]).iter().all(|x| x.is_finite()));
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// Markers with their colours from a coloured PLY (`red green blue` uchar
/// after `x y z` float; the layout tests/colour.rs reads field by field).
fn ply_colored_markers(path: &Path) -> (Vec<Vec4>, Vec<u32>) {
    let b = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let h = b.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = std::str::from_utf8(&b[..h]).unwrap();
    assert!(header.contains("property uchar red\nproperty uchar green\nproperty uchar blue\nend_header"));
    b[h..]
        .chunks_exact(15)
        .map(|r| {
            let f = |k: usize| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap());
            (
                Vec4::new(f(0), f(1), f(2), 0.0),
                u32::from_le_bytes([r[12], r[13], r[14], 255]),
            )
        })
        .unzip()
}

/// Red smoke on the left, blue on the right, exported with `vdb_color`.
const COLOURED: &str = r#"
seed = 3
frames = 10
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "sphere"
center = [-0.5, 0.0, 0.0]
radius = 0.3
markers = 12000
color = [1.0, 0.0, 0.0]
[[emitter]]
shape = "sphere"
center = [0.5, 0.0, 0.0]
radius = 0.3
markers = 12000
color = [0.0, 0.0, 1.0]
[control]
count = 500
[[target]]
shape = "sphere"
radius = 0.4
[export]
vdb_color = true
"#;

/// `--export vdb` of a coloured scene with `vdb_color`: OpenVDB reads a
/// vec3 grid `color` beside `density`, active exactly where the density is,
/// each channel 0 to 1, red where the red smoke is and blue where the blue
/// is, and voxel for voxel what wisp computes from the frame's PLY (exactly
/// on the CPU, within the blur's rounding on the GPU).
fn coloured_frames_read_by_openvdb(backend: &str, tag: &str) {
    let Some(t) = tools(tag) else {
        return;
    };
    let out = scratch(tag);
    let scene_path = out.join("coloured.toml");
    std::fs::write(&scene_path, COLOURED).unwrap();
    let run = out.join("run");
    run_wisp(&[
        "run",
        scene_path.to_str().unwrap(),
        "--frames",
        "3",
        "--backend",
        backend,
        "--no-render",
        "--no-timing",
        "--export",
        "ply,vdb",
        "--out",
        run.to_str().unwrap(),
    ]);
    let scene = wisp::scene::Scene::load(&scene_path).unwrap();
    let spec = wisp::volume::VolumeSpec::from_scene(&scene);
    assert!(spec.color);
    for f in 0..3 {
        let file = run.join(format!("volumes/{f:05}.vdb"));
        let text = vdb_print(&["-l", "-m"], &file);
        assert!(text.contains("Name: density") && text.contains("Name: color"), "{text}");
        assert!(text.contains("Type: Tree_vec3s_5_4_3"), "{text}");
        let desc = py_read(&t, &file, "voxels");
        let d = grid_named(&desc, "density");
        let c = grid_named(&desc, "color");
        assert_eq!(c["value_type"], "vec3s");
        assert_eq!(c["voxel_size"], d["voxel_size"], "the density's voxels");
        assert_eq!(c["world_000"], d["world_000"]);
        assert_eq!(
            c["active_voxel_count"], d["active_voxel_count"],
            "frame {f}: active where the density is"
        );
        // wisp's own colour grid from the PLY's markers and colours.
        let (m, cols) = ply_colored_markers(&run.join(format!("markers/{f:05}.ply")));
        let blocks = wisp::volume::ActiveBlocks::from_dense(
            &spec.grid,
            &wisp::volume::density_cpu(&spec.grid, spec.radius, &m).unwrap(),
        )
        .unwrap();
        let ch = wisp::volume::color_channels_cpu(&blocks, spec.radius, &m, &cols).unwrap();
        let want = wisp::volume::color_grid(&blocks, &ch, spec.fallback_color, false).unwrap();
        let got = voxels(c, 3);
        assert_eq!(got.len() as u64, want.active_voxel_count(), "frame {f}");
        let (mut red, mut blue) = (0, 0);
        for (ijk, v) in &got {
            assert!(v.iter().all(|x| (0.0..=1.0).contains(x)), "frame {f}: {v:?} at {ijk:?}");
            let w = want
                .get(*ijk)
                .unwrap_or_else(|| panic!("frame {f}: no colour at {ijk:?}"));
            for k in 0..3 {
                if backend == "cpu" {
                    assert_eq!(v[k].to_bits(), w[k].to_bits(), "frame {f}: {ijk:?}");
                } else {
                    assert!((v[k] - w[k]).abs() <= 1e-5, "frame {f}: {ijk:?}: {v:?} vs {w:?}");
                }
            }
            // The domain's left half holds the red smoke, the right the blue.
            let x = spec.grid.cell_centre(UVec3::new(ijk[0] as u32, 0, 0)).x;
            if x < -0.3 {
                assert!(v[0] > 0.9 && v[2] < 0.1, "frame {f}: {v:?} on the red side");
                red += 1;
            } else if x > 0.3 {
                assert!(v[2] > 0.9 && v[0] < 0.1, "frame {f}: {v:?} on the blue side");
                blue += 1;
            }
        }
        assert!(red > 500 && blue > 500, "frame {f}: {red} red, {blue} blue voxels");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn cli_coloured_frames_read_by_openvdb_cpu() {
    coloured_frames_read_by_openvdb("cpu", "colour-cpu");
}

#[test]
fn cli_coloured_frames_read_by_openvdb_gpu() {
    let backend = if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") {
        "gpu"
    } else {
        "auto"
    };
    coloured_frames_read_by_openvdb(backend, "colour-gpu");
}
