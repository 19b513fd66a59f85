// Stochastic shadow map: every live marker writes its light-space depth at its
// (jittered) texel by an atomic minimum, stored inverted so a zero-cleared map
// is empty. Integer keys and order-free atomics: exact against the twin.
// Dispatched once per range of markers (one piece of the positions).
// Twin: sim::stages::render::shadow_map::shadow_map.
#include "shared/render.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RenderParams;
@group(0) @binding(3) var<uniform> range: RangeParams;
@group(0) @binding(4) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> shadow: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let li = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let i = range.first + li;
    if (li >= range.len || i >= rp.n_markers) {
        return;
    }
    let p = positions[li].xyz;
    if (!wisp_is_finite3(p)) {
        return;
    }
    let t = light_texel(rp, render_q(rp, p), wisp_hash(sim.seed, frame.frame, 7u, i));
    if (t.x < 0) {
        return;
    }
    atomicMax(&shadow[u32(t.y) * rp.shadow_res + u32(t.x)], ~t.depth);
}
