//! The depth sort (integer depth keys + GPU radix sort) against a CPU sort at
//! 10^5 to 4·10^6 markers, and the whole render (shadow map, occlusion, depth
//! sort, composite) at two shadow-map sizes, GPU beside the CPU twins.
//!
//! `cargo bench --bench render` (sizes: `WISP_BENCH_SIZES=1e5,1e6`).

use glam::Vec4;
use std::path::Path;
use std::time::Instant;
use wisp::scene::Scene;
use wisp::sim::params::{FrameParams, SimParams};
use wisp::sim::stages::render::{self as rd, composite, depth_sort, occlusion, shadow_map};
use wisp::sim::stages::render::{RenderGpu, RenderInputs, RenderParams};
use wisp::timing::GpuTimer;
use wisp::{GpuContext, Primitives};

fn scene(markers: usize, shadow: u32) -> Scene {
    let text = format!(
        r#"
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
[[emitter]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.5
markers = {markers}
[control]
count = 1000
[[target]]
shape = "sphere"
radius = 0.5
[render]
shadow_resolution = {shadow}
"#
    );
    Scene::parse(&text, Path::new("bench.toml")).expect("bench scene")
}

fn best_ms(mut f: impl FnMut() -> f64) -> f64 {
    f();
    (0..3).map(|_| f()).fold(f64::INFINITY, f64::min)
}

fn main() {
    let sizes: Vec<usize> = std::env::var("WISP_BENCH_SIZES")
        .unwrap_or_else(|_| "1e5,1e6,4e6".into())
        .split(',')
        .map(|s| s.trim().parse::<f64>().expect("WISP_BENCH_SIZES: numbers like 1e6") as usize)
        .collect();
    let ctx = GpuContext::headless().unwrap_or_else(|e| {
        eprintln!("render bench: {e}");
        std::process::exit(1)
    });
    let prims = Primitives::new(&ctx).expect("pipelines");
    let pipes = rd::Pipelines::new(&ctx).expect("render pipelines");
    let mut timer = GpuTimer::new(&ctx, 8);
    println!(
        "adapter: {} ({:?}, {:?}); GPU times: {}",
        ctx.info.name,
        ctx.info.backend,
        ctx.info.device_type,
        if timer.is_some() { "timestamps" } else { "wall clock" }
    );
    println!(
        "{:<34} {:>9} {:>10} {:>10} {:>9}",
        "work", "markers", "GPU ms", "CPU ms", "CPU/GPU"
    );
    for &n in &sizes {
        for shadow in [512u32, 2048] {
            let sc = scene(n, shadow);
            let sim = SimParams::from_scene(&sc);
            let fp = FrameParams::from_scene(&sc, 0);
            let rp = RenderParams::from_scene(&sc, sc.render.as_ref().unwrap());
            let mut s = wisp::rng::Stream::new(9, 0);
            let pos: Vec<Vec4> = (0..n)
                .map(|_| Vec4::new(s.range(-0.5, 0.5), s.range(-0.5, 0.5), s.range(-0.5, 0.5), 0.0))
                .collect();
            let simu = ctx.uniform("sim", &sim);
            let frameu = ctx.uniform("frame", &fp);
            let pb = wisp::SplitBuffer::upload(&ctx, "pos", &wisp::Layout::new(&ctx, n as u64).unwrap(), &pos).unwrap();
            let r = RenderGpu::new(
                &ctx,
                &pipes,
                &prims,
                rp,
                &RenderInputs {
                    sim_uniform: &simu,
                    frame_uniform: &frameu,
                    positions: &pb,
                },
            )
            .unwrap();
            let mut gpu = |f: &dyn Fn(&mut wgpu::CommandEncoder)| {
                best_ms(|| {
                    let mut enc = ctx.encoder("bench");
                    match timer.as_mut() {
                        Some(t) => {
                            t.span(&mut enc, "x", |e| f(e));
                            t.finish(&ctx, enc).unwrap()[0].1
                        }
                        None => {
                            let t0 = Instant::now();
                            f(&mut enc);
                            ctx.submit_and_wait(enc).unwrap();
                            t0.elapsed().as_secs_f64() * 1e3
                        }
                    }
                })
            };
            let m = n as u32;
            if shadow == 512 {
                let g = gpu(&|e| r.depth_sort.record(&pipes, &prims, e));
                let c = best_ms(|| {
                    let t0 = Instant::now();
                    let (mut k, mut o) = (vec![0u32; n], vec![0u32; n]);
                    depth_sort::depth_keys(&rp, &pos, &mut k, &mut o);
                    wisp::prims::sort::radix_sort(&mut k, Some(&mut o), 32);
                    t0.elapsed().as_secs_f64() * 1e3
                });
                let std_ms = best_ms(|| {
                    let t0 = Instant::now();
                    let (mut k, mut o) = (vec![0u32; n], vec![0u32; n]);
                    depth_sort::depth_keys(&rp, &pos, &mut k, &mut o);
                    let mut kv: Vec<(u32, u32)> = k.into_iter().zip(o).collect();
                    kv.sort_by_key(|p| p.0);
                    t0.elapsed().as_secs_f64() * 1e3
                });
                println!(
                    "{:<34} {:>9} {:>10.3} {:>10.3} {:>9.2}",
                    "depth sort (CPU: twin radix)",
                    n,
                    g,
                    c,
                    c / g
                );
                println!(
                    "{:<34} {:>9} {:>10} {:>10.3} {:>9.2}",
                    "depth sort (CPU: std stable sort)",
                    n,
                    "-",
                    std_ms,
                    std_ms / g
                );
            }
            let g = gpu(&|e| {
                r.shadow_map.record(&pipes, e);
                r.occlusion.record(&pipes, e);
                r.depth_sort.record(&pipes, &prims, e);
                r.composite.record(&pipes, e, m, None);
            });
            let c = best_ms(|| {
                let t0 = Instant::now();
                let mut shadow_map = vec![0u32; (rp.shadow_res * rp.shadow_res) as usize];
                shadow_map::shadow_map(&sim, &fp, &rp, &pos, &mut shadow_map);
                let (mut occ, mut shade) = (vec![0u32; n], vec![f32::NAN; n]);
                occlusion::occlusion(&sim, &fp, &rp, &pos, &shadow_map, &mut occ, &mut shade);
                let (mut k, mut o) = (vec![0u32; n], vec![0u32; n]);
                depth_sort::depth_keys(&rp, &pos, &mut k, &mut o);
                wisp::prims::sort::radix_sort(&mut k, Some(&mut o), 32);
                std::hint::black_box(composite::composite(&rp, &o, &pos, &shade, n));
                t0.elapsed().as_secs_f64() * 1e3
            });
            println!(
                "{:<34} {:>9} {:>10.3} {:>10.3} {:>9.2}",
                format!("whole render, shadow map {shadow}²"),
                n,
                g,
                c,
                c / g
            );
        }
    }
}
