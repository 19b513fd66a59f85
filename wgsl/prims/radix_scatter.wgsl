// Radix sort, pass phase 3: stable scatter. A block is walked in tiles of 256
// keys, in order; within a tile each key's rank among equal digits comes from a
// shared bit matrix (one bit per thread per digit, set by atomicOr, which is
// order-independent) and popcounts of the bits before it. No subgroup
// operations, so it is portable and deterministic at any subgroup size.
// Twin: prims::sort::radix_scatter.
#include "shared/common.wgsl"

const WG: u32 = 256u;
const BLOCK: u32 = 4096u;
const WORDS: u32 = 8u; // WG / 32 bits per digit row

// false: sort keys only (the value bindings are then unused placeholders).
override WITH_VALUES: bool = true;

struct RadixParams {
    n: u32,
    shift: u32,
    n_blocks: u32,
    mask: u32,
}

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> vals_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(5) var<storage, read> offsets: array<u32>;

var<workgroup> bits: array<atomic<u32>, 2048>; // [digit * WORDS + word]
var<workgroup> base: array<u32, WG>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    if (block < params.n_blocks) {
        base[lid] = offsets[lid * params.n_blocks + block];
    }
    let word = lid / 32u;
    let bit = 1u << (lid % 32u);
    for (var t = 0u; t < BLOCK / WG; t++) {
        for (var w = 0u; w < WORDS; w++) {
            atomicStore(&bits[lid * WORDS + w], 0u);
        }
        workgroupBarrier();
        let i = block * BLOCK + t * WG + lid;
        let valid = i < params.n;
        var k = 0u;
        var d = 0u;
        if (valid) {
            k = keys_in[i];
            d = (k >> params.shift) & params.mask;
            atomicOr(&bits[d * WORDS + word], bit);
        }
        workgroupBarrier();
        if (valid) {
            var rank = countOneBits(atomicLoad(&bits[d * WORDS + word]) & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&bits[d * WORDS + w]));
            }
            let dst = base[d] + rank;
            keys_out[dst] = k;
            if (WITH_VALUES) {
                vals_out[dst] = vals_in[i];
            }
        }
        // Thread `lid` owns digit `lid`: advance its running offset by the
        // tile's count once every thread has read the old one.
        var cnt = 0u;
        for (var w = 0u; w < WORDS; w++) {
            cnt += countOneBits(atomicLoad(&bits[lid * WORDS + w]));
        }
        workgroupBarrier();
        base[lid] += cnt;
    }
}
