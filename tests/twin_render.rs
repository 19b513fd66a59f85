//! Render stages against their CPU twins: shadow map, occlusion and depth sort
//! exactly; compositing within a mean absolute difference of 1/255 per channel.

mod common;
use glam::Vec4;
use std::path::Path;
use wisp::image::Image;
use wisp::scene::Scene;
use wisp::sim::params::*;
use wisp::sim::stages::render::{self as rd, composite, depth_sort, occlusion, shadow_map};
use wisp::sim::stages::render::{RenderGpu, RenderInputs, RenderParams};
use wisp::twin;
use wisp::{Layout, SplitBuffer};

const SCENE: &str = r#"
seed = 3
frames = 10
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.5
markers = 300000
[control]
count = 1000
[[target]]
shape = "sphere"
radius = 0.5
[render]
width = 320
height = 240
camera_position = [0.3, 0.4, 2.6]
light_direction = [-0.6, -1.0, -0.35]
shadow_resolution = 512
shadow_kernel = 5
particle_size = 0.01
opacity = 0.2
"#;

fn setup() -> (Scene, SimParams, FrameParams, RenderParams, Vec<Vec4>) {
    let sc = Scene::parse(SCENE, Path::new("render-test.toml")).unwrap();
    let sim = SimParams::from_scene(&sc);
    let mut fp = FrameParams::from_scene(&sc, 0);
    fp.frame = 5;
    fp.n_emitted = 290_000; // the tail is not emitted yet
    let rp = RenderParams::from_scene(&sc, sc.render.as_ref().unwrap());
    // A dense ball, a sheet, and some markers far outside.
    let mut pos = common::points(1, 200_000, -0.45, 0.45);
    pos.retain(|p| p.truncate().length() < 0.45);
    pos.extend(
        common::points(2, 300_000 - pos.len() - 1000, -0.9, 0.9)
            .into_iter()
            .map(|p| Vec4::new(p.x, -0.6, p.z, 0.0)),
    );
    pos.extend(common::points(3, 1000, -3.0, 3.0));
    pos[10] = Vec4::splat(f32::NAN);
    // Slots not yet emitted are NaN (emitters fill their own ranges).
    for p in &mut pos[fp.n_emitted as usize..] {
        *p = Vec4::splat(f32::NAN);
    }
    (sc, sim, fp, rp, pos)
}

