//! The CPU backend: the same stages through their twins, in the same order,
//! with the same batches and random numbers as the GPU.

use super::params::*;
use super::stages::*;
use super::vortex::*;
use super::{FrameStats, StageTimes};
use crate::prims::binning;
use crate::prims::blur::tent_blur_3d;
use crate::prims::scan::exclusive_scan;
use crate::prims::sort::radix_sort;
use crate::prims::splat::{self, SplatParams, SplatScale};
use crate::scene::{Placement, Scene};
use glam::Vec4;
use std::time::Instant;

#[derive(Debug)]
pub struct CpuSim {
    pub sim: SimParams,
    placement: Placement,
    marker_radius: u32,
    batches: Vec<BatchParams>,
    swaps: Vec<SwapParams>,
    emitters: Vec<EmitterGpu>,
    pub marker_pos: Vec<Vec4>,
    pub marker_vel: Vec<Vec4>,
    pub control_pos: Vec<Vec4>,
    pub control_vel: Vec<Vec4>,
    pub assignment: Vec<u32>,
    pub target_local: Vec<Vec4>,
    pub target_world: Vec<Vec4>,
    pub velocity: Vec<Vec4>,
    pub marker_density: Vec<f32>,
    pub control_density: Vec<f32>,
    pub counters: [u32; 4],
    misses: u32,
    pub vortex: Option<VortexCpu>,
    pub render: Option<RenderCpu>,
    /// The current target's signed distance on the grid.
    pub sdf: Vec<f32>,
    /// Per target of the scene: its mesh state (mesh targets only).
    pub meshes: Vec<Option<MeshCpu>>,
    /// Which target pose `sdf` holds (mesh targets; see `sdf_tag`).
    sdf_tag: Option<Vec<u8>>,
}

/// A mesh target's state on the CPU: vertex slots, posed vertices, the tree
/// and, for deforming meshes, the tetrahedra and each sample's embedding.
#[derive(Debug)]
pub struct MeshCpu {
    pub keys: Vec<Vec4>,
    pub posed: Vec<Vec4>,
    pub bvh: crate::mesh::bvh::Bvh,
    pub nodes: Vec<crate::mesh::bvh::BvhNode>,
    pub n_verts: u32,
    pub tets: Option<crate::mesh::target::Tets>,
    pub embed_tet: Vec<u32>,
    pub embed_bary: Vec<Vec4>,
}

impl MeshCpu {
    pub fn new(m: &crate::mesh::target::TargetMesh, n: usize) -> crate::Result<Self> {
        let bvh = crate::mesh::bvh::Bvh::build(&m.mesh.positions, &m.mesh.triangles);
        let tets = if m.deforming() { Some(m.tetrahedralize()?) } else { None };
        Ok(MeshCpu {
            keys: m.slots(),
            posed: vec![Vec4::ZERO; m.mesh.positions.len()],
            nodes: vec![Default::default(); bvh.topo.len()],
            bvh,
            n_verts: m.mesh.positions.len() as u32,
            embed_tet: if tets.is_some() { vec![u32::MAX; n] } else { Vec::new() },
            embed_bary: if tets.is_some() {
                vec![Vec4::ZERO; n]
            } else {
                Vec::new()
            },
            tets,
        })
    }

    fn params(&self, rest: bool) -> crate::mesh::bvh::MeshParams {
        crate::mesh::bvh::MeshParams {
            n_verts: self.n_verts,
            n_tris: self.bvh.tris.len() as u32,
            n_nodes: self.bvh.topo.len() as u32,
            rest: rest as u32,
            ..Default::default()
        }
    }

    /// mesh_pose, then mesh_refit level by level (deepest first), then mesh_sdf.
    pub fn sdf(&mut self, sim: &SimParams, fp: &FrameParams, rest: bool, sdf: &mut [f32]) {
        use crate::mesh::bvh::*;
        let mp = MeshParams {
            band: BAND_CELLS * sim.grid.cell,
            ..self.params(rest)
        };
        mesh_pose(&mp, fp, &self.keys, &mut self.posed);
        refit(&self.bvh, &self.posed, &mut self.nodes);
        mesh_sdf(sim, &mp, &self.posed, &self.bvh.tris, &self.bvh.topo, &self.nodes, sdf);
    }
}

