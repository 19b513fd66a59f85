//! The executor the accuracy harness measures through: the GPU or CPU
//! simulation of a scene, walked frame by frame like [`crate::sim::Simulation`]
//! (the same [`FramePlan`]s), but also stage by stage, so a measurement can
//! stop a frame right after the stage it looks at, replay chosen stages on
//! states it writes in (a frozen velocity field, recorded marker positions),
//! and read any buffer back.

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::image::Image;
use crate::scene::Scene;
use crate::sim::cpu::CpuSim;
use crate::sim::gpu::GpuSim;
use crate::sim::params::FrameParams;
use crate::sim::{FramePlan, FrameStats, Stage, StageTimes};
use crate::timing::GpuTimer;
use crate::twin;
use glam::{DVec3, Vec4};
use std::time::Instant;

/// Where the harness runs the stages.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one per run, never in a collection
pub enum Backend {
    /// Compute kernels on this device.
    Gpu(GpuContext),
    /// The parallel CPU path (the twins' bits on every core).
    Cpu,
}

impl Backend {
    /// `gpu` or `cpu`, as stats and `--backend` name them.
    pub fn name(&self) -> &'static str {
        match self {
            Backend::Gpu(_) => "gpu",
            Backend::Cpu => "cpu",
        }
    }

    /// The adapter (GPU), or the CPU path and its threads.
    pub fn adapter(&self) -> String {
        match self {
            Backend::Gpu(c) => crate::backend::describe(&c.info),
            Backend::Cpu => format!("CPU ({} threads)", rayon::current_num_threads()),
        }
    }

    /// How stage times are measured on it.
    pub fn clock(&self) -> &'static str {
        match self {
            Backend::Gpu(c) if crate::backend::is_software(&c.info) || !c.has_timestamps() => {
                "wall clock around a waited submit per stage (software adapter or no timestamps)"
            }
            Backend::Gpu(_) => "timestamp queries",
            Backend::Cpu => "wall clock",
        }
    }
}

enum Imp {
    Gpu(Box<GpuSim>),
    Cpu(Box<CpuSim>),
}

/// One scene's simulation under measurement.
pub struct Probe {
    pub scene: Scene,
    frame: u32,
    imp: Imp,
    timer: Option<GpuTimer>,
}

/// Control particles as read back: live positions and velocities, every
/// target, and the live particles' assignment.
pub struct Controls {
    pub pos: Vec<Vec4>,
    pub vel: Vec<Vec4>,
    pub targets: Vec<Vec4>,
    pub assign: Vec<u32>,
}

impl Probe {
    pub fn new(scene: &Scene, backend: &Backend) -> Result<Self> {
        let (imp, timer) = match backend {
            Backend::Gpu(ctx) => {
                let hardware = !crate::backend::is_software(&ctx.info);
                let timer = if hardware { GpuTimer::new(ctx, 32) } else { None };
                (Imp::Gpu(Box::new(GpuSim::new(ctx, scene)?)), timer)
            }
            Backend::Cpu => (Imp::Cpu(Box::new(CpuSim::new(scene, true)?)), None),
        };
        Ok(Probe {
            scene: scene.clone(),
            frame: 0,
            imp,
            timer,
        })
    }

    /// The next frame to run.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// One whole frame (its plan's stages), timed per stage.
    pub fn step(&mut self) -> Result<StageTimes> {
        let plan = FramePlan::new(&self.scene, self.frame);
        let stages: Vec<Stage> = plan.stages.iter().map(|p| p.stage).collect();
        let t = self.run(&plan.params, &stages, true)?;
        self.frame += 1;
        Ok(t)
    }

    /// `frames` whole frames; their per-stage times.
    pub fn steps(&mut self, frames: u32) -> Result<Vec<StageTimes>> {
        (0..frames).map(|_| self.step()).collect()
    }

    /// The next frame's stages up to and including `last` (untimed): the
    /// state as that stage left it. The frame is left half done, to be read,
    /// not stepped on from.
    pub fn run_through(&mut self, last: Stage) -> Result<()> {
        let plan = FramePlan::new(&self.scene, self.frame);
        let stages: Vec<Stage> = plan.stages.iter().map(|p| p.stage).take_while(|&s| s <= last).collect();
        self.run(&plan.params, &stages, true).map(|_| ())
    }

    /// The parameters of frame `f`.
    pub fn params(&self, f: u32) -> FrameParams {
        FrameParams::from_scene(&self.scene, f)
    }

