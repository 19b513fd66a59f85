//! Helpers for benchmarks, the CLI's `bench` and tests that run a shipped
//! scene at another size; the per-stage timing loop `wisp bench` prints.

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::scene::Scene;
use crate::sim::Simulation;
use serde::Serialize;
use std::collections::BTreeMap;

/// The scene with its emitters scaled to `total` markers, all emitted on
/// frame 0 (the control count capped at the marker count).
pub fn scaled(scene: &Scene, total: u64) -> Scene {
    let mut s = scene.clone();
    let have = s.total_markers().max(1);
    let mut left = total;
    let n = s.emitters.len();
    for (i, e) in s.emitters.iter_mut().enumerate() {
        let m = if i + 1 == n {
            left
        } else {
            (e.markers as u128 * total as u128 / have as u128) as u64
        };
        e.markers = m.max(1);
        left = left.saturating_sub(m);
        e.rate = 0;
        e.start_frame = 0;
    }
    s.control.count = s.control.count.min(s.total_markers() as u32);
    s
}

/// A backend `wisp bench` times, named as `--backend` spells it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Gpu,
    Cpu,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Gpu => "gpu",
            Backend::Cpu => "cpu",
        }
    }
}

/// One timed stage (or the whole `frame`) at one marker count on one backend.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    pub stage: String,
    pub markers: u64,
    pub backend: &'static str,
    /// Mean milliseconds over the timed frames (over the warm-up frames for
    /// a stage that ran only there).
    pub ms: f64,
    /// The stage ran only in warm-up (emission, placement, sampling on frame
    /// 0): left out of the frame row.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub warmup_only: bool,
}

/// What `wisp bench --json` writes.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub adapter: String,
    pub scene: String,
    pub warmup: u32,
    pub frames: u32,
    pub rows: Vec<Row>,
}

/// Time every stage of `scene` scaled to each marker count on each backend:
/// `warmup` frames, then `frames` timed ones (every frame timed: GPU
/// timestamps, or the wall clock around a waited submit per stage on
/// software adapters; the CPU twin's wall clock). Rows come in stage order
/// per (markers, backend), each set closed by its `frame` row (the sum of
/// the stages that ran in the timed frames). `tick` is called after each run.
pub fn run(
    scene: &Scene,
    counts: &[u64],
    backends: &[Backend],
    ctx: Option<&GpuContext>,
    warmup: u32,
    frames: u32,
    mut tick: impl FnMut(u64, Backend),
) -> Result<Vec<Row>> {
    let order: Vec<&str> = crate::sim::schedule(scene).iter().map(|s| s.name).collect();
    let rank = |k: &str| order.iter().position(|o| *o == k).unwrap_or(usize::MAX);
    let mut rows = Vec::new();
    for &m in counts {
        let sc = scaled(scene, m);
        for &b in backends {
            let mut sim = match (b, ctx) {
                (Backend::Gpu, Some(c)) => Simulation::gpu(&sc, c)?,
                (Backend::Gpu, None) => {
                    return Err(crate::WispError::NoAdapter {
                        detail: "wisp bench --backend gpu needs a GPU context".into(),
                    })
                }
                (Backend::Cpu, _) => Simulation::cpu(&sc)?,
            };
            sim.set_timed(true);
            let mut warm: BTreeMap<String, Vec<f64>> = Default::default();
            let mut timed: BTreeMap<String, Vec<f64>> = Default::default();
            for f in 0..warmup + frames {
                sim.step()?;
                let s = sim.stats()?;
                let into = if f < warmup { &mut warm } else { &mut timed };
                for (k, v) in s.stage_ms.0 {
                    into.entry(k).or_default().push(v);
                }
            }
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let mut set: Vec<Row> = timed
                .iter()
                .map(|(k, v)| Row {
                    stage: k.clone(),
                    markers: m,
                    backend: b.name(),
                    ms: mean(v),
                    warmup_only: false,
                })
                .collect();
            for (k, v) in &warm {
                if !timed.contains_key(k) {
                    set.push(Row {
                        stage: k.clone(),
                        markers: m,
                        backend: b.name(),
                        ms: mean(v),
                        warmup_only: true,
                    });
                }
            }
            set.sort_by_key(|r| rank(&r.stage));
            let frame: f64 = set.iter().filter(|r| !r.warmup_only).map(|r| r.ms).sum();
            rows.extend(set);
            rows.push(Row {
                stage: "frame".into(),
                markers: m,
                backend: b.name(),
                ms: frame,
                warmup_only: false,
            });
            drop(sim);
            tick(m, b);
        }
    }
    Ok(rows)
}
