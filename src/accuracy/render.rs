//! Render knobs (scenes with `[render]`): `shadow_resolution`,
//! `shadow_kernel`, `depth_bits` and `render_markers`, images against a
//! reference render.
//!
//! The scene runs a few frames and the markers of its last frames are
//! recorded; each value then renders those same frames (its render stages
//! only, on the recorded positions, so the shadows' temporal smoothing runs as
//! in a real run) and its last image is compared with the reference's: the
//! knob at its most accurate setting (a 4096² shadow map, the 15 × 15
//! occlusion kernel, 32-bit depth keys), every other key as the scene has it.
//! `render_markers` runs the scene at each marker count (opacity scaled by
//! the scene's count over the value's, so the smoke keeps its density) against
//! twice the scene's count. Error: mean absolute difference over RGB (0 to 1);
//! PSNR beside it.

use super::reference::image_error;
use super::{cost_ms, mean_times, parse_int, Cost, Cx, Knob, Measured, Value};
use crate::error::{Result, WispError};
use crate::image::Image;
use crate::scene::Scene;
use crate::sim::params::FrameParams;
use crate::sim::Stage;
use glam::Vec4;

const SHADOW: &[Stage] = &[Stage::ShadowMap, Stage::Occlusion];
const SORT: &[Stage] = &[Stage::DepthSort];
const ALL: &[Stage] = &[Stage::ShadowMap, Stage::Occlusion, Stage::DepthSort, Stage::Composite];
const METRIC: &str = "mean abs. image error (0–1)";

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![
        Box::new(Replay(Which::Resolution)),
        Box::new(Replay(Which::Kernel)),
        Box::new(Replay(Which::DepthBits)),
        Box::new(Markers),
    ]
}

fn rendered(scene: &Scene) -> std::result::Result<(), String> {
    match scene.render {
        Some(_) => Ok(()),
        None => Err("the scene has no [render]".into()),
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Which {
    Resolution,
    Kernel,
    DepthBits,
}

struct Replay(Which);

/// The largest shadow map the backend takes (4096, or the adapter's limit).
fn max_resolution(cx: &Cx) -> u32 {
    let lim = match cx.backend {
        super::Backend::Gpu(c) => c.limits().max_texture_dimension_2d.min(4096),
        super::Backend::Cpu => 4096,
    };
    // The largest power of two within it.
    1 << (31 - lim.max(64).leading_zeros())
}

impl Replay {
    fn get(&self, s: &Scene) -> u32 {
        let r = s.render.as_ref().expect("render knobs need [render]");
        match self.0 {
            Which::Resolution => r.shadow_resolution,
            Which::Kernel => r.shadow_kernel,
            Which::DepthBits => r.depth_bits,
        }
    }
    fn reference(&self, cx: &Cx) -> Value {
        Value::Int(match self.0 {
            Which::Resolution => max_resolution(cx) as u64,
            Which::Kernel => 15,
            Which::DepthBits => 32,
        })
    }
}

impl Knob for Replay {
    fn name(&self) -> &'static str {
        match self.0 {
            Which::Resolution => "shadow_resolution",
            Which::Kernel => "shadow_kernel",
            Which::DepthBits => "depth_bits",
        }
    }
    fn key(&self) -> &'static str {
        match self.0 {
            Which::Resolution => "render.shadow_resolution",
            Which::Kernel => "render.shadow_kernel",
            Which::DepthBits => "render.depth_bits",
        }
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        match self.0 {
            Which::DepthBits => Cost::Stages(SORT),
            _ => Cost::Stages(SHADOW),
        }
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        rendered(scene)
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Int(self.get(scene) as u64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let v = self.get(scene) as u64;
        let mut out: Vec<u64> = match (self.0, quick) {
            (Which::Resolution, true) => vec![v / 4, v, v * 2],
            (Which::Resolution, false) => vec![v / 4, v / 2, v, v * 2],
            (Which::Kernel, true) => vec![v.saturating_sub(4).max(1), v, (v + 4).min(13)],
            (Which::Kernel, false) => vec![1, 3, 5, 7, 9, 11, 13, v],
            (Which::DepthBits, true) => vec![8, 16, v],
            (Which::DepthBits, false) => vec![8, 12, 16, 24, v],
        };
        // The reference itself is not a rung (its error is zero by definition),
        // unless it is the scene's own value.
        out.retain(|&x| match self.0 {
            Which::Resolution => (64..=2048).contains(&x) || x == v,
            _ => true,
        });
        out.sort();
        out.dedup();
        out.into_iter().map(Value::Int).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        parse_int(s).map(Value::Int)
    }
    fn values_doc(&self) -> &'static str {
        match self.0 {
            Which::Resolution => "a power of two, 64 to 4096",
            Which::Kernel => "an odd number, 1 to 15",
            Which::DepthBits => "8 to 32 bits",
        }
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        if let Some(r) = &mut scene.render {
            let x = v.as_u64() as u32;
            match self.0 {
                Which::Resolution => r.shadow_resolution = x,
                Which::Kernel => r.shadow_kernel = x,
                Which::DepthBits => r.depth_bits = x,
            }
        }
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }
    fn steps(&self, n: usize) -> usize {
        n + 1
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        let rec = cx.shared("render.recorded", || record(cx, scene))?;
        let refv = self.reference(cx);
        let (ref_img, _) = self.replay(cx, scene, &rec, &refv)?;
        cx.tick(&format!("{} reference {refv}", self.name()));
        let mut out = Vec::new();
        for v in values {
            let (img, means) = self.replay(cx, scene, &rec, v)?;
            let (mae, psnr) = image_error(&img, &ref_img);
            let stage_ms = cost_ms(self.cost(), &means, 0.0);
            let render_ms = cost_ms(Cost::Stages(ALL), &means, 0.0);
            cx.tick(&format!("{}={v}", self.name()));
            out.push(Measured {
                value: v.clone(),
                error: mae,
                extra: vec![("psnr_db".into(), psnr)],
                stage_ms,
                frame_ms: rec.sim_ms + render_ms,
                frames: rec.frames.len() as u32,
                note: format!(
                    "the last of {} replayed frames against {} = {refv}",
                    rec.frames.len(),
                    self.name()
                ),
            });
        }
        Ok(out)
    }
}

