//! The embedding API as a wgpu app uses it: frames recorded into the caller's
//! encoder equal frames stepped by wisp, bit for bit; simulations on one
//! device share its pipelines; the view's counts are the stats'; recording
//! many frames before one submit is safe; timing never submits the caller's
//! encoder; compositing into the caller's own view gives wisp's image.

mod common;
use glam::Vec4;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::Simulation;
use wisp::twin;

/// Small, but with every per-frame decision in play: emission at a rate,
/// turbulence, rendering, and a target switch.
const SCENE: &str = r#"
seed = 21
frames = 200
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 24
[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.0, 0.5, 1.0]
markers = 12000
rate = 400
[control]
count = 600
swaps = 2000
[redistribute]
count = 2000
[turbulence]
capacity = 300
radius = 0.15
spawn_darts = 40
[render]
width = 96
height = 64
shadow_resolution = 128
shadow_kernel = 3
[[target]]
shape = "sphere"
radius = 0.4
[[target]]
shape = "torus"
major_radius = 0.45
minor_radius = 0.15
from_frame = 40
"#;

fn scene() -> Scene {
    Scene::parse(SCENE, Path::new("embed-test.toml")).unwrap()
}

fn bits(v: &[Vec4]) -> Vec<[u32; 4]> {
    v.iter().map(|x| x.to_array().map(f32::to_bits)).collect()
}

#[test]
fn frames_recorded_into_one_encoder_equal_stepped_frames_bit_for_bit() {
    let Some(g) = common::gpu("frames_recorded_into_one_encoder_equal_stepped_frames_bit_for_bit") else {
        return;
    };
    let sc = scene();
    // 70 frames: more than any fixed ring of per-frame parameters would hold,
    // and across the target switch at frame 40.
    let n = 70;
    let mut stepped = Simulation::gpu(&sc, &g.ctx).unwrap();
    for _ in 0..n {
        stepped.step().unwrap();
    }
    let mut recorded = Simulation::gpu(&sc, &g.ctx).unwrap();
    let mut enc = g.ctx.encoder("caller");
    for _ in 0..n {
        recorded.record_step(&mut enc).unwrap();
    }
    g.ctx.submit_and_wait(enc).unwrap();
    let (a, b) = (stepped.markers().unwrap(), recorded.markers().unwrap());
    assert_eq!(a.len(), sc.emitted_through(n - 1) as usize);
    assert!(bits(&a) == bits(&b), "marker positions differ");
    let (va, vb) = (stepped.view().unwrap(), recorded.view().unwrap());
    let m = va.markers.capacity as usize;
    let pa: Vec<Vec4> = va.markers.velocities.read(&g.ctx, 0, m as u64).unwrap();
    let pb: Vec<Vec4> = vb.markers.velocities.read(&g.ctx, 0, m as u64).unwrap();
    assert!(bits(&pa) == bits(&pb), "marker velocities differ");
    let (ca, cb) = (stepped.controls().unwrap(), recorded.controls().unwrap());
    assert!(
        bits(&ca.0) == bits(&cb.0) && ca.2 == cb.2,
        "controls or assignment differ"
    );
    assert_eq!(stepped.stats().unwrap(), recorded.stats().unwrap());
    assert_eq!(
        stepped.image().unwrap(),
        recorded.image().unwrap(),
        "rendered frames differ"
    );
}

#[test]
fn a_second_simulation_on_one_device_compiles_no_pipeline() {
    if common::gpu("a_second_simulation_on_one_device_compiles_no_pipeline").is_none() {
        return;
    }
    // A device of this test's own: the other tests here build simulations on
    // the shared one at the same time, and its count would move with them.
    let ctx = wisp::GpuContext::headless().unwrap();
    let sc = scene();
    let _first = Simulation::gpu(&sc, &ctx).unwrap();
    let before = ctx.pipelines_built();
    // The count is real: the first simulation compiled its pipelines.
    assert!(before >= 20, "{before}");
    let _second = Simulation::gpu(&sc, &ctx).unwrap();
    // A different scene that needs no more pipeline groups than the first.
    let mut other = scene();
    other.turbulence = None;
    other.render = None;
    let _third = Simulation::gpu(&other, &ctx).unwrap();
    assert_eq!(ctx.pipelines_built(), before, "pipelines are built once per device");
}

