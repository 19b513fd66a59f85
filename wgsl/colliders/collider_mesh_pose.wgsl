// A mesh collider's local vertices at this frame and the frame before: the
// rest shape (slot 0) or the blend of two vertex keyframe slots (no rigid
// pose: the lattice is in the mesh's own coordinates). One thread per vertex.
// Twin: sim::stages::colliders::collider_mesh_pose.
#include "shared/common.wgsl"
#include "shared/solid.wgsl"

@group(0) @binding(0) var<uniform> sp: SolidParams;
@group(0) @binding(1) var<storage, read> keys: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> posed: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> prev: array<vec4<f32>>;

fn blend(b: vec4<f32>, v: u32) -> vec4<f32> {
    let n = sp.counts.x;
    let ka = keys[u32(b.y) * n + v].xyz;
    let kb = keys[u32(b.z) * n + v].xyz;
    return vec4<f32>(ka * (1.0 - b.x) + kb * b.x, 0.0);
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let v = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (v >= sp.counts.x) {
        return;
    }
    posed[v] = blend(sp.now, v);
    prev[v] = blend(sp.before, v);
}
