//! The GPU context: bring-your-own device, and errors that come back as errors.

mod common;
use wisp::{twin, GpuContext, Primitives, WispError};

#[test]
fn a_callers_device_with_default_limits_runs_the_primitives() {
    let Some(g) = common::gpu("a_callers_device_with_default_limits_runs_the_primitives") else {
        return;
    };
    // The caller makes its own device the ordinary way; wisp only wraps it.
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default()))
        .or_else(|_| pollster::block_on(wisp::gpu::choose_adapter(&instance)).map_err(|e| e.to_string()))
        .expect("an adapter exists: the shared context found one");
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).unwrap();
    let ctx = GpuContext::from_device(device, queue);
    assert_eq!(ctx.info.name, adapter.get_info().name);
    let prims = Primitives::new(&ctx).unwrap();
    let keys: Vec<u32> = common::u32s(1, 10_000);
    let kb = twin::upload(&ctx, "keys", &keys).unwrap();
    let plan = wisp::prims::sort::SortPlan::new(&prims, &kb, None, keys.len() as u32, 32).unwrap();
    let mut enc = ctx.encoder("caller");
    plan.record(&prims, &mut enc);
    ctx.submit_and_wait(enc).unwrap();
    let mut want = keys.clone();
    want.sort();
    assert_eq!(twin::read::<u32>(&ctx, &kb, keys.len()).unwrap(), want);
    let _ = g;
}

#[test]
fn a_broken_shader_is_an_error_not_a_panic() {
    let Some(g) = common::gpu("a_broken_shader_is_an_error_not_a_panic") else {
        return;
    };
    let bad = "@compute @workgroup_size(64) fn main() { let x: u32 = 1.5; }";
    match g.ctx.compute_pipeline_from_wgsl("bad.wgsl", bad, &[]) {
        Err(WispError::Shader { file, message }) => {
            assert_eq!(file, "bad.wgsl");
            // The compiler's own words: the offending type or value.
            assert!(message.contains("u32") || message.contains("1.5"), "{message}");
        }
        other => panic!("expected a shader error, got {other:?}"),
    }
    // An override that does not exist, on a kernel that does, is an error
    // naming the constant (not a missing file).
    let e = g
        .ctx
        .compute_pipeline("prims/radix_scatter.wgsl", &[("NO_SUCH_CONSTANT", 1.0)])
        .expect_err("an unknown override constant");
    assert!(e.to_string().contains("NO_SUCH_CONSTANT"), "{e}");
}

#[test]
fn oversized_requests_are_refused_with_the_limit() {
    let Some(g) = common::gpu("oversized_requests_are_refused_with_the_limit") else {
        return;
    };
    let e = g.ctx.storage_buffer("huge", u64::MAX / 2).unwrap_err();
    assert!(matches!(e, WispError::TooLarge { .. }), "{e}");
    let small = g.ctx.storage_buffer("small", 64).unwrap();
    let e = wisp::prims::sort::SortPlan::new(&g.prims, &small, None, 1000, 32).unwrap_err();
    assert!(e.to_string().contains("radix sort"), "{e}");
    assert!(wisp::prims::blur::BlurPlan::new(&g.prims, glam::UVec3::splat(8), 17, &small, &small).is_err());
}

#[test]
fn binding_ranges_cover_everything_within_the_limits() {
    let Some(g) = common::gpu("binding_ranges_cover_everything_within_the_limits") else {
        return;
    };
    let ctx = &g.ctx;
    let align = ctx.limits().min_storage_buffer_offset_alignment as u64;
    for (n, size, multiple) in [
        (0u64, 16u64, 1u64),
        (1, 16, 1),
        (20_000_000, 16, 1),
        (1 << 26, 4, 2048),
        (12_345_679, 12, 256),
    ] {
        let r = ctx.binding_ranges(n, size, multiple);
        assert_eq!(r.iter().map(|x| x.1).sum::<u64>(), n);
        let mut at = 0;
        for &(first, len) in &r {
            assert_eq!(first, at);
            assert!(len * size <= ctx.max_binding());
            assert_eq!((first * size) % align, 0, "binding offset alignment");
            assert_eq!(first % multiple, 0);
            at += len;
        }
    }
}