#[test]
fn render_stages_match_twins() {
    let Some(g) = common::gpu("render_stages_match_twins") else {
        return;
    };
    let ctx = &g.ctx;
    let (_sc, sim, fp, rp, pos) = setup();
    let n = pos.len();
    let simu = ctx.uniform("sim", &sim);
    let frameu = ctx.uniform("frame", &fp);
    let pb = SplitBuffer::upload(ctx, "pos", &Layout::new(ctx, n as u64).unwrap(), &pos).unwrap();
    let pipes = rd::Pipelines::new(ctx).unwrap();
    let r = RenderGpu::new(
        ctx,
        &pipes,
        &g.prims,
        rp,
        &RenderInputs {
            sim_uniform: &simu,
            frame_uniform: &frameu,
            positions: &pb,
            colors: None,
        },
    )
    .unwrap();
    let occluders = r
        .occlusion
        .occluders
        .as_ref()
        .expect("RenderGpu::new keeps occluder counts");
    for b in [occluders, &r.depth_sort.keys, &r.depth_sort.order] {
        b.fill_u32(ctx, twin::POISON);
    }
    // Two frames, so the temporal smoothing runs from a previous shade.
    let mut c_shade = vec![f32::NAN; n];
    let mut shadow = vec![0u32; (rp.shadow_res * rp.shadow_res) as usize];
    let mut occ = vec![0u32; n];
    for frame in [5u32, 6] {
        let mut f = fp;
        f.frame = frame;
        twin::write(ctx, &frameu, &wisp::gpu::uniform_bytes(&f));
        let mut enc = ctx.encoder("render");
        r.shadow_map.record(&pipes, &mut enc);
        r.occlusion.record(&pipes, &mut enc);
        ctx.submit_and_wait(enc).unwrap();
        shadow.fill(0);
        shadow_map::shadow_map(&sim, &f, &rp, &pos, &mut shadow);
        occlusion::occlusion(&sim, &f, &rp, &pos, &shadow, &mut occ, &mut c_shade);
        assert_eq!(
            twin::read::<u32>(ctx, &r.shadow_map.shadow, shadow.len()).unwrap(),
            shadow,
            "shadow map, frame {frame}"
        );
    }
    let live = fp.n_emitted as usize;
    let g_occ: Vec<u32> = occluders.read(ctx, 0, n as u64).unwrap();
    // A dead marker (NaN) is skipped by both: the GPU leaves its poison there.
    let want = |i: usize| if pos[i].is_finite() { occ[i] } else { twin::POISON };
    let bad = (0..live).filter(|&i| g_occ[i] != want(i)).count();
    let first = (0..live).find(|&i| g_occ[i] != want(i));
    assert_eq!(bad, 0, "occluder counts differ; first at {first:?}");
    assert!(
        occ.contains(&0) && occ.contains(&25),
        "some markers lit, some fully shadowed"
    );
    let g_shade: Vec<f32> = r.occlusion.shade.read(ctx, 0, n as u64).unwrap();
    twin::assert_close_abs("shade", &g_shade[..live], &c_shade[..live], 1e-6);
    assert!(
        g_shade[live..].iter().all(|s| s.is_nan()),
        "markers not yet emitted keep no shade"
    );

    // Depth keys and the back-to-front sort.
    let mut f = fp;
    f.frame = 6;
    let mut enc = ctx.encoder("sort");
    r.depth_sort.record(&pipes, &g.prims, &mut enc);
    ctx.submit_and_wait(enc).unwrap();
    let (mut keys, mut order) = (vec![0u32; n], vec![0u32; n]);
    depth_sort::depth_keys(&rp, &pos, &mut keys, &mut order);
    wisp::prims::sort::radix_sort(&mut keys, Some(&mut order), 32);
    assert_eq!(
        r.depth_sort.keys.read::<u32>(ctx, 0, n as u64).unwrap(),
        keys,
        "sorted depth keys"
    );
    let g_order: Vec<u32> = r.depth_sort.order.read(ctx, 0, n as u64).unwrap();
    assert_eq!(g_order, order, "back-to-front order");
    // Back to front along the camera's forward axis.
    let fwd = (glam::Vec3::from_array(_sc_look(&_sc)) - glam::Vec3::new(0.3, 0.4, 2.6)).normalize();
    let depth = |i: u32| pos[i as usize].truncate().dot(fwd);
    let drawn: Vec<u32> = order[..live]
        .iter()
        .copied()
        .filter(|&i| pos[i as usize].is_finite())
        .collect();
    assert!(drawn.windows(2).all(|w| depth(w[0]) >= depth(w[1]) - 1e-3));

    // Compositing: GPU rasterisation against the CPU rasteriser.
    let mut enc = ctx.encoder("composite");
    r.composite.record(&pipes, &mut enc, f.n_emitted, None);
    ctx.submit_and_wait(enc).unwrap();
    let gi = r.composite.read_image(ctx).unwrap();
    let ci = Image {
        width: rp.width,
        height: rp.height,
        rgba: composite::composite(&rp, &order, &pos, &g_shade, None, live),
    };
    let diff = gi.mean_abs_diff(&ci);
    assert!(diff < 1.0, "mean absolute difference {diff}/255 per channel");
    let lit = ci.rgba.chunks(4).filter(|p| p[0] > 60).count();
    assert!(lit > 5_000, "the test image is not empty: {lit} bright pixels");
    // A caller's own Rgba8Unorm view gets the same picture.
    let tex = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("caller target"),
        size: wgpu::Extent3d {
            width: rp.width,
            height: rp.height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: rd::FORMAT,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = tex.create_view(&Default::default());
    let mut enc = ctx.encoder("caller composite");
    r.composite.record(&pipes, &mut enc, f.n_emitted, Some(&view));
    let row = (rp.width * 4).next_multiple_of(256);
    let out = ctx.storage_buffer("caller readback", (row * rp.height) as u64).unwrap();
    enc.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &tex,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &out,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(rp.height),
            },
        },
        wgpu::Extent3d {
            width: rp.width,
            height: rp.height,
            depth_or_array_layers: 1,
        },
    );
    ctx.submit_and_wait(enc).unwrap();
    let raw: Vec<u8> = twin::read(ctx, &out, (row * rp.height) as usize).unwrap();
    let caller: Vec<u8> = (0..rp.height as usize)
        .flat_map(|y| raw[y * row as usize..y * row as usize + rp.width as usize * 4].to_vec())
        .collect();
    assert!(
        caller == gi.rgba,
        "compositing into a caller's view gives wisp's own image"
    );
    // PNG round trip.
    let png = gi.png().unwrap();
    let dec = png::Decoder::new(std::io::Cursor::new(png)).read_info().unwrap();
    assert_eq!((dec.info().width, dec.info().height), (rp.width, rp.height));
}

fn _sc_look(sc: &Scene) -> [f32; 3] {
    sc.render.as_ref().unwrap().camera_look_at
}