#[test]
fn the_views_counts_are_the_stats_and_its_buffers_hold_the_simulation() {
    let Some(g) = common::gpu("the_views_counts_are_the_stats_and_its_buffers_hold_the_simulation") else {
        return;
    };
    let sc = scene();
    let mut sim = Simulation::gpu(&sc, &g.ctx).unwrap();
    assert_eq!(
        sim.view().unwrap().markers.live,
        0,
        "nothing emitted before the first frame"
    );
    for f in 0..6 {
        sim.step().unwrap();
        let s = sim.stats().unwrap();
        let v = sim.view().unwrap();
        assert_eq!(v.markers.live, s.markers, "frame {f}");
        assert_eq!(v.frames, f + 1);
        let counters: Vec<u32> = twin::read(&g.ctx, v.controls.counters, 4).unwrap();
        assert_eq!(counters[0], s.controls, "frame {f}: live control particles");
        assert_eq!(Some(counters[1]), s.vortices, "frame {f}: live vortices");
        let pos: Vec<Vec4> = v.markers.positions.read(&g.ctx, 0, v.markers.live as u64).unwrap();
        assert!(bits(&pos) == bits(&sim.markers().unwrap()));
        assert!(pos.iter().all(|p| p.is_finite()), "the live prefix is finite");
        let next: Vec<Vec4> = v.markers.positions.read(&g.ctx, 0, v.markers.capacity as u64).unwrap();
        assert!(
            next[v.markers.live as usize..].iter().all(|p| p.x.is_nan()),
            "past it, NaN"
        );
        assert_eq!(v.markers.stride, 16);
        assert_eq!(v.grid, sc.grid());
        assert_eq!(v.velocity.buffer.size(), sc.grid().n_cells() as u64 * 16);
        assert_eq!(v.marker_density.buffer.size(), sc.grid().n_cells() as u64 * 4);
        assert!(v.vortices.is_some() && v.render.is_some());
    }
    assert!(Simulation::cpu(&sc).unwrap().view().is_none());
}

#[test]
fn timing_never_submits_the_callers_encoder() {
    let Some(g) = common::gpu("timing_never_submits_the_callers_encoder") else {
        return;
    };
    let sc = scene();
    let mut sim = Simulation::gpu(&sc, &g.ctx).unwrap();
    sim.set_timed(true);
    let mut enc = g.ctx.encoder("caller");
    sim.record_step(&mut enc).unwrap();
    sim.record_step(&mut enc).unwrap();
    // Nothing ran yet: the markers are still the unemitted NaNs.
    let v = sim.view().unwrap();
    let before: Vec<Vec4> = v.markers.positions.read(&g.ctx, 0, 400).unwrap();
    assert!(before.iter().all(|p| p.x.is_nan()), "record_step submitted work");
    g.ctx.submit_and_wait(enc).unwrap();
    let after: Vec<Vec4> = v.markers.positions.read(&g.ctx, 0, 400).unwrap();
    assert!(
        after.iter().all(|p| p.is_finite()),
        "the caller's submit ran the frames"
    );
    // Timed steps still report their stages: the frame plan's, in order.
    let plan = sim.plan();
    sim.step().unwrap();
    assert_eq!(sim.stats().unwrap().stage_ms.keys(), plan.names());
}

#[test]
fn compositing_into_the_callers_view_gives_wisps_image() {
    let Some(g) = common::gpu("compositing_into_the_callers_view_gives_wisps_image") else {
        return;
    };
    let sc = scene();
    let r = sc.render.clone().unwrap();
    let mut own = Simulation::gpu(&sc, &g.ctx).unwrap();
    let mut theirs = Simulation::gpu(&sc, &g.ctx).unwrap();
    let tex = g.ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("caller target"),
        size: wgpu::Extent3d {
            width: r.width,
            height: r.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wisp::sim::stages::render::FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    theirs.set_render_target(Some(tex.create_view(&Default::default())));
    for _ in 0..3 {
        own.step().unwrap();
        theirs.step().unwrap();
    }
    let want = own.image().unwrap().unwrap();
    let row = (r.width * 4).next_multiple_of(256);
    let buf = g
        .ctx
        .storage_buffer("caller readback", (row * r.height) as u64)
        .unwrap();
    let mut enc = g.ctx.encoder("copy");
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &tex,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(r.height),
            },
        },
        wgpu::Extent3d {
            width: r.width,
            height: r.height,
            depth_or_array_layers: 1,
        },
    );
    g.ctx.submit_and_wait(enc).unwrap();
    let raw: Vec<u8> = twin::read(&g.ctx, &buf, (row * r.height) as usize).unwrap();
    let got: Vec<u8> = (0..r.height as usize)
        .flat_map(|y| raw[y * row as usize..y * row as usize + r.width as usize * 4].to_vec())
        .collect();
    assert!(got == want.rgba, "the caller's view holds wisp's image");
    assert!(want.rgba.chunks(4).any(|p| p[0] > 60), "not blank");
}
