//! The force kernels against their CPU twins on seeded random input at real
//! sizes: the forces on 10⁵ control particles (wind, buoyancy and curl noise,
//! in regions with and without falloff, strengths keyframed), and the curl
//! noise onto a 64³ grid, both as src + noise and accumulated.

mod common;
use common::{u, w};
use glam::Vec4;
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::params::{FrameParams, SimParams};
use wisp::sim::stages::forces::{control_forces, noise_field, ControlForcesBinds, ForceParams, NoiseFieldBinds};
use wisp::twin;

const FORCES: &str = r#"
[[force]]
kind = "wind"
velocity = [1.5, 0.0, -0.5]
drag = 3.0
[force.region]
shape = "box"
center = [0.2, 0.0, 0.0]
size = [1.0, 2.0, 1.0]
falloff = 0.3
[[force]]
kind = "buoyancy"
acceleration = [0.0, 2.0, 0.0]
[force.region]
shape = "sphere"
center = [0.0, -0.3, 0.0]
radius = 0.5
[[force.keyframe]]
frame = 0
strength = 0.0
[[force.keyframe]]
frame = 20
strength = 1.5
[[force]]
kind = "curl_noise"
amplitude = 0.4
scale = 0.3
speed = 0.7
[[force]]
kind = "curl_noise"
amplitude = 0.2
scale = 0.5
speed = 0.0
[force.region]
shape = "sphere"
center = [0.0, 0.2, 0.0]
radius = 0.4
falloff = 0.3
"#;

fn scene(extra: &str) -> Scene {
    let text = format!(
        "seed = 11\nframes = 60\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 64\n\
         [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.8, 1.8, 1.8]\nmarkers = 200000\n\
         [control]\ncount = 100000\n{extra}\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n{FORCES}"
    );
    Scene::parse(&text, Path::new("forces.toml")).unwrap()
}

#[test]
fn control_forces_match_twin() {
    let Some(g) = common::gpu("control_forces_match_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("");
    let sim = SimParams::from_scene(&sc);
    let fg = ForceParams::from_scene(&sc);
    let p = ControlForcesBinds::KERNEL.pipeline(ctx).unwrap();
    let n = sim.n_controls as usize;
    let live = n - 77;
    let cp = common::points(61, n, -0.95, 0.95);
    let cv = common::points(62, n, -1.0, 1.0);
    // Frame 0 (buoyancy off), 10 (ramping up) and 33 (the noise between patterns).
    for frame in [0, 10, 33] {
        let fp = FrameParams::from_scene(&sc, frame);
        let counters = twin::upload(ctx, "counters", &[live as u32, 0, 0, 0]).unwrap();
        let (pb, vb) = (
            twin::upload(ctx, "p", &cp).unwrap(),
            twin::upload(ctx, "v", &cv).unwrap(),
        );
        ControlForcesBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            forces: w(&u(ctx, &fg)),
            counters: w(&counters),
            ctrl_pos: w(&pb),
            ctrl_vel: w(&vb),
        }
        .run(ctx, &p, n)
        .unwrap();
        let (mut c_p, mut c_v) = (cp.clone(), cv.clone());
        control_forces(&sim, &fp, &fg, &[live as u32], &mut c_p, &mut c_v);
        let (gp, gv): (Vec<Vec4>, Vec<Vec4>) = (twin::read(ctx, &pb, n).unwrap(), twin::read(ctx, &vb, n).unwrap());
        twin::assert_close(&format!("frame {frame}: positions"), &gp, &c_p, 1.0, 1e-5);
        twin::assert_close(&format!("frame {frame}: velocities"), &gv, &c_v, 1.0, 1e-5);
        assert!(
            gp[live..] == cp[live..] && gv[live..] == cv[live..],
            "dead particles untouched"
        );
        // The forces did something: the noise moved particles, wind and buoyancy changed velocities.
        let moved = (0..live).filter(|&i| c_p[i] != cp[i]).count();
        let pushed = (0..live).filter(|&i| c_v[i] != cv[i]).count();
        assert!(
            moved > live * 9 / 10 && pushed > live / 4,
            "frame {frame}: {moved} moved, {pushed} pushed"
        );
    }
}

#[test]
fn noise_field_matches_twin() {
    let Some(g) = common::gpu("noise_field_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    // Without turbulence dst = src + noise; with it the noise is added to dst.
    for extra in ["", "[turbulence]\n"] {
        let sc = scene(extra);
        let sim = SimParams::from_scene(&sc);
        let fg = ForceParams::from_scene(&sc);
        assert_eq!(fg.count.z, extra.is_empty() as u32 ^ 1);
        let p = NoiseFieldBinds::KERNEL.pipeline(ctx).unwrap();
        let cells = sim.grid.n_cells as usize;
        assert_eq!(cells, 64 * 64 * 64);
        let src = common::points(71, cells, -0.5, 0.5);
        let dst0 = common::points(72, cells, -0.5, 0.5);
        let fp = FrameParams::from_scene(&sc, 45);
        let (sb, db) = (
            twin::upload(ctx, "src", &src).unwrap(),
            twin::upload(ctx, "dst", &dst0).unwrap(),
        );
        NoiseFieldBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            forces: w(&u(ctx, &fg)),
            src: w(&sb),
            dst: w(&db),
        }
        .run(ctx, &p, cells)
        .unwrap();
        let mut c_d = dst0.clone();
        noise_field(&sim, &fp, &fg, &src, &mut c_d);
        let gd: Vec<Vec4> = twin::read(ctx, &db, cells).unwrap();
        twin::assert_close(&format!("{extra:?}: the grid"), &gd, &c_d, 1.0, 1e-5);
        let base = if extra.is_empty() { &src } else { &dst0 };
        let changed = (0..cells).filter(|&i| (c_d[i] - base[i]).length() > 1e-3).count();
        assert!(
            changed > cells * 9 / 10,
            "{extra:?}: the noise changed only {changed} cells"
        );
    }
}
