// Dart throwing, step 3 of a batch: the control count grows by the batch's
// accepted darts, capped at N. One thread. Twin: sim::stages::place_count.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> total: array<u32>;
@group(0) @binding(2) var<storage, read_write> counters: array<u32>;

@compute @workgroup_size(1)
fn main() {
    counters[0] = min(sim.n_controls, counters[0] + total[0]);
}
