//! The simulation: a scene run on the GPU (the caller's device) or on the CPU
//! twin, behind one interface. Both executors walk the same [`FramePlan`].

pub mod plan;
pub mod view;
crate::internal! {
    mod core;
    mod cpu;
    mod gpu;
    mod memory;
    mod params;
    mod shared;
    mod stages;
    mod state;
}

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use glam::Vec4;
pub use plan::{schedule, FramePlan, Planned, Stage, StageInfo};
use serde::Serialize;
pub use stages::render::Camera;
pub use view::GpuView;

/// Per-stage milliseconds of one frame, in stage order.
pub type StageTimes = Vec<(String, f64)>;

/// Per-stage milliseconds in the frame plan's order (a JSON object whose keys
/// come in that order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageMs(pub Vec<(String, f64)>);

impl StageMs {
    /// Whether no stage was measured.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    /// The milliseconds of the stage named `stage`, if it was measured.
    pub fn get(&self, stage: &str) -> Option<f64> {
        self.0.iter().find(|(k, _)| k == stage).map(|(_, v)| *v)
    }
    /// The stage names, in order.
    pub fn keys(&self) -> Vec<&str> {
        self.0.iter().map(|(k, _)| k.as_str()).collect()
    }
    /// (stage name, milliseconds), in order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, f64)> {
        self.0.iter().map(|(k, v)| (k.as_str(), *v))
    }
}

impl Serialize for StageMs {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// One line of stats.jsonl.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct FrameStats {
    /// The frame, from 0.
    pub frame: u32,
    /// Which backend ran it: "gpu", "cpu" (the parallel CPU path) or "twin".
    pub backend: &'static str,
    /// Markers emitted so far (this frame's included).
    pub markers: u32,
    /// Control particles placed so far (at most `control.count`).
    pub controls: u32,
    /// Σ |c − t_π(c)|² over live control particles.
    pub energy: f64,
    /// Markers whose target SDF is below one cell size, over markers emitted.
    pub inside_fraction: f64,
    /// Mean |target SDF| over markers with finite positions (domain units).
    pub mean_abs_sdf: f64,
    /// Markers whose position is not finite (0 in a healthy run).
    pub nan_count: u64,
    /// Markers redistribution meant to move but for which none of the
    /// `tries` points had control density at least ε.
    pub redistribute_misses: u32,
    /// Mean speed of the markers with finite positions this frame (domain
    /// units per second).
    pub mean_marker_speed: f64,
    /// Vortex particles alive at the end of the frame (after removal), at
    /// most `capacity`. This and the four vortex fields below are `Some` only
    /// in scenes with `[turbulence]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortices: Option<u32>,
    /// Their mean |ω| (0 when there are none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_vorticity: Option<f64>,
    /// Kinetic energy of the frame's vortex velocity grid, Σ ½|u_v|² · cell³.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortex_energy: Option<f64>,
    /// Fixed-point splat adds this frame that would have overflowed; 0 in a
    /// valid scene.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub splat_overflows: Option<u32>,
    /// Vortices whose |ω| was clamped to `max_magnitude` this frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortex_clamped: Option<u32>,
    /// Markers inside a collider at the end of the frame, by each collider's
    /// own distance at the frame's pose (0 in every scene). This and the two
    /// fields below are `Some` only in scenes with `[[collider]]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inside_colliders: Option<u32>,
    /// Markers stopped at a collider's surface or pushed out of one this frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collider_pushed: Option<u32>,
    /// Control particles stopped at a collider's surface or pushed out of one this frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collider_pushed_controls: Option<u32>,
    /// Milliseconds per stage of the frame plan, in its order: GPU timestamps
    /// on hardware adapters; on a software adapter (lavapipe) the wall clock
    /// around a waited submit per stage; CPU wall clock on the CPU backend;
    /// empty when not measured.
    pub stage_ms: StageMs,
}

/// Which backend runs the stages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    /// Every stage a compute kernel on a wgpu device.
    Gpu,
    /// The parallel CPU path: the stages that dominate on every core, each the
    /// same bits as its twin (what a user without a GPU runs).
    Cpu,
    /// The single-threaded twins: the reference the tests hold the others to.
    Twin,
}

impl BackendKind {
    /// The name `--backend`, `wisp bench` and stats use.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Gpu => "gpu",
            BackendKind::Cpu => "cpu",
            BackendKind::Twin => "twin",
        }
    }
}

enum Imp {
    Gpu(Box<gpu::GpuSim>),
    Cpu(Box<cpu::CpuSim>),
}

