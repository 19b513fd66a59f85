// Radix sort, pass phase 1: per-block digit counts. hist is digit-major
// (hist[d * n_blocks + block]) so that one exclusive scan of it gives every
// block's first output slot for every digit. Twin: prims::sort::radix_histogram.
#include "shared/common.wgsl"

const WG: u32 = 256u;
const BLOCK: u32 = 4096u;

struct RadixParams {
    n: u32,
    shift: u32,
    n_blocks: u32,
    // Digit mask: 0xff, or fewer bits on a last pass of a shorter key.
    mask: u32,
}

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;

var<workgroup> counts: array<atomic<u32>, WG>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    atomicStore(&counts[lid], 0u);
    workgroupBarrier();
    for (var j = 0u; j < BLOCK / WG; j++) {
        let i = block * BLOCK + j * WG + lid;
        if (i < params.n) {
            let d = (keys[i] >> params.shift) & params.mask;
            atomicAdd(&counts[d], 1u);
        }
    }
    workgroupBarrier();
    if (block < params.n_blocks) {
        hist[lid * params.n_blocks + block] = atomicLoad(&counts[lid]);
    }
}
