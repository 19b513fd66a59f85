//! What accuracy costs in time (`wisp accuracy`): for each knob a scene
//! exposes, a ladder of values around the scene's own, the error each gives
//! against an independent f64 reference ([`mod@reference`]) and the time it
//! costs, as rows for `accuracy.json`, tables for `accuracy.md` and one
//! error-against-time panel per knob for `accuracy.png`.
//!
//! A knob ([`Knob`]) knows its ladder, how to set a value in a scene, which
//! stages' time it costs and how to measure its error from a short run. The
//! knobs come in families, one file each: `correspondence` (swaps against
//! the exact optimal assignment), `density` (the density grid against the
//! continuous kernel), `velocity` (the Shepard grid against an unbinned sum),
//! `vortex` (the fixed-point splat against a direct sum), `advect`
//! (trajectories against RK4), `noise` (the curl-noise grid against the
//! analytic curl), `render` (images against a finer render), `quality`
//! (the scene's own statistics at the end) and `collider` (a mesh
//! collider's lattice against its exact mesh).

/// The methods every knob that varies `domain.cells` shares (the density,
/// velocity and quality families each measure the grid against their own
/// reference, so only `name`, `metric`, `cost` and `ladder` differ).
macro_rules! domain_cells_methods {
    () => {
        fn key(&self) -> &'static str {
            "domain.cells"
        }
        fn scene_value(&self, scene: &Scene) -> Value {
            Value::Int(scene.domain.cells as u64)
        }
        fn parse(&self, s: &str) -> std::result::Result<Value, String> {
            super::density::parse_cells(s)
        }
        fn values_doc(&self) -> &'static str {
            "cells along the longest axis, 8 to 512"
        }
        fn apply(&self, scene: &mut Scene, v: &Value) {
            scene.domain.cells = v.as_u64() as u32;
        }
    };
}

/// `Knob::measure` for a family that measures each value on its own with
/// its module's `measure_one`.
macro_rules! measure_each {
    () => {
        fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
            values.iter().map(|v| measure_one(self, cx, scene, v)).collect()
        }
    };
}

mod advect;
mod collider;
mod correspondence;
mod density;
mod noise;
pub mod plot;
pub mod probe;
mod quality;
pub mod reference;
mod render;
pub mod report;
mod velocity;
mod vortex;

use crate::error::{Result, WispError};
use crate::scene::Scene;
use crate::sim::{Stage, StageTimes};
pub use probe::{Backend, Probe};
pub use report::{Report, Row};
use std::collections::BTreeMap;

/// A knob's value.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Int(u64),
    Float(f64),
    Word(&'static str),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Int(v) => write!(f, "{v}"),
            Value::Float(v) => write!(f, "{}", fmt_float(*v)),
            Value::Word(w) => f.write_str(w),
        }
    }
}

/// Short, exact enough for labels: 0.1, 0.0333, 2.5e-5.
fn fmt_float(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

impl Value {
    pub fn as_f64(&self) -> f64 {
        match self {
            Value::Int(v) => *v as f64,
            Value::Float(v) => *v,
            Value::Word(_) => f64::NAN,
        }
    }
    /// The value as `--knobs name=v` takes it, exactly (Display rounds
    /// floats for labels; this is the shortest text that parses back to it).
    pub fn exact(&self) -> String {
        match self {
            Value::Int(v) => v.to_string(),
            Value::Float(v) => format!("{v:?}"),
            Value::Word(w) => w.to_string(),
        }
    }
    pub fn as_u64(&self) -> u64 {
        match self {
            Value::Int(v) => *v,
            Value::Float(v) => v.round() as u64,
            Value::Word(_) => 0,
        }
    }
}

/// What a knob's time axis is: some stages, or the whole frame.
#[derive(Clone, Copy, Debug)]
pub enum Cost {
    Stages(&'static [Stage]),
    Frame,
}

/// One measured value of a knob.
#[derive(Clone, Debug)]
pub struct Measured {
    pub value: Value,
    pub error: f64,
    /// Further metrics by name (PSNR, ratios at chosen frames, ...).
    pub extra: Vec<(String, f64)>,
    /// Milliseconds per frame of the knob's stages, and of the whole frame.
    pub stage_ms: f64,
    pub frame_ms: f64,
    /// Frames the measurement ran.
    pub frames: u32,
    pub note: String,
}

/// What a knob's measurement needs: where to run, how thoroughly.
pub struct Cx<'a> {
    pub backend: &'a Backend,
    pub quick: bool,
    pub bar: &'a indicatif::ProgressBar,
    /// Runs several knobs share (the render knobs' recorded frames), by name.
    shared: std::cell::RefCell<BTreeMap<&'static str, std::rc::Rc<dyn std::any::Any>>>,
}

impl Cx<'_> {
    /// The run named `key`, made once by `make` for every knob that asks.
    pub fn shared<T: 'static>(&self, key: &'static str, make: impl FnOnce() -> Result<T>) -> Result<std::rc::Rc<T>> {
        if let Some(v) = self.shared.borrow().get(key) {
            if let Ok(t) = v.clone().downcast::<T>() {
                return Ok(t);
            }
        }
        let t = std::rc::Rc::new(make()?);
        self.shared.borrow_mut().insert(key, t.clone());
        Ok(t)
    }

    pub fn probe(&self, scene: &Scene) -> Result<Probe> {
        Probe::new(scene, self.backend)
    }
    pub fn tick(&self, what: &str) {
        self.bar.set_message(what.to_string());
        self.bar.inc(1);
    }
}

