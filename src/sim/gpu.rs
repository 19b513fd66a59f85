//! The GPU backend: every stage a compute pass recorded into the caller's encoder.

use super::params::*;
use super::{FrameStats, StageTimes};
use crate::error::Result;
use crate::gpu::{dispatch, range, whole, GpuContext};
use crate::prims::binning::BinPlan;
use crate::prims::blur::BlurPlan;
use crate::prims::scan::ScanPlan;
use crate::prims::sort::SortPlan;
use crate::prims::splat::{point_ranges, SplatPlan};
use crate::prims::{groups, Primitives, WORKGROUP};
use crate::render::{RenderGpu, RenderInputs, RenderParams};
use crate::scene::{Placement, Scene};
use crate::sim::mesh_gpu::{MeshGpu, MeshPipelines, MeshShared};
use crate::sim::vortex::VortexParams;
use crate::sim::vortex_gpu::{Shared, VortexGpu};
use crate::timing::GpuTimer;
use crate::twin;
use glam::Vec4;

/// Frames whose parameters can be in flight in one submission (ring slots).
pub const FRAME_RING: u32 = 64;
const SLOT: u64 = 256;

/// The stage pipelines, built once per device.
#[derive(Debug)]
pub struct StagePipelines {
    pub prims: Primitives,
    emit: wgpu::ComputePipeline,
    place_potential: wgpu::ComputePipeline,
    place_darts: wgpu::ComputePipeline,
    place_commit: wgpu::ComputePipeline,
    count_add: wgpu::ComputePipeline,
    target_sdf: wgpu::ComputePipeline,
    target_pick: wgpu::ComputePipeline,
    target_pose: wgpu::ComputePipeline,
    swap: wgpu::ComputePipeline,
    attract: wgpu::ComputePipeline,
    shepard: wgpu::ComputePipeline,
    advect: wgpu::ComputePipeline,
    control_bounds: wgpu::ComputePipeline,
    redistribute: wgpu::ComputePipeline,
    marker_stats: wgpu::ComputePipeline,
    control_stats: wgpu::ComputePipeline,
}

/// A target switch's warm start (scenes with more than one target): Morton
/// keys of controls and new targets, a sort of each, and the rank matching.
#[derive(Debug)]
struct Switcher {
    keys: wgpu::ComputePipeline,
    assign: wgpu::ComputePipeline,
    keys_bg: wgpu::BindGroup,
    csort: SortPlan,
    tsort: SortPlan,
    assign_bg: wgpu::BindGroup,
}

impl StagePipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        let p = |f: &str| ctx.compute_pipeline(f, &[]);
        Ok(StagePipelines {
            prims: Primitives::new(ctx)?,
            emit: p("emit.wgsl")?,
            place_potential: p("place_potential.wgsl")?,
            place_darts: p("place_darts.wgsl")?,
            place_commit: p("place_commit.wgsl")?,
            count_add: p("count_add.wgsl")?,
            target_sdf: p("target_sdf.wgsl")?,
            target_pick: p("target_pick.wgsl")?,
            target_pose: p("target_pose.wgsl")?,
            swap: p("swap.wgsl")?,
            attract: p("attract.wgsl")?,
            shepard: p("shepard.wgsl")?,
            advect: p("advect.wgsl")?,
            control_bounds: p("control_bounds.wgsl")?,
            redistribute: p("redistribute.wgsl")?,
            marker_stats: p("marker_stats.wgsl")?,
            control_stats: p("control_stats.wgsl")?,
        })
    }
}

/// One range of the marker buffers with the bind groups of the kernels that
/// walk markers.
#[derive(Debug)]
struct MarkerRange {
    len: u32,
    emit: wgpu::BindGroup,
    advect: wgpu::BindGroup,
    redistribute: Option<wgpu::BindGroup>,
    stats: wgpu::BindGroup,
}

/// A density field: splat, fixed → f32, blur.
#[derive(Debug)]
struct Density {
    splat: SplatPlan,
    blur: BlurPlan,
    blurred: wgpu::Buffer,
}

impl Density {
    fn new(
        p: &Primitives,
        label: &str,
        grid: &crate::Grid,
        points: &wgpu::Buffer,
        n: u32,
        radius: u32,
    ) -> Result<Self> {
        let splat = SplatPlan::new(p, grid, points, n, n.max(1))?;
        let blurred = p.ctx.storage_buffer(label, grid.n_cells() as u64 * 4)?;
        let blur = BlurPlan::new(p, grid.dims, radius, &splat.density, &blurred)?;
        Ok(Density { splat, blur, blurred })
    }

    fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        self.splat.record(p, enc);
        self.splat.record_to_f32(p, enc);
        self.blur.record(p, enc);
    }
}

#[derive(Debug)]
struct Placer {
    flags: wgpu::Buffer,
    offsets: wgpu::Buffer,
    scan: ScanPlan,
    potential_bg: wgpu::BindGroup,
    batches: Vec<(u32, wgpu::BindGroup, wgpu::BindGroup)>,
    count_bg: wgpu::BindGroup,
}

#[derive(Debug)]
struct TargetSampler {
    inside: wgpu::Buffer,
    sdf_bg: wgpu::BindGroup,
    sort: SortPlan,
    pick_bg: wgpu::BindGroup,
}

/// Simulation state and per-capacity plans on the device.
#[derive(Debug)]
pub struct GpuSim {
    pub ctx: GpuContext,
    pipes: StagePipelines,
    pub sim: SimParams,
    placement: Placement,
    // Buffers a caller may bind (positions are vec4: xyz, w = has-previous-velocity).
    pub marker_pos: wgpu::Buffer,
    pub marker_vel: wgpu::Buffer,
    pub control_pos: wgpu::Buffer,
    pub control_vel: wgpu::Buffer,
    pub assignment: wgpu::Buffer,
    pub target_world: wgpu::Buffer,
    pub velocity: wgpu::Buffer,
    /// The grid velocity markers are advected with: `velocity`, or with
    /// turbulence the combined u_c + u_v (vec4 per cell).
    pub advect_velocity: wgpu::Buffer,
    pub counters: wgpu::Buffer,
    ring: wgpu::Buffer,
    frame_uniform: wgpu::Buffer,
    markers: Density,
    controls: Density,
    ranges: Vec<MarkerRange>,
    placer: Placer,
    sampler: TargetSampler,
    pose_bg: wgpu::BindGroup,
    /// The current target's signed distance on the grid.
    pub sdf: wgpu::Buffer,
    /// Mesh kernels and per-target mesh state (scenes with a mesh target only).
    mesh_pipes: Option<MeshPipelines>,
    pub meshes: Vec<Option<MeshGpu>>,
    /// Which pose `sdf` holds for a mesh target (see cpu::sdf_tag).
    sdf_tag: Option<Vec<u8>>,
    switcher: Option<Switcher>,
    swaps: Vec<(u32, wgpu::BindGroup)>,
    attract_bg: wgpu::BindGroup,
    bins: BinPlan,
    shepard_bg: wgpu::BindGroup,
    bounds: wgpu::Buffer,
    misses: wgpu::Buffer,
    bounds_bg: wgpu::BindGroup,
    marker_partials: wgpu::Buffer,
    control_partials: wgpu::Buffer,
    control_stats_bg: wgpu::BindGroup,
    timer: Option<GpuTimer>,
    pending_times: bool,
    /// The vortex layer, for scenes with `[turbulence]` only.
    pub vortex: Option<VortexGpu>,
    /// The render stages, for scenes with `[render]` only.
    pub render: Option<RenderGpu>,
    /// A caller's Rgba8Unorm view to composite into instead of wisp's target.
    pub target_view: Option<wgpu::TextureView>,
    /// Stage times of the last timed frame on a software adapter (wall clock).
    wall_times: StageTimes,
}

impl GpuSim {
    pub fn new(ctx: &GpuContext, scene: &Scene) -> Result<Self> {
        ctx.scoped("GpuSim::new", || Self::build(ctx, scene))
    }

