// Second-order Adams-Bashforth advection on the trilinearly sampled velocity
// grid: x += dt (3/2 u(x) - 1/2 u_prev), Euler on a particle's first step
// (position w = 0); a particle inside the grid stays inside it. Non-finite particles
// (not yet emitted) are left alone. Particles are bound in ranges, so the
// count is not limited by one binding. Used for markers (and vortices).
// Twin: sim::stages::advect::advect.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> rp: RangeParams;
@group(0) @binding(2) var<storage, read> velocity: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> prev_vel: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= rp.len) {
        return;
    }
    let p = positions[i];
    if (!wisp_is_finite3(p.xyz)) {
        return;
    }
    let g = sim.grid;
    let t = grid_trilinear(g, p.xyz);
    var u = vec3<f32>(0.0);
    for (var k = 0u; k < 8u; k++) {
        var c = 0u;
        let w = grid_corner_weight(g, t, k, &c);
        if (w != 0.0) {
            u += w * velocity[c].xyz;
        }
    }
    var step = u;
    if (p.w != 0.0) {
        step = 1.5 * u - 0.5 * prev_vel[i].xyz;
    }
    // A particle inside the grid stops at its boundary instead of leaving it
    // (outside, the velocity is zero and it would stay there until redistributed).
    var q = p.xyz + sim.dt * step;
    let hi = grid_max(g);
    if (all(p.xyz >= g.origin) && all(p.xyz <= hi)) {
        q = clamp(q, g.origin, hi);
    }
    positions[i] = vec4<f32>(q, 1.0);
    prev_vel[i] = vec4<f32>(u, 0.0);
}
