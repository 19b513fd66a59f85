// Radix sort, pass phase 1: per-block digit counts of one piece of the keys.
// The piece's histogram segment is digit-major (hist[d * n_blocks + block]);
// the segments of all pieces are scanned as one sequence, and only
// differences within a segment's digit row are used, so padding between
// segments never matters. Each piece's digit totals are added into
// totals[d * n_pieces + piece] (integer atomics: order-free), whose scan
// gives every (digit, piece) its first output slot: the pieces sort as one
// sequence. Twin: prims::sort::radix_histogram.
#include "shared/common.wgsl"
#include "shared/radix.wgsl"

const WG: u32 = 256u;

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> hist: array<u32>;
@group(0) @binding(3) var<storage, read_write> totals: array<atomic<u32>>;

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
        let c = atomicLoad(&counts[lid]);
        hist[lid * params.n_blocks + block] = c;
        if (c != 0u) {
            atomicAdd(&totals[lid * params.n_pieces + params.piece], c);
        }
    }
}
