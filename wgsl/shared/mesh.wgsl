// Mesh targets: shared structs and per-triangle geometry; twins in src/mesh/bvh.rs.

struct MeshParams {
    n_verts: u32,
    n_tris: u32,
    n_nodes: u32,
    // 1: pose the rest vertices (slot 0); 0: the frame's keyframe blend.
    rest: u32,
    // The node range one refit dispatch covers (one tree level).
    first: u32,
    count: u32,
    // mesh_sdf: distances exact up to this far from the surface, clamped there.
    band: f32,
    _pad0: u32,
}

// One tree node's refitted data.
struct BvhNode {
    lo: vec4<f32>,      // box min; w: total area
    hi: vec4<f32>,      // box max; w: radius from the area centroid
    dipole: vec4<f32>,  // sum of area vectors
    centre: vec4<f32>,  // area-weighted centroid
}

const MESH_BETA: f32 = 2.0;
const MESH_STACK: u32 = 64u;
const MESH_PI: f32 = 3.14159265358979;

// Winding number of triangle (a, b, c) seen from the origin (solid angle / 4 pi).
fn tri_winding(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> f32 {
    let la = length(a);
    let lb = length(b);
    let lc = length(c);
    let det = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    return atan2(det, den) * (1.0 / (2.0 * MESH_PI));
}

// Squared distance from p to triangle (a, b, c) (closest point by regions).
fn tri_dist2(p: vec3<f32>, a: vec3<f32>, b: vec3<f32>, c: vec3<f32>) -> f32 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {
        return dot(ap, ap);
    }
    let bp = p - b;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) {
        return dot(bp, bp);
    }
    let vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        let v = d1 / (d1 - d3);
        let e = ap - ab * v;
        return dot(e, e);
    }
    let cp = p - c;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) {
        return dot(cp, cp);
    }
    let vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        let w = d2 / (d2 - d6);
        let e = ap - ac * w;
        return dot(e, e);
    }
    let va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        let e = bp - (c - b) * w;
        return dot(e, e);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    let e = ap - ab * v - ac * w;
    return dot(e, e);
}

fn box_dist2(q: vec3<f32>, n: BvhNode) -> f32 {
    let e = max(max(n.lo.xyz - q, q - n.hi.xyz), vec3<f32>(0.0));
    return dot(e, e);
}

// The tetrahedron locator of a deforming mesh (mesh::tetra::TetLocator).
struct Locator {
    origin: vec3<f32>,
    cell: f32,
    dims: vec3<u32>,
    n_tets: u32,
}

// Barycentric coordinates of p in tet (a, b, c, d); twin mesh::tetra::barycentric.
fn tet_barycentric(a: vec3<f32>, b: vec3<f32>, c: vec3<f32>, d: vec3<f32>, p: vec3<f32>) -> vec4<f32> {
    let vb = b - a;
    let vc = c - a;
    let vd = d - a;
    let vp = p - a;
    let det = dot(vb, cross(vc, vd));
    let l1 = dot(vp, cross(vc, vd)) / det;
    let l2 = dot(vb, cross(vp, vd)) / det;
    let l3 = dot(vb, cross(vc, vp)) / det;
    return vec4<f32>(1.0 - l1 - l2 - l3, l1, l2, l3);
}
