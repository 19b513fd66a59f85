//! The references the accuracy report measures against, in f64 and sharing no
//! code with the stages they judge: each is the quantity a stage approximates,
//! computed directly (no grid, no binning, no fixed point), and each is tested
//! here on a case small enough to work out by hand.

use crate::grid::Grid;
use crate::image::Image;
use glam::{DVec3, IVec3, Vec4};
use rayon::prelude::*;

pub fn d3(v: Vec4) -> DVec3 {
    v.truncate().as_dvec3()
}

/// The exact optimal assignment of `controls` to distinct `targets` (at least
/// as many targets as controls) under squared distance: its energy
/// Σ|c_i − t_π(i)|² and π. Solved by `lsap` (the shortest-augmenting-path
/// Jonker–Volgenant variant of SciPy's `linear_sum_assignment`, in f64).
pub fn optimal_assignment(controls: &[DVec3], targets: &[DVec3]) -> (f64, Vec<usize>) {
    let (nr, nc) = (controls.len(), targets.len());
    if nr == 0 {
        return (0.0, Vec::new());
    }
    assert!(nc >= nr, "more controls than targets");
    let mut cost = vec![0.0f64; nr * nc];
    cost.par_chunks_mut(nc).zip(controls.par_iter()).for_each(|(row, c)| {
        for (x, t) in row.iter_mut().zip(targets) {
            *x = c.distance_squared(*t);
        }
    });
    let (rows, cols) = lsap::solve(nr, nc, &cost, false).expect("a square or wide cost matrix is feasible");
    let mut pi = vec![usize::MAX; nr];
    let mut e = 0.0;
    for (&r, &c) in rows.iter().zip(&cols) {
        pi[r] = c;
        e += cost[r * nc + c];
    }
    (e, pi)
}

/// Σ|c_i − t_π(i)|² in f64.
pub fn assignment_energy(controls: &[DVec3], targets: &[DVec3], pi: &[u32]) -> f64 {
    controls
        .iter()
        .zip(pi)
        .map(|(c, &j)| c.distance_squared(targets[j as usize]))
        .sum()
}

/// The separable tent of half-width `r` and unit integral: Π_a max(0, 1 − |d_a|/r)/r.
pub fn tent(d: DVec3, r: f64) -> f64 {
    let f = |x: f64| (1.0 - x.abs() / r).max(0.0) / r;
    f(d.x) * f(d.y) * f(d.z)
}

/// The density (particles per unit volume) at `x` of `points` each spread by
/// the unit tent of half-width `r`, summed directly.
///
/// This is the continuous kernel wisp's density grid converges to: the
/// cloud-in-cell splat (a tent of half-width one cell h per axis) followed by
/// the discrete tent blur of radius k cells (weights (k + 1 − |j|)/(k + 1)²)
/// is exactly the separable tent of half-width (k + 1)·h sampled at the cell
/// centres — a piecewise-linear kernel whose knots lie on the grid is
/// reproduced exactly by linear interpolation — and with k = round(r/h),
/// (k + 1)·h → r as h → 0 (tested below).
pub fn tent_density(points: &[DVec3], x: DVec3, r: f64) -> f64 {
    points
        .iter()
        .filter(|p| (**p - x).abs().max_element() < r)
        .map(|p| tent(*p - x, r))
        .sum()
}

/// Shepard interpolation at `x` over every control particle (position,
/// velocity), unbinned: Σ w_i v_i / Σ w_i with w_i = (r² − |x − c_i|²)³
/// inside r, zero where no particle reaches.
pub fn shepard(controls: &[(DVec3, DVec3)], x: DVec3, r: f64) -> DVec3 {
    let r2 = r * r;
    let (mut sw, mut sv) = (0.0, DVec3::ZERO);
    for (c, v) in controls {
        let d2 = x.distance_squared(*c);
        if d2 < r2 {
            let w = (r2 - d2).powi(3);
            sw += w;
            sv += w * *v;
        }
    }
    if sw > 0.0 {
        sv / sw
    } else {
        DVec3::ZERO
    }
}

