// A particle count grows (or is set) by a scan's total, capped: one thread.
// counters[slot] = min(cap, (add ? counters[slot] : 0) + total).
// Twin: prims::count::count_add.
#include "shared/common.wgsl"

struct CountParams {
    slot: u32,
    cap: u32,
    add: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> cp: CountParams;
@group(0) @binding(1) var<storage, read> total: array<u32>;
@group(0) @binding(2) var<storage, read_write> counters: array<u32>;

@compute @workgroup_size(1)
fn main() {
    let base = select(0u, counters[cp.slot], cp.add != 0u);
    counters[cp.slot] = min(cp.cap, base + total[0]);
}
