// A mesh target's vertices in world space for this frame: the rest shape
// (slot 0) or the blend of two keyframe slots, then the rigid pose.
// Twin: sim::stages::mesh_targets::mesh_pose.
#include "shared/sim.wgsl"
#include "shared/mesh.wgsl"

@group(0) @binding(0) var<uniform> mp: MeshParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<storage, read> keys: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> posed: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let v = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (v >= mp.n_verts) {
        return;
    }
    let t = frame.tgt;
    var l = keys[v].xyz;
    if (mp.rest == 0u) {
        let a = u32(t.shape.y);
        let b = u32(t.shape.z);
        l = mix(keys[a * mp.n_verts + v].xyz, keys[b * mp.n_verts + v].xyz, t.shape.x);
    }
    posed[v] = vec4<f32>(target_to_world(t, l), 0.0);
}