/// The vortex velocity at `x` over every vortex (position, ω, σ), with the
/// compact kernel ξ(s) = (1 − s)² for s = |x − p|²/σ² < 1.
pub fn vortex_velocity(vortices: &[(DVec3, DVec3, f64)], x: DVec3) -> DVec3 {
    let mut u = DVec3::ZERO;
    for &(p, w, s) in vortices {
        let r = x - p;
        let q = r.length_squared() / (s * s);
        if s > 0.0 && q < 1.0 {
            u += w.cross(r) * (1.0 - q) * (1.0 - q);
        }
    }
    u
}

/// [`vortex_velocity`] at every cell centre of `grid`, by scattering each
/// vortex into the cells within its σ (the same sum, organised by vortex).
pub fn vortex_velocity_grid(grid: &Grid, vortices: &[(DVec3, DVec3, f64)]) -> Vec<DVec3> {
    let mut out = vec![DVec3::ZERO; grid.n_cells()];
    let (o, h) = (grid.origin.as_dvec3(), grid.cell as f64);
    let dims = grid.dims.as_ivec3();
    for &(p, w, s) in vortices {
        if s.is_nan() || s <= 0.0 || !p.is_finite() {
            continue;
        }
        let lo = (((p - o) / h - 0.5 - s / h).floor().as_ivec3()).max(IVec3::ZERO);
        let hi = (((p - o) / h - 0.5 + s / h).ceil().as_ivec3()).min(dims - 1);
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let c = o + (IVec3::new(x, y, z).as_dvec3() + 0.5) * h;
                    let r = c - p;
                    let q = r.length_squared() / (s * s);
                    if q < 1.0 {
                        out[(x + dims.x * (y + dims.y * z)) as usize] += w.cross(r) * (1.0 - q) * (1.0 - q);
                    }
                }
            }
        }
    }
    out
}

/// A cell-centred vector grid in f64, trilinearly interpolated; corners
/// outside the grid count as zero (so the field falls to zero within half a
/// cell outside), as the simulation's grids are read.
pub struct Field<'a> {
    pub grid: Grid,
    pub values: &'a [DVec3],
}

impl Field<'_> {
    pub fn sample(&self, p: DVec3) -> DVec3 {
        let g = &self.grid;
        let u = (p - g.origin.as_dvec3()) / g.cell as f64 - 0.5;
        let dims = g.dims.as_ivec3();
        if !u.is_finite() || u.cmple(DVec3::splat(-1.0)).any() || u.cmpge(dims.as_dvec3()).any() {
            return DVec3::ZERO;
        }
        let base = u.floor();
        let f = u - base;
        let b = base.as_ivec3();
        let mut acc = DVec3::ZERO;
        for k in 0..8 {
            let o = IVec3::new(k & 1, (k >> 1) & 1, (k >> 2) & 1);
            let c = b + o;
            if c.cmplt(IVec3::ZERO).any() || c.cmpge(dims).any() {
                continue;
            }
            let w = DVec3::select(o.cmpeq(IVec3::ONE), f, DVec3::ONE - f);
            acc += w.x * w.y * w.z * self.values[(c.x + dims.x * (c.y + dims.y * c.z)) as usize];
        }
        acc
    }

    /// Where a particle starting at `x0` is after time `t`, by classical
    /// fourth-order Runge–Kutta in `steps` steps; a particle starting inside
    /// the grid's box stays in it (each step clamped to the box, as the
    /// advect stage clamps).
    pub fn rk4(&self, x0: DVec3, t: f64, steps: u32) -> DVec3 {
        let (lo, hi) = (self.grid.origin.as_dvec3(), self.grid.max_corner().as_dvec3());
        let inside = x0.cmpge(lo).all() && x0.cmple(hi).all();
        let h = t / steps as f64;
        let mut x = x0;
        for _ in 0..steps {
            let k1 = self.sample(x);
            let k2 = self.sample(x + 0.5 * h * k1);
            let k3 = self.sample(x + 0.5 * h * k2);
            let k4 = self.sample(x + h * k3);
            x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            if inside {
                x = x.clamp(lo, hi);
            }
        }
        x
    }
}

