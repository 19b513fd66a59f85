// Particle strength exchange over binned neighbours, Jacobi form (reads the
// old vorticities, writes new ones, so order does not matter):
// w_i += u * sum_j d_ij (s_j^3 w_j - s_i^3 w_i), d_ij = saturate(1 - |p_i - p_j| / d_max).
// Twin: sim::stages::vortices::vortex_pse.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> vp: VortexParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ranges: array<u32>;
@group(0) @binding(3) var<storage, read> order: array<u32>;
@group(0) @binding(4) var<storage, read> vpos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vomega: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> vomega_out: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= vp.capacity) {
        return;
    }
    let wi = vomega[i];
    if (i >= counters[1]) {
        vomega_out[i] = wi;
        return;
    }
    let p = vpos[i].xyz;
    let b = vp.bins;
    let bc = vec3<i32>(clamp(floor((p - b.origin) * b.inv_cell), vec3<f32>(0.0), vec3<f32>(b.dims - vec3<u32>(1u))));
    let si3 = wi.w * wi.w * wi.w;
    var dw = vec3<f32>(0.0);
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let q = bc + vec3<i32>(dx, dy, dz);
                if (!grid_in(b, q)) {
                    continue;
                }
                let bi = grid_index(b, vec3<u32>(q));
                for (var s = ranges[2u * bi]; s < ranges[2u * bi + 1u]; s++) {
                    let j = order[s];
                    if (j == i) {
                        continue;
                    }
                    let wj = vomega[j];
                    let d = saturate(1.0 - length(vpos[j].xyz - p) / vp.pse_distance);
                    if (d > 0.0) {
                        dw += d * (wj.w * wj.w * wj.w * wj.xyz - si3 * wi.xyz);
                    }
                }
            }
        }
    }
    vomega_out[i] = vec4<f32>(wi.xyz + vp.pse_strength * dw, wi.w);
}
