//! Stage **emit** (paper §3): new markers from the scene's emitters (box or
//! sphere volumes, or a mesh's volume or faces), all at once or at a rate.
//! Each marker's position is a pure function of (seed, marker index), so
//! emission order never matters.
//!
//! Mesh emitters (`shape = "mesh"`): the mesh's tree (`mesh::bvh`) is refitted
//! once on the host for each vertex slot (the rest mesh and each
//! `[[emitter.mesh_keyframe]]`), with each slot's cumulative triangle areas in
//! fixed point. On a frame the mesh is the linear blend of two slots (weight
//! w, as mesh targets blend) under the emitter's rigid pose
//! (`FrameParams::emitters`). `from = "surface"`: a slot drawn with
//! probability 1 − w, w; a triangle drawn by area from that slot's table (an
//! integer search: the same triangle on every backend); a uniform point of it
//! (√r₁ barycentrics) on the blended vertices. `from = "volume"`: up to
//! [`VOLUME_TRIES`] uniform points of the blended box, the first whose
//! generalized winding number (the mesh targets' tree walk, far nodes by
//! their dipole, on the blend of the two slots' nodes) exceeds ½; a marker
//! whose tries all miss (odds (1 − fill)^128) takes a surface point.
//! A new marker's velocity is its emitter's `velocity` plus `normal_speed`
//! along the face's outward normal (surface emitters).
//!
//! Kernels `wgsl/emit/emit.wgsl`, `wgsl/emit/emit_mesh.wgsl`; twins [`emit`],
//! [`emit_mesh`]; host [`EmitGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::{hash, next, u01};
use crate::mesh::bvh::{refit_all, winding_by, Bvh, BvhNode};
use crate::mesh::target::TargetMesh;
use crate::scene::{EmitFrom, EmitterShape, Scene};
use crate::sim::core::Core;
use crate::sim::params::{EmitterFrame, FrameParams, RangeParams, SimParams};
use glam::{Vec3, Vec4};

/// Mirrors WGSL `struct EmitterGpu` (wgsl/emit/emit.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct EmitterGpu {
    /// xyz centre, w: 0 box, 1 sphere, 2 mesh (emit_mesh.wgsl emits those).
    pub center_kind: Vec4,
    pub half: Vec4,
    /// xyz the new markers' velocity (`velocity`), w `normal_speed`.
    pub velocity: Vec4,
}

/// `EmitterGpu::center_kind.w` of a mesh emitter.
pub const KIND_MESH: f32 = 2.0;
/// Uniform points of the box a volume emitter tries per marker.
pub const VOLUME_TRIES: u32 = 128;
/// The fixed-point total of a slot's cumulative triangle areas.
pub const CDF_TOTAL: u32 = 1 << 31;

impl EmitterGpu {
    pub fn from_scene(scene: &Scene) -> Vec<Self> {
        scene
            .emitters
            .iter()
            .map(|e| {
                let c = Vec3::from_array(e.center.unwrap_or([0.0; 3]));
                let velocity = Vec3::from_array(e.velocity.unwrap_or([0.0; 3])).extend(e.normal_speed.unwrap_or(0.0));
                match e.shape {
                    EmitterShape::Box => EmitterGpu {
                        center_kind: c.extend(0.0),
                        half: (Vec3::from_array(e.size.unwrap_or([1.0; 3])) * 0.5).extend(0.0),
                        velocity,
                    },
                    EmitterShape::Sphere => EmitterGpu {
                        center_kind: c.extend(1.0),
                        half: Vec4::new(e.radius.unwrap_or(0.5), 0.0, 0.0, 0.0),
                        velocity,
                    },
                    EmitterShape::Mesh => EmitterGpu {
                        center_kind: Vec3::ZERO.extend(KIND_MESH),
                        half: Vec4::ZERO,
                        velocity,
                    },
                }
            })
            .collect()
    }
}

// ---- CPU twin ----

