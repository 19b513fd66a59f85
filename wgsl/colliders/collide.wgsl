// Particles against the colliders at the end of the step, one thread per
// particle (markers in ranges, control particles, vortices):
// 1. no tunnelling: the segment from the particle's position at the frame's
//    start (`old`) to its new one is marched by conservative advancement
//    (steps of the union's signed distance, at most COLLIDER_MARCH) when it
//    starts outside (distance above eps / 4); where the distance falls to
//    eps / 4 the particle stops there;
// 2. inside (distance < eps / 2): pushed out along the nearest collider's
//    normal to distance eps (a Newton step on a mesh's lattice), up to
//    COLLIDER_PUSH times (a union of colliders); still inside a mesh, it goes
//    to the nearest lattice node outside within LATTICE_ESCAPE nodes; still
//    inside after that, it goes back to its start if that is outside;
// 3. a particle stopped or pushed has its velocity slipped (free or stick,
//    relative to the collider's velocity).
// Counts (atomic): [markers stopped or pushed, markers inside after,
// control particles stopped or pushed, vortices stopped or pushed].
// Twin: sim::stages::colliders::collide.
#include "shared/collider.wgsl"

struct CollideRange {
    // (particles in this range, kind: 0 markers / 1 controls / 2 vortices,
    //  march from `old` (1) or only push out (0), 0).
    r: vec4<u32>,
}

// Bindings 0, 1: cp, csdf (shared/collider.wgsl).
@group(0) @binding(2) var<uniform> cr: CollideRange;
@group(0) @binding(3) var<storage, read> old: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> velocities: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> counts: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= cr.r.x) {
        return;
    }
    let p = positions[i];
    let x1 = p.xyz;
    if (!wisp_is_finite3(x1)) {
        return;
    }
    let eps = cp.tune.y;
    var x = x1;
    var contact = false;
    var which = 0u;
    if (cr.r.z == 1u) {
        let x0 = old[i].xyz;
        if (wisp_is_finite3(x0) && union_sdf(x0, &which).x > 0.25 * eps) {
            let seg = x1 - x0;
            let len = length(seg);
            if (len > 0.0) {
                let dir = seg / len;
                var t = 0.0;
                for (var k = 0u; k < COLLIDER_MARCH; k++) {
                    let q = x0 + dir * t;
                    let d = union_sdf(q, &which).x;
                    if (d <= 0.25 * eps) {
                        x = q;
                        contact = true;
                        break;
                    }
                    t += d;
                    if (t >= len) {
                        break;
                    }
                    if (k + 1u == COLLIDER_MARCH) {
                        // Out of steps short of the end: stop where the
                        // segment is known to be clear.
                        x = x0 + dir * t;
                        contact = true;
                    }
                }
            }
        }
    }
    var d = union_sdf(x, &which);
    for (var k = 0u; k < COLLIDER_PUSH; k++) {
        if (d.x >= 0.5 * eps) {
            break;
        }
        x = x + d.yzw * collider_push(which, x, d.x, eps);
        contact = true;
        d = union_sdf(x, &which);
    }
    if (d.x < 0.5 * eps && cp.colliders[which].kind.x == COLLIDER_MESH) {
        x = collider_escape(which, x, eps);
        d = union_sdf(x, &which);
    }
    if (d.x < 0.0 && cr.r.z == 1u) {
        let x0 = old[i].xyz;
        if (wisp_is_finite3(x0)) {
            var w0 = 0u;
            let d0 = union_sdf(x0, &w0);
            if (d0.x >= 0.0) {
                x = x0;
                d = d0;
                which = w0;
            }
        }
    }
    if (contact) {
        positions[i] = vec4<f32>(x, p.w);
        let v = velocities[i];
        velocities[i] = vec4<f32>(collider_slip(which, x, d.yzw, v.xyz), v.w);
        atomicAdd(&counts[select(select(3u, 2u, cr.r.y == 1u), 0u, cr.r.y == 0u)], 1u);
    }
    if (cr.r.y == 0u && d.x < 0.0) {
        atomicAdd(&counts[1], 1u);
    }
}
