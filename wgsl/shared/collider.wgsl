// Colliders: each one's exact analytic signed distance and its gradient at
// this frame's pose, and its velocity from the pose of the frame before.
// Twin: sim::stages::colliders (collider_sdf, collider_velocity, union_sdf).
#include "shared/sim.wgsl"

const MAX_COLLIDERS: u32 = 16u;
// Conservative-advancement steps a particle's segment may take.
const COLLIDER_MARCH: u32 = 64u;
// Push-out iterations (a union of colliders may push a particle from one into another).
const COLLIDER_PUSH: u32 = 8u;

struct Collider {
    // (shape kind as scene::Shape::gpu, slip: 0 free / 1 stick, 0, 0).
    kind: vec4<u32>,
    // The shape's parameters (scene::Shape::gpu).
    shape: vec4<f32>,
    // World to local at this frame: local = (dot(inv_k.xyz, x) + inv_k.w)_k.
    inv0: vec4<f32>,
    inv1: vec4<f32>,
    inv2: vec4<f32>,
    // Local to world at the frame before: x_prev = (dot(prev_k.xyz, l) + prev_k.w)_k.
    prev0: vec4<f32>,
    prev1: vec4<f32>,
    prev2: vec4<f32>,
    // (uniform scale at this frame, 0, 0, 0).
    scale: vec4<f32>,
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

fn collider_to_local(k: u32, x: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(cp.colliders[k].inv0.xyz, x) + cp.colliders[k].inv0.w,
                     dot(cp.colliders[k].inv1.xyz, x) + cp.colliders[k].inv1.w,
                     dot(cp.colliders[k].inv2.xyz, x) + cp.colliders[k].inv2.w);
}

// (world signed distance, unit outward normal) of collider k at x.
fn collider_sdf(k: u32, x: vec3<f32>) -> vec4<f32> {
    let l = collider_to_local(k, x);
    let d = collider_local(cp.colliders[k].kind.x, cp.colliders[k].shape, l);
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

// Collider k's velocity at x: where x was a frame ago, moved with the collider.
fn collider_velocity(k: u32, x: vec3<f32>) -> vec3<f32> {
    let l = collider_to_local(k, x);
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
