//! Stage **emit** (paper §3): new markers from the scene's emitters (box or
//! sphere volumes), all at once or at a rate. Each marker's position is a
//! pure function of (seed, marker index), so emission order never matters.
//!
//! Kernel `wgsl/emit/emit.wgsl`; twin [`emit`]; host [`EmitGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::{hash, next, u01};
use crate::scene::{EmitterShape, Scene};
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, RangeParams, SimParams};
use glam::{Vec3, Vec4};

/// Mirrors WGSL `struct EmitterGpu` (wgsl/emit/emit.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct EmitterGpu {
    pub center_kind: Vec4,
    pub half: Vec4,
}

impl EmitterGpu {
    pub fn from_scene(scene: &Scene) -> Vec<Self> {
        scene
            .emitters
            .iter()
            .map(|e| {
                let c = Vec3::from_array(e.center);
                match e.shape {
                    EmitterShape::Box => EmitterGpu {
                        center_kind: c.extend(0.0),
                        half: (Vec3::from_array(e.size.unwrap_or([1.0; 3])) * 0.5).extend(0.0),
                    },
                    EmitterShape::Sphere => EmitterGpu {
                        center_kind: c.extend(1.0),
                        half: Vec4::new(e.radius.unwrap_or(0.5), 0.0, 0.0, 0.0),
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
        velocities[(g - rp.first) as usize] = Vec4::ZERO;
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/emit/emit.wgsl`: one thread per marker emitted this frame.
    pub struct EmitBinds("emit/emit.wgsl", "wisp.emit", WORKGROUP) {
        sim, frame, rp, emitters, positions, velocities
    }
}

pub const KERNELS: &[Kernel] = &[EmitBinds::KERNEL];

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

/// Per marker range, the bind group of `emit.wgsl`.
#[derive(Debug)]
pub struct EmitGpu {
    ranges: Vec<wgpu::BindGroup>,
}

impl EmitGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, scene: &Scene) -> Result<Self> {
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
        Ok(EmitGpu { ranges })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder, fp: &FrameParams) {
        for bg in &self.ranges {
            EmitBinds::KERNEL.dispatch(enc, &p.emit, bg, fp.emit_count() as usize);
        }
    }
}

/// The CPU executor's emit: the twin over all markers as one range.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let all = s.all_markers();
    emit(&s.sim, fp, &all, &s.emitters, &mut s.marker_pos, &mut s.marker_vel);
}
