// Target sampling, after target_pick, for a mesh target with a vertex_color
// strength map: each sample's painted value, the vertex reds interpolated at
// the nearest point of the mesh (rest shape in the sampling pose, the tree
// mesh_sdf searched), in the w of its local position. Samples inside the mesh
// take the value of the surface nearest them. Twin:
// sim::stages::mesh_targets::target_paint.
#include "shared/sim.wgsl"
#include "shared/mesh_tree.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(6) var<storage, read> reds: array<f32>;
@group(0) @binding(7) var<storage, read_write> local_pos: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let j = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (j >= sim.n_controls) {
        return;
    }
    let l = local_pos[j].xyz;
    let q = target_to_world(frame.tgt, l);
    let hit = mesh_nearest(q, 3.0e38);
    var value = 0.0;
    if (hit.tri != MESH_NONE) {
        let t = tris[hit.tri];
        let w = tri_bary(q, posed[t.x].xyz, posed[t.y].xyz, posed[t.z].xyz);
        value = w.x * reds[t.x] + w.y * reds[t.y] + w.z * reds[t.z];
    }
    local_pos[j] = vec4<f32>(l, value);
}
