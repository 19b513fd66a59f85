//! Control velocity knobs: `velocity_radius` (r_v) and `velocity_cells` (the
//! grid), the velocity markers feel against the Shepard field itself.
//!
//! What markers feel is the trilinear interpolation of the binned Shepard
//! grid at their positions; the reference is the unbinned f64 Shepard sum
//! over every control particle at those same points. (The binned gather at
//! the cell centres alone is exact up to f32 rounding — `centre_error` shows
//! it — so the error is the grid's interpolation.)

use super::density::cells_ladder;
use super::reference::{d3, rel_rms, shepard, Field};
use super::{cost_ms, mean_times, parse_pos, spread, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::Scene;
use crate::sim::Stage;
use glam::DVec3;
use rayon::prelude::*;

const COST: Cost = Cost::Stages(&[Stage::ControlVelocity]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Radius), Box::new(Cells)]
}

struct Radius;
struct Cells;

const METRIC: &str = "rel. RMS error of the velocity at markers";

impl Knob for Radius {
    fn name(&self) -> &'static str {
        "velocity_radius"
    }
    fn key(&self) -> &'static str {
        "control.velocity_radius"
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Float(scene.control.velocity_radius as f64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let r = scene.control.velocity_radius as f64;
        let fs: &[f64] = if quick {
            &[0.5, 1.0, 1.5]
        } else {
            &[0.5, 0.75, 1.0, 1.5, 2.0]
        };
        fs.iter().map(|f| Value::Float(r * f)).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_pos(s).map(Value::Float)
    }
    fn values_doc(&self) -> &'static str {
        "r_v in domain units, half a cell to half the longest extent"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        scene.control.velocity_radius = v.as_f64() as f32;
    }
    measure_each!();
}

impl Knob for Cells {
    fn name(&self) -> &'static str {
        "velocity_cells"
    }
    domain_cells_methods!();
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        cells_ladder(scene.domain.cells, quick)
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }
    measure_each!();
}

fn measure_one(k: &dyn Knob, cx: &Cx, scene: &Scene, v: &Value) -> Result<Measured> {
    // Frames enough for the control particles to be on their way.
    let warm = if cx.quick { 5 } else { 8 };
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    let mut p = cx.probe(&s)?;
    let times = p.steps(warm)?;
    p.run_through(Stage::ControlVelocity)?;
    let c = p.controls()?;
    let ctrl: Vec<(DVec3, DVec3)> = c.pos.iter().zip(&c.vel).map(|(x, v)| (d3(*x), d3(*v))).collect();
    let grid = s.grid();
    let uc: Vec<DVec3> = p.control_velocity()?.into_iter().map(d3).collect();
    let field = Field { grid, values: &uc };
    let pts: Vec<DVec3> = p
        .markers(p.live_markers(warm))?
        .into_iter()
        .map(d3)
        .filter(|x| x.is_finite())
        .collect();
    let samples: Vec<DVec3> = spread(pts.len(), if cx.quick { 1000 } else { 4000 })
        .into_iter()
        .map(|i| pts[i])
        .collect();
    let r = s.control.velocity_radius as f64;
    let got: Vec<DVec3> = samples.iter().map(|x| field.sample(*x)).collect();
    let want: Vec<DVec3> = samples.par_iter().map(|x| shepard(&ctrl, *x, r)).collect();
    // The gather alone: the grid at its cell centres.
    let cells: Vec<usize> = samples
        .iter()
        .map(|x| grid.cell_of(x.as_vec3()) as usize)
        .filter(|&c| c < uc.len())
        .collect();
    let cg: Vec<DVec3> = cells.iter().map(|&c| uc[c]).collect();
    let cw: Vec<DVec3> = cells
        .par_iter()
        .map(|&c| shepard(&ctrl, grid.cell_centre(grid.coord(c)).as_dvec3(), r))
        .collect();
    let (means, frame_ms) = mean_times(&times);
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error: rel_rms(&got, &want),
        extra: vec![("centre_error".into(), rel_rms(&cg, &cw))],
        stage_ms: cost_ms(COST, &means, frame_ms),
        frame_ms,
        frames: warm + 1,
        note: format!("{} control particles, frame {warm}", ctrl.len()),
    })
}
