// Radix sort, pass phase 3 with subgroup ranking: the same stable scatter as
// radix_scatter.wgsl (the same bindings, parameters and output, bit for bit),
// for adapters whose subgroups have at least 8 invocations (the host checks;
// lavapipe's have 8, NVIDIA's 32, AMD's 32 or 64).
//
// The portable kernel ranks each tile of 256 keys through a shared bit matrix:
// about 25 workgroup atomics per key and 3 barriers per tile. Here each
// subgroup owns one contiguous chunk of the block and walks it in steps of one
// key per invocation, in order. A key's equal-digit peers within a step come
// from 8 ballots (one per digit bit); the lowest peer, the step's leader for
// that digit, bumps the subgroup's running count of the digit, and the
// others read the old count from it by a shuffle. Three barriers a block:
// after clearing, after counting each subgroup's digits (order-free atomic
// adds), after turning the counts into each subgroup's first output slot per
// digit (subgroups in chunk order, so the result stays stable).
//
// Within a subgroup, successive steps' leaders for one digit may be different
// invocations; the step's shuffle, which needs the previous leader's atomic
// result, orders their updates of that counter (each is one atomic add).
//
// The workgroup has 64 invocations, so at most 8 subgroups of 8 or more; a
// subgroup wider than the workgroup (128 on some mobile parts) holds all 64,
// which is why steps count the active invocations rather than trust
// subgroup_size. Twin: prims::sort::radix_scatter.
#include "shared/common.wgsl"

const WG: u32 = 64u;
const BLOCK: u32 = 4096u;
const BUCKETS: u32 = 256u;
// WG / the smallest subgroup the host allows.
const MAX_SUBGROUPS: u32 = 8u;

// false: sort keys only (the value bindings are then unused placeholders).
override WITH_VALUES: bool = true;

struct RadixParams {
    n: u32,
    shift: u32,
    n_blocks: u32,
    mask: u32,
    piece: u32,
    n_pieces: u32,
    out_first: u32,
    out_len: u32,
}

@group(0) @binding(0) var<uniform> params: RadixParams;
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> vals_in: array<u32>;
@group(0) @binding(3) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(5) var<storage, read> offsets: array<u32>;
@group(0) @binding(6) var<storage, read> bases: array<u32>;

// Per subgroup and digit: first the count of its keys, then its running slot.
var<workgroup> run: array<atomic<u32>, 2048>; // [subgroup * BUCKETS + digit]
// 1 when this piece's keys of the digit land (partly) in the window.
var<workgroup> take: array<u32, BUCKETS>;

// Ballot bits of the invocations below `lane`.
fn lanes_below(lane: u32) -> vec4<u32> {
    var m = vec4<u32>(0u);
    for (var c = 0u; c < 4u; c++) {
        let lo = c * 32u;
        if (lane >= lo + 32u) {
            m[c] = 0xffffffffu;
        } else if (lane > lo) {
            m[c] = (1u << (lane - lo)) - 1u;
        }
    }
    return m;
}

fn count4(v: vec4<u32>) -> u32 {
    let c = countOneBits(v);
    return c.x + c.y + c.z + c.w;
}

// The lowest set ballot bit (an invocation id); 0 for none.
fn lowest4(v: vec4<u32>) -> u32 {
    if (v.x != 0u) {
        return firstTrailingBit(v.x);
    }
    if (v.y != 0u) {
        return 32u + firstTrailingBit(v.y);
    }
    if (v.z != 0u) {
        return 64u + firstTrailingBit(v.z);
    }
    if (v.w != 0u) {
        return 96u + firstTrailingBit(v.w);
    }
    return 0u;
}

// The invocations of this subgroup whose key has digit `d` (live ones only).
fn peers_of(d: u32, live: bool) -> vec4<u32> {
    var p = subgroupBallot(live);
    for (var b = 0u; b < 8u; b++) {
        if (((params.mask >> b) & 1u) != 0u) {
            let one = ((d >> b) & 1u) != 0u;
            let m = subgroupBallot(one);
            p &= select(~m, m, one);
        }
    }
    return p;
}

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32,
        @builtin(subgroup_invocation_id) lane: u32,
        @builtin(subgroup_id) sg: u32,
        @builtin(num_subgroups) nsg: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    for (var j = 0u; j < BUCKETS / WG; j++) {
        let d = lid + j * WG;
        let e = d * params.n_pieces + params.piece;
        let start = bases[e];
        let end = bases[e + 1u];
        take[d] = select(0u, 1u, start < end && start < params.out_first + params.out_len && end > params.out_first);
        for (var s = 0u; s < MAX_SUBGROUPS; s++) {
            atomicStore(&run[s * BUCKETS + d], 0u);
        }
    }
    workgroupBarrier();

    let below = lanes_below(lane);
    let in_sg = subgroupBallot(true);
    let width = count4(in_sg);
    let me = count4(in_sg & below);
    let chunk = (BLOCK + nsg - 1u) / nsg;
    let first = block * BLOCK + min(sg * chunk, BLOCK);
    let last = min(min(first + chunk, block * BLOCK + BLOCK), params.n);
    let steps = (chunk + width - 1u) / width;

    // This subgroup's keys per digit.
    for (var t = 0u; t < steps; t++) {
        let i = first + t * width + me;
        let live = i < last;
        var d = 0u;
        if (live) {
            d = (keys_in[i] >> params.shift) & params.mask;
        }
        let peers = peers_of(d, live);
        if (live && count4(peers & below) == 0u) {
            atomicAdd(&run[sg * BUCKETS + d], count4(peers));
        }
    }
    workgroupBarrier();

    // Counts → each subgroup's first output slot per digit. Within the
    // piece's scanned segment only differences along a row count.
    if (block < params.n_blocks) {
        for (var j = 0u; j < BUCKETS / WG; j++) {
            let d = lid + j * WG;
            let row = d * params.n_blocks;
            var at = bases[d * params.n_pieces + params.piece] + (offsets[row + block] - offsets[row]);
            for (var s = 0u; s < min(nsg, MAX_SUBGROUPS); s++) {
                let c = atomicLoad(&run[s * BUCKETS + d]);
                atomicStore(&run[s * BUCKETS + d], at);
                at += c;
            }
        }
    }
    workgroupBarrier();

    for (var t = 0u; t < steps; t++) {
        let i = first + t * width + me;
        let live = i < last;
        var k = 0u;
        var d = 0u;
        if (live) {
            k = keys_in[i];
            d = (k >> params.shift) & params.mask;
        }
        let peers = peers_of(d, live);
        let leader = lowest4(peers);
        var slot = 0u;
        if (live && leader == lane) {
            slot = atomicAdd(&run[sg * BUCKETS + d], count4(peers));
        }
        slot = subgroupShuffle(slot, select(lane, leader, live));
        if (live && take[d] != 0u) {
            let dst = slot + count4(peers & below) - params.out_first;
            if (dst < params.out_len) {
                keys_out[dst] = k;
                if (WITH_VALUES) {
                    vals_out[dst] = vals_in[i];
                }
            }
        }
    }
}
