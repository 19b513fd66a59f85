//! SmokeRenderer against wisp's own compositor: with the scene's camera it
//! draws the picture wisp's composite draws (which is held to its CPU twin in
//! twin_render.rs); drawing a simulation that renders nothing itself (its own
//! shadows) gives the same bytes as one whose shadows the simulation made; the
//! app's depth test decides what is hidden, either depth convention; a
//! left-handed camera sees the mirror image; bad cameras, targets and
//! backends are errors.

mod common;
use glam::{Mat4, UVec2, Vec3};
use wisp::renderer::{ClipDepth, Handedness, SmokeCamera};
use wisp::scene::Scene;
use wisp::sim::Simulation;
use wisp::{GpuContext, SmokeRenderer, SmokeTarget};

const W: u32 = 320;
const H: u32 = 240;
const COLOR: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The shipped torus at a test's size: shadows, smoothing, a tilted target.
fn scene() -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/torus.toml");
    let mut s = Scene::load(&path).unwrap();
    s.emitters[0].markers = 20_000;
    s.control.count = 1500;
    s.redistribute.count = 5000;
    let r = s.render.as_mut().unwrap();
    (r.width, r.height, r.particle_size, r.opacity) = (W, H, 0.012, 0.3);
    s.recheck().unwrap();
    s
}

/// The scene camera as an app would build it (RenderParams::set_camera's matrices).
fn scene_camera(s: &Scene) -> SmokeCamera {
    let r = s.render.as_ref().unwrap();
    let (eye, at) = (Vec3::from_array(r.camera_position), Vec3::from_array(r.camera_look_at));
    let view = Mat4::look_at_rh(eye, at, Vec3::Y);
    let proj = Mat4::perspective_rh(r.camera_fov.to_radians(), W as f32 / H as f32, 0.01, 100.0);
    SmokeCamera::new(view, proj, UVec2::new(W, H))
}

struct Target {
    color: wgpu::Texture,
    depth: wgpu::TextureView,
}

fn target(ctx: &GpuContext) -> Target {
    let make = |format, usage| {
        ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test.target"),
            size: wgpu::Extent3d {
                width: W,
                height: H,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage,
            view_formats: &[],
        })
    };
    let color = make(
        COLOR,
        wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
    );
    let depth = make(DEPTH, wgpu::TextureUsages::RENDER_ATTACHMENT).create_view(&Default::default());
    Target { color, depth }
}

