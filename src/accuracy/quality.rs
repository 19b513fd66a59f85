//! Whole-scene quality knobs: `cells` (the grid) and `markers` (the marker
//! count), the scene run with each value (without rendering), its shape at
//! the end against the frame time.
//!
//! The error is the fraction of markers outside the target at the end: for
//! an analytic target, farther outside its surface than one cell of the
//! scene's own grid (a fixed distance, whatever the value's grid); for a mesh
//! target, `1 − inside_fraction` from the run's statistics (within one cell
//! of the value's grid). `mean_abs_sdf` and `inside_fraction` are kept too.

use super::density::cells_ladder;
use super::{mean_times, parse_int, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::Scene;
use crate::sim::params::{TargetFrame, TARGET_MESH};

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Cells), Box::new(Markers)]
}

struct Cells;
struct Markers;

const METRIC: &str = "fraction of markers outside the target at the end";

impl Knob for Cells {
    fn name(&self) -> &'static str {
        "cells"
    }
    domain_cells_methods!();
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        Cost::Frame
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let c = scene.domain.cells as f64;
        match quick {
            true => cells_ladder(scene.domain.cells, true),
            false => [0.5, 0.75, 1.0, 1.5]
                .iter()
                .map(|f| Value::Int(((c * f).round() as u64).clamp(8, 512)))
                .collect(),
        }
    }
    measure_each!();
}

impl Knob for Markers {
    fn name(&self) -> &'static str {
        "markers"
    }
    fn key(&self) -> &'static str {
        "emitter[].markers"
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        Cost::Frame
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Int(scene.total_markers())
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let m = scene.total_markers();
        let fs: &[f64] = if quick {
            &[0.5, 1.0, 2.0]
        } else {
            &[0.25, 0.5, 1.0, 2.0]
        };
        fs.iter()
            .map(|f| Value::Int((m as f64 * f).round().max(1.0) as u64))
            .collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        let v = parse_int(s)?;
        if v == 0 {
            return Err("at least 1 marker".into());
        }
        Ok(Value::Int(v))
    }
    fn values_doc(&self) -> &'static str {
        "total markers (the emitters scaled to it, all emitted on frame 0)"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        let m = v.as_u64();
        if m != scene.total_markers() {
            *scene = crate::bench::scaled(scene, m);
        }
    }
    measure_each!();
}

fn measure_one(k: &dyn Knob, cx: &Cx, scene: &Scene, v: &Value) -> Result<Measured> {
    let frames = if cx.quick { 16 } else { scene.frames.min(40) };
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    let mut p = cx.probe(&s)?;
    let times = p.steps(frames)?;
    let st = p.stats()?;
    let (_, frame_ms) = mean_times(&times);
    // Outside by more than one of the scene's own cells.
    let tf = TargetFrame::from_scene(&s, frames - 1);
    let error = if tf.kind == TARGET_MESH {
        1.0 - st.inside_fraction
    } else {
        let tol = scene.grid().cell;
        let pos = p.markers(p.live_markers(frames - 1))?;
        let live: Vec<_> = pos.iter().filter(|x| x.is_finite()).collect();
        live.iter().filter(|x| tf.sdf(x.truncate()) >= tol).count() as f64 / live.len().max(1) as f64
    };
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error,
        extra: vec![
            ("inside_fraction".into(), st.inside_fraction),
            ("mean_abs_sdf".into(), st.mean_abs_sdf),
        ],
        stage_ms: frame_ms,
        frame_ms,
        frames,
        note: format!(
            "frame {} of {} ({} markers), no rendering",
            frames - 1,
            scene.frames,
            s.total_markers()
        ),
    })
}