/// Image error: (mean absolute difference over the RGB channels, on 0 to 1;
/// PSNR in dB, infinite for equal images).
pub fn image_error(a: &Image, b: &Image) -> (f64, f64) {
    assert!(a.width == b.width && a.height == b.height, "images of one size");
    let (mut sa, mut s2, mut n) = (0.0f64, 0.0f64, 0u64);
    for (pa, pb) in a.rgba.chunks_exact(4).zip(b.rgba.chunks_exact(4)) {
        for c in 0..3 {
            let d = (pa[c] as f64 - pb[c] as f64) / 255.0;
            sa += d.abs();
            s2 += d * d;
            n += 1;
        }
    }
    let mse = s2 / n.max(1) as f64;
    let psnr = if mse > 0.0 { -10.0 * mse.log10() } else { f64::INFINITY };
    (sa / n.max(1) as f64, psnr)
}

/// Relative RMS error of `got` against `want`: √(Σ|g − w|² / Σ|w|²).
pub fn rel_rms(got: &[DVec3], want: &[DVec3]) -> f64 {
    let (mut e, mut w) = (0.0, 0.0);
    for (g, x) in got.iter().zip(want) {
        e += g.distance_squared(*x);
        w += x.length_squared();
    }
    if w > 0.0 {
        (e / w).sqrt()
    } else {
        e.sqrt()
    }
}

