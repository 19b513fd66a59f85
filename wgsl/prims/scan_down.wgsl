// Scan phase of the reduce-then-scan exclusive prefix sum: each workgroup scans
// its block and adds the block's offset (the exclusive scan of partials).
// Twin: prims::scan::scan_down.
#include "shared/common.wgsl"

const WG: u32 = 256u;
const ITEMS: u32 = 8u;

struct ScanParams {
    n: u32,
    block_base: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read> offsets: array<u32>;

var<workgroup> sums: array<u32, WG>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let block = wisp_workgroup_index(wid, nwg);
    let start = block * WG * ITEMS + lid * ITEMS;
    var v: array<u32, ITEMS>;
    var t = 0u;
    for (var j = 0u; j < ITEMS; j++) {
        let i = start + j;
        var x = 0u;
        if (i < params.n) {
            x = data[i];
        }
        v[j] = t;
        t += x;
    }
    // Inclusive Hillis-Steele scan of the per-thread totals.
    sums[lid] = t;
    workgroupBarrier();
    for (var off = 1u; off < WG; off <<= 1u) {
        var s = sums[lid];
        if (lid >= off) {
            s += sums[lid - off];
        }
        workgroupBarrier();
        sums[lid] = s;
        workgroupBarrier();
    }
    let base = offsets[params.block_base + block] + (sums[lid] - t);
    for (var j = 0u; j < ITEMS; j++) {
        let i = start + j;
        if (i < params.n) {
            data[i] = base + v[j];
        }
    }
}
