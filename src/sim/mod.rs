//! The simulation: a scene run on the GPU (the caller's device) or on the CPU
//! twin, behind one interface.

pub mod cpu;
pub mod gpu;
pub mod mesh_gpu;
pub mod params;
pub mod stages;
pub mod vortex;
pub mod vortex_gpu;

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::scene::{Placement, Scene};
use glam::Vec4;
use params::FrameParams;
use serde::Serialize;
use std::collections::BTreeMap;

/// Per-stage milliseconds of one frame, in stage order.
pub type StageTimes = Vec<(String, f64)>;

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
    /// Milliseconds per stage: GPU timestamps on hardware adapters; on a
    /// software adapter (lavapipe) the wall clock around a waited submit per
    /// stage; CPU wall clock on the CPU backend; empty when not measured.
    pub stage_ms: BTreeMap<String, f64>,
}

/// Reduce the per-workgroup partials both backends produce.
pub(crate) fn summarise(
    fp: &FrameParams,
    marker_partials: &[Vec4],
    control_partials: &[Vec4],
    controls: u32,
    misses: u32,
) -> FrameStats {
    let mut m = [0f64; 4];
    for p in marker_partials {
        for (a, v) in m.iter_mut().zip(p.to_array()) {
            *a += v as f64;
        }
    }
    let energy: f64 = control_partials.iter().map(|p| p.x as f64).sum();
    let live = (fp.n_emitted as f64 - m[1]).max(0.0);
    FrameStats {
        frame: fp.frame,
        markers: fp.n_emitted,
        controls,
        energy,
        inside_fraction: if fp.n_emitted > 0 {
            m[0] / fp.n_emitted as f64
        } else {
            0.0
        },
        mean_abs_sdf: if live > 0.0 { m[2] / live } else { 0.0 },
        nan_count: m[1] as u64,
        redistribute_misses: misses,
        mean_marker_speed: if live > 0.0 { m[3] / live } else { 0.0 },
        vortices: None,
        mean_vorticity: None,
        vortex_energy: None,
        splat_overflows: None,
        vortex_clamped: None,
        stage_ms: BTreeMap::new(),
    }
}

