//! Density knobs: `density_cells` (the grid) and `marker_radius` (r_m), the
//! marker density grid against the continuous density it stands for.
//!
//! The reference is the direct f64 sum over every marker of the separable
//! tent of half-width r_m (unit integral; see [`super::reference::tent_density`]
//! for why that is the kernel the splat and the tent blur converge to). It is
//! compared, at a sample of marker positions, with what the stages read
//! there: the value of the cell holding the point (dart throwing,
//! redistribution and vortex spawning read whole cells), per unit volume. The
//! grid itself is exactly the tent of half-width (k + 1) cells, k = round(r_m /
//! cell), at the cell centres (`centre_error` shows it); the error is that
//! rounding of the width plus the cell lookup.

use super::reference::{d3, rel_rms_1, tent_density};
use super::{cost_ms, mean_times, parse_int, parse_pos, spread, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::Scene;
use crate::sim::Stage;
use glam::DVec3;
use rayon::prelude::*;

const COST: Cost = Cost::Stages(&[Stage::MarkerDensity]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Cells), Box::new(Radius)]
}

struct Cells;
struct Radius;

/// A grid resolution ladder around `c` cells.
pub fn cells_ladder(c: u32, quick: bool) -> Vec<Value> {
    // Quick: no finer grid than the scene's (the cost grows with its cube).
    let fs: &[f64] = if quick {
        &[0.5, 0.75, 1.0]
    } else {
        &[0.5, 0.75, 1.0, 1.5, 2.0]
    };
    let mut v: Vec<Value> = fs
        .iter()
        .map(|f| Value::Int(((c as f64 * f).round() as u64).clamp(8, 512)))
        .collect();
    v.dedup();
    v
}

pub fn parse_cells(s: &str) -> std::result::Result<Value, String> {
    let v = parse_int(s)?;
    if !(8..=512).contains(&v) {
        return Err("8 to 512 cells".into());
    }
    Ok(Value::Int(v))
}

fn radius_ladder(r: f64, quick: bool) -> Vec<Value> {
    let fs: &[f64] = if quick {
        &[0.5, 1.0, 2.0]
    } else {
        &[0.5, 0.75, 1.0, 1.5, 2.0]
    };
    fs.iter().map(|f| Value::Float(r * f)).collect()
}

impl Knob for Cells {
    fn name(&self) -> &'static str {
        "density_cells"
    }
    domain_cells_methods!();
    fn metric(&self) -> &'static str {
        "rel. RMS error of the density read at markers"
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

impl Knob for Radius {
    fn name(&self) -> &'static str {
        "marker_radius"
    }
    fn key(&self) -> &'static str {
        "control.marker_radius"
    }
    fn metric(&self) -> &'static str {
        "rel. RMS error of the density read at markers"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Float(scene.control.marker_radius as f64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        radius_ladder(scene.control.marker_radius as f64, quick)
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_pos(s).map(Value::Float)
    }
    fn values_doc(&self) -> &'static str {
        "r_m in domain units, up to 16 cells"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        scene.control.marker_radius = v.as_f64() as f32;
    }
    measure_each!();
}

fn measure_one(k: &dyn Knob, cx: &Cx, scene: &Scene, v: &Value) -> Result<Measured> {
    let warm = if cx.quick { 2 } else { 3 };
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    let mut p = cx.probe(&s)?;
    let times = p.steps(warm)?;
    p.run_through(Stage::MarkerDensity)?;
    let n = p.live_markers(warm);
    let pts: Vec<DVec3> = p.markers(n)?.into_iter().map(d3).filter(|x| x.is_finite()).collect();
    let dens = p.marker_density()?;
    let g = s.grid();
    let h = g.cell as f64;
    let r = s.control.marker_radius as f64;
    let kc = s.radius_cells(s.control.marker_radius);
    let samples: Vec<DVec3> = spread(pts.len(), if cx.quick { 500 } else { 2000 })
        .into_iter()
        .map(|i| pts[i])
        .collect();
    let cells: Vec<usize> = samples.iter().map(|x| g.cell_of(x.as_vec3()) as usize).collect();
    let got: Vec<f64> = cells
        .iter()
        .map(|&c| dens.get(c).map_or(0.0, |d| *d as f64 / (h * h * h)))
        .collect();
    let want: Vec<f64> = samples.par_iter().map(|x| tent_density(&pts, *x, r)).collect();
    // The grid at those cells' centres against the tent it is exactly.
    let rk = (kc + 1) as f64 * h;
    let centre_want: Vec<f64> = cells
        .par_iter()
        .map(|&c| tent_density(&pts, g.cell_centre(g.coord(c)).as_dvec3(), rk))
        .collect();
    let (means, frame_ms) = mean_times(&times);
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error: rel_rms_1(&got, &want),
        extra: vec![
            ("centre_error".into(), rel_rms_1(&got, &centre_want)),
            ("half_width_over_radius".into(), rk / r),
        ],
        stage_ms: cost_ms(COST, &means, frame_ms),
        frame_ms,
        frames: warm + 1,
        note: format!(
            "{} markers; blur {kc} cells: a tent of half-width {} cells ({rk:.4})",
            pts.len(),
            kc + 1
        ),
    })
}
