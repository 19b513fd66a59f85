//! Stages **collider sdf**, **collider flow** and **colliders**
//! (`[[collider]]` only): solids the smoke flows around, each a signed
//! distance φ under the collider's keyframed pose (a sphere, box, torus or
//! capsule's exact one; a mesh's sampled on a lattice, below) with its unit
//! normal n = ∇φ/|∇φ|, and the collider's velocity
//! u_col(x) = (x − X_prev(x)) / dt, X_prev the point of the collider that is
//! at x now, where it was on the frame before (exact for rigid motion and
//! uniform scale; zero on frame 0).
//!
//! *Collider sdf* (mesh colliders only): each mesh's signed distance on a
//! lattice in its own coordinates ([`Lattice`]: `sdf_cells` cells along its
//! box's longest side, and beyond it enough nodes (3 to [`LATTICE_PAD_MAX`])
//! to cover the collider flow's band), by the generalized
//! winding number and the nearest triangle through its tree (the mesh
//! targets' search, `shared/mesh_tree.wgsl`; faces buried inside the solid
//! left out, `collider_mesh_faces`): exact inside, and outside up to
//! [`LATTICE_BAND`] nodes (or the pad and one, if more) and clamped there. A deforming mesh (`[[collider.mesh_keyframe]]`)
//! also stores at each node the local displacement over the frame of its
//! nearest surface point, so X_prev follows the surface as well as the pose.
//! The lattice is built on the first frame a simulation runs and again only
//! when the vertex blend (this frame's or the frame before's) changes. The
//! kernels interpolate it trilinearly; outside it they take the distance to
//! the mesh's box, which never exceeds the true one.
//!
//! *Collider flow* (before the advection, one thread per cell): on the grid
//! the markers move on, at each cell centre with φ < `band` (two cells),
//! collider by collider in the order listed, with u_r = u − u_col:
//! free slip u ← u − min(u_r·n, 0)·n, stick u ← u_col. Smoke flows along an
//! obstacle instead of into it, and a moving collider pushes and drags it.
//!
//! *Colliders* (after the redistribution, the step's last move; one thread
//! per particle: markers, control particles, vortices):
//! 1. no tunnelling: the segment from where the particle was at the frame's
//!    start (a copy of the positions taken then) to where it is now is
//!    marched by conservative advancement against the union φ = min_k φ_k at
//!    this frame's pose (steps of φ, so no step can cross a surface, at most
//!    [`MARCH`]) when it starts outside (φ > eps/4); where φ ≤ eps/4 it
//!    stops; out of steps, it stops where the
//!    segment is known to be clear. A wall thinner than a cell, or a
//!    particle faster than one, lets nothing through. Vortices (which the
//!    removal compacts, so their start is not kept) are only pushed out.
//! 2. inside (φ < eps/2, e.g. a moving collider came onto it): pushed along
//!    the nearest collider's normal to φ = eps (on a mesh's lattice a Newton
//!    step, φ's gradient being shorter than 1 there), up to [`PUSH`] times (a
//!    union of colliders can push a particle from one into another); still
//!    inside a mesh (a gap between two parts narrower than its lattice
//!    resolves leaves a ridge of φ below 0), it goes to the nearest lattice
//!    node with φ ≥ eps within [`LATTICE_ESCAPE`] nodes; still inside, it
//!    goes back to its start if that is outside now.
//! 3. a particle stopped or pushed has its velocity (a control particle's
//!    own, a marker's or vortex's previous one) slipped as the grid is.
//!
//! eps is a twentieth of a cell (a particle resting at the surface can still
//! slide [`MARCH`] · eps, three cells, a frame): at the frame's end every particle has
//! φ ≥ eps/2 > 0 by the collider's own distance at that frame's pose.
//!
//! Kernels `wgsl/colliders/{collider_flow,collide,collider_targets,collider_mesh_pose,collider_mesh_sdf}.wgsl`
//! (shared code in `wgsl/shared/collider.wgsl`) and the mesh targets'
//! `mesh_refit`; twins [`collider_flow`], [`collide`], [`collider_targets`],
//! [`collider_mesh_pose`], [`collider_mesh_sdf`]; host [`CollidersGpu`].

use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::mesh::bvh::{buried, mesh_refit, nearest, tri_bary, winding, BvhNode, MeshParams, SDF_WORKGROUP};
use crate::mesh::target::SolidMesh;
use crate::scene::{Collider, Scene, Slip, TargetShape, MAX_COLLIDERS};
use crate::sim::core::Core;
use crate::rng::{hash, stage};
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::v3;
use crate::split::SplitBuffer;
use glam::{Mat3, UVec3, UVec4, Vec3, Vec4};
use std::sync::Arc;

/// WGSL `COLLIDER_MARCH`: conservative-advancement steps per particle.
pub const MARCH: u32 = 64;
/// WGSL `COLLIDER_PUSH`: push-out iterations per particle.
pub const PUSH: u32 = 16;
/// The flow is corrected within this many cells of a surface.
pub const BAND_CELLS: f32 = 2.0;
/// Particles are put this many cells outside a surface.
pub const EPS_CELLS: f32 = 0.05;
/// WGSL `COLLIDER_MESH`: a mesh collider's shape kind.
pub const MESH_KIND: u32 = 4;
/// Lattice nodes beyond the mesh's box on each side: at least 3, more to
/// reach the collider flow's band at the collider's smallest scale, at most
/// this many (beyond the lattice the flow is left as it is).
pub const LATTICE_PAD_MAX: u32 = 8;
/// A mesh lattice's distances are exact up to this many nodes from the
/// surface and clamp there (marching steps are at most that long).
pub const LATTICE_BAND: f32 = 8.0;
/// Every mesh collider's lattice together (one storage binding: the
/// portable binding size).
pub const MAX_LATTICE_BYTES: u64 = 128 << 20;

/// Where a mesh collider's signed distance is sampled: nodes
/// `origin + h · (i, j, k)` in the mesh's own coordinates, `dims` of them,
/// `pad` of them beyond the mesh's box on every side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    pub origin: Vec3,
    pub h: f32,
    pub dims: UVec3,
    pub pad: u32,
}

impl Lattice {
    /// A mesh collider's lattice on a grid of cells `cell` (None for an
    /// analytic one, or a mesh not loaded).
    pub fn of(c: &Collider, cell: f32) -> Option<Lattice> {
        let m = c.loaded.as_ref().filter(|_| c.shape == TargetShape::Mesh)?;
        let (lo, hi) = m.mesh.local_bounds();
        let s_min = c.keyframes.iter().map(|k| k.scale).fold(f32::MAX, f32::min);
        let s_min = if s_min.is_finite() && s_min > 0.0 { s_min } else { 1.0 };
        Some(Lattice::around(lo, hi, c.sdf_cells_or_default(), BAND_CELLS * cell / s_min))
    }

    /// `cells` cells along the box's longest side, and beyond it enough nodes
    /// to reach `reach` (local units; 3 to [`LATTICE_PAD_MAX`]).
    pub fn around(lo: Vec3, hi: Vec3, cells: u32, reach: f32) -> Lattice {
        let ext = hi - lo;
        let h = ext.max_element().max(1e-6) / cells.max(1) as f32;
        let inner = (ext / h).ceil().as_uvec3().min(UVec3::splat(cells + 1));
        let need = (reach / h).ceil() + 1.0;
        let pad = if need.is_finite() { (need as u32).clamp(3, LATTICE_PAD_MAX) } else { LATTICE_PAD_MAX };
        Lattice {
            origin: lo - Vec3::splat(pad as f32 * h),
            h,
            dims: inner + UVec3::splat(1 + 2 * pad),
            pad,
        }
    }

