// Colliders: each one's signed distance and its gradient at this frame's
// pose (an analytic shape's exact one; a mesh's sampled trilinearly from its
// lattice in csdf), and its velocity from the pose of the frame before (and a
// deforming mesh's surface motion over the frame).
// Twin: sim::stages::colliders (collider_sdf, collider_velocity, union_sdf).
#include "shared/sim.wgsl"

const MAX_COLLIDERS: u32 = 16u;
// Conservative-advancement steps a particle's segment may take.
const COLLIDER_MARCH: u32 = 64u;
// Push-out iterations (a union of colliders may push a particle from one into another).
const COLLIDER_PUSH: u32 = 16u;
// Shape kind of a mesh collider (analytic ones are scene::Shape::gpu's 0 to 3).
const COLLIDER_MESH: u32 = 4u;

struct Collider {
    // (shape kind as scene::Shape::gpu or COLLIDER_MESH, slip: 0 free / 1 stick, 0, 0).
    kind: vec4<u32>,
    // The shape's parameters (scene::Shape::gpu); a mesh's lattice: (local
    // origin, node spacing).
    shape: vec4<f32>,
    // World to local at this frame: local = (dot(inv_k.xyz, x) + inv_k.w)_k.
    inv0: vec4<f32>,
    inv1: vec4<f32>,
    inv2: vec4<f32>,
    // Local to world at the frame before: x_prev = (dot(prev_k.xyz, l) + prev_k.w)_k.
    prev0: vec4<f32>,
    prev1: vec4<f32>,
    prev2: vec4<f32>,
    // (uniform scale at this frame, a mesh lattice's pad: nodes between the
    // mesh's box and the lattice's edge, 0, 0).
    scale: vec4<f32>,
    // A mesh's lattice: (nodes along x, y, z, its first node in csdf).
    lat: vec4<u32>,
}

struct ColliderParams {
    // (colliders, 0, 0, 0).
    count: vec4<u32>,
    // (band: distance within which the flow is corrected, eps: how far
    // outside a particle is put, 1 / dt, 0).
    tune: vec4<f32>,
    colliders: array<Collider, 16>,
}

// Every collider kernel binds the colliders here (binding 0), and the
// functions below read them in place: passing the 2 KiB uniform (or one
// collider) by value copies it per call, which made the kernel 50x slower on
// lavapipe.
@group(0) @binding(0) var<uniform> cp: ColliderParams;
// The mesh colliders' lattices, one after another, x fastest: (signed
// distance, the surface's local displacement over the frame) per node.
@group(0) @binding(1) var<storage, read> csdf: array<vec4<f32>>;

// (signed distance, gradient) of the local shape at p.
fn collider_local(kind: u32, s: vec4<f32>, p: vec3<f32>) -> vec4<f32> {
    if (kind == 0u) {
        let l = length(p);
        var g = vec3<f32>(0.0, 1.0, 0.0);
        if (l > 0.0) {
            g = p / l;
        }
        return vec4<f32>(l - s.x, g);
    }
    if (kind == 1u) {
        let a = abs(p);
        let q = a - s.xyz;
        let sg = select(vec3<f32>(-1.0), vec3<f32>(1.0), p >= vec3<f32>(0.0));
        let m = max(q.x, max(q.y, q.z));
        if (m > 0.0) {
            let o = max(q, vec3<f32>(0.0));
            let l = length(o);
            return vec4<f32>(l, sg * o / l);
        }
        // Inside: the nearest face (x, then y, then z on a tie).
        var g = vec3<f32>(sg.x, 0.0, 0.0);
        if (q.y > q.x && q.y >= q.z) {
            g = vec3<f32>(0.0, sg.y, 0.0);
        } else if (q.z > q.x && q.z > q.y) {
            g = vec3<f32>(0.0, 0.0, sg.z);
        }
        return vec4<f32>(m, g);
    }
    if (kind == 2u) {
        let r = length(p.xz);
        var radial = vec3<f32>(1.0, 0.0, 0.0);
        if (r > 0.0) {
            radial = vec3<f32>(p.x / r, 0.0, p.z / r);
        }
        let q = vec2<f32>(r - s.x, p.y);
        let l = length(q);
        var g = radial;
        if (l > 0.0) {
            g = radial * (q.x / l) + vec3<f32>(0.0, q.y / l, 0.0);
        }
        return vec4<f32>(l - s.y, g);
    }
    // Capsule.
    let y = clamp(p.y, -s.x, s.x);
    let v = p - vec3<f32>(0.0, y, 0.0);
    let l = length(v);
    var g = vec3<f32>(1.0, 0.0, 0.0);
    if (l > 0.0) {
        g = v / l;
    }
    return vec4<f32>(l - s.y, g);
}

fn lattice_node(k: u32, i: vec3<u32>) -> vec4<f32> {
    let d = cp.colliders[k].lat;
    return csdf[d.w + i.x + d.x * (i.y + d.y * i.z)];
}

