// Vortex velocity onto the grid: u(x) += (omega x (x - x_i)) xi(|x - x_i|^2 / sigma^2),
// xi(s) = (1 - s)^2 for s < 1, at every cell centre within sigma. Everything
// is integer: positions and sigma in 1/256 cell, omega in 1/256, xi from an
// exact 64-bit product; sums in atomic<i32> do not depend on order, so the grid
// equals the twin's bit for bit. Bound: one vortex adds at most
// 0.2863 |omega| sigma (per component) and |omega_i| <= sqrt(3) max_magnitude,
// so capacity vortices stay below 2^31 at scale 2^vel_bits / cell; an add
// that would still overflow is counted (counters[2]). Twin: sim::stages::vortices::vortex_splat.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> vp: VortexParams;
@group(0) @binding(2) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read> vpos: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> vomega: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vgrid: array<atomic<i32>>;

fn add_checked(i: u32, c: i32) {
    if (c == 0) {
        return;
    }
    let old = atomicAdd(&vgrid[i], c);
    if ((c > 0 && old > 0x7fffffff - c) || (c < 0 && old < (-0x7fffffff - 1) - c)) {
        atomicAdd(&counters[2], 1u);
    }
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= min(atomicLoad(&counters[1]), vp.capacity)) {
        return;
    }
    let g = sim.grid;
    let p = vpos[i].xyz;
    let w = vomega[i];
    if (!wisp_is_finite3(p) || !wisp_is_finite3(w.xyz) || !wisp_is_finite(w.w)) {
        return;
    }
    let u = (p - g.origin) * (VQ * g.inv_cell);
    if (any(u < vec3<f32>(-1048576.0)) || any(u > vec3<f32>(1048576.0))) {
        return;
    }
    let qp = vec3<i32>(floor(u));
    let sq = min(u32(max(floor(w.w * (VQ * g.inv_cell)), 0.0)), MAX_SIGMA_Q);
    if (sq == 0u) {
        return;
    }
    let s2 = sq * sq;
    let inv = 0xffffffffu / s2;
    let wq = omega_q(vp, w.xyz);
    let sh = 36u - vp.vel_bits;
    let half = VQ_I / 2;
    let lo = max((qp - vec3<i32>(i32(sq)) - vec3<i32>(half)) >> vec3<u32>(8u), vec3<i32>(0));
    let hi = min(((qp + vec3<i32>(i32(sq)) - vec3<i32>(half)) >> vec3<u32>(8u)) + vec3<i32>(1), vec3<i32>(g.dims) - vec3<i32>(1));
    for (var cz = lo.z; cz <= hi.z; cz++) {
        for (var cy = lo.y; cy <= hi.y; cy++) {
            for (var cx = lo.x; cx <= hi.x; cx++) {
                let r = vec3<i32>(cx, cy, cz) * VQ_I + vec3<i32>(half) - qp;
                let d = vec3<u32>(abs(r));
                let r2 = d.x * d.x + d.y * d.y + d.z * d.z;
                if (r2 >= s2) {
                    continue;
                }
                let xi1 = mul_wide((s2 - r2) << 10u, inv).x;
                let xi = xi1 * xi1;
                // omega x r, in i32 (|omega_q| <= 2^16, |r| < 2^11: no overflow).
                let cr = vec3<i32>(wq.y * r.z - wq.z * r.y, wq.z * r.x - wq.x * r.z, wq.x * r.y - wq.y * r.x);
                let c = grid_index(g, vec3<u32>(u32(cx), u32(cy), u32(cz)));
                for (var a = 0u; a < 3u; a++) {
                    let m = i32(mul_shift(u32(abs(cr[a])), xi, sh));
                    add_checked(3u * c + a, select(m, -m, cr[a] < 0));
                }
            }
        }
    }
}