    /// `stages` of the frame `fp`, in order, each timed; `begin` starts the
    /// frame (its parameters in, per-frame counts cleared) first. The frame
    /// counter does not move.
    pub fn run(&mut self, fp: &FrameParams, stages: &[Stage], begin: bool) -> Result<StageTimes> {
        let mut times = Vec::with_capacity(stages.len());
        match &mut self.imp {
            Imp::Cpu(c) => {
                if begin {
                    c.begin_frame(fp.frame);
                }
                for &s in stages {
                    let t0 = Instant::now();
                    c.run_stage(s, fp)?;
                    times.push((s.name().to_string(), t0.elapsed().as_secs_f64() * 1e3));
                }
            }
            Imp::Gpu(g) => {
                let ctx = g.ctx.clone();
                if begin {
                    let mut enc = ctx.encoder("wisp.accuracy.begin");
                    g.begin_frame(fp, &mut enc)?;
                    ctx.submit_and_wait(enc)?;
                }
                match self.timer.as_mut() {
                    // Hardware: timestamps around each stage, one submit.
                    Some(t) => {
                        let mut enc = ctx.encoder("wisp.accuracy.stages");
                        for &s in stages {
                            t.span(&mut enc, s.name(), |e| g.record_stage(s, fp, e));
                        }
                        times = t.finish(&ctx, enc)?;
                    }
                    // Software adapters: the wall clock around a waited submit.
                    None => {
                        for &s in stages {
                            let mut enc = ctx.encoder("wisp.accuracy.stage");
                            let t0 = Instant::now();
                            g.record_stage(s, fp, &mut enc);
                            ctx.submit_and_wait(enc)?;
                            times.push((s.name().to_string(), t0.elapsed().as_secs_f64() * 1e3));
                        }
                    }
                }
                ctx.checked("accuracy stages", || ())?;
            }
        }
        Ok(times)
    }

    /// Statistics of the last whole frame.
    pub fn stats(&mut self) -> Result<FrameStats> {
        let fp = self.params(self.frame.saturating_sub(1));
        match &mut self.imp {
            Imp::Gpu(g) => Ok(g.stats(&fp)?.0),
            Imp::Cpu(c) => c.stats(&fp),
        }
    }

    /// Markers emitted through frame `f` (the live prefix of the marker buffers).
    pub fn live_markers(&self, f: u32) -> usize {
        self.scene.emitted_through(f) as usize
    }

