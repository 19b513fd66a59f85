//! The GPU executor: the stage hosts of `stages/` built on the caller's
//! device, recorded in the order of the frame's [`FramePlan`].

use super::core::Core;
use super::params::FrameParams;
use super::plan::{FramePlan, Stage};
use super::stages::{
    advect, attraction, colliders, color, control_velocity, correspondence, density::DensityGpu, emit, forces, mesh_targets, place,
    redistribute,
    render, stats, target_switch, targets, vortex_removal, vortices,
};
use super::{FrameStats, StageTimes};
use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::prims::Primitives;
use crate::readback::{PendingReadback, Readback};
use crate::scene::Scene;
use crate::split::SplitBuffer;
use crate::timing::GpuTimer;
use crate::twin;
use std::sync::Arc;

/// The pipelines every scene needs, built once per device.
#[derive(Debug)]
pub struct CorePipelines {
    pub emit: emit::Pipelines,
    pub place: place::Pipelines,
    pub targets: targets::Pipelines,
    pub correspondence: correspondence::Pipelines,
    pub attraction: attraction::Pipelines,
    pub control_velocity: control_velocity::Pipelines,
    pub advect: advect::Pipelines,
    pub redistribute: redistribute::Pipelines,
    pub stats: stats::Pipelines,
}

impl CorePipelines {
    fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(CorePipelines {
            emit: emit::Pipelines::new(ctx)?,
            place: place::Pipelines::new(ctx)?,
            targets: targets::Pipelines::new(ctx)?,
            correspondence: correspondence::Pipelines::new(ctx)?,
            attraction: attraction::Pipelines::new(ctx)?,
            control_velocity: control_velocity::Pipelines::new(ctx)?,
            advect: advect::Pipelines::new(ctx)?,
            redistribute: redistribute::Pipelines::new(ctx)?,
            stats: stats::Pipelines::new(ctx)?,
        })
    }
}

/// The pipelines a scene needs. Each group is built once per device (the
/// first simulation that needs it compiles it; every later one on the same
/// device shares it), and groups for effects the scene does not use are not
/// built at all.
#[derive(Clone, Debug)]
pub struct SimPipelines {
    pub prims: Arc<Primitives>,
    pub core: Arc<CorePipelines>,
    pub mesh: Option<Arc<mesh_targets::Pipelines>>,
    pub color: Option<Arc<color::Pipelines>>,
    /// Mesh emitters' pipeline (scenes with a `shape = "mesh"` emitter).
    pub emit_mesh: Option<Arc<emit::MeshPipelines>>,
    /// The new smoke's velocity sums (scenes whose emitters give it a velocity).
    pub emit_vel: Option<Arc<emit::VelPipelines>>,
    pub switch: Option<Arc<target_switch::Pipelines>>,
    pub vortices: Option<Arc<vortices::Pipelines>>,
    pub removal: Option<Arc<vortex_removal::Pipelines>>,
    pub forces: Option<Arc<forces::Pipelines>>,
    pub colliders: Option<Arc<colliders::Pipelines>>,
    /// The collider sdf's (mesh colliders only).
    pub collider_meshes: Option<Arc<colliders::MeshPipelines>>,
    pub render: Option<Arc<render::Pipelines>>,
}

impl SimPipelines {
    pub fn for_scene(ctx: &GpuContext, scene: &Scene) -> Result<Self> {
        let turb = scene.turbulence.is_some();
        Ok(SimPipelines {
            prims: Primitives::shared(ctx)?,
            core: ctx.cached(CorePipelines::new)?,
            mesh: match scene.targets.iter().any(|t| t.loaded.is_some()) {
                true => Some(ctx.cached(mesh_targets::Pipelines::new)?),
                false => None,
            },
            color: match scene.colored() {
                true => Some(ctx.cached(color::Pipelines::new)?),
                false => None,
            },
            emit_mesh: match scene.has_mesh_emitter() {
                true => Some(ctx.cached(emit::MeshPipelines::new)?),
                false => None,
            },
            emit_vel: match emit::moves(scene) {
                true => Some(ctx.cached(emit::VelPipelines::new)?),
                false => None,
            },
            switch: match Stage::TargetSwitch.in_scene(scene) {
                true => Some(ctx.cached(target_switch::Pipelines::new)?),
                false => None,
            },
            vortices: if turb {
                Some(ctx.cached(vortices::Pipelines::new)?)
            } else {
                None
            },
            removal: if turb {
                Some(ctx.cached(vortex_removal::Pipelines::new)?)
            } else {
                None
            },
            forces: match Stage::Forces.in_scene(scene) {
                true => Some(ctx.cached(forces::Pipelines::new)?),
                false => None,
            },
            collider_meshes: match Stage::ColliderSdf.in_scene(scene) {
                true => Some(ctx.cached(colliders::MeshPipelines::new)?),
                false => None,
            },
            colliders: match Stage::Colliders.in_scene(scene) {
                true => Some(ctx.cached(colliders::Pipelines::new)?),
                false => None,
            },
            render: match scene.render.is_some() {
                true => Some(ctx.cached(render::Pipelines::new)?),
                false => None,
            },
        })
    }
}