/// A knob of a scene and how to measure it.
pub trait Knob: Sync {
    /// The name `--knobs` takes.
    fn name(&self) -> &'static str;
    /// The scene key it sets.
    fn key(&self) -> &'static str;
    /// What the error is.
    fn metric(&self) -> &'static str;
    fn cost(&self) -> Cost;
    /// Whether the knob means anything in this scene (Err: why not).
    fn applies(&self, _scene: &Scene) -> std::result::Result<(), String> {
        Ok(())
    }
    fn scene_value(&self, scene: &Scene) -> Value;
    /// Values around the scene's own (which is among them).
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value>;
    /// A value as `--knobs name=v1:v2` writes it.
    fn parse(&self, s: &str) -> std::result::Result<Value, String>;
    /// What values look like, for messages.
    fn values_doc(&self) -> &'static str;
    fn apply(&self, scene: &mut Scene, v: &Value);
    /// Which end of the ladder theory says is the more accurate: the larger
    /// value (`Some(true)`), the smaller (`Some(false)`), or no claim.
    fn finer_is_larger(&self) -> Option<bool> {
        None
    }
    /// Measure every value (a family shares its reference runs between them).
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>>;
    /// Measurements (progress-bar steps) `measure` makes for `n` values.
    fn steps(&self, n: usize) -> usize {
        n
    }
}

/// Every knob, in report order.
pub fn knobs() -> Vec<Box<dyn Knob>> {
    let mut v: Vec<Box<dyn Knob>> = Vec::new();
    v.extend(correspondence::knobs());
    v.extend(density::knobs());
    v.extend(velocity::knobs());
    v.extend(vortex::knobs());
    v.extend(advect::knobs());
    v.extend(noise::knobs());
    v.extend(render::knobs());
    v.extend(quality::knobs());
    v.extend(collider::knobs());
    v
}

/// The knobs and what values each takes, one a line (for messages).
pub fn knob_list() -> String {
    knobs()
        .iter()
        .map(|k| format!("  {:<18} {} ({}): {}", k.name(), k.key(), k.metric(), k.values_doc()))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A knob asked for, with its own ladder or the default one.
#[derive(Clone, Debug)]
pub struct Request {
    pub name: String,
    pub values: Option<Vec<String>>,
}

impl Request {
    /// `name` or `name=v1:v2:...`.
    pub fn parse(s: &str) -> Request {
        match s.split_once('=') {
            Some((n, v)) => Request {
                name: n.trim().to_string(),
                values: Some(v.split(':').map(|x| x.trim().to_string()).collect()),
            },
            None => Request {
                name: s.trim().to_string(),
                values: None,
            },
        }
    }
}

pub struct Options {
    /// Empty: every knob that applies to the scene.
    pub knobs: Vec<Request>,
    pub quick: bool,
}

fn bad(what: &str, msg: String) -> WispError {
    WispError::invalid(what, msg, &format!("a knob of:\n{}", knob_list()))
}

/// The scene measured: in `--quick`, the scene at a small size (20 000
/// markers, at most 1 000 control particles with the swaps scaled alike, the
/// redistribution count and vortex density thresholds scaled with the
/// markers, a 320-pixel-wide image), so the whole report runs in a minute or two.
pub fn prepare(scene: &Scene, quick: bool) -> Result<Scene> {
    if !quick {
        return Ok(scene.clone());
    }
    let mut s = crate::bench::scaled(scene, 20_000.min(scene.total_markers()));
    let n = s.control.count.min(1000);
    scale_controls(&mut s, n);
    let ratio = s.total_markers() as f64 / scene.total_markers().max(1) as f64;
    s.redistribute.count = (s.redistribute.count as f64 * ratio).round() as u32;
    // Fewer markers a cell: vortices spawn and die at the same share of the smoke.
    if let Some(t) = &mut s.turbulence {
        t.spawn_density *= ratio as f32;
        t.remove_density *= ratio as f32;
    }
    if let Some(r) = &mut s.render {
        let w = 320.min(r.width);
        r.height = (r.height as u64 * w as u64 / r.width as u64).max(16) as u32;
        r.width = w;
    }
    s.recheck()?;
    Ok(s)
}

/// `n` control particles, and the swaps per frame scaled with them (the same
/// proposals per particle).
pub fn scale_controls(s: &mut Scene, n: u32) {
    let c = s.control.count.max(1);
    s.control.swaps = ((s.control.swaps as u64 * n as u64).div_ceil(c as u64)) as u32;
    s.control.count = n;
}

/// The values to measure for a request: parsed and each checked by setting
/// it in the scene (Err: the message for the user).
fn values_for(k: &dyn Knob, scene: &Scene, req: &Request, quick: bool) -> Result<Vec<(Value, Option<String>)>> {
    let vals = match &req.values {
        Some(v) => v
            .iter()
            .map(|x| k.parse(x).map_err(|m| bad("--knobs", format!("{}={x}: {m}", k.name()))))
            .collect::<Result<Vec<_>>>()?,
        None => k.ladder(scene, quick),
    };
    let mut out = Vec::new();
    for v in vals {
        let mut s = scene.clone();
        k.apply(&mut s, &v);
        // A value the scene check refuses is reported, not run.
        let why = s.recheck().err().map(|e| e.to_string());
        if req.values.is_some() {
            if let Some(w) = &why {
                return Err(bad("--knobs", format!("{}={v}: {w}", k.name())));
            }
        }
        out.push((v, why));
    }
    Ok(out)
}

/// Each knob with its values, and why the scene refuses a value (if it does).
type Planned<'a> = (&'a dyn Knob, Vec<(Value, Option<String>)>);