/// A device lost mid-run (here destroyed) gives an error naming what failed,
/// not a panic, from the frame or the stats that follow.
#[test]
fn a_lost_device_is_an_error_not_a_panic() {
    if common::gpu("a_lost_device_is_an_error_not_a_panic").is_none() {
        return;
    }
    let ctx = GpuContext::headless().unwrap();
    let text = r#"
frames = 10
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 16
[[emitter]]
shape = "box"
center = [0.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
markers = 2000
[control]
count = 100
[[target]]
shape = "sphere"
radius = 0.5
"#;
    let sc = wisp::scene::Scene::parse(text, std::path::Path::new("lost.toml")).unwrap();
    let mut sim = wisp::sim::Simulation::gpu(&sc, &ctx).unwrap();
    sim.step().unwrap();
    sim.stats().unwrap();
    ctx.device.destroy();
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let a = sim.step();
        let b = sim.stats();
        a.err().or(b.err())
    }));
    let e = r
        .expect("a lost device must not panic")
        .expect("a lost device went unnoticed");
    // The error says where (the frame's submit, or the stats readback) and
    // that the device was lost, in the words the CLI prints.
    match &e {
        wisp::WispError::Device { context, message } => {
            assert!(
                ["frame parameters", "frame", "stats"].contains(&context.as_str()),
                "{e:?}"
            );
            assert!(message.contains("lost"), "{e:?}");
            assert_eq!(e.to_string(), format!("GPU device error in {context}: {message}"));
        }
        other => panic!("not a device error: {other:?}"),
    }
}

#[test]
fn grids_and_shadow_maps_beyond_the_devices_texture_limits_are_refused_with_the_limit() {
    let Some(_g) = common::gpu("grids_and_shadow_maps_beyond_the_devices_texture_limits_are_refused_with_the_limit")
    else {
        return;
    };
    // The advect kernel reads the velocity grid through a 3-D texture.
    let low = GpuContext::headless_with_limits(|mut l| {
        l.max_texture_dimension_3d = 32;
        l
    })
    .expect("a device with a lowered 3-D texture limit");
    // A small scene of `cells` cells, with `more` appended (a [render] table).
    let scene_with = |cells: u32, more: &str| {
        let text = format!(
            "name = \"t\"\nframes = 1\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = {cells}\n\
             [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\nmarkers = 1000\n\
             [control]\ncount = 100\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n{more}"
        );
        wisp::scene::Scene::parse(&text, std::path::Path::new("t.toml")).unwrap()
    };
    let scene = |cells: u32| scene_with(cells, "");
    let Err(e) = wisp::sim::Simulation::gpu(&scene(40), &low) else {
        panic!("a 40-cell grid on a device of 32-texel 3-D textures was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("max_texture_dimension_3d") && e.contains("32") && e.contains("40"),
        "{e}"
    );
    let mut sim = wisp::sim::Simulation::gpu(&scene(32), &low).unwrap();
    sim.step().unwrap();

    // Occlusion reads the shadow map through a 2-D texture.
    let low = GpuContext::headless_with_limits(|mut l| {
        l.max_texture_dimension_2d = 256;
        l
    })
    .expect("a device with a lowered 2-D texture limit");
    let lit = |res: u32| {
        scene_with(
            16,
            &format!("[render]\nwidth = 64\nheight = 64\nshadow_resolution = {res}\n"),
        )
    };
    let Err(e) = wisp::sim::Simulation::gpu(&lit(512), &low) else {
        panic!("a 512-texel shadow map on a device of 256-texel 2-D textures was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("shadow_resolution") && e.contains("texture limit") && e.contains("256"),
        "{e}"
    );
    let mut sim = wisp::sim::Simulation::gpu(&lit(256), &low).unwrap();
    sim.step().unwrap();
}