/// Fill the vortex fields from counters [controls, vortices, overflows, clamped].
pub(crate) fn add_vortex_stats(
    s: &mut FrameStats,
    counters: &[u32],
    omega: &[Vec4],
    energy_partials: &[f32],
    cell: f32,
) {
    let (n, mean, e) = vortex::vortex_stats(counters, omega, energy_partials, cell);
    s.vortices = Some(n);
    s.mean_vorticity = Some(mean);
    s.vortex_energy = Some(e);
    s.splat_overflows = Some(counters[2]);
    s.vortex_clamped = Some(counters[3]);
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
pub struct Simulation {
    pub scene: Scene,
    frame: u32,
    imp: Imp,
    last_times: StageTimes,
    timed: bool,
}

impl Simulation {
    /// On the caller's device.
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

    /// Measure per-stage times (GPU timestamps or CPU wall clock) on each step.
    pub fn set_timed(&mut self, timed: bool) {
        self.timed = timed;
    }

    /// The GPU state, for a caller that binds wisp's buffers.
    pub fn gpu_state(&self) -> Option<&gpu::GpuSim> {
        match &self.imp {
            Imp::Gpu(g) => Some(g),
            Imp::Cpu(_) => None,
        }
    }

    /// Record the next frame into the caller's encoder (GPU backend; on the CPU
    /// backend the frame runs now and the encoder is untouched).
    pub fn record_step(&mut self, enc: &mut wgpu::CommandEncoder) {
        let fp = FrameParams::from_scene(&self.scene, self.frame);
        match &mut self.imp {
            Imp::Gpu(g) => g.record(&self.scene, &fp, enc, self.timed),
            Imp::Cpu(c) => self.last_times = c.step(&self.scene, &fp),
        }
        self.frame += 1;
    }

    /// Run the next frame (GPU: records and submits without waiting).
    pub fn step(&mut self) -> Result<()> {
        match &self.imp {
            Imp::Gpu(g) => {
                let ctx = g.ctx.clone();
                let mut enc = ctx.encoder("wisp.frame");
                self.record_step(&mut enc);
                ctx.checked("frame", || ctx.queue.submit([enc.finish()]))?;
            }
            Imp::Cpu(_) => {
                let mut dummy = None;
                self.cpu_step(&mut dummy);
            }
        }
        Ok(())
    }

    fn cpu_step(&mut self, _unused: &mut Option<()>) {
        let fp = FrameParams::from_scene(&self.scene, self.frame);
        if let Imp::Cpu(c) = &mut self.imp {
            self.last_times = c.step(&self.scene, &fp);
        }
        self.frame += 1;
    }

    /// Statistics of the last frame run.
    pub fn stats(&mut self) -> Result<FrameStats> {
        let last = self.frame.saturating_sub(1);
        let fp = FrameParams::from_scene(&self.scene, last);
        let (mut s, times) = match &mut self.imp {
            Imp::Gpu(g) => g.stats(&fp)?,
            Imp::Cpu(c) => (c.stats(&fp), std::mem::take(&mut self.last_times)),
        };
        if self.timed {
            for (k, v) in times {
                *s.stage_ms.entry(k).or_insert(0.0) += v;
            }
        }
        Ok(s)
    }

    /// Positions of the markers emitted so far.
    pub fn markers(&self) -> Result<Vec<Vec4>> {
        let n = self.scene.emitted_through(self.frame.saturating_sub(1)) as usize;
        match &self.imp {
            Imp::Gpu(g) => g.read_markers(n as u32),
            Imp::Cpu(c) => Ok(c.marker_pos[..n].to_vec()),
        }
    }

    /// Every marker slot, emitted or not (NaN where not yet emitted): the
    /// emitters fill their own ranges, so emitted markers need not be a prefix.
    pub fn marker_slots(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => g.read_markers(g.sim.n_markers),
            Imp::Cpu(c) => Ok(c.marker_pos.clone()),
        }
    }

    /// The grid velocity the markers were last advected with (u_c, plus u_v
    /// with turbulence), one vec4 per cell of the scene's grid.
    pub fn advect_velocity(&self) -> Result<Vec<Vec4>> {
        match &self.imp {
            Imp::Gpu(g) => crate::twin::read(&g.ctx, &g.advect_velocity, self.scene.grid().n_cells()),
            Imp::Cpu(c) => Ok(c.vortex.as_ref().map_or(&c.velocity, |v| &v.combined).clone()),
        }
    }

    /// The last frame's image (scenes with `[render]`; reads back on the GPU).
    pub fn image(&self) -> Result<Option<crate::render::Image>> {
        match &self.imp {
            Imp::Gpu(g) => match &g.render {
                Some(r) => Ok(Some(r.read_image(&g.ctx)?)),
                None => Ok(None),
            },
            Imp::Cpu(c) => Ok(c.render.as_ref().and_then(|r| r.image.clone())),
        }
    }

    /// Composite into the caller's Rgba8Unorm view (of the scene's render size)
    /// instead of wisp's own target (GPU backend).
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
}

/// A stage the scene's schedule runs, and when.
#[derive(Clone, Debug, PartialEq)]
pub struct StageInfo {
    pub name: &'static str,
    pub kernels: &'static [&'static str],
    pub when: String,
}

