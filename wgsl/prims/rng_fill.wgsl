// Test kernel: the shared hash over a range of counters, so Rust and WGSL can
// be compared bit for bit. Twin: prims::testing::rng_fill.
#include "shared/common.wgsl"
#include "shared/rng.wgsl"

struct RngParams {
    seed: u32,
    n: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: RngParams;
@group(0) @binding(1) var<storage, read_write> hashes: array<u32>;
@group(0) @binding(2) var<storage, read_write> nexts: array<u32>;
@group(0) @binding(3) var<storage, read_write> unit: array<f32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    // Every component of the counter varies across the range.
    let h = wisp_hash(params.seed + (i >> 20u), i >> 12u, i & 15u, i * 0x9e3779b1u);
    hashes[i] = h;
    nexts[i] = wisp_next(h, i & 7u);
    unit[i] = wisp_u01(h);
}