/// Which pose an SDF grid of a mesh target was computed for: the target,
/// its frame parameters, and rest (sampling) or animated (statistics) vertices.
pub fn sdf_tag(fp: &FrameParams, rest: bool, deforming: bool) -> Vec<u8> {
    let mut t = bytemuck::bytes_of(&fp.target).to_vec();
    t.push((rest || !deforming) as u8);
    t
}

/// The render stages' state on the CPU (scenes with `[render]` only).
#[derive(Debug)]
pub struct RenderCpu {
    pub rp: crate::render::RenderParams,
    pub shade: Vec<f32>,
    pub image: Option<crate::render::Image>,
}

/// The vortex layer's state on the CPU (scenes with `[turbulence]` only).
#[derive(Debug)]
pub struct VortexCpu {
    pub vp: VortexParams,
    pub pos: Vec<Vec4>,
    pub omega: Vec<Vec4>,
    pub prev: Vec<Vec4>,
    pub vgrid: Vec<i32>,
    pub energy: Vec<f32>,
    pub combined: Vec<Vec4>,
    pub energy_partials: Vec<f32>,
}

impl VortexCpu {
    fn new(sim: &SimParams, vp: VortexParams) -> Self {
        let cap = vp.capacity as usize;
        let cells = sim.grid.n_cells as usize;
        VortexCpu {
            vp,
            pos: vec![Vec4::splat(f32::NAN); cap],
            omega: vec![Vec4::ZERO; cap],
            prev: vec![Vec4::ZERO; cap],
            vgrid: vec![0; cells * 3],
            energy: vec![0.0; cells],
            combined: vec![Vec4::ZERO; cells],
            energy_partials: vec![0.0; cells.div_ceil(256)],
        }
    }

    /// Spawn, splat, combine, exchange, spin (the GPU's `record_field`).
    fn field(
        &mut self,
        sim: &SimParams,
        fp: &FrameParams,
        marker_density: &[f32],
        control_velocity: &[Vec4],
        counters: &mut [u32; 4],
    ) {
        let vp = self.vp;
        counters[2] = 0;
        counters[3] = 0;
        if vp.spawn_darts > 0 {
            let d = vp.spawn_darts as usize;
            let (mut flags, mut dp, mut dw) = (vec![0u32; d], vec![Vec4::ZERO; d], vec![Vec4::ZERO; d]);
            vortex_spawn(
                sim,
                fp,
                &vp,
                marker_density,
                &self.energy,
                counters,
                &mut flags,
                &mut dp,
                &mut dw,
            );
            let mut offsets = flags.clone();
            let total = exclusive_scan(&mut offsets);
            vortex_commit(
                &vp,
                &flags,
                &offsets,
                &dp,
                &dw,
                counters,
                &mut self.pos,
                &mut self.omega,
                &mut self.prev,
            );
            count_add(&vortex_count(&vp, true), &[total], counters);
        }
        self.vgrid.fill(0);
        vortex_splat(sim, &vp, counters, &self.pos, &self.omega, &mut self.vgrid);
        combine(
            sim,
            &vp,
            control_velocity,
            &self.vgrid,
            &mut self.combined,
            &mut self.energy,
            &mut self.energy_partials,
        );
        let bins = binning::bin(&vp.bins(), &self.pos);
        let mut out = self.omega.clone();
        vortex_pse(
            &vp,
            counters,
            &bins.ranges,
            &bins.order,
            &self.pos,
            &self.omega,
            &mut out,
        );
        self.omega = out;
        vortex_spin(sim, &vp, counters, &self.combined, &self.pos, &mut self.omega);
    }

