// A mesh collider's lattice: at every node, the signed distance (negative
// where the generalized winding number through the tree exceeds 1/2; outside,
// exact up to the band and clamped there) and, for a deforming mesh, the local
// displacement over the frame of the surface point nearest it (barycentric on
// its triangle). One thread per node.
// Twin: sim::stages::colliders::collider_mesh_sdf.
#include "shared/common.wgsl"
#include "shared/mesh_tree.wgsl"
#include "shared/solid.wgsl"

@group(0) @binding(0) var<uniform> sp: SolidParams;
@group(0) @binding(1) var<storage, read> prev: array<vec4<f32>>;
// Bindings 2 to 5: posed, tris, topo, nodes (shared/mesh_tree.wgsl).
@group(0) @binding(6) var<storage, read_write> csdf: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 64u + lid;
    let d = sp.dims;
    if (i >= d.x * d.y * d.z) {
        return;
    }
    let c = vec3<u32>(i % d.x, (i / d.x) % d.y, i / (d.x * d.y));
    let q = sp.lattice.xyz + vec3<f32>(c) * sp.lattice.w;
    let band = sp.now.w;
    let w = winding(q);
    // Inside, exact however deep: a particle pushed out follows the gradient.
    let hit = mesh_nearest(q, select(band * band, 3.0e38, w > 0.5));
    let dist = sqrt(hit.d2);
    var delta = vec3<f32>(0.0);
    if (sp.counts.y == 1u && hit.tri != MESH_NONE) {
        let t = tris[hit.tri];
        let b = tri_bary(q, posed[t.x].xyz, posed[t.y].xyz, posed[t.z].xyz);
        delta = (posed[t.x].xyz - prev[t.x].xyz) * b.x + (posed[t.y].xyz - prev[t.y].xyz) * b.y
            + (posed[t.z].xyz - prev[t.z].xyz) * b.z;
    }
    csdf[d.w + i] = vec4<f32>(select(dist, -dist, w > 0.5), delta);
}
