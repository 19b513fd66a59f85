// Correspondence: one batch of conflict-free swap proposals. Pair m is
// (perm(2m), perm(2m+1)) under a keyed bijection that changes every batch, so
// no particle is in two pairs and no atomics are needed. The test uses squared
// distances of fixed-point positions: integers, so the decision is the same
// on every backend and in the twin. Twin: sim::stages::correspondence::swap.
#include "shared/sim.wgsl"

struct SwapParams {
    pairs: u32,
    // Batch number within the frame.
    batch: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> sp: SwapParams;
@group(0) @binding(3) var<storage, read> counters: array<u32>;
@group(0) @binding(4) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> assign: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let m = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (m >= sp.pairs) {
        return;
    }
    let n = sim.n_controls;
    let key = wisp_hash(sim.seed, frame.frame, 4u, sp.batch);
    let i = wisp_permute(2u * m, n, key);
    let j = wisp_permute(2u * m + 1u, n, key);
    let count = counters[0];
    if (i >= count || j >= count) {
        return;
    }
    let g = sim.grid;
    let s = sim.quant_scale;
    let a = quantize(g, s, ctrl_pos[i].xyz);
    let b = quantize(g, s, ctrl_pos[j].xyz);
    let pa = assign[i];
    let pb = assign[j];
    let ta = quantize(g, s, targets[pa].xyz);
    let tb = quantize(g, s, targets[pb].xyz);
    let d_old = dist2_q(a, ta) + dist2_q(b, tb);
    let d_new = dist2_q(a, tb) + dist2_q(b, ta);
    if (d_new < d_old) {
        assign[i] = pb;
        assign[j] = pa;
    }
}