/// A scene being simulated. `step` advances one frame; statistics and
/// particle data are read back only when asked for.
///
/// The scene is fixed for the simulation's life (its buffers are sized from
/// it): to change a scene, build a new simulation. On one device that is
/// cheap, as every simulation shares the device's pipelines.
pub struct Simulation {
    /// Unique in the process: what a renderer keeps its per-simulation buffers by.
    id: u64,
    /// Held while the simulation lives: a renderer frees its buffers for it
    /// once this has no strong count.
    alive: std::sync::Arc<()>,
    scene: Scene,
    frame: u32,
    imp: Imp,
    last_times: StageTimes,
    timed: bool,
    /// The camera frames are drawn from (scenes with `[render]`).
    camera: Option<Camera>,
    pending_stats: Option<PendingStats>,
}

/// Statistics asked for with [`Simulation::request_stats`].
enum PendingStats {
    /// Being read back from the device: the frame, and the readback.
    Gpu(u32, crate::readback::PendingReadback),
    /// Computed already (the CPU twin).
    Ready(Box<FrameStats>),
}

impl Simulation {
    /// On the caller's device (pipelines are built once per device and shared).
    pub fn gpu(scene: &Scene, ctx: &GpuContext) -> Result<Self> {
        Ok(Simulation {
            id: next_id(),
            alive: std::sync::Arc::new(()),
            scene: scene.clone(),
            frame: 0,
            imp: Imp::Gpu(Box::new(gpu::GpuSim::new(ctx, scene)?)),
            last_times: Vec::new(),
            timed: false,
            camera: scene.render.as_ref().map(Camera::of),
            pending_stats: None,
        })
    }

    /// On the parallel CPU path (every core; the twin's results bit for bit).
    pub fn cpu(scene: &Scene) -> Result<Self> {
        Self::host(scene, true)
    }

    /// On the single-threaded CPU twins (the reference).
    pub fn twin(scene: &Scene) -> Result<Self> {
        Self::host(scene, false)
    }

    fn host(scene: &Scene, parallel: bool) -> Result<Self> {
        Ok(Simulation {
            id: next_id(),
            alive: std::sync::Arc::new(()),
            scene: scene.clone(),
            frame: 0,
            imp: Imp::Cpu(Box::new(cpu::CpuSim::new(scene, parallel)?)),
            last_times: Vec::new(),
            timed: false,
            camera: scene.render.as_ref().map(Camera::of),
            pending_stats: None,
        })
    }

    /// The scene being simulated.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Which backend runs it: the GPU, the parallel CPU path, or the twins.
    pub fn backend(&self) -> BackendKind {
        match &self.imp {
            Imp::Gpu(_) => BackendKind::Gpu,
            Imp::Cpu(c) if c.parallel => BackendKind::Cpu,
            Imp::Cpu(_) => BackendKind::Twin,
        }
    }

    /// The next frame to run.
    pub fn frame(&self) -> u32 {
        self.frame
    }

    /// The plan of the next frame: which stages run and why.
    pub fn plan(&self) -> FramePlan {
        FramePlan::new(&self.scene, self.frame)
    }

    /// Markers emitted through the last frame run (0 before the first frame).
    pub fn live_markers(&self) -> u32 {
        match self.frame {
            0 => 0,
            f => self.scene.emitted_through(f - 1) as u32,
        }
    }

    /// The marker slots emitted through the last frame run, emitter by
    /// emitter: each emitter fills its own slot range from its start, so with
    /// several emitters at a rate the emitted markers are these ranges, not
    /// one prefix (slots outside them are NaN).
    pub fn emitted_ranges(&self) -> Vec<std::ops::Range<u32>> {
        if self.frame == 0 {
            return Vec::new();
        }
        let fp = params::FrameParams::from_scene(&self.scene, self.frame - 1);
        fp.emit
            .iter()
            .take(self.scene.emitters.len())
            .map(|e| {
                let end = e[0] + e[1];
                end - e[3]..end
            })
            .filter(|r| !r.is_empty())
            .collect()
    }

    /// Measure per-stage times on each [`Simulation::step`] (GPU timestamps,
    /// or wall clock on software adapters and the CPU twin).
    /// [`Simulation::record_step`] never measures: it neither submits nor
    /// waits on the caller's encoder.
    pub fn set_timed(&mut self, timed: bool) {
        self.timed = timed;
    }

    /// Record the next frame into the caller's encoder: no submit, no wait, no
    /// readback. Any number of frames may be recorded before one submit (each
    /// frame's parameters go through a small buffer of its own). On the CPU
    /// backend the frame runs now and the encoder is untouched.
    pub fn record_step(&mut self, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        let plan = self.plan();
        match &mut self.imp {
            Imp::Gpu(g) => g.record(&plan, enc)?,
            Imp::Cpu(c) => self.last_times = c.step(&plan)?,
        }
        self.frame += 1;
        Ok(())
    }

