//! Helpers for benchmarks, the CLI's `bench` and tests that run a shipped
//! scene at another size; the per-stage timing loop `wisp bench` prints.

use crate::scene::Scene;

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

/// One figure of a benchmark: a stage's mean milliseconds at a marker count
/// on a backend (`stage` = "frame": the sum of the stages every frame runs).
#[derive(Clone, Debug, serde::Serialize, PartialEq)]
pub struct Row {
    pub stage: String,
    pub markers: u64,
    pub backend: String,
    pub ms: f64,
    /// The stage ran only in the warm-up frames (emission, placement, target
    /// sampling on frame 0): its figure is that frame's, left out of "frame".
    /// In the JSON as `"warmup_only": true`, only where it is.
    #[serde(rename = "warmup_only", skip_serializing_if = "std::ops::Not::not")]
    pub warm_only: bool,
}

/// A whole `wisp bench` run: the adapter timed (if any), the clock each
/// backend used, and every figure.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// The GPU adapter timed, or "none" when only CPU paths ran.
    pub adapter: String,
    #[serde(skip)]
    pub clocks: Vec<(String, String)>,
    /// The scene's name, warm-up and timed frames: what the figures are of.
    pub scene: String,
    pub warmup: u32,
    pub frames: u32,
    pub rows: Vec<Row>,
}

/// Time `scene` scaled to each marker count on each backend: `warmup`
/// frames, then `frames` timed frames; a stage's figure is its mean over the
/// timed frames (or, for a stage that ran only in warm-up, over those).
pub fn run(
    scene: &Scene,
    counts: &[u64],
    backends: &[crate::sim::BackendKind],
    ctx: Option<&crate::GpuContext>,
    warmup: u32,
    frames: u32,
    mut progress: impl FnMut(),
) -> crate::Result<Report> {
    use crate::sim::{BackendKind, Simulation};
    use std::collections::BTreeMap;
    let mut rows = Vec::new();
    for &m in counts {
        let sc = scaled(scene, m);
        for &b in backends {
            let mut sim = match (b, ctx) {
                (BackendKind::Gpu, Some(c)) => Simulation::gpu(&sc, c)?,
                (BackendKind::Gpu, None) => {
                    return Err(crate::WispError::invalid(
                        "backend",
                        "gpu",
                        "a GPU context to time it on",
                    ))
                }
                (BackendKind::Cpu, _) => Simulation::cpu(&sc)?,
                (BackendKind::Twin, _) => Simulation::twin(&sc)?,
            };
            sim.set_timed(true);
            // Stage order as the plan runs them; times per stage.
            let mut order: Vec<String> = Vec::new();
            let mut warm: BTreeMap<String, Vec<f64>> = BTreeMap::new();
            let mut timed: BTreeMap<String, Vec<f64>> = BTreeMap::new();
            for f in 0..warmup + frames {
                sim.step()?;
                let s = sim.stats()?;
                let into = if f < warmup { &mut warm } else { &mut timed };
                for (k, v) in s.stage_ms.0 {
                    if !order.contains(&k) {
                        order.push(k.clone());
                    }
                    into.entry(k).or_default().push(v);
                }
            }
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
            let mut frame = 0.0;
            for k in crate::sim::Stage::ALL.iter().map(|s| s.name()) {
                if !order.iter().any(|o| o == k) {
                    continue;
                }
                let (ms, warm_only) = match (timed.get(k), warm.get(k)) {
                    (Some(v), _) => (mean(v), false),
                    (None, Some(v)) => (mean(v), true),
                    (None, None) => continue,
                };
                if !warm_only {
                    frame += ms;
                }
                rows.push(Row {
                    stage: k.to_string(),
                    markers: m,
                    backend: b.name().to_string(),
                    ms,
                    warm_only,
                });
            }
            rows.push(Row {
                stage: "frame".into(),
                markers: m,
                backend: b.name().to_string(),
                ms: frame,
                warm_only: false,
            });
            progress();
        }
    }
    let mut clocks = Vec::new();
    for &b in backends {
        let clock = match (b, ctx) {
            (BackendKind::Gpu, Some(c)) if crate::backend::is_software(&c.info) || !c.has_timestamps() => {
                "wall clock around a waited submit per stage (software adapter or no timestamps)".to_string()
            }
            (BackendKind::Gpu, _) => "timestamp queries".to_string(),
            (BackendKind::Cpu, _) => format!("wall clock, {} threads", rayon::current_num_threads()),
            (BackendKind::Twin, _) => "wall clock, one thread".to_string(),
        };
        clocks.push((b.name().to_string(), clock));
    }
    Ok(Report {
        adapter: ctx.map_or_else(|| "none".to_string(), |c| crate::backend::describe(&c.info)),
        clocks,
        scene: scene.name.clone(),
        warmup,
        frames,
        rows,
    })
}
