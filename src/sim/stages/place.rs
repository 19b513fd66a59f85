//! Stage **place** (paper §4.1): control particles by dart throwing. A dart at
//! a random cell becomes a control particle where the marker density is
//! positive and the control/marker density ratio is below a threshold; the
//! new particle's tent footprint is added to a fixed-point potential at once.
//! Darts come in batches (one per colour of a coarse grid of cells r_c + 1
//! wide), so no two darts of a batch can influence each other's test: the
//! batched algorithm is the definition, and the twin runs the same batches.
//!
//! Kernels `wgsl/place/{place_potential,place_darts,place_commit}.wgsl`, and
//! the primitives scan and `count_add`; twins [`place_potential`],
//! [`place_darts`], [`place_commit`]; host [`PlaceGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::grid::Grid;
use crate::kernel::{kernel, Kernel};
use crate::prims::count::{self, count_add, CountParams};
use crate::prims::scan::{exclusive_scan, ScanPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::rng::{hash, next, u01};
use crate::scene::{Placement, Scene};
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::below;
use crate::sim::stages::emit::EmitVelParams;
use glam::{IVec3, IVec4, UVec3, Vec3, Vec4};

/// Mirrors WGSL `struct BatchParams` (place_darts, place_commit).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct BatchParams {
    pub coarse: UVec3,
    pub size: u32,
    pub colour: UVec3,
    pub count: u32,
    pub per_axis: UVec3,
    pub batch: u32,
}

/// The 8 batches (one per colour) of each round of dart throwing.
pub fn dart_batches(grid: &Grid, control_radius_cells: u32, rounds: u32) -> Vec<BatchParams> {
    let size = control_radius_cells + 1;
    let coarse = (grid.dims + UVec3::splat(size - 1)) / size;
    let mut out = Vec::new();
    for round in 0..rounds {
        for colour in 0..8u32 {
            let c = UVec3::new(colour & 1, (colour >> 1) & 1, (colour >> 2) & 1);
            // Coarse cells of this parity along each axis.
            let per = (coarse + UVec3::ONE - c) / 2;
            let count = per.x * per.y * per.z;
            if count == 0 {
                continue;
            }
            out.push(BatchParams {
                coarse,
                size,
                colour: c,
                count,
                per_axis: per,
                batch: round * 8 + colour,
            });
        }
    }
    out
}

/// Rounds of dart throwing that make at least `darts` darts.
pub fn dart_rounds(grid: &Grid, control_radius_cells: u32, darts: u32) -> u32 {
    let size = control_radius_cells + 1;
    let coarse = (grid.dims + UVec3::splat(size - 1)) / size;
    let per_round = (coarse.x * coarse.y * coarse.z).max(1);
    darts.div_ceil(per_round)
}

/// The batches a scene throws per placement.
pub fn scene_batches(scene: &Scene, sim: &SimParams) -> Vec<BatchParams> {
    let grid = sim.grid();
    let rounds = dart_rounds(&grid, sim.control_radius_cells, scene.control.darts);
    dart_batches(&grid, sim.control_radius_cells, rounds)
}

/// Whether frame `fp` places control particles under the scene's policy.
pub fn places(scene: &Scene, fp: &FrameParams) -> bool {
    match scene.control.placement {
        Placement::Once => fp.emit_count() > 0,
        Placement::EveryFrame => true,
    }
}

/// Count parameters for the control-particle count (slot 0).
pub fn control_count(sim: &SimParams) -> CountParams {
    CountParams {
        slot: 0,
        cap: sim.n_controls,
        add: 1,
    }
}

// ---- CPU twins ----

/// Twin of `place_potential.wgsl`.
pub fn place_potential(sim: &SimParams, density: &[f32], potential: &mut [i32]) {
    for i in 0..sim.grid.n_cells as usize {
        potential[i] = (density[i] * sim.potential_scale + 0.5)
            .floor()
            .clamp(0.0, 1_073_741_824.0) as i32;
    }
}

