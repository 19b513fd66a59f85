// A mesh collider's faces at this frame's vertex blend, each marked in w
// where it lies buried inside the solid itself: the generalized winding
// number above 1/2 a small step off its centroid on both sides (a limb
// modelled into a body). The lattice's distances pass them over, so they are
// to the outer surface. One thread per triangle.
// Twin: sim::stages::colliders::collider_mesh_faces.
#include "shared/common.wgsl"
#include "shared/mesh_tree.wgsl"
#include "shared/solid.wgsl"

@group(0) @binding(0) var<uniform> sp: SolidParams;
@group(0) @binding(1) var<storage, read_write> faces: array<vec4<u32>>;
// Bindings 2 to 5: posed, tris, topo, nodes (shared/mesh_tree.wgsl).

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 64u + lid;
    if (t >= sp.counts.z) {
        return;
    }
    let tri = tris[t];
    let a = posed[tri.x].xyz;
    let b = posed[tri.y].xyz;
    let c = posed[tri.z].xyz;
    let cr = cross(b - a, c - a);
    let l = length(cr);
    var buried = false;
    if (l > 0.0) {
        let n = cr / l;
        let m = (a + b + c) / 3.0;
        let step = sp.before.w;
        buried = winding(m + n * step) > 0.5 && winding(m - n * step) > 0.5;
    }
    faces[t] = vec4<u32>(tri.xyz, select(0u, 1u, buried));
}
