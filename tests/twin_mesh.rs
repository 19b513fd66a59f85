//! GPU-vs-CPU tests of the mesh-target kernels (mesh_pose, mesh_refit,
//! mesh_sdf, target_embed, target_paint, target_pose_mesh) on the shipped meshes at the
//! simulation's grid size, and the tree-based SDF against brute force.

mod common;

use common::{u, w};
use glam::{Vec3, Vec4, Vec4Swizzles};
use std::path::Path;
use wisp::mesh::bvh::{self, Bvh, BvhNode, MeshParams};
use wisp::scene::Scene;
use wisp::sim::params::*;
use wisp::sim::stages::mesh_targets::{
    self as mt, EmbedBinds, PaintBinds, PaintPipeline, PoseBinds, PoseMeshBinds, RefitBinds, SdfBinds,
};
use wisp::twin;

fn scene(name: &str) -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name)).unwrap()
}

/// Pose, refit and SDF kernels against their twins, each fed the twin's
/// input so a difference is that kernel's own.
fn sdf_twin(scene_name: &str, frame: u32) {
    let Some(g) = common::gpu(&format!("mesh_sdf_twin({scene_name})")) else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene(scene_name);
    let sim = SimParams::from_scene(&sc);
    let fp = FrameParams::from_scene(&sc, frame);
    let m = sc.targets[sc.target_at(frame)].loaded.clone().expect("a mesh target");
    let b = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let keys = m.slots();
    let nv = m.mesh.positions.len();
    let mp = MeshParams {
        n_verts: nv as u32,
        n_tris: b.tris.len() as u32,
        n_nodes: b.topo.len() as u32,
        rest: 1,
        band: bvh::BAND_CELLS * sim.grid().cell,
        ..Default::default()
    };

    // mesh_pose
    let kb = twin::upload(ctx, "keys", &keys).unwrap();
    let posed = ctx.storage_buffer("posed", nv as u64 * 16).unwrap();
    twin::poison(ctx, &posed);
    let pipes = mt::Pipelines::new(ctx).unwrap();
    PoseBinds {
        mp: w(&u(ctx, &mp)),
        frame: w(&u(ctx, &fp)),
        keys: w(&kb),
        posed: w(&posed),
    }
    .run(ctx, &pipes.pose, nv)
    .unwrap();
    let mut cp = vec![Vec4::ZERO; nv];
    mt::mesh_pose(&mp, &fp, &keys, &mut cp);
    let gp: Vec<Vec4> = twin::read(ctx, &posed, nv).unwrap();
    twin::assert_close_elements(&format!("{scene_name}: posed vertices"), &gp, &cp, 1.0, 1e-6);

    // mesh_refit, level by level from the twin's posed vertices.
    twin::write(ctx, &posed, &cp);
    let tris = twin::upload(ctx, "tris", &b.tris).unwrap();
    let topo = twin::upload(ctx, "topo", &b.topo).unwrap();
    let nodes = ctx
        .storage_buffer("nodes", (b.topo.len() * std::mem::size_of::<BvhNode>()) as u64)
        .unwrap();
    twin::poison(ctx, &nodes);
    let mut cn = vec![BvhNode::default(); b.topo.len()];
    for &(first, count) in b.levels.iter().rev() {
        let lp = MeshParams { first, count, ..mp };
        RefitBinds {
            mp: w(&u(ctx, &lp)),
            posed: w(&posed),
            tris: w(&tris),
            topo: w(&topo),
            nodes: w(&nodes),
        }
        .run(ctx, &pipes.refit, count as usize)
        .unwrap();
        bvh::mesh_refit(&lp, &cp, &b.tris, &b.topo, &mut cn);
    }
    let gn: Vec<BvhNode> = twin::read(ctx, &nodes, b.topo.len()).unwrap();
    let flat = |v: &[BvhNode]| -> Vec<Vec4> {
        v.iter()
            .flat_map(|n| [n.lo, n.hi, n.dipole, n.centre].map(Vec4::from_array))
            .collect()
    };
    twin::assert_close_elements(
        &format!("{scene_name}: refitted nodes"),
        &flat(&gn),
        &flat(&cn),
        1e-3,
        1e-4,
    );

    // mesh_sdf from the twin's nodes.
    twin::write(ctx, &nodes, &cn);
    let cells = sim.grid().n_cells();
    let sdf = ctx.storage_buffer("sdf", cells as u64 * 4).unwrap();
    twin::poison(ctx, &sdf);
    SdfBinds {
        sim: w(&u(ctx, &sim)),
        mp: w(&u(ctx, &mp)),
        posed: w(&posed),
        tris: w(&tris),
        topo: w(&topo),
        nodes: w(&nodes),
        sdf: w(&sdf),
    }
    .run(ctx, &pipes.sdf, cells)
    .unwrap();
    let mut cs = vec![0f32; cells];
    mt::mesh_sdf(&sim, &mp, &cp, &b.tris, &b.topo, &cn, &mut cs);
    let gs: Vec<f32> = twin::read(ctx, &sdf, cells).unwrap();
    let grid = sim.grid();
    let (mut flips, mut inside) = (0, 0);
    for i in 0..cells {
        let q = grid.cell_centre(grid.coord(i));
        let w = bvh::winding(q, &cp, &b.tris, &b.topo, &cn);
        inside += (cs[i] < 0.0) as usize;
        let (a, c) = (gs[i], cs[i]);
        assert!(
            (a.abs() - c.abs()).abs() <= 1e-4 * c.abs().max(grid.cell),
            "{scene_name} cell {i}: |sdf| {a} vs {c}"
        );
        if (a < 0.0) != (c < 0.0) {
            // Only where the winding number is within rounding of 1/2.
            assert!(
                (w - 0.5).abs() < 1e-4,
                "{scene_name} cell {i}: sign differs at winding {w}"
            );
            flips += 1;
        }
    }
    assert!(inside > 1000, "{scene_name}: only {inside} inside cells");
    assert!(flips * 10000 <= cells, "{scene_name}: {flips} sign flips");
}

