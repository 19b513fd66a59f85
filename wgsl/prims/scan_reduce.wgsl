// Reduce phase of the reduce-then-scan exclusive prefix sum (u32, wrapping):
// each workgroup sums its block of BLOCK = 256 * 8 elements into partials.
// No subgroup operations and no inter-workgroup waiting, so it runs on any
// adapter (lavapipe gives no forward-progress guarantee between workgroups).
// Twin: prims::scan::scan_reduce.
#include "shared/common.wgsl"

const WG: u32 = 256u;
const ITEMS: u32 = 8u;

struct ScanParams {
    // Elements in this chunk of the data.
    n: u32,
    // Index in partials of this chunk's first block.
    block_base: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> partials: array<u32>;

var<workgroup> sums: array<u32, WG>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    let start = block * WG * ITEMS + lid * ITEMS;
    var s = 0u;
    for (var j = 0u; j < ITEMS; j++) {
        let i = start + j;
        if (i < params.n) {
            s += data[i];
        }
    }
    sums[lid] = s;
    workgroupBarrier();
    for (var off = WG / 2u; off > 0u; off >>= 1u) {
        if (lid < off) {
            sums[lid] += sums[lid + off];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        partials[params.block_base + block] = sums[0];
    }
}