#[test]
fn image_larger_than_the_adapter_allows_is_an_error_naming_the_key() {
    let Some(g) = common::gpu("image_larger_than_the_adapter_allows_is_an_error_naming_the_key") else {
        return;
    };
    let (_sc, sim, fp, mut rp, pos) = setup();
    rp.width = g.ctx.limits().max_texture_dimension_2d + 1;
    let simu = g.ctx.uniform("sim", &sim);
    let frameu = g.ctx.uniform("frame", &fp);
    let pb = SplitBuffer::upload(&g.ctx, "pos", &Layout::new(&g.ctx, pos.len() as u64).unwrap(), &pos).unwrap();
    let e = RenderGpu::new(
        &g.ctx,
        &rd::Pipelines::new(&g.ctx).unwrap(),
        &g.prims,
        rp,
        &RenderInputs {
            sim_uniform: &simu,
            frame_uniform: &frameu,
            positions: &pb,
            colors: None,
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("render.width"), "{e}");
}

#[test]
fn bad_render_tables_are_refused() {
    let cases = [
        ("shadow_kernel = 4", "render.shadow_kernel", "odd"),
        ("shadow_kernel = 17", "render.shadow_kernel", "odd"),
        ("shadow_resolution = 1000", "render.shadow_resolution", "power of two"),
        ("shadow_resolution = 8192", "render.shadow_resolution", "4096"),
        (
            "camera_look_at = [0.3, 0.4, 2.6]",
            "render.camera_look_at",
            "looks nowhere",
        ),
        (
            "light_direction = [0.0, 0.0, 0.0]",
            "render.light_direction",
            "non-zero",
        ),
        ("width = 100000", "render.width", "8192"),
        ("opacity = 0.0", "render.opacity", "out of range"),
        ("shadow_depth = 3", "shadow_depth", "unknown field"),
    ];
    let base = &SCENE[..SCENE.find("[render]").unwrap()];
    for (line, key, needle) in cases {
        let text = format!("{base}[render]\ncamera_position = [0.3, 0.4, 2.6]\n{line}\n");
        let e = Scene::parse(&text, Path::new("r.toml")).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(needle), "{line}: {e}");
    }
}

/// `render.depth_bits` below 32: the cut keys, the sort on that many bits
/// (fewer passes) and the order equal the twin's and the parallel CPU path's;
/// the order is back to front up to the key's depth step, and dead markers
/// still sort last.
#[test]
fn depth_sort_on_fewer_bits_matches_twin() {
    let Some(g) = common::gpu("depth_sort_on_fewer_bits_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let (sc, sim, fp, mut rp, pos) = setup();
    let n = pos.len();
    let live = fp.n_emitted as usize;
    let simu = ctx.uniform("sim", &sim);
    let frameu = ctx.uniform("frame", &fp);
    let pb = SplitBuffer::upload(ctx, "pos", &Layout::new(ctx, n as u64).unwrap(), &pos).unwrap();
    let pipes = rd::Pipelines::new(ctx).unwrap();
    let g_ = sc.grid();
    let radius = (g_.max_corner() - g_.origin).length() * 0.5;
    let fwd = (glam::Vec3::from_array(_sc_look(&sc)) - glam::Vec3::new(0.3, 0.4, 2.6)).normalize();
    for bits in [8u32, 12, 20] {
        rp.depth_bits = bits;
        let r = RenderGpu::new(
            ctx,
            &pipes,
            &g.prims,
            rp,
            &RenderInputs {
                sim_uniform: &simu,
                frame_uniform: &frameu,
                positions: &pb,
                colors: None,
            },
        )
        .unwrap();
        r.depth_sort.keys.fill_u32(ctx, twin::POISON);
        r.depth_sort.order.fill_u32(ctx, twin::POISON);
        let mut enc = ctx.encoder("sort");
        r.depth_sort.record(&pipes, &g.prims, &mut enc);
        ctx.submit_and_wait(enc).unwrap();
        let (mut keys, mut order) = (vec![0u32; n], vec![0u32; n]);
        depth_sort::depth_keys(&rp, &pos, &mut keys, &mut order);
        assert!(
            keys.iter().all(|&k| k == u32::MAX || k < (1 << bits) - 1),
            "{bits}-bit keys"
        );
        let (mut pk, mut po) = (keys.clone(), order.clone());
        wisp::prims::sort::radix_sort(&mut keys, Some(&mut order), bits);
        wisp::prims::sort::sort_indexed_par(&mut pk, &mut po);
        assert_eq!(po, order, "{bits} bits: parallel CPU order");
        assert_eq!(
            r.depth_sort.keys.read::<u32>(ctx, 0, n as u64).unwrap(),
            keys,
            "{bits} bits: the GPU's cut keys, sorted"
        );
        let g_order: Vec<u32> = r.depth_sort.order.read(ctx, 0, n as u64).unwrap();
        assert_eq!(g_order, order, "{bits} bits: back-to-front order");
        // Back to front, to within one key step (R 2^(4 - bits)) and the rounding.
        let step = radius * 2f32.powi(4 - bits as i32);
        let depth = |i: u32| pos[i as usize].truncate().dot(fwd);
        let drawn: Vec<u32> = order[..live]
            .iter()
            .copied()
            .filter(|&i| pos[i as usize].is_finite() && (i as usize) < live)
            .collect();
        assert_eq!(drawn.len(), live - 1, "live markers first (one is NaN)");
        assert!(
            drawn.windows(2).all(|w| depth(w[0]) >= depth(w[1]) - step - 1e-3),
            "{bits} bits"
        );
    }
}
