//! The collider knob: `collider_sdf` (a mesh collider's lattice resolution,
//! `collider[].sdf_cells`), how far particles end inside the exact mesh.
//!
//! The kernels keep particles outside the lattice's trilinear field; the
//! exact surface differs from it by the interpolation error (a surface's
//! curvature, an edge rounded, a part thinner than about two lattice cells).
//! The measurement poses the scene at the middle frame, puts markers at
//! random points within two grid cells of each mesh collider's exact surface
//! (on both sides of it), runs the collider sdf and the colliders stages
//! on them once (pushed out of the field), and measures each marker's exact
//! signed distance (the mesh's own, by its tree at that frame's pose and
//! vertex blend). The error is the deepest marker inside the exact mesh, in
//! grid cells; `inside` is the fraction of the markers still inside it and
//! `mean_depth` their mean depth (cells). The cost is the lattice's build
//! (the first frame's collider sdf) and the colliders stage on those markers.

use super::{mean_times, parse_int, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::{Scene, TargetShape};
use crate::sim::Stage;
use glam::Vec3;

const COST: Cost = Cost::Stages(&[Stage::ColliderSdf, Stage::Colliders]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(SdfCells)]
}

struct SdfCells;

fn mesh_colliders(scene: &Scene) -> impl Iterator<Item = &crate::scene::Collider> {
    scene.colliders.iter().filter(|c| c.shape == TargetShape::Mesh)
}

impl Knob for SdfCells {
    fn name(&self) -> &'static str {
        "collider_sdf"
    }
    fn key(&self) -> &'static str {
        "collider[].sdf_cells"
    }
    fn metric(&self) -> &'static str {
        "deepest marker inside the exact mesh after the push-out (cells)"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        match scene.has_mesh_collider() {
            true => Ok(()),
            false => Err("no [[collider]] of shape mesh".into()),
        }
    }
    fn scene_value(&self, scene: &Scene) -> Value {
        Value::Int(mesh_colliders(scene).next().map_or(64, |c| c.sdf_cells_or_default()) as u64)
    }
    fn ladder(&self, scene: &Scene, quick: bool) -> Vec<Value> {
        let v = self.scene_value(scene).as_u64();
        let fs: &[f64] = if quick { &[0.5, 1.0, 2.0] } else { &[0.25, 0.5, 1.0, 2.0] };
        let mut out: Vec<u64> = fs.iter().map(|f| ((v as f64 * f).round() as u64).clamp(8, 192)).collect();
        out.dedup();
        out.into_iter().map(Value::Int).collect()
    }
    fn parse(&self, s: &str) -> std::result::Result<Value, String> {
        let v = parse_int(s)?;
        match v {
            8..=192 => Ok(Value::Int(v)),
            _ => Err("8 to 192 lattice cells".into()),
        }
    }
    fn values_doc(&self) -> &'static str {
        "lattice cells along a mesh collider's longest side, 8 to 192 (every mesh collider)"
    }
    fn apply(&self, scene: &mut Scene, v: &Value) {
        for c in scene.colliders.iter_mut().filter(|c| c.shape == TargetShape::Mesh) {
            c.sdf_cells = Some(v.as_u64() as u32);
        }
    }
    fn finer_is_larger(&self) -> Option<bool> {
        Some(true)
    }
    measure_each!();
}

/// Markers at random points within two grid cells of each mesh collider's
/// exact surface at `frame` (rejection from its posed box), up to `n`.
fn near_surface(s: &Scene, frame: u32, n: usize) -> Vec<glam::Vec4> {
    let cell = s.grid().cell;
    let mut rng = crate::rng::Stream::new(s.seed, crate::rng::stage::TEST);
    let meshes: Vec<_> = mesh_colliders(s).collect();
    let mut out = Vec::with_capacity(n);
    for (j, c) in meshes.iter().enumerate() {
        let field = c.field(frame);
        let (lo, hi) = c.world_box(frame);
        let (lo, hi) = (lo - 2.0 * cell, hi + 2.0 * cell);
        let want = n * (j + 1) / meshes.len();
        // Enough tries for a thin shell of a large box, bounded.
        for _ in 0..want.saturating_sub(out.len()) * 200 {
            if out.len() >= want {
                break;
            }
            let p = Vec3::new(rng.range(lo.x, hi.x), rng.range(lo.y, hi.y), rng.range(lo.z, hi.z));
            if field.sdf(p).abs() < 2.0 * cell {
                out.push(p.extend(0.0));
            }
        }
    }
    out
}

fn measure_one(k: &dyn Knob, cx: &Cx, scene: &Scene, v: &Value) -> Result<Measured> {
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    s.recheck()?;
    let cell = s.grid().cell as f64;
    let frame = s.frames / 2;
    let mut p = cx.probe(&s)?;
    // Two whole frames: the frame time, and the lattice's build on the first.
    let warm = p.steps(2)?;
    let build = warm[0].iter().filter(|(n, _)| n == Stage::ColliderSdf.name()).map(|t| t.1).sum::<f64>();
    let (_, frame_ms) = mean_times(&warm);
    let n = (if cx.quick { 20_000 } else { 100_000 }).min(s.total_markers() as usize);
    let pts = near_surface(&s, frame, n);
    p.set_markers(&pts);
    let fp = p.params(frame);
    let times = p.run(&fp, &[Stage::ColliderSdf, Stage::Colliders], true)?;
    let collide = times.iter().filter(|(n, _)| n == Stage::Colliders.name()).map(|t| t.1).sum::<f64>();
    let after = p.markers(pts.len())?;
    let fields: Vec<_> = mesh_colliders(&s).map(|c| c.field(frame)).collect();
    let depths: Vec<f64> = after
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| {
            let d = fields.iter().map(|f| f.sdf(x.truncate())).fold(f32::MAX, f32::min);
            (-(d as f64) / cell).max(0.0)
        })
        .collect();
    let inside: Vec<f64> = depths.iter().copied().filter(|d| *d > 0.0).collect();
    let error = inside.iter().copied().fold(0.0, f64::max);
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error,
        extra: vec![
            ("inside".into(), inside.len() as f64 / depths.len().max(1) as f64),
            (
                "mean_depth".into(),
                inside.iter().sum::<f64>() / inside.len().max(1) as f64,
            ),
            ("lattice_ms".into(), build),
        ],
        stage_ms: build + collide,
        frame_ms,
        frames: 1,
        note: format!(
            "{} markers within 2 cells of the exact surface at frame {frame}, pushed out once; cost: the lattice's build and the colliders stage",
            pts.len()
        ),
    })
}