/// The frame's target's mesh host, when it is a mesh (borrows two fields only,
/// so the caller may update others meanwhile).
fn mesh_of<'a>(
    pipes: &'a SimPipelines,
    meshes: &'a [Option<mesh_targets::MeshGpu>],
    fp: &FrameParams,
) -> targets::MeshRef<'a> {
    match (&pipes.mesh, meshes.get(fp.target.target_id as usize)) {
        (Some(mp), Some(Some(m))) => Some((&**mp, m)),
        _ => None,
    }
}

/// The simulation's state and stage hosts on the device.
#[derive(Debug)]
pub struct GpuSim {
    pub ctx: GpuContext,
    pub pipes: SimPipelines,
    pub core: Core,
    emit: emit::EmitGpu,
    color: Option<color::ColorGpu>,
    pub markers: DensityGpu,
    place: place::PlaceGpu,
    targets: targets::TargetsGpu,
    /// Per target of the scene: its mesh host (mesh targets only).
    pub meshes: Vec<Option<mesh_targets::MeshGpu>>,
    switch: Option<target_switch::SwitchGpu>,
    correspondence: correspondence::CorrespondenceGpu,
    forces: Option<forces::ForcesGpu>,
    pub colliders: Option<colliders::CollidersGpu>,
    attraction: attraction::AttractionGpu,
    pub controls: DensityGpu,
    control_velocity: control_velocity::ControlVelocityGpu,
    pub vortex: Option<vortices::VortexGpu>,
    advect: advect::AdvectGpu,
    removal: Option<vortex_removal::RemovalGpu>,
    redistribute: Option<redistribute::RedistributeGpu>,
    stats: stats::StatsGpu,
    pub render: Option<render::RenderGpu>,
    /// Which pose `core.sdf` holds for a mesh target (see `mesh_targets::sdf_tag`).
    sdf_tag: Option<Vec<u8>>,
    /// A caller's Rgba8Unorm view to composite into instead of wisp's target.
    pub target_view: Option<wgpu::TextureView>,
    timer: Option<GpuTimer>,
    pending_times: bool,
    /// Stage times of the last timed frame on a software adapter (wall clock).
    wall_times: StageTimes,
}

impl GpuSim {
    pub fn new(ctx: &GpuContext, scene: &Scene) -> Result<Self> {
        // Before any allocation: marker buffers the device cannot hold are an error.
        super::memory::check_device(ctx, scene)?;
        let pipes = SimPipelines::for_scene(ctx, scene)?;
        ctx.scoped("GpuSim::new", || Self::build(ctx, scene, pipes))
    }

