//! Stages **target sampling** and **target pose** (paper §4.2). Sampling (frame
//! 0, and when a later target takes over): the target's signed distance on the
//! grid (analytic shapes directly; a mesh's from `mesh_targets`), the inside
//! cells in random order by a radix sort of hashed keys, then exactly N
//! jittered samples in the target's local frame. Pose (every frame): the
//! samples to world space by the frame's rigid pose (a deforming mesh's
//! samples follow its posed tetrahedra instead, in `mesh_targets`).
//!
//! Kernels `wgsl/targets/{target_sdf,target_pick,target_pose}.wgsl` and the
//! radix sort; twins [`target_sdf`], [`target_pick`], [`target_pose`]; host
//! [`TargetsGpu`].

use super::mesh_targets::{self, MeshGpu};
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::sort::{radix_sort, SortPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::rng::{hash, next, u01};
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams, TARGET_MESH};
use crate::sim::shared::below;
use glam::{Vec3, Vec4};

// ---- CPU twins ----

/// Twin of `target_sdf.wgsl`.
pub fn target_sdf(
    sim: &SimParams,
    frame: &FrameParams,
    sdf: &mut [f32],
    keys: &mut [u32],
    cells: &mut [u32],
    inside: &mut [u32],
) {
    let g = sim.grid();
    for i in 0..g.n_cells() {
        let d = if frame.target.kind == TARGET_MESH {
            sdf[i]
        } else {
            let d = frame.target.sdf(g.cell_centre(g.coord(i)));
            sdf[i] = d;
            d
        };
        cells[i] = i as u32;
        if d < 0.0 {
            keys[i] = hash(sim.seed, frame.target.target_id, 3, i as u32) >> 1;
            inside[0] += 1;
        } else {
            keys[i] = u32::MAX;
        }
    }
}

/// Twin of `target_pick.wgsl`.
pub fn target_pick(sim: &SimParams, frame: &FrameParams, cells: &[u32], inside: &[u32], local_pos: &mut [Vec4]) {
    let g = sim.grid();
    let t = &frame.target;
    let n0 = inside[0];
    for j in 0..sim.n_controls {
        if n0 == 0 {
            local_pos[j as usize] = Vec4::ZERO;
            continue;
        }
        let h = hash(sim.seed, t.target_id, 4, j);
        let mut s = j;
        if j >= n0 {
            s = (below(next(h, 0), 65536) * 65536 + below(next(h, 1), 65536)) % n0;
        }
        let u = Vec3::new(u01(next(h, 2)), u01(next(h, 3)), u01(next(h, 4)));
        let p = g.origin + (g.coord(cells[s as usize] as usize).as_vec3() + u) * g.cell;
        local_pos[j as usize] = t.to_local(p).extend(0.0);
    }
}

/// Twin of `target_pose.wgsl`.
pub fn target_pose(sim: &SimParams, frame: &FrameParams, local_pos: &[Vec4], world_pos: &mut [Vec4]) {
    for j in 0..sim.n_controls as usize {
        world_pos[j] = frame.target.to_world(local_pos[j].truncate()).extend(0.0);
    }
}

/// The CPU executor's sampling (with a mesh target's SDF and embedding first/after).
pub fn run_cpu_sampling(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    let cells = sim.grid.n_cells as usize;
    let tid = fp.target.target_id as usize;
    let (mut keys, mut tcells, mut inside) = (vec![0u32; cells], vec![0u32; cells], [0u32; 1]);
    if let Some(m) = s.meshes[tid].as_mut() {
        // Sampled at the rest shape (in this frame's rigid pose): the
        // embedding is in rest coordinates.
        m.sdf(&sim, fp, true, &mut s.sdf);
        s.sdf_tag = Some(mesh_targets::sdf_tag(fp, true, m.tets.is_some()));
    }
    target_sdf(&sim, fp, &mut s.sdf, &mut keys, &mut tcells, &mut inside);
    radix_sort(&mut keys, Some(&mut tcells), 32);
    target_pick(&sim, fp, &tcells, &inside, &mut s.target_local);
    if let Some(m) = s.meshes[tid].as_mut() {
        m.paint(&sim, fp, &mut s.target_local);
        m.embed(&sim, &s.target_local);
    }
}