    /// Where distances clamp (local units): [`LATTICE_BAND`] nodes, or the
    /// pad and one if more, so the flow's band is inside the exact part.
    pub fn band(&self) -> f32 {
        LATTICE_BAND.max(self.pad as f32 + 1.0) * self.h
    }

    pub fn nodes(&self) -> usize {
        self.dims.x as usize * self.dims.y as usize * self.dims.z as usize
    }
}

/// Mirrors WGSL `struct SolidParams` (wgsl/shared/solid.wgsl): one mesh
/// collider's lattice and this frame's vertex blends.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct SolidParams {
    /// The lattice's local origin and node spacing.
    pub lattice: Vec4,
    /// (nodes along x, y, z, the lattice's first node in csdf).
    pub dims: UVec4,
    /// (vertices, deforming 0 / 1, triangles, 0).
    pub counts: UVec4,
    /// This frame's blend (weight, slot a, slot b, band).
    pub now: Vec4,
    /// The frame before's blend (weight, slot a, slot b, how far off a face
    /// its sides are tested for being buried).
    pub before: Vec4,
}

/// Mirrors WGSL `struct Collider` (wgsl/shared/collider.wgsl).
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct ColliderGpu {
    /// (shape kind, slip: 0 free / 1 stick, 0, 0).
    pub kind: UVec4,
    pub shape: Vec4,
    /// World to local rows at this frame (w: the translation).
    pub inv0: Vec4,
    pub inv1: Vec4,
    pub inv2: Vec4,
    /// Local to world rows at the frame before.
    pub prev0: Vec4,
    pub prev1: Vec4,
    pub prev2: Vec4,
    /// (uniform scale now, a mesh lattice's pad (nodes), 0, 0).
    pub scale: Vec4,
    /// A mesh's lattice: (nodes along x, y, z, its first node in csdf).
    pub lat: UVec4,
}

/// Mirrors WGSL `struct ColliderParams`: the colliders at one frame.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct ColliderParams {
    /// (colliders, 0, 0, 0).
    pub count: UVec4,
    /// (band, eps, 1 / dt, 0).
    pub tune: Vec4,
    pub colliders: [ColliderGpu; MAX_COLLIDERS],
}

/// Mirrors WGSL `struct CollideRange`: (particles, kind: 0 markers / 1
/// controls / 2 vortices, march from `old` (1) or push out only (0), 0).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct CollideRange {
    pub r: UVec4,
}

impl ColliderParams {
    /// The scene's colliders at `frame` (their pose there and the frame before).
    pub fn at(scene: &Scene, frame: u32) -> Self {
        ColliderScene::of(scene).at(frame)
    }
}

/// One mesh collider: which collider, its lattice and where the lattice
/// starts in csdf, and its mesh.
#[derive(Clone, Debug)]
pub struct Solid {
    pub k: usize,
    pub lattice: Lattice,
    pub offset: u32,
    pub mesh: Arc<SolidMesh>,
}

/// What the colliders' parameters are made from, kept by both executors.
#[derive(Clone, Debug)]
pub struct ColliderScene {
    pub colliders: Vec<crate::scene::Collider>,
    pub cell: f32,
    pub dt: f32,
    /// The mesh colliders, their lattices one after another in csdf.
    pub solids: Vec<Solid>,
}

impl ColliderScene {
    pub fn of(scene: &Scene) -> Self {
        let mut solids = Vec::new();
        let mut offset = 0u32;
        for (k, c) in scene.colliders.iter().enumerate() {
            if let (Some(lattice), Some(mesh)) = (Lattice::of(c, scene.grid().cell), c.loaded.clone()) {
                solids.push(Solid {
                    k,
                    lattice,
                    offset,
                    mesh,
                });
                offset += lattice.nodes() as u32;
            }
        }
        ColliderScene {
            colliders: scene.colliders.clone(),
            cell: scene.grid().cell,
            dt: scene.dt,
            solids,
        }
    }

    /// Nodes of every lattice together (csdf's length).
    pub fn lattice_nodes(&self) -> usize {
        self.solids.iter().map(|s| s.lattice.nodes()).sum()
    }

    /// Mesh collider `j`'s parameters at `frame`: its lattice, the vertex
    /// blend there and the frame before.
    pub fn solid_params(&self, j: usize, frame: u32) -> SolidParams {
        let s = &self.solids[j];
        let m = &s.mesh.mesh;
        // A blend at its second slot's end is that slot alone (so the frame
        // after a keyframe, the same shape, rebuilds nothing).
        let blend = |f: u32| match m.blend(f) {
            (_, b, w) if w >= 1.0 => Vec4::new(0.0, b as f32, b as f32, 0.0),
            (a, b, w) => Vec4::new(w, a as f32, b as f32, 0.0),
        };
        let l = &s.lattice;
        SolidParams {
            lattice: l.origin.extend(l.h),
            dims: l.dims.extend(s.offset),
            counts: UVec4::new(
                m.mesh.positions.len() as u32,
                m.deforming() as u32,
                s.mesh.bvh.tris.len() as u32,
                0,
            ),
            now: blend(frame).with_w(l.band()),
            before: blend(frame.saturating_sub(1)).with_w(s.mesh.bury_step()),
        }
    }

    /// The colliders at `frame` (their pose there and the frame before).
    pub fn at(&self, frame: u32) -> ColliderParams {
        let cell = self.cell;
        let mut colliders = [ColliderGpu::default(); MAX_COLLIDERS];
        for (k, (c, g)) in self.colliders.iter().zip(colliders.iter_mut()).enumerate() {
            let now = c.pose(frame);
            let before = c.pose(frame.saturating_sub(1));
            let (mut kind, mut shape) = c.shape().gpu();
            let mut lat = UVec4::ZERO;
            let mut pad = 0.0;
            if let Some(s) = self.solids.iter().find(|s| s.k == k) {
                pad = s.lattice.pad as f32;
                kind = MESH_KIND;
                shape = s.lattice.origin.extend(s.lattice.h).to_array();
                lat = s.lattice.dims.extend(s.offset);
            }
            // local = R^T (x − p) / s, rows of R^T / s.
            let m = Mat3::from_quat(now.rotation).transpose() * (1.0 / now.scale);
            let t = -(m * now.position);
            let row = |k: usize| Vec3::new(m.x_axis[k], m.y_axis[k], m.z_axis[k]).extend(t[k]);
            // x_prev = R' (s' l) + p', rows of s' R'.
            let pm = Mat3::from_quat(before.rotation) * before.scale;
            let prow = |k: usize| Vec3::new(pm.x_axis[k], pm.y_axis[k], pm.z_axis[k]).extend(before.position[k]);
            *g = ColliderGpu {
                kind: UVec4::new(kind, (c.slip == Slip::Stick) as u32, 0, 0),
                shape: Vec4::from_array(shape),
                inv0: row(0),
                inv1: row(1),
                inv2: row(2),
                prev0: prow(0),
                prev1: prow(1),
                prev2: prow(2),
                scale: Vec4::new(now.scale, pad, 0.0, 0.0),
                lat,
            };
        }
        ColliderParams {
            count: UVec4::new(self.colliders.len() as u32, 0, 0, 0),
            tune: Vec4::new(BAND_CELLS * cell, EPS_CELLS * cell, 1.0 / self.dt, 0.0),
            colliders,
        }
    }
}

// ---- CPU twins ----

