//! Stages **collider flow** and **colliders** (`[[collider]]` only): solids
//! the smoke flows around, each an exact analytic signed distance φ (a
//! sphere, box, torus or capsule under the collider's keyframed pose) with
//! its unit normal n = ∇φ, and the collider's velocity
//! u_col(x) = (x − X_prev(x)) / dt, X_prev the point of the collider that is
//! at x now, where it was on the frame before (exact for rigid motion and
//! uniform scale; zero on frame 0).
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
//!    the nearest collider's normal to φ = eps, up to [`PUSH`] times (a union
//!    of colliders can push a particle from one into another); still inside,
//!    it goes back to its start if that is outside now.
//! 3. a particle stopped or pushed has its velocity (a control particle's
//!    own, a marker's or vortex's previous one) slipped as the grid is.
//!
//! eps is a twentieth of a cell (a particle resting at the surface can still
//! slide [`MARCH`] · eps, three cells, a frame): at the frame's end every particle has
//! φ ≥ eps/2 > 0 by the collider's own distance at that frame's pose.
//!
//! Kernels `wgsl/colliders/{collider_flow,collide}.wgsl` (shared code in
//! `wgsl/shared/collider.wgsl`); twins [`collider_flow`], [`collide`]; host
//! [`CollidersGpu`].

use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::scene::{Scene, Slip, MAX_COLLIDERS};
use crate::sim::core::Core;
use crate::rng::{hash, stage};
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::v3;
use crate::split::SplitBuffer;
use glam::{Mat3, UVec4, Vec3, Vec4};

/// WGSL `COLLIDER_MARCH`: conservative-advancement steps per particle.
pub const MARCH: u32 = 64;
/// WGSL `COLLIDER_PUSH`: push-out iterations per particle.
pub const PUSH: u32 = 8;
/// The flow is corrected within this many cells of a surface.
pub const BAND_CELLS: f32 = 2.0;
/// Particles are put this many cells outside a surface.
pub const EPS_CELLS: f32 = 0.05;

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
    /// (uniform scale now, 0, 0, 0).
    pub scale: Vec4,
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

/// What the colliders' parameters are made from, kept by both executors.
#[derive(Clone, Debug)]
pub struct ColliderScene {
    pub colliders: Vec<crate::scene::Collider>,
    pub cell: f32,
    pub dt: f32,
}

impl ColliderScene {
    pub fn of(scene: &Scene) -> Self {
        ColliderScene {
            colliders: scene.colliders.clone(),
            cell: scene.grid().cell,
            dt: scene.dt,
        }
    }

