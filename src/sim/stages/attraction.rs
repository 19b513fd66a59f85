//! Stage **attraction** (paper §4.3): each control particle is pulled to its
//! assigned target: with d = |t − c| and w = saturate((d − A_φ)·A_ρ),
//! F = (t − c)/d · w · S_a (zero at d = 0); v ← (v + F·dt)·(1 − damping) and
//! the particle moves with its own velocity. When the attraction's spring
//! (stiffness S_a·A_ρ) is too stiff for one step a frame, the frame is split
//! into substeps (`Scene::attract_substeps`), so strong attraction, no
//! damping or long frames stay stable.
//!
//! With target strengths (`target[].strength`, its keyframes and its
//! `strength_map`), target particle j has a strength s_j: F is scaled by s_j
//! and the damping by min(s_j, 1), v ← (v + s_j·F·dt)·(1 − damping·min(s_j, 1)).
//! The damping is the attraction's (the paper's, to keep its spring stable):
//! a released particle (s = 0) keeps its momentum, for wind to relax to the
//! wind's velocity and buoyancy to accelerate as its acceleration says.
//! Scenes without strengths run the paper's formula, untouched.
//!
//! Kernel `wgsl/attraction/attract.wgsl`; twin [`attract`]; host
//! [`AttractionGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams, STRENGTH_OFF, STRENGTH_PAINT, STRENGTH_RAMP};
use crate::sim::shared::v3;
use glam::{Vec3, Vec4};

// ---- CPU twin ----

/// F = (t − c)/d · saturate((d − A_φ)·A_ρ) · S_a, zero at d = 0: the one
/// place the force is written (`attraction_force` in the kernel).
fn force(sim: &SimParams, t: Vec3, c: Vec3) -> Vec3 {
    let delta = t - c;
    let d = delta.length();
    if d > 0.0 {
        let w = ((d - sim.attraction_offset) * sim.attraction_ramp).clamp(0.0, 1.0);
        delta / d * (w * sim.attraction)
    } else {
        Vec3::ZERO
    }
}

/// The strength of target particle `j` (WGSL `strength`): the target's at
/// this frame, times the ramp over the particle's local position or its
/// painted value (the w of its local position, written by `target_paint`).
pub fn strength(frame: &FrameParams, target_local: &[Vec4], j: usize) -> f32 {
    let mut s = frame.strength.x;
    let (a, b) = (frame.strength_values.x, frame.strength_values.y);
    if frame.strength_mode == STRENGTH_RAMP {
        let along = v3(target_local[j]).dot(frame.strength_axis.truncate());
        let t = ((along - frame.strength.y) * frame.strength.z).clamp(0.0, 1.0);
        s *= a + (b - a) * t;
    } else if frame.strength_mode == STRENGTH_PAINT {
        s *= a + (b - a) * target_local[j].w;
    }
    s
}

/// WGSL `attract_strength`: one particle pulled with strength `s`.
fn attract_strength(sim: &SimParams, t: Vec3, s: f32, pos: &mut Vec4, vel: &mut Vec4) {
    let damp = sim.damping * s.min(1.0);
    if sim.attract_substeps <= 1 {
        let c = v3(*pos);
        let v = (v3(*vel) + force(sim, t, c) * (s * sim.dt)) * (1.0 - damp);
        *vel = v.extend(0.0);
        *pos = (c + v * sim.dt).extend(0.0);
        return;
    }
    let h = sim.dt / sim.attract_substeps as f32;
    let keep = if s < 1.0 {
        (1.0 - damp).powf(1.0 / sim.attract_substeps as f32)
    } else {
        sim.attract_keep
    };
    let (mut c, mut v) = (v3(*pos), v3(*vel));
    for _ in 0..sim.attract_substeps {
        v = (v + force(sim, t, c) * (s * h)) * keep;
        c += v * h;
    }
    *vel = v.extend(0.0);
    *pos = c.extend(0.0);
}

/// Twin of `attract.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn attract(
    sim: &SimParams,
    counters: &[u32],
    targets: &[Vec4],
    assign: &[u32],
    ctrl_pos: &mut [Vec4],
    ctrl_vel: &mut [Vec4],
    frame: &FrameParams,
    target_local: &[Vec4],
) {
    for i in 0..counters[0] as usize {
        let t = v3(targets[assign[i] as usize]);
        if frame.strength_mode != STRENGTH_OFF {
            let s = strength(frame, target_local, assign[i] as usize);
            attract_strength(sim, t, s, &mut ctrl_pos[i], &mut ctrl_vel[i]);
            continue;
        }
        if sim.attract_substeps <= 1 {
            let c = v3(ctrl_pos[i]);
            let v = (v3(ctrl_vel[i]) + force(sim, t, c) * sim.dt) * (1.0 - sim.damping);
            ctrl_vel[i] = v.extend(0.0);
            ctrl_pos[i] = (c + v * sim.dt).extend(0.0);
            continue;
        }
        let h = sim.dt / sim.attract_substeps as f32;
        let (mut c, mut v) = (v3(ctrl_pos[i]), v3(ctrl_vel[i]));
        for _ in 0..sim.attract_substeps {
            v = (v + force(sim, t, c) * h) * sim.attract_keep;
            c += v * h;
        }
        ctrl_vel[i] = v.extend(0.0);
        ctrl_pos[i] = c.extend(0.0);
    }
}

/// The CPU executor's attraction.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    attract(
        &s.sim,
        &s.counters,
        &s.target_world,
        &s.assignment,
        &mut s.control_pos,
        &mut s.control_vel,
        fp,
        &s.target_local,
    );
}

// ---- GPU host ----

kernel! {
    /// `wgsl/attraction/attract.wgsl`: one thread per control particle.
    pub struct AttractBinds("attraction/attract.wgsl", "wisp.attract", WORKGROUP) {
        sim, counters, targets, assign, ctrl_pos, ctrl_vel, frame, target_local
    }
}

pub const KERNELS: &[Kernel] = &[AttractBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub attract: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            attract: AttractBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

#[derive(Debug)]
pub struct AttractionGpu {
    bg: wgpu::BindGroup,
    n: u32,
}

impl AttractionGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core) -> Self {
        let bg = AttractBinds {
            sim: whole(&core.sim_u),
            counters: whole(&core.counters),
            targets: whole(&core.target_world),
            assign: whole(&core.assignment),
            ctrl_pos: whole(&core.control_pos),
            ctrl_vel: whole(&core.control_vel),
            frame: whole(&core.frame_u),
            target_local: whole(&core.target_local),
        }
        .bind(ctx, &p.attract);
        AttractionGpu {
            bg,
            n: core.sim.n_controls,
        }
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        AttractBinds::KERNEL.dispatch(enc, &p.attract, &self.bg, self.n as usize);
    }
}