    /// Run the next frame (GPU: records and submits without waiting, unless
    /// timing on a software adapter).
    pub fn step(&mut self) -> Result<()> {
        let plan = self.plan();
        match &mut self.imp {
            Imp::Gpu(g) => g.step(&plan, self.timed)?,
            Imp::Cpu(c) => self.last_times = c.step(&plan)?,
        }
        self.frame += 1;
        Ok(())
    }

    /// Statistics of the last frame run.
    pub fn stats(&mut self) -> Result<FrameStats> {
        let fp = params::FrameParams::from_scene(&self.scene, self.frame.saturating_sub(1));
        let (mut s, times) = match &mut self.imp {
            Imp::Gpu(g) => g.stats(&fp)?,
            Imp::Cpu(c) => (c.stats(&fp)?, std::mem::take(&mut self.last_times)),
        };
        if self.timed {
            s.stage_ms = StageMs(times);
        }
        s.backend = self.backend().name();
        Ok(s)
    }

    /// Start reading the last frame's statistics back without waiting (on the
    /// GPU: the stats kernels and one copy are submitted and the copy is mapped
    /// asynchronously; on the CPU twin they are computed now). No stage times.
    /// Returns false, doing nothing, while an earlier request is not collected.
    pub fn request_stats(&mut self) -> Result<bool> {
        if self.pending_stats.is_some() {
            return Ok(false);
        }
        let f = self.frame.saturating_sub(1);
        let fp = params::FrameParams::from_scene(&self.scene, f);
        let backend = self.backend().name();
        self.pending_stats = Some(match &mut self.imp {
            Imp::Gpu(g) => PendingStats::Gpu(f, g.request_stats(&fp)?),
            Imp::Cpu(c) => PendingStats::Ready(Box::new(FrameStats {
                backend,
                ..c.stats(&fp)?
            })),
        });
        Ok(true)
    }

    /// The statistics asked for with [`Simulation::request_stats`], once the
    /// device has delivered them: polls the device, never waits. None while
    /// they are on their way, or when none were asked for.
    pub fn poll_stats(&mut self) -> Option<Result<FrameStats>> {
        match self.pending_stats.take()? {
            PendingStats::Ready(s) => Some(Ok(*s)),
            PendingStats::Gpu(f, rb) => {
                let Imp::Gpu(g) = &self.imp else { return None };
                match g_poll(g, &rb) {
                    None => {
                        self.pending_stats = Some(PendingStats::Gpu(f, rb));
                        None
                    }
                    Some(Err(e)) => Some(Err(e)),
                    Some(Ok(data)) => Some(
                        g.parse_stats(&params::FrameParams::from_scene(&self.scene, f), &data)
                            .map(|s| FrameStats {
                                backend: BackendKind::Gpu.name(),
                                ..s
                            }),
                    ),
                }
            }
        }
    }

    /// The camera frames are drawn from (scenes with `[render]`): the scene's,
    /// until [`Simulation::set_camera`].
    pub fn camera(&self) -> Option<Camera> {
        self.camera
    }

    /// Draw frames from `camera` from now on, at its size, without rebuilding
    /// anything (it rewrites the render uniform; wisp's own target is remade
    /// when the size changes, and a target set with
    /// [`Simulation::set_render_target`] must then be of the new size). The
    /// simulation itself never depends on the camera: frames after a change
    /// are those of a simulation built with that camera. Frames recorded but
    /// not yet submitted are drawn with it too.
    pub fn set_camera(&mut self, camera: Camera) -> Result<()> {
        match &mut self.imp {
            Imp::Gpu(g) => g.set_camera(&camera)?,
            Imp::Cpu(c) => {
                camera.check()?;
                c.render.as_mut().ok_or_else(gpu::no_render)?.rp.set_camera(&camera);
            }
        }
        self.camera = Some(camera);
        Ok(())
    }

    /// Draw the last frame run again, with the current camera, into the render
    /// target (the depth sort and the compositing only; on the CPU twin now).
    /// For a camera change while no frame is being run. Before the first frame
    /// there is nothing to draw, and nothing is recorded.
    pub fn record_redraw(&mut self, enc: &mut wgpu::CommandEncoder) -> Result<()> {
        if self.camera.is_none() {
            return Err(gpu::no_render());
        }
        if self.frame == 0 {
            return Ok(());
        }
        let fp = params::FrameParams::from_scene(&self.scene, self.frame - 1);
        match &mut self.imp {
            Imp::Gpu(g) => g.record_redraw(enc, fp.n_emitted),
            Imp::Cpu(c) => {
                stages::render::depth_sort::run_cpu(c);
                stages::render::composite::run_cpu(c, &fp);
                Ok(())
            }
        }
    }

