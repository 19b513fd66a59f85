// Cloud-in-cell splat of particles into a fixed-point grid of atomic<i32>.
// Twin: prims::splat::splat.
//
// Exactness: the position is turned into a fixed-point grid coordinate with
// FRAC_BITS fractional bits by one subtraction and one product (which no
// compiler can fuse), then every weight is an integer. Integer atomic sums do not
// depend on order, so the GPU grid equals the twin's bit for bit.
//
// Bound: each particle adds at most 2^s to any cell (s = 30 - shift), so a grid
// splatted from at most N particles with N * 2^s <= 2^31 - 1 cannot overflow.
// An add that would pass i32::MAX is counted in status[0] instead of wrapping silently.
#include "shared/grid.wgsl"

const FRAC_BITS: u32 = 10u;
const ONE: i32 = 1024;

struct SplatParams {
    grid: Grid,
    n: u32,
    // Right shift taking a 30-bit weight product to the grid's scale 2^s.
    shift: u32,
    // Rounding offset for that shift (2^(shift-1), or 0).
    half: u32,
    // 2^FRAC_BITS / cell.
    qscale: f32,
}

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> grid: array<atomic<i32>>;
// [0]: adds that overflowed, [1]: particles skipped for a non-finite position.
@group(0) @binding(3) var<storage, read_write> status: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    let g = params.grid;
    let p = points[i].xyz;
    if (!wisp_is_finite3(p)) {
        atomicAdd(&status[1], 1u);
        return;
    }
    let u = (p - g.origin) * params.qscale;
    // More than a cell outside: no corner is inside; also keeps i32() in range.
    let lim = vec3<f32>(g.dims) * f32(ONE) + f32(ONE);
    if (any(u <= vec3<f32>(-f32(ONE))) || any(u >= lim)) {
        return;
    }
    // Fixed-point coordinate relative to cell centres.
    let q = vec3<i32>(floor(u)) - vec3<i32>(ONE / 2);
    let base = q >> vec3<u32>(FRAC_BITS);
    let f = q & vec3<i32>(ONE - 1);
    for (var k = 0u; k < 8u; k++) {
        let o = vec3<i32>(i32(k & 1u), i32((k >> 1u) & 1u), i32((k >> 2u) & 1u));
        let c = base + o;
        if (!grid_in(g, c)) {
            continue;
        }
        let w = vec3<u32>(select(vec3<i32>(ONE) - f, f, o == vec3<i32>(1)));
        let contrib = (w.x * w.y * w.z + params.half) >> params.shift;
        if (contrib == 0u) {
            continue;
        }
        let old = atomicAdd(&grid[grid_index(g, vec3<u32>(c))], i32(contrib));
        if (old < 0 || old > 0x7fffffff - i32(contrib)) {
            atomicAdd(&status[0], 1u);
        }
    }
}