/// Which knobs, and their values, all checked before anything runs; and the
/// (knob, value, why) left out.
#[allow(clippy::type_complexity)]
fn planned<'a>(
    all: &'a [Box<dyn Knob>],
    base: &Scene,
    opts: &Options,
) -> Result<(Vec<Planned<'a>>, Vec<(String, String, String)>)> {
    let mut plan: Vec<Planned> = Vec::new();
    let mut skipped = Vec::new();
    let reqs: Vec<Request> = match opts.knobs.is_empty() {
        true => all
            .iter()
            .map(|k| Request {
                name: k.name().into(),
                values: None,
            })
            .collect(),
        false => opts.knobs.clone(),
    };
    for r in &reqs {
        let Some(k) = all.iter().find(|k| k.name() == r.name) else {
            return Err(bad("--knobs", format!("no knob named `{}`", r.name)));
        };
        if let Err(why) = k.applies(base) {
            if !opts.knobs.is_empty() {
                return Err(bad("--knobs", format!("{}: {why}", k.name())));
            }
            skipped.push((k.name().to_string(), String::new(), why));
            continue;
        }
        plan.push((k.as_ref(), values_for(k.as_ref(), base, r, opts.quick)?));
    }
    Ok((plan, skipped))
}

/// The values a run measures, one (knob, value) each, the value written so
/// that `--knobs knob=value` measures exactly it; and the (knob, value,
/// why) the report lists as not run. What `wisp accuracy --farm` makes a
/// task of each.
#[allow(clippy::type_complexity)]
pub fn ladder(scene: &Scene, opts: &Options) -> Result<(Vec<(String, String)>, Vec<(String, String, String)>)> {
    let all = knobs();
    let base = prepare(scene, opts.quick)?;
    let (plan, mut skipped) = planned(&all, &base, opts)?;
    let mut tasks = Vec::new();
    for (k, vals) in plan {
        for (v, why) in vals {
            match why {
                Some(w) => skipped.push((k.name().to_string(), v.to_string(), w)),
                None => tasks.push((k.name().to_string(), v.exact())),
            }
        }
    }
    Ok((tasks, skipped))
}

