//! Grid geometry shared by every grid in a scene; twin of `wgsl/shared/grid.wgsl`.

use crate::error::{Result, WispError};
use glam::{IVec3, UVec3, Vec3};

/// An axis-aligned grid of cubic cells with values at cell centres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// The lowest corner (of cell (0, 0, 0)), in domain units.
    pub origin: Vec3,
    /// Edge length of a cell, in domain units.
    pub cell: f32,
    /// Cells along x, y and z, 1 to [`MAX_DIM`] each.
    pub dims: UVec3,
}

/// Mirrors WGSL `struct Grid` (wgsl/shared/grid.wgsl), 48 bytes (encase lays
/// it out: `cell` and `n_cells` fill the vec3s' fourth lanes).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct GridGpu {
    /// [`Grid::origin`].
    pub origin: Vec3,
    /// [`Grid::cell`].
    pub cell: f32,
    /// [`Grid::dims`].
    pub dims: UVec3,
    /// [`Grid::n_cells`].
    pub n_cells: u32,
    /// [`Grid::inv_cell`].
    pub inv_cell: f32,
    /// The far corner ([`Grid::max_corner`]), so kernels clamp to the same
    /// bits; three scalars as in WGSL (a vec3 here would start a new 16 bytes).
    pub max_x: f32,
    /// See `max_x`.
    pub max_y: f32,
    /// See `max_x`.
    pub max_z: f32,
}

impl GridGpu {
    /// The far corner, `(max_x, max_y, max_z)`.
    pub fn max(&self) -> Vec3 {
        Vec3::new(self.max_x, self.max_y, self.max_z)
    }
}

/// Largest grid wisp accepts per axis; keeps cell indices and fixed-point
/// coordinates inside 32 bits.
pub const MAX_DIM: u32 = 1024;