#[test]
fn mesh_sdf_matches_twin_on_a_scan() {
    sdf_twin("bunny.toml", 40);
}

#[test]
fn mesh_sdf_matches_twin_on_an_open_mesh() {
    sdf_twin("teapot.toml", 0);
}

/// The tree (dipole far field, branch-and-bound distance) against every
/// triangle for every cell, on the open teapot: the same inside away from
/// the surface, the same distance.
#[test]
fn tree_sdf_matches_brute_force() {
    let sc = scene("teapot.toml");
    let m = sc.targets[0].loaded.clone().unwrap();
    let pose = sc.targets[0].pose(0);
    let world: Vec<Vec3> = m.mesh.positions.iter().map(|&p| pose.to_world(p)).collect();
    let grid = wisp::Grid::new(Vec3::splat(-1.0), 2.0 / 40.0, glam::UVec3::splat(40)).unwrap();
    let brute = bvh::mesh_sdf_brute(&grid, &world, &m.mesh.triangles);
    let b = Bvh::build(&world, &m.mesh.triangles);
    let posed: Vec<Vec4> = world.iter().map(|p| p.extend(0.0)).collect();
    let nodes = bvh::refit_all(&b, &posed);
    let mut disagree = 0;
    for (i, &(w, d2)) in brute.iter().enumerate() {
        let q = grid.cell_centre(grid.coord(i));
        let wt = bvh::winding(q, &posed, &b.tris, &b.topo, &nodes);
        let dt = bvh::nearest2(q, f32::INFINITY, &posed, &b.tris, &b.topo, &nodes);
        assert!(
            (dt - d2).abs() <= 1e-5 * d2.max(1e-4),
            "cell {i}: distance² {dt} vs {d2}"
        );
        if (wt > 0.5) != (w > 0.5) && (w - 0.5).abs() > 0.05 {
            disagree += 1;
        }
    }
    assert_eq!(
        disagree, 0,
        "inside differs from the exact winding number away from 1/2"
    );
}