    fn removal(&mut self, sim: &SimParams, marker_density: &[f32], counters: &mut [u32; 4]) {
        let vp = self.vp;
        let cap = vp.capacity as usize;
        let mut flags = vec![0u32; cap];
        vortex_keep(sim, &vp, counters, marker_density, &self.pos, &self.omega, &mut flags);
        let mut offsets = flags;
        let total = exclusive_scan(&mut offsets);
        let (mut op, mut ow, mut ov) = (vec![Vec4::ZERO; cap], vec![Vec4::ZERO; cap], vec![Vec4::ZERO; cap]);
        vortex_compact(
            &vp,
            &offsets,
            &[total],
            &self.pos,
            &self.omega,
            &self.prev,
            &mut op,
            &mut ow,
            &mut ov,
        );
        count_add(&vortex_count(&vp, false), &[total], counters);
        self.pos = op;
        self.omega = ow;
        self.prev = ov;
    }
}

fn density(grid: &crate::Grid, points: &[Vec4], radius: u32) -> Vec<f32> {
    let scale = SplatScale::for_particles(points.len().max(1) as u64).expect("count checked by the scene");
    let mut fixed = vec![0i32; grid.n_cells()];
    let mut status = [0u32; 2];
    splat::splat(
        &SplatParams::new(grid, points.len() as u32, scale),
        points,
        &mut fixed,
        &mut status,
    );
    let mut f = vec![0f32; grid.n_cells()];
    let fp = splat::FixedParams {
        n: grid.n_cells() as u32,
        inv_scale: 1.0 / scale.one(),
        _pad: [0; 2],
    };
    splat::fixed_to_f32(&fp, &fixed, &mut f);
    tent_blur_3d(grid.dims, radius, &f).expect("radius checked by the scene")
}

impl CpuSim {
    pub fn new(scene: &Scene) -> crate::Result<Self> {
        let sim = SimParams::from_scene(scene);
        let grid = sim.grid();
        let m = sim.n_markers as usize;
        let n = sim.n_controls as usize;
        let nan = Vec4::splat(f32::NAN);
        let rounds = dart_rounds(&grid, sim.control_radius_cells, scene.control.darts);
        let meshes = scene
            .targets
            .iter()
            .map(|t| t.loaded.as_ref().map(|m| MeshCpu::new(m, n)).transpose())
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(CpuSim {
            sim,
            placement: scene.control.placement,
            marker_radius: scene.radius_cells(scene.control.marker_radius),
            batches: dart_batches(&grid, sim.control_radius_cells, rounds),
            swaps: swap_batches(sim.n_controls, scene.control.swaps),
            emitters: EmitterGpu::from_scene(scene),
            marker_pos: vec![nan; m],
            marker_vel: vec![Vec4::ZERO; m],
            control_pos: vec![nan; n],
            control_vel: vec![Vec4::ZERO; n],
            assignment: super::gpu::initial_assignment(scene.seed, sim.n_controls),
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
            render: scene.render.as_ref().map(|r| RenderCpu {
                rp: crate::render::RenderParams::from_scene(scene, r),
                shade: vec![f32::NAN; m],
                image: None,
            }),
            sdf: vec![0.0; grid.n_cells()],
            meshes,
            sdf_tag: None,
        })
    }

