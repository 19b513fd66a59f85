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

// ---- colliders (src/sim/stages/colliders.rs) ----

mod colliders {
    use super::common::{self, u, w};
    use glam::{UVec4, Vec3, Vec4};
    use std::path::Path;
    use wisp::scene::Scene;
    use wisp::sim::params::FrameParams;
    use wisp::sim::params::SimParams;
    use wisp::sim::stages::colliders::{
        collide, collider_flow, collider_targets, union_sdf, CollideBinds, CollideRange, ColliderFlowBinds,
        ColliderMeshFacesBinds, ColliderMeshPoseBinds, ColliderMeshSdfBinds, ColliderParams, ColliderScene,
        ColliderTargetsBinds, SolidCpu,
    };
    use wisp::twin;

    /// One of each shape, posed, turning and moving, free and stick, and a
    /// deforming mesh (the walking creature lying along x above the others,
    /// its vertex keyframes every 10 frames) carried along.
    const COLLIDERS: &str = r#"
[[collider]]
shape = "mesh"
mesh = "scenes/meshes/creature.obj"
sdf_cells = 40
[[collider.mesh_keyframe]]
frame = 0
file = "scenes/meshes/creature_00.obj"
[[collider.mesh_keyframe]]
frame = 10
file = "scenes/meshes/creature_01.obj"
[[collider.mesh_keyframe]]
frame = 20
file = "scenes/meshes/creature_02.obj"
[[collider.mesh_keyframe]]
frame = 30
file = "scenes/meshes/creature_03.obj"
[[collider.keyframe]]
frame = 0
position = [-0.3, 0.8, 0.4]
rotation = [0.0, 0.0, 90.0]
scale = 0.9
[[collider.keyframe]]
frame = 40
position = [0.1, 0.8, 0.4]
rotation = [0.0, 30.0, 90.0]
scale = 0.9
[[collider]]
shape = "box"
size = [0.05, 1.2, 1.6]
[[collider.keyframe]]
frame = 0
position = [-0.4, 0.0, 0.0]
rotation = [0.0, 20.0, 10.0]
[[collider.keyframe]]
frame = 40
position = [-0.2, 0.1, 0.0]
rotation = [0.0, 40.0, 10.0]
[[collider]]
shape = "sphere"
radius = 0.2
slip = "stick"
[[collider.keyframe]]
frame = 0
position = [0.3, 0.3, 0.0]
scale = 1.0
[[collider.keyframe]]
frame = 40
position = [0.5, -0.2, 0.1]
scale = 1.4
[[collider]]
shape = "torus"
major_radius = 0.25
minor_radius = 0.06
[[collider.keyframe]]
frame = 0
position = [0.3, -0.4, 0.4]
rotation = [70.0, 0.0, 0.0]
[[collider]]
shape = "capsule"
radius = 0.08
half_length = 0.3
[[collider.keyframe]]
frame = 0
position = [0.5, 0.3, -0.5]
rotation = [0.0, 0.0, 60.0]
"#;

    fn scene() -> Scene {
        let text = format!(
            "seed = 12\nframes = 60\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 64\n\
             [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, -0.8]\nsize = [0.3, 0.3, 0.3]\nmarkers = 200000\n\
             [control]\ncount = 1000\n[[target]]\nshape = \"sphere\"\nradius = 0.2\n[[target.keyframe]]\nframe = 0\n\
             position = [-0.7, -0.7, 0.7]\n{COLLIDERS}"
        );
        Scene::parse(&text, Path::new("colliders.toml")).unwrap()
    }

    /// The colliders at `frame` and the mesh lattices built for it by the twin.
    fn colliders_at(sc: &Scene, frame: u32) -> (ColliderParams, Vec<Vec4>) {
        let cs = ColliderScene::of(sc);
        let mut csdf = vec![Vec4::ZERO; cs.lattice_nodes().max(1)];
        for (j, s) in cs.solids.iter().enumerate() {
            SolidCpu::new(s).rebuild(&cs.solid_params(j, frame), &mut csdf);
        }
        (cs.at(frame), csdf)
    }

