// Per-workgroup marker statistics for stats.jsonl: markers within one cell of
// the target (SDF below the cell size), non-finite markers, the sum of |SDF|
// and of speed. Partial sums per workgroup; the host adds them in f64.
// Twin: sim::stages::stats::marker_stats.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> prev_vel: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> partials: array<vec4<f32>>;
// The current target's signed distance on the grid (read for mesh targets).
@group(0) @binding(6) var<storage, read> sdf: array<f32>;

// Trilinear sample of the SDF grid at p clamped to the cell centres, plus
// the distance from p to the clamped point (so outside the grid it still grows).
fn sdf_sample(p: vec3<f32>) -> f32 {
    let g = sim.grid;
    let lo = grid_cell_centre(g, vec3<u32>(0u));
    let hi = grid_cell_centre(g, g.dims - vec3<u32>(1u));
    let q = clamp(p, lo, hi);
    let u = (q - g.origin) * g.inv_cell - vec3<f32>(0.5);
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    let b = min(floor(u), max(top - vec3<f32>(1.0), vec3<f32>(0.0)));
    let f = clamp(u - b, vec3<f32>(0.0), vec3<f32>(1.0));
    let base = vec3<u32>(b);
    var s = 0.0;
    for (var k = 0u; k < 8u; k++) {
        let o = vec3<u32>(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u);
        let c = min(base + o, g.dims - vec3<u32>(1u));
        let w = select(vec3<f32>(1.0) - f, f, o == vec3<u32>(1u));
        s += sdf[grid_index(g, c)] * (w.x * w.y * w.z);
    }
    return s + length(p - q);
}

var<workgroup> acc: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let wg = wisp_workgroup_index(wid, nwg);
    let i = wg * 256u + lid;
    var v = vec4<f32>(0.0);
    // Emitted markers have a finite w (0, then 1 once they have moved); slots
    // not yet emitted are NaN through and through. Emitters fill their own
    // slot ranges, so emitted markers are not one prefix.
    if (i < rp.len && wisp_is_finite(positions[i].w)) {
        let p = positions[i].xyz;
        if (wisp_is_finite3(p)) {
            var d = 0.0;
            if (frame.tgt.kind == TARGET_MESH) {
                d = sdf_sample(p);
            } else {
                d = target_sdf(frame.tgt, p);
            }
            v = vec4<f32>(select(0.0, 1.0, d < sim.grid.cell), 0.0, abs(d), length(prev_vel[i].xyz));
        } else {
            v = vec4<f32>(0.0, 1.0, 0.0, 0.0);
        }
    }
    acc[lid] = v;
    workgroupBarrier();
    // One invocation sums the workgroup's values in index order, as the
    // twin does (the same sum wherever the values agree to the bit: all of
    // them on lavapipe), and one barrier instead of a tree's nine (barriers
    // are what a CPU Vulkan driver pays most for).
    if (lid == 0u) {
        var s = vec4<f32>(0.0);
        for (var k = 0u; k < 256u; k++) {
            s += acc[k];
        }
        partials[rp.group_base + wg] = s;
    }
}