/// The stages a scene runs, in frame order. Stages for effects the scene
/// does not use are absent.
pub fn schedule(scene: &Scene) -> Vec<StageInfo> {
    let mut s = vec![
        StageInfo {
            name: "emit",
            kernels: &["emit"],
            when: "frames that emit markers".into(),
        },
        StageInfo {
            name: "marker density",
            kernels: &["splat", "fixed_to_f32", "tent_blur"],
            when: "every frame".into(),
        },
        StageInfo {
            name: "place",
            kernels: &[
                "place_potential",
                "place_darts",
                "scan_reduce",
                "scan_down",
                "place_commit",
                "count_add",
            ],
            when: match scene.control.placement {
                Placement::Once => "frames that emit markers (policy once)".into(),
                Placement::EveryFrame => "every frame until N control particles (policy every_frame)".into(),
            },
        },
        StageInfo {
            name: "targets",
            kernels: &[
                "target_sdf",
                "radix_histogram",
                "radix_scatter",
                "target_pick",
                "target_pose",
            ],
            when: "sampling on frame 0 and at each target change; pose every frame".into(),
        },
    ];
    let meshes = scene.targets.iter().filter(|t| t.loaded.is_some()).count();
    let deforming = scene
        .targets
        .iter()
        .filter(|t| t.loaded.as_ref().is_some_and(|m| m.deforming()))
        .count();
    if scene.targets.len() > 1 {
        s.push(StageInfo {
            name: "target switch",
            kernels: &["switch_keys", "radix_histogram", "radix_scatter", "switch_assign"],
            when: "at each target change: the correspondence restarts from the control particles' positions".into(),
        });
    }
    if meshes > 0 {
        s.push(StageInfo {
            name: "mesh targets",
            kernels: &["mesh_pose", "mesh_refit", "mesh_sdf"],
            when: format!(
                "{meshes} mesh target(s): SDF when sampled, and for stats when the mesh moved (before marker_stats)"
            ),
        });
    }
    if deforming > 0 {
        s.push(StageInfo {
            name: "deforming",
            kernels: &["target_embed", "mesh_pose", "target_pose_mesh"],
            when: format!(
                "{deforming} deforming target(s): embed after sampling; pose every frame instead of target_pose"
            ),
        });
    }
    s.extend([
        StageInfo {
            name: "correspondence",
            kernels: &["swap"],
            when: "every frame".into(),
        },
        StageInfo {
            name: "attraction",
            kernels: &["attract"],
            when: "every frame".into(),
        },
        StageInfo {
            name: "control density",
            kernels: &["splat", "fixed_to_f32", "tent_blur"],
            when: "every frame, after the control particles move".into(),
        },
        StageInfo {
            name: "control velocity",
            kernels: &["bin_keys", "radix_histogram", "radix_scatter", "bin_ranges", "shepard"],
            when: "every frame".into(),
        },
        StageInfo {
            name: "advect",
            kernels: &["advect"],
            when: "every frame".into(),
        },
    ]);
    if scene.turbulence.is_some() {
        s.insert(
            s.len() - 1,
            StageInfo {
                name: "vortices",
                kernels: &[
                    "vortex_spawn",
                    "scan_reduce",
                    "scan_down",
                    "vortex_commit",
                    "count_add",
                    "vortex_splat",
                    "combine",
                    "bin_keys",
                    "radix_histogram",
                    "radix_scatter",
                    "bin_ranges",
                    "vortex_pse",
                    "vortex_spin",
                ],
                when: "every frame".into(),
            },
        );
        s.push(StageInfo {
            name: "vortex removal",
            kernels: &["vortex_keep", "scan_reduce", "scan_down", "vortex_compact", "count_add"],
            when: "every frame".into(),
        });
    }
    if scene.redistribute.enabled && scene.redistribute.count > 0 {
        s.push(StageInfo {
            name: "redistribute",
            kernels: &["control_bounds", "redistribute"],
            when: "every frame".into(),
        });
    }
    if scene.render.is_some() {
        s.push(StageInfo {
            name: "shadow map",
            kernels: &["shadow_map"],
            when: "every frame".into(),
        });
        s.push(StageInfo {
            name: "occlusion",
            kernels: &["occlusion"],
            when: "every frame".into(),
        });
        s.push(StageInfo {
            name: "depth sort",
            kernels: &["depth_keys", "radix_histogram", "radix_scatter"],
            when: "every frame".into(),
        });
        s.push(StageInfo {
            name: "composite",
            kernels: &["composite (render pass)"],
            when: "every frame".into(),
        });
    }
    s
}
