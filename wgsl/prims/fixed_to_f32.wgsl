// Fixed-point grid to f32: out = in * 2^-s. Twin: prims::splat::fixed_to_f32.
#include "shared/common.wgsl"

struct FixedParams {
    n: u32,
    inv_scale: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: FixedParams;
@group(0) @binding(1) var<storage, read> fixed: array<i32>;
@group(0) @binding(2) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    out[i] = f32(fixed[i]) * params.inv_scale;
}