impl Grid {
    /// A grid; dims must be 1..=1024 per axis and the cell size positive and finite.
    pub fn new(origin: Vec3, cell: f32, dims: UVec3) -> Result<Self> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(WispError::invalid("grid.cell", cell, "a positive finite size"));
        }
        if !origin.is_finite() {
            return Err(WispError::invalid("grid.origin", origin, "finite coordinates"));
        }
        if dims.min_element() == 0 || dims.max_element() > MAX_DIM {
            return Err(WispError::invalid("grid.dims", dims, "1 to 1024 cells per axis"));
        }
        Ok(Grid { origin, cell, dims })
    }

    /// A cube of `n`³ cells spanning [lo, lo + size]³.
    pub fn cube(lo: f32, size: f32, n: u32) -> Result<Self> {
        Grid::new(Vec3::splat(lo), size / n as f32, UVec3::splat(n))
    }

    /// Cells in all: the product of the dims.
    pub fn n_cells(&self) -> usize {
        (self.dims.x * self.dims.y * self.dims.z) as usize
    }

    /// Cells per domain unit, 1 / `cell`.
    pub fn inv_cell(&self) -> f32 {
        1.0 / self.cell
    }

    /// The grid as the kernels' uniform ([`GridGpu`]).
    pub fn gpu(&self) -> GridGpu {
        let max = self.max_corner();
        GridGpu {
            origin: self.origin,
            cell: self.cell,
            dims: self.dims,
            n_cells: self.n_cells() as u32,
            inv_cell: self.inv_cell(),
            max_x: max.x,
            max_y: max.y,
            max_z: max.z,
        }
    }

    /// The flat indices of the cells of the 3 × 3 × 3 block around `c` that
    /// lie in the grid, z slowest and x fastest: the order every binned
    /// gather walks its neighbour bins in (kernels and twins alike).
    pub fn around(&self, c: IVec3) -> impl Iterator<Item = usize> + '_ {
        (-1..=1).flat_map(move |dz| {
            (-1..=1).flat_map(move |dy| {
                (-1..=1).filter_map(move |dx| {
                    let q = c + IVec3::new(dx, dy, dz);
                    let inside = q.cmpge(IVec3::ZERO).all() && q.as_uvec3().cmplt(self.dims).all();
                    inside.then(|| self.index(q.as_uvec3()))
                })
            })
        })
    }

    /// The flat index of cell `c`: x fastest, z slowest.
    pub fn index(&self, c: UVec3) -> usize {
        (c.x + self.dims.x * (c.y + self.dims.y * c.z)) as usize
    }

    /// The cell at flat `index` (the inverse of [`Grid::index`]).
    pub fn coord(&self, index: usize) -> UVec3 {
        let i = index as u32;
        let x = i % self.dims.x;
        let yz = i / self.dims.x;
        UVec3::new(x, yz % self.dims.y, yz / self.dims.y)
    }

    /// The centre of cell `c`, in domain units.
    pub fn cell_centre(&self, c: UVec3) -> Vec3 {
        self.origin + (c.as_vec3() + Vec3::splat(0.5)) * self.cell
    }

    /// The highest corner: `origin + dims · cell`.
    pub fn max_corner(&self) -> Vec3 {
        self.origin + self.dims.as_vec3() * self.cell
    }

    /// Cell containing `p`, or `n_cells` when outside or not finite (WGSL `grid_cell_of`).
    pub fn cell_of(&self, p: Vec3) -> u32 {
        let n = self.n_cells() as u32;
        if !p.is_finite() {
            return n;
        }
        let u = (p - self.origin) * self.inv_cell();
        let lim = self.dims.as_vec3();
        if u.cmplt(Vec3::ZERO).any() || u.cmpge(lim).any() {
            return n;
        }
        let c = floor3(u).as_uvec3().min(self.dims - UVec3::ONE);
        self.index(c) as u32
    }

    /// Trilinear sample of cell-centred `values` at `p`; corners outside the
    /// grid contribute zero (WGSL `grid_trilinear` + `grid_corner_weight`).
    pub fn sample(&self, values: &[f32], p: Vec3) -> f32 {
        let inv = self.inv_cell();
        let u = (p - self.origin) * inv - Vec3::splat(0.5);
        let lim = self.dims.as_vec3();
        if !(p.is_finite() && u.cmpgt(Vec3::splat(-1.0)).all() && u.cmplt(lim).all()) {
            return 0.0;
        }
        let fl = floor3(u);
        let base = fl.as_ivec3();
        let f = u - fl;
        let mut acc = 0.0f32;
        for k in 0..8u32 {
            let o = glam::IVec3::new((k & 1) as i32, ((k >> 1) & 1) as i32, ((k >> 2) & 1) as i32);
            let c = base + o;
            if c.cmplt(glam::IVec3::ZERO).any() || c.as_uvec3().cmpge(self.dims).any() {
                continue;
            }
            let w = Vec3::select(o.cmpeq(glam::IVec3::ONE), f, Vec3::ONE - f);
            acc += w.x * w.y * w.z * values[self.index(c.as_uvec3())];
        }
        acc
    }
}

/// `f32::floor`, the same value for every f32 (the sign of a zero result
/// too). On x86-64 below SSE4.1 (the baseline target) `floor` is a libm call;
/// the CPU stages floor three coordinates per marker several times a frame.
#[inline(always)]
pub fn floor_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "x86_64", not(target_feature = "sse4.1")))]
    {
        // |x| ≥ 2^23, the infinities and NaN are their own floor.
        if x.is_nan() || x.abs() >= 8_388_608.0 {
            return x;
        }
        let t = x as i32 as f32;
        (if t > x { t - 1.0 } else { t }).copysign(x)
    }
    #[cfg(not(all(target_arch = "x86_64", not(target_feature = "sse4.1"))))]
    x.floor()
}

/// `f32::ceil` as [`floor_f32`] is `floor`.
#[inline(always)]
pub fn ceil_f32(x: f32) -> f32 {
    #[cfg(all(target_arch = "x86_64", not(target_feature = "sse4.1")))]
    {
        if x.is_nan() || x.abs() >= 8_388_608.0 {
            return x;
        }
        let t = x as i32 as f32;
        (if t < x { t + 1.0 } else { t }).copysign(x)
    }
    #[cfg(not(all(target_arch = "x86_64", not(target_feature = "sse4.1"))))]
    x.ceil()
}