/// Run the report: every requested knob's values, measured on `backend`.
pub fn run(scene: &Scene, opts: &Options, backend: &Backend, bar: &indicatif::ProgressBar) -> Result<Report> {
    let all = knobs();
    let base = prepare(scene, opts.quick)?;
    let (plan, mut skipped) = planned(&all, &base, opts)?;
    bar.set_length(
        plan.iter()
            .map(|(k, v)| k.steps(v.iter().filter(|x| x.1.is_none()).count()) as u64)
            .sum(),
    );
    let cx = Cx {
        backend,
        quick: opts.quick,
        bar,
        shared: Default::default(),
    };
    let mut rows = Vec::new();
    for (k, vals) in plan {
        let own = k.scene_value(&base);
        let ok: Vec<Value> = vals.iter().filter(|v| v.1.is_none()).map(|v| v.0.clone()).collect();
        for (v, why) in &vals {
            if let Some(w) = why {
                skipped.push((k.name().to_string(), v.to_string(), w.clone()));
            }
        }
        let stages = match k.cost() {
            Cost::Stages(s) => s.iter().map(|s| s.name().to_string()).collect(),
            Cost::Frame => vec!["frame".to_string()],
        };
        for m in k.measure(&cx, &base, &ok)? {
            rows.push(Row {
                knob: k.name().into(),
                key: k.key().into(),
                value: m.value.to_string(),
                scene_value: m.value == own,
                metric: k.metric().into(),
                error: m.error,
                extra: m.extra.into_iter().collect(),
                stages: stages.clone(),
                stage_ms: m.stage_ms,
                frame_ms: m.frame_ms,
                adapter: backend.adapter(),
                backend: backend.name().into(),
                frames: m.frames,
                finer_is_larger: k.finer_is_larger(),
                note: m.note,
            });
        }
    }
    Ok(Report {
        scene: scene.path.display().to_string(),
        name: scene.name.clone(),
        quick: opts.quick,
        backend: backend.name().into(),
        adapter: backend.adapter(),
        clock: backend.clock().into(),
        markers: base.total_markers(),
        controls: base.control.count,
        rows,
        skipped,
    })
}

/// Mean milliseconds per stage over frames (frame 0, with its one-off
/// emission, placement and sampling, left out when there are others), and
/// the mean frame (the sum of its stages).
pub fn mean_times(frames: &[StageTimes]) -> (BTreeMap<String, f64>, f64) {
    let use_: &[StageTimes] = if frames.len() > 1 { &frames[1..] } else { frames };
    let mut sum: BTreeMap<String, f64> = BTreeMap::new();
    let mut frame = 0.0;
    for f in use_ {
        for (k, v) in f {
            *sum.entry(k.clone()).or_default() += v;
            frame += v;
        }
    }
    let n = use_.len().max(1) as f64;
    sum.values_mut().for_each(|v| *v /= n);
    (sum, frame / n)
}

/// The sum of the means of `cost`'s stages.
pub fn cost_ms(cost: Cost, means: &BTreeMap<String, f64>, frame: f64) -> f64 {
    match cost {
        Cost::Frame => frame,
        Cost::Stages(s) => s.iter().map(|s| means.get(s.name()).copied().unwrap_or(0.0)).sum(),
    }
}

/// `k` indices spread evenly over `0..n` (deterministic samples).
pub fn spread(n: usize, k: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let k = k.min(n);
    (0..k).map(|i| (i as u64 * n as u64 / k as u64) as usize).collect()
}

/// Multiples of a scene value, rounded for integers.
pub fn times(v: f64, fs: &[f64]) -> Vec<f64> {
    fs.iter().map(|f| v * f).collect()
}

/// Parse a positive number.
pub fn parse_pos(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if !(v > 0.0 && v.is_finite()) {
        return Err(format!("{v} must be positive"));
    }
    Ok(v)
}

/// Parse a whole number.
pub fn parse_int(s: &str) -> std::result::Result<u64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if !(v >= 0.0 && v.fract() == 0.0 && v < 1e12) {
        return Err(format!("{s} must be a whole number"));
    }
    Ok(v as u64)
}

/// The scene with no `[render]` (knobs that do not look at images run faster
/// without it; the simulation is the same).
pub fn no_render(s: &Scene) -> Scene {
    let mut s = s.clone();
    s.render = None;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_values_print() {
        let r = Request::parse("swaps=100:2e3");
        assert_eq!(r.name, "swaps");
        assert_eq!(r.values.unwrap(), vec!["100", "2e3"]);
        assert_eq!(Value::Float(0.033333).to_string(), "0.0333");
        assert_eq!(Value::Float(0.5).to_string(), "0.5");
        assert_eq!(Value::Float(2.5e-5).to_string(), "2.50e-5");
        assert_eq!(spread(10, 3), vec![0, 3, 6]);
    }

    #[test]
    fn every_knob_has_a_unique_name_and_a_known_key() {
        let ks = knobs();
        for (i, k) in ks.iter().enumerate() {
            assert!(ks[..i].iter().all(|o| o.name() != k.name()), "{}", k.name());
            assert!(crate::scene::spec::key(k.key()).is_some(), "{}: {}", k.name(), k.key());
        }
        assert!(ks.len() >= 8);
    }
}
