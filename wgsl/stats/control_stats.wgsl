// Per-workgroup correspondence energy sum |c - t_pi|^2 over live control
// particles (and how many are live). Twin: sim::stages::stats::control_stats.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> assign: array<u32>;
@group(0) @binding(5) var<storage, read_write> partials: array<vec4<f32>>;

var<workgroup> acc: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let wg = wisp_workgroup_index(wid, nwg);
    let i = wg * 256u + lid;
    var v = vec4<f32>(0.0);
    if (i < min(counters[0], sim.n_controls)) {
        let d = ctrl_pos[i].xyz - targets[assign[i]].xyz;
        v = vec4<f32>(dot(d, d), 1.0, length(ctrl_pos[i].xyz), 0.0);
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
        partials[wg] = s;
    }
}