    fn build(ctx: &GpuContext, scene: &Scene, pipes: SimPipelines) -> Result<Self> {
        let start = correspondence::initial_assignment(scene.seed, scene.control.count);
        let core = Core::new(ctx, scene, &start)?;
        let sim = core.sim;
        let grid = sim.grid();
        let (pr, cp) = (&*pipes.prims, &*pipes.core);
        let emit = emit::EmitGpu::new(
            ctx,
            &cp.emit,
            pipes.emit_mesh.as_deref(),
            pipes.emit_vel.as_deref(),
            &core,
            scene,
        )?;
        let color = match &pipes.color {
            Some(p) => color::ColorGpu::new(ctx, p, &core, scene)?,
            None => None,
        };
        let markers = DensityGpu::new(
            pr,
            "grid.marker_density",
            &grid,
            &core.marker_pos,
            sim.n_markers,
            scene.radius_cells(scene.control.marker_radius),
        )?;
        let control_pos = SplitBuffer::wrap(ctx, "controls.pos", &core.control_pos, 16, sim.n_controls as u64, 1)?;
        let controls = DensityGpu::new(
            pr,
            "grid.control_density",
            &grid,
            &control_pos,
            sim.n_controls,
            sim.control_radius_cells,
        )?;
        let place = place::PlaceGpu::new(
            ctx,
            &cp.place,
            pr,
            &core,
            scene,
            &markers.blurred,
            &controls.blurred,
            emit.velocity.as_ref(),
        )?;
        let targets = targets::TargetsGpu::new(ctx, &cp.targets, pr, &core)?;
        let meshes = scene
            .targets
            .iter()
            .map(|t| match (&t.loaded, &pipes.mesh) {
                (Some(m), Some(mp)) => {
                    mesh_targets::MeshGpu::new(ctx, mp, m, &mesh_targets::MeshInputs::of(&core)).map(Some)
                }
                _ => Ok(None),
            })
            .collect::<Result<Vec<_>>>()?;
        let switch = match &pipes.switch {
            Some(p) => Some(target_switch::SwitchGpu::new(ctx, p, pr, &core)?),
            None => None,
        };
        let correspondence = correspondence::CorrespondenceGpu::new(
            ctx,
            &cp.correspondence,
            pr,
            &core,
            scene.control.swaps,
            scene.control.swap_pairs,
        )?;
        let forces = pipes.forces.as_ref().map(|p| forces::ForcesGpu::new(ctx, p, &core, scene));
        let attraction = attraction::AttractionGpu::new(ctx, &cp.attraction, &core);
        let control_velocity = control_velocity::ControlVelocityGpu::new(ctx, &cp.control_velocity, pr, &core)?;
        let vortex = match (&scene.turbulence, &pipes.vortices) {
            (Some(t), Some(p)) => Some(vortices::VortexGpu::new(
                ctx,
                p,
                pr,
                vortices::VortexParams::from_scene(scene, t),
                &core,
                &markers.blurred,
            )?),
            _ => None,
        };
        let removal = match (&vortex, &pipes.removal) {
            (Some(v), Some(p)) => Some(vortex_removal::RemovalGpu::new(ctx, p, pr, &core, v, &markers.blurred)?),
            _ => None,
        };
        let advect = advect::AdvectGpu::new(ctx, &cp.advect, &core, vortex.as_ref(), scene.integrator)?;
        let colliders = match &pipes.colliders {
            Some(p) => Some(colliders::CollidersGpu::new(
                ctx,
                p,
                &core,
                scene,
                vortex.as_ref(),
                pipes.collider_meshes.as_deref(),
            )?),
            None => None,
        };
        let redistribute = match Stage::Redistribute.in_scene(scene) {
            true => Some(redistribute::RedistributeGpu::new(
                ctx,
                &cp.redistribute,
                &core,
                &controls.blurred,
            )?),
            false => None,
        };
        let stats = stats::StatsGpu::new(ctx, &cp.stats, &core)?;
        let render = match (&scene.render, &pipes.render) {
            (Some(r), Some(p)) => Some(render::RenderGpu::with_options(
                ctx,
                p,
                pr,
                render::RenderParams::from_scene(scene, r),
                &render::RenderInputs::of(&core),
                render::RenderOptions::simulation(),
            )?),
            _ => None,
        };
        let timer = GpuTimer::new(ctx, 32);
        // Surface any validation error from building now, not at the first step.
        ctx.checked("simulation setup", || ())?;
        Ok(GpuSim {
            ctx: ctx.clone(),
            pipes,
            core,
            emit,
            color,
            markers,
            place,
            targets,
            meshes,
            switch,
            correspondence,
            forces,
            colliders,
            attraction,
            controls,
            control_velocity,
            vortex,
            advect,
            removal,
            redistribute,
            stats,
            render,
            sdf_tag: None,
            target_view: None,
            timer,
            pending_times: false,
            wall_times: Vec::new(),
        })
    }

    /// The frame's start: its parameters into the frame uniform (from a small
    /// buffer of its own, so any number of frames may be recorded before one
    /// submit), and the per-frame counts cleared.
    pub fn begin_frame(&self, fp: &FrameParams, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        self.ctx.copy_uniform(enc, &self.core.frame_u, fp, "frame parameters")?;
        enc.clear_buffer(&self.core.misses, 0, None);
        self.emit.begin_frame(enc);
        if let Some(c) = &self.colliders {
            c.begin_frame(&self.ctx, &self.core, fp.frame, enc)?;
        }
        Ok(())
    }

