// Refit one level of a mesh's tree from its posed vertices: boxes, areas,
// dipoles and area centroids (levels run deepest first). Twin: mesh::bvh::mesh_refit.
#include "shared/common.wgsl"
#include "shared/mesh.wgsl"

@group(0) @binding(0) var<uniform> mp: MeshParams;
@group(0) @binding(1) var<storage, read> posed: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> tris: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read> topo: array<vec2<u32>>;
@group(0) @binding(4) var<storage, read_write> nodes: array<BvhNode>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= mp.count) {
        return;
    }
    let i = mp.first + k;
    let tp = topo[i];
    var lo = vec3<f32>(3.0e38);
    var hi = vec3<f32>(-3.0e38);
    var area = 0.0;
    var dipole = vec3<f32>(0.0);
    var weighted = vec3<f32>(0.0);
    if (tp.y == 0u) {
        let l = nodes[tp.x];
        let r = nodes[tp.x + 1u];
        lo = min(l.lo.xyz, r.lo.xyz);
        hi = max(l.hi.xyz, r.hi.xyz);
        area = l.lo.w + r.lo.w;
        dipole = l.dipole.xyz + r.dipole.xyz;
        weighted = l.centre.xyz * l.lo.w + r.centre.xyz * r.lo.w;
    } else {
        for (var t = tp.x; t < tp.x + tp.y; t++) {
            let tri = tris[t];
            let a = posed[tri.x].xyz;
            let b = posed[tri.y].xyz;
            let c = posed[tri.z].xyz;
            lo = min(lo, min(a, min(b, c)));
            hi = max(hi, max(a, max(b, c)));
            let av = cross(b - a, c - a) * 0.5;
            let ar = length(av);
            area += ar;
            dipole += av;
            weighted += (a + b + c) * (ar / 3.0);
        }
    }
    var c = (lo + hi) * 0.5;
    if (area > 0.0) {
        c = weighted / area;
    }
    let r = length(max(c - lo, hi - c));
    nodes[i] = BvhNode(vec4<f32>(lo, area), vec4<f32>(hi, r), vec4<f32>(dipole, 0.0), vec4<f32>(c, 0.0));
}