/// Twin of `emit.wgsl` over one marker range.
pub fn emit(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    emitters: &[EmitterGpu],
    positions: &mut [Vec4],
    velocities: &mut [Vec4],
) {
    for t in 0..frame.emit_count() {
        let Some((slot, g)) = frame.emission(t) else { break };
        let em = frame.emit[slot];
        if g < rp.first || g >= rp.first + rp.len {
            continue;
        }
        let src = emitters[em.z as usize];
        if src.center_kind.w > 1.5 {
            continue;
        }
        let h = hash(sim.seed, 0, 1, g);
        let centre = src.center_kind.truncate();
        let p = if src.center_kind.w < 0.5 {
            let u = Vec3::new(u01(next(h, 0)), u01(next(h, 1)), u01(next(h, 2)));
            centre + (u * 2.0 - Vec3::ONE) * src.half.truncate()
        } else {
            let mut q = Vec3::ZERO;
            for k in 0..16 {
                q = Vec3::new(u01(next(h, 3 * k)), u01(next(h, 3 * k + 1)), u01(next(h, 3 * k + 2))) * 2.0 - Vec3::ONE;
                if q.dot(q) <= 1.0 {
                    break;
                }
            }
            if q.dot(q) > 1.0 {
                q *= 0.5;
            }
            centre + q * src.half.x
        };
        positions[(g - rp.first) as usize] = p.extend(0.0);
        velocities[(g - rp.first) as usize] = src.velocity.truncate().extend(0.0);
    }
}

/// Mirrors WGSL `struct EmitVelParams` (emit_velocity.wgsl, place_commit.wgsl):
/// the fixed point of the new smoke's velocity sums.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct EmitVelParams {
    /// Fixed-point units per domain unit per second.
    pub scale: f32,
    /// 1 / scale.
    pub inv_scale: f32,
    /// The largest |component| one marker adds (round(scale · the fastest emitter's speed)).
    pub limit: i32,
}

impl EmitVelParams {
    /// For a scene whose emitters move their smoke: the markers one frame
    /// can emit (each emitter's rate, or all its markers at once) times the
    /// largest per-marker value stay below 2³¹, so no cell's sum overflows.
    pub fn from_scene(scene: &Scene) -> Self {
        let most: u64 = scene
            .emitters
            .iter()
            .map(|e| if e.rate == 0 { e.markers } else { e.rate.min(e.markers) })
            .sum();
        let vmax = EmitterGpu::from_scene(scene)
            .iter()
            .map(|e| e.velocity.truncate().length() + e.velocity.w)
            .fold(0.0f32, f32::max);
        let limit = ((i32::MAX as u64 - 1) / most.max(1)).max(1) as f32;
        let scale = if vmax > 0.0 { limit / vmax } else { 1.0 };
        EmitVelParams {
            scale,
            inv_scale: 1.0 / scale,
            limit: limit as i32,
        }
    }
}

/// Whether the scene's new smoke moves (some emitter has a `velocity` or
/// `normal_speed`): then the emit stage sums the new markers' velocities per
/// cell and placement starts control particles at their mean.
pub fn moves(scene: &Scene) -> bool {
    scene.emitters.iter().any(|e| e.moves())
}

/// Twin of `emit_velocity.wgsl` over one marker range: every marker emitted
/// this frame adds its velocity (fixed point, rounded to nearest even) and a
/// count to its cell (integer sums: the same in any order).
pub fn emit_velocity(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    ev: &EmitVelParams,
    positions: &[Vec4],
    velocities: &[Vec4],
    emit_vel: &mut [glam::IVec4],
) {
    let g = sim.grid();
    for t in 0..frame.emit_count() {
        let Some((_, i)) = frame.emission(t) else { break };
        if i < rp.first || i >= rp.first + rp.len {
            continue;
        }
        let p = positions[(i - rp.first) as usize].truncate();
        let c = g.cell_of(p) as usize;
        if c >= g.n_cells() {
            continue;
        }
        let v = velocities[(i - rp.first) as usize].truncate();
        let q = (v * ev.scale)
            .to_array()
            .map(|x| (x.round_ties_even() as i32).clamp(-ev.limit, ev.limit));
        let e = &mut emit_vel[c];
        *e += glam::IVec4::new(q[0], q[1], q[2], 1);
    }
}

