//! Advection knobs: `dt` and `integrator`, marker trajectories in a frozen
//! velocity field against a small-step RK4 reference.
//!
//! The scene runs a few frames with its own values; its advection grid and
//! marker positions are then frozen and written into a simulation with the
//! knob's value, whose advect stage alone moves every marker (each starting
//! afresh, so AB2 takes its Euler first step) for the same span of time T
//! (8 of the scene's frames; 4 in `--quick`): T / dt steps. The reference
//! moves a sample of the markers by classical RK4 in f64, T / 2000 a step, on
//! the same trilinear field. The error is their RMS distance, in cells.
//!
//! Times are per scene frame of simulated time: the advect stage's time per
//! step × (scene dt / dt), and the frame's likewise, since a smaller dt needs
//! that many more frames for the same motion.

use super::reference::{d3, Field};
use super::{mean_times, parse_pos, spread, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::{Integrator, Scene};
use crate::sim::Stage;
use glam::{DVec3, Vec4};
use rayon::prelude::*;

const COST: Cost = Cost::Stages(&[Stage::Advect]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Dt), Box::new(Integ)]
}

struct Dt;
struct Integ;

const METRIC: &str = "RMS trajectory error (cells)";

impl Knob for Dt {
    fn name(&self) -> &'static str {
        "dt"
    }
    fn key(&self) -> &'static str {
        "dt"
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Float(scene.dt as f64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let d = scene.dt as f64;
        let fs: &[f64] = if quick {
            &[2.0, 1.0, 0.5]
        } else {
            &[4.0, 2.0, 1.0, 0.5, 0.25]
        };
        fs.iter().map(|f| Value::Float(d * f)).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_pos(s).map(Value::Float)
    }
    fn values_doc(&self) -> &'static str {
        "seconds per frame, at most 1"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        scene.dt = v.as_f64() as f32;
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(false)
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        measure(self, cx, scene, values)
    }
}

impl Knob for Integ {
    fn name(&self) -> &'static str {
        "integrator"
    }
    fn key(&self) -> &'static str {
        "integrator"
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Word(scene.integrator.name())
    }
    fn ladder(&self, _scene: &Scene, _quick: bool) -> Vec<Value> {
        Integrator::ALL.iter().map(|i| Value::Word(i.name())).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        Integrator::ALL
            .iter()
            .find(|i| i.name() == s)
            .map(|i| Value::Word(i.name()))
            .ok_or_else(|| "one of euler, ab2, rk2".to_string())
    }
    fn values_doc(&self) -> &'static str {
        "euler, ab2 or rk2"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        if let Some(i) = Integrator::ALL.iter().find(|i| Value::Word(i.name()) == *v) {
            scene.integrator = *i;
        }
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        measure(self, cx, scene, values)
    }
}

/// The frozen state every value starts from.
struct Frozen {
    field: Vec<Vec4>,
    markers: Vec<Vec4>,
    /// The sampled markers and where RK4 takes them.
    samples: Vec<usize>,
    reference: Vec<DVec3>,
    frame: u32,
    /// The scene's own frame and advect times (ms).
    frame_ms: f64,
    advect_ms: f64,
    span: f64,
}

fn frozen(cx: &Cx, scene: &Scene) -> Result<Frozen> {
    let warm = if cx.quick { 5 } else { 10 };
    let base = super::no_render(scene);
    let mut p = cx.probe(&base)?;
    let times = p.steps(warm)?;
    let (means, frame_ms) = mean_times(&times);
    let field = p.advect_field()?;
    let n = p.live_markers(warm - 1);
    let markers: Vec<Vec4> = p.markers(n)?.into_iter().map(|m| m.truncate().extend(0.0)).collect();
    let live: Vec<usize> = (0..n).filter(|&i| markers[i].is_finite()).collect();
    let samples: Vec<usize> = spread(live.len(), if cx.quick { 1000 } else { 4000 })
        .into_iter()
        .map(|i| live[i])
        .collect();
    let span = scene.dt as f64 * if cx.quick { 4.0 } else { 8.0 };
    let f64s: Vec<DVec3> = field.iter().map(|v| d3(*v)).collect();
    let f = Field {
        grid: scene.grid(),
        values: &f64s,
    };
    let reference = samples.par_iter().map(|&i| f.rk4(d3(markers[i]), span, 2000)).collect();
    Ok(Frozen {
        field,
        markers,
        samples,
        reference,
        frame: warm,
        frame_ms,
        advect_ms: means.get(Stage::Advect.name()).copied().unwrap_or(0.0),
        span,
    })
}

fn measure(k: &dyn Knob, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
    let fz = cx.shared("advect.frozen", || frozen(cx, scene))?;
    let cell = scene.grid().cell as f64;
    let mut out = Vec::new();
    for v in values {
        let mut s = super::no_render(scene);
        k.apply(&mut s, v);
        let mut p = cx.probe(&s)?;
        p.set_advect_field(&fz.field);
        let fp = p.params(fz.frame);
        // One step untimed first (a driver may finish building a pipeline on
        // its first dispatch), then the markers set again.
        p.set_markers(&fz.markers);
        p.run(&fp, &[Stage::Advect], false)?;
        p.set_markers(&fz.markers);
        let steps = (fz.span / s.dt as f64).round().max(1.0) as u32;
        let mut ms = 0.0;
        for _ in 0..steps {
            ms += p.run(&fp, &[Stage::Advect], false)?.iter().map(|t| t.1).sum::<f64>();
        }
        let now = p.markers(fz.markers.len())?;
        let e2: f64 = fz
            .samples
            .iter()
            .zip(&fz.reference)
            .map(|(&i, r)| d3(now[i]).distance_squared(*r))
            .sum();
        let rms = (e2 / fz.samples.len().max(1) as f64).sqrt() / cell;
        let per_step = ms / steps as f64;
        let scale = scene.dt as f64 / s.dt as f64;
        cx.tick(&format!("{}={v}", k.name()));
        out.push(Measured {
            value: v.clone(),
            error: rms,
            extra: vec![("steps".into(), steps as f64), ("advect_ms_per_step".into(), per_step)],
            stage_ms: per_step * scale,
            frame_ms: (fz.frame_ms - fz.advect_ms + per_step) * scale,
            frames: steps,
            note: format!(
                "{} markers over {:.3} s ({steps} steps) in the field of frame {}",
                fz.samples.len(),
                fz.span,
                fz.frame
            ),
        });
    }
    Ok(out)
}
