// Radix sort, pass phase 3 ranked serially: the same stable scatter as
// radix_scatter.wgsl (the same bindings, parameters and output, bit for bit)
// for adapters that run invocations as the SIMD lanes of a CPU core
// (lavapipe, WARP, SwiftShader). There, ranking one key per invocation costs
// cross-lane work on every key (ballots, shuffles, shared atomics, barriers);
// here each of the workgroup's 8 invocations walks its own run of 512 keys of
// the block in order, as a CPU counting sort walks its slice: count the run's
// digits into its own row of counters, turn the rows into first output slots
// (digit by digit, runs in block order, so the result stays stable), then
// walk the run again placing each key at its digit's next slot. Three
// barriers a block, no atomics, no subgroup operations: it runs anywhere,
// but on a real GPU a workgroup of 8 serial walkers wastes the machine, so
// the host picks it only for CPU adapters.
// Twin: prims::sort::radix_scatter.
#include "shared/common.wgsl"
#include "shared/radix.wgsl"

const WG: u32 = 8u;
const RUN: u32 = BLOCK / WG;
const BUCKETS: u32 = 256u;

// false: sort keys only (the value bindings are then unused placeholders).
override WITH_VALUES: bool = true;

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> vals_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(5) var<storage, read> offsets: array<u32>;
@group(0) @binding(6) var<storage, read> bases: array<u32>;

// Per run and digit: first the run's count of the digit, then its next slot.
var<workgroup> slot: array<u32, 2048>; // [run * BUCKETS + digit]
// 1 when this piece's keys of the digit land (partly) in the window.
var<workgroup> take: array<u32, BUCKETS>;

@compute @workgroup_size(8)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    for (var d = lid; d < BUCKETS; d += WG) {
        let e = d * params.n_pieces + params.piece;
        take[d] = select(0u, 1u, radix_run_meets_window(params, bases[e], bases[e + 1u]));
        for (var r = 0u; r < WG; r++) {
            slot[r * BUCKETS + d] = 0u;
        }
    }
    workgroupBarrier();

    let row = lid * BUCKETS;
    let first = block * BLOCK + lid * RUN;
    let last = min(first + RUN, params.n);
    for (var i = first; i < last; i++) {
        let d = (keys_in[i] >> params.shift) & params.mask;
        slot[row + d] += 1u;
    }
    workgroupBarrier();

    // Counts -> each run's first output slot per digit. Within the piece's
    // scanned segment only differences along a histogram row count.
    if (block < params.n_blocks) {
        for (var d = lid; d < BUCKETS; d += WG) {
            let h = d * params.n_blocks;
            var at = bases[d * params.n_pieces + params.piece] + (offsets[h + block] - offsets[h]);
            for (var r = 0u; r < WG; r++) {
                let c = slot[r * BUCKETS + d];
                slot[r * BUCKETS + d] = at;
                at += c;
            }
        }
    }
    workgroupBarrier();

    for (var i = first; i < last; i++) {
        let k = keys_in[i];
        let d = (k >> params.shift) & params.mask;
        if (take[d] != 0u) {
            let s = slot[row + d];
            slot[row + d] = s + 1u;
            let dst = s - params.out_first;
            if (dst < params.out_len) {
                keys_out[dst] = k;
                if (WITH_VALUES) {
                    vals_out[dst] = vals_in[i];
                }
            }
        }
    }
}