    /// The colliders at `frame` (their pose there and the frame before).
    pub fn at(&self, frame: u32) -> ColliderParams {
        let cell = self.cell;
        let mut colliders = [ColliderGpu::default(); MAX_COLLIDERS];
        for (c, g) in self.colliders.iter().zip(colliders.iter_mut()) {
            let now = c.pose(frame);
            let before = c.pose(frame.saturating_sub(1));
            let (kind, shape) = c.shape().gpu();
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
                scale: Vec4::new(now.scale, 0.0, 0.0, 0.0),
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

fn to_local(c: &ColliderGpu, x: Vec3) -> Vec3 {
    Vec3::new(
        c.inv0.truncate().dot(x) + c.inv0.w,
        c.inv1.truncate().dot(x) + c.inv1.w,
        c.inv2.truncate().dot(x) + c.inv2.w,
    )
}

/// WGSL `collider_sdf`: (world distance, unit outward normal) of `c` at `x`.
pub fn collider_sdf(c: &ColliderGpu, x: Vec3) -> (f32, Vec3) {
    let (d, g) = collider_local(c.kind.x, c.shape, to_local(c, x));
    let gw = (c.inv0.truncate() * g.x + c.inv1.truncate() * g.y + c.inv2.truncate() * g.z) * c.scale.x;
    let gl = gw.length();
    (d * c.scale.x, if gl > 0.0 { gw / gl } else { Vec3::Y })
}

/// WGSL `collider_velocity`: the collider's velocity at `x`.
pub fn collider_velocity(c: &ColliderGpu, inv_dt: f32, x: Vec3) -> Vec3 {
    let l = to_local(c, x);
    let xp = Vec3::new(
        c.prev0.truncate().dot(l) + c.prev0.w,
        c.prev1.truncate().dot(l) + c.prev1.w,
        c.prev2.truncate().dot(l) + c.prev2.w,
    );
    (x - xp) * inv_dt
}

/// WGSL `union_sdf`: the nearest collider's (distance, normal) and its index.
pub fn union_sdf(cp: &ColliderParams, x: Vec3) -> (f32, Vec3, usize) {
    let mut best = (3.0e38f32, Vec3::Y, 0usize);
    for k in 0..cp.count.x as usize {
        let (d, n) = collider_sdf(&cp.colliders[k], x);
        if d < best.0 {
            best = (d, n, k);
        }
    }
    best
}

/// WGSL `collider_slip`: velocity `v` at `x` against `c` (normal `n`).
pub fn collider_slip(c: &ColliderGpu, inv_dt: f32, x: Vec3, n: Vec3, v: Vec3) -> Vec3 {
    let uc = collider_velocity(c, inv_dt, x);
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
fn flow_one(sim: &SimParams, cp: &ColliderParams, i: usize, v: &mut Vec4) {
    let g = sim.grid();
    let x = g.cell_centre(g.coord(i));
    let mut u = v3(*v);
    for c in &cp.colliders[..cp.count.x as usize] {
        let (d, n) = collider_sdf(c, x);
        if d < cp.tune.x {
            u = collider_slip(c, cp.tune.z, x, n, u);
        }
    }
    *v = u.extend(v.w);
}

/// Twin of `collider_flow.wgsl`: the grid the markers move on, slipped near
/// the colliders.
pub fn collider_flow(cp: &ColliderParams, sim: &SimParams, velocity: &mut [Vec4]) {
    for (i, v) in velocity[..sim.grid.n_cells as usize].iter_mut().enumerate() {
        flow_one(sim, cp, i, v);
    }
}

/// One particle of [`collide`]: the kernel's thread; returns (contact, inside).
fn collide_one(cp: &ColliderParams, cr: &CollideRange, old: Vec4, pos: &mut Vec4, vel: &mut Vec4) -> (bool, bool) {
    let p = *pos;
    let x1 = v3(p);
    if !x1.is_finite() {
        return (false, false);
    }
    let eps = cp.tune.y;
    let mut x = x1;
    let mut contact = false;
    let x0 = v3(old);
    if cr.r.z == 1 && x0.is_finite() && union_sdf(cp, x0).0 > 0.25 * eps {
        let seg = x1 - x0;
        let len = seg.length();
        if len > 0.0 {
            let dir = seg / len;
            let mut t = 0.0f32;
            for k in 0..MARCH {
                let q = x0 + dir * t;
                let d = union_sdf(cp, q).0;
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
    let mut d = union_sdf(cp, x);
    for _ in 0..PUSH {
        if d.0 >= 0.5 * eps {
            break;
        }
        x += d.1 * (eps - d.0);
        contact = true;
        d = union_sdf(cp, x);
    }
    if d.0 < 0.0 && cr.r.z == 1 && x0.is_finite() {
        let d0 = union_sdf(cp, x0);
        if d0.0 >= 0.0 {
            x = x0;
            d = d0;
        }
    }
    if contact {
        *pos = x.extend(p.w);
        let v = *vel;
        *vel = collider_slip(&cp.colliders[d.2], cp.tune.z, x, d.1, v3(v)).extend(v.w);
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
    cr: &CollideRange,
    old: &[Vec4],
    positions: &mut [Vec4],
    velocities: &mut [Vec4],
    counts: &mut [u32],
) {
    for i in 0..cr.r.x as usize {
        let o = old.get(i).copied().unwrap_or(Vec4::NAN);
        let (c, inside) = collide_one(cp, cr, o, &mut positions[i], &mut velocities[i]);
        counts[contact_slot(cr.r.y)] += c as u32;
        counts[1] += (cr.r.y == 0 && inside) as u32;
    }
}

/// [`collide`] on every core (the same bits: particles are independent; the
/// counts are integer sums).
fn collide_par(cp: &ColliderParams, cr: &CollideRange, old: &[Vec4], pos: &mut [Vec4], vel: &mut [Vec4], counts: &mut [u32]) {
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
                let (c, i) = collide_one(cp, cr, o, p, v);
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

/// WGSL `COLLIDER_TARGET_TRIES`: target particles tried for a stand-in.
pub const TARGET_TRIES: u32 = 32;

/// Twin of `collider_targets.wgsl`: each target particle inside a collider
/// takes the place of the first of [`TARGET_TRIES`] hash-chosen ones outside.
pub fn collider_targets(
    cp: &ColliderParams,
    sim: &SimParams,
    frame: &FrameParams,
    target_local: &mut [Vec4],
    target_world: &mut [Vec4],
) {
    let n = sim.n_controls;
    for i in 0..n as usize {
        if union_sdf(cp, v3(target_world[i])).0 >= 0.0 {
            continue;
        }
        for t in 0..TARGET_TRIES {
            let j = (hash(sim.seed, frame.frame, stage::COLLIDER_TARGETS, i as u32 * TARGET_TRIES + t) % n) as usize;
            let w = target_world[j];
            if union_sdf(cp, v3(w)).0 >= 0.0 {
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
    let cp = c.params;
    let sim = s.sim;
    collider_targets(&cp, &sim, fp, &mut s.target_local, &mut s.target_world);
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
    pub scene: ColliderScene,
}

impl CollidersCpu {
    pub fn new(scene: &Scene, sim: &SimParams) -> Result<Self> {
        Ok(CollidersCpu {
            marker_start: crate::host::try_vec("colliders.marker_start", sim.n_markers as usize, Vec4::NAN)?,
            control_start: vec![Vec4::NAN; sim.n_controls as usize],
            counts: [0; 4],
            params: ColliderParams::at(scene, 0),
            scene: ColliderScene::of(scene),
        })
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
    let Some(cp) = s.colliders.as_ref().map(|c| c.params) else { return };
    let sim = s.sim;
    let parallel = s.parallel;
    let grid = s.advect_grid_mut();
    if parallel {
        grid.par_iter_mut().enumerate().for_each(|(i, v)| flow_one(&sim, &cp, i, v));
    } else {
        collider_flow(&cp, &sim, grid);
    }
}

/// The CPU executor's colliders: vortices, control particles, then markers.
pub fn run_cpu_collide(s: &mut crate::sim::cpu::CpuSim) {
    let parallel = s.parallel;
    let Some(c) = s.colliders.as_mut() else { return };
    let cp = c.params;
    let run = |cr: CollideRange, o: &[Vec4], p: &mut [Vec4], v: &mut [Vec4], n: &mut [u32; 4]| match parallel {
        true => collide_par(&cp, &cr, o, p, v, n),
        false => collide(&cp, &cr, o, p, v, n),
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
        cp, sim, velocity
    }
}

kernel! {
    /// `wgsl/colliders/collide.wgsl`: one thread per particle.
    pub struct CollideBinds("colliders/collide.wgsl", "wisp.collide", WORKGROUP) {
        cp, cr, old, positions, velocities, counts
    }
}

kernel! {
    /// `wgsl/colliders/collider_targets.wgsl`: one thread per target particle.
    pub struct ColliderTargetsBinds("colliders/collider_targets.wgsl", "wisp.collider_targets", WORKGROUP) {
        cp, sim, frame, target_local, target_world
    }
}

pub const KERNELS: &[Kernel] = &[ColliderFlowBinds::KERNEL, CollideBinds::KERNEL, ColliderTargetsBinds::KERNEL];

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
    scene: ColliderScene,
}

impl CollidersGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        core: &Core,
        scene: &Scene,
        vortex: Option<&super::vortices::VortexGpu>,
    ) -> Result<Self> {
        let params_u = ctx.uniform("wisp.colliders", &ColliderParams::at(scene, 0));
        let marker_start = core.layout.buffer(ctx, "colliders.marker_start", 16)?;
        let control_start = ctx.storage_buffer("colliders.control_start", core.sim.n_controls as u64 * 16)?;
        let counts = ctx.storage_buffer("colliders.counts", 16)?;
        let flow = ColliderFlowBinds {
            cp: whole(&params_u),
            sim: whole(&core.sim_u),
            velocity: whole(&core.advect_velocity),
        }
        .bind(ctx, &p.flow);
        let targets = ColliderTargetsBinds {
            cp: whole(&params_u),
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
            scene: ColliderScene::of(scene),
        })
    }

    /// The frame's start: the colliders' poses for `frame`, the positions
    /// kept, the counts cleared.
    pub fn begin_frame(&self, ctx: &GpuContext, core: &Core, frame: u32, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        let bytes = crate::gpu::uniform_bytes(&self.scene.at(frame));
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.collider_params"),
            size: bytes.len() as u64,
            usage: wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: true,
        });
        let mapped = staging.get_mapped_range_mut(..).map(|mut m| m.copy_from_slice(&bytes));
        staging.unmap();
        if let Err(e) = mapped {
            ctx.take_error("collider parameters")?;
            return Err(WispError::Device {
                context: "collider parameters".into(),
                message: e.to_string(),
            });
        }
        enc.copy_buffer_to_buffer(&staging, 0, &self.params_u, 0, bytes.len() as u64);
        for (src, dst) in core.marker_pos.buffers().iter().zip(self.marker_start.buffers()) {
            enc.copy_buffer_to_buffer(src, 0, dst, 0, src.size().min(dst.size()));
        }
        let n = core.control_pos.size().min(self.control_start.size());
        enc.copy_buffer_to_buffer(&core.control_pos, 0, &self.control_start, 0, n);
        enc.clear_buffer(&self.counts, 0, None);
        Ok(())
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
                    let (d, n) = collider_sdf(g, x);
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
                    let v = collider_velocity(g, cp.tune.z, x);
                    assert!((v - (x - xp) * cp.tune.z).length() < 1e-3, "{k}: velocity {v}");
                }
            }
        }
    }
}