    fn build(ctx: &GpuContext, scene: &Scene) -> Result<Self> {
        let pipes = StagePipelines::new(ctx)?;
        let sim = SimParams::from_scene(scene);
        let grid = sim.grid();
        let cells = grid.n_cells() as u64;
        let m = sim.n_markers;
        let n = sim.n_controls;
        let sb = |label: &str, bytes: u64| ctx.storage_buffer(label, bytes);

        let marker_pos = sb("markers.pos", m as u64 * 16)?;
        let marker_vel = sb("markers.prev_vel", m as u64 * 16)?;
        // Not yet emitted: NaN positions, which every kernel skips.
        fill_nan(ctx, &marker_pos);
        let control_pos = sb("controls.pos", n as u64 * 16)?;
        fill_nan(ctx, &control_pos);
        let control_vel = sb("controls.vel", n as u64 * 16)?;
        let assignment = twin::upload(ctx, "controls.assignment", &initial_assignment(scene.seed, n))?;
        let target_local = sb("targets.local", n as u64 * 16)?;
        let target_world = sb("targets.world", n as u64 * 16)?;
        let velocity = sb("grid.velocity", cells * 16)?;
        // With turbulence, markers and vortices move on u_c + u_v; without it
        // there is no combined grid and they read u_c directly.
        let vortex_params = scene.turbulence.as_ref().map(|t| VortexParams::from_scene(scene, t));
        let combined = match vortex_params {
            Some(_) => Some(sb("grid.combined", cells * 16)?),
            None => None,
        };
        let advect_velocity = combined.clone().unwrap_or_else(|| velocity.clone());
        let counters = sb("counters", 16)?;
        let emitters = twin::upload(ctx, "emitters", &EmitterGpu::from_scene(scene))?;
        let ring = ctx.checked("frame ring", || {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("wisp.frame_ring"),
                size: FRAME_RING as u64 * SLOT,
                usage: wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        let frame_uniform = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.frame"),
            size: std::mem::size_of::<FrameParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let simu = ctx.uniform("wisp.sim", &sim);
        let pr = &pipes.prims;

        let markers = Density::new(
            pr,
            "grid.marker_density",
            &grid,
            &marker_pos,
            m,
            scene.radius_cells(scene.control.marker_radius),
        )?;
        let controls = Density::new(
            pr,
            "grid.control_density",
            &grid,
            &control_pos,
            n,
            sim.control_radius_cells,
        )?;

        let sdf = sb("target.sdf", cells * 4)?;
        let bounds = sb("redistribute.bounds", 32)?;
        let misses = sb("redistribute.misses", 16)?;
        let redistribute_on = scene.redistribute.enabled && scene.redistribute.count > 0;
        let max_groups = m.div_ceil(WORKGROUP) as u64 + 8;
        let marker_partials = sb("stats.marker_partials", max_groups * 16)?;
        let mut ranges = Vec::new();
        let mut group_base = 0u32;
        for (first, len) in point_ranges(ctx, m as u64, 16) {
            let rp = RangeParams {
                first: first as u32,
                len: len as u32,
                _pad: 0,
                group_base,
            };
            group_base += (len as u32).div_ceil(WORKGROUP);
            let ru = ctx.uniform("wisp.range", &rp);
            let pos = range(&marker_pos, first * 16, len * 16);
            let vel = range(&marker_vel, first * 16, len * 16);
            let emit = ctx.bind(
                "wisp.emit",
                &pipes.emit,
                &[
                    whole(&simu),
                    whole(&frame_uniform),
                    whole(&ru),
                    whole(&emitters),
                    pos.clone(),
                    vel.clone(),
                ],
            );
            let advect = ctx.bind(
                "wisp.advect",
                &pipes.advect,
                &[
                    whole(&simu),
                    whole(&ru),
                    whole(&advect_velocity),
                    pos.clone(),
                    vel.clone(),
                ],
            );
            let redistribute = redistribute_on.then(|| {
                ctx.bind(
                    "wisp.redistribute",
                    &pipes.redistribute,
                    &[
                        whole(&simu),
                        whole(&frame_uniform),
                        whole(&ru),
                        whole(&counters),
                        whole(&controls.blurred),
                        whole(&bounds),
                        pos.clone(),
                        vel.clone(),
                        whole(&misses),
                    ],
                )
            });
            let stats = ctx.bind(
                "wisp.marker_stats",
                &pipes.marker_stats,
                &[
                    whole(&simu),
                    whole(&frame_uniform),
                    whole(&ru),
                    pos,
                    vel,
                    whole(&marker_partials),
                    whole(&sdf),
                ],
            );
            ranges.push(MarkerRange {
                len: len as u32,
                emit,
                advect,
                redistribute,
                stats,
            });
        }

        // Dart throwing.
        let rounds = dart_rounds(&grid, sim.control_radius_cells, scene.control.darts);
        let batches = dart_batches(&grid, sim.control_radius_cells, rounds);
        let max_count = batches.iter().map(|b| b.count).max().unwrap_or(1).max(1);
        let potential = sb("place.potential", cells * 4)?;
        let flags = sb("place.flags", max_count as u64 * 4)?;
        let offsets = sb("place.offsets", max_count as u64 * 4)?;
        let darts = sb("place.darts", max_count as u64 * 16)?;
        let scan = ScanPlan::new(pr, &offsets, max_count as u64)?;
        let potential_bg = ctx.bind(
            "wisp.place_potential",
            &pipes.place_potential,
            &[whole(&simu), whole(&controls.blurred), whole(&potential)],
        );
        let batches = batches
            .iter()
            .map(|b| {
                let bu = ctx.uniform("wisp.place.batch", b);
                let darts_bg = ctx.bind(
                    "wisp.place_darts",
                    &pipes.place_darts,
                    &[
                        whole(&simu),
                        whole(&frame_uniform),
                        whole(&bu),
                        whole(&markers.blurred),
                        whole(&potential),
                        whole(&counters),
                        whole(&flags),
                        whole(&darts),
                    ],
                );
                let commit_bg = ctx.bind(
                    "wisp.place_commit",
                    &pipes.place_commit,
                    &[
                        whole(&simu),
                        whole(&bu),
                        whole(&flags),
                        whole(&offsets),
                        whole(&darts),
                        whole(&counters),
                        whole(&control_pos),
                        whole(&control_vel),
                        whole(&potential),
                    ],
                );
                (b.count, darts_bg, commit_bg)
            })
            .collect();
        let cu = ctx.uniform("wisp.control_count", &super::stages::control_count(&sim));
        let count_bg = ctx.bind(
            "wisp.count_add",
            &pipes.count_add,
            &[whole(&cu), whole(&scan.total), whole(&counters)],
        );
        let placer = Placer {
            flags,
            offsets,
            scan,
            potential_bg,
            batches,
            count_bg,
        };

        // Target sampling.
        let keys = sb("target.keys", cells * 4)?;
        let tcells = sb("target.cells", cells * 4)?;
        let inside = sb("target.inside", 16)?;
        let sdf_bg = ctx.bind(
            "wisp.target_sdf",
            &pipes.target_sdf,
            &[
                whole(&simu),
                whole(&frame_uniform),
                whole(&sdf),
                whole(&keys),
                whole(&tcells),
                whole(&inside),
            ],
        );
        let sort = SortPlan::new(pr, &keys, Some(&tcells), cells as u32, 32)?;
        let pick_bg = ctx.bind(
            "wisp.target_pick",
            &pipes.target_pick,
            &[
                whole(&simu),
                whole(&frame_uniform),
                whole(&tcells),
                whole(&inside),
                whole(&target_local),
            ],
        );
        let sampler = TargetSampler {
            inside,
            sdf_bg,
            sort,
            pick_bg,
        };
        let pose_bg = ctx.bind(
            "wisp.target_pose",
            &pipes.target_pose,
            &[
                whole(&simu),
                whole(&frame_uniform),
                whole(&target_local),
                whole(&target_world),
            ],
        );

        let mesh_pipes = match scene.targets.iter().any(|t| t.loaded.is_some()) {
            true => Some(MeshPipelines::new(ctx)?),
            false => None,
        };
        let meshes = scene
            .targets
            .iter()
            .map(|t| match (&t.loaded, &mesh_pipes) {
                (Some(m), Some(mp)) => MeshGpu::new(
                    ctx,
                    mp,
                    m,
                    &MeshShared {
                        sim_uniform: &simu,
                        frame_uniform: &frame_uniform,
                        sdf: &sdf,
                        target_local: &target_local,
                        target_world: &target_world,
                        n_cells: cells as u32,
                        n_controls: n,
                        cell: grid.cell,
                    },
                )
                .map(Some),
                _ => Ok(None),
            })
            .collect::<Result<Vec<_>>>()?;

        let switcher = if scene.targets.len() > 1 {
            let keys = ctx.compute_pipeline("switch_keys.wgsl", &[])?;
            let assign = ctx.compute_pipeline("switch_assign.wgsl", &[])?;
            let b = |l: &str| sb(l, n as u64 * 4);
            let (ck, cv, tk, tv) = (
                b("switch.control_keys")?,
                b("switch.control_order")?,
                b("switch.target_keys")?,
                b("switch.target_order")?,
            );
            let keys_bg = ctx.bind(
                "wisp.switch_keys",
                &keys,
                &[
                    whole(&simu),
                    whole(&counters),
                    whole(&control_pos),
                    whole(&target_world),
                    whole(&ck),
                    whole(&cv),
                    whole(&tk),
                    whole(&tv),
                ],
            );
            let csort = SortPlan::new(pr, &ck, Some(&cv), n, 32)?;
            let tsort = SortPlan::new(pr, &tk, Some(&tv), n, 32)?;
            let assign_bg = ctx.bind(
                "wisp.switch_assign",
                &assign,
                &[
                    whole(&simu),
                    whole(&counters),
                    whole(&cv),
                    whole(&tv),
                    whole(&assignment),
                ],
            );
            Some(Switcher {
                keys,
                assign,
                keys_bg,
                csort,
                tsort,
                assign_bg,
            })
        } else {
            None
        };

        let swaps = swap_batches(n, scene.control.swaps)
            .iter()
            .map(|s| {
                let su = ctx.uniform("wisp.swap.batch", s);
                let bg = ctx.bind(
                    "wisp.swap",
                    &pipes.swap,
                    &[
                        whole(&simu),
                        whole(&frame_uniform),
                        whole(&su),
                        whole(&counters),
                        whole(&control_pos),
                        whole(&target_world),
                        whole(&assignment),
                    ],
                );
                (s.pairs, bg)
            })
            .collect();
        let attract_bg = ctx.bind(
            "wisp.attract",
            &pipes.attract,
            &[
                whole(&simu),
                whole(&counters),
                whole(&target_world),
                whole(&assignment),
                whole(&control_pos),
                whole(&control_vel),
            ],
        );
        let bins = BinPlan::new(pr, &sim.bins(), &control_pos, n)?;
        let shepard_bg = ctx.bind(
            "wisp.shepard",
            &pipes.shepard,
            &[
                whole(&simu),
                whole(&bins.ranges),
                whole(&bins.order),
                whole(&control_pos),
                whole(&control_vel),
                whole(&velocity),
            ],
        );
        let bounds_bg = ctx.bind(
            "wisp.control_bounds",
            &pipes.control_bounds,
            &[whole(&simu), whole(&counters), whole(&control_pos), whole(&bounds)],
        );
        let control_partials = sb("stats.control_partials", n.div_ceil(WORKGROUP) as u64 * 16)?;
        let control_stats_bg = ctx.bind(
            "wisp.control_stats",
            &pipes.control_stats,
            &[
                whole(&simu),
                whole(&counters),
                whole(&control_pos),
                whole(&target_world),
                whole(&assignment),
                whole(&control_partials),
            ],
        );
        let vortex = match (vortex_params, &combined) {
            (Some(vp), Some(comb)) => Some(VortexGpu::new(
                ctx,
                pr,
                vp,
                &Shared {
                    sim: &sim,
                    sim_uniform: &simu,
                    frame_uniform: &frame_uniform,
                    counters: &counters,
                    marker_density: &markers.blurred,
                    control_velocity: &velocity,
                    combined: comb,
                    advect: &pipes.advect,
                },
            )?),
            _ => None,
        };
        let render = match &scene.render {
            Some(r) => Some(RenderGpu::new(
                ctx,
                pr,
                RenderParams::from_scene(scene, r),
                &RenderInputs {
                    sim_uniform: &simu,
                    frame_uniform: &frame_uniform,
                    positions: &marker_pos,
                },
            )?),
            None => None,
        };
        let timer = GpuTimer::new(ctx, 32);
        // Surface any validation error from building now, not at the first step.
        ctx.checked("simulation setup", || ())?;
        Ok(GpuSim {
            ctx: ctx.clone(),
            pipes,
            sim,
            placement: scene.control.placement,
            marker_pos,
            marker_vel,
            control_pos,
            control_vel,
            assignment,
            target_world,
            velocity,
            advect_velocity,
            counters,
            ring,
            frame_uniform,
            markers,
            controls,
            ranges,
            placer,
            sampler,
            pose_bg,
            sdf,
            mesh_pipes,
            meshes,
            sdf_tag: None,
            switcher,
            swaps,
            attract_bg,
            bins,
            shepard_bg,
            bounds,
            misses,
            bounds_bg,
            marker_partials,
            control_partials,
            control_stats_bg,
            timer,
            pending_times: false,
            vortex,
            render,
            target_view: None,
            wall_times: Vec::new(),
        })
    }

    /// Record frame `fp.frame` into `enc`. Per-frame parameters go through a
    /// ring of [`FRAME_RING`] slots, so up to that many frames may be recorded
    /// before one submit. With `timed`, stage spans are measured (one frame at a time).
    pub fn record(&mut self, scene: &Scene, fp: &FrameParams, enc: &mut wgpu::CommandEncoder, timed: bool) {
        let slot = (fp.frame % FRAME_RING) as u64 * SLOT;
        self.ctx.queue.write_buffer(&self.ring, slot, bytemuck::bytes_of(fp));
        enc.copy_buffer_to_buffer(
            &self.ring,
            slot,
            &self.frame_uniform,
            0,
            std::mem::size_of::<FrameParams>() as u64,
        );
        // Software adapters (lavapipe) run dispatches on worker threads and
        // write timestamps when the command is reached, so their timestamps
        // do not bracket the work: there, a timed frame submits and waits
        // around every stage and reads the wall clock instead.
        let wall = timed && (self.ctx.info.device_type == wgpu::DeviceType::Cpu || self.timer.is_none());
        let mut timer = if timed && !wall { self.timer.take() } else { None };
        let ctx = self.ctx.clone();
        let mut wall_times: StageTimes = Vec::new();
        let mut stage = |enc: &mut wgpu::CommandEncoder, name: &str, f: &mut dyn FnMut(&mut wgpu::CommandEncoder)| {
            if wall {
                let before = std::mem::replace(enc, ctx.encoder("wisp.stage"));
                ctx.queue.submit([before.finish()]);
                let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
                let t0 = std::time::Instant::now();
                f(enc);
                let work = std::mem::replace(enc, ctx.encoder("wisp.frame"));
                ctx.queue.submit([work.finish()]);
                let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
                wall_times.push((name.to_string(), t0.elapsed().as_secs_f64() * 1e3));
                return;
            }
            match timer.as_mut() {
                Some(t) => t.span(enc, name, |e| f(e)),
                None => f(enc),
            }
        };
        let p = &self.pipes;
        let pr = &p.prims;

        let emitting = fp.emit_count();
        if emitting > 0 {
            stage(enc, "emit", &mut |enc| {
                for r in &self.ranges {
                    dispatch(
                        enc,
                        "wisp.emit",
                        &p.emit,
                        &r.emit,
                        groups(emitting as usize, WORKGROUP),
                        None,
                    );
                }
            });
        }
        stage(enc, "marker density", &mut |enc| self.markers.record(pr, enc));
        let place = match self.placement {
            Placement::Once => emitting > 0,
            Placement::EveryFrame => true,
        };
        if place {
            let pl = &self.placer;
            stage(enc, "place", &mut |enc| {
                dispatch(
                    enc,
                    "wisp.place_potential",
                    &p.place_potential,
                    &pl.potential_bg,
                    groups(self.sim.grid.n_cells as usize, WORKGROUP),
                    None,
                );
                for (count, darts, commit) in &pl.batches {
                    let g = groups(*count as usize, WORKGROUP);
                    enc.clear_buffer(&pl.flags, 0, None);
                    dispatch(enc, "wisp.place_darts", &p.place_darts, darts, g, None);
                    enc.copy_buffer_to_buffer(&pl.flags, 0, &pl.offsets, 0, pl.flags.size());
                    pl.scan.record(pr, enc);
                    dispatch(enc, "wisp.place_commit", &p.place_commit, commit, g, None);
                    dispatch(enc, "wisp.count_add", &p.count_add, &pl.count_bg, 1, None);
                }
            });
        }
        let resample = fp.frame == 0 || scene.targets.iter().any(|t| t.from_frame == fp.frame);
        let n = self.sim.n_controls as usize;
        let tid = fp.target.target_id as usize;
        let mesh = match (&self.mesh_pipes, self.meshes.get(tid)) {
            (Some(mp), Some(Some(m))) => Some((mp, m)),
            _ => None,
        };
        if resample {
            if let Some((_, m)) = mesh {
                self.sdf_tag = Some(super::cpu::sdf_tag(fp, true, m.deforming()));
            }
        }
        stage(enc, "targets", &mut |enc| {
            if resample {
                let s = &self.sampler;
                if let Some((mp, m)) = mesh {
                    // Sampled at the rest shape in this frame's rigid pose.
                    m.record_sdf(mp, enc, true);
                }
                enc.clear_buffer(&s.inside, 0, None);
                dispatch(
                    enc,
                    "wisp.target_sdf",
                    &p.target_sdf,
                    &s.sdf_bg,
                    groups(self.sim.grid.n_cells as usize, WORKGROUP),
                    None,
                );
                s.sort.record(pr, enc);
                dispatch(
                    enc,
                    "wisp.target_pick",
                    &p.target_pick,
                    &s.pick_bg,
                    groups(n, WORKGROUP),
                    None,
                );
                if let Some((mp, m)) = mesh {
                    m.record_embed(mp, enc);
                }
            }
            match mesh {
                Some((mp, m)) if m.deforming() => m.record_pose(mp, enc),
                _ => dispatch(
                    enc,
                    "wisp.target_pose",
                    &p.target_pose,
                    &self.pose_bg,
                    groups(n, WORKGROUP),
                    None,
                ),
            }
            if let (true, Some(sw)) = (resample && fp.frame > 0, &self.switcher) {
                // A target switch: start the correspondence from where the control particles are.
                dispatch(
                    enc,
                    "wisp.switch_keys",
                    &sw.keys,
                    &sw.keys_bg,
                    groups(n, WORKGROUP),
                    None,
                );
                sw.csort.record(pr, enc);
                sw.tsort.record(pr, enc);
                dispatch(
                    enc,
                    "wisp.switch_assign",
                    &sw.assign,
                    &sw.assign_bg,
                    groups(n, WORKGROUP),
                    None,
                );
            }
        });
        stage(enc, "correspondence", &mut |enc| {
            for (pairs, bg) in &self.swaps {
                dispatch(enc, "wisp.swap", &p.swap, bg, groups(*pairs as usize, WORKGROUP), None);
            }
        });
        stage(enc, "attraction", &mut |enc| {
            dispatch(
                enc,
                "wisp.attract",
                &p.attract,
                &self.attract_bg,
                groups(n, WORKGROUP),
                None,
            );
        });
        // After the control particles moved: redistribution uses it this
        // frame, dart throwing the next.
        stage(enc, "control density", &mut |enc| self.controls.record(pr, enc));
        stage(enc, "control velocity", &mut |enc| {
            self.bins.record(pr, enc);
            dispatch(
                enc,
                "wisp.shepard",
                &p.shepard,
                &self.shepard_bg,
                groups(self.sim.grid.n_cells as usize, WORKGROUP),
                None,
            );
        });
        if let Some(v) = &self.vortex {
            stage(enc, "vortices", &mut |enc| v.record_field(pr, &self.counters, enc));
        }
        stage(enc, "advect", &mut |enc| {
            if let Some(v) = &self.vortex {
                v.record_advect(&p.advect, enc);
            }
            for r in &self.ranges {
                dispatch(
                    enc,
                    "wisp.advect",
                    &p.advect,
                    &r.advect,
                    groups(r.len as usize, WORKGROUP),
                    None,
                );
            }
        });
        if let Some(v) = &self.vortex {
            stage(enc, "vortex removal", &mut |enc| v.record_removal(pr, enc));
        }
        if fp.redistribute_count > 0 {
            stage(enc, "redistribute", &mut |enc| {
                enc.clear_buffer(&self.bounds, 0, None);
                dispatch(
                    enc,
                    "wisp.control_bounds",
                    &p.control_bounds,
                    &self.bounds_bg,
                    groups(n, WORKGROUP),
                    None,
                );
                enc.clear_buffer(&self.misses, 0, None);
                for r in &self.ranges {
                    if let Some(bg) = &r.redistribute {
                        dispatch(
                            enc,
                            "wisp.redistribute",
                            &p.redistribute,
                            bg,
                            groups(fp.redistribute_count as usize, WORKGROUP),
                            None,
                        );
                    }
                }
            });
        } else {
            enc.clear_buffer(&self.misses, 0, None);
        }
        if let Some(r) = &self.render {
            let n = fp.n_emitted;
            stage(enc, "shadow map", &mut |enc| r.record_shadow_map(enc, n));
            stage(enc, "occlusion", &mut |enc| r.record_occlusion(enc, n));
            stage(enc, "depth sort", &mut |enc| r.record_sort(pr, enc));
            stage(enc, "composite", &mut |enc| {
                r.record_composite(enc, n, self.target_view.as_ref())
            });
        }
        if timed && !wall {
            self.pending_times = timer.is_some();
            self.timer = timer;
        }
        self.wall_times = wall_times;
    }

    /// Read back this frame's statistics (stalls; for stats, not the frame loop).
    pub fn stats(&mut self, fp: &FrameParams) -> Result<(FrameStats, StageTimes)> {
        let ctx = self.ctx.clone();
        let mut enc = ctx.encoder("wisp.stats");
        // A mesh target's distance grid follows its animated pose.
        let tid = fp.target.target_id as usize;
        if let (Some(mp), Some(Some(m))) = (&self.mesh_pipes, self.meshes.get(tid)) {
            let want = super::cpu::sdf_tag(fp, false, m.deforming());
            if self.sdf_tag.as_ref() != Some(&want) {
                m.record_sdf(mp, &mut enc, !m.deforming());
                self.sdf_tag = Some(want);
            }
        }
        for r in &self.ranges {
            dispatch(
                &mut enc,
                "wisp.marker_stats",
                &self.pipes.marker_stats,
                &r.stats,
                groups(r.len as usize, WORKGROUP),
                None,
            );
        }
        dispatch(
            &mut enc,
            "wisp.control_stats",
            &self.pipes.control_stats,
            &self.control_stats_bg,
            groups(self.sim.n_controls as usize, WORKGROUP),
            None,
        );
        let times = match (self.pending_times, self.timer.as_mut()) {
            (true, Some(t)) => t.finish(&ctx, enc)?,
            _ => {
                ctx.submit_and_wait(enc)?;
                std::mem::take(&mut self.wall_times)
            }
        };
        self.pending_times = false;
        let mp: Vec<Vec4> = twin::read(
            &ctx,
            &self.marker_partials,
            (self.sim.n_markers.div_ceil(WORKGROUP)) as usize,
        )?;
        let cp: Vec<Vec4> = twin::read(
            &ctx,
            &self.control_partials,
            self.sim.n_controls.div_ceil(WORKGROUP) as usize,
        )?;
        let counters: Vec<u32> = twin::read(&ctx, &self.counters, 4)?;
        let misses: Vec<u32> = twin::read(&ctx, &self.misses, 1)?;
        let mut s = super::summarise(fp, &mp, &cp, counters[0], misses[0]);
        if let Some(v) = &self.vortex {
            let (omega, energy) = v.read_stats(&ctx)?;
            super::add_vortex_stats(&mut s, &counters, &omega, &energy, self.sim.grid.cell);
        }
        Ok((s, times))
    }

    /// Positions of the emitted markers (xyz; w = 1 after the first step).
    pub fn read_markers(&self, n_emitted: u32) -> Result<Vec<Vec4>> {
        twin::read(&self.ctx, &self.marker_pos, n_emitted as usize)
    }

    /// Live control particles, all target particles, and the assignment.
    pub fn read_controls(&self) -> Result<(Vec<Vec4>, Vec<Vec4>, Vec<u32>)> {
        let n = self.sim.n_controls as usize;
        let count = twin::read::<u32>(&self.ctx, &self.counters, 1)?[0] as usize;
        let mut c: Vec<Vec4> = twin::read(&self.ctx, &self.control_pos, n)?;
        c.truncate(count);
        let mut a: Vec<u32> = twin::read(&self.ctx, &self.assignment, n)?;
        a.truncate(count);
        Ok((c, twin::read(&self.ctx, &self.target_world, n)?, a))
    }
}

/// Fill a buffer with quiet NaNs (not-yet-live particles).
pub fn fill_nan(ctx: &GpuContext, buf: &wgpu::Buffer) {
    let words = (buf.size() / 4) as usize;
    const CHUNK: usize = 1 << 20;
    let chunk = vec![f32::NAN.to_bits(); CHUNK.min(words)];
    let mut at = 0;
    while at < words {
        let k = CHUNK.min(words - at);
        ctx.queue
            .write_buffer(buf, (at * 4) as u64, bytemuck::cast_slice(&chunk[..k]));
        at += k;
    }
}

/// The initial correspondence: a random permutation of the targets
/// (Fisher-Yates on the shared hash), identical on both backends.
pub fn initial_assignment(seed: u32, n: u32) -> Vec<u32> {
    let mut a: Vec<u32> = (0..n).collect();
    for i in (1..n as usize).rev() {
        let h = crate::rng::hash(seed, 0, crate::rng::stage::SWAPS, i as u32);
        let j = ((h as u64 * (i as u64 + 1)) >> 32) as usize;
        a.swap(i, j);
    }
    a
}