/// Twin of `place_darts.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn place_darts(
    sim: &SimParams,
    frame: &FrameParams,
    bp: &BatchParams,
    marker_density: &[f32],
    potential: &[i32],
    counters: &[u32],
    flags: &mut [u32],
    darts: &mut [Vec4],
) {
    let g = sim.grid();
    let per = bp.per_axis;
    for k in 0..bp.count {
        let kc = UVec3::new(k % per.x, (k / per.x) % per.y, k / (per.x * per.y));
        let cc = kc * 2 + bp.colour;
        let lo = cc * bp.size;
        let ext = (lo + UVec3::splat(bp.size)).min(g.dims) - lo;
        let h = hash(sim.seed, frame.frame, 2 + (bp.batch << 8), k);
        let f = lo
            + UVec3::new(
                below(next(h, 0), ext.x),
                below(next(h, 1), ext.y),
                below(next(h, 2), ext.z),
            );
        let c = g.index(f);
        let m = marker_density[c];
        let accept = counters[0] < sim.n_controls && m > 0.0 && (potential[c] as f32) < frame.place_threshold * m;
        flags[k as usize] = accept as u32;
        let u = Vec3::new(u01(next(h, 3)), u01(next(h, 4)), u01(next(h, 5)));
        darts[k as usize] = (g.origin + (f.as_vec3() + u) * g.cell).extend(f32::from_bits(c as u32));
    }
}

/// Twin of `place_commit.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn place_commit(
    sim: &SimParams,
    bp: &BatchParams,
    flags: &[u32],
    offsets: &[u32],
    darts: &[Vec4],
    counters: &[u32],
    ctrl_pos: &mut [Vec4],
    ctrl_vel: &mut [Vec4],
    potential: &mut [i32],
    ev: &EmitVelParams,
    emit_vel: &[IVec4],
) {
    let g = sim.grid();
    let r = sim.control_radius_cells as i32;
    let r1 = (r + 1) as u32;
    let norm = r1.pow(6);
    let scale = sim.potential_scale as u32;
    for k in 0..bp.count as usize {
        if flags[k] == 0 {
            continue;
        }
        let slot = counters[0] + offsets[k];
        if slot >= sim.n_controls {
            continue;
        }
        let d = darts[k];
        ctrl_pos[slot as usize] = d.truncate().extend(0.0);
        ctrl_vel[slot as usize] = Vec4::ZERO;
        // Among new smoke of a moving emitter: its cell's mean velocity.
        if emit_vel.len() >= g.n_cells() {
            let e = emit_vel[d.w.to_bits() as usize];
            if e.w > 0 {
                ctrl_vel[slot as usize] = (e.truncate().as_vec3() / e.w as f32 * ev.inv_scale).extend(0.0);
            }
        }
        let c = g.coord(d.w.to_bits() as usize).as_ivec3();
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    let q = c + IVec3::new(dx, dy, dz);
                    if q.cmplt(IVec3::ZERO).any() || q.as_uvec3().cmpge(g.dims).any() {
                        continue;
                    }
                    let w = (r1 - dx.unsigned_abs()) * (r1 - dy.unsigned_abs()) * (r1 - dz.unsigned_abs());
                    let i = g.index(q.as_uvec3());
                    potential[i] = potential[i].wrapping_add((w * scale / norm) as i32);
                }
            }
        }
    }
}

