// Emit one mesh emitter's markers of this frame: on its faces (a slot of the
// vertex blend by its weight, a triangle by area through an integer search
// of the slot's cumulative areas, a uniform point of it) or inside it (the
// first of VOLUME_TRIES uniform points of the blended box whose generalized
// winding number exceeds 1/2; a surface point when all miss); then the
// emitter's rigid pose. A marker's velocity is the emitter's plus its normal
// speed along the outward normal (surface). One thread per marker the
// emitter emits; each marker a pure function of (seed, marker index).
// Twin: sim::stages::emit::emit_mesh.
#include "shared/sim.wgsl"
#include "shared/mesh.wgsl"

struct EmitMeshParams {
    emitter: u32,
    surface: u32,
    n_verts: u32,
    n_tris: u32,
    n_nodes: u32,
    n_slots: u32,
    velocity: vec4<f32>,
}

const VOLUME_TRIES: u32 = 128u;

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<uniform> em: EmitMeshParams;
@group(0) @binding(4) var<storage, read> keys: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> tris: array<vec4<u32>>;
@group(0) @binding(6) var<storage, read> topo: array<vec2<u32>>;
@group(0) @binding(7) var<storage, read> nodes: array<BvhNode>;
@group(0) @binding(8) var<storage, read> cdf: array<u32>;
@group(0) @binding(9) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> velocities: array<vec4<f32>>;

fn blend_vertex(a: u32, b: u32, w: f32, v: u32) -> vec3<f32> {
    let ka = keys[a * em.n_verts + v].xyz;
    let kb = keys[b * em.n_verts + v].xyz;
    return ka + (kb - ka) * w;
}

// Node i of the blend; its radius the larger of the two.
fn blend_node(a: u32, b: u32, w: f32, i: u32) -> BvhNode {
    let na = nodes[a * em.n_nodes + i];
    if (a == b) {
        return na;
    }
    let nb = nodes[b * em.n_nodes + i];
    var hi = na.hi + (nb.hi - na.hi) * w;
    hi.w = max(na.hi.w, nb.hi.w);
    return BvhNode(na.lo + (nb.lo - na.lo) * w, hi, na.dipole + (nb.dipole - na.dipole) * w,
                   na.centre + (nb.centre - na.centre) * w);
}

fn emit_winding(a: u32, b: u32, w: f32, q: vec3<f32>) -> f32 {
    var stack: array<u32, MESH_STACK>;
    stack[0] = 0u;
    var top = 1u;
    var wn = 0.0;
    while (top > 0u) {
        top -= 1u;
        let n = stack[top];
        let node = blend_node(a, b, w, n);
        let d = node.centre.xyz - q;
        let dist = length(d);
        if (dist > MESH_BETA * node.hi.w) {
            wn += dot(node.dipole.xyz, d) / (4.0 * MESH_PI * dist * dist * dist);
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
                wn += tri_winding(blend_vertex(a, b, w, tri.x) - q, blend_vertex(a, b, w, tri.y) - q,
                                  blend_vertex(a, b, w, tri.z) - q);
            }
        }
    }
    return wn;
}

// The first triangle of the slot whose cumulative area exceeds x.
fn pick_triangle(slot: u32, x: u32) -> u32 {
    let base = slot * em.n_tris;
    var lo = 0u;
    var hi = em.n_tris - 1u;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (cdf[base + mid] > x) {
            hi = mid;
        } else {
            lo = mid + 1u;
        }
    }
    return lo;
}

fn emitter_to_world(f: EmitterFrame, l: vec3<f32>) -> vec3<f32> {
    let s = l * f.pos_scale.w;
    return f.pos_scale.xyz + f.rot_x.xyz * s.x + f.rot_y.xyz * s.y + f.rot_z.xyz * s.z;
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let r = frame.emit[em.emitter];
    if (t >= r.y) {
        return;
    }
    let g = r.x + t;
    if (g < rp.first || g >= rp.first + rp.len) {
        return;
    }
    let f = frame.emitters[em.emitter];
    let w = f.blend.x;
    let a = u32(f.blend.y);
    let b = u32(f.blend.z);
    let h = wisp_hash(sim.seed, 0u, 1u, g);
    var slot = a;
    if (wisp_u01(wisp_next(h, 0u)) < w) {
        slot = b;
    }
    let tri = tris[pick_triangle(slot, wisp_next(h, 1u) >> 1u)];
    let va = blend_vertex(a, b, w, tri.x);
    let vb = blend_vertex(a, b, w, tri.y);
    let vc = blend_vertex(a, b, w, tri.z);
    let s = sqrt(wisp_u01(wisp_next(h, 2u)));
    let r2 = wisp_u01(wisp_next(h, 3u));
    var l = va * (1.0 - s) + vb * (s * (1.0 - r2)) + vc * (s * r2);
    var vel = em.velocity.xyz;
    if (em.surface == 1u) {
        let n = cross(vb - va, vc - va);
        let nw = f.rot_x.xyz * n.x + f.rot_y.xyz * n.y + f.rot_z.xyz * n.z;
        let len = length(nw);
        if (len > 0.0) {
            vel += nw / len * em.velocity.w;
        }
    } else {
        let root = blend_node(a, b, w, 0u);
        for (var k = 0u; k < VOLUME_TRIES; k++) {
            let u = vec3<f32>(wisp_u01(wisp_next(h, 8u + 3u * k)), wisp_u01(wisp_next(h, 9u + 3u * k)),
                              wisp_u01(wisp_next(h, 10u + 3u * k)));
            let q = root.lo.xyz + (root.hi.xyz - root.lo.xyz) * u;
            if (emit_winding(a, b, w, q) > 0.5) {
                l = q;
                break;
            }
        }
    }
    positions[g - rp.first] = vec4<f32>(emitter_to_world(f, l), 0.0);
    velocities[g - rp.first] = vec4<f32>(vel, 0.0);
}