    /// The deforming mesh's lattice between two keyframes (its distances,
    /// and the surface's displacement over the frame): kernels (pose, the
    /// buried faces, the lattice) against the twin.
    #[test]
    fn collider_mesh_lattice_matches_twin() {
        let Some(g) = common::gpu("collider_mesh_lattice_matches_twin") else {
            return;
        };
        let ctx = &g.ctx;
        let sc = scene();
        let cs = ColliderScene::of(&sc);
        let s = &cs.solids[0];
        let sp = cs.solid_params(0, 14);
        let mut cpu = SolidCpu::new(s);
        let mut c_sdf = vec![Vec4::ZERO; cs.lattice_nodes()];
        cpu.rebuild(&sp, &mut c_sdf);
        let n_verts = sp.counts.x as usize;
        let spu = u(ctx, &sp);
        let keys = twin::upload(ctx, "keys", &cpu.keys).unwrap();
        let posed = twin::upload(ctx, "posed", &vec![Vec4::ZERO; n_verts]).unwrap();
        let prev = twin::upload(ctx, "prev", &vec![Vec4::ZERO; n_verts]).unwrap();
        let pose = ColliderMeshPoseBinds::KERNEL.pipeline(ctx).unwrap();
        ColliderMeshPoseBinds {
            sp: w(&spu),
            keys: w(&keys),
            posed: w(&posed),
            prev: w(&prev),
        }
        .run(ctx, &pose, n_verts)
        .unwrap();
        let gp: Vec<Vec4> = twin::read(ctx, &posed, n_verts).unwrap();
        twin::assert_close("posed vertices", &gp, &cpu.posed, 1.0, 1e-6);
        // The tree's nodes from the twin's refit (mesh_refit has its own twin test).
        let tris = twin::upload(ctx, "tris", &cpu.tris).unwrap();
        let topo = twin::upload(ctx, "topo", &cpu.topo).unwrap();
        let nodes = twin::upload(ctx, "nodes", &cpu.nodes).unwrap();
        let posed = twin::upload(ctx, "posed", &cpu.posed).unwrap();
        let n_tris = cpu.tris.len();
        let faces = twin::upload(ctx, "faces", &vec![[7u32; 4]; n_tris]).unwrap();
        let fp = ColliderMeshFacesBinds::KERNEL.pipeline(ctx).unwrap();
        ColliderMeshFacesBinds {
            sp: w(&spu),
            faces: w(&faces),
            posed: w(&posed),
            tris: w(&tris),
            topo: w(&topo),
            nodes: w(&nodes),
        }
        .run(ctx, &fp, n_tris)
        .unwrap();
        let gf: Vec<[u32; 4]> = twin::read(ctx, &faces, n_tris).unwrap();
        // A face whose side is within rounding of a winding number of ½ may flip.
        let flips = (0..n_tris).filter(|&t| gf[t] != cpu.faces[t]).count();
        let buried = cpu.faces.iter().filter(|f| f[3] == 1).count();
        assert!(flips * 1000 <= n_tris, "{flips} of {n_tris} faces marked differently");
        assert!(
            buried > n_tris / 50,
            "only {buried} of {n_tris} faces buried (the creature's limbs enter its body)"
        );
        let faces = twin::upload(ctx, "faces", &cpu.faces).unwrap();
        let nodes_n = cs.lattice_nodes();
        let out = twin::upload(ctx, "csdf", &vec![Vec4::NAN; nodes_n]).unwrap();
        let sdf = ColliderMeshSdfBinds::KERNEL.pipeline(ctx).unwrap();
        ColliderMeshSdfBinds {
            sp: w(&spu),
            prev: w(&prev),
            posed: w(&posed),
            tris: w(&faces),
            topo: w(&topo),
            nodes: w(&nodes),
            csdf: w(&out),
        }
        .run(ctx, &sdf, nodes_n)
        .unwrap();
        let gs: Vec<Vec4> = twin::read(ctx, &out, nodes_n).unwrap();
        // A node within rounding of two triangles, or of the winding
        // number's ½, may take the other: at most 1 in 10⁴ differs.
        let far = (0..nodes_n)
            .filter(|&i| (gs[i] - c_sdf[i]).abs().max_element() > 1e-4)
            .count();
        assert!(far * 10_000 <= nodes_n, "{far} of {nodes_n} lattice nodes differ");
        let inside = c_sdf.iter().filter(|v| v.x < 0.0).count();
        let moving = c_sdf
            .iter()
            .filter(|v| v.x.abs() < 0.05 && Vec3::new(v.y, v.z, v.w).length() > 0.0)
            .count();
        assert!(
            inside > nodes_n / 100 && moving > nodes_n / 100,
            "{inside} inside, {moving} moving"
        );
    }

