//! Vortex knobs (scenes with `[turbulence]`): `velocity_bits` (the splat's
//! fixed-point scale, `turbulence.velocity_bits`) and `vortex_radius` (σ in
//! cells, `turbulence.radius`), the fixed-point splat against a direct sum.
//!
//! After a short run, the live vortices are splatted afresh (the stage's own
//! splat) and compared with the direct f64 sum over every vortex of
//! (ω × r) ξ(|r|²/σ²): at the cell centres (`velocity_bits`: the fixed point's
//! own error) and, through the grid's trilinear interpolation, at marker
//! positions (`vortex_radius`: what the markers feel).

use super::reference::{d3, rel_rms, vortex_velocity, vortex_velocity_grid, Field};
use super::{cost_ms, mean_times, parse_int, parse_pos, spread, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::Scene;
use crate::sim::stages::vortices::safe_vel_bits;
use crate::sim::Stage;
use glam::DVec3;
use rayon::prelude::*;

const COST: Cost = Cost::Stages(&[Stage::Vortices]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Bits), Box::new(Radius)]
}

struct Bits;
struct Radius;

fn turbulent(scene: &Scene) -> std::result::Result<(), String> {
    match scene.turbulence {
        Some(_) => Ok(()),
        None => Err("the scene has no [turbulence]".into()),
    }
}

impl Knob for Bits {
    fn name(&self) -> &'static str {
        "velocity_bits"
    }
    fn key(&self) -> &'static str {
        "turbulence.velocity_bits"
    }
    fn metric(&self) -> &'static str {
        "rel. RMS error of u_v at cell centres"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        turbulent(scene)
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        let t = scene.turbulence.clone().unwrap_or_default();
        Value::Int(t.velocity_bits.unwrap_or_else(|| safe_vel_bits(&scene.grid(), &t)) as u64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let s = self.scene_value(scene).as_u64() as i64;
        let ds: &[i64] = if quick { &[8, 4, 0] } else { &[12, 8, 6, 4, 2, 0] };
        let mut v: Vec<Value> = ds.iter().map(|d| Value::Int((s - d).max(0) as u64)).collect();
        v.dedup();
        v
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_int(s).map(Value::Int)
    }
    fn values_doc(&self) -> &'static str {
        "fixed-point bits, 0 to the largest safe value"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        if let Some(t) = &mut scene.turbulence {
            t.velocity_bits = Some(v.as_u64() as u32);
        }
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        values.iter().map(|v| measure_one(self, cx, scene, v, true)).collect()
    }
}

impl Knob for Radius {
    fn name(&self) -> &'static str {
        "vortex_radius"
    }
    fn key(&self) -> &'static str {
        "turbulence.radius"
    }
    fn metric(&self) -> &'static str {
        "rel. RMS error of u_v at markers"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        turbulent(scene)
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Float(scene.turbulence.clone().unwrap_or_default().radius as f64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let r = self.scene_value(scene).as_f64();
        let fs: &[f64] = if quick {
            &[0.5, 1.0, 1.5]
        } else {
            &[0.5, 0.75, 1.0, 1.25, 1.5]
        };
        fs.iter().map(|f| Value::Float(r * f)).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_pos(s).map(Value::Float)
    }
    fn values_doc(&self) -> &'static str {
        "mean σ in domain units, half a cell to 8 cells / (1 + radius_spread)"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        if let Some(t) = &mut scene.turbulence {
            t.radius = v.as_f64() as f32;
        }
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        values.iter().map(|v| measure_one(self, cx, scene, v, false)).collect()
    }
}

fn measure_one(k: &dyn Knob, cx: &Cx, scene: &Scene, v: &Value, at_cells: bool) -> Result<Measured> {
    // Frames enough for vortices to spawn in the smoke.
    let warm = if cx.quick { 10 } else { 20 };
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    let mut p = cx.probe(&s)?;
    let times = p.steps(warm)?;
    let (pos, omega) = p.vortices()?;
    let vort: Vec<(DVec3, DVec3, f64)> = pos
        .iter()
        .zip(&omega)
        .filter(|(x, w)| x.is_finite() && w.is_finite())
        .map(|(x, w)| (d3(*x), d3(*w), w.w as f64))
        .collect();
    let (grid_u, splat_ms, overflows) = p.splat_vortices()?;
    let grid = s.grid();
    let want_cells = vortex_velocity_grid(&grid, &vort);
    let (gc, wc): (Vec<DVec3>, Vec<DVec3>) = grid_u
        .iter()
        .zip(&want_cells)
        .filter(|(a, b)| a.length_squared() > 0.0 || b.length_squared() > 0.0)
        .map(|(a, b)| (*a, *b))
        .unzip();
    let field = Field { grid, values: &grid_u };
    let pts: Vec<DVec3> = p
        .markers(p.live_markers(warm - 1))?
        .into_iter()
        .map(d3)
        .filter(|x| x.is_finite())
        .collect();
    let samples: Vec<DVec3> = spread(pts.len(), if cx.quick { 1000 } else { 4000 })
        .into_iter()
        .map(|i| pts[i])
        .collect();
    let gm: Vec<DVec3> = samples.iter().map(|x| field.sample(*x)).collect();
    let wm: Vec<DVec3> = samples.par_iter().map(|x| vortex_velocity(&vort, *x)).collect();
    let (cell_err, marker_err) = (rel_rms(&gc, &wc), rel_rms(&gm, &wm));
    let (means, frame_ms) = mean_times(&times);
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error: if at_cells { cell_err } else { marker_err },
        extra: vec![
            ("cell_error".into(), cell_err),
            ("marker_error".into(), marker_err),
            ("splat_ms".into(), splat_ms),
            ("vortices".into(), vort.len() as f64),
            ("overflows".into(), overflows as f64),
        ],
        stage_ms: cost_ms(COST, &means, frame_ms),
        frame_ms,
        frames: warm,
        note: format!("{} vortices after {warm} frames", vort.len()),
    })
}
