// Dart throwing, step 1 of a batch: one dart in every coarse cell of this
// batch's colour. Coarse cells are r_c + 1 fine cells wide and coloured by the
// parity of their coordinates, so two darts of one batch are more than r_c
// cells apart and no accepted dart's footprint reaches another's test.
// The dart's fine cell is drawn with integers; the test compares the cell's
// fixed-point control potential with the threshold times the marker density
// (one rounded product), so acceptance is identical on every backend.
// Twin: sim::stages::place::place_darts.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> bp: BatchParams;
@group(0) @binding(3) var<storage, read> marker_density: array<f32>;
@group(0) @binding(4) var<storage, read> potential: array<i32>;
@group(0) @binding(5) var<storage, read> counters: array<u32>;
@group(0) @binding(6) var<storage, read_write> flags: array<u32>;
@group(0) @binding(7) var<storage, read_write> darts: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= bp.count) {
        return;
    }
    let g = sim.grid;
    let kc = vec3<u32>(k % bp.per_axis.x, (k / bp.per_axis.x) % bp.per_axis.y, k / (bp.per_axis.x * bp.per_axis.y));
    let cc = kc * 2u + bp.colour;
    let lo = cc * bp.size;
    let ext = min(lo + vec3<u32>(bp.size), g.dims) - lo;
    let h = wisp_hash(sim.seed, frame.frame, 2u + (bp.batch << 8u), k);
    let f = lo + vec3<u32>(wisp_below(wisp_next(h, 0u), ext.x), wisp_below(wisp_next(h, 1u), ext.y),
                           wisp_below(wisp_next(h, 2u), ext.z));
    let c = grid_index(g, f);
    let m = marker_density[c];
    let accept = counters[0] < sim.n_controls && m > 0.0 && f32(potential[c]) < frame.place_threshold * m;
    flags[k] = select(0u, 1u, accept);
    let u = vec3<f32>(wisp_u01(wisp_next(h, 3u)), wisp_u01(wisp_next(h, 4u)), wisp_u01(wisp_next(h, 5u)));
    darts[k] = vec4<f32>(g.origin + (vec3<f32>(f) + u) * g.cell, bitcast<f32>(c));
}
