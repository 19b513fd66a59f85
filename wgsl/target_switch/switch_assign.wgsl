// A target switch, step 2: rank matching along the curve. With L live control
// particles of N, the k-th live one (in curve order) gets the target of curve
// rank floor(k N / L): an even subsample of the new shape along the curve, so
// the correspondence starts from where the control particles are rather than
// at random. The targets not picked go, in order, to the dead control particles
// (placed later). One thread per target rank; a bijection, exact in 32 bits.
// Twin: sim::stages::target_switch::switch_assign.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> cvals: array<u32>;
@group(0) @binding(3) var<storage, read> tvals: array<u32>;
@group(0) @binding(4) var<storage, read_write> assign: array<u32>;

// floor(a b / n) and its remainder, exact for a, b, n < 2^20.
fn mul_div(a: u32, b: u32, n: u32) -> vec2<u32> {
    let x = a * (b >> 10u);
    let qa = x / n;
    let ra = x % n;
    let y = (ra << 10u) + a * (b & 1023u);
    return vec2<u32>((qa << 10u) + y / n, y % n);
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let r = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let n = sim.n_controls;
    if (r >= n) {
        return;
    }
    let live = min(counters[0], n);
    var c = r;
    if (live > 0u) {
        let q = mul_div(r, live, n);
        let k = q.x + select(0u, 1u, q.y != 0u);
        if (k < live && mul_div(k, n, live).x == r) {
            c = k;
        } else {
            c = live + (r - k);
        }
    }
    assign[cvals[c]] = tvals[r];
}