    /// Record one stage of the frame `fp`.
    pub fn record_stage(&mut self, stage: Stage, fp: &FrameParams, enc: &mut wgpu::CommandEncoder) {
        let (pr, cp) = (&*self.pipes.prims, &*self.pipes.core);
        match stage {
            Stage::Emit => self.emit.record(
                &cp.emit,
                self.pipes.emit_mesh.as_deref(),
                self.pipes.emit_vel.as_deref(),
                enc,
                fp,
            ),
            Stage::Color => {
                if let (Some(c), Some(p)) = (&self.color, &self.pipes.color) {
                    c.record(p, enc, fp);
                }
            }
            Stage::MarkerDensity => self.markers.record(pr, enc),
            Stage::Place => self.place.record(&cp.place, pr, enc),
            Stage::TargetSampling => {
                let mesh = mesh_of(&self.pipes, &self.meshes, fp);
                self.targets.record_sampling(&cp.targets, pr, enc, mesh);
                if let Some((_, m)) = mesh {
                    self.sdf_tag = Some(mesh_targets::sdf_tag(fp, true, m.deforming()));
                }
            }
            Stage::TargetPose => {
                let mesh = mesh_of(&self.pipes, &self.meshes, fp);
                self.targets.record_pose(&cp.targets, enc, mesh)
            }
            Stage::TargetSwitch => {
                if let (Some(s), Some(p)) = (&self.switch, &self.pipes.switch) {
                    s.record(p, pr, enc);
                }
            }
            Stage::Correspondence => self.correspondence.record(&cp.correspondence, pr, enc),
            Stage::Forces | Stage::CurlNoise => {
                if let (Some(f), Some(p)) = (&self.forces, &self.pipes.forces) {
                    match stage {
                        Stage::Forces => f.record_control(p, enc),
                        _ => f.record_noise(p, enc),
                    }
                }
            }
            Stage::Attraction => self.attraction.record(&cp.attraction, enc),
            Stage::ControlDensity => self.controls.record(pr, enc),
            Stage::ControlVelocity => self.control_velocity.record(&cp.control_velocity, pr, enc),
            Stage::Vortices => {
                if let (Some(v), Some(p)) = (&self.vortex, &self.pipes.vortices) {
                    v.record(p, pr, &self.core.counters, enc);
                }
            }
            Stage::ColliderSdf => {
                if let (Some(c), Some(p)) = (&self.colliders, &self.pipes.collider_meshes) {
                    c.record_sdf(p, enc);
                }
            }
            Stage::ColliderFlow | Stage::Colliders | Stage::ColliderTargets => {
                if let (Some(c), Some(p)) = (&self.colliders, &self.pipes.colliders) {
                    match stage {
                        Stage::ColliderFlow => c.record_flow(p, enc),
                        Stage::ColliderTargets => c.record_targets(p, enc),
                        _ => c.record_collide(p, enc),
                    }
                }
            }
            Stage::Advect => self.advect.record(&cp.advect, enc),
            Stage::VortexRemoval => {
                if let (Some(r), Some(p)) = (&self.removal, &self.pipes.removal) {
                    r.record(p, pr, enc);
                }
            }
            Stage::Redistribute => {
                if let Some(r) = &self.redistribute {
                    r.record(&cp.redistribute, enc, fp);
                }
            }
            Stage::ShadowMap | Stage::Occlusion | Stage::DepthSort | Stage::Composite => {
                if let (Some(r), Some(p)) = (&self.render, &self.pipes.render) {
                    let n = fp.n_emitted;
                    match stage {
                        Stage::ShadowMap => r.shadow_map.record(p, enc),
                        Stage::Occlusion => r.occlusion.record(p, enc),
                        Stage::DepthSort => r.depth_sort.record(p, pr, enc),
                        _ => r.composite.record(p, enc, n, self.target_view.as_ref()),
                    }
                }
            }
        }
    }

    /// Record the whole frame into the caller's encoder; nothing is submitted.
    pub fn record(&mut self, plan: &FramePlan, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        self.begin_frame(&plan.params, enc)?;
        for s in &plan.stages {
            self.record_stage(s.stage, &plan.params, enc);
        }
        Ok(())
    }