/// The CPU executor's pose.
pub fn run_cpu_pose(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    match s.meshes[fp.target.target_id as usize].as_mut() {
        Some(m) if m.tets.is_some() => m.pose_samples(&sim, fp, &mut s.target_world),
        _ => target_pose(&sim, fp, &s.target_local, &mut s.target_world),
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/targets/target_sdf.wgsl`: one thread per cell.
    pub struct SdfBinds("targets/target_sdf.wgsl", "wisp.target_sdf", WORKGROUP) {
        sim, frame, sdf, keys, cells, inside
    }
}

kernel! {
    /// `wgsl/targets/target_pick.wgsl`: one thread per target sample.
    pub struct PickBinds("targets/target_pick.wgsl", "wisp.target_pick", WORKGROUP) {
        sim, frame, cells, inside, local_pos
    }
}

kernel! {
    /// `wgsl/targets/target_pose.wgsl`: one thread per target sample.
    pub struct PoseBinds("targets/target_pose.wgsl", "wisp.target_pose", WORKGROUP) {
        sim, frame, local_pos, world_pos
    }
}

pub const KERNELS: &[Kernel] = &[SdfBinds::KERNEL, PickBinds::KERNEL, PoseBinds::KERNEL];
pub const PRIM_KERNELS: &[&str] = &["prims/radix_histogram.wgsl", "prims/radix_scatter.wgsl"];

#[derive(Debug)]
pub struct Pipelines {
    pub sdf: wgpu::ComputePipeline,
    pub pick: wgpu::ComputePipeline,
    pub pose: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            sdf: SdfBinds::KERNEL.pipeline(ctx)?,
            pick: PickBinds::KERNEL.pipeline(ctx)?,
            pose: PoseBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Sampling and rigid posing on the device.
#[derive(Debug)]
pub struct TargetsGpu {
    inside: wgpu::Buffer,
    sdf_bg: wgpu::BindGroup,
    sort: SortPlan,
    pick_bg: wgpu::BindGroup,
    pose_bg: wgpu::BindGroup,
    n_cells: u32,
    n: u32,
}

/// A mesh target's host and pipelines, when the frame's target is a mesh.
pub type MeshRef<'a> = Option<(&'a mesh_targets::Pipelines, &'a MeshGpu)>;

impl TargetsGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, pr: &Primitives, core: &Core) -> Result<Self> {
        let cells = core.sim.grid.n_cells;
        let sb = |label: &str, bytes: u64| ctx.storage_buffer(label, bytes);
        let keys = sb("target.keys", cells as u64 * 4)?;
        let tcells = sb("target.cells", cells as u64 * 4)?;
        let inside = sb("target.inside", 16)?;
        let sdf_bg = SdfBinds {
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            sdf: whole(&core.sdf),
            keys: whole(&keys),
            cells: whole(&tcells),
            inside: whole(&inside),
        }
        .bind(ctx, &p.sdf);
        let sort = SortPlan::new(pr, &keys, Some(&tcells), cells, 32)?;
        let pick_bg = PickBinds {
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            cells: whole(&tcells),
            inside: whole(&inside),
            local_pos: whole(&core.target_local),
        }
        .bind(ctx, &p.pick);
        let pose_bg = PoseBinds {
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            local_pos: whole(&core.target_local),
            world_pos: whole(&core.target_world),
        }
        .bind(ctx, &p.pose);
        Ok(TargetsGpu {
            inside,
            sdf_bg,
            sort,
            pick_bg,
            pose_bg,
            n_cells: cells,
            n: core.sim.n_controls,
        })
    }

    /// Sampling: a mesh target's SDF first (rest shape, this frame's rigid
    /// pose), then distances and keys, the sort, the samples, a `vertex_color`
    /// map's paint of them and a deforming mesh's embedding of them.
    pub fn record_sampling(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder, mesh: MeshRef<'_>) {
        if let Some((mp, m)) = mesh {
            m.record_sdf(mp, enc, true);
        }
        enc.clear_buffer(&self.inside, 0, None);
        SdfBinds::KERNEL.dispatch(enc, &p.sdf, &self.sdf_bg, self.n_cells as usize);
        self.sort.record(pr, enc);
        PickBinds::KERNEL.dispatch(enc, &p.pick, &self.pick_bg, self.n as usize);
        if let Some((mp, m)) = mesh {
            m.record_paint(enc);
            m.record_embed(mp, enc);
        }
    }

    /// Pose: rigid, or a deforming mesh's samples from its posed tetrahedra.
    pub fn record_pose(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder, mesh: MeshRef<'_>) {
        match mesh {
            Some((mp, m)) if m.deforming() => m.record_pose(mp, enc),
            _ => PoseBinds::KERNEL.dispatch(enc, &p.pose, &self.pose_bg, self.n as usize),
        }
    }
}
