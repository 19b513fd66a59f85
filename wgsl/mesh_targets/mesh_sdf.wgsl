// A mesh's signed distance at every cell centre: the generalized winding
// number through the tree (far nodes by their dipole) decides inside (> 1/2),
// a branch-and-bound search gives the distance (exact up to mp.band, clamped there). Twin: sim::stages::mesh_targets::mesh_sdf.
#include "shared/sim.wgsl"
#include "shared/mesh.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> mp: MeshParams;
@group(0) @binding(2) var<storage, read> posed: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> tris: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read> topo: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> nodes: array<BvhNode>;
@group(0) @binding(6) var<storage, read_write> sdf: array<f32>;

fn winding(q: vec3<f32>) -> f32 {
    var stack: array<u32, MESH_STACK>;
    stack[0] = 0u;
    var top = 1u;
    var w = 0.0;
    while (top > 0u) {
        top -= 1u;
        let n = stack[top];
        let node = nodes[n];
        let d = node.centre.xyz - q;
        let dist = length(d);
        if (dist > MESH_BETA * node.hi.w) {
            w += dot(node.dipole.xyz, d) / (4.0 * MESH_PI * dist * dist * dist);
            continue;
        }
        let tp = topo[n];
        if (tp.y == 0u) {
            if (top + 2u <= MESH_STACK) {
                stack[top] = tp.x + 1u;
                stack[top + 1u] = tp.x;
                top += 2u;
            }
        } else {
            for (var t = tp.x; t < tp.x + tp.y; t++) {
                let tri = tris[t];
                w += tri_winding(posed[tri.x].xyz - q, posed[tri.y].xyz - q, posed[tri.z].xyz - q);
            }
        }
    }
    return w;
}

// Squared distance to the nearest triangle, or limit2 when none is nearer.
fn nearest2(q: vec3<f32>, limit2: f32) -> f32 {
    var stack: array<u32, MESH_STACK>;
    stack[0] = 0u;
    var top = 1u;
    var best = limit2;
    while (top > 0u) {
        top -= 1u;
        let n = stack[top];
        if (box_dist2(q, nodes[n]) >= best) {
            continue;
        }
        let tp = topo[n];
        if (tp.y == 0u) {
            let dl = box_dist2(q, nodes[tp.x]);
            let dr = box_dist2(q, nodes[tp.x + 1u]);
            if (top + 2u <= MESH_STACK) {
                var near = tp.x;
                var far = tp.x + 1u;
                if (dr < dl) {
                    near = tp.x + 1u;
                    far = tp.x;
                }
                stack[top] = far;
                stack[top + 1u] = near;
                top += 2u;
            }
        } else {
            for (var t = tp.x; t < tp.x + tp.y; t++) {
                let tri = tris[t];
                best = min(best, tri_dist2(q, posed[tri.x].xyz, posed[tri.y].xyz, posed[tri.z].xyz));
            }
        }
    }
    return best;
}

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 64u + lid;
    let g = sim.grid;
    if (i >= g.n_cells || mp.n_tris == 0u) {
        return;
    }
    let q = grid_cell_centre(g, grid_coord(g, i));
    let w = winding(q);
    let d = sqrt(nearest2(q, mp.band * mp.band));
    sdf[i] = select(d, -d, w > 0.5);
}
