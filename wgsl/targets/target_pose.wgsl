// Target particles in world space from their local samples and this frame's
// pose. Twin: sim::stages::targets::target_pose.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<storage, read> local_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> world_pos: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let j = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (j >= sim.n_controls) {
        return;
    }
    world_pos[j] = vec4<f32>(target_to_world(frame.tgt, local_pos[j].xyz), 0.0);
}