    /// Run the frame on wisp's own encoder. With `timed`, stage spans are
    /// measured: GPU timestamps around each stage on hardware adapters
    /// (resolved at the next [`GpuSim::stats`]); on software adapters (lavapipe),
    /// which run dispatches on worker threads and write timestamps when the
    /// command is reached, timestamps do not bracket the work, so there each
    /// stage is submitted and waited for around the wall clock.
    pub fn step(&mut self, plan: &FramePlan, timed: bool) -> Result<()> {
        let ctx = self.ctx.clone();
        let fp = &plan.params;
        let wall = timed && (ctx.info.device_type == wgpu::DeviceType::Cpu || self.timer.is_none());
        let mut enc = ctx.encoder("wisp.frame");
        if wall {
            self.begin_frame(fp, &mut enc)?;
            ctx.submit_and_wait(enc)?;
            let mut times = Vec::new();
            for s in &plan.stages {
                let mut enc = ctx.encoder("wisp.stage");
                let t0 = std::time::Instant::now();
                self.record_stage(s.stage, fp, &mut enc);
                ctx.submit_and_wait(enc)?;
                times.push((s.stage.name().to_string(), t0.elapsed().as_secs_f64() * 1e3));
            }
            self.wall_times = times;
            return ctx.take_error("frame");
        }
        match (timed, self.timer.take()) {
            (true, Some(mut t)) => {
                if let Err(e) = self.begin_frame(fp, &mut enc) {
                    self.timer = Some(t);
                    return Err(e);
                }
                for s in &plan.stages {
                    t.span(&mut enc, s.stage.name(), |e| self.record_stage(s.stage, fp, e));
                }
                self.timer = Some(t);
                self.pending_times = true;
            }
            (_, t) => {
                self.timer = t;
                self.record(plan, &mut enc)?;
            }
        }
        ctx.checked("frame", || ctx.queue.submit([enc.finish()]))?;
        ctx.take_error("frame")
    }

    /// Read back this frame's statistics (stalls; for stats, not the frame
    /// loop) and the stage times of the last timed frame.
    pub fn stats(&mut self, fp: &FrameParams) -> Result<(FrameStats, StageTimes)> {
        let ctx = self.ctx.clone();
        let mut enc = ctx.encoder("wisp.stats");
        self.record_stats(fp, &mut enc);
        let times = match (self.pending_times, self.timer.as_mut()) {
            (true, Some(t)) => t.finish(&ctx, enc)?,
            _ => {
                ctx.submit_and_wait(enc)?;
                std::mem::take(&mut self.wall_times)
            }
        };
        self.pending_times = false;
        ctx.take_error("stats")?;
        let (mp, cp) = self.stats.read(&ctx)?;
        let counters: Vec<u32> = twin::read(&ctx, &self.core.counters, 4)?;
        let misses: Vec<u32> = twin::read(&ctx, &self.core.misses, 1)?;
        let mut s = stats::summarise(fp, &mp, &cp, counters[0], misses[0]);
        if let Some(v) = &self.vortex {
            let (omega, energy) = v.read_stats(&ctx)?;
            stats::add_vortex_stats(&mut s, &counters, &omega, &energy, self.core.sim.grid.cell);
        }
        if let Some(c) = &self.colliders {
            let counts: Vec<u32> = twin::read(&ctx, &c.counts, 4)?;
            stats::add_collider_stats(&mut s, &counts);
        }
        Ok((s, times))
    }

    /// Forget which pose the SDF grid holds (after a checkpoint is loaded):
    /// the next stats recompute a mesh target's grid.
    pub fn forget_sdf(&mut self) {
        self.sdf_tag = None;
    }

    /// The statistics kernels of frame `fp`, after a mesh target's distance
    /// grid is brought to its animated pose.
    fn record_stats(&mut self, fp: &FrameParams, enc: &mut wgpu::CommandEncoder) {
        if let Some((mp, m)) = mesh_of(&self.pipes, &self.meshes, fp) {
            let want = mesh_targets::sdf_tag(fp, false, m.deforming());
            if self.sdf_tag.as_ref() != Some(&want) {
                m.record_sdf(mp, enc, !m.deforming());
                self.sdf_tag = Some(want);
            }
        }
        self.stats.record(&self.pipes.core.stats, enc);
    }