/// target_embed and target_pose_mesh against their twins on the creature:
/// samples inside the rest mesh, embedded, then posed at a keyframe blend.
#[test]
fn embedding_and_deformed_pose_match_twins() {
    let Some(g) = common::gpu("embedding_and_deformed_pose_match_twins") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("creature.toml");
    let sim = SimParams::from_scene(&sc);
    let m = sc.targets[0].loaded.clone().unwrap();
    let t = m.tetrahedralize().unwrap();
    let keys = m.slots();
    let n = sim.n_controls as usize;
    // Samples: random points in the rest mesh's box, kept where the rest mesh's winding number says inside.
    let b = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let rest: Vec<Vec4> = m.mesh.positions.iter().map(|p| p.extend(0.0)).collect();
    let nodes = bvh::refit_all(&b, &rest);
    let (lo, hi) = m.mesh.bounds();
    let mut s = wisp::rng::Stream::new(5, wisp::rng::stage::TEST);
    let mut local = Vec::with_capacity(n);
    while local.len() < n {
        let p = lo + (hi - lo) * Vec3::new(s.f32(), s.f32(), s.f32());
        if bvh::winding(p, &rest, &b.tris, &b.topo, &nodes) > 0.5 {
            local.push(p.extend(0.0));
        }
    }
    let loc = t.gpu_locator();
    let kb = twin::upload(ctx, "keys", &keys).unwrap();
    let tb = twin::upload(ctx, "tets", &t.tets).unwrap();
    let ob = twin::upload(ctx, "offsets", &t.locator.offsets).unwrap();
    let ib = twin::upload(ctx, "items", &t.locator.items).unwrap();
    let lb = twin::upload(ctx, "local", &local).unwrap();
    let et = ctx.storage_buffer("embed_tet", n as u64 * 4).unwrap();
    let eb = ctx.storage_buffer("embed_bary", n as u64 * 16).unwrap();
    twin::poison(ctx, &et);
    twin::poison(ctx, &eb);
    let pipes = mt::Pipelines::new(ctx).unwrap();
    EmbedBinds {
        sim: w(&u(ctx, &sim)),
        loc: w(&u(ctx, &loc)),
        rest: w(&kb),
        tets: w(&tb),
        offsets: w(&ob),
        items: w(&ib),
        local_pos: w(&lb),
        embed_tet: w(&et),
        embed_bary: w(&eb),
    }
    .run(ctx, &pipes.embed, n)
    .unwrap();
    let (mut ct, mut cb) = (vec![0u32; n], vec![Vec4::ZERO; n]);
    mt::target_embed(
        &sim,
        &loc,
        &keys,
        &t.tets,
        &t.locator.offsets,
        &t.locator.items,
        &local,
        &mut ct,
        &mut cb,
    );
    let gt: Vec<u32> = twin::read(ctx, &et, n).unwrap();
    let gb: Vec<Vec4> = twin::read(ctx, &eb, n).unwrap();
    let same = gt.iter().zip(&ct).filter(|(a, b)| a == b).count();
    // Ties at shared faces may pick a neighbour; positions agree either way.
    assert!(
        same * 1000 >= n * 999,
        "only {same} of {n} samples chose the twin's tetrahedron"
    );
    for j in 0..n {
        if gt[j] == ct[j] {
            let d = (gb[j] - cb[j]).abs().max_element();
            assert!(d < 1e-4, "sample {j}: barycentric coordinates differ by {d}");
        }
        assert_ne!(ct[j], u32::MAX, "sample {j} found no tetrahedron");
        let v = t.tets[ct[j] as usize].map(|k| m.mesh.positions[k as usize]);
        let l = cb[j];
        let back = v[0] * l.x + v[1] * l.y + v[2] * l.z + v[3] * l.w;
        assert!(
            (back - local[j].xyz()).length() < 1e-4,
            "sample {j}: embedding does not reproduce it"
        );
        assert!(l.min_element() > -1e-4, "sample {j} lies outside its tetrahedron: {l}");
    }
    // Pose at a frame between two keyframes.
    let fp = FrameParams::from_scene(&sc, 25);
    assert!(fp.target.shape[0] > 0.0 && fp.target.shape[1] != fp.target.shape[2]);
    let mut posed = vec![Vec4::ZERO; keys.len() / (m.keyframes.len() + 1)];
    let mp = MeshParams {
        n_verts: posed.len() as u32,
        ..Default::default()
    };
    mt::mesh_pose(&mp, &fp, &keys, &mut posed);
    let pb = twin::upload(ctx, "posed", &posed).unwrap();
    twin::write(ctx, &et, &ct);
    twin::write(ctx, &eb, &cb);
    let world = ctx.storage_buffer("world", n as u64 * 16).unwrap();
    twin::poison(ctx, &world);
    PoseMeshBinds {
        sim: w(&u(ctx, &sim)),
        tets: w(&tb),
        embed_tet: w(&et),
        embed_bary: w(&eb),
        posed: w(&pb),
        world_pos: w(&world),
    }
    .run(ctx, &pipes.pose_mesh, n)
    .unwrap();
    let mut cw = vec![Vec4::ZERO; n];
    mt::target_pose_mesh(&sim, &t.tets, &ct, &cb, &posed, &mut cw);
    let gw: Vec<Vec4> = twin::read(ctx, &world, n).unwrap();
    twin::assert_close_elements("deformed targets", &gw, &cw, 1.0, 1e-5);
}

