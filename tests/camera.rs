//! What a live view needs of the library: `set_camera` changes the picture
//! and nothing else (frames after it are those of a simulation built with
//! that camera, at its size), a redraw shows a new camera without simulating,
//! and statistics read back without waiting equal the blocking ones.

mod common;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::{Camera, Simulation};

const SCENE: &str = r#"
seed = 5
frames = 50
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 24
[[emitter]]
shape = "box"
center = [0.0, -0.5, 0.0]
size = [1.0, 0.5, 1.0]
markers = 12000
rate = 3000
[control]
count = 600
swaps = 2000
[redistribute]
count = 2000
[turbulence]
capacity = 300
radius = 0.15
spawn_darts = 40
[[target]]
shape = "sphere"
radius = 0.4
[render]
width = 96
height = 64
shadow_resolution = 128
shadow_kernel = 3
camera_position = [0.0, 0.4, 3.4]
camera_look_at = [0.0, 0.0, 0.0]
"#;

fn parse(text: &str) -> Scene {
    Scene::parse(text, Path::new("camera-test.toml")).unwrap()
}

fn base() -> Scene {
    parse(SCENE)
}

/// The same scene seen from elsewhere, at another size.
fn other() -> Scene {
    parse(
        &SCENE
            .replace(
                "width = 96\nheight = 64\n",
                "width = 80\nheight = 72\ncamera_fov = 55.0\n",
            )
            .replace("camera_position = [0.0, 0.4, 3.4]", "camera_position = [2.2, 1.1, 2.0]"),
    )
}

fn camera_of(s: &Scene) -> Camera {
    Camera::of(s.render.as_ref().unwrap())
}

fn steps(sim: &mut Simulation, n: u32) {
    for _ in 0..n {
        sim.step().unwrap();
    }
}

fn bits(v: &[glam::Vec4]) -> Vec<[u32; 4]> {
    v.iter().map(|x| x.to_array().map(f32::to_bits)).collect()
}

/// After `set_camera`, frames equal a simulation built with that camera; the
/// simulation state never depended on it. On both backends.
fn camera_changes_only_the_picture(make: &dyn Fn(&Scene) -> Simulation) {
    let (a_scene, b_scene) = (base(), other());
    let mut a = make(&a_scene);
    let mut b = make(&b_scene);
    assert_eq!(a.camera(), Some(camera_of(&a_scene)));
    steps(&mut a, 3);
    steps(&mut b, 3);
    let (ia, ib) = (a.image().unwrap().unwrap(), b.image().unwrap().unwrap());
    assert_eq!((ia.width, ia.height, ib.width, ib.height), (96, 64, 80, 72));
    a.set_camera(camera_of(&b_scene)).unwrap();
    assert_eq!(a.camera(), Some(camera_of(&b_scene)));
    steps(&mut a, 2);
    steps(&mut b, 2);
    let (ia, ib) = (a.image().unwrap().unwrap(), b.image().unwrap().unwrap());
    assert_eq!((ia.width, ia.height), (80, 72));
    assert!(ia.rgba.iter().any(|&v| v > 40), "a blank picture proves nothing");
    assert_eq!(ia, ib, "frames after set_camera are the other camera's frames");
    assert_eq!(bits(&a.markers().unwrap()), bits(&b.markers().unwrap()));
    assert_eq!(a.stats().unwrap(), b.stats().unwrap());
}

#[test]
fn gpu_set_camera_changes_only_the_picture() {
    let Some(g) = common::gpu("gpu_set_camera_changes_only_the_picture") else {
        return;
    };
    camera_changes_only_the_picture(&|s| Simulation::gpu(s, &g.ctx).unwrap());
}

#[test]
fn cpu_set_camera_changes_only_the_picture() {
    camera_changes_only_the_picture(&|s| Simulation::cpu(s).unwrap());
}

#[test]
fn a_redraw_shows_the_new_camera_without_simulating() {
    let Some(g) = common::gpu("a_redraw_shows_the_new_camera_without_simulating") else {
        return;
    };
    let (a_scene, b_scene) = (base(), other());
    let mut a = Simulation::gpu(&a_scene, &g.ctx).unwrap();
    let mut b = Simulation::gpu(&b_scene, &g.ctx).unwrap();
    // Before any frame there is nothing to draw, and nothing is recorded.
    let mut enc = g.ctx.encoder("test.redraw");
    a.record_redraw(&mut enc).unwrap();
    steps(&mut a, 4);
    steps(&mut b, 4);
    let before = a.image().unwrap().unwrap();
    let markers = bits(&a.markers().unwrap());
    a.set_camera(camera_of(&b_scene)).unwrap();
    a.record_redraw(&mut enc).unwrap();
    g.ctx.submit_and_wait(enc).unwrap();
    let redrawn = a.image().unwrap().unwrap();
    assert_eq!(a.frame(), 4, "a redraw is not a step");
    assert_eq!(bits(&a.markers().unwrap()), markers);
    assert_ne!(redrawn.rgba.len(), before.rgba.len());
    assert_eq!(
        redrawn,
        b.image().unwrap().unwrap(),
        "the last frame, from the new camera"
    );
    // The markers' smoothed shadows were left alone: the next frames still agree.
    steps(&mut a, 2);
    steps(&mut b, 2);
    assert_eq!(a.image().unwrap(), b.image().unwrap());
}