    /// Positions of the markers emitted so far, in slot order (emitter by
    /// emitter; see [`Simulation::emitted_ranges`]): a host copy, allocated
    /// fallibly; [`Simulation::markers_chunks`] streams them instead.
    pub fn markers(&self) -> Result<Vec<Vec4>> {
        let n: u32 = self.emitted_ranges().iter().map(|r| r.end - r.start).sum();
        let mut v = crate::host::try_with_capacity("markers (copy)", n as usize)?;
        self.markers_chunks(|c| {
            v.extend_from_slice(c);
            Ok(())
        })?;
        Ok(v)
    }

    /// Every marker slot, emitted or not (NaN where not yet emitted): the
    /// emitters fill their own ranges, so emitted markers need not be a prefix.
    pub fn marker_slots(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => g.read_markers(g.core.sim.n_markers),
            Imp::Cpu(c) => {
                let mut v = crate::host::try_with_capacity("marker slots (copy)", c.marker_pos.len())?;
                v.extend_from_slice(&c.marker_pos);
                Ok(v)
            }
        }
    }

    /// The positions of the markers emitted so far, in slot order, handed to
    /// `f` in chunks (from the device at most [`crate::split::READ_CHUNK`]
    /// bytes at a time): what export uses, so host memory does not grow with
    /// the count.
    pub fn markers_chunks(&self, mut f: impl FnMut(&[Vec4]) -> Result<()>) -> Result<()> {
        for r in self.emitted_ranges() {
            match &self.imp {
                Imp::Gpu(g) => g.read_markers_chunks(r.start, r.end - r.start, &mut f)?,
                Imp::Cpu(c) => {
                    let per = (crate::split::READ_CHUNK / 16) as usize;
                    c.marker_pos[r.start as usize..r.end as usize]
                        .chunks(per)
                        .try_for_each(&mut f)?
                }
            }
        }
        Ok(())
    }

    /// The colours of the markers emitted so far with their positions, in
    /// slot order, handed to `f` in chunks of equal length (RGBA8, red in the
    /// low byte; see `stages::color`). Coloured scenes only
    /// ([`Scene::colored`]); otherwise an error naming `emitter[].color`.
    pub fn colored_markers_chunks(&self, mut f: impl FnMut(&[Vec4], &[u32]) -> Result<()>) -> Result<()> {
        if !self.scene.colored() {
            return Err(no_colors());
        }
        for r in self.emitted_ranges() {
            match &self.imp {
                Imp::Gpu(g) => {
                    let colors = g.core.marker_color.as_ref().ok_or_else(no_colors)?;
                    let mut at = r.start as u64;
                    g.read_markers_chunks(r.start, r.end - r.start, |pos| {
                        let col: Vec<u32> = colors.read(&g.ctx, at, pos.len() as u64)?;
                        at += pos.len() as u64;
                        f(pos, &col)
                    })?
                }
                Imp::Cpu(c) => {
                    let colors = &c.marker_color.as_ref().ok_or_else(no_colors)?.colors;
                    let per = (crate::split::READ_CHUNK / 16) as usize;
                    let (a, b) = (r.start as usize, r.end as usize);
                    for (pos, col) in c.marker_pos[a..b].chunks(per).zip(colors[a..b].chunks(per)) {
                        f(pos, col)?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Every marker slot's colour (0 where not yet emitted): coloured scenes only.
    pub fn marker_color_slots(&self) -> Result<Vec<u32>> {
        match &self.imp {
            Imp::Gpu(g) => {
                let c = g.core.marker_color.as_ref().ok_or_else(no_colors)?;
                c.read(&g.ctx, 0, c.len())
            }
            Imp::Cpu(c) => Ok(c.marker_color.as_ref().ok_or_else(no_colors)?.colors.clone()),
        }
    }

    /// The grid velocity the markers were last advected with (u_c, plus u_v
    /// with turbulence), one vec4 per cell of the scene's grid.
    pub fn advect_velocity(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => crate::twin::read(&g.ctx, &g.core.advect_velocity, self.scene.grid().n_cells()),
            Imp::Cpu(c) => Ok(c.advect_grid().to_vec()),
        }
    }

    /// The last frame's image (scenes with `[render]`; reads back on the GPU).
    pub fn image(&self) -> Result<Option<crate::image::Image>> {
        match &self.imp {
            Imp::Gpu(g) => match &g.render {
                Some(r) => Ok(Some(r.composite.read_image(&g.ctx)?)),
                None => Ok(None),
            },
            Imp::Cpu(c) => Ok(c.render.as_ref().and_then(|r| r.image.clone())),
        }
    }

    /// Composite into the caller's `Rgba8Unorm` view (of the scene's render
    /// size) instead of wisp's own target (GPU backend; None: wisp's target).
    pub fn set_render_target(&mut self, view: Option<wgpu::TextureView>) {
        if let Imp::Gpu(g) = &mut self.imp {
            g.target_view = view;
        }
    }

    /// Live control particles, every target particle, and the assignment.
    pub fn controls(&self) -> Result<(Vec<Vec4>, Vec<Vec4>, Vec<u32>)> {
        match &self.imp {
            Imp::Gpu(g) => g.read_controls(),
            Imp::Cpu(c) => {
                let k = c.counters[0] as usize;
                Ok((
                    c.control_pos[..k].to_vec(),
                    c.target_world.clone(),
                    c.assignment[..k].to_vec(),
                ))
            }
        }
    }

    /// The device buffers a wgpu app may bind (GPU backend; None on the CPU).
    pub fn view(&self) -> Option<GpuView<'_>> {
        match &self.imp {
            Imp::Gpu(g) => Some(GpuView::new(g, self.live_markers(), self.frame)),
            Imp::Cpu(_) => None,
        }
    }

    /// The sections of this simulation's state: every buffer that carries
    /// information from one frame to the next, by name (for checkpoints).
    pub fn state_sections(&self) -> Vec<state::Section> {
        state::sections(&self.scene)
    }

    /// Read one section of the state (GPU: reads the buffer back; stalls).
    pub fn read_state(&mut self, s: &state::Section) -> Result<Vec<u8>> {
        let bytes = match &mut self.imp {
            Imp::Gpu(g) => state::read_gpu(g, s)?,
            Imp::Cpu(c) => state::read_cpu(c, &s.name)?,
        };
        debug_assert_eq!(bytes.len() as u64, s.bytes);
        Ok(bytes)
    }

    /// Overwrite one section of the state.
    pub fn write_state(&mut self, s: &state::Section, bytes: &[u8]) -> Result<()> {
        match &mut self.imp {
            Imp::Gpu(g) => state::write_gpu(g, s, bytes),
            Imp::Cpu(c) => state::write_cpu(c, &s.name, bytes),
        }
    }

    /// Continue as if `frame` frames had run (after the state of a run that
    /// had reached it was written back with [`Simulation::write_state`]).
    pub fn set_frame(&mut self, frame: u32) {
        self.frame = frame;
    }

    /// The device the simulation runs on (GPU backend).
    pub fn gpu_context(&self) -> Option<&GpuContext> {
        match &self.imp {
            Imp::Gpu(g) => Some(&g.ctx),
            Imp::Cpu(_) => None,
        }
    }

    /// Unique among the simulations of this process.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// A handle that dies with the simulation.
    pub(crate) fn alive(&self) -> std::sync::Weak<()> {
        std::sync::Arc::downgrade(&self.alive)
    }

    /// The device state (GPU backend).
    pub(crate) fn gpu_sim(&self) -> Option<&gpu::GpuSim> {
        match &self.imp {
            Imp::Gpu(g) => Some(g),
            Imp::Cpu(_) => None,
        }
    }

    /// The CPU state (CPU backend; for tests and tools that compare backends).
    #[cfg(feature = "internals")]
    #[doc(hidden)]
    pub fn cpu_state(&self) -> Option<&cpu::CpuSim> {
        match &self.imp {
            Imp::Cpu(c) => Some(c),
            Imp::Gpu(_) => None,
        }
    }
}

/// Colours asked of a scene whose markers carry none.
fn no_colors() -> crate::error::WispError {
    crate::error::WispError::invalid(
        "marker colours",
        "a scene with no [[emitter]] color",
        "a scene where some emitter has color = [r, g, b]",
    )
}

fn next_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Poll a GPU stats readback: None while pending.
fn g_poll(g: &gpu::GpuSim, rb: &crate::readback::PendingReadback) -> Option<Result<Vec<Vec<u8>>>> {
    Some(rb.poll(&g.ctx)?.and_then(|d| match d {
        crate::readback::ReadbackData::Buffers(b) => Ok(b),
        crate::readback::ReadbackData::Image(_) => Err(crate::error::WispError::Map {
            context: "stats readback".into(),
            message: "an image where buffers were expected".into(),
        }),
    }))
}