/// target_paint against its twin on the bunny (a scan) at the scene's control
/// count: random vertex reds, samples spread over and around the mesh (inside
/// take their nearest surface's value, outside too). Two triangles within
/// rounding of the same distance may be picked differently on each side of a
/// medial surface; such samples are allowed at a rate of 1 in 10⁴.
#[test]
fn target_paint_matches_twin() {
    let Some(g) = common::gpu("target_paint_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("bunny.toml");
    let sim = SimParams::from_scene(&sc);
    let fp = FrameParams::from_scene(&sc, 0);
    let m = sc.targets[0].loaded.clone().expect("a mesh target");
    let b = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let nv = m.mesh.positions.len();
    let mp = MeshParams {
        n_verts: nv as u32,
        rest: 1,
        ..Default::default()
    };
    let mut posed = vec![Vec4::ZERO; nv];
    mt::mesh_pose(&mp, &fp, &m.slots(), &mut posed);
    let nodes = bvh::refit_all(&b, &posed);
    let reds: Vec<f32> = common::u32s(11, nv)
        .iter()
        .map(|&x| (x >> 8) as f32 / (1u32 << 24) as f32)
        .collect();
    let n = sim.n_controls as usize;
    let (lo, hi) = m.local_bounds();
    let span = hi - lo;
    let local: Vec<Vec4> = common::points(12, n, -0.1, 1.1)
        .iter()
        .map(|p| (lo + p.xyz() * span).extend(0.0))
        .collect();
    let lb = twin::upload(ctx, "local", &local).unwrap();
    PaintBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        posed: w(&twin::upload(ctx, "posed", &posed).unwrap()),
        tris: w(&twin::upload(ctx, "tris", &b.tris).unwrap()),
        topo: w(&twin::upload(ctx, "topo", &b.topo).unwrap()),
        nodes: w(&twin::upload(ctx, "nodes", &nodes).unwrap()),
        reds: w(&twin::upload(ctx, "reds", &reds).unwrap()),
        local_pos: w(&lb),
    }
    .run(ctx, &PaintPipeline::new(ctx).unwrap().0, n)
    .unwrap();
    let mut cl = local.clone();
    mt::target_paint(&sim, &fp, &posed, &b.tris, &b.topo, &nodes, &reds, &mut cl);
    let gl: Vec<Vec4> = twin::read(ctx, &lb, n).unwrap();
    let mut off = 0;
    for j in 0..n {
        assert_eq!(gl[j].xyz(), local[j].xyz(), "sample {j}: the position is kept");
        assert!(
            (0.0..=1.0).contains(&cl[j].w),
            "sample {j}: value {} outside the reds' range",
            cl[j].w
        );
        off += ((gl[j].w - cl[j].w).abs() > 1e-4) as usize;
    }
    let spread = cl.iter().map(|l| l.w).fold(0.0f32, f32::max) - cl.iter().map(|l| l.w).fold(1.0f32, f32::min);
    assert!(spread > 0.9, "the values span the reds: {spread}");
    assert!(off * 10000 <= n, "{off} of {n} samples painted differently");
}

