// Advection on the trilinearly sampled velocity grid, by the scene's
// integrator (the override INTEGRATOR, so each is a pipeline of its own):
// 0, the paper's second-order Adams-Bashforth, x += dt (3/2 u(x) - 1/2 u_prev),
// Euler on a particle's first step (position w = 0); 1, forward Euler,
// x += dt u(x); 2, the midpoint rule (RK2), x += dt u(x + dt/2 u(x)).
// A particle inside the grid stays inside it. Non-finite particles (not yet
// emitted) are left alone. Particles are bound in ranges, so the count is
// not limited by one binding. Used for markers (and vortices).
// The velocity grid is read through a 3-D texture (velocity_texture.wgsl
// fills it from the grid's buffer): textureLoad returns the texel's f32s
// exactly, and a CPU driver fetches a texel for all its lanes at once, where
// a storage-buffer load is a loop over them.
// Twin: sim::stages::advect::advect.
#include "shared/sim.wgsl"

override INTEGRATOR: u32 = 0u;

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> rp: RangeParams;
@group(0) @binding(2) var velocity: texture_3d<f32>;
@group(0) @binding(3) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> prev_vel: array<vec4<f32>>;

fn sample_velocity(g: Grid, p: vec3<f32>) -> vec3<f32> {
    let t = grid_trilinear(g, p);
    var u = vec3<f32>(0.0);
    for (var k = 0u; k < 8u; k++) {
        var c = 0u;
        let w = grid_corner_weight(g, t, k, &c);
        if (w != 0.0) {
            let o = vec3<i32>(i32(k & 1u), i32((k >> 1u) & 1u), i32((k >> 2u) & 1u));
            u += w * textureLoad(velocity, t.base + o, 0).xyz;
        }
    }
    return u;
}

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
    let u = sample_velocity(g, p.xyz);
    var step = u;
    if (INTEGRATOR == 0u && p.w != 0.0) {
        step = 1.5 * u - 0.5 * prev_vel[i].xyz;
    }
    if (INTEGRATOR == 2u) {
        step = sample_velocity(g, p.xyz + (0.5 * sim.dt) * u);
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
