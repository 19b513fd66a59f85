// Deforming mesh targets: each sample (rest-local position) finds its
// tetrahedron of the rest mesh's tetrahedralization through the locator grid
// and keeps it with its barycentric coordinates. Twin: sim::stages::mesh_targets::target_embed.
#include "shared/sim.wgsl"
#include "shared/mesh.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> loc: Locator;
@group(0) @binding(2) var<storage, read> rest: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> tets: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read> offsets: array<u32>;
@group(0) @binding(5) var<storage, read> items: array<u32>;
@group(0) @binding(6) var<storage, read> local_pos: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> embed_tet: array<u32>;
@group(0) @binding(8) var<storage, read_write> embed_bary: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let j = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (j >= sim.n_controls) {
        return;
    }
    let p = local_pos[j].xyz;
    let u = floor((p - loc.origin) / loc.cell);
    let c = vec3<u32>(clamp(u, vec3<f32>(0.0), vec3<f32>(loc.dims - vec3<u32>(1u))));
    let ci = c.x + loc.dims.x * (c.y + loc.dims.y * c.z);
    var best = 0xffffffffu;
    var best_min = -3.0e38;
    var best_l = vec4<f32>(0.0);
    for (var k = offsets[ci]; k < offsets[ci + 1u]; k++) {
        let t = items[k];
        let v = tets[t];
        let l = tet_barycentric(rest[v.x].xyz, rest[v.y].xyz, rest[v.z].xyz, rest[v.w].xyz, p);
        let m = min(min(l.x, l.y), min(l.z, l.w));
        if (m > best_min) {
            best_min = m;
            best = t;
            best_l = l;
        }
    }
    embed_tet[j] = best;
    embed_bary[j] = best_l;
}