struct MeshSample {
    // (signed distance, gradient) in local units.
    d: vec4<f32>,
    // The surface's local displacement over the frame (deforming meshes).
    delta: vec3<f32>,
}

// Mesh collider k at local p: the lattice interpolated trilinearly (the
// gradient is the interpolant's own). Outside the lattice, the distance to the
// box the mesh lies in (the pad's nodes inside the lattice's edge), which
// never exceeds the true one.
fn collider_mesh(k: u32, p: vec3<f32>) -> MeshSample {
    let o = cp.colliders[k].shape.xyz;
    let h = cp.colliders[k].shape.w;
    let dims = cp.colliders[k].lat.xyz;
    let u = (p - o) / h;
    let top = vec3<f32>(dims - vec3<u32>(1u));
    if (any(u < vec3<f32>(0.0)) || any(u > top)) {
        let pad = cp.colliders[k].scale.y;
        let lo = o + pad * h;
        let hi = o + (top - pad) * h;
        let b = collider_local(1u, vec4<f32>((hi - lo) * 0.5, 0.0), p - (lo + hi) * 0.5);
        return MeshSample(b, vec3<f32>(0.0));
    }
    let i = min(vec3<u32>(floor(u)), dims - vec3<u32>(2u));
    let f = u - vec3<f32>(i);
    let c000 = lattice_node(k, i);
    let c100 = lattice_node(k, i + vec3<u32>(1u, 0u, 0u));
    let c010 = lattice_node(k, i + vec3<u32>(0u, 1u, 0u));
    let c110 = lattice_node(k, i + vec3<u32>(1u, 1u, 0u));
    let c001 = lattice_node(k, i + vec3<u32>(0u, 0u, 1u));
    let c101 = lattice_node(k, i + vec3<u32>(1u, 0u, 1u));
    let c011 = lattice_node(k, i + vec3<u32>(0u, 1u, 1u));
    let c111 = lattice_node(k, i + vec3<u32>(1u, 1u, 1u));
    let x00 = mix(c000, c100, f.x);
    let x10 = mix(c010, c110, f.x);
    let x01 = mix(c001, c101, f.x);
    let x11 = mix(c011, c111, f.x);
    let y0 = mix(x00, x10, f.y);
    let y1 = mix(x01, x11, f.y);
    let v = mix(y0, y1, f.z);
    let gx = mix(mix(c100.x - c000.x, c110.x - c010.x, f.y), mix(c101.x - c001.x, c111.x - c011.x, f.y), f.z);
    let gy = mix(x10.x - x00.x, x11.x - x01.x, f.z);
    let gz = y1.x - y0.x;
    return MeshSample(vec4<f32>(v.x, vec3<f32>(gx, gy, gz) / h), v.yzw);
}

// (signed distance, gradient) of collider k at local p.
fn collider_local_k(k: u32, p: vec3<f32>) -> vec4<f32> {
    if (cp.colliders[k].kind.x == COLLIDER_MESH) {
        return collider_mesh(k, p).d;
    }
    return collider_local(cp.colliders[k].kind.x, cp.colliders[k].shape, p);
}

fn collider_to_local(k: u32, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(cp.colliders[k].inv0.xyz, x) + cp.colliders[k].inv0.w,
                     dot(cp.colliders[k].inv1.xyz, x) + cp.colliders[k].inv1.w,
                     dot(cp.colliders[k].inv2.xyz, x) + cp.colliders[k].inv2.w);
}

// (world signed distance, unit outward normal) of collider k at x.
fn collider_sdf(k: u32, x: vec3<f32>) -> vec4<f32> {
    let l = collider_to_local(k, x);
    let d = collider_local_k(k, l);
    // The gradient in world axes: R g = s M^T g (M the world-to-local rows).
    let s = cp.colliders[k].scale.x;
    let gw = (cp.colliders[k].inv0.xyz * d.y + cp.colliders[k].inv1.xyz * d.z + cp.colliders[k].inv2.xyz * d.w) * s;
    let gl = length(gw);
    var n = vec3<f32>(0.0, 1.0, 0.0);
    if (gl > 0.0) {
        n = gw / gl;
    }
    return vec4<f32>(d.x * s, n);
}

// How far a particle stuck inside a mesh collider may jump (nodes, each axis).
const LATTICE_ESCAPE: i32 = 3;

