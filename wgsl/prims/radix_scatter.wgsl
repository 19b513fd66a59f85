// Radix sort, pass phase 3: stable scatter of one piece of the keys into one
// output window (a piece of the destination: a kernel can bind only one).
// A block is walked in tiles of 256 keys, in order; within a tile each key's
// rank among equal digits comes from a shared bit matrix (one bit per thread
// per digit, set by atomicOr, which is order-independent) and popcounts of
// the bits before it. No subgroup operations, so it is portable and
// deterministic at any subgroup size.
//
// Across pieces: the keys of digit d from piece p go to the run
// [bases[d * n_pieces + p], bases[d * n_pieces + p + 1]) of the whole output
// (bases: the scanned digit totals, with the key count appended). A dispatch
// for window q ranks only digits whose run meets the window and writes only
// keys that land in it; a piece's run of one digit is at most a piece long,
// so it meets at most two windows and each key is ranked at most twice,
// whatever the keys. With one piece this is the plain single-window scatter.
// Twin: prims::sort::radix_scatter.
#include "shared/common.wgsl"
#include "shared/radix.wgsl"

const WG: u32 = 256u;
const WORDS: u32 = 8u; // WG / 32 bits per digit row

// false: sort keys only (the value bindings are then unused placeholders).
override WITH_VALUES: bool = true;

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> vals_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(5) var<storage, read> offsets: array<u32>;
@group(0) @binding(6) var<storage, read> bases: array<u32>;

var<workgroup> bits: array<atomic<u32>, 2048>; // [digit * WORDS + word]
var<workgroup> base: array<u32, WG>;
// 1 when this piece's keys of the digit land (partly) in the window.
var<workgroup> take: array<u32, WG>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    let e = lid * params.n_pieces + params.piece;
    let start = bases[e];
    let end = bases[e + 1u];
    take[lid] = select(0u, 1u, radix_run_meets_window(params, start, end));
    if (block < params.n_blocks) {
        let row = lid * params.n_blocks;
        // Within the piece's scanned segment only differences along a row
        // count (whatever came before the segment cancels).
        base[lid] = start + (offsets[row + block] - offsets[row]);
    }
    let word = lid / 32u;
    let bit = 1u << (lid % 32u);
    for (var t = 0u; t < BLOCK / WG; t++) {
        for (var w = 0u; w < WORDS; w++) {
            atomicStore(&bits[lid * WORDS + w], 0u);
        }
        workgroupBarrier();
        let i = block * BLOCK + t * WG + lid;
        var live = i < params.n;
        var k = 0u;
        var d = 0u;
        if (live) {
            k = keys_in[i];
            d = (k >> params.shift) & params.mask;
            live = take[d] != 0u;
        }
        if (live) {
            atomicOr(&bits[d * WORDS + word], bit);
        }
        workgroupBarrier();
        if (live) {
            var rank = countOneBits(atomicLoad(&bits[d * WORDS + word]) & (bit - 1u));
            for (var w = 0u; w < word; w++) {
                rank += countOneBits(atomicLoad(&bits[d * WORDS + w]));
            }
            let dst = base[d] + rank - params.out_first;
            if (dst < params.out_len) {
                keys_out[dst] = k;
                if (WITH_VALUES) {
                    vals_out[dst] = vals_in[i];
                }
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