/// Mirrors WGSL `struct EmitMeshParams` (wgsl/emit/emit_mesh.wgsl): one mesh emitter.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct EmitMeshParams {
    /// The emitter's index (into `FrameParams::emit` and `::emitters`).
    pub emitter: u32,
    /// 1: on the faces; 0: inside.
    pub surface: u32,
    pub n_verts: u32,
    pub n_tris: u32,
    pub n_nodes: u32,
    /// Vertex slots: the rest mesh, then one per mesh keyframe.
    pub n_slots: u32,
    /// xyz velocity, w normal speed (the emitter's `EmitterGpu::velocity`).
    pub velocity: Vec4,
}

/// A mesh emitter's buffers, in binding order of `emit_mesh.wgsl`, built on
/// the host once and shared by both backends.
#[derive(Clone, Debug)]
pub struct EmitMesh {
    pub params: EmitMeshParams,
    /// Local vertex positions, slot after slot.
    pub keys: Vec<Vec4>,
    /// The tree's triangles (a, b, c, 0) and topology.
    pub tris: Vec<[u32; 4]>,
    pub topo: Vec<[u32; 2]>,
    /// Each slot's refitted nodes, slot after slot.
    pub nodes: Vec<BvhNode>,
    /// Each slot's cumulative triangle areas (tree order), ending at [`CDF_TOTAL`].
    pub cdf: Vec<u32>,
}

/// A slot's cumulative triangle areas in fixed point: entry t is the share
/// of triangles 0..=t of the total, scaled to [`CDF_TOTAL`]; the last is it.
pub fn area_cdf(tris: &[[u32; 4]], pos: &[Vec4]) -> Vec<u32> {
    let area: Vec<f64> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| pos[i as usize].truncate().as_dvec3());
            (b - a).cross(c - a).length() * 0.5
        })
        .collect();
    let total: f64 = area.iter().sum();
    let mut acc = 0.0;
    let mut out: Vec<u32> = area
        .iter()
        .map(|a| {
            acc += a;
            ((acc / total) * CDF_TOTAL as f64).round().min(CDF_TOTAL as f64) as u32
        })
        .collect();
    if let Some(l) = out.last_mut() {
        *l = CDF_TOTAL;
    }
    out
}

impl EmitMesh {
    /// Emitter `e`'s mesh data (a mesh emitter of a checked scene).
    pub fn new(scene: &Scene, e: usize) -> Self {
        let em = &scene.emitters[e];
        let m = em.loaded.as_ref().expect("a checked mesh emitter has its mesh loaded");
        let bvh = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
        let keys = m.slots();
        let n_verts = m.mesh.positions.len();
        let n_slots = keys.len() / n_verts.max(1);
        let mut nodes = Vec::with_capacity(n_slots * bvh.topo.len());
        let mut cdf = Vec::with_capacity(n_slots * bvh.tris.len());
        for k in 0..n_slots {
            let pos = &keys[k * n_verts..(k + 1) * n_verts];
            nodes.extend(refit_all(&bvh, pos));
            cdf.extend(area_cdf(&bvh.tris, pos));
        }
        let src = EmitterGpu::from_scene(scene)[e];
        EmitMesh {
            params: EmitMeshParams {
                emitter: e as u32,
                surface: (em.from_or_default() == EmitFrom::Surface) as u32,
                n_verts: n_verts as u32,
                n_tris: bvh.tris.len() as u32,
                n_nodes: bvh.topo.len() as u32,
                n_slots: n_slots as u32,
                velocity: src.velocity,
            },
            keys,
            tris: bvh.tris,
            topo: bvh.topo,
            nodes,
            cdf,
        }
    }

