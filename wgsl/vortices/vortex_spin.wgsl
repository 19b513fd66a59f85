// Spinning: w <- w + dt J(u) w, J the Jacobian of the combined velocity by
// central differences of the trilinear field (one cell either side), then
// rescaled to the old magnitude. Then |w| is clamped to max_magnitude (counted
// in counters[3]); a non-finite w becomes zero, so the vortex fades out.
// Twin: sim::stages::vortices::vortex_spin.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> vp: VortexParams;
@group(0) @binding(2) var<storage, read_write> counters: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read> combined: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> vpos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> vomega: array<vec4<f32>>;

fn sample_u(g: Grid, p: vec3<f32>) -> vec3<f32> {
    let t = grid_trilinear(g, p);
    var u = vec3<f32>(0.0);
    for (var k = 0u; k < 8u; k++) {
        var c = 0u;
        let w = grid_corner_weight(g, t, k, &c);
        if (w != 0.0) {
            u += w * combined[c].xyz;
        }
    }
    return u;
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
    let v = vomega[i];
    var w = v.xyz;
    let m0 = length(w);
    if (vp.spinning != 0u && m0 > 0.0 && wisp_is_finite3(p)) {
        let h = g.cell;
        let jx = (sample_u(g, p + vec3<f32>(h, 0.0, 0.0)) - sample_u(g, p - vec3<f32>(h, 0.0, 0.0))) / (2.0 * h);
        let jy = (sample_u(g, p + vec3<f32>(0.0, h, 0.0)) - sample_u(g, p - vec3<f32>(0.0, h, 0.0))) / (2.0 * h);
        let jz = (sample_u(g, p + vec3<f32>(0.0, 0.0, h)) - sample_u(g, p - vec3<f32>(0.0, 0.0, h))) / (2.0 * h);
        // J w = (du/dx) w.x + (du/dy) w.y + (du/dz) w.z.
        let w1 = w + sim.dt * (jx * w.x + jy * w.y + jz * w.z);
        let m1 = length(w1);
        if (m1 > 0.0 && wisp_is_finite(m1)) {
            w = w1 * (m0 / m1);
        }
    }
    if (!wisp_is_finite3(w)) {
        w = vec3<f32>(0.0);
    }
    let m = length(w);
    if (m > vp.max_magnitude) {
        w = w * (vp.max_magnitude / m);
        atomicAdd(&counters[3], 1u);
    }
    vomega[i] = vec4<f32>(w, v.w);
}
