//! The curl-noise knob: `curl_noise_cells` (the grid), the flow the markers
//! feel against the analytic curl.
//!
//! The markers move with the trilinear interpolation of u_n sampled at the
//! cell centres (`noise_field`, read back as the advect grid minus u_c); the
//! reference is the analytic field itself (`forces::curl_velocity`, exact
//! derivatives of the noise) at random points of the domain. The extra
//! `divergence` is the grid field's divergence by central differences at the
//! interior cells, RMS, over the RMS of its velocity gradient's entries: 0 for
//! a discretely divergence-free field, about 1 for a field with no structure.
//! The curl-noise forces are measured at strength 1 (their keyframes set
//! aside): the knob is the grid, not the timing.

use super::density::cells_ladder;
use super::reference::rel_rms;
use super::{cost_ms, mean_times, Cost, Cx, Knob, Measured, Value};
use crate::error::Result;
use crate::scene::{ForceKind, Scene};
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::stages::forces::{curl_velocity, ForceParams, FORCE_CURL};
use crate::sim::Stage;
use glam::{DVec3, Vec3};

const COST: Cost = Cost::Stages(&[Stage::CurlNoise]);

pub fn knobs() -> Vec<Box<dyn Knob>> {
    vec![Box::new(Cells)]
}

struct Cells;

impl Knob for Cells {
    fn name(&self) -> &'static str {
        "curl_noise_cells"
    }
    domain_cells_methods!();
    fn metric(&self) -> &'static str {
        "rel. RMS error of the curl-noise flow markers feel"
    }
    fn cost(&self) -> Cost {
        COST
    }
    fn applies(&self, scene: &Scene) -> std::result::Result<(), String> {
        if !scene.forces.iter().any(|f| f.kind == ForceKind::CurlNoise) {
            return Err("no [[force]] of kind curl_noise".into());
        }
        // The advect grid then holds u_v too, which the reference lacks.
        match scene.turbulence {
            Some(_) => Err("with [turbulence] the grid holds the vortices' flow as well".into()),
            None => Ok(()),
        }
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
    let warm = if cx.quick { 3 } else { 6 };
    let mut s = super::no_render(scene);
    k.apply(&mut s, v);
    // The field at full strength whenever it is measured (a scene may key it
    // off for the frames run here): the knob is the discretisation, not the timing.
    for f in s.forces.iter_mut().filter(|f| f.kind == ForceKind::CurlNoise) {
        f.keyframes.clear();
    }
    s.recheck()?;
    let mut p = cx.probe(&s)?;
    let times = p.steps(warm)?;
    p.run_through(Stage::CurlNoise)?;
    let frame = p.frame();
    let (adv, uc) = (p.advect_field()?, p.control_velocity()?);
    let grid = s.grid();
    // u_n on the grid: what the stage added to u_c.
    let un: Vec<DVec3> = adv
        .iter()
        .zip(&uc)
        .map(|(a, c)| (a.truncate() - c.truncate()).as_dvec3())
        .collect();
    let sim = SimParams::from_scene(&s);
    let fp = FrameParams::from_scene(&s, frame);
    let fg = ForceParams::from_scene(&s);
    let analytic = |x: Vec3| -> DVec3 {
        (0..fp.n_forces as usize)
            .filter(|&i| fg.forces[i].kind.x == FORCE_CURL && fp.forces[i].x != 0.0)
            .map(|i| curl_velocity(&sim, &fp, &fg.forces[i], x).as_dvec3())
            .sum()
    };
    let field = super::reference::Field { grid, values: &un };
    let mut rng = crate::rng::Stream::new(s.seed, crate::rng::stage::TEST);
    let (lo, hi) = (grid.origin, grid.max_corner());
    let n = if cx.quick { 2000 } else { 8000 };
    let pts: Vec<Vec3> = (0..n)
        .map(|_| {
            Vec3::new(
                rng.range(lo.x, hi.x),
                rng.range(lo.y, hi.y),
                rng.range(lo.z, hi.z),
            )
        })
        .collect();
    let got: Vec<DVec3> = pts.iter().map(|x| field.sample(x.as_dvec3())).collect();
    let want: Vec<DVec3> = pts.iter().map(|x| analytic(*x)).collect();
    let (means, frame_ms) = mean_times(&times);
    cx.tick(&format!("{}={v}", k.name()));
    Ok(Measured {
        value: v.clone(),
        error: rel_rms(&got, &want),
        extra: vec![("divergence".into(), divergence(&grid, &un))],
        stage_ms: cost_ms(COST, &means, frame_ms),
        frame_ms,
        frames: warm + 1,
        note: format!("frame {frame}, {n} points"),
    })
}

/// RMS of the central-difference divergence at interior cells over the RMS
/// of the gradient's nine entries there (dimensionless).
pub fn divergence(grid: &crate::grid::Grid, u: &[DVec3]) -> f64 {
    let d = grid.dims.as_ivec3();
    let at = |x: i32, y: i32, z: i32| u[(x + d.x * (y + d.y * z)) as usize];
    let h2 = 2.0 * grid.cell as f64;
    let (mut div, mut grad, mut n) = (0.0, 0.0, 0usize);
    for z in 1..d.z - 1 {
        for y in 1..d.y - 1 {
            for x in 1..d.x - 1 {
                let dx = (at(x + 1, y, z) - at(x - 1, y, z)) / h2;
                let dy = (at(x, y + 1, z) - at(x, y - 1, z)) / h2;
                let dz = (at(x, y, z + 1) - at(x, y, z - 1)) / h2;
                let dv = dx.x + dy.y + dz.z;
                div += dv * dv;
                grad += (dx.length_squared() + dy.length_squared() + dz.length_squared()) / 3.0;
                n += 1;
            }
        }
    }
    if n == 0 || grad == 0.0 {
        return 0.0;
    }
    (div / grad).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    /// The divergence metric: near 0 for the curl noise sampled on a fine
    /// grid (less on a finer one), about 1 for a gradient field (all divergence).
    #[test]
    fn divergence_tells_a_curl_from_a_gradient() {
        let text = "frames = 10\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 1000\n[control]\ncount = 100\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n[[force]]\nkind = \"curl_noise\"\nscale = 0.4\n";
        let mut last = f64::INFINITY;
        for cells in [16u32, 32, 64] {
            let mut s = Scene::parse(text, std::path::Path::new("d.toml")).unwrap();
            s.domain.cells = cells;
            s.recheck().unwrap();
            let g = s.grid();
            let (sim, fp, fg) = (SimParams::from_scene(&s), FrameParams::from_scene(&s, 3), ForceParams::from_scene(&s));
            let u: Vec<DVec3> = (0..g.n_cells())
                .map(|i| curl_velocity(&sim, &fp, &fg.forces[0], g.cell_centre(g.coord(i))).as_dvec3())
                .collect();
            let d = divergence(&g, &u);
            assert!(d < last && d < 0.25, "{cells} cells: divergence {d} (coarser: {last})");
            last = d;
        }
        let g = Grid::cube(-1.0, 2.0, 16).unwrap();
        let grad: Vec<DVec3> = (0..g.n_cells())
            .map(|i| {
                let x = g.cell_centre(g.coord(i)).as_dvec3();
                DVec3::new(x.x * x.x, x.y, -x.z * x.z * x.z)
            })
            .collect();
        let d = divergence(&g, &grad);
        assert!(d > 0.5, "a gradient field: divergence {d}");
    }
}