    /// One frame; returns per-stage wall-clock milliseconds.
    pub fn step(&mut self, scene: &Scene, fp: &FrameParams) -> StageTimes {
        let mut times = Vec::new();
        let mut t0 = Instant::now();
        let mut lap = |name: &str, times: &mut StageTimes| {
            times.push((name.to_string(), t0.elapsed().as_secs_f64() * 1e3));
            t0 = Instant::now();
        };
        let sim = self.sim;
        let grid = sim.grid();
        let all = RangeParams {
            first: 0,
            len: sim.n_markers,
            _pad: 0,
            group_base: 0,
        };
        if fp.emit_count() > 0 {
            emit(
                &sim,
                fp,
                &all,
                &self.emitters,
                &mut self.marker_pos,
                &mut self.marker_vel,
            );
            lap("emit", &mut times);
        }
        self.marker_density = density(&grid, &self.marker_pos, self.marker_radius);
        lap("marker density", &mut times);
        let place = match self.placement {
            Placement::Once => fp.emit_count() > 0,
            Placement::EveryFrame => true,
        };
        if place {
            let mut potential = vec![0i32; grid.n_cells()];
            place_potential(&sim, &self.control_density, &mut potential);
            let max = self.batches.iter().map(|b| b.count).max().unwrap_or(1) as usize;
            let mut flags = vec![0u32; max];
            let mut darts = vec![Vec4::ZERO; max];
            for bp in &self.batches {
                flags.fill(0);
                place_darts(
                    &sim,
                    fp,
                    bp,
                    &self.marker_density,
                    &potential,
                    &self.counters,
                    &mut flags,
                    &mut darts,
                );
                let mut offsets = flags.clone();
                let total = exclusive_scan(&mut offsets);
                place_commit(
                    &sim,
                    bp,
                    &flags,
                    &offsets,
                    &darts,
                    &self.counters,
                    &mut self.control_pos,
                    &mut self.control_vel,
                    &mut potential,
                );
                count_add(&control_count(&sim), &[total], &mut self.counters);
            }
            lap("place", &mut times);
        }
        let resample = fp.frame == 0 || scene.targets.iter().any(|t| t.from_frame == fp.frame);
        let tid = fp.target.target_id as usize;
        if resample {
            let cells = grid.n_cells();
            let (mut keys, mut tcells, mut inside) = (vec![0u32; cells], vec![0u32; cells], [0u32; 1]);
            if let Some(m) = self.meshes[tid].as_mut() {
                // Sampled at the rest shape (in this frame's rigid pose): the
                // embedding is in rest coordinates.
                m.sdf(&sim, fp, true, &mut self.sdf);
                self.sdf_tag = Some(sdf_tag(fp, true, m.tets.is_some()));
            }
            target_sdf(&sim, fp, &mut self.sdf, &mut keys, &mut tcells, &mut inside);
            radix_sort(&mut keys, Some(&mut tcells), 32);
            target_pick(&sim, fp, &tcells, &inside, &mut self.target_local);
            if let Some(m) = self.meshes[tid].as_mut() {
                if let Some(t) = &m.tets {
                    let l = &t.locator;
                    target_embed(
                        &sim,
                        &t.gpu_locator(),
                        &m.keys,
                        &t.tets,
                        &l.offsets,
                        &l.items,
                        &self.target_local,
                        &mut m.embed_tet,
                        &mut m.embed_bary,
                    );
                }
            }
        }
        match self.meshes[tid].as_mut() {
            Some(m) if m.tets.is_some() => {
                let mp = m.params(false);
                crate::mesh::bvh::mesh_pose(&mp, fp, &m.keys, &mut m.posed);
                let t = m.tets.as_ref().expect("checked");
                target_pose_mesh(
                    &sim,
                    &t.tets,
                    &m.embed_tet,
                    &m.embed_bary,
                    &m.posed,
                    &mut self.target_world,
                );
            }
            _ => target_pose(&sim, fp, &self.target_local, &mut self.target_world),
        }
        if resample && fp.frame > 0 {
            // A target switch: start the correspondence from where the control particles are.
            let n = sim.n_controls as usize;
            let (mut ck, mut cv, mut tk, mut tv) = (vec![0u32; n], vec![0u32; n], vec![0u32; n], vec![0u32; n]);
            switch_keys(
                &sim,
                &self.counters,
                &self.control_pos,
                &self.target_world,
                &mut ck,
                &mut cv,
                &mut tk,
                &mut tv,
            );
            radix_sort(&mut ck, Some(&mut cv), 32);
            radix_sort(&mut tk, Some(&mut tv), 32);
            switch_assign(&sim, &self.counters, &cv, &tv, &mut self.assignment);
        }
        lap("targets", &mut times);
        for sp in &self.swaps {
            swap(
                &sim,
                fp,
                sp,
                &self.counters,
                &self.control_pos,
                &self.target_world,
                &mut self.assignment,
            );
        }
        lap("correspondence", &mut times);
        attract(
            &sim,
            &self.counters,
            &self.target_world,
            &self.assignment,
            &mut self.control_pos,
            &mut self.control_vel,
        );
        lap("attraction", &mut times);
        self.control_density = density(&grid, &self.control_pos, sim.control_radius_cells);
        lap("control density", &mut times);
        let bins = binning::bin(&sim.bins(), &self.control_pos);
        shepard(
            &sim,
            &bins.ranges,
            &bins.order,
            &self.control_pos,
            &self.control_vel,
            &mut self.velocity,
        );
        lap("control velocity", &mut times);
        if let Some(v) = &mut self.vortex {
            v.field(&sim, fp, &self.marker_density, &self.velocity, &mut self.counters);
            lap("vortices", &mut times);
        }
        match &mut self.vortex {
            Some(v) => {
                let vr = RangeParams {
                    first: 0,
                    len: v.vp.capacity,
                    _pad: 0,
                    group_base: 0,
                };
                advect(&sim, &vr, &v.combined, &mut v.pos, &mut v.prev);
                advect(&sim, &all, &v.combined, &mut self.marker_pos, &mut self.marker_vel);
            }
            None => advect(&sim, &all, &self.velocity, &mut self.marker_pos, &mut self.marker_vel),
        }
        lap("advect", &mut times);
        if let Some(v) = &mut self.vortex {
            v.removal(&sim, &self.marker_density, &mut self.counters);
            lap("vortex removal", &mut times);
        }
        let mut misses = [0u32];
        if fp.redistribute_count > 0 {
            let mut bounds = [0u32; 6];
            control_bounds(&sim, &self.counters, &self.control_pos, &mut bounds);
            redistribute(
                &sim,
                fp,
                &all,
                &self.counters,
                &self.control_density,
                &bounds,
                &mut self.marker_pos,
                &mut self.marker_vel,
                &mut misses,
            );
            lap("redistribute", &mut times);
        }
        self.misses = misses[0];
        if let Some(r) = &mut self.render {
            use crate::render as rd;
            let rp = r.rp;
            let m = rp.n_markers as usize;
            let mut shadow = vec![0u32; (rp.shadow_res * rp.shadow_res) as usize];
            rd::shadow_map(&sim, fp, &rp, &self.marker_pos, &mut shadow);
            lap("shadow map", &mut times);
            let mut occluders = vec![0u32; m];
            rd::occlusion(&sim, fp, &rp, &self.marker_pos, &shadow, &mut occluders, &mut r.shade);
            lap("occlusion", &mut times);
            let (mut keys, mut order) = (vec![0u32; m], vec![0u32; m]);
            rd::depth_keys(fp, &rp, &self.marker_pos, &mut keys, &mut order);
            radix_sort(&mut keys, Some(&mut order), 32);
            lap("depth sort", &mut times);
            let rgba = rd::composite(
                &rp,
                &order,
                &self.marker_pos,
                &r.shade,
                fp.n_emitted.min(rp.n_markers) as usize,
            );
            r.image = Some(rd::Image {
                width: rp.width,
                height: rp.height,
                rgba,
            });
            lap("composite", &mut times);
        }
        times
    }