/// WGSL `collider_local`: (distance, gradient) of the local shape at `p`.
pub fn collider_local(kind: u32, s: Vec4, p: Vec3) -> (f32, Vec3) {
    match kind {
        0 => {
            let l = p.length();
            let g = if l > 0.0 { p / l } else { Vec3::Y };
            (l - s.x, g)
        }
        1 => {
            let q = p.abs() - s.truncate();
            let sg = Vec3::select(p.cmpge(Vec3::ZERO), Vec3::ONE, Vec3::NEG_ONE);
            let m = q.x.max(q.y.max(q.z));
            if m > 0.0 {
                let o = q.max(Vec3::ZERO);
                let l = o.length();
                return (l, sg * o / l);
            }
            let g = if q.y > q.x && q.y >= q.z {
                Vec3::new(0.0, sg.y, 0.0)
            } else if q.z > q.x && q.z > q.y {
                Vec3::new(0.0, 0.0, sg.z)
            } else {
                Vec3::new(sg.x, 0.0, 0.0)
            };
            (m, g)
        }
        2 => {
            let r = glam::Vec2::new(p.x, p.z).length();
            let radial = if r > 0.0 { Vec3::new(p.x / r, 0.0, p.z / r) } else { Vec3::X };
            let q = glam::Vec2::new(r - s.x, p.y);
            let l = q.length();
            let g = if l > 0.0 {
                radial * (q.x / l) + Vec3::new(0.0, q.y / l, 0.0)
            } else {
                radial
            };
            (l - s.y, g)
        }
        _ => {
            let y = p.y.clamp(-s.x, s.x);
            let v = p - Vec3::new(0.0, y, 0.0);
            let l = v.length();
            let g = if l > 0.0 { v / l } else { Vec3::X };
            (l - s.y, g)
        }
    }
}

/// A node of `c`'s lattice (far outside, [`LATTICE_UNSET`], where `csdf`
/// has no such node: no lattice given, as for a twin of analytic colliders).
fn lattice_node(c: &ColliderGpu, csdf: &[Vec4], i: UVec3) -> Vec4 {
    let d = c.lat;
    let at = d.w as usize + (i.x + d.x * (i.y + d.y * i.z)) as usize;
    csdf.get(at).copied().unwrap_or(Vec4::new(LATTICE_UNSET, 0.0, 0.0, 0.0))
}

/// What a lattice node holds before its first build: far outside.
pub const LATTICE_UNSET: f32 = 1.0e30;

/// WGSL `mix`: a (1 − t) + b t.
fn mix<T: std::ops::Mul<f32, Output = T> + std::ops::Add<Output = T>>(a: T, b: T, t: f32) -> T {
    a * (1.0 - t) + b * t
}

/// WGSL `collider_mesh`: mesh collider `c` at local `p`: (distance,
/// gradient, the surface's local displacement over the frame), from its
/// lattice in `csdf` (outside it, the distance to the mesh's box).
pub fn collider_mesh(c: &ColliderGpu, csdf: &[Vec4], p: Vec3) -> (f32, Vec3, Vec3) {
    let o = c.shape.truncate();
    let h = c.shape.w;
    let dims = c.lat.truncate();
    let u = (p - o) / h;
    let top = (dims - UVec3::ONE).as_vec3();
    let pad = c.scale.y;
    if u.cmplt(Vec3::ZERO).any() || u.cmpgt(top).any() {
        let lo = o + pad * h;
        let hi = o + (top - pad) * h;
        let (d, g) = collider_local(1, ((hi - lo) * 0.5).extend(0.0), p - (lo + hi) * 0.5);
        return (d, g, Vec3::ZERO);
    }
    let i = u.floor().as_uvec3().min(dims - UVec3::splat(2));
    let f = u - i.as_vec3();
    let n = |x: u32, y: u32, z: u32| lattice_node(c, csdf, i + UVec3::new(x, y, z));
    let (c000, c100, c010, c110) = (n(0, 0, 0), n(1, 0, 0), n(0, 1, 0), n(1, 1, 0));
    let (c001, c101, c011, c111) = (n(0, 0, 1), n(1, 0, 1), n(0, 1, 1), n(1, 1, 1));
    let (x00, x10) = (mix(c000, c100, f.x), mix(c010, c110, f.x));
    let (x01, x11) = (mix(c001, c101, f.x), mix(c011, c111, f.x));
    let (y0, y1) = (mix(x00, x10, f.y), mix(x01, x11, f.y));
    let v = mix(y0, y1, f.z);
    let gx = mix(
        mix(c100.x - c000.x, c110.x - c010.x, f.y),
        mix(c101.x - c001.x, c111.x - c011.x, f.y),
        f.z,
    );
    let gy = mix(x10.x - x00.x, x11.x - x01.x, f.z);
    let gz = y1.x - y0.x;
    (v.x, Vec3::new(gx, gy, gz) / h, Vec3::new(v.y, v.z, v.w))
}

/// WGSL `collider_local_k`: (distance, gradient) of `c` at local `p`.
fn collider_local_k(c: &ColliderGpu, csdf: &[Vec4], p: Vec3) -> (f32, Vec3) {
    if c.kind.x == MESH_KIND {
        let (d, g, _) = collider_mesh(c, csdf, p);
        return (d, g);
    }
    collider_local(c.kind.x, c.shape, p)
}

fn to_local(c: &ColliderGpu, x: Vec3) -> Vec3 {
    Vec3::new(
        c.inv0.truncate().dot(x) + c.inv0.w,
        c.inv1.truncate().dot(x) + c.inv1.w,
        c.inv2.truncate().dot(x) + c.inv2.w,
    )
}

/// WGSL `collider_sdf`: (world distance, unit outward normal) of `c` at `x`.
pub fn collider_sdf(c: &ColliderGpu, csdf: &[Vec4], x: Vec3) -> (f32, Vec3) {
    let (d, g) = collider_local_k(c, csdf, to_local(c, x));
    let gw = (c.inv0.truncate() * g.x + c.inv1.truncate() * g.y + c.inv2.truncate() * g.z) * c.scale.x;
    let gl = gw.length();
    (d * c.scale.x, if gl > 0.0 { gw / gl } else { Vec3::Y })
}

/// WGSL `LATTICE_ESCAPE`: how far (nodes, each axis) a particle stuck
/// inside a mesh collider may jump.
pub const LATTICE_ESCAPE: i32 = 3;

/// WGSL `collider_escape`: the nearest node of mesh collider `c`'s lattice
/// within [`LATTICE_ESCAPE`] nodes of `x` whose distance is at least `eps`,
/// in world coordinates (`x` when there is none).
pub fn collider_escape(c: &ColliderGpu, csdf: &[Vec4], x: Vec3, eps: f32) -> Vec3 {
    let l = to_local(c, x);
    let (o, h) = (c.shape.truncate(), c.shape.w);
    let dims = c.lat.truncate().as_ivec3();
    let at = ((l - o) / h + 0.5).floor().as_ivec3();
    let need = eps / c.scale.x;
    let r = LATTICE_ESCAPE;
    let mut best = (3.0e38f32, l);
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                let i = at + glam::IVec3::new(dx, dy, dz);
                if i.cmplt(glam::IVec3::ZERO).any() || i.cmpge(dims).any() {
                    continue;
                }
                if lattice_node(c, csdf, i.as_uvec3()).x < need {
                    continue;
                }
                let q = o + i.as_vec3() * h;
                let e = (q - l).dot(q - l);
                if e < best.0 {
                    best = (e, q);
                }
            }
        }
    }
    if best.0 == 3.0e38 {
        return x;
    }
    let v = best.1 - Vec3::new(c.inv0.w, c.inv1.w, c.inv2.w);
    (c.inv0.truncate() * v.x + c.inv1.truncate() * v.y + c.inv2.truncate() * v.z) * (c.scale.x * c.scale.x)
}