// ---- mesh emitters (emit_mesh.wgsl, emit_velocity.wgsl) ----

/// A scene whose one emitter is the deforming creature (two mesh keyframes,
/// a rigid pose), emitting `rate` markers a frame from `from`.
fn emitter_scene(from: &str, extra: &str, rate: u64) -> Scene {
    let m = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/meshes");
    let text = format!(
        r#"
seed = 5
frames = 20
[domain]
min = [-1.2, -0.8, -0.8]
max = [1.2, 0.8, 0.8]
cells = 48
[[emitter]]
shape = "mesh"
mesh = "{m}/creature.obj"
from = "{from}"
velocity = [0.25, 0.5, -0.1]
{extra}
markers = {}
rate = {rate}
[[emitter.mesh_keyframe]]
frame = 0
file = "{m}/creature_00.obj"
[[emitter.mesh_keyframe]]
frame = 10
file = "{m}/creature_01.obj"
[[emitter.keyframe]]
frame = 0
rotation = [0.0, 20.0, 0.0]
scale = 0.9
[[emitter.keyframe]]
frame = 10
position = [0.05, 0.02, 0.0]
rotation = [0.0, 40.0, 10.0]
scale = 0.95
[control]
count = 1000
[[target]]
shape = "sphere"
radius = 0.3
"#,
        rate * 20
    );
    Scene::parse(&text, Path::new("emitter.toml")).unwrap()
}