/// The scene's last frames, recorded for the replays.
struct Recorded {
    frames: Vec<(FrameParams, Vec<Vec4>)>,
    /// The simulation stages' mean ms a frame (rendering left out).
    sim_ms: f64,
}

fn record(cx: &Cx, scene: &Scene) -> Result<Recorded> {
    let (warm, keep) = if cx.quick { (5, 3) } else { (10, 4) };
    let mut p = cx.probe(scene)?;
    let mut frames = Vec::new();
    let mut times = Vec::new();
    for f in 0..warm {
        times.push(p.step()?);
        if f + keep >= warm {
            frames.push((p.params(f), p.markers(p.live_markers(f))?));
        }
    }
    let (means, frame_ms) = mean_times(&times);
    let render: f64 = ALL.iter().map(|s| means.get(s.name()).copied().unwrap_or(0.0)).sum();
    Ok(Recorded {
        frames,
        sim_ms: frame_ms - render,
    })
}

impl Replay {
    /// Render the recorded frames with value `v`: the last image and the
    /// render stages' mean times.
    fn replay(
        &self,
        cx: &Cx,
        scene: &Scene,
        rec: &Recorded,
        v: &Value,
    ) -> Result<(Image, std::collections::BTreeMap<String, f64>)> {
        let mut s = scene.clone();
        self.apply(&mut s, v);
        let mut p = cx.probe(&s)?;
        let mut times = Vec::new();
        for (fp, pos) in &rec.frames {
            p.set_markers(pos);
            times.push(p.run(fp, ALL, true)?);
        }
        let img = p
            .image()?
            .ok_or_else(|| WispError::invalid("render", "none", "a rendered frame"))?;
        Ok((img, mean_times(&times).0))
    }
}

struct Markers;

fn opacity_scaled(scene: &Scene, m: u64) -> Scene {
    let mut s = crate::bench::scaled(scene, m);
    if let (Some(r), Some(r0)) = (&mut s.render, &scene.render) {
        let f = scene.total_markers() as f64 / m.max(1) as f64;
        r.opacity = (r0.opacity as f64 * f).clamp(1e-3, 1.0) as f32;
    }
    s
}

impl Knob for Markers {
    fn name(&self) -> &'static str {
        "render_markers"
    }
    fn key(&self) -> &'static str {
        "emitter[].markers"
    }
    fn metric(&self) -> &'static str {
        METRIC
    }
    fn cost(&self) -> Cost {
        Cost::Stages(ALL)
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        rendered(scene)
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Int(scene.total_markers())
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let m = scene.total_markers();
        let _ = quick;
        vec![Value::Int(m / 4), Value::Int(m / 2), Value::Int(m)]
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        let v = parse_int(s)?;
        if v == 0 {
            return Err("at least 1 marker".into());
        }
        Ok(Value::Int(v))
    }
    fn values_doc(&self) -> &'static str {
        "total markers (emitters scaled, opacity scaled to keep the smoke's density)"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        *scene = opacity_scaled(scene, v.as_u64());
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }
    fn steps(&self, n: usize) -> usize {
        n + 1
    }
    fn measure(&self, cx: &Cx, scene: &Scene, values: &[Value]) -> Result<Vec<Measured>> {
        let frames = if cx.quick { 5 } else { 8 };
        let run = |m: u64| -> Result<(Image, f64, f64)> {
            let s = opacity_scaled(scene, m);
            let mut p = cx.probe(&s)?;
            let times = p.steps(frames)?;
            let (means, frame_ms) = mean_times(&times);
            let img = p
                .image()?
                .ok_or_else(|| WispError::invalid("render", "none", "a rendered frame"))?;
            Ok((img, cost_ms(Cost::Stages(ALL), &means, frame_ms), frame_ms))
        };
        let refm = 2 * scene.total_markers();
        let (ref_img, _, _) = run(refm)?;
        cx.tick(&format!("render_markers reference {refm}"));
        let mut out = Vec::new();
        for v in values {
            let (img, stage_ms, frame_ms) = run(v.as_u64())?;
            let (mae, psnr) = image_error(&img, &ref_img);
            cx.tick(&format!("render_markers={v}"));
            out.push(Measured {
                value: v.clone(),
                error: mae,
                extra: vec![("psnr_db".into(), psnr)],
                stage_ms,
                frame_ms,
                frames,
                note: format!("frame {} of a run at each count against {refm} markers", frames - 1),
            });
        }
        Ok(out)
    }
}
