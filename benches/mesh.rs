//! The mesh SDF (pose, tree refit, winding number + distance per cell) on the
//! GPU beside its CPU twin and the brute force (every triangle per cell,
//! timed on a 16³ sub-grid and scaled to the whole grid), for the bunny
//! (3 674 triangles) and the bunny subdivided to 58 784 and 235 136 triangles,
//! on 64³ and 128³ grids.
//!
//! `cargo bench --bench mesh` (choose with `WISP_BENCH_MESH=0,1,2` and `WISP_BENCH_GRIDS=64,128`).

use glam::{Vec3, Vec4};
use std::path::{Path, PathBuf};
use std::time::Instant;
use wisp::mesh::bvh;
use wisp::scene::Scene;
use wisp::sim::params::{FrameParams, SimParams};
use wisp::sim::stages::mesh_targets::{self as mt, MeshGpu, MeshInputs, Pipelines as MeshPipelines};
use wisp::timing::GpuTimer;
use wisp::GpuContext;

/// Midpoint subdivision: every triangle into four (same surface).
fn subdivide(p: &mut Vec<Vec3>, t: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut mids = std::collections::HashMap::new();
    let mut mid = |a: u32, b: u32, p: &mut Vec<Vec3>| -> u32 {
        *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
            p.push((p[a as usize] + p[b as usize]) * 0.5);
            p.len() as u32 - 1
        })
    };
    let mut out = Vec::with_capacity(t.len() * 4);
    for &[a, b, c] in t {
        let (ab, bc, ca) = (mid(a, b, p), mid(b, c, p), mid(c, a, p));
        out.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    out
}