/// emit_mesh against its twin at a frame between keyframes (the vertex
/// blend and the slerped pose), the twin's buffers fed to both. Surface
/// points are the same up to rounding; a volume point's acceptance is a
/// winding-number test that rounding can flip within ~10⁻⁶ of the surface,
/// so a few in 10⁴ may take another try.
fn emit_mesh_twin(from: &str, extra: &str, rate: u64) -> Option<(Vec<Vec4>, Vec<Vec4>, Scene, FrameParams)> {
    use wisp::sim::stages::emit::{emit_mesh, EmitMesh, EmitMeshBinds, MeshPipelines};
    let g = common::gpu(&format!("emit_mesh_twin({from})"))?;
    let ctx = &g.ctx;
    let sc = emitter_scene(from, extra, rate);
    let sim = SimParams::from_scene(&sc);
    let fp = FrameParams::from_scene(&sc, 5);
    assert!(fp.emitters[0].blend.x > 0.0 && fp.emitters[0].blend.y != fp.emitters[0].blend.z);
    let m = EmitMesh::new(&sc, 0);
    let n = sim.n_markers as usize;
    let rp = RangeParams {
        first: 0,
        len: n as u32,
        group_base: 0,
    };
    let pos = twin::upload(ctx, "pos", &vec![Vec4::splat(f32::NAN); n]).unwrap();
    let vel = twin::upload(ctx, "vel", &vec![Vec4::splat(f32::NAN); n]).unwrap();
    let pipes = MeshPipelines::new(ctx).unwrap();
    EmitMeshBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        rp: w(&u(ctx, &rp)),
        em: w(&u(ctx, &m.params)),
        keys: w(&twin::upload(ctx, "keys", &m.keys).unwrap()),
        tris: w(&twin::upload(ctx, "tris", &m.tris).unwrap()),
        topo: w(&twin::upload(ctx, "topo", &m.topo).unwrap()),
        nodes: w(&twin::upload(ctx, "nodes", &m.nodes).unwrap()),
        cdf: w(&twin::upload(ctx, "cdf", &m.cdf).unwrap()),
        positions: w(&pos),
        velocities: w(&vel),
    }
    .run(ctx, &pipes.emit_mesh, fp.emit[0].y as usize)
    .unwrap();
    let (mut cp, mut cv) = (vec![Vec4::splat(f32::NAN); n], vec![Vec4::splat(f32::NAN); n]);
    emit_mesh(
        &sim, &fp, &rp, &m.params, &m.keys, &m.tris, &m.topo, &m.nodes, &m.cdf, &mut cp, &mut cv,
    );
    let gp: Vec<Vec4> = twin::read(ctx, &pos, n).unwrap();
    let gv: Vec<Vec4> = twin::read(ctx, &vel, n).unwrap();
    let r = fp.emit[0];
    let live = r.x as usize..(r.x + r.y) as usize;
    assert_eq!(live.len() as u64, rate);
    // Only this frame's slots are written.
    assert!(gp[..live.start].iter().chain(&gp[live.end..]).all(|p| p.x.is_nan()));
    assert!(cp[live.clone()].iter().all(|p| p.is_finite()));
    twin::assert_close_abs(
        &format!("{from}: new markers' velocities"),
        &gv[live.clone()],
        &cv[live.clone()],
        1e-5,
    );
    if from == "surface" {
        // The normal speed along the outward normal: 0.5 more than `velocity`, and a
        // step along it leaves the mesh (the winding number falls).
        let f = fp.emitters[0];
        let em = &m.params;
        let (wt, a, b) = (f.blend.x, f.blend.y as usize, f.blend.z as usize);
        let nv = em.n_verts as usize;
        let world: Vec<Vec4> = (0..nv)
            .map(|v| {
                let (ka, kb) = (m.keys[a * nv + v].xyz(), m.keys[b * nv + v].xyz());
                wisp::sim::stages::emit::emitter_to_world(&f, ka + (kb - ka) * wt).extend(0.0)
            })
            .collect();
        // The emitter's tree (the same build as EmitMesh's), refitted to the posed blend.
        let mesh = &sc.emitters[0].loaded.as_ref().unwrap().mesh;
        let tree = Bvh::build(&mesh.positions, &mesh.triangles);
        assert_eq!(tree.tris, m.tris);
        let mut nodes = vec![BvhNode::default(); tree.topo.len()];
        bvh::refit(&tree, &world, &mut nodes);
        let (mut out, mut seen) = (0, 0);
        for i in live.clone().step_by(101) {
            let n = (cv[i].xyz() - Vec3::new(0.25, 0.5, -0.1)) / 0.5;
            assert!((n.length() - 1.0).abs() < 1e-4, "normal of length {}", n.length());
            let p = cp[i].xyz();
            let w = |q: Vec3| bvh::winding(q, &world, &tree.tris, &tree.topo, &nodes);
            seen += 1;
            out += (w(p + 0.01 * n) < w(p - 0.01 * n)) as usize;
        }
        assert!(out * 20 >= seen * 19, "{out} of {seen} normals point out");
    }
    Some((gp[live.clone()].to_vec(), cp[live].to_vec(), sc, fp))
}

