//! The CPU executor: the stages' twins over host buffers, walking the same
//! [`FramePlan`] as the GPU executor, with the same batches and random numbers.

use super::params::{FrameParams, RangeParams, SimParams};
use super::plan::{FramePlan, Stage};
use super::stages::mesh_targets::{self, MeshCpu};
use super::stages::place::BatchParams;
use super::stages::render::{self, RenderCpu};
use super::stages::vortices::{VortexCpu, VortexParams};
use super::stages::{
    advect, attraction, colliders, color, control_velocity, correspondence, density, emit, forces, place, redistribute, stats,
    target_switch,
    targets, vortex_removal, vortices,
};
use super::{FrameStats, StageTimes};
use crate::error::Result;
use crate::host::try_vec;
use crate::scene::Scene;
use glam::Vec4;
use std::time::Instant;

/// The simulation's state on the host. Fields are the buffers of the GPU
/// backend, under the same names; the stage modules' `run_cpu` functions
/// update them.
#[derive(Debug)]
pub struct CpuSim {
    /// The parallel CPU path (every core, the same bits as the twin) or the
    /// single-threaded twins.
    pub parallel: bool,
    pub sim: SimParams,
    /// The scene's advection integrator (the advect kernel's override).
    pub integrator: crate::scene::Integrator,
    pub marker_radius: u32,
    pub batches: Vec<BatchParams>,
    pub swaps: Vec<correspondence::SwapParams>,
    pub emitters: Vec<emit::EmitterGpu>,
    /// The mesh emitters' buffers (scenes with a mesh emitter).
    pub emit_meshes: Vec<emit::EmitMesh>,
    /// The new smoke's velocity sums (scenes whose emitters give it a velocity).
    pub emit_vel: Option<emit::VelCpu>,
    pub marker_pos: Vec<Vec4>,
    pub marker_vel: Vec<Vec4>,
    /// Marker colours (coloured scenes only; see `stages::color`).
    pub marker_color: Option<color::ColorCpu>,
    pub control_pos: Vec<Vec4>,
    pub control_vel: Vec<Vec4>,
    pub assignment: Vec<u32>,
    pub target_local: Vec<Vec4>,
    pub target_world: Vec<Vec4>,
    /// The control velocity grid u_c.
    pub velocity: Vec<Vec4>,
    pub marker_density: Vec<f32>,
    pub control_density: Vec<f32>,
    /// [live control particles, live vortices, splat overflows, clamped vortices].
    pub counters: [u32; 4],
    pub misses: u32,
    pub vortex: Option<VortexCpu>,
    /// Wind, buoyancy and curl noise (scenes with `[[force]]`).
    pub forces: Option<forces::ForcesCpu>,
    /// The colliders (scenes with `[[collider]]`).
    pub colliders: Option<colliders::CollidersCpu>,
    pub render: Option<RenderCpu>,
    /// The current target's signed distance on the grid.
    pub sdf: Vec<f32>,
    /// Per target of the scene: its mesh state (mesh targets only).
    pub meshes: Vec<Option<MeshCpu>>,
    /// Which target pose `sdf` holds (mesh targets; see `mesh_targets::sdf_tag`).
    pub sdf_tag: Option<Vec<u8>>,
}

impl CpuSim {
    /// `parallel`: the stages that dominate run on every core (each the same
    /// bits as its twin); otherwise every stage is its single-threaded twin.
    pub fn new(scene: &Scene, parallel: bool) -> Result<Self> {
        // Before any allocation: marker arrays the host cannot hold are an error.
        super::memory::check_host(scene, parallel)?;
        let sim = SimParams::from_scene(scene);
        let grid = sim.grid();
        let m = sim.n_markers as usize;
        let n = sim.n_controls as usize;
        let nan = Vec4::splat(f32::NAN);
        let meshes = scene
            .targets
            .iter()
            .map(|t| t.loaded.as_ref().map(|m| MeshCpu::new(m, n)).transpose())
            .collect::<Result<Vec<_>>>()?;
        Ok(CpuSim {
            parallel,
            sim,
            integrator: scene.integrator,
            marker_radius: scene.radius_cells(scene.control.marker_radius),
            batches: place::scene_batches(scene, &sim),
            swaps: correspondence::swap_batches_for(sim.n_controls, scene.control.swaps, scene.control.swap_pairs),
            emitters: emit::EmitterGpu::from_scene(scene),
            emit_meshes: emit::EmitMesh::of_scene(scene),
            emit_vel: emit::VelCpu::of_scene(scene, grid.n_cells()),
            marker_pos: try_vec("markers.pos", m, nan)?,
            marker_vel: try_vec("markers.prev_vel", m, Vec4::ZERO)?,
            marker_color: color::ColorCpu::new(scene, m)?,
            control_pos: vec![nan; n],
            control_vel: vec![Vec4::ZERO; n],
            assignment: correspondence::initial_assignment(scene.seed, sim.n_controls),
            target_local: vec![Vec4::ZERO; n],
            target_world: vec![Vec4::ZERO; n],
            velocity: vec![Vec4::ZERO; grid.n_cells()],
            marker_density: vec![0.0; grid.n_cells()],
            control_density: vec![0.0; grid.n_cells()],
            counters: [0; 4],
            misses: 0,
            vortex: scene
                .turbulence
                .as_ref()
                .map(|t| VortexCpu::new(&sim, VortexParams::from_scene(scene, t))),
            forces: (!scene.forces.is_empty()).then(|| forces::ForcesCpu::new(scene, &sim)),
            colliders: match scene.colliders.is_empty() {
                true => None,
                false => Some(colliders::CollidersCpu::new(scene, &sim)?),
            },
            render: scene.render.as_ref().map(|r| RenderCpu::new(scene, r)).transpose()?,
            sdf: vec![0.0; grid.n_cells()],
            meshes,
            sdf_tag: None,
        })
    }