    /// Every mesh emitter of the scene.
    pub fn of_scene(scene: &Scene) -> Vec<Self> {
        (0..scene.emitters.len())
            .filter(|&e| scene.emitters[e].shape == EmitterShape::Mesh)
            .map(|e| EmitMesh::new(scene, e))
            .collect()
    }
}

/// The first vertex slot of `m` (0 the rest mesh, k + 1 keyframe k) with no
/// inside: no point of a 16³ lattice over its box (padded by 1% of its
/// longest extent) has a winding number above ½. None when every slot has one. Volume emitters need an inside.
pub fn without_inside(m: &TargetMesh) -> Option<usize> {
    let bvh = Bvh::build(&m.mesh.positions, &m.mesh.triangles);
    let keys = m.slots();
    let n = m.mesh.positions.len();
    const SIDE: usize = 16;
    (0..keys.len() / n.max(1)).find(|&k| {
        let pos = &keys[k * n..(k + 1) * n];
        let nodes = refit_all(&bvh, pos);
        let (lo, hi) = (nodes[0].lo, nodes[0].hi);
        let (lo, hi) = (Vec3::new(lo[0], lo[1], lo[2]), Vec3::new(hi[0], hi[1], hi[2]));
        // Padded, so a flat mesh's lattice is not on its plane (w = ½ there).
        let pad = Vec3::splat((hi - lo).max_element() * 0.01);
        let (lo, hi) = (lo - pad, hi + pad);
        !(0..SIDE * SIDE * SIDE).any(|i| {
            let c = Vec3::new((i % SIDE) as f32, ((i / SIDE) % SIDE) as f32, (i / (SIDE * SIDE)) as f32);
            let q = lo + (hi - lo) * (c + 0.5) / SIDE as f32;
            crate::mesh::bvh::winding(q, pos, &bvh.tris, &bvh.topo, &nodes) > 0.5
        })
    })
}

/// WGSL `emitter_to_world`: a local point of a mesh emitter at this frame's pose.
pub fn emitter_to_world(f: &EmitterFrame, l: Vec3) -> Vec3 {
    let q = l * f.pos_scale.w;
    f.pos_scale.truncate() + f.rot_x.truncate() * q.x + f.rot_y.truncate() * q.y + f.rot_z.truncate() * q.z
}

/// WGSL `blend_vertex`: vertex v of the frame's blend of slots a and b.
fn blend_vertex(mp: &EmitMeshParams, keys: &[Vec4], a: u32, b: u32, w: f32, v: u32) -> Vec3 {
    let ka = keys[(a * mp.n_verts + v) as usize].truncate();
    let kb = keys[(b * mp.n_verts + v) as usize].truncate();
    ka + (kb - ka) * w
}

/// WGSL `blend_node`: node i of the blend (the same node when a = b): boxes,
/// centroid and dipole blended, the radius the larger (a blended vertex is
/// no farther from the blended centroid than the larger of the two radii).
fn blend_node(mp: &EmitMeshParams, nodes: &[BvhNode], a: u32, b: u32, w: f32, i: u32) -> BvhNode {
    let na = nodes[(a * mp.n_nodes + i) as usize];
    if a == b {
        return na;
    }
    let nb = nodes[(b * mp.n_nodes + i) as usize];
    let m = |x: [f32; 4], y: [f32; 4]| {
        let (x, y) = (Vec4::from_array(x), Vec4::from_array(y));
        (x + (y - x) * w).to_array()
    };
    let mut hi = m(na.hi, nb.hi);
    hi[3] = na.hi[3].max(nb.hi[3]);
    BvhNode {
        lo: m(na.lo, nb.lo),
        hi,
        dipole: m(na.dipole, nb.dipole),
        centre: m(na.centre, nb.centre),
    }
}