    pub fn stats(&mut self, fp: &FrameParams) -> FrameStats {
        // A mesh target's distance grid follows its animated pose.
        let sim = self.sim;
        if let Some(m) = self.meshes[fp.target.target_id as usize].as_mut() {
            let want = sdf_tag(fp, false, m.tets.is_some());
            if self.sdf_tag.as_ref() != Some(&want) {
                m.sdf(&sim, fp, m.tets.is_none(), &mut self.sdf);
                self.sdf_tag = Some(want);
            }
        }
        let all = RangeParams {
            first: 0,
            len: self.sim.n_markers,
            _pad: 0,
            group_base: 0,
        };
        let mut mp = vec![Vec4::ZERO; self.sim.n_markers.div_ceil(256) as usize];
        marker_stats(
            &self.sim,
            fp,
            &all,
            &self.marker_pos,
            &self.marker_vel,
            &mut mp,
            &self.sdf,
        );
        let mut cp = vec![Vec4::ZERO; self.sim.n_controls.div_ceil(256) as usize];
        control_stats(
            &self.sim,
            &self.counters,
            &self.control_pos,
            &self.target_world,
            &self.assignment,
            &mut cp,
        );
        let mut s = super::summarise(fp, &mp, &cp, self.counters[0], self.misses);
        if let Some(v) = &self.vortex {
            super::add_vortex_stats(&mut s, &self.counters, &v.omega, &v.energy_partials, self.sim.grid.cell);
        }
        s
    }
}
