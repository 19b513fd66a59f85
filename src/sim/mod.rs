//! The simulation: a scene run on the GPU (the caller's device) or on the CPU
//! twin, behind one interface. Both executors walk the same [`FramePlan`].

pub mod cpu;
pub mod gpu;
pub mod memory;
pub mod params;
pub mod plan;
pub mod shared;
pub mod stages;
pub mod view;

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use glam::Vec4;
pub use plan::{schedule, FramePlan, Planned, Stage, StageInfo};
use serde::Serialize;
pub use view::GpuView;

/// Per-stage milliseconds of one frame, in stage order.
pub type StageTimes = Vec<(String, f64)>;

/// Per-stage milliseconds in the frame plan's order (a JSON object whose keys
/// come in that order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageMs(pub Vec<(String, f64)>);

impl StageMs {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    pub fn get(&self, stage: &str) -> Option<f64> {
        self.0.iter().find(|(k, _)| k == stage).map(|(_, v)| *v)
    }
    /// The stage names, in order.
    pub fn keys(&self) -> Vec<&str> {
        self.0.iter().map(|(k, _)| k.as_str()).collect()
    }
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
    pub frame: u32,
    pub markers: u32,
    pub controls: u32,
    /// Σ |c − t_π(c)|² over live control particles.
    pub energy: f64,
    /// Markers whose target SDF is below one cell size, over markers emitted.
    pub inside_fraction: f64,
    pub mean_abs_sdf: f64,
    pub nan_count: u64,
    pub redistribute_misses: u32,
    pub mean_marker_speed: f64,
    /// The vortex layer (scenes with `[turbulence]` only): live vortices, their
    /// mean |ω|, the kinetic energy of the vortex velocity grid (Σ ½|u_v|² · cell³),
    /// fixed-point splat adds that would have overflowed, and vortices whose |ω|
    /// was clamped to `max_magnitude` this frame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortices: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_vorticity: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortex_energy: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub splat_overflows: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vortex_clamped: Option<u32>,
    /// Milliseconds per stage of the frame plan, in its order: GPU timestamps
    /// on hardware adapters; on a software adapter (lavapipe) the wall clock
    /// around a waited submit per stage; CPU wall clock on the CPU backend;
    /// empty when not measured.
    pub stage_ms: StageMs,
}

/// Which backend runs the stages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendKind {
    Gpu,
    Cpu,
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
    scene: Scene,
    frame: u32,
    imp: Imp,
    last_times: StageTimes,
    timed: bool,
}

impl Simulation {
    /// On the caller's device (pipelines are built once per device and shared).
    pub fn gpu(scene: &Scene, ctx: &GpuContext) -> Result<Self> {
        Ok(Simulation {
            scene: scene.clone(),
            frame: 0,
            imp: Imp::Gpu(Box::new(gpu::GpuSim::new(ctx, scene)?)),
            last_times: Vec::new(),
            timed: false,
        })
    }

    /// On the CPU twin.
    pub fn cpu(scene: &Scene) -> Result<Self> {
        Ok(Simulation {
            scene: scene.clone(),
            frame: 0,
            imp: Imp::Cpu(Box::new(cpu::CpuSim::new(scene)?)),
            last_times: Vec::new(),
            timed: false,
        })
    }

    /// The scene being simulated.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn backend(&self) -> BackendKind {
        match self.imp {
            Imp::Gpu(_) => BackendKind::Gpu,
            Imp::Cpu(_) => BackendKind::Cpu,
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

    /// Markers emitted through the last frame run (the live prefix of the
    /// marker buffers; 0 before the first frame).
    pub fn live_markers(&self) -> u32 {
        match self.frame {
            0 => 0,
            f => self.scene.emitted_through(f - 1) as u32,
        }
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
            Imp::Gpu(g) => g.record(&plan, enc),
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
        Ok(s)
    }

    /// Positions of the markers emitted so far (a host copy, allocated
    /// fallibly; [`Simulation::markers_chunks`] streams them instead).
    pub fn markers(&self) -> Result<Vec<Vec4>> {
        let n = self.live_markers() as usize;
        match &self.imp {
            Imp::Gpu(g) => g.read_markers(n as u32),
            Imp::Cpu(c) => {
                let mut v = crate::host::try_with_capacity("markers (copy)", n)?;
                v.extend_from_slice(&c.marker_pos[..n]);
                Ok(v)
            }
        }
    }

    /// The positions of the markers emitted so far, handed to `f` in order in
    /// chunks (from the device at most [`crate::split::READ_CHUNK`] bytes at
    /// a time): what export uses, so host memory does not grow with the count.
    pub fn markers_chunks(&self, mut f: impl FnMut(&[Vec4]) -> Result<()>) -> Result<()> {
        let n = self.live_markers() as usize;
        match &self.imp {
            Imp::Gpu(g) => g.read_markers_chunks(n as u32, f),
            Imp::Cpu(c) => {
                let per = (crate::split::READ_CHUNK / 16) as usize;
                c.marker_pos[..n].chunks(per).try_for_each(&mut f)
            }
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

    /// The CPU state (CPU backend; for tests and tools that compare backends).
    pub fn cpu_state(&self) -> Option<&cpu::CpuSim> {
        match &self.imp {
            Imp::Cpu(c) => Some(c),
            Imp::Gpu(_) => None,
        }
    }
}
