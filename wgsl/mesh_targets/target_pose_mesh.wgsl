// Deforming mesh targets in world space: each sample from its tetrahedron's
// posed corners and its barycentric coordinates. Twin: sim::stages::mesh_targets::target_pose_mesh.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> tets: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> embed_tet: array<u32>;
@group(0) @binding(3) var<storage, read> embed_bary: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> posed: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> world_pos: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let j = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (j >= sim.n_controls) {
        return;
    }
    let t = embed_tet[j];
    if (t == 0xffffffffu) {
        world_pos[j] = vec4<f32>(0.0);
        return;
    }
    let v = tets[t];
    let l = embed_bary[j];
    let p = posed[v.x].xyz * l.x + posed[v.y].xyz * l.y + posed[v.z].xyz * l.z + posed[v.w].xyz * l.w;
    world_pos[j] = vec4<f32>(p, 0.0);
}