/// WGSL `collider_in_reach`: whether the flow is corrected against `c` at
/// `x` (a mesh: only within its lattice, where its distance is its own and
/// not its box's).
pub fn collider_in_reach(c: &ColliderGpu, x: Vec3) -> bool {
    if c.kind.x != MESH_KIND {
        return true;
    }
    let u = (to_local(c, x) - c.shape.truncate()) / c.shape.w;
    let top = (c.lat.truncate() - UVec3::ONE).as_vec3();
    !(u.cmplt(Vec3::ZERO).any() || u.cmpgt(top).any())
}

/// WGSL `collider_push`: how far a push moves a particle at `x`, `d` from
/// `c`: eps − d for an analytic collider (onto φ = eps); on a mesh's lattice
/// a Newton step (eps − d) / |∇φ|, at most a lattice cell more than that.
pub fn collider_push(c: &ColliderGpu, csdf: &[Vec4], x: Vec3, d: f32, eps: f32) -> f32 {
    if c.kind.x != MESH_KIND {
        return eps - d;
    }
    ((eps - d) / collider_gain(c, csdf, x)).min(eps - d + c.shape.w * c.scale.x)
}

/// WGSL `collider_gain`: 1 for an analytic collider; a mesh's lattice
/// gradient length at `x` (at least ¼), the push-out's Newton divisor.
pub fn collider_gain(c: &ColliderGpu, csdf: &[Vec4], x: Vec3) -> f32 {
    if c.kind.x != MESH_KIND {
        return 1.0;
    }
    collider_mesh(c, csdf, to_local(c, x)).1.length().max(0.25)
}

/// WGSL `collider_velocity`: the collider's velocity at `x`.
pub fn collider_velocity(c: &ColliderGpu, csdf: &[Vec4], inv_dt: f32, x: Vec3) -> Vec3 {
    let mut l = to_local(c, x);
    if c.kind.x == MESH_KIND {
        l -= collider_mesh(c, csdf, l).2;
    }
    let xp = Vec3::new(
        c.prev0.truncate().dot(l) + c.prev0.w,
        c.prev1.truncate().dot(l) + c.prev1.w,
        c.prev2.truncate().dot(l) + c.prev2.w,
    );
    (x - xp) * inv_dt
}

/// WGSL `union_sdf`: the nearest collider's (distance, normal) and its index.
pub fn union_sdf(cp: &ColliderParams, csdf: &[Vec4], x: Vec3) -> (f32, Vec3, usize) {
    let mut best = (3.0e38f32, Vec3::Y, 0usize);
    for k in 0..cp.count.x as usize {
        let (d, n) = collider_sdf(&cp.colliders[k], csdf, x);
        if d < best.0 {
            best = (d, n, k);
        }
    }
    best
}

/// WGSL `collider_slip`: velocity `v` at `x` against `c` (normal `n`).
pub fn collider_slip(c: &ColliderGpu, csdf: &[Vec4], inv_dt: f32, x: Vec3, n: Vec3, v: Vec3) -> Vec3 {
    let uc = collider_velocity(c, csdf, inv_dt, x);
    if c.kind.y == 1 {
        return uc;
    }
    let vn = (v - uc).dot(n);
    if vn < 0.0 {
        v - vn * n
    } else {
        v
    }
}

/// One cell of [`collider_flow`]: the kernel's thread.
fn flow_one(cp: &ColliderParams, csdf: &[Vec4], sim: &SimParams, i: usize, v: &mut Vec4) {
    let g = sim.grid();
    let x = g.cell_centre(g.coord(i));
    let mut u = v3(*v);
    for c in &cp.colliders[..cp.count.x as usize] {
        let (d, n) = collider_sdf(c, csdf, x);
        if d < cp.tune.x && collider_in_reach(c, x) {
            u = collider_slip(c, csdf, cp.tune.z, x, n, u);
        }
    }
    *v = u.extend(v.w);
}

/// Twin of `collider_flow.wgsl`: the grid the markers move on, slipped near
/// the colliders.
pub fn collider_flow(cp: &ColliderParams, csdf: &[Vec4], sim: &SimParams, velocity: &mut [Vec4]) {
    for (i, v) in velocity[..sim.grid.n_cells as usize].iter_mut().enumerate() {
        flow_one(cp, csdf, sim, i, v);
    }
}

/// One particle of [`collide`]: the kernel's thread; returns (contact, inside).
fn collide_one(
    cp: &ColliderParams,
    csdf: &[Vec4],
    cr: &CollideRange,
    old: Vec4,
    pos: &mut Vec4,
    vel: &mut Vec4,
) -> (bool, bool) {
    let p = *pos;
    let x1 = v3(p);
    if !x1.is_finite() {
        return (false, false);
    }
    let eps = cp.tune.y;
    let mut x = x1;
    let mut contact = false;
    let x0 = v3(old);
    if cr.r.z == 1 && x0.is_finite() && union_sdf(cp, csdf, x0).0 > 0.25 * eps {
        let seg = x1 - x0;
        let len = seg.length();
        if len > 0.0 {
            let dir = seg / len;
            let mut t = 0.0f32;
            for k in 0..MARCH {
                let q = x0 + dir * t;
                let d = union_sdf(cp, csdf, q).0;
                if d <= 0.25 * eps {
                    x = q;
                    contact = true;
                    break;
                }
                t += d;
                if t >= len {
                    break;
                }
                if k + 1 == MARCH {
                    x = x0 + dir * t;
                    contact = true;
                }
            }
        }
    }
    let mut d = union_sdf(cp, csdf, x);
    for _ in 0..PUSH {
        if d.0 >= 0.5 * eps {
            break;
        }
        x += d.1 * collider_push(&cp.colliders[d.2], csdf, x, d.0, eps);
        contact = true;
        d = union_sdf(cp, csdf, x);
    }
    if d.0 < 0.5 * eps && cp.colliders[d.2].kind.x == MESH_KIND {
        x = collider_escape(&cp.colliders[d.2], csdf, x, eps);
        d = union_sdf(cp, csdf, x);
    }
    if d.0 < 0.0 && cr.r.z == 1 && x0.is_finite() {
        let d0 = union_sdf(cp, csdf, x0);
        if d0.0 >= 0.0 {
            x = x0;
            d = d0;
        }
    }
    if contact {
        *pos = x.extend(p.w);
        let v = *vel;
        *vel = collider_slip(&cp.colliders[d.2], csdf, cp.tune.z, x, d.1, v3(v)).extend(v.w);
    }
    (contact, d.0 < 0.0)
}

/// The `counts` slot a contact of particle kind `kind` adds to.
fn contact_slot(kind: u32) -> usize {
    match kind {
        0 => 0,
        1 => 2,
        _ => 3,
    }
}

/// Twin of `collide.wgsl` over one range: `old` the positions at the
/// frame's start, `counts` [markers stopped or pushed, markers inside after,
/// control particles stopped or pushed, vortices stopped or pushed].
pub fn collide(
    cp: &ColliderParams,
    csdf: &[Vec4],
    cr: &CollideRange,
    old: &[Vec4],
    positions: &mut [Vec4],
    velocities: &mut [Vec4],
    counts: &mut [u32],
) {
    for i in 0..cr.r.x as usize {
        let o = old.get(i).copied().unwrap_or(Vec4::NAN);
        let (c, inside) = collide_one(cp, csdf, cr, o, &mut positions[i], &mut velocities[i]);
        counts[contact_slot(cr.r.y)] += c as u32;
        counts[1] += (cr.r.y == 0 && inside) as u32;
    }
}