/// One pass: clear to `bg`, depth to `depth_clear` (None: no depth attachment),
/// draw, read back RGB.
fn draw(
    ctx: &GpuContext,
    r: &SmokeRenderer,
    t: &Target,
    mut enc: wgpu::CommandEncoder,
    bg: [f32; 3],
    depth_clear: Option<f32>,
) -> Vec<u8> {
    let view = t.color.create_view(&Default::default());
    {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("test.pass"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: depth_clear.map(|d| wgpu::RenderPassDepthStencilAttachment {
                view: &t.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(d),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        r.draw(&mut pass);
    }
    let rb = wisp::readback::Readback::texture(ctx, &mut enc, &t.color).unwrap();
    ctx.queue.submit(Some(enc.finish()));
    match rb.map().wait(ctx).unwrap() {
        wisp::readback::ReadbackData::Image(img) => rgb(&img),
        _ => unreachable!("a texture reads back as an image"),
    }
}

fn rgb(img: &wisp::image::Image) -> Vec<u8> {
    img.rgba.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect()
}

/// Pixels (of RGB triples) that differ by more than `tol` in any channel.
fn differing(a: &[u8], b: &[u8], tol: u8) -> usize {
    assert_eq!(a.len(), b.len());
    a.chunks(3)
        .zip(b.chunks(3))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > tol))
        .count()
}

fn lit(img: &[u8], bg: &[u8]) -> usize {
    differing(img, &bg.repeat(img.len() / 3), 0)
}

#[test]
fn draws_what_the_compositor_draws() {
    let Some(g) = common::gpu("draws_what_the_compositor_draws") else {
        return;
    };
    let ctx = &g.ctx;
    let s = scene();
    let look = s.render.clone().unwrap();
    let bg = look.background;
    let mut own = Simulation::gpu(&s, ctx).unwrap();
    // The same scene rendering nothing itself: the renderer makes its shadows.
    let mut bare_scene = s.clone();
    bare_scene.render = None;
    let mut bare = Simulation::gpu(&bare_scene, ctx).unwrap();
    let t = SmokeTarget::new(COLOR, Some(DEPTH));
    let mut r_own = SmokeRenderer::new(ctx, t).unwrap();
    let mut r_bare = SmokeRenderer::new(ctx, t).unwrap();
    r_bare.set_look(&bare, &look).unwrap();
    let before = ctx.pipelines_built();
    let _third = SmokeRenderer::new(ctx, t).unwrap();
    assert_eq!(
        ctx.pipelines_built(),
        before,
        "a second renderer for one target set builds no pipeline"
    );
    let cam = scene_camera(&s);
    let tgt = target(ctx);
    let mut last = (Vec::new(), Vec::new());
    for f in 0..6 {
        let mut enc = ctx.encoder("test.frame");
        own.record_step(&mut enc).unwrap();
        bare.record_step(&mut enc).unwrap();
        // Both prepared every frame, so the bare one's shadows are smoothed over
        // the same frames as the simulation's own.
        r_own.prepare(&own, &mut enc, &cam).unwrap();
        r_bare.prepare(&bare, &mut enc, &cam).unwrap();
        ctx.queue.submit(Some(enc.finish()));
        if f == 5 {
            let a = draw(ctx, &r_own, &tgt, ctx.encoder("test.a"), bg, Some(1.0));
            let b = draw(ctx, &r_bare, &tgt, ctx.encoder("test.b"), bg, Some(1.0));
            last = (a, b);
        }
    }
    let (a, b) = last;
    let composite = rgb(&own.image().unwrap().unwrap());
    let bgk: Vec<u8> = bg.iter().map(|c| (c * 255.0).round() as u8).collect();
    let covered = lit(&composite, &bgk);
    assert!(covered > 2000, "the compositor's frame shows smoke ({covered} pixels)");
    // The sprite's pixel radius is computed two ways (the scene's pixel scale,
    // and a projected radius), so a disc's rim may gain or lose a pixel (8 of
    // 8 695 here on lavapipe, none by more than 3 levels).
    let off = differing(&a, &composite, 3);
    assert!(
        off * 1000 < covered,
        "{off} of {covered} smoke pixels differ from wisp's compositor"
    );
    assert_eq!(
        differing(&a, &b, 0),
        0,
        "the renderer's own shadows are the simulation's, to the byte"
    );

    // Nothing hides smoke when the depth buffer is at the far plane; all of it
    // when at the near one; the reversed convention the other way round.
    let mut enc = ctx.encoder("test.near");
    r_own.prepare(&own, &mut enc, &cam).unwrap();
    let near = draw(ctx, &r_own, &tgt, enc, bg, Some(0.0));
    assert_eq!(lit(&near, &bgk), 0, "a depth buffer at the near plane hides all smoke");
    let mut rev = SmokeRenderer::new(ctx, t.with_depth_compare(wgpu::CompareFunction::Greater)).unwrap();
    let r = s.render.as_ref().unwrap();
    let rev_cam = SmokeCamera {
        proj: Mat4::perspective_infinite_reverse_rh(r.camera_fov.to_radians(), W as f32 / H as f32, 0.01),
        ..cam
    };
    let mut enc = ctx.encoder("test.rev");
    rev.prepare(&own, &mut enc, &rev_cam).unwrap();
    let far = draw(ctx, &rev, &tgt, enc, bg, Some(0.0));
    assert!(
        differing(&far, &a, 3) * 1000 < covered,
        "reversed Z, far plane: the same picture"
    );
    let mut enc = ctx.encoder("test.rev1");
    rev.prepare(&own, &mut enc, &rev_cam).unwrap();
    assert_eq!(
        lit(&draw(ctx, &rev, &tgt, enc, bg, Some(1.0)), &bgk),
        0,
        "reversed Z, near plane: nothing"
    );

    // A left-handed camera of the same eye sees the mirror image; an OpenGL
    // projection the same picture.
    let rr = s.render.as_ref().unwrap();
    let (eye, at) = (
        Vec3::from_array(rr.camera_position),
        Vec3::from_array(rr.camera_look_at),
    );
    let lh = SmokeCamera {
        view: Mat4::look_at_lh(eye, at, Vec3::Y),
        proj: Mat4::perspective_lh(rr.camera_fov.to_radians(), W as f32 / H as f32, 0.01, 100.0),
        handedness: Handedness::Left,
        ..cam
    };
    let mut enc = ctx.encoder("test.lh");
    r_own.prepare(&own, &mut enc, &lh).unwrap();
    let mirrored = draw(ctx, &r_own, &tgt, enc, bg, Some(1.0));
    let flipped: Vec<u8> = mirrored
        .chunks(W as usize * 3)
        .flat_map(|row| row.chunks(3).rev().flatten().copied().collect::<Vec<u8>>())
        .collect();
    assert!(
        differing(&flipped, &a, 3) * 200 < covered,
        "left-handed: the mirror image"
    );
    let gl = SmokeCamera {
        proj: Mat4::perspective_rh_gl(rr.camera_fov.to_radians(), W as f32 / H as f32, 0.01, 100.0),
        clip_depth: ClipDepth::NegOneToOne,
        ..cam
    };
    let mut enc = ctx.encoder("test.gl");
    r_own.prepare(&own, &mut enc, &gl).unwrap();
    let gl_img = draw(ctx, &r_own, &tgt, enc, bg, Some(1.0));
    assert!(
        differing(&gl_img, &a, 3) * 1000 < covered,
        "an OpenGL projection: the same picture"
    );
}

/// NDC depth (wgpu's 0 to 1) of a point `d` in front of `cam` along its axis.
fn ndc_depth(cam: &SmokeCamera, d: f32) -> f32 {
    let c = cam.proj * glam::Vec4::new(0.0, 0.0, -d, 1.0);
    match cam.clip_depth {
        ClipDepth::ZeroToOne => c.z / c.w,
        ClipDepth::NegOneToOne => 0.5 * (c.z / c.w + 1.0),
    }
}

#[test]
fn other_cameras_depth_planes_and_several_simulations() {
    let Some(g) = common::gpu("other_cameras_depth_planes_and_several_simulations") else {
        return;
    };
    let ctx = &g.ctx;
    let s = scene();
    let bg = s.render.as_ref().unwrap().background;
    let bgk: Vec<u8> = bg.iter().map(|c| (c * 255.0).round() as u8).collect();
    let mut sim = Simulation::gpu(&s, ctx).unwrap();
    let t = SmokeTarget::new(COLOR, Some(DEPTH));
    let mut r = SmokeRenderer::new(ctx, t).unwrap();
    let tgt = target(ctx);
    // Before the first frame there is nothing to draw.
    let cam0 = scene_camera(&s);
    let mut enc = ctx.encoder("test.empty");
    r.prepare(&sim, &mut enc, &cam0).unwrap();
    assert_eq!(
        lit(&draw(ctx, &r, &tgt, enc, bg, Some(1.0)), &bgk),
        0,
        "no frame run, no smoke"
    );
    for _ in 0..6 {
        sim.step().unwrap();
    }

    // A camera from the other side, low: the sort is along its axis, not the
    // scene camera's. wisp's compositor moved to the same camera draws it too.
    let (eye, at) = (Vec3::new(1.9, -0.2, -1.8), Vec3::new(0.1, -0.3, 0.0));
    sim.set_camera(wisp::sim::Camera {
        position: eye,
        look_at: at,
        fov: 45.0,
        width: W,
        height: H,
    })
    .unwrap();
    let mut enc = ctx.encoder("test.redraw");
    sim.record_redraw(&mut enc).unwrap();
    ctx.queue.submit(Some(enc.finish()));
    let composite = rgb(&sim.image().unwrap().unwrap());
    let covered = lit(&composite, &bgk);
    let cam = SmokeCamera::new(
        Mat4::look_at_rh(eye, at, Vec3::Y),
        Mat4::perspective_rh(45f32.to_radians(), W as f32 / H as f32, 0.01, 100.0),
        UVec2::new(W, H),
    );
    let mut enc = ctx.encoder("test.other");
    r.prepare(&sim, &mut enc, &cam).unwrap();
    let other = draw(ctx, &r, &tgt, enc, bg, Some(1.0));
    assert!(covered > 2000, "{covered}");
    let off = differing(&other, &composite, 3);
    assert!(
        off * 1000 < covered,
        "another camera: {off} of {covered} pixels differ from the compositor's"
    );

    // A depth plane through the middle of the cloud hides the far part of it:
    // the same part for the usual depth, an OpenGL projection and reversed Z.
    let markers = sim.markers().unwrap();
    let mid = markers
        .iter()
        .filter(|m| m.is_finite())
        .map(|m| (m.truncate() - eye).dot((at - eye).normalize()))
        .sum::<f32>()
        / markers.iter().filter(|m| m.is_finite()).count() as f32;
    let full = other;
    let plane = |r: &mut SmokeRenderer, cam: &SmokeCamera| {
        let mut enc = ctx.encoder("test.plane");
        r.prepare(&sim, &mut enc, cam).unwrap();
        draw(ctx, r, &tgt, enc, bg, Some(ndc_depth(cam, mid)))
    };
    let half = plane(&mut r, &cam);
    let (shown, hidden) = (lit(&half, &bgk), differing(&half, &full, 0));
    assert!(
        shown * 10 > covered && hidden * 10 > covered,
        "a plane mid-cloud: {shown} shown, {hidden} changed of {covered}"
    );
    let gl = SmokeCamera {
        proj: Mat4::perspective_rh_gl(45f32.to_radians(), W as f32 / H as f32, 0.01, 100.0),
        ..cam
    }
    .with_clip_depth(ClipDepth::NegOneToOne);
    let gl_half = plane(&mut r, &gl);
    assert!(
        differing(&gl_half, &half, 3) * 200 < covered,
        "an OpenGL projection hides the same part"
    );
    let mut rev = SmokeRenderer::new(ctx, t.with_depth_compare(wgpu::CompareFunction::Greater)).unwrap();
    let rev_cam = SmokeCamera {
        proj: Mat4::perspective_infinite_reverse_rh(45f32.to_radians(), W as f32 / H as f32, 0.01),
        ..cam
    };
    let rev_half = plane(&mut rev, &rev_cam);
    assert!(
        differing(&rev_half, &half, 3) * 200 < covered,
        "reversed Z hides the same part"
    );

    // An orthographic camera draws the cloud too.
    let ortho = SmokeCamera {
        proj: Mat4::orthographic_rh(-1.5, 1.5, -1.1, 1.1, 0.01, 10.0),
        ..cam
    };
    let mut enc = ctx.encoder("test.ortho");
    r.prepare(&sim, &mut enc, &ortho).unwrap();
    assert!(
        lit(&draw(ctx, &r, &tgt, enc, bg, Some(1.0)), &bgk) > 2000,
        "an orthographic camera sees the smoke"
    );

    // Two simulations in one pass: the second, emitting at a rate and moved
    // aside, adds its pixels to the first's; a set of one draws one.
    let mut s2 = s.clone();
    s2.emitters[0].rate = 2000;
    s2.emitters[0].center = Some([0.45, -0.5, 0.0]);
    s2.recheck().unwrap();
    let mut b = Simulation::gpu(&s2, ctx).unwrap();
    for _ in 0..3 {
        b.step().unwrap();
    }
    assert!(b.live_markers() < s2.total_markers() as u32);
    let mut enc = ctx.encoder("test.b");
    r.prepare(&b, &mut enc, &cam).unwrap();
    let only_b = draw(ctx, &r, &tgt, enc, bg, Some(1.0));
    let mut enc = ctx.encoder("test.ab");
    r.prepare(&sim, &mut enc, &cam).unwrap();
    r.prepare(&b, &mut enc, &cam).unwrap();
    let both = draw(ctx, &r, &tgt, enc, bg, Some(1.0));
    let lit_b = lit(&only_b, &bgk);
    assert!(
        lit_b > 200 && lit(&both, &bgk) > covered.max(lit_b),
        "both drawn: {} of {covered} + {lit_b}",
        lit(&both, &bgk)
    );
    let mut enc = ctx.encoder("test.a");
    r.prepare(&sim, &mut enc, &cam).unwrap();
    assert_eq!(
        draw(ctx, &r, &tgt, enc, bg, Some(1.0)),
        full,
        "a set of one draws that one"
    );
    // A dropped simulation's buffers go at the next prepare.
    let id = b.id();
    drop(b);
    let mut enc = ctx.encoder("test.drop");
    r.prepare(&sim, &mut enc, &cam).unwrap();
    drop(enc);
    assert!(
        format!("{r:?}").contains("simulations: 1"),
        "{r:?} after dropping simulation {id}"
    );
}

#[test]
fn bad_input_is_an_error() {
    let Some(g) = common::gpu("bad_input_is_an_error") else {
        return;
    };
    let ctx = &g.ctx;
    let s = scene();
    let t = SmokeTarget::new(COLOR, Some(DEPTH));
    let err = |e: wisp::WispError| e.to_string();
    assert!(err(SmokeRenderer::new(ctx, SmokeTarget::new(DEPTH, None)).unwrap_err()).contains("target.color"));
    assert!(err(SmokeRenderer::new(ctx, SmokeTarget::new(COLOR, Some(COLOR))).unwrap_err()).contains("target.depth"));
    assert!(err(SmokeRenderer::new(ctx, t.with_samples(3)).unwrap_err()).contains("target.samples"));
    let mut r = SmokeRenderer::new(ctx, t).unwrap();
    let sim = Simulation::gpu(&s, ctx).unwrap();
    let good = scene_camera(&s);
    for (cam, what) in [
        (
            SmokeCamera {
                view: Mat4::NAN,
                ..good
            },
            "camera",
        ),
        (
            SmokeCamera {
                view: Mat4::ZERO,
                ..good
            },
            "camera",
        ),
        (
            SmokeCamera {
                proj: Mat4::from_diagonal(glam::Vec4::new(f32::INFINITY, 1.0, 1.0, 1.0)),
                ..good
            },
            "camera",
        ),
        (
            SmokeCamera {
                viewport: UVec2::new(0, 10),
                ..good
            },
            "camera.viewport",
        ),
    ] {
        let mut enc = ctx.encoder("test.bad");
        let e = r.prepare(&sim, &mut enc, &cam).unwrap_err().to_string();
        assert!(e.contains(what), "{e}");
    }
    let mut cpu_scene = s.clone();
    cpu_scene.emitters[0].markers = 2000;
    cpu_scene.recheck().unwrap();
    let cpu = Simulation::cpu(&cpu_scene).unwrap();
    let mut enc = ctx.encoder("test.cpu");
    let e = r.prepare(&cpu, &mut enc, &good).unwrap_err().to_string();
    assert!(e.contains("GPU backend"), "{e}");
    let mut look = s.render.clone().unwrap();
    look.opacity = 2.0;
    let e = r.set_look(&sim, &look).unwrap_err().to_string();
    assert!(e.contains("render.opacity"), "{e}");
    assert_eq!(r.bytes_for(&sim), 0);
    let mut enc = ctx.encoder("test.ok");
    r.prepare(&sim, &mut enc, &good).unwrap();
    // Sprites (16), keys and order (8), the sort's scratch: at least 24 a marker.
    assert!(r.bytes_for(&sim) >= 24 * s.total_markers(), "{}", r.bytes_for(&sim));
    r.forget(&sim);
    assert_eq!(r.bytes_for(&sim), 0);
}

/// A coloured scene (two emitters, red and blue): the renderer draws each
/// marker in its colour, the picture wisp's compositor draws, and a
/// simulation without its own `[render]` (the renderer's own shadows) the same
/// bytes.
#[test]
fn draws_coloured_smoke_as_the_compositor_does() {
    let Some(g) = common::gpu("draws_coloured_smoke_as_the_compositor_does") else {
        return;
    };
    let ctx = &g.ctx;
    let mut s = scene();
    let mut blue = s.emitters[0].clone();
    s.emitters[0].markers = 10_000;
    s.emitters[0].color = Some([0.95, 0.1, 0.05]);
    blue.center.as_mut().unwrap()[0] += 0.35;
    blue.markers = 10_000;
    blue.color = Some([0.05, 0.2, 0.95]);
    s.emitters.push(blue);
    s.recheck().unwrap();
    assert!(s.colored());
    let look = s.render.clone().unwrap();
    let bg = look.background;
    let mut own = Simulation::gpu(&s, ctx).unwrap();
    let mut bare_scene = s.clone();
    bare_scene.render = None;
    let mut bare = Simulation::gpu(&bare_scene, ctx).unwrap();
    let t = SmokeTarget::new(COLOR, Some(DEPTH));
    let mut r_own = SmokeRenderer::new(ctx, t).unwrap();
    let mut r_bare = SmokeRenderer::new(ctx, t).unwrap();
    r_bare.set_look(&bare, &look).unwrap();
    let cam = scene_camera(&s);
    let tgt = target(ctx);
    let mut last = (Vec::new(), Vec::new());
    for f in 0..3 {
        let mut enc = ctx.encoder("test.frame");
        own.record_step(&mut enc).unwrap();
        bare.record_step(&mut enc).unwrap();
        r_own.prepare(&own, &mut enc, &cam).unwrap();
        r_bare.prepare(&bare, &mut enc, &cam).unwrap();
        ctx.queue.submit(Some(enc.finish()));
        if f == 2 {
            let a = draw(ctx, &r_own, &tgt, ctx.encoder("test.a"), bg, Some(1.0));
            let b = draw(ctx, &r_bare, &tgt, ctx.encoder("test.b"), bg, Some(1.0));
            last = (a, b);
        }
    }
    let (a, b) = last;
    let composite = rgb(&own.image().unwrap().unwrap());
    let bgk: Vec<u8> = bg.iter().map(|c| (c * 255.0).round() as u8).collect();
    let covered = lit(&composite, &bgk);
    assert!(covered > 2000, "the compositor's frame shows smoke ({covered} pixels)");
    let off = differing(&a, &composite, 3);
    assert!(
        off * 1000 < covered,
        "{off} of {covered} smoke pixels differ from wisp's compositor"
    );
    assert_eq!(differing(&a, &b, 0), 0, "the renderer's own shadows, to the byte");
    // Both colours on screen, each clearly dominant somewhere.
    let (red, blue) = a.chunks(3).fold((0, 0), |(r, b), p| {
        let (pr, pb) = (p[0] as i32, p[2] as i32);
        (r + (pr > pb + 30) as usize, b + (pb > pr + 30) as usize)
    });
    assert!(red > 300 && blue > 300, "{red} red and {blue} blue pixels");
}