    /// The first `n` marker positions.
    pub fn markers(&self, n: usize) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => g.read_markers(n as u32),
            Imp::Cpu(c) => Ok(c.marker_pos[..n].to_vec()),
        }
    }

    /// Write positions (and zero previous velocities: each marker's next
    /// step is its first) into the first `pos.len()` marker slots.
    pub fn set_markers(&mut self, pos: &[Vec4]) {
        let vel = vec![Vec4::ZERO; pos.len()];
        match &mut self.imp {
            Imp::Gpu(g) => {
                g.core.marker_pos.write(&g.ctx, 0, pos);
                g.core.marker_vel.write(&g.ctx, 0, &vel);
            }
            Imp::Cpu(c) => {
                c.marker_pos[..pos.len()].copy_from_slice(pos);
                c.marker_vel[..pos.len()].copy_from_slice(&vel);
            }
        }
    }

    /// The blurred marker density (markers per cell).
    pub fn marker_density(&self) -> Result<Vec<f32>> {
        match &self.imp {
            Imp::Gpu(g) => twin::read(&g.ctx, &g.markers.blurred, g.core.sim.grid.n_cells as usize),
            Imp::Cpu(c) => Ok(c.marker_density.clone()),
        }
    }

    /// The control particles and their assignment.
    pub fn controls(&self) -> Result<Controls> {
        match &self.imp {
            Imp::Gpu(g) => {
                let (pos, targets, assign) = g.read_controls()?;
                let mut vel: Vec<Vec4> = twin::read(&g.ctx, &g.core.control_vel, g.core.sim.n_controls as usize)?;
                vel.truncate(pos.len());
                Ok(Controls {
                    pos,
                    vel,
                    targets,
                    assign,
                })
            }
            Imp::Cpu(c) => {
                let k = c.counters[0] as usize;
                Ok(Controls {
                    pos: c.control_pos[..k].to_vec(),
                    vel: c.control_vel[..k].to_vec(),
                    targets: c.target_world.clone(),
                    assign: c.assignment[..k].to_vec(),
                })
            }
        }
    }

    /// The control velocity grid u_c.
    pub fn control_velocity(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => twin::read(&g.ctx, &g.core.velocity, g.core.sim.grid.n_cells as usize),
            Imp::Cpu(c) => Ok(c.velocity.clone()),
        }
    }

    /// The grid markers are advected on (u_c + u_v with turbulence, + u_n
    /// with curl noise, else u_c).
    pub fn advect_field(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => twin::read(&g.ctx, &g.core.advect_velocity, g.core.sim.grid.n_cells as usize),
            Imp::Cpu(c) => Ok(c.advect_grid().to_vec()),
        }
    }

    /// Replace the grid markers are advected on (a frozen field).
    pub fn set_advect_field(&mut self, field: &[Vec4]) {
        match &mut self.imp {
            Imp::Gpu(g) => twin::write(&g.ctx, &g.core.advect_velocity, field),
            Imp::Cpu(c) => match (&mut c.vortex, c.forces.as_mut().and_then(|f| f.flow.as_mut())) {
                (Some(v), _) => v.combined.copy_from_slice(field),
                (None, Some(flow)) => flow.copy_from_slice(field),
                (None, None) => c.velocity.copy_from_slice(field),
            },
        }
    }

    /// Live vortices: positions, and ω (xyz) with σ (w).
    pub fn vortices(&self) -> Result<(Vec<Vec4>, Vec<Vec4>)> {
        match &self.imp {
            Imp::Gpu(g) => {
                let Some(v) = &g.vortex else {
                    return Ok((Vec::new(), Vec::new()));
                };
                let n = (twin::read::<u32>(&g.ctx, &g.core.counters, 2)?[1]).min(v.vp.capacity) as usize;
                Ok((twin::read(&g.ctx, &v.pos, n)?, twin::read(&g.ctx, &v.omega, n)?))
            }
            Imp::Cpu(c) => {
                let Some(v) = &c.vortex else {
                    return Ok((Vec::new(), Vec::new()));
                };
                let n = (c.counters[1]).min(v.vp.capacity) as usize;
                Ok((v.pos[..n].to_vec(), v.omega[..n].to_vec()))
            }
        }
    }

    /// Splat the vortices as they are now into the vortex velocity grid (the
    /// stage's own splat kernel or twin, alone), timed; then the grid's
    /// velocities per cell in domain units per second, and the fixed-point
    /// adds that overflowed.
    pub fn splat_vortices(&mut self) -> Result<(Vec<DVec3>, f64, u32)> {
        match &mut self.imp {
            Imp::Gpu(g) => {
                let ctx = g.ctx.clone();
                let (Some(v), Some(p)) = (&g.vortex, &g.pipes.vortices) else {
                    return Ok((Vec::new(), 0.0, 0));
                };
                let mut enc = ctx.encoder("wisp.accuracy.splat");
                enc.clear_buffer(&g.core.counters, 8, Some(4));
                ctx.submit_and_wait(enc)?;
                let t0 = Instant::now();
                let mut enc = ctx.encoder("wisp.accuracy.splat");
                v.record_splat(p, &mut enc);
                ctx.submit_and_wait(enc)?;
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                let raw: Vec<i32> = twin::read(&ctx, &v.vgrid, 3 * g.core.sim.grid.n_cells as usize)?;
                let over = twin::read::<u32>(&ctx, &g.core.counters, 3)?[2];
                Ok((to_velocity(&raw, v.vp.inv_vel_scale), ms, over))
            }
            Imp::Cpu(c) => {
                let sim = c.sim;
                let Some(v) = &mut c.vortex else {
                    return Ok((Vec::new(), 0.0, 0));
                };
                c.counters[2] = 0;
                let t0 = Instant::now();
                v.vgrid.fill(0);
                crate::sim::stages::vortices::vortex_splat(
                    &sim,
                    &v.vp,
                    &mut c.counters,
                    &v.pos,
                    &v.omega,
                    &mut v.vgrid,
                );
                let ms = t0.elapsed().as_secs_f64() * 1e3;
                Ok((to_velocity(&v.vgrid, v.vp.inv_vel_scale), ms, c.counters[2]))
            }
        }
    }

    /// The last composited image (scenes with `[render]`).
    pub fn image(&self) -> Result<Option<Image>> {
        match &self.imp {
            Imp::Gpu(g) => match &g.render {
                Some(r) => Ok(Some(r.composite.read_image(&g.ctx)?)),
                None => Ok(None),
            },
            Imp::Cpu(c) => Ok(c.render.as_ref().and_then(|r| r.image.clone())),
        }
    }
}

fn to_velocity(raw: &[i32], inv_scale: f32) -> Vec<DVec3> {
    let s = inv_scale as f64;
    raw.chunks_exact(3)
        .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * s)
        .collect()
}