/// WGSL `emit_winding`: the generalized winding number at local point q of
/// the blended mesh, through the tree (far nodes by their dipole).
#[allow(clippy::too_many_arguments)]
fn emit_winding(
    mp: &EmitMeshParams,
    keys: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
    a: u32,
    b: u32,
    w: f32,
    q: Vec3,
) -> f32 {
    winding_by(
        q,
        tris,
        topo,
        |n| blend_node(mp, nodes, a, b, w, n),
        |v| blend_vertex(mp, keys, a, b, w, v),
    )
}

/// WGSL `pick_triangle`: the first triangle of slot `slot` whose cumulative
/// area exceeds x (x < CDF_TOTAL), by binary search.
fn pick_triangle(mp: &EmitMeshParams, cdf: &[u32], slot: u32, x: u32) -> u32 {
    let base = (slot * mp.n_tris) as usize;
    let (mut lo, mut hi) = (0u32, mp.n_tris - 1);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if cdf[base + mid as usize] > x {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    lo
}

/// Twin of `emit_mesh.wgsl` over one marker range: mesh emitter
/// `em.emitter`'s markers of this frame (see the module's doc).
#[allow(clippy::too_many_arguments)]
pub fn emit_mesh(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    em: &EmitMeshParams,
    keys: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
    cdf: &[u32],
    positions: &mut [Vec4],
    velocities: &mut [Vec4],
) {
    let r = frame.emit[em.emitter as usize];
    let f = frame.emitters[em.emitter as usize];
    let (w, a, b) = (f.blend.x, f.blend.y as u32, f.blend.z as u32);
    for t in 0..r.y {
        let g = r.x + t;
        if g < rp.first || g >= rp.first + rp.len {
            continue;
        }
        let h = hash(sim.seed, 0, 1, g);
        // A surface point: a slot by the blend weight, a triangle by area, a point by √r₁.
        let slot = if u01(next(h, 0)) < w { b } else { a };
        let tri = tris[pick_triangle(em, cdf, slot, next(h, 1) >> 1) as usize];
        let [va, vb, vc] = [tri[0], tri[1], tri[2]].map(|v| blend_vertex(em, keys, a, b, w, v));
        let s = u01(next(h, 2)).sqrt();
        let r2 = u01(next(h, 3));
        let mut l = va * (1.0 - s) + vb * (s * (1.0 - r2)) + vc * (s * r2);
        let mut vel = em.velocity.truncate();
        if em.surface == 1 {
            let n = (vb - va).cross(vc - va);
            let nw = f.rot_x.truncate() * n.x + f.rot_y.truncate() * n.y + f.rot_z.truncate() * n.z;
            let len = nw.length();
            if len > 0.0 {
                vel += nw / len * em.velocity.w;
            }
        } else {
            let root = blend_node(em, nodes, a, b, w, 0);
            let lo = Vec4::from_array(root.lo).truncate();
            let hi = Vec4::from_array(root.hi).truncate();
            for k in 0..VOLUME_TRIES {
                let u = Vec3::new(
                    u01(next(h, 8 + 3 * k)),
                    u01(next(h, 9 + 3 * k)),
                    u01(next(h, 10 + 3 * k)),
                );
                let q = lo + (hi - lo) * u;
                if emit_winding(em, keys, tris, topo, nodes, a, b, w, q) > 0.5 {
                    l = q;
                    break;
                }
            }
        }
        positions[(g - rp.first) as usize] = emitter_to_world(&f, l).extend(0.0);
        velocities[(g - rp.first) as usize] = vel.extend(0.0);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/emit/emit.wgsl`: one thread per marker emitted this frame.
    pub struct EmitBinds("emit/emit.wgsl", "wisp.emit", WORKGROUP) {
        sim, frame, rp, emitters, positions, velocities
    }
}

kernel! {
    /// `wgsl/emit/emit_mesh.wgsl`: one thread per marker a mesh emitter emits this frame.
    pub struct EmitMeshBinds("emit/emit_mesh.wgsl", "wisp.emit_mesh", WORKGROUP) {
        sim, frame, rp, em, keys, tris, topo, nodes, cdf, positions, velocities
    }
}

kernel! {
    /// `wgsl/emit/emit_velocity.wgsl`: one thread per marker emitted this frame.
    pub struct EmitVelBinds("emit/emit_velocity.wgsl", "wisp.emit_velocity", WORKGROUP) {
        sim, frame, rp, ev, positions, velocities, emit_vel
    }
}

pub const KERNELS: &[Kernel] = &[EmitBinds::KERNEL, EmitMeshBinds::KERNEL, EmitVelBinds::KERNEL];

/// The emit pipeline (built once per device).
#[derive(Debug)]
pub struct Pipelines {
    pub emit: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            emit: EmitBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The mesh emitters' pipeline (built for scenes with a mesh emitter).
#[derive(Debug)]
pub struct MeshPipelines {
    pub emit_mesh: wgpu::ComputePipeline,
}

impl MeshPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(MeshPipelines {
            emit_mesh: EmitMeshBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The new smoke's velocity sums' pipeline (scenes whose emitters move their smoke).
#[derive(Debug)]
pub struct VelPipelines {
    pub emit_velocity: wgpu::ComputePipeline,
}

impl VelPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(VelPipelines {
            emit_velocity: EmitVelBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The new smoke's velocity sums on the device.
#[derive(Debug)]
pub struct VelGpu {
    /// Per cell (Σvx, Σvy, Σvz, count) in fixed point, cleared each frame.
    pub grid: wgpu::Buffer,
    pub params: wgpu::Buffer,
    ranges: Vec<wgpu::BindGroup>,
}

/// One mesh emitter on the device: its bind group per marker range.
#[derive(Debug)]
struct MeshEmitterGpu {
    emitter: usize,
    ranges: Vec<wgpu::BindGroup>,
}

/// Per marker range, the bind group of `emit.wgsl` (and of `emit_mesh.wgsl`
/// per mesh emitter).
#[derive(Debug)]
pub struct EmitGpu {
    ranges: Vec<wgpu::BindGroup>,
    meshes: Vec<MeshEmitterGpu>,
    /// Scenes whose emitters move their smoke.
    pub velocity: Option<VelGpu>,
}

impl EmitGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        mp: Option<&MeshPipelines>,
        vp: Option<&VelPipelines>,
        core: &Core,
        scene: &Scene,
    ) -> Result<Self> {
        let emitters = crate::twin::upload_shader(ctx, "emitters", &EmitterGpu::from_scene(scene))?;
        let ranges = core
            .ranges
            .iter()
            .map(|r| {
                EmitBinds {
                    sim: whole(&core.sim_u),
                    frame: whole(&core.frame_u),
                    rp: whole(&r.uniform),
                    emitters: whole(&emitters),
                    positions: core.marker_pos_range(r),
                    velocities: core.marker_vel_range(r),
                }
                .bind(ctx, &p.emit)
            })
            .collect();
        let mut meshes = Vec::new();
        if let Some(mp) = mp {
            for m in EmitMesh::of_scene(scene) {
                let u = ctx.uniform("wisp.emit_mesh", &m.params);
                let keys = crate::twin::upload(ctx, "emit_mesh.keys", &m.keys)?;
                let tris = crate::twin::upload(ctx, "emit_mesh.tris", &m.tris)?;
                let topo = crate::twin::upload(ctx, "emit_mesh.topo", &m.topo)?;
                let nodes = crate::twin::upload(ctx, "emit_mesh.nodes", &m.nodes)?;
                let cdf = crate::twin::upload(ctx, "emit_mesh.cdf", &m.cdf)?;
                let ranges = core
                    .ranges
                    .iter()
                    .map(|r| {
                        EmitMeshBinds {
                            sim: whole(&core.sim_u),
                            frame: whole(&core.frame_u),
                            rp: whole(&r.uniform),
                            em: whole(&u),
                            keys: whole(&keys),
                            tris: whole(&tris),
                            topo: whole(&topo),
                            nodes: whole(&nodes),
                            cdf: whole(&cdf),
                            positions: core.marker_pos_range(r),
                            velocities: core.marker_vel_range(r),
                        }
                        .bind(ctx, &mp.emit_mesh)
                    })
                    .collect();
                meshes.push(MeshEmitterGpu {
                    emitter: m.params.emitter as usize,
                    ranges,
                });
            }
        }
        let velocity = match vp {
            Some(vp) => {
                let params = ctx.uniform("wisp.emit_velocity", &EmitVelParams::from_scene(scene));
                let grid = ctx.storage_buffer("emit.velocity_sums", core.sim.grid.n_cells as u64 * 16)?;
                let ranges = core
                    .ranges
                    .iter()
                    .map(|r| {
                        EmitVelBinds {
                            sim: whole(&core.sim_u),
                            frame: whole(&core.frame_u),
                            rp: whole(&r.uniform),
                            ev: whole(&params),
                            positions: core.marker_pos_range(r),
                            velocities: core.marker_vel_range(r),
                            emit_vel: whole(&grid),
                        }
                        .bind(ctx, &vp.emit_velocity)
                    })
                    .collect();
                Some(VelGpu { grid, params, ranges })
            }
            None => None,
        };
        Ok(EmitGpu {
            ranges,
            meshes,
            velocity,
        })
    }

    /// The frame's start: the velocity sums cleared (scenes with them).
    pub fn begin_frame(&self, enc: &mut wgpu::CommandEncoder) {
        if let Some(v) = &self.velocity {
            enc.clear_buffer(&v.grid, 0, None);
        }
    }

    pub fn record(
        &self,
        p: &Pipelines,
        mp: Option<&MeshPipelines>,
        vp: Option<&VelPipelines>,
        enc: &mut wgpu::CommandEncoder,
        fp: &FrameParams,
    ) {
        for bg in &self.ranges {
            EmitBinds::KERNEL.dispatch(enc, &p.emit, bg, fp.emit_count() as usize);
        }
        if let Some(mp) = mp {
            for m in &self.meshes {
                let n = fp.emit[m.emitter].y as usize;
                if n == 0 {
                    continue;
                }
                for bg in &m.ranges {
                    EmitMeshBinds::KERNEL.dispatch(enc, &mp.emit_mesh, bg, n);
                }
            }
        }
        if let (Some(vp), Some(v)) = (vp, &self.velocity) {
            for bg in &v.ranges {
                EmitVelBinds::KERNEL.dispatch(enc, &vp.emit_velocity, bg, fp.emit_count() as usize);
            }
        }
    }
}

/// The CPU executor's emit: the twin over all markers as one range.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let all = s.all_markers();
    emit(&s.sim, fp, &all, &s.emitters, &mut s.marker_pos, &mut s.marker_vel);
    for m in &s.emit_meshes {
        emit_mesh(
            &s.sim,
            fp,
            &all,
            &m.params,
            &m.keys,
            &m.tris,
            &m.topo,
            &m.nodes,
            &m.cdf,
            &mut s.marker_pos,
            &mut s.marker_vel,
        );
    }
    if let Some(v) = &mut s.emit_vel {
        emit_velocity(&s.sim, fp, &all, &v.params, &s.marker_pos, &s.marker_vel, &mut v.sums);
    }
}

/// The new smoke's velocity sums on the host (scenes whose emitters move their smoke).
#[derive(Clone, Debug)]
pub struct VelCpu {
    pub params: EmitVelParams,
    /// Per cell (Σvx, Σvy, Σvz, count), cleared each frame.
    pub sums: Vec<glam::IVec4>,
}

impl VelCpu {
    pub fn of_scene(scene: &Scene, n_cells: usize) -> Option<Self> {
        moves(scene).then(|| VelCpu {
            params: EmitVelParams::from_scene(scene),
            sums: vec![glam::IVec4::ZERO; n_cells],
        })
    }
}
