// f32 values to order-preserving u32 sort keys (descending: bits inverted, for
// back-to-front order). Twin: prims::sort::float_keys.
#include "shared/common.wgsl"
#include "shared/float_key.wgsl"

struct FloatKeyParams {
    n: u32,
    descending: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: FloatKeyParams;
@group(0) @binding(1) var<storage, read> values: array<f32>;
@group(0) @binding(2) var<storage, read_write> keys: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    let k = wisp_float_to_key(values[i]);
    keys[i] = select(k, ~k, params.descending != 0u);
}
