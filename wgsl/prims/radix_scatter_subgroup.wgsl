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
// others read the old count from it by a shuffle. Four barriers a block:
// after clearing, after the subgroups number themselves, after counting each
// subgroup's digits (order-free atomic adds), after turning the counts into
// each subgroup's first output slot per digit (subgroups in chunk order, so
// the result stays stable).
//
// An assumption, not a guarantee of the memory model: within a subgroup,
// successive steps' leaders for one digit may be different invocations, and
// their atomic adds on that digit's counter must land in step order. WGSL's
// atomics are relaxed and subgroup operations do not synchronise, so only the
// hardware makes this hold: a step's shuffle consumes its leader's result, so
// that add has run before any invocation of the subgroup moves to the next
// step. (A workgroupBarrier per step would make it sound, at 64 barriers a
// block, more than the portable kernel's 48; naga 30's subgroupBarrier does
// not order workgroup memory.) A driver that breaks it gives a permutation
// that is not stable, which the sort tests catch; WISP_SORT_RANKING=portable
// is the way round it.
//
// The subgroups number themselves (an atomic count taken by one invocation of
// each) rather than trust the subgroup_id and num_subgroups builtins: naga
// emulates those on D3D12 assuming waves of consecutive invocation indices,
// which D3D12 does not promise, and stability only needs the chunks' order to
// be the order the counts are turned into slots.
//
// The workgroup has 64 invocations, so at most 8 subgroups of 8 or more (the
// host requires subgroup_min_size >= 8; a driver with partly filled
// subgroups could make more: the extra ones would clamp onto the last
// counters and the sort tests would fail). A subgroup wider than the
// workgroup (128 on some mobile parts) holds all 64, which is why steps count
// the active invocations rather than trust subgroup_size.
// Twin: prims::sort::radix_scatter.
#include "shared/common.wgsl"
#include "shared/radix.wgsl"

const WG: u32 = 64u;
const BUCKETS: u32 = 256u;
// WG / the smallest subgroup the host allows.
const MAX_SUBGROUPS: u32 = 8u;

// false: sort keys only (the value bindings are then unused placeholders).
override WITH_VALUES: bool = true;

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
// How many subgroups have numbered themselves.
var<workgroup> n_sub: atomic<u32>;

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
        @builtin(subgroup_invocation_id) lane: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    if (lid == 0u) {
        atomicStore(&n_sub, 0u);
    }
    for (var j = 0u; j < BUCKETS / WG; j++) {
        let d = lid + j * WG;
        let e = d * params.n_pieces + params.piece;
        let start = bases[e];
        let end = bases[e + 1u];
        take[d] = select(0u, 1u, radix_run_meets_window(params, start, end));
        for (var s = 0u; s < MAX_SUBGROUPS; s++) {
            atomicStore(&run[s * BUCKETS + d], 0u);
        }
    }
    workgroupBarrier();

    let below = lanes_below(lane);
    let in_sg = subgroupBallot(true);
    let width = count4(in_sg);
    let me = count4(in_sg & below);
    // This subgroup's number: its lowest invocation takes the next one.
    let head = lowest4(in_sg);
    var mine = 0u;
    if (lane == head) {
        mine = atomicAdd(&n_sub, 1u);
    }
    let sg = min(subgroupShuffle(mine, head), MAX_SUBGROUPS - 1u);
    workgroupBarrier();
    let nsg = atomicLoad(&n_sub);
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
