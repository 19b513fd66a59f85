// Combined velocity u = u_c + u_v on the grid, the turbulent energy
// e = |u_v|^2 / 2 per cell (spawning reads it next frame), and per-workgroup
// sums of e for the stats. Twin: sim::stages::vortices::combine.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> vp: VortexParams;
@group(0) @binding(2) var<storage, read> control_velocity: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> vgrid: array<i32>;
@group(0) @binding(4) var<storage, read_write> combined: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> energy: array<f32>;
@group(0) @binding(6) var<storage, read_write> partials: array<f32>;

var<workgroup> acc: array<f32, 256>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let wg = wisp_workgroup_index(wid, nwg);
    let i = wg * 256u + lid;
    var e = 0.0;
    if (i < sim.grid.n_cells) {
        let uv = vec3<f32>(f32(vgrid[3u * i]), f32(vgrid[3u * i + 1u]), f32(vgrid[3u * i + 2u])) * vp.inv_vel_scale;
        combined[i] = vec4<f32>(control_velocity[i].xyz + uv, 0.0);
        e = 0.5 * dot(uv, uv);
        energy[i] = e;
    }
    acc[lid] = e;
    workgroupBarrier();
    // One invocation sums the workgroup's cells in index order: the twin's
    // sum to the bit, and one barrier instead of a tree's nine (barriers are
    // what a CPU Vulkan driver pays most for; the 256 adds are cheap).
    if (lid == 0u) {
        var s = 0.0;
        for (var k = 0u; k < 256u; k++) {
            s += acc[k];
        }
        partials[wg] = s;
    }
}
