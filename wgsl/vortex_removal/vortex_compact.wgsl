// Vortex removal, step 2: kept vortices move to their exclusive-scan slot, in
// order (a deterministic compaction); slots past the new count become NaN so
// every kernel skips them. Keep flags are read back from the scan: vortex i
// was kept when its offset is below the next one (or the total, for the last).
// Twin: sim::stages::vortex_removal::vortex_compact.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> vp: VortexParams;
@group(0) @binding(1) var<storage, read> offsets: array<u32>;
@group(0) @binding(2) var<storage, read> total: array<u32>;
@group(0) @binding(3) var<storage, read> vpos: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> vomega: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vprev: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> out_pos: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> out_omega: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> out_prev: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let n = vp.capacity;
    if (i >= n) {
        return;
    }
    let next = select(total[0], offsets[i + 1u], i + 1u < n);
    if (offsets[i] < next) {
        let d = offsets[i];
        out_pos[d] = vpos[i];
        out_omega[d] = vomega[i];
        out_prev[d] = vprev[i];
    }
    if (i >= total[0]) {
        let nan = bitcast<f32>(0x7fc00000u);
        out_pos[i] = vec4<f32>(nan);
        out_omega[i] = vec4<f32>(0.0);
        out_prev[i] = vec4<f32>(0.0);
    }
}