    #[test]
    fn collider_flow_matches_twin() {
        let Some(g) = common::gpu("collider_flow_matches_twin") else {
            return;
        };
        let ctx = &g.ctx;
        let sc = scene();
        let sim = SimParams::from_scene(&sc);
        let (cp, csdf) = colliders_at(&sc, 14);
        let p = ColliderFlowBinds::KERNEL.pipeline(ctx).unwrap();
        let cells = sim.grid.n_cells as usize;
        let v0 = common::points(81, cells, -1.0, 1.0);
        let vb = twin::upload(ctx, "v", &v0).unwrap();
        let cb = twin::upload(ctx, "csdf", &csdf).unwrap();
        ColliderFlowBinds {
            cp: w(&u(ctx, &cp)),
            csdf: w(&cb),
            sim: w(&u(ctx, &sim)),
            velocity: w(&vb),
        }
        .run(ctx, &p, cells)
        .unwrap();
        let mut c = v0.clone();
        collider_flow(&cp, &csdf, &sim, &mut c);
        let gv: Vec<Vec4> = twin::read(ctx, &vb, cells).unwrap();
        twin::assert_close("the grid", &gv, &c, 1.0, 1e-5);
        let changed = (0..cells).filter(|&i| c[i] != v0[i]).count();
        assert!(changed > cells / 50, "only {changed} cells slipped");
    }

