//! Correspondence knobs: `swaps` (the paper's uniform pairs) and `swaps_near`
//! (`control.swap_pairs = "near"`), each against the exact optimal assignment
//! of the same control and target positions, frame by frame.
//!
//! The optimum is an N × N assignment problem solved exactly (O(N³)), so the
//! knobs run with at most 2 000 control particles (1 000 in `--quick`) and the
//! swaps scaled by the same factor, the same proposals per particle as the
//! scene's. The error is the mean over the measured frames (every other
//! frame from 0) of energy ÷ optimum − 1; the ratios at frames 0, 10, 20 and
//! 30 are kept too.

use super::reference::{assignment_energy, d3, optimal_assignment};
use super::{cost_ms, mean_times, parse_int, scale_controls, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::{Scene, SwapPairs};
use crate::sim::Stage;

const COST: Cost = Cost::Stages(&[Stage::Correspondence]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Swaps(SwapPairs::Uniform)), Box::new(Swaps(SwapPairs::Near))]
}

struct Swaps(SwapPairs);

/// Control particles the exact solver takes in seconds.
fn solver_count(quick: bool) -> u32 {
    if quick {
        1000
    } else {
        2000
    }
}

/// The scene at the solver's size, with these pairs.
fn sized(scene: &Scene, quick: bool, pairs: SwapPairs) -> Scene {
    let mut s = super::no_render(scene);
    let n = s.control.count.min(solver_count(quick));
    scale_controls(&mut s, n);
    s.control.swap_pairs = pairs;
    s
}

impl Knob for Swaps {
    fn name(&self) -> &'static str {
        match self.0 {
            SwapPairs::Uniform => "swaps",
            SwapPairs::Near => "swaps_near",
        }
    }
    fn key(&self) -> &'static str {
        "control.swaps"
    }
    fn metric(&self) -> &'static str {
        "energy / optimum − 1"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        // At the solver's size (what the rows show).
        Value::Int(sized(scene, false, self.0).control.swaps as u64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let s = self.scene_value(scene).as_f64();
        let fs: &[f64] = if quick {
            &[0.25, 1.0, 4.0]
        } else {
            &[0.125, 0.25, 0.5, 1.0, 2.0, 4.0]
        };
        fs.iter().map(|f| Value::Int((s * f).round().max(1.0) as u64)).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        let v = parse_int(s)?;
        if v == 0 {
            return Err("at least 1 swap a frame".into());
        }
        Ok(Value::Int(v))
    }
    fn values_doc(&self) -> &'static str {
        "swaps per frame at the solver's control count (2000; 1000 with --quick)"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        scene.control.swap_pairs = self.0;
        scene.control.swaps = v.as_u64() as u32;
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }

    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        let frames = if cx.quick { 17 } else { 31 };
        let base = sized(scene, cx.quick, self.0);
        let mut out = Vec::new();
        for v in values {
            let mut s = base.clone();
            self.apply(&mut s, v);
            let mut p = cx.probe(&s)?;
            let mut times = Vec::new();
            let mut ratios = Vec::new();
            for f in 0..frames {
                times.push(p.step()?);
                if f % 2 == 1 {
                    continue;
                }
                let c = p.controls()?;
                if c.pos.is_empty() {
                    continue;
                }
                let cp: Vec<_> = c.pos.iter().map(|x| d3(*x)).collect();
                let tp: Vec<_> = c.targets.iter().map(|x| d3(*x)).collect();
                let e = assignment_energy(&cp, &tp, &c.assign);
                let (opt, _) = optimal_assignment(&cp, &tp);
                ratios.push((f, if opt > 0.0 { e / opt } else { 1.0 }));
            }
            let (means, frame_ms) = mean_times(&times);
            let error = ratios.iter().map(|r| r.1 - 1.0).sum::<f64>() / ratios.len().max(1) as f64;
            let extra = ratios
                .iter()
                .filter(|r| r.0 % 10 == 0)
                .map(|r| (format!("ratio_frame_{}", r.0), r.1))
                .collect();
            out.push(Measured {
                value: v.clone(),
                error,
                extra,
                stage_ms: cost_ms(COST, &means, frame_ms),
                frame_ms,
                frames,
                note: format!(
                    "{} control particles, {} frames, optimum every other frame",
                    s.control.count, frames
                ),
            });
            cx.tick(&format!("{}={v}", self.name()));
        }
        Ok(out)
    }
}