    /// [`GpuSim::stats`] without waiting (no stage times): the kernels and one
    /// copy of everything they produced are submitted, and the copy is mapped
    /// asynchronously; [`GpuSim::parse_stats`] reads the result.
    pub fn request_stats(&mut self, fp: &FrameParams) -> Result<PendingReadback> {
        let ctx = self.ctx.clone();
        let mut enc = ctx.encoder("wisp.stats_async");
        self.record_stats(fp, &mut enc);
        let mut parts = self.stats.partial_buffers().to_vec();
        parts.push((&self.core.counters, 16));
        parts.push((&self.core.misses, 4));
        if let Some(v) = &self.vortex {
            parts.extend(v.stats_buffers());
        }
        if let Some(c) = &self.colliders {
            parts.push((&c.counts, 16));
        }
        let rb = Readback::buffers(&ctx, &mut enc, &parts)?;
        ctx.checked("stats", || ctx.queue.submit([enc.finish()]))?;
        Ok(rb.map())
    }

    /// The statistics from the parts of a [`GpuSim::request_stats`] readback.
    pub fn parse_stats(&self, fp: &FrameParams, parts: &[Vec<u8>]) -> Result<FrameStats> {
        let want = 4 + 2 * self.vortex.is_some() as usize + self.colliders.is_some() as usize;
        if parts.len() != want {
            return Err(WispError::Map {
                context: "stats readback".into(),
                message: format!("{} parts, expected {want}", parts.len()),
            });
        }
        // The parts are plain byte vectors: copy into aligned element vectors.
        let v4 = |b: &[u8]| bytemuck::pod_collect_to_vec::<u8, glam::Vec4>(b);
        let counters = bytemuck::pod_collect_to_vec::<u8, u32>(&parts[2]);
        let misses = bytemuck::pod_collect_to_vec::<u8, u32>(&parts[3]);
        let mut s = stats::summarise(fp, &v4(&parts[0]), &v4(&parts[1]), counters[0], misses[0]);
        if self.vortex.is_some() {
            let energy = bytemuck::pod_collect_to_vec::<u8, f32>(&parts[5]);
            stats::add_vortex_stats(&mut s, &counters, &v4(&parts[4]), &energy, self.core.sim.grid.cell);
        }
        if self.colliders.is_some() {
            let counts = bytemuck::pod_collect_to_vec::<u8, u32>(&parts[want - 1]);
            stats::add_collider_stats(&mut s, &counts);
        }
        Ok(s)
    }

    /// Take the picture from `c` (scenes with `[render]`).
    pub fn set_camera(&mut self, c: &render::Camera) -> Result<()> {
        match &mut self.render {
            Some(r) => r.set_camera(&self.ctx, c),
            None => Err(no_render()),
        }
    }

    /// Draw the last frame again with the current camera (`emitted` markers).
    pub fn record_redraw(&self, enc: &mut wgpu::CommandEncoder, emitted: u32) -> Result<()> {
        match (&self.render, &self.pipes.render) {
            (Some(r), Some(p)) => {
                r.record_redraw(p, &self.pipes.prims, enc, emitted, self.target_view.as_ref());
                Ok(())
            }
            _ => Err(no_render()),
        }
    }

    /// Positions of the first `n` markers (xyz; w = 1 after the first step).
    pub fn read_markers(&self, n: u32) -> Result<Vec<glam::Vec4>> {
        self.core.marker_pos.read(&self.ctx, 0, n as u64)
    }

    /// Positions of the `n` markers from slot `first`, streamed to `f` in
    /// chunks (host memory stays one chunk, whatever the count).
    pub fn read_markers_chunks(&self, first: u32, n: u32, f: impl FnMut(&[glam::Vec4]) -> Result<()>) -> Result<()> {
        self.core.marker_pos.read_chunks(&self.ctx, first as u64, n as u64, f)
    }

    /// Live control particles, all target particles, and the assignment.
    pub fn read_controls(&self) -> Result<(Vec<glam::Vec4>, Vec<glam::Vec4>, Vec<u32>)> {
        let n = self.core.sim.n_controls as usize;
        let count = twin::read::<u32>(&self.ctx, &self.core.counters, 1)?[0] as usize;
        let mut c: Vec<glam::Vec4> = twin::read(&self.ctx, &self.core.control_pos, n)?;
        c.truncate(count);
        let mut a: Vec<u32> = twin::read(&self.ctx, &self.core.assignment, n)?;
        a.truncate(count);
        Ok((c, twin::read(&self.ctx, &self.core.target_world, n)?, a))
    }
}

/// A camera or redraw asked of a scene that renders nothing.
pub fn no_render() -> WispError {
    WispError::invalid("camera", "a scene without [render]", "a scene with a [render] table")
}
