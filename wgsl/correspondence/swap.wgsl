// Correspondence: one batch of conflict-free swap proposals. Uniform batches
// (the paper's): pair m is (perm(2m), perm(2m+1)) under a keyed bijection that
// changes every batch, so no particle is in two pairs and no atomics are
// needed. Near batches (control.swap_pairs = "near", three batches in four):
// a keyed bijection picks slot s of the batch's disjoint pairs of ranks
// (o + 2d b + j, o + 2d b + j + d), j < d, in the Morton order of the control
// particles (`order`, from near_keys and a radix sort), so the pair is close
// along the curve; d and the offset o are drawn per batch. The test uses
// squared distances of fixed-point positions: integers, so the decision is the
// same on every backend and in the twin. Twin: sim::stages::correspondence::swap.
#include "shared/sim.wgsl"

struct SwapParams {
    pairs: u32,
    // Batch number within the frame.
    batch: u32,
    // 1 when the scene proposes near pairs (some batches stay uniform).
    near: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> sp: SwapParams;
@group(0) @binding(3) var<storage, read> counters: array<u32>;
@group(0) @binding(4) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> order: array<u32>;
@group(0) @binding(7) var<storage, read_write> assign: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let m = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (m >= sp.pairs) {
        return;
    }
    let n = sim.n_controls;
    let key = wisp_hash(sim.seed, frame.frame, 4u, sp.batch);
    let count = counters[0];
    var i = 0u;
    var j = 0u;
    if (sp.near != 0u && wisp_below(wisp_next(key, 8u), 4u) != 0u) {
        let k = wisp_below(wisp_next(key, 9u), 6u);
        let d = (1u << k) + wisp_below(wisp_next(key, 10u), 1u << k);
        let o = wisp_below(wisp_next(key, 11u), 2u * d);
        let s = wisp_permute(m, n / 2u, wisp_next(key, 12u));
        let a = o + 2u * d * (s / d) + s % d;
        if (a + d >= count) {
            return;
        }
        i = order[a];
        j = order[a + d];
    } else {
        i = wisp_permute(2u * m, n, key);
        j = wisp_permute(2u * m + 1u, n, key);
    }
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