#[test]
fn cpu_redraw_shows_the_new_camera() {
    // record_redraw takes an encoder, so even the CPU path needs a device to
    // be called at all: the usual loud skip without one.
    let Some(g) = common::gpu("cpu_redraw_shows_the_new_camera") else {
        return;
    };
    let (a_scene, b_scene) = (base(), other());
    let mut a = Simulation::cpu(&a_scene).unwrap();
    let mut b = Simulation::cpu(&b_scene).unwrap();
    steps(&mut a, 3);
    steps(&mut b, 3);
    let before = a.image().unwrap();
    a.set_camera(camera_of(&b_scene)).unwrap();
    assert_eq!(a.image().unwrap(), before, "a new camera alone redraws nothing");
    assert_ne!(before, b.image().unwrap(), "the two cameras see different pictures");
    // The CPU twin draws at once (the encoder is only passed through).
    let mut enc = g.ctx.encoder("test.redraw_cpu");
    a.record_redraw(&mut enc).unwrap();
    assert_eq!(a.image().unwrap(), b.image().unwrap());
    assert_eq!(a.frame(), 3, "a redraw is not a step");
}

#[test]
fn bad_cameras_are_refused_and_change_nothing() {
    let s = base();
    let mut sim = Simulation::cpu(&s).unwrap();
    let good = camera_of(&s);
    for (bad, key) in [
        (Camera { fov: 0.0, ..good }, "camera.fov"),
        (Camera { width: 8, ..good }, "camera.width"),
        (
            Camera {
                look_at: good.position,
                ..good
            },
            "camera.look_at",
        ),
        (
            Camera {
                position: glam::Vec3::NAN,
                ..good
            },
            "camera",
        ),
    ] {
        let e = sim.set_camera(bad).unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
        assert_eq!(sim.camera(), Some(good));
    }
    let mut plain = s.clone();
    plain.render = None;
    let mut sim = Simulation::cpu(&plain).unwrap();
    assert_eq!(sim.camera(), None);
    let e = sim.set_camera(good).unwrap_err().to_string();
    assert!(e.contains("[render]"), "{e}");
}

/// Poll until the stats arrive (the device is working; never a hang).
fn poll(sim: &mut Simulation) -> wisp::sim::FrameStats {
    let t0 = std::time::Instant::now();
    loop {
        if let Some(s) = sim.poll_stats() {
            return s.unwrap();
        }
        assert!(t0.elapsed().as_secs() < 60, "stats never arrived");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
}

#[test]
fn stats_read_without_waiting_equal_the_blocking_stats() {
    let Some(g) = common::gpu("stats_read_without_waiting_equal_the_blocking_stats") else {
        return;
    };
    let s = base();
    let mut sim = Simulation::gpu(&s, &g.ctx).unwrap();
    assert!(sim.poll_stats().is_none(), "none asked for");
    for round in 0..3 {
        steps(&mut sim, 2);
        assert!(sim.request_stats().unwrap());
        assert!(!sim.request_stats().unwrap(), "one request at a time");
        let got = poll(&mut sim);
        assert!(sim.poll_stats().is_none(), "collected once");
        let want = sim.stats().unwrap();
        assert_eq!(got, want, "round {round}");
        assert!(got.vortices.is_some() && got.markers > 0);
    }
    // On the CPU twin the stats are ready at once.
    let mut cpu = Simulation::cpu(&s).unwrap();
    steps(&mut cpu, 2);
    assert!(cpu.request_stats().unwrap());
    let got = cpu.poll_stats().unwrap().unwrap();
    assert_eq!(got, cpu.stats().unwrap());
}

#[test]
fn a_bgra_texture_reads_back_as_rgba() {
    use wisp::readback::{Readback, ReadbackData};
    let Some(g) = common::gpu("a_bgra_texture_reads_back_as_rgba") else {
        return;
    };
    let (w, h) = (70u32, 3u32); // rows padded to 256 bytes on the way
    let tex = g.ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("test.bgra"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Bgra8Unorm,
        usage: wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    let bgra: Vec<u8> = (0..w * h * 4).map(|i| (i * 7 % 251) as u8).collect();
    g.ctx.queue.write_texture(
        tex.as_image_copy(),
        &bgra,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(w * 4),
            rows_per_image: Some(h),
        },
        tex.size(),
    );
    let mut enc = g.ctx.encoder("test.readback");
    let rb = Readback::texture(&g.ctx, &mut enc, &tex).unwrap();
    g.ctx.queue.submit([enc.finish()]);
    let ReadbackData::Image(img) = rb.map().wait(&g.ctx).unwrap() else {
        panic!("an image")
    };
    assert_eq!((img.width, img.height), (w, h));
    let want: Vec<u8> = bgra.chunks(4).flat_map(|p| [p[2], p[1], p[0], p[3]]).collect();
    assert_eq!(img.rgba, want);
}