    /// Every marker as one range (the twins take ranges, like the kernels).
    pub fn all_markers(&self) -> RangeParams {
        RangeParams {
            first: 0,
            len: self.sim.n_markers,
            group_base: 0,
        }
    }

    /// The grid the markers move on: u_c + u_v with turbulence, u_c + the
    /// curl noise with that alone, else u_c.
    pub fn advect_grid(&self) -> &[Vec4] {
        match (&self.vortex, self.forces.as_ref().and_then(|f| f.flow.as_ref())) {
            (Some(v), _) => &v.combined,
            (None, Some(flow)) => flow,
            (None, None) => &self.velocity,
        }
    }

    /// [`CpuSim::advect_grid`], to change.
    pub fn advect_grid_mut(&mut self) -> &mut [Vec4] {
        match (&mut self.vortex, self.forces.as_mut().and_then(|f| f.flow.as_mut())) {
            (Some(v), _) => &mut v.combined,
            (None, Some(flow)) => flow,
            (None, None) => &mut self.velocity,
        }
    }

    /// Run one stage of the frame `fp`.
    pub fn run_stage(&mut self, stage: Stage, fp: &FrameParams) -> Result<()> {
        match stage {
            Stage::Emit => emit::run_cpu(self, fp),
            Stage::Color => color::run_cpu(self, fp),
            Stage::MarkerDensity => density::run_cpu_markers(self)?,
            Stage::Place => place::run_cpu(self, fp),
            Stage::TargetSampling => targets::run_cpu_sampling(self, fp),
            Stage::TargetPose => targets::run_cpu_pose(self, fp),
            Stage::TargetSwitch => target_switch::run_cpu(self),
            Stage::Correspondence => correspondence::run_cpu(self, fp),
            Stage::Forces => forces::run_cpu_forces(self, fp),
            Stage::Attraction => attraction::run_cpu(self, fp),
            Stage::ControlDensity => density::run_cpu_controls(self)?,
            Stage::ControlVelocity => control_velocity::run_cpu(self),
            Stage::Vortices => vortices::run_cpu(self, fp),
            Stage::CurlNoise => forces::run_cpu_noise(self, fp),
            Stage::ColliderFlow => colliders::run_cpu_flow(self),
            Stage::Colliders => colliders::run_cpu_collide(self),
            Stage::ColliderTargets => colliders::run_cpu_targets(self, fp),
            Stage::ColliderSdf => colliders::run_cpu_sdf(self, fp.frame),
            Stage::Advect => advect::run_cpu(self),
            Stage::VortexRemoval => vortex_removal::run_cpu(self),
            Stage::Redistribute => redistribute::run_cpu(self, fp),
            Stage::ShadowMap => render::shadow_map::run_cpu(self, fp),
            Stage::Occlusion => render::occlusion::run_cpu(self, fp),
            Stage::DepthSort => render::depth_sort::run_cpu(self),
            Stage::Composite => render::composite::run_cpu(self, fp),
        }
        Ok(())
    }

    /// The frame's start: the per-frame counts cleared, the colliders posed
    /// for `frame` and the positions they march from kept.
    pub fn begin_frame(&mut self, frame: u32) {
        // Redistribution misses are per frame (zero when it does not run).
        self.misses = 0;
        if let Some(v) = &mut self.emit_vel {
            v.sums.fill(glam::IVec4::ZERO);
        }
        colliders::run_cpu_begin(self, frame);
    }

    /// One frame, the plan's stages in order; returns per-stage wall-clock ms.
    pub fn step(&mut self, plan: &FramePlan) -> Result<StageTimes> {
        self.begin_frame(plan.frame());
        let mut times = Vec::with_capacity(plan.stages.len());
        for s in &plan.stages {
            let t0 = Instant::now();
            self.run_stage(s.stage, &plan.params)?;
            times.push((s.stage.name().to_string(), t0.elapsed().as_secs_f64() * 1e3));
        }
        Ok(times)
    }

    pub fn stats(&mut self, fp: &FrameParams) -> Result<FrameStats> {
        // A mesh target's distance grid follows its animated pose.
        let sim = self.sim;
        if let Some(m) = self.meshes[fp.target.target_id as usize].as_mut() {
            let want = mesh_targets::sdf_tag(fp, false, m.tets.is_some());
            if self.sdf_tag.as_ref() != Some(&want) {
                m.sdf(&sim, fp, m.tets.is_none(), &mut self.sdf);
                self.sdf_tag = Some(want);
            }
        }
        let all = self.all_markers();
        let mut mp = try_vec(
            "stats.marker_partials",
            sim.n_markers.div_ceil(256) as usize,
            Vec4::ZERO,
        )?;
        stats::marker_stats(&sim, fp, &all, &self.marker_pos, &self.marker_vel, &mut mp, &self.sdf);
        let mut cp = vec![Vec4::ZERO; sim.n_controls.div_ceil(256) as usize];
        stats::control_stats(
            &sim,
            &self.counters,
            &self.control_pos,
            &self.target_world,
            &self.assignment,
            &mut cp,
        );
        let mut s = stats::summarise(fp, &mp, &cp, self.counters[0], self.misses);
        if let Some(v) = &self.vortex {
            stats::add_vortex_stats(&mut s, &self.counters, &v.omega, &v.energy_partials, sim.grid.cell);
        }
        if let Some(c) = &self.colliders {
            stats::add_collider_stats(&mut s, &c.counts);
        }
        Ok(s)
    }
}