// The nearest node of mesh collider k's lattice within LATTICE_ESCAPE nodes
// of x whose distance is at least eps, in world coordinates (x itself when
// there is none): where a particle goes that the pushes could not get out,
// as in a gap between two parts narrower than the lattice resolves, where the
// field has a ridge below 0.
fn collider_escape(k: u32, x: vec3<f32>, eps: f32) -> vec3<f32> {
    let l = collider_to_local(k, x);
    let o = cp.colliders[k].shape.xyz;
    let h = cp.colliders[k].shape.w;
    let dims = vec3<i32>(cp.colliders[k].lat.xyz);
    let at = vec3<i32>(floor((l - o) / h + 0.5));
    let s = cp.colliders[k].scale.x;
    let need = eps / s;
    var best = 3.0e38;
    var found = l;
    for (var dz = -LATTICE_ESCAPE; dz <= LATTICE_ESCAPE; dz++) {
        for (var dy = -LATTICE_ESCAPE; dy <= LATTICE_ESCAPE; dy++) {
            for (var dx = -LATTICE_ESCAPE; dx <= LATTICE_ESCAPE; dx++) {
                let i = at + vec3<i32>(dx, dy, dz);
                if (any(i < vec3<i32>(0)) || any(i >= dims)) {
                    continue;
                }
                if (lattice_node(k, vec3<u32>(i)).x < need) {
                    continue;
                }
                let q = o + vec3<f32>(i) * h;
                let e = dot(q - l, q - l);
                if (e < best) {
                    best = e;
                    found = q;
                }
            }
        }
    }
    if (best == 3.0e38) {
        return x;
    }
    // Local to world at this frame: s^2 M^T (l - t), M the world-to-local rows.
    let v = found - vec3<f32>(cp.colliders[k].inv0.w, cp.colliders[k].inv1.w, cp.colliders[k].inv2.w);
    return (cp.colliders[k].inv0.xyz * v.x + cp.colliders[k].inv1.xyz * v.y + cp.colliders[k].inv2.xyz * v.z) * (s * s);
}

// Whether the flow is corrected against collider k at x: a mesh only within
// its lattice, where its distance is its own and not its box's.
fn collider_in_reach(k: u32, x: vec3<f32>) -> bool {
    if (cp.colliders[k].kind.x != COLLIDER_MESH) {
        return true;
    }
    let u = (collider_to_local(k, x) - cp.colliders[k].shape.xyz) / cp.colliders[k].shape.w;
    let top = vec3<f32>(cp.colliders[k].lat.xyz - vec3<u32>(1u));
    return !(any(u < vec3<f32>(0.0)) || any(u > top));
}

// How far a push moves a particle at x, d from collider k: eps - d for an
// analytic collider (onto distance eps); on a mesh's lattice a Newton step
// (eps - d) / gain, at most a lattice cell more than eps - d.
fn collider_push(k: u32, x: vec3<f32>, d: f32, eps: f32) -> f32 {
    if (cp.colliders[k].kind.x != COLLIDER_MESH) {
        return eps - d;
    }
    return min((eps - d) / collider_gain(k, x), eps - d + cp.colliders[k].shape.w * cp.colliders[k].scale.x);
}

// How fast collider k's distance changes along its normal at x: 1 for an
// analytic shape (an exact distance), the interpolant's gradient length for
// a mesh (at least 1/4), so a push of (eps - d) / gain lands at eps (a
// Newton step) where the lattice's field is flatter than a distance.
fn collider_gain(k: u32, x: vec3<f32>) -> f32 {
    if (cp.colliders[k].kind.x != COLLIDER_MESH) {
        return 1.0;
    }
    return max(length(collider_mesh(k, collider_to_local(k, x)).d.yzw), 0.25);
}

// Collider k's velocity at x: where x was a frame ago, moved with the
// collider (a deforming mesh's surface also moved by its displacement).
fn collider_velocity(k: u32, x: vec3<f32>) -> vec3<f32> {
    var l = collider_to_local(k, x);
    if (cp.colliders[k].kind.x == COLLIDER_MESH) {
        l -= collider_mesh(k, l).delta;
    }
    let xp = vec3<f32>(dot(cp.colliders[k].prev0.xyz, l) + cp.colliders[k].prev0.w,
                       dot(cp.colliders[k].prev1.xyz, l) + cp.colliders[k].prev1.w,
                       dot(cp.colliders[k].prev2.xyz, l) + cp.colliders[k].prev2.w);
    return (x - xp) * cp.tune.z;
}

// The nearest collider's (distance, normal) and its index in `which`.
fn union_sdf(x: vec3<f32>, which: ptr<function, u32>) -> vec4<f32> {
    var best = vec4<f32>(3.0e38, 0.0, 1.0, 0.0);
    *which = 0u;
    for (var k = 0u; k < cp.count.x; k++) {
        let d = collider_sdf(k, x);
        if (d.x < best.x) {
            best = d;
            *which = k;
        }
    }
    return best;
}

// Velocity v at x against collider k with normal n: relative to the
// collider's velocity, free slip removes the part into the surface, stick all of it.
fn collider_slip(k: u32, x: vec3<f32>, n: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    let uc = collider_velocity(k, x);
    if (cp.colliders[k].kind.y == 1u) {
        return uc;
    }
    let vn = dot(v - uc, n);
    if (vn < 0.0) {
        return v - vn * n;
    }
    return v;
}