fn write_obj(path: &Path, p: &[Vec3], t: &[[u32; 3]]) {
    let mut s = String::new();
    for v in p {
        s.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
    }
    for f in t {
        s.push_str(&format!("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1));
    }
    std::fs::write(path, s).unwrap();
}

fn scene(mesh: &Path, cells: u32) -> Scene {
    let text = format!(
        r#"
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = {cells}
[[emitter]]
shape = "box"
center = [0.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
markers = 1000
[control]
count = 1000
[[target]]
shape = "mesh"
mesh = "{}"
[[target.keyframe]]
frame = 0
position = [0.0, -0.55, 0.0]
scale = 0.12
"#,
        mesh.display()
    );
    Scene::parse(&text, Path::new("bench.toml")).expect("bench scene")
}

fn best_ms(reps: usize, mut f: impl FnMut() -> f64) -> f64 {
    f();
    (0..reps).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn list(var: &str, default: &str) -> Vec<usize> {
    std::env::var(var)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .map(|s| s.trim().parse().expect("a list of numbers"))
        .collect()
}

fn main() {
    let ctx = GpuContext::headless().unwrap_or_else(|e| {
        eprintln!("mesh bench: {e}");
        std::process::exit(1)
    });
    let software = ctx.info.device_type == wgpu::DeviceType::Cpu;
    let mut timer = if software { None } else { GpuTimer::new(&ctx, 4) };
    println!(
        "adapter: {} ({:?}, {:?}); GPU times: {}",
        ctx.info.name,
        ctx.info.backend,
        ctx.info.device_type,
        if timer.is_some() {
            "timestamps"
        } else {
            "wall clock (submit and wait)"
        }
    );
    let dir = std::env::temp_dir().join(format!("wisp-bench-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/bunny.obj");
    let (mut p, mut t, _) = wisp::mesh::read_obj(&src).unwrap();
    let mut meshes: Vec<(PathBuf, usize)> = vec![(src.clone(), t.len())];
    for level in 1..=3 {
        t = subdivide(&mut p, &t);
        if level >= 2 {
            let path = dir.join(format!("bunny-sub{level}.obj"));
            write_obj(&path, &p, &t);
            meshes.push((path, t.len()));
        }
    }
    let pipes = MeshPipelines::new(&ctx).expect("mesh pipelines");
    println!(
        "{:<10} {:>8} {:>6} {:>10} {:>11} {:>14} {:>9} {:>12}",
        "mesh", "tris", "grid", "GPU ms", "twin ms", "brute ms est.", "twin/GPU", "brute/GPU"
    );
    for &mi in &list("WISP_BENCH_MESH", "0,1,2") {
        let (path, tris) = &meshes[mi];
        for &cells in &list("WISP_BENCH_GRIDS", "64,128") {
            let sc = scene(path, cells as u32);
            let sim = SimParams::from_scene(&sc);
            let fp = FrameParams::from_scene(&sc, 0);
            let m = sc.targets[0].loaded.clone().unwrap();
            let n_cells = sim.grid().n_cells();
            let simu = ctx.uniform("sim", &sim);
            let frameu = ctx.uniform("frame", &fp);
            let sdf = ctx.storage_buffer("sdf", n_cells as u64 * 4).unwrap();
            let tl = ctx.storage_buffer("local", 16 * 1000).unwrap();
            let tw = ctx.storage_buffer("world", 16 * 1000).unwrap();
            let g = MeshGpu::new(
                &ctx,
                &pipes,
                &m,
                &MeshInputs {
                    sim_uniform: &simu,
                    frame_uniform: &frameu,
                    sdf: &sdf,
                    target_local: &tl,
                    target_world: &tw,
                    n_cells: n_cells as u32,
                    n_controls: 1000,
                    cell: sim.grid().cell,
                },
            )
            .unwrap();
            let gpu = best_ms(2, || {
                let mut enc = ctx.encoder("bench");
                match timer.as_mut() {
                    Some(tm) => {
                        tm.span(&mut enc, "sdf", |e| g.record_sdf(&pipes, e, true));
                        tm.finish(&ctx, enc).unwrap()[0].1
                    }
                    None => {
                        let t0 = Instant::now();
                        g.record_sdf(&pipes, &mut enc, true);
                        ctx.submit_and_wait(enc).unwrap();
                        t0.elapsed().as_secs_f64() * 1e3
                    }
                }
            });
            let b = bvh::Bvh::build(&m.mesh.positions, &m.mesh.triangles);
            let keys = m.slots();
            let mp = bvh::MeshParams {
                n_verts: m.mesh.positions.len() as u32,
                rest: 1,
                band: bvh::BAND_CELLS * sim.grid().cell,
                ..Default::default()
            };
            let mut out = vec![0f32; n_cells];
            let twin = best_ms(1, || {
                let t0 = Instant::now();
                let mut posed = vec![Vec4::ZERO; m.mesh.positions.len()];
                mt::mesh_pose(&mp, &fp, &keys, &mut posed);
                let nodes = bvh::refit_all(&b, &posed);
                mt::mesh_sdf(&sim, &mp, &posed, &b.tris, &b.topo, &nodes, &mut out);
                t0.elapsed().as_secs_f64() * 1e3
            });
            // Brute force on a 16³ block at the grid's centre, scaled by cell count.
            let pose = sc.targets[0].pose(0);
            let world: Vec<Vec3> = m.mesh.positions.iter().map(|&v| pose.to_world(v)).collect();
            let gg = sim.grid();
            let sub = wisp::Grid::new(
                gg.cell_centre(gg.dims / 2 - glam::UVec3::splat(8)) - Vec3::splat(gg.cell * 0.5),
                gg.cell,
                glam::UVec3::splat(16),
            )
            .unwrap();
            let t0 = Instant::now();
            let _ = bvh::mesh_sdf_brute(&sub, &world, &m.mesh.triangles);
            let brute = t0.elapsed().as_secs_f64() * 1e3 * n_cells as f64 / sub.n_cells() as f64;
            println!(
                "{:<10} {:>8} {:>5}³ {:>10.1} {:>11.1} {:>14.0} {:>9.1} {:>12.0}",
                path.file_stem().unwrap().to_string_lossy(),
                tris,
                cells,
                gpu,
                twin,
                brute,
                twin / gpu,
                brute / gpu
            );
        }
    }
}
