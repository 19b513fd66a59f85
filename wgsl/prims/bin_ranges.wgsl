// Binning phase 3: from keys sorted by cell, each cell's range [start, end) of
// sorted positions, interleaved as ranges[2 * cell], ranges[2 * cell + 1].
// Empty cells keep the zeros the host cleared them to. Each slot has exactly
// one writer, so no atomics are needed. Twin: prims::binning::bin_ranges.
#include "shared/common.wgsl"

struct RangeParams {
    n: u32,
    n_cells: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: RangeParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> ranges: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= params.n) {
        return;
    }
    let k = keys[i];
    if (k >= params.n_cells) {
        return;
    }
    if (i == 0u || keys[i - 1u] != k) {
        ranges[2u * k] = i;
    }
    if (i + 1u == params.n || keys[i + 1u] != k) {
        ranges[2u * k + 1u] = i + 1u;
    }
}
