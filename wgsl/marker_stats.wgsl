// Per-workgroup marker statistics for stats.jsonl: markers within one cell of
// the target (SDF below the cell size), non-finite markers, the sum of |SDF|
// and of speed. Partial sums per workgroup; the host adds them in f64.
// Twin: sim::stages::marker_stats.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> prev_vel: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> partials: array<vec4<f32>>;

var<workgroup> acc: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let wg = wisp_workgroup_index(wid, nwg);
    let i = wg * 256u + lid;
    var v = vec4<f32>(0.0);
    if (i < rp.len && rp.first + i < frame.n_emitted) {
        let p = positions[i].xyz;
        if (wisp_is_finite3(p)) {
            let d = target_sdf(frame.tgt, p);
            v = vec4<f32>(select(0.0, 1.0, d < sim.grid.cell), 0.0, abs(d), length(prev_vel[i].xyz));
        } else {
            v = vec4<f32>(0.0, 1.0, 0.0, 0.0);
        }
    }
    acc[lid] = v;
    workgroupBarrier();
    for (var off = 128u; off > 0u; off >>= 1u) {
        if (lid < off) {
            acc[lid] += acc[lid + off];
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        partials[rp.group_base + wg] = acc[0];
    }
}
