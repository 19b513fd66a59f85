// The control particles copied into bin order after the binning: slot s of
// the sorted order gets the position and velocity of particle order[s], so
// the Shepard gather reads each bin's particles from consecutive slots
// instead of through `order`. Twin: sim::stages::control_velocity::bin_gather.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> order: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> ctrl_vel: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> sorted_pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> sorted_vel: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let s = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (s >= sim.n_controls) {
        return;
    }
    let p = order[s];
    sorted_pos[s] = ctrl_pos[p];
    sorted_vel[s] = ctrl_vel[p];
}