/// [`collide`] on every core (the same bits: particles are independent; the
/// counts are integer sums).
fn collide_par(
    cp: &ColliderParams,
    csdf: &[Vec4],
    cr: &CollideRange,
    old: &[Vec4],
    pos: &mut [Vec4],
    vel: &mut [Vec4],
    counts: &mut [u32],
) {
    use rayon::prelude::*;
    let n = cr.r.x as usize;
    let (c, inside) = pos[..n]
        .par_chunks_mut(8192)
        .zip(vel[..n].par_chunks_mut(8192))
        .enumerate()
        .map(|(k, (p, v))| {
            let mut acc = (0u32, 0u32);
            for (j, (p, v)) in p.iter_mut().zip(v).enumerate() {
                let o = old.get(k * 8192 + j).copied().unwrap_or(Vec4::NAN);
                let (c, i) = collide_one(cp, csdf, cr, o, p, v);
                acc.0 += c as u32;
                acc.1 += i as u32;
            }
            acc
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    counts[contact_slot(cr.r.y)] += c;
    if cr.r.y == 0 {
        counts[1] += inside;
    }
}

/// Twin of `collider_mesh_pose.wgsl`: a mesh collider's local vertices at
/// this frame (`posed`) and the frame before (`prev`), each the blend of two
/// slots of `keys` (slot 0 the rest shape).
pub fn collider_mesh_pose(sp: &SolidParams, keys: &[Vec4], posed: &mut [Vec4], prev: &mut [Vec4]) {
    let n = sp.counts.x as usize;
    let blend = |b: Vec4, v: usize| {
        let ka = v3(keys[b.y as usize * n + v]);
        let kb = v3(keys[b.z as usize * n + v]);
        (ka * (1.0 - b.x) + kb * b.x).extend(0.0)
    };
    for v in 0..n {
        posed[v] = blend(sp.now, v);
        prev[v] = blend(sp.before, v);
    }
}

/// Twin of `collider_mesh_faces.wgsl`: the triangles with each one buried
/// inside the solid at the posed vertices marked in w ([`buried`]).
pub fn collider_mesh_faces(
    sp: &SolidParams,
    faces: &mut [[u32; 4]],
    posed: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
) {
    use rayon::prelude::*;
    let n = sp.counts.z as usize;
    faces[..n].par_iter_mut().zip(&tris[..n]).for_each(|(f, &t)| {
        *f = [t[0], t[1], t[2], buried(t, sp.before.w, posed, tris, topo, nodes) as u32];
    });
}

/// Twin of `collider_mesh_sdf.wgsl`: a mesh collider's lattice nodes
/// (distance, and for a deforming mesh the nearest surface point's local
/// displacement over the frame) into `csdf` from its first node on. Nodes
/// in parallel; each is computed exactly as the kernel's thread does.
#[allow(clippy::too_many_arguments)]
pub fn collider_mesh_sdf(
    sp: &SolidParams,
    prev: &[Vec4],
    posed: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
    csdf: &mut [Vec4],
) {
    use rayon::prelude::*;
    let d = sp.dims;
    let n = (d.x * d.y * d.z) as usize;
    let band = sp.now.w;
    let out = &mut csdf[d.w as usize..d.w as usize + n];
    out.par_iter_mut().enumerate().for_each(|(i, o)| {
        let i = i as u32;
        let c = UVec3::new(i % d.x, (i / d.x) % d.y, i / (d.x * d.y));
        let q = sp.lattice.truncate() + c.as_vec3() * sp.lattice.w;
        let w = winding(q, posed, tris, topo, nodes);
        let limit2 = if w > 0.5 { 3.0e38 } else { band * band };
        let (d2, tri) = nearest(q, limit2, posed, tris, topo, nodes);
        let dist = d2.sqrt();
        let mut delta = Vec3::ZERO;
        if sp.counts.y == 1 && tri != u32::MAX {
            let t = tris[tri as usize].map(|v| v as usize);
            let b = tri_bary(q, v3(posed[t[0]]), v3(posed[t[1]]), v3(posed[t[2]]));
            delta = v3(posed[t[0]] - prev[t[0]]) * b.x + v3(posed[t[1]] - prev[t[1]]) * b.y + v3(posed[t[2]] - prev[t[2]]) * b.z;
        }
        *o = Vec4::new(if w > 0.5 { -dist } else { dist }, delta.x, delta.y, delta.z);
    });
}

/// One mesh collider's tree and vertices, on the CPU: what its
/// lattice is rebuilt from, and the blend it was last built for.
#[derive(Debug)]
pub struct SolidCpu {
    pub keys: Vec<Vec4>,
    pub posed: Vec<Vec4>,
    pub prev: Vec<Vec4>,
    pub tris: Vec<[u32; 4]>,
    /// The triangles with their buried faces marked (what the lattice reads).
    pub faces: Vec<[u32; 4]>,
    pub topo: Vec<[u32; 2]>,
    /// (first node, count) per tree level, root first.
    pub levels: Vec<(u32, u32)>,
    pub nodes: Vec<BvhNode>,
    /// (this frame's blend, the frame before's) the lattice holds.
    pub built: Option<Blends>,
}

impl SolidCpu {
    pub fn new(s: &Solid) -> Self {
        let n = s.mesh.mesh.mesh.positions.len();
        SolidCpu {
            keys: s.mesh.mesh.slots(),
            posed: vec![Vec4::ZERO; n],
            prev: vec![Vec4::ZERO; n],
            tris: s.mesh.bvh.tris.clone(),
            faces: s.mesh.bvh.tris.clone(),
            topo: s.mesh.bvh.topo.clone(),
            levels: s.mesh.bvh.levels.clone(),
            nodes: vec![BvhNode::default(); s.mesh.bvh.topo.len()],
            built: None,
        }
    }

    /// The lattice for `sp` into `csdf`, unless it already holds that blend.
    pub fn rebuild(&mut self, sp: &SolidParams, csdf: &mut [Vec4]) {
        if self.built == Some((sp.now, sp.before)) {
            return;
        }
        collider_mesh_pose(sp, &self.keys, &mut self.posed, &mut self.prev);
        let base = refit_params(sp, self.tris.len(), self.topo.len());
        for &(first, count) in self.levels.iter().rev() {
            let mp = MeshParams { first, count, ..base };
            mesh_refit(&mp, &self.posed, &self.tris, &self.topo, &mut self.nodes);
        }
        collider_mesh_faces(sp, &mut self.faces, &self.posed, &self.tris, &self.topo, &self.nodes);
        collider_mesh_sdf(sp, &self.prev, &self.posed, &self.faces, &self.topo, &self.nodes, csdf);
        self.built = Some((sp.now, sp.before));
    }
}

/// The refit's parameters for a mesh collider (its levels set per dispatch).
fn refit_params(sp: &SolidParams, tris: usize, nodes: usize) -> MeshParams {
    MeshParams {
        n_verts: sp.counts.x,
        n_tris: tris as u32,
        n_nodes: nodes as u32,
        ..Default::default()
    }
}

/// WGSL `COLLIDER_TARGET_TRIES`: target particles tried for a stand-in.
pub const TARGET_TRIES: u32 = 32;

/// Twin of `collider_targets.wgsl`: each target particle inside a collider
/// takes the place of the first of [`TARGET_TRIES`] hash-chosen ones outside.
pub fn collider_targets(
    cp: &ColliderParams,
    csdf: &[Vec4],
    sim: &SimParams,
    frame: &FrameParams,
    target_local: &mut [Vec4],
    target_world: &mut [Vec4],
) {
    let n = sim.n_controls;
    for i in 0..n as usize {
        if union_sdf(cp, csdf, v3(target_world[i])).0 >= 0.0 {
            continue;
        }
        for t in 0..TARGET_TRIES {
            let j = (hash(sim.seed, frame.frame, stage::COLLIDER_TARGETS, i as u32 * TARGET_TRIES + t) % n) as usize;
            let w = target_world[j];
            if union_sdf(cp, csdf, v3(w)).0 >= 0.0 {
                target_local[i] = target_local[j];
                target_world[i] = w;
                break;
            }
        }
    }
}

/// The CPU executor's collider targets.
pub fn run_cpu_targets(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let Some(c) = s.colliders.as_ref() else { return };
    let sim = s.sim;
    collider_targets(&c.params, &c.csdf, &sim, fp, &mut s.target_local, &mut s.target_world);
}

/// The colliders' state on the CPU (scenes with `[[collider]]` only).
#[derive(Debug)]
pub struct CollidersCpu {
    /// Marker and control positions at the frame's start.
    pub marker_start: Vec<Vec4>,
    pub control_start: Vec<Vec4>,
    /// This frame's counts (see [`collide`]).
    pub counts: [u32; 4],
    pub params: ColliderParams,
    /// The mesh colliders' lattices (one placeholder node without any).
    pub csdf: Vec<Vec4>,
    pub solids: Vec<SolidCpu>,
    pub scene: ColliderScene,
}

impl CollidersCpu {
    pub fn new(scene: &Scene, sim: &SimParams) -> Result<Self> {
        let cs = ColliderScene::of(scene);
        Ok(CollidersCpu {
            marker_start: crate::host::try_vec("colliders.marker_start", sim.n_markers as usize, Vec4::NAN)?,
            control_start: vec![Vec4::NAN; sim.n_controls as usize],
            counts: [0; 4],
            params: cs.at(0),
            csdf: crate::host::try_vec(
                "colliders.sdf",
                cs.lattice_nodes().max(1),
                Vec4::new(LATTICE_UNSET, 0.0, 0.0, 0.0),
            )?,
            solids: cs.solids.iter().map(SolidCpu::new).collect(),
            scene: cs,
        })
    }
}

/// The CPU executor's collider sdf: each mesh collider's lattice rebuilt
/// where its vertex blend changed (every one on the first frame run).
pub fn run_cpu_sdf(s: &mut crate::sim::cpu::CpuSim, frame: u32) {
    let Some(c) = s.colliders.as_mut() else { return };
    for (j, solid) in c.solids.iter_mut().enumerate() {
        solid.rebuild(&c.scene.solid_params(j, frame), &mut c.csdf);
    }
}

/// The CPU executor's frame start: the positions kept, the counts cleared.
pub fn run_cpu_begin(s: &mut crate::sim::cpu::CpuSim, frame: u32) {
    let Some(c) = s.colliders.as_mut() else { return };
    let scene_params = c.scene.at(frame);
    c.marker_start.copy_from_slice(&s.marker_pos);
    c.control_start.copy_from_slice(&s.control_pos);
    c.counts = [0; 4];
    c.params = scene_params;
}

/// The CPU executor's collider flow.
pub fn run_cpu_flow(s: &mut crate::sim::cpu::CpuSim) {
    use rayon::prelude::*;
    let Some(c) = s.colliders.take() else { return };
    let sim = s.sim;
    let parallel = s.parallel;
    let grid = s.advect_grid_mut();
    if parallel {
        grid.par_iter_mut().enumerate().for_each(|(i, v)| flow_one(&c.params, &c.csdf, &sim, i, v));
    } else {
        collider_flow(&c.params, &c.csdf, &sim, grid);
    }
    s.colliders = Some(c);
}

/// The CPU executor's colliders: vortices, control particles, then markers.
pub fn run_cpu_collide(s: &mut crate::sim::cpu::CpuSim) {
    let parallel = s.parallel;
    let Some(c) = s.colliders.as_mut() else { return };
    let (cp, csdf) = (&c.params, &c.csdf);
    let run = |cr: CollideRange, o: &[Vec4], p: &mut [Vec4], v: &mut [Vec4], n: &mut [u32; 4]| match parallel {
        true => collide_par(cp, csdf, &cr, o, p, v, n),
        false => collide(cp, csdf, &cr, o, p, v, n),
    };
    if let Some(v) = s.vortex.as_mut() {
        let r = UVec4::new(v.pos.len() as u32, 2, 0, 0);
        run(CollideRange { r }, &[], &mut v.pos, &mut v.prev, &mut c.counts);
    }
    let r = UVec4::new(s.control_pos.len() as u32, 1, 1, 0);
    run(CollideRange { r }, &c.control_start, &mut s.control_pos, &mut s.control_vel, &mut c.counts);
    let r = UVec4::new(s.marker_pos.len() as u32, 0, 1, 0);
    run(CollideRange { r }, &c.marker_start, &mut s.marker_pos, &mut s.marker_vel, &mut c.counts);
}

// ---- GPU host ----

kernel! {
    /// `wgsl/colliders/collider_flow.wgsl`: one thread per grid cell.
    pub struct ColliderFlowBinds("colliders/collider_flow.wgsl", "wisp.collider_flow", WORKGROUP) {
        cp, csdf, sim, velocity
    }
}

kernel! {
    /// `wgsl/colliders/collide.wgsl`: one thread per particle.
    pub struct CollideBinds("colliders/collide.wgsl", "wisp.collide", WORKGROUP) {
        cp, csdf, cr, old, positions, velocities, counts
    }
}

kernel! {
    /// `wgsl/colliders/collider_targets.wgsl`: one thread per target particle.
    pub struct ColliderTargetsBinds("colliders/collider_targets.wgsl", "wisp.collider_targets", WORKGROUP) {
        cp, csdf, sim, frame, target_local, target_world
    }
}

kernel! {
    /// `wgsl/colliders/collider_mesh_pose.wgsl`: one thread per vertex.
    pub struct ColliderMeshPoseBinds("colliders/collider_mesh_pose.wgsl", "wisp.collider_mesh_pose", WORKGROUP) {
        sp, keys, posed, prev
    }
}

kernel! {
    /// `wgsl/colliders/collider_mesh_faces.wgsl`: one thread per triangle (two winding numbers).
    pub struct ColliderMeshFacesBinds("colliders/collider_mesh_faces.wgsl", "wisp.collider_mesh_faces", SDF_WORKGROUP) {
        sp, faces, posed, tris, topo, nodes
    }
}

kernel! {
    /// `wgsl/colliders/collider_mesh_sdf.wgsl`: one thread per lattice node (two tree walks).
    pub struct ColliderMeshSdfBinds("colliders/collider_mesh_sdf.wgsl", "wisp.collider_mesh_sdf", SDF_WORKGROUP) {
        sp, prev, posed, tris, topo, nodes, csdf
    }
}

/// Flow, collide, targets, then the collider sdf's own two (its refit is
/// the mesh targets' `mesh_refit`).
pub const KERNELS: &[Kernel] = &[
    ColliderFlowBinds::KERNEL,
    CollideBinds::KERNEL,
    ColliderTargetsBinds::KERNEL,
    ColliderMeshPoseBinds::KERNEL,
    ColliderMeshFacesBinds::KERNEL,
    ColliderMeshSdfBinds::KERNEL,
];

/// The collider sdf's pipelines, built only for scenes with a mesh collider.
#[derive(Debug)]
pub struct MeshPipelines {
    pub pose: wgpu::ComputePipeline,
    pub refit: wgpu::ComputePipeline,
    pub faces: wgpu::ComputePipeline,
    pub sdf: wgpu::ComputePipeline,
}

impl MeshPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(MeshPipelines {
            pose: ColliderMeshPoseBinds::KERNEL.pipeline(ctx)?,
            refit: super::mesh_targets::RefitBinds::KERNEL.pipeline(ctx)?,
            faces: ColliderMeshFacesBinds::KERNEL.pipeline(ctx)?,
            sdf: ColliderMeshSdfBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// (this frame's vertex blend, the frame before's): what a lattice is built for.
pub type Blends = (Vec4, Vec4);

/// One mesh collider's buffers and bind groups on the GPU.
#[derive(Debug)]
struct SolidGpu {
    sp_u: wgpu::Buffer,
    n_verts: u32,
    nodes: u32,
    pose: wgpu::BindGroup,
    /// (nodes in the level, bind group), deepest level first.
    refit: Vec<(u32, wgpu::BindGroup)>,
    n_tris: u32,
    faces: wgpu::BindGroup,
    sdf: wgpu::BindGroup,
    /// (the blends the lattice was built for, the blends the frame's start
    /// put in its parameters for the stage to build): the build is marked
    /// done only when the stage records it.
    state: std::sync::Mutex<(Option<Blends>, Option<Blends>)>,
    _buffers: Vec<wgpu::Buffer>,
}

impl SolidGpu {
    fn new(ctx: &GpuContext, p: &MeshPipelines, cs: &ColliderScene, j: usize, csdf: &wgpu::Buffer) -> Result<Self> {
        let s = &cs.solids[j];
        let sp = cs.solid_params(j, 0);
        let m = &s.mesh;
        let slots = m.mesh.slots();
        let limit = ctx.limits().max_storage_buffer_binding_size;
        if slots.len() as u64 * 16 > limit {
            return Err(WispError::TooLarge {
                what: format!(
                    "the vertex keyframes of collider[{}]'s mesh {} ({} vertices x {} slots)",
                    s.k,
                    m.mesh.mesh.path.display(),
                    m.mesh.mesh.positions.len(),
                    m.mesh.keyframes.len() + 1
                ),
                needed: slots.len() as u64 * 16,
                limit,
            });
        }
        let n_verts = sp.counts.x;
        let sp_u = ctx.uniform("wisp.collider_mesh", &sp);
        let keys = crate::twin::upload(ctx, "colliders.mesh.keys", &slots)?;
        let posed = ctx.storage_buffer("colliders.mesh.posed", n_verts as u64 * 16)?;
        let prev = ctx.storage_buffer("colliders.mesh.prev", n_verts as u64 * 16)?;
        let tris = crate::twin::upload(ctx, "colliders.mesh.tris", &m.bvh.tris)?;
        let topo = crate::twin::upload(ctx, "colliders.mesh.topo", &m.bvh.topo)?;
        let nodes = ctx.storage_buffer(
            "colliders.mesh.nodes",
            (m.bvh.topo.len() * std::mem::size_of::<BvhNode>()) as u64,
        )?;
        let pose = ColliderMeshPoseBinds {
            sp: whole(&sp_u),
            keys: whole(&keys),
            posed: whole(&posed),
            prev: whole(&prev),
        }
        .bind(ctx, &p.pose);
        let base = refit_params(&sp, m.bvh.tris.len(), m.bvh.topo.len());
        let mut levels = Vec::new();
        let refit = m
            .bvh
            .levels
            .iter()
            .rev()
            .map(|&(first, count)| {
                let u = ctx.uniform("wisp.collider_mesh.level", &MeshParams { first, count, ..base });
                let bg = super::mesh_targets::RefitBinds {
                    mp: whole(&u),
                    posed: whole(&posed),
                    tris: whole(&tris),
                    topo: whole(&topo),
                    nodes: whole(&nodes),
                }
                .bind(ctx, &p.refit);
                levels.push(u);
                (count, bg)
            })
            .collect();
        let faces_b = crate::twin::upload(ctx, "colliders.mesh.faces", &m.bvh.tris)?;
        let faces = ColliderMeshFacesBinds {
            sp: whole(&sp_u),
            faces: whole(&faces_b),
            posed: whole(&posed),
            tris: whole(&tris),
            topo: whole(&topo),
            nodes: whole(&nodes),
        }
        .bind(ctx, &p.faces);
        let sdf = ColliderMeshSdfBinds {
            sp: whole(&sp_u),
            prev: whole(&prev),
            posed: whole(&posed),
            tris: whole(&faces_b),
            topo: whole(&topo),
            nodes: whole(&nodes),
            csdf: whole(csdf),
        }
        .bind(ctx, &p.sdf);
        let mut buffers = vec![keys, posed, prev, tris, faces_b, topo, nodes];
        buffers.extend(levels);
        Ok(SolidGpu {
            sp_u,
            n_verts,
            nodes: s.lattice.nodes() as u32,
            pose,
            refit,
            n_tris: m.bvh.tris.len() as u32,
            faces,
            sdf,
            state: std::sync::Mutex::new((None, None)),
            _buffers: buffers,
        })
    }
}

#[derive(Debug)]
pub struct Pipelines {
    pub flow: wgpu::ComputePipeline,
    pub collide: wgpu::ComputePipeline,
    pub targets: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            flow: ColliderFlowBinds::KERNEL.pipeline(ctx)?,
            collide: CollideBinds::KERNEL.pipeline(ctx)?,
            targets: ColliderTargetsBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The colliders' buffers and bind groups.
#[derive(Debug)]
pub struct CollidersGpu {
    params_u: wgpu::Buffer,
    /// Marker and control positions at the frame's start.
    marker_start: SplitBuffer,
    control_start: wgpu::Buffer,
    /// [markers stopped or pushed, markers inside, controls, vortices] this frame.
    pub counts: wgpu::Buffer,
    flow: wgpu::BindGroup,
    targets: wgpu::BindGroup,
    n_targets: u32,
    /// (threads, bind group): vortices, control particles, then each marker range.
    collide: Vec<(u32, wgpu::BindGroup)>,
    cells: u32,
    _ranges: Vec<wgpu::Buffer>,
    /// The mesh colliders' lattices (one placeholder node without any).
    pub csdf: wgpu::Buffer,
    solids: Vec<SolidGpu>,
    scene: ColliderScene,
}

impl CollidersGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        core: &Core,
        scene: &Scene,
        vortex: Option<&super::vortices::VortexGpu>,
        meshes: Option<&MeshPipelines>,
    ) -> Result<Self> {
        let cs = ColliderScene::of(scene);
        let params_u = ctx.uniform("wisp.colliders", &cs.at(0));
        let csdf = ctx.storage_buffer("colliders.sdf", cs.lattice_nodes().max(1) as u64 * 16)?;
        if !cs.solids.is_empty() {
            // Far outside until the first build (only the collider sdf runs before it in a frame).
            let unset = vec![Vec4::new(LATTICE_UNSET, 0.0, 0.0, 0.0); cs.lattice_nodes()];
            crate::twin::write(ctx, &csdf, &unset);
        }
        let solids = match meshes {
            Some(mp) => (0..cs.solids.len())
                .map(|j| SolidGpu::new(ctx, mp, &cs, j, &csdf))
                .collect::<Result<Vec<_>>>()?,
            None => Vec::new(),
        };
        let marker_start = core.layout.buffer(ctx, "colliders.marker_start", 16)?;
        let control_start = ctx.storage_buffer("colliders.control_start", core.sim.n_controls as u64 * 16)?;
        let counts = ctx.storage_buffer("colliders.counts", 16)?;
        let flow = ColliderFlowBinds {
            cp: whole(&params_u),
            csdf: whole(&csdf),
            sim: whole(&core.sim_u),
            velocity: whole(&core.advect_velocity),
        }
        .bind(ctx, &p.flow);
        let targets = ColliderTargetsBinds {
            cp: whole(&params_u),
            csdf: whole(&csdf),
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            target_local: whole(&core.target_local),
            target_world: whole(&core.target_world),
        }
        .bind(ctx, &p.targets);
        let mut ranges = Vec::new();
        let mut collide = Vec::new();
        let mut add = |len: u32, kind: u32, march: u32, old: wgpu::BufferBinding, pos, vel| {
            let u = ctx.uniform(
                "wisp.collide_range",
                &CollideRange {
                    r: UVec4::new(len, kind, march, 0),
                },
            );
            let bg = CollideBinds {
                cp: whole(&params_u),
                csdf: whole(&csdf),
                cr: whole(&u),
                old,
                positions: pos,
                velocities: vel,
                counts: whole(&counts),
            }
            .bind(ctx, &p.collide);
            ranges.push(u);
            collide.push((len, bg));
        };
        if let Some(v) = vortex {
            add(
                v.vp.capacity,
                2,
                0,
                whole(&control_start),
                whole(&v.pos),
                whole(&v.prev),
            );
        }
        add(
            core.sim.n_controls,
            1,
            1,
            whole(&control_start),
            whole(&core.control_pos),
            whole(&core.control_vel),
        );
        for r in &core.ranges {
            add(
                r.rp.len,
                0,
                1,
                r.of(&marker_start),
                core.marker_pos_range(r),
                core.marker_vel_range(r),
            );
        }
        Ok(CollidersGpu {
            params_u,
            marker_start,
            control_start,
            counts,
            flow,
            targets,
            n_targets: core.sim.n_controls,
            collide,
            cells: core.sim.grid.n_cells,
            _ranges: ranges,
            csdf,
            solids,
            scene: cs,
        })
    }

    /// The frame's start: the colliders' poses for `frame`, the positions
    /// kept, the counts cleared.
    pub fn begin_frame(&self, ctx: &GpuContext, core: &Core, frame: u32, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        ctx.copy_uniform(enc, &self.params_u, &self.scene.at(frame), "collider parameters")?;
        for (j, s) in self.solids.iter().enumerate() {
            let sp = self.scene.solid_params(j, frame);
            let mut st = s.state.lock().unwrap_or_else(|e| e.into_inner());
            let tag = (sp.now, sp.before);
            st.1 = None;
            if st.0 != Some(tag) {
                ctx.copy_uniform(enc, &s.sp_u, &sp, "collider mesh parameters")?;
                st.1 = Some(tag);
            }
        }
        for (src, dst) in core.marker_pos.buffers().iter().zip(self.marker_start.buffers()) {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, src.size().min(dst.size()));
        }
        let n = core.control_pos.size().min(self.control_start.size());
        enc.copy_buffer_to_buffer(&core.control_pos, 0, &self.control_start, 0, n);
        enc.clear_buffer(&self.counts, 0, None);
        Ok(())
    }

    /// The collider sdf: each mesh collider's lattice rebuilt (vertices
    /// posed, tree refitted, nodes) where the frame's start found its vertex
    /// blend changed since it was last built (every one on the first frame).
    pub fn record_sdf(&self, p: &MeshPipelines, enc: &mut wgpu::CommandEncoder) {
        for s in &self.solids {
            let mut st = s.state.lock().unwrap_or_else(|e| e.into_inner());
            let Some(tag) = st.1.take() else { continue };
            ColliderMeshPoseBinds::KERNEL.dispatch(enc, &p.pose, &s.pose, s.n_verts as usize);
            for (count, bg) in &s.refit {
                super::mesh_targets::RefitBinds::KERNEL.dispatch(enc, &p.refit, bg, *count as usize);
            }
            ColliderMeshFacesBinds::KERNEL.dispatch(enc, &p.faces, &s.faces, s.n_tris as usize);
            ColliderMeshSdfBinds::KERNEL.dispatch(enc, &p.sdf, &s.sdf, s.nodes as usize);
            st.0 = Some(tag);
        }
    }

    /// The collider flow onto the grid the markers move on.
    pub fn record_flow(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        ColliderFlowBinds::KERNEL.dispatch(enc, &p.flow, &self.flow, self.cells as usize);
    }

    /// Target particles inside a collider replaced.
    pub fn record_targets(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        ColliderTargetsBinds::KERNEL.dispatch(enc, &p.targets, &self.targets, self.n_targets as usize);
    }

    /// Every particle against the colliders.
    pub fn record_collide(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (len, bg) in &self.collide {
            CollideBinds::KERNEL.dispatch(enc, &p.collide, bg, *len as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Stream;

    fn scene() -> Scene {
        let text = "frames = 30\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 16\n\
             [[emitter]]\nshape = \"box\"\ncenter = [-0.7, -0.7, -0.7]\nsize = [0.2, 0.2, 0.2]\nmarkers = 500\n\
             [control]\ncount = 50\n[[target]]\nshape = \"sphere\"\nradius = 0.2\n[[target.keyframe]]\nframe = 0\nposition = [0.7, 0.7, 0.7]\n\
             [[collider]]\nshape = \"box\"\nsize = [0.3, 0.5, 0.2]\n[[collider.keyframe]]\nframe = 0\nrotation = [10.0, 30.0, 0.0]\n\
             [[collider.keyframe]]\nframe = 20\nposition = [0.1, 0.2, 0.0]\nrotation = [10.0, 60.0, 20.0]\nscale = 1.5\n\
             [[collider]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.1\n[[collider.keyframe]]\nframe = 0\nrotation = [40.0, 0.0, 0.0]\nscale = 0.8\n\
             [[collider]]\nshape = \"capsule\"\nradius = 0.1\nhalf_length = 0.2\n[[collider]]\nshape = \"sphere\"\nradius = 0.3\n";
        Scene::parse(text, std::path::Path::new("c.toml")).unwrap()
    }

    /// The kernels' distance is the scene's exact one at the frame's pose,
    /// its normal the distance's gradient, and the collider's velocity the
    /// pose's change.
    #[test]
    fn distance_normal_and_velocity_are_exact() {
        let sc = scene();
        let mut s = Stream::new(4, stage::TEST);
        for frame in [0, 7, 20] {
            let cp = ColliderParams::at(&sc, frame);
            for (k, c) in sc.colliders.iter().enumerate() {
                let g = &cp.colliders[k];
                for _ in 0..2000 {
                    let x = Vec3::new(s.range(-1.0, 1.0), s.range(-1.0, 1.0), s.range(-1.0, 1.0));
                    let (d, n) = collider_sdf(g, &[], x);
                    assert!((d - c.sdf(frame, x)).abs() < 1e-5, "{k}: {d} vs {}", c.sdf(frame, x));
                    let h = 1e-3;
                    let fd = Vec3::new(
                        c.sdf(frame, x + Vec3::X * h) - c.sdf(frame, x - Vec3::X * h),
                        c.sdf(frame, x + Vec3::Y * h) - c.sdf(frame, x - Vec3::Y * h),
                        c.sdf(frame, x + Vec3::Z * h) - c.sdf(frame, x - Vec3::Z * h),
                    ) / (2.0 * h);
                    // Away from the box's medial planes, where ∇φ jumps.
                    if fd.length() > 0.99 && fd.length() < 1.01 {
                        assert!((fd - n).length() < 2e-2, "{k} at {x}: normal {n}, finite differences {fd}");
                    }
                    // A point of the collider now was at X_prev a frame ago.
                    let (now, before) = (c.pose(frame), c.pose(frame.saturating_sub(1)));
                    let xp = before.to_world(now.to_local(x));
                    let v = collider_velocity(g, &[], cp.tune.z, x);
                    assert!((v - (x - xp) * cp.tune.z).length() < 1e-3, "{k}: velocity {v}");
                }
            }
        }
    }
}