/// The CPU executor's placement: the same batches, in order.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    let mut potential = vec![0i32; sim.grid.n_cells as usize];
    place_potential(&sim, &s.control_density, &mut potential);
    let max = s.batches.iter().map(|b| b.count).max().unwrap_or(1) as usize;
    let mut flags = vec![0u32; max];
    let mut darts = vec![Vec4::ZERO; max];
    let none = (EmitVelParams::default(), Vec::new());
    let (ev, sums) = match &s.emit_vel {
        Some(v) => (&v.params, &v.sums[..]),
        None => (&none.0, &none.1[..]),
    };
    for bp in &s.batches {
        flags.fill(0);
        place_darts(
            &sim,
            fp,
            bp,
            &s.marker_density,
            &potential,
            &s.counters,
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
            &s.counters,
            &mut s.control_pos,
            &mut s.control_vel,
            &mut potential,
            ev,
            sums,
        );
        count_add(&control_count(&sim), &[total], &mut s.counters);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/place/place_potential.wgsl`: one thread per cell.
    pub struct PotentialBinds("place/place_potential.wgsl", "wisp.place_potential", WORKGROUP) {
        sim, density, potential
    }
}

kernel! {
    /// `wgsl/place/place_darts.wgsl`: one thread per coarse cell of the batch.
    pub struct DartsBinds("place/place_darts.wgsl", "wisp.place_darts", WORKGROUP) {
        sim, frame, bp, marker_density, potential, counters, flags, darts
    }
}

kernel! {
    /// `wgsl/place/place_commit.wgsl`: one thread per dart of the batch.
    pub struct CommitBinds("place/place_commit.wgsl", "wisp.place_commit", WORKGROUP) {
        sim, bp, flags, offsets, darts, counters, ctrl_pos, ctrl_vel, potential, ev, emit_vel
    }
}

pub const KERNELS: &[Kernel] = &[PotentialBinds::KERNEL, DartsBinds::KERNEL, CommitBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub potential: wgpu::ComputePipeline,
    pub darts: wgpu::ComputePipeline,
    pub commit: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            potential: PotentialBinds::KERNEL.pipeline(ctx)?,
            darts: DartsBinds::KERNEL.pipeline(ctx)?,
            commit: CommitBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Dart throwing on the device: the potential, then per batch darts → scan →
/// commit → count.
#[derive(Debug)]
pub struct PlaceGpu {
    flags: wgpu::Buffer,
    offsets: wgpu::Buffer,
    scan: ScanPlan,
    potential_bg: wgpu::BindGroup,
    /// (darts in the batch, place_darts bind group, place_commit bind group).
    batches: Vec<(u32, wgpu::BindGroup, wgpu::BindGroup)>,
    count_bg: wgpu::BindGroup,
    n_cells: u32,
}

impl PlaceGpu {
    /// `marker_density` and `control_density` are the blurred grids;
    /// `emit_velocity` the new smoke's velocity sums (moving emitters only).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        core: &Core,
        scene: &Scene,
        marker_density: &wgpu::Buffer,
        control_density: &wgpu::Buffer,
        emit_velocity: Option<&crate::sim::stages::emit::VelGpu>,
    ) -> Result<Self> {
        let sim = &core.sim;
        // Without moving emitters, one-element stand-ins (the kernel reads
        // the sums only when they cover the grid).
        let stand_in = match emit_velocity {
            Some(_) => None,
            None => Some((
                ctx.uniform("wisp.emit_velocity", &EmitVelParams::default()),
                ctx.storage_buffer("place.emit_velocity", 16)?,
            )),
        };
        let (ev_u, ev_grid) = match (emit_velocity, &stand_in) {
            (Some(v), _) => (&v.params, &v.grid),
            (None, Some((u, g))) => (u, g),
            (None, None) => unreachable!(),
        };
        let cells = sim.grid.n_cells as u64;
        let batches = scene_batches(scene, sim);
        let max_count = batches.iter().map(|b| b.count).max().unwrap_or(1).max(1) as u64;
        let sb = |label: &str, bytes: u64| ctx.storage_buffer(label, bytes);
        let potential = sb("place.potential", cells * 4)?;
        let flags = sb("place.flags", max_count * 4)?;
        let offsets = sb("place.offsets", max_count * 4)?;
        let darts = sb("place.darts", max_count * 16)?;
        let scan = ScanPlan::new(pr, &offsets, max_count)?;
        let potential_bg = PotentialBinds {
            sim: whole(&core.sim_u),
            density: whole(control_density),
            potential: whole(&potential),
        }
        .bind(ctx, &p.potential);
        let batches = batches
            .iter()
            .map(|b| {
                let bu = ctx.uniform("wisp.place.batch", b);
                let darts_bg = DartsBinds {
                    sim: whole(&core.sim_u),
                    frame: whole(&core.frame_u),
                    bp: whole(&bu),
                    marker_density: whole(marker_density),
                    potential: whole(&potential),
                    counters: whole(&core.counters),
                    flags: whole(&flags),
                    darts: whole(&darts),
                }
                .bind(ctx, &p.darts);
                let commit_bg = CommitBinds {
                    sim: whole(&core.sim_u),
                    bp: whole(&bu),
                    flags: whole(&flags),
                    offsets: whole(&offsets),
                    darts: whole(&darts),
                    counters: whole(&core.counters),
                    ctrl_pos: whole(&core.control_pos),
                    ctrl_vel: whole(&core.control_vel),
                    potential: whole(&potential),
                    ev: whole(ev_u),
                    emit_vel: whole(ev_grid),
                }
                .bind(ctx, &p.commit);
                (b.count, darts_bg, commit_bg)
            })
            .collect();
        let cu = ctx.uniform("wisp.control_count", &control_count(sim));
        let count_bg = count::bind(pr, &cu, &scan.total, &core.counters);
        Ok(PlaceGpu {
            flags,
            offsets,
            scan,
            potential_bg,
            batches,
            count_bg,
            n_cells: sim.grid.n_cells,
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        PotentialBinds::KERNEL.dispatch(enc, &p.potential, &self.potential_bg, self.n_cells as usize);
        for (count, darts, commit) in &self.batches {
            enc.clear_buffer(&self.flags, 0, None);
            DartsBinds::KERNEL.dispatch(enc, &p.darts, darts, *count as usize);
            enc.copy_buffer_to_buffer(&self.flags, 0, &self.offsets, 0, self.flags.size());
            self.scan.record(pr, enc);
            CommitBinds::KERNEL.dispatch(enc, &p.commit, commit, *count as usize);
            count::record(pr, enc, &self.count_bg);
        }
    }
}
