// Control velocity on the grid by Shepard interpolation, as a gather: each
// cell centre reads the control particles binned in the 3x3x3 bins around it
// (bins are at least r_v wide), copied into bin order by bin_gather.wgsl.
// w = (r_v^2 - d^2)^3 inside r_v; zero velocity where no particle reaches.
//
// Work is split by bin, not by cell: eight invocations take one piece of
// a bin, eight cells each, the cells being those whose centres fall in the
// bin (a box of cells: a cell's bin coordinate along an axis depends on
// that axis alone and never decreases along it), 64 a round. A bin has
// `shepard_pieces` pieces (enough for the largest bin's rounds, so wide
// bins still spread over many workgroups); piece p takes rounds p,
// p + pieces, ... so every cell is written whatever the bins hold. Each particle is then loaded once for eight cells, and
// the eight invocations of a bin walk the same particles in step (uniform
// loop bounds), where one cell per invocation in index order put neighbours
// in different bins: divergent loops of scattered loads, which a CPU-hosted
// driver pays for in full (lavapipe 344 -> 78 ms at sphere-turbulent). Each
// cell's sum is still the twin's term by term, in the twin's order: a
// particle outside r_v adds a selected +0, which leaves a sum that is never
// -0 unchanged.
// Twin: sim::stages::control_velocity::shepard.
#include "shared/sim.wgsl"

// Invocations per piece of a bin, and cells per invocation (two blocks of
// four).
const PER_BIN: u32 = 8u;
const CELLS: u32 = 8u;

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> ranges: array<u32>;
@group(0) @binding(2) var<storage, read> sorted_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> sorted_vel: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> velocity: array<vec4<f32>>;

// The bin coordinate along `axis` of cell coordinate `c`: the twin's
// clamp(floor((centre - bins.origin) / bin width)) on one axis.
fn cell_bin(axis: u32, c: u32) -> u32 {
    let g = sim.grid;
    let b = sim.bins;
    let x = g.origin[axis] + (f32(c) + 0.5) * g.cell;
    return u32(clamp(floor((x - b.origin[axis]) * b.inv_cell), 0.0, f32(b.dims[axis] - 1u)));
}

// The first cell coordinate along `axis` whose bin coordinate is at least k
// (the grid's size there when there is none).
fn first_cell(axis: u32, k: u32) -> u32 {
    var lo = 0u;
    var hi = sim.grid.dims[axis];
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (cell_bin(axis, mid) < k) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo;
}

// Four cell centres, by coordinate.
struct Four {
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
}

// Four cells' sums: Σw and Σw·v by component.
struct Sums {
    w: vec4<f32>,
    vx: vec4<f32>,
    vy: vec4<f32>,
    vz: vec4<f32>,
}

fn add_particle(s: ptr<function, Sums>, c: Four, p: vec4<f32>, v: vec4<f32>, r2: f32) {
    let ex = c.x - p.x;
    let ey = c.y - p.y;
    let ez = c.z - p.z;
    // The twin's dot product: (x² + y²) + z².
    let d2 = ex * ex + ey * ey + ez * ez;
    let inside = d2 < vec4<f32>(r2);
    let a = r2 - d2;
    let zero = vec4<f32>(0.0);
    let w = select(zero, a * a * a, inside);
    (*s).w += w;
    (*s).vx += select(zero, w * v.x, inside);
    (*s).vy += select(zero, w * v.y, inside);
    (*s).vz += select(zero, w * v.z, inside);
}

fn write_cell(c: vec3<u32>, sw: f32, sv: vec3<f32>) {
    var u = vec3<f32>(0.0);
    if (sw > 0.0) {
        u = sv / sw;
    }
    velocity[grid_index(sim.grid, c)] = vec4<f32>(u, 0.0);
}

// Pieces per bin: rounds of 64 cells in a bin of at most `per` cells a side,
// per = the most grid cells a bin spans along an axis, plus one. Integers
// only, so the host's dispatch (control_velocity::shepard_pieces) agrees.
fn shepard_pieces() -> u32 {
    let g = sim.grid.dims;
    let b = sim.bins.dims;
    let a = (g + b - vec3<u32>(1u)) / b;
    let per = max(a.x, max(a.y, a.z)) + 1u;
    return (per * per * per + PER_BIN * CELLS - 1u) / (PER_BIN * CELLS);
}

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let g = sim.grid;
    let b = sim.bins;
    let pieces = shepard_pieces();
    let group = wisp_workgroup_index(wid, nwg) * (64u / PER_BIN) + lid / PER_BIN;
    let bin = group / pieces;
    if (bin >= b.n_cells) {
        return;
    }
    let t = lid % PER_BIN;
    let bc = grid_coord(b, bin);
    let lo = vec3<u32>(first_cell(0u, bc.x), first_cell(1u, bc.y), first_cell(2u, bc.z));
    let hi = vec3<u32>(first_cell(0u, bc.x + 1u), first_cell(1u, bc.y + 1u), first_cell(2u, bc.z + 1u));
    let ext = hi - lo;
    let m = ext.x * ext.y * ext.z;
    let r2 = sim.velocity_radius * sim.velocity_radius;
    for (var first = (group % pieces) * PER_BIN * CELLS; first < m; first += pieces * PER_BIN * CELLS) {
        let k0 = first + t * CELLS;
        if (k0 >= m) {
            break;
        }
        // This invocation's cells k0 .. k0 + 7 of the bin's box (past its
        // end: repeats of the last, computed and not written).
        var cs: array<vec3<u32>, CELLS>;
        var lo4: Four;
        var hi4: Four;
        for (var j = 0u; j < CELLS; j++) {
            let k = min(k0 + j, m - 1u);
            let c = lo + vec3<u32>(k % ext.x, (k / ext.x) % ext.y, k / (ext.x * ext.y));
            cs[j] = c;
            let x = grid_cell_centre(g, c);
            if (j < 4u) {
                lo4.x[j] = x.x;
                lo4.y[j] = x.y;
                lo4.z[j] = x.z;
            } else {
                hi4.x[j - 4u] = x.x;
                hi4.y[j - 4u] = x.y;
                hi4.z[j - 4u] = x.z;
            }
        }
        var slo = Sums(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        var shi = slo;
        for (var dz = -1; dz <= 1; dz++) {
            for (var dy = -1; dy <= 1; dy++) {
                for (var dx = -1; dx <= 1; dx++) {
                    let q = vec3<i32>(bc) + vec3<i32>(dx, dy, dz);
                    if (!grid_in(b, q)) {
                        continue;
                    }
                    let qi = grid_index(b, vec3<u32>(q));
                    for (var s = ranges[2u * qi]; s < ranges[2u * qi + 1u]; s++) {
                        let p = sorted_pos[s];
                        let v = sorted_vel[s];
                        add_particle(&slo, lo4, p, v, r2);
                        add_particle(&shi, hi4, p, v, r2);
                    }
                }
            }
        }
        for (var j = 0u; j < 4u; j++) {
            if (k0 + j < m) {
                write_cell(cs[j], slo.w[j], vec3<f32>(slo.vx[j], slo.vy[j], slo.vz[j]));
            }
            if (k0 + 4u + j < m) {
                write_cell(cs[4u + j], shi.w[j], vec3<f32>(shi.vx[j], shi.vy[j], shi.vz[j]));
            }
        }
    }
}
