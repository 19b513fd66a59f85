// A mesh's tree, for the kernels that search it (mesh_sdf, target_paint):
// its buffers at bindings 2 to 5 of the including kernel, the winding number
// and the nearest triangle to a point. Twins: mesh::bvh::{winding, nearest}.
#include "shared/mesh.wgsl"

@group(0) @binding(2) var<storage, read> posed: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> tris: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read> topo: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> nodes: array<BvhNode>;

const MESH_NONE: u32 = 0xffffffffu;

// Generalized winding number at q through the tree (far nodes by their
// dipole). Twin: mesh::bvh::winding.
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

struct MeshHit {
    d2: f32,
    tri: u32,
}

// The nearest triangle to q (branch and bound, nearer child first; a
// triangle whose w is not 0, a mesh collider's face inside its own solid,
// is passed over):
// (squared distance, index into tris), or (limit2, MESH_NONE) when none is
// nearer than limit2.
fn mesh_nearest(q: vec3<f32>, limit2: f32) -> MeshHit {
    var stack: array<u32, MESH_STACK>;
    stack[0] = 0u;
    var top = 1u;
    var best = MeshHit(limit2, MESH_NONE);
    while (top > 0u) {
        top -= 1u;
        let n = stack[top];
        if (box_dist2(q, nodes[n]) >= best.d2) {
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
                if (tri.w != 0u) {
                    continue;
                }
                let d = tri_dist2(q, posed[tri.x].xyz, posed[tri.y].xyz, posed[tri.z].xyz);
                if (d < best.d2) {
                    best = MeshHit(d, t);
                }
            }
        }
    }
    return best;
}

// Barycentric weights of the point of triangle (a, b, c) nearest p (the
// regions of tri_dist2). Twin: mesh::bvh::tri_bary.
fn tri_bary(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> vec3<f32> {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {
        return vec3<f32>(1.0, 0.0, 0.0);
    }
    let bp = p - b;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) {
        return vec3<f32>(0.0, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        let v = d1 / (d1 - d3);
        return vec3<f32>(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) {
        return vec3<f32>(0.0, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        let w = d2 / (d2 - d6);
        return vec3<f32>(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return vec3<f32>(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    return vec3<f32>(1.0 - v - w, v, w);
}