/// Relative RMS error of scalars.
pub fn rel_rms_1(got: &[f64], want: &[f64]) -> f64 {
    let (mut e, mut w) = (0.0, 0.0);
    for (g, x) in got.iter().zip(want) {
        e += (g - x) * (g - x);
        w += x * x;
    }
    if w > 0.0 {
        (e / w).sqrt()
    } else {
        e.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{UVec3, Vec3};

    #[test]
    fn optimal_assignment_of_a_hand_case() {
        // Greedy (nearest first) takes c0 → t0 (cost 0.01) and leaves c1 → t1
        // (cost 2² = 4): 4.01. Crossing gives c0 → t1 (1.1² = 1.21) and c1 → t0
        // (1² = 1): 2.21, the optimum (t2, far away, is left over).
        let c = [DVec3::new(0.0, 0.0, 0.0), DVec3::new(-0.9, 0.0, 0.0)];
        let t = [
            DVec3::new(0.1, 0.0, 0.0),
            DVec3::new(1.1, 0.0, 0.0),
            DVec3::new(5.0, 0.0, 0.0),
        ];
        let (e, pi) = optimal_assignment(&c, &t);
        assert!((e - 2.21).abs() < 1e-12, "{e}");
        assert_eq!(pi, vec![1, 0]);
        assert!((assignment_energy(&c, &t, &[0, 1]) - 4.01).abs() < 1e-12);
    }

    #[test]
    fn optimal_assignment_beats_every_permutation_of_six() {
        let mut s = crate::rng::Stream::new(3, crate::rng::stage::TEST);
        let mut pt = || {
            DVec3::new(
                s.range(-1.0, 1.0) as f64,
                s.range(-1.0, 1.0) as f64,
                s.range(-1.0, 1.0) as f64,
            )
        };
        let c: Vec<DVec3> = (0..6).map(|_| pt()).collect();
        let t: Vec<DVec3> = (0..6).map(|_| pt()).collect();
        let (e, _) = optimal_assignment(&c, &t);
        // Heap's algorithm over all 720 permutations.
        let mut p: Vec<u32> = (0..6).collect();
        let mut best = f64::INFINITY;
        fn heap(k: usize, p: &mut Vec<u32>, f: &mut dyn FnMut(&[u32])) {
            if k == 1 {
                f(p);
                return;
            }
            for i in 0..k {
                heap(k - 1, p, f);
                let j = if k % 2 == 0 { i } else { 0 };
                p.swap(j, k - 1);
            }
        }
        heap(6, &mut p, &mut |q| best = best.min(assignment_energy(&c, &t, q)));
        assert!((e - best).abs() < 1e-12, "{e} vs {best}");
    }

    #[test]
    fn tent_density_of_one_particle() {
        // Half-width 0.2, at (0.1, 0, 0): (1/0.2)·(1/2) · (1/0.2) · (1/0.2) = 62.5.
        let p = [DVec3::ZERO];
        assert!((tent_density(&p, DVec3::new(0.1, 0.0, 0.0), 0.2) - 62.5).abs() < 1e-9);
        assert_eq!(tent_density(&p, DVec3::new(0.2, 0.0, 0.0), 0.2), 0.0);
        // Unit integral (midpoint sum over a fine lattice).
        let n = 40;
        let h = 0.4 / n as f64;
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let x = DVec3::new(i as f64, j as f64, k as f64) * h - 0.2 + 0.5 * h;
                    sum += tent_density(&p, x, 0.2) * h * h * h;
                }
            }
        }
        assert!((sum - 1.0).abs() < 1e-9, "{sum}");
    }

    /// The stated kernel: splat + tent blur of radius k equals, at every cell
    /// centre, the tent of half-width (k + 1)·h (up to the splat's fixed-point
    /// rounding), for particles more than half a cell inside the grid.
    #[test]
    fn splat_and_blur_are_the_tent_of_half_width_k_plus_one_cells() {
        let g = Grid::cube(-1.0, 2.0, 16).unwrap();
        let h = g.cell as f64;
        let pts = [Vec4::new(0.013, -0.21, 0.37, 0.0), Vec4::new(-0.4, 0.05, -0.11, 0.0)];
        let p64: Vec<DVec3> = pts.iter().map(|p| d3(*p)).collect();
        for k in [1u32, 2, 3] {
            let grid = crate::sim::stages::density::density(&g, &pts, k).unwrap();
            let r = (k + 1) as f64 * h;
            let mut worst: f64 = 0.0;
            for (i, got) in grid.iter().enumerate() {
                let x = g.cell_centre(g.coord(i)).as_dvec3();
                let want = tent_density(&p64, x, r) * h * h * h;
                worst = worst.max((*got as f64 - want).abs());
            }
            // Positions in 1/1024 cell: a weight's error is about 3 · 2^-10 of
            // a cell's share, on peaks of 1/(k + 1)³.
            assert!(worst < 3e-3 / ((k + 1) as f64).powi(3), "k = {k}: {worst}");
        }
    }

    #[test]
    fn shepard_of_a_hand_case() {
        let c = [
            (DVec3::new(-0.1, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0)),
            (DVec3::new(0.1, 0.0, 0.0), DVec3::new(0.0, 2.0, 0.0)),
            (DVec3::new(5.0, 0.0, 0.0), DVec3::new(9.0, 9.0, 9.0)),
        ];
        // Midway between the first two: equal weights, the far one out of reach.
        let u = shepard(&c, DVec3::ZERO, 0.5);
        assert!((u - DVec3::new(0.5, 1.0, 0.0)).length() < 1e-12);
        // At (0.1, 0, 0): w0 = (0.25 − 0.04)³, w1 = 0.25³.
        let (w0, w1) = (0.21f64.powi(3), 0.25f64.powi(3));
        let u = shepard(&c, DVec3::new(0.1, 0.0, 0.0), 0.5);
        assert!((u - DVec3::new(w0, 2.0 * w1, 0.0) / (w0 + w1)).length() < 1e-12);
        assert_eq!(shepard(&c, DVec3::new(2.5, 0.0, 0.0), 0.5), DVec3::ZERO);
    }

    #[test]
    fn vortex_velocity_of_a_hand_case() {
        // ω = z at the origin, σ = 1, at (0.5, 0, 0): ω × r = (0, 0.5, 0), ξ = 0.75² = 0.5625.
        let v = [(DVec3::ZERO, DVec3::Z, 1.0)];
        let u = vortex_velocity(&v, DVec3::new(0.5, 0.0, 0.0));
        assert!((u - DVec3::new(0.0, 0.28125, 0.0)).length() < 1e-15);
        assert_eq!(vortex_velocity(&v, DVec3::new(1.0, 0.0, 0.0)), DVec3::ZERO);
        // The grid form is the same sum at the cell centres.
        let g = Grid::cube(-1.0, 2.0, 8).unwrap();
        let v = [(DVec3::new(0.1, -0.2, 0.05), DVec3::new(1.0, 2.0, -0.5), 0.45)];
        let grid = vortex_velocity_grid(&g, &v);
        for (i, got) in grid.iter().enumerate() {
            let x = g.cell_centre(g.coord(i)).as_dvec3();
            assert!((*got - vortex_velocity(&v, x)).length() < 1e-12);
        }
        assert!(grid.iter().filter(|u| u.length() > 0.0).count() > 10);
    }

    #[test]
    fn field_sampling_and_rk4_of_a_rotation() {
        // u = (−y, x, 0) is linear, so the trilinear field reproduces it
        // between cell centres, and RK4 turns (0.5, 0, 0) by t radians.
        let g = Grid::new(Vec3::splat(-2.0), 0.25, UVec3::splat(16)).unwrap();
        let vals: Vec<DVec3> = (0..g.n_cells())
            .map(|i| {
                let x = g.cell_centre(g.coord(i)).as_dvec3();
                DVec3::new(-x.y, x.x, 0.0)
            })
            .collect();
        let f = Field { grid: g, values: &vals };
        assert!((f.sample(DVec3::new(0.3, -0.45, 0.2)) - DVec3::new(0.45, 0.3, 0.0)).length() < 1e-12);
        assert_eq!(f.sample(DVec3::splat(9.0)), DVec3::ZERO);
        let t = std::f64::consts::FRAC_PI_2;
        let x = f.rk4(DVec3::new(0.5, 0.0, 0.1), t, 200);
        assert!((x - DVec3::new(0.0, 0.5, 0.1)).length() < 1e-9, "{x}");
        // A constant field: a straight line, stopped at the box.
        let c = vec![DVec3::new(1.0, 0.0, 0.0); g.n_cells()];
        let f = Field { grid: g, values: &c };
        assert!((f.rk4(DVec3::ZERO, 0.5, 10) - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-12);
        assert_eq!(f.rk4(DVec3::new(1.9, 0.0, 0.0), 5.0, 50).x, 2.0);
    }

    #[test]
    fn image_error_of_a_hand_case() {
        let a = Image {
            width: 2,
            height: 1,
            rgba: vec![0, 0, 0, 255, 255, 255, 255, 255],
        };
        let mut b = a.clone();
        b.rgba[0] = 51; // 0.2 off in one of six channels
        let (mae, psnr) = image_error(&a, &b);
        assert!((mae - 0.2 / 6.0).abs() < 1e-12);
        assert!((psnr - -10.0 * (0.04f64 / 6.0).log10()).abs() < 1e-9);
        assert_eq!(image_error(&a, &a), (0.0, f64::INFINITY));
    }

    #[test]
    fn rel_rms_of_a_hand_case() {
        let w = [DVec3::new(3.0, 4.0, 0.0)];
        let g = [DVec3::new(3.0, 4.0, 0.5)];
        assert!((rel_rms(&g, &w) - 0.1).abs() < 1e-12);
        assert!((rel_rms_1(&[1.1, 2.0], &[1.0, 2.0]) - (0.01f64 / 5.0).sqrt()).abs() < 1e-12);
    }
}