#[test]
fn emit_mesh_surface_matches_twin_and_lies_on_the_blended_mesh() {
    let Some((gp, cp, sc, fp)) = emit_mesh_twin("surface", "normal_speed = 0.5", 100_000) else {
        return;
    };
    twin::assert_close_abs("surface emission", &gp, &cp, 1e-5);
    // On the blended, posed mesh: within rounding of one of its triangles.
    let m = sc.emitters[0].loaded.clone().unwrap();
    let (a, b, wt) = m.blend(5);
    let keys = m.slots();
    let nv = m.mesh.positions.len();
    let f = fp.emitters[0];
    let world: Vec<Vec3> = (0..nv)
        .map(|v| {
            let (ka, kb) = (keys[a as usize * nv + v].xyz(), keys[b as usize * nv + v].xyz());
            wisp::sim::stages::emit::emitter_to_world(&f, ka + (kb - ka) * wt)
        })
        .collect();
    for p in cp.iter().step_by(997) {
        let d2 = m
            .mesh
            .triangles
            .iter()
            .map(|t| {
                bvh::tri_dist2(
                    p.xyz(),
                    world[t[0] as usize],
                    world[t[1] as usize],
                    world[t[2] as usize],
                )
            })
            .fold(f32::INFINITY, f32::min);
        assert!(d2.sqrt() < 1e-5, "a surface marker {} from the mesh", d2.sqrt());
    }
}

#[test]
fn emit_mesh_volume_matches_twin() {
    let Some((gp, cp, _, _)) = emit_mesh_twin("volume", "", 20_000) else {
        return;
    };
    let differ = gp
        .iter()
        .zip(&cp)
        .filter(|(a, b)| (a.xyz() - b.xyz()).abs().max_element() > 1e-5)
        .count();
    assert!(
        differ <= gp.len() / 2000,
        "{differ} of {} volume markers differ",
        gp.len()
    );
}

/// emit_velocity against its twin: integer sums, exact.
#[test]
fn emit_velocity_matches_twin_exactly() {
    use wisp::sim::stages::emit::{emit_velocity, EmitVelBinds, EmitVelParams, VelPipelines};
    let Some(g) = common::gpu("emit_velocity_matches_twin_exactly") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = emitter_scene("surface", "normal_speed = 0.5", 50_000);
    let sim = SimParams::from_scene(&sc);
    let fp = FrameParams::from_scene(&sc, 3);
    let ev = EmitVelParams::from_scene(&sc);
    let n = sim.n_markers as usize;
    let rp = RangeParams {
        first: 0,
        len: n as u32,
        group_base: 0,
    };
    let positions = common::points(3, n, -1.3, 1.3);
    let velocities = common::points(4, n, -0.75, 0.75);
    let cells = sim.grid().n_cells();
    let grid = twin::upload(ctx, "emit_vel", &vec![glam::IVec4::ZERO; cells]).unwrap();
    EmitVelBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        rp: w(&u(ctx, &rp)),
        ev: w(&u(ctx, &ev)),
        positions: w(&twin::upload(ctx, "pos", &positions).unwrap()),
        velocities: w(&twin::upload(ctx, "vel", &velocities).unwrap()),
        emit_vel: w(&grid),
    }
    .run(
        ctx,
        &VelPipelines::new(ctx).unwrap().emit_velocity,
        fp.emit_count() as usize,
    )
    .unwrap();
    let mut c = vec![glam::IVec4::ZERO; cells];
    emit_velocity(&sim, &fp, &rp, &ev, &positions, &velocities, &mut c);
    let gv: Vec<glam::IVec4> = twin::read(ctx, &grid, cells).unwrap();
    assert_eq!(gv, c);
    // Points outside the grid are not counted; the rest are, once each.
    let counted: i32 = c.iter().map(|e| e.w).sum();
    assert!(counted > 0 && (counted as u32) < fp.emit_count(), "{counted}");
}
