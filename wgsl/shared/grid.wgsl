#include "shared/common.wgsl"
// Grid geometry shared by every grid kernel; twin of src/grid.rs (`GridGpu`).
// Values live at cell centres: cell (i, j, k) is centred at
// origin + (vec3(i, j, k) + 0.5) * cell.

struct Grid {
    origin: vec3<f32>,
    cell: f32,
    dims: vec3<u32>,
    n_cells: u32,
    // 1 / cell, computed on the host so kernels never divide (division is not
    // correctly rounded on every GPU; multiplication is).
    inv_cell: f32,
    // The far corner, origin + dims * cell, computed on the host (a kernel
    // might fuse it into one rounding; the twin would not).
    max_x: f32,
    max_y: f32,
    max_z: f32,
}

fn grid_max(g: Grid) -> vec3<f32> {
    return vec3<f32>(g.max_x, g.max_y, g.max_z);
}

fn grid_index(g: Grid, c: vec3<u32>) -> u32 {
    return c.x + g.dims.x * (c.y + g.dims.y * c.z);
}

fn grid_coord(g: Grid, index: u32) -> vec3<u32> {
    let x = index % g.dims.x;
    let yz = index / g.dims.x;
    return vec3<u32>(x, yz % g.dims.y, yz / g.dims.y);
}

fn grid_cell_centre(g: Grid, c: vec3<u32>) -> vec3<f32> {
    return g.origin + (vec3<f32>(c) + vec3<f32>(0.5)) * g.cell;
}

fn grid_in(g: Grid, c: vec3<i32>) -> bool {
    return all(c >= vec3<i32>(0)) && all(vec3<u32>(c) < g.dims);
}

// Cell containing p, or n_cells when p is outside the grid or not finite.
// (p - origin) * inv_cell: a subtraction then a product, which no compiler can
// fuse, so the cell is the same bit for bit on every backend and the CPU twin.
fn grid_cell_of(g: Grid, p: vec3<f32>) -> u32 {
    if (!wisp_is_finite3(p)) {
        return g.n_cells;
    }
    let u = (p - g.origin) * g.inv_cell;
    let lim = vec3<f32>(g.dims);
    if (any(u < vec3<f32>(0.0)) || any(u >= lim)) {
        return g.n_cells;
    }
    let c = min(vec3<u32>(floor(u)), g.dims - vec3<u32>(1u));
    return grid_index(g, c);
}

// Trilinear interpolation of cell-centred values: the lower corner cell and
// the fractional offset from it. Corners outside the grid contribute zero, so
// the field falls to zero within half a cell outside the box.
struct Trilinear {
    base: vec3<i32>,
    f: vec3<f32>,
    valid: bool,
}

fn grid_trilinear(g: Grid, p: vec3<f32>) -> Trilinear {
    var t: Trilinear;
    let u = (p - g.origin) * g.inv_cell - vec3<f32>(0.5);
    let lim = vec3<f32>(g.dims);
    // Beyond a cell outside the box (or not finite): every corner is outside.
    t.valid = wisp_is_finite3(p) && all(u > vec3<f32>(-1.0)) && all(u < lim);
    if (!t.valid) {
        t.base = vec3<i32>(0);
        t.f = vec3<f32>(0.0);
        return t;
    }
    let fl = floor(u);
    t.base = vec3<i32>(fl);
    t.f = u - fl;
    return t;
}

// Weight of corner k (bit 0: +x, bit 1: +y, bit 2: +z); zero outside the grid.
fn grid_corner_weight(g: Grid, t: Trilinear, k: u32, cell: ptr<function, u32>) -> f32 {
    let o = vec3<i32>(i32(k & 1u), i32((k >> 1u) & 1u), i32((k >> 2u) & 1u));
    let c = t.base + o;
    if (!t.valid || !grid_in(g, c)) {
        *cell = 0u;
        return 0.0;
    }
    *cell = grid_index(g, vec3<u32>(c));
    let w = select(vec3<f32>(1.0) - t.f, t.f, o == vec3<i32>(1));
    return w.x * w.y * w.z;
}
