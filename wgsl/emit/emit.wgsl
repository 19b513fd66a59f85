// Emit this frame's markers from their emitters (box or sphere volumes).
// Each marker's position is a pure function of (seed, marker index), so the
// order of emission never matters. Twin: sim::stages::emit::emit.
#include "shared/sim.wgsl"

struct EmitterGpu {
    // xyz centre, w: 0 box, 1 sphere, 2 mesh (emitted by emit_mesh.wgsl).
    center_kind: vec4<f32>,
    // Box: half extents; sphere: radius in x.
    half: vec4<f32>,
    // xyz the new markers' velocity, w the normal speed (surface emitters).
    velocity: vec4<f32>,
}

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<storage, read> emitters: array<EmitterGpu>;
@group(0) @binding(4) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> velocities: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    // This thread's emitter among the frame's emission ranges, and its slot.
    let at = emission_of(frame, wisp_workgroup_index(wid, nwg) * 256u + lid);
    if (at.x >= 8u) {
        return;
    }
    let em = frame.emit[at.x];
    let g = at.y;
    if (g < rp.first || g >= rp.first + rp.len) {
        return;
    }
    let src = emitters[em.z];
    if (src.center_kind.w > 1.5) {
        return;
    }
    let h = wisp_hash(sim.seed, 0u, 1u, g);
    var p: vec3<f32>;
    if (src.center_kind.w < 0.5) {
        let u = vec3<f32>(wisp_u01(wisp_next(h, 0u)), wisp_u01(wisp_next(h, 1u)), wisp_u01(wisp_next(h, 2u)));
        p = src.center_kind.xyz + (u * 2.0 - vec3<f32>(1.0)) * src.half.xyz;
    } else {
        // Rejection in the cube; after 16 misses, the last point pulled inside.
        var q = vec3<f32>(0.0);
        for (var k = 0u; k < 16u; k++) {
            q = vec3<f32>(wisp_u01(wisp_next(h, 3u * k)), wisp_u01(wisp_next(h, 3u * k + 1u)),
                          wisp_u01(wisp_next(h, 3u * k + 2u))) * 2.0 - vec3<f32>(1.0);
            if (dot(q, q) <= 1.0) {
                break;
            }
        }
        if (dot(q, q) > 1.0) {
            q *= 0.5;
        }
        p = src.center_kind.xyz + q * src.half.x;
    }
    positions[g - rp.first] = vec4<f32>(p, 0.0);
    velocities[g - rp.first] = vec4<f32>(src.velocity.xyz, 0.0);
}
