//! The depth sort (integer depth keys + GPU radix sort) against a CPU sort at
//! 10^5 to 4·10^6 markers, and the whole render (shadow map, occlusion, depth
//! sort, composite) at two shadow-map sizes, GPU beside the CPU twins; and
//! `SmokeRenderer` drawing a simulation into an app's 640×480 pass with a
//! depth buffer (the sort for the app's camera, the gather and the draw: what
//! each redraw costs; the shadows are the simulation's).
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
                    colors: None,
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
                std::hint::black_box(composite::composite(&rp, &o, &pos, &shade, None, n));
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
            if shadow == 512 {
                let g = app_pass(&ctx, &sc, &mut timer);
                println!(
                    "{:<34} {:>9} {:>10.3} {:>10} {:>9}",
                    "SmokeRenderer redraw, 640x480", n, g, "-", "-"
                );
            }
        }
    }
}

/// One frame of `sc` simulated, then the best of several redraws through
/// `SmokeRenderer` (prepare: sort for the app's camera and gather; draw into a
/// 640×480 pass with a depth buffer).
fn app_pass(ctx: &GpuContext, sc: &Scene, timer: &mut Option<GpuTimer>) -> f64 {
    use wisp::renderer::SmokeCamera;
    let (w, h) = (640u32, 480u32);
    let mut sim = wisp::Simulation::gpu(sc, ctx).expect("simulation");
    sim.step().expect("a frame");
    let target = wisp::SmokeTarget::new(wgpu::TextureFormat::Rgba8Unorm, Some(wgpu::TextureFormat::Depth32Float));
    let mut smoke = wisp::SmokeRenderer::new(ctx, target).expect("renderer");
    let tex = |format| {
        ctx.device
            .create_texture(&wgpu::TextureDescriptor {
                label: Some("bench.target"),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            })
            .create_view(&Default::default())
    };
    let (color, depth) = (tex(target.color), tex(wgpu::TextureFormat::Depth32Float));
    let view = glam::Mat4::look_at_rh(glam::Vec3::new(0.0, 0.3, 2.7), glam::Vec3::ZERO, glam::Vec3::Y);
    let proj = glam::Mat4::perspective_rh(40f32.to_radians(), w as f32 / h as f32, 0.01, 100.0);
    let cam = SmokeCamera::new(view, proj, glam::UVec2::new(w, h));
    let mut record = |enc: &mut wgpu::CommandEncoder| {
        smoke.prepare(&sim, enc, &cam).expect("prepare");
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("bench.pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        smoke.draw(&mut pass);
    };
    let mut best = f64::INFINITY;
    for i in 0..4 {
        let mut enc = ctx.encoder("bench.app");
        let ms = match timer.as_mut() {
            Some(t) => {
                t.span(&mut enc, "x", |e| record(e));
                t.finish(ctx, enc).expect("timestamps")[0].1
            }
            None => {
                let t0 = Instant::now();
                record(&mut enc);
                ctx.submit_and_wait(enc).expect("submit");
                t0.elapsed().as_secs_f64() * 1e3
            }
        };
        // The first includes the renderer's buffers and the simulation's
        // shadows being taken over: not a redraw.
        if i > 0 {
            best = best.min(ms);
        }
    }
    best
}