    #[test]
    fn collide_matches_twin() {
        let Some(g) = common::gpu("collide_matches_twin") else {
            return;
        };
        let ctx = &g.ctx;
        let sc = scene();
        let p = CollideBinds::KERNEL.pipeline(ctx).unwrap();
        let n = 100_000usize;
        // Starts anywhere (some inside), steps up to 0.3 (several cells: some cross a wall).
        let old = common::points(82, n, -0.95, 0.95);
        let step = common::points(83, n, -0.3, 0.3);
        let mut new: Vec<Vec4> = old.iter().zip(&step).map(|(a, b)| *a + *b).collect();
        for q in new.iter_mut().step_by(97) {
            *q = Vec4::NAN;
        }
        let vel = common::points(84, n, -1.0, 1.0);
        // Markers marched on a moving frame, vortices only pushed out.
        for (frame, kind, march) in [(16, 0u32, 1u32), (7, 2, 0)] {
            let (cp, csdf) = colliders_at(&sc, frame);
            let sb = twin::upload(ctx, "csdf", &csdf).unwrap();
            let cr = CollideRange {
                r: UVec4::new(n as u32, kind, march, 0),
            };
            let (ob, pb, vb) = (
                twin::upload(ctx, "old", &old).unwrap(),
                twin::upload(ctx, "pos", &new).unwrap(),
                twin::upload(ctx, "vel", &vel).unwrap(),
            );
            let cb = twin::upload(ctx, "counts", &[0u32; 4]).unwrap();
            CollideBinds {
                cp: w(&u(ctx, &cp)),
                csdf: w(&sb),
                cr: w(&u(ctx, &cr)),
                old: w(&ob),
                positions: w(&pb),
                velocities: w(&vb),
                counts: w(&cb),
            }
            .run(ctx, &p, n)
            .unwrap();
            let (mut c_p, mut c_v, mut c_n) = (new.clone(), vel.clone(), [0u32; 4]);
            collide(&cp, &csdf, &cr, &old, &mut c_p, &mut c_v, &mut c_n);
            let gp: Vec<Vec4> = twin::read(ctx, &pb, n).unwrap();
            let gv: Vec<Vec4> = twin::read(ctx, &vb, n).unwrap();
            let gn: Vec<u32> = twin::read(ctx, &cb, 4).unwrap();
            // A discrete decision (stop or go on, which collider is nearest)
            // may flip on a knife edge where a kernel fuses a multiply-add:
            // allow a handful of particles in 10⁵ to differ.
            let far = |a: &[Vec4], b: &[Vec4], tol: f32| {
                (0..n)
                    .filter(|&i| {
                        let (x, y) = (a[i], b[i]);
                        let both_nan = x.is_nan() && y.is_nan();
                        let close = (x - y).abs().max_element() <= tol;
                        !(both_nan || close)
                    })
                    .count()
            };
            let (fp, fv) = (far(&gp, &c_p, 1e-4), far(&gv, &c_v, 1e-3));
            assert!(
                fp <= n / 20_000 && fv <= n / 20_000,
                "frame {frame}, kind {kind}: {fp} positions, {fv} velocities differ"
            );
            let slot = [0, 2, 3][kind as usize];
            assert!(c_n[slot] > n as u32 / 50, "kind {kind}: only {} contacts", c_n[slot]);
            assert!(
                gn[slot].abs_diff(c_n[slot]) <= (n / 20_000) as u32,
                "counts {gn:?} vs {c_n:?}"
            );
            assert_eq!((gn[1], c_n[1]), (0, 0), "no marker left inside");
            // Nothing the twin left is inside a collider.
            for q in &c_p {
                if q.is_finite() {
                    assert!(union_sdf(&cp, &csdf, q.truncate()).0 >= 0.0);
                }
            }
        }
    }

    #[test]
    fn collider_targets_match_twin() {
        let Some(g) = common::gpu("collider_targets_match_twin") else {
            return;
        };
        let ctx = &g.ctx;
        let sc = scene();
        let sim = SimParams::from_scene(&sc);
        let fp = FrameParams::from_scene(&sc, 0);
        let (cp, csdf) = colliders_at(&sc, 0);
        let sb = twin::upload(ctx, "csdf", &csdf).unwrap();
        let p = ColliderTargetsBinds::KERNEL.pipeline(ctx).unwrap();
        let n = sim.n_controls as usize;
        let local = common::points(85, n, -1.0, 1.0);
        let world = common::points(86, n, -0.95, 0.95);
        let (lb, wb) = (
            twin::upload(ctx, "local", &local).unwrap(),
            twin::upload(ctx, "world", &world).unwrap(),
        );
        ColliderTargetsBinds {
            cp: w(&u(ctx, &cp)),
            csdf: w(&sb),
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            target_local: w(&lb),
            target_world: w(&wb),
        }
        .run(ctx, &p, n)
        .unwrap();
        let (mut c_l, mut c_w) = (local.clone(), world.clone());
        collider_targets(&cp, &csdf, &sim, &fp, &mut c_l, &mut c_w);
        let (gl, gw): (Vec<Vec4>, Vec<Vec4>) = (twin::read(ctx, &lb, n).unwrap(), twin::read(ctx, &wb, n).unwrap());
        // The same picks (the hash is exact; a knife-edge inside test may flip a few).
        let differ = (0..n).filter(|&i| gl[i] != c_l[i] || gw[i] != c_w[i]).count();
        assert!(differ <= 2, "{differ} of {n} target particles differ");
        let moved = (0..n).filter(|&i| c_w[i] != world[i]).count();
        assert!(moved > n / 50, "only {moved} replaced");
        let inside = c_w
            .iter()
            .filter(|q| union_sdf(&cp, &csdf, q.truncate()).0 < 0.0)
            .count();
        assert_eq!(inside, 0);
    }
}