/// `Vec3::floor` through [`floor_f32`].
#[inline(always)]
pub fn floor3(v: Vec3) -> Vec3 {
    Vec3::new(floor_f32(v.x), floor_f32(v.y), floor_f32(v.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same bits as `floor` and `ceil` for a stride through every f32,
    /// every float within 64 steps of the integers up to 300 and of the
    /// powers of two where the fast path hands over, and the specials.
    #[test]
    fn floor_and_ceil_are_the_libm_ones() {
        let check = |x: f32| {
            assert_eq!(floor_f32(x).to_bits(), x.floor().to_bits(), "floor {x:e}");
            assert_eq!(ceil_f32(x).to_bits(), x.ceil().to_bits(), "ceil {x:e}");
        };
        for b in (0..=u32::MAX).step_by(251) {
            check(f32::from_bits(b));
        }
        let mut near: Vec<f32> = (-300..=300).map(|k| k as f32).collect();
        near.extend([8_388_608.0f32, 16_777_216.0, 2_147_483_648.0, 0.5, 1.5]);
        for c in near {
            for s in [c, -c] {
                let b = s.to_bits();
                for d in 0..64 {
                    check(f32::from_bits(b.wrapping_add(d)));
                    check(f32::from_bits(b.wrapping_sub(d)));
                }
            }
        }
        for x in [
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            f32::MIN,
            f32::MAX,
            f32::MIN_POSITIVE,
        ] {
            check(x);
        }
    }

    #[test]
    fn index_and_coord_round_trip() {
        let g = Grid::new(Vec3::ZERO, 0.5, UVec3::new(3, 5, 7)).unwrap();
        for i in 0..g.n_cells() {
            assert_eq!(g.index(g.coord(i)), i);
        }
    }

    #[test]
    fn sample_reproduces_linear_fields_inside_and_is_zero_far_outside() {
        let g = Grid::cube(-1.0, 2.0, 8).unwrap();
        let f = |p: Vec3| 1.0 + 2.0 * p.x - 0.5 * p.y + 0.25 * p.z;
        let vals: Vec<f32> = (0..g.n_cells()).map(|i| f(g.cell_centre(g.coord(i)))).collect();
        for &p in &[Vec3::ZERO, Vec3::new(0.3, -0.2, 0.6), Vec3::splat(-0.7)] {
            assert!((g.sample(&vals, p) - f(p)).abs() < 1e-5, "{p}");
        }
        assert_eq!(g.sample(&vals, Vec3::splat(5.0)), 0.0);
        assert_eq!(g.sample(&vals, Vec3::new(f32::NAN, 0.0, 0.0)), 0.0);
        // At a cell centre the sample is the cell's value.
        let c = g.cell_centre(UVec3::new(2, 3, 4));
        assert!((g.sample(&vals, c) - vals[g.index(UVec3::new(2, 3, 4))]).abs() < 1e-6);
    }

    #[test]
    fn bad_grids_are_refused() {
        assert!(Grid::new(Vec3::ZERO, 0.0, UVec3::ONE).is_err());
        assert!(Grid::new(Vec3::ZERO, f32::NAN, UVec3::ONE).is_err());
        assert!(Grid::new(Vec3::ZERO, 1.0, UVec3::new(0, 1, 1)).is_err());
        assert!(Grid::new(Vec3::ZERO, 1.0, UVec3::new(2000, 1, 1)).is_err());
    }

    #[test]
    fn cell_of_edges() {
        let g = Grid::cube(0.0, 1.0, 4).unwrap();
        assert_eq!(g.cell_of(Vec3::splat(0.0)), 0);
        assert_eq!(g.cell_of(Vec3::splat(1.0)), 64);
        assert_eq!(g.cell_of(Vec3::splat(-1e-7)), 64);
        assert_eq!(g.cell_of(Vec3::splat(0.999_999)), 63);
    }
}
