// Occlusion: each live marker counts the texels of its K x K neighbourhood
// that lie in front of it (by more than the bias); the fraction is its shadow
// this frame, smoothed over frames per marker. Dispatched once per range of
// markers (one piece of each marker buffer). The occluder counts themselves
// are written only when asked (rp.occluders; twin tests): the next frame
// needs only the shade. The shadow map is read through a 2-D texture (r32uint,
// a copy of the map's buffer, which shadow_map.wgsl fills with atomics): a
// CPU driver fetches a texel for all its lanes at once, where a storage-
// buffer load is a loop over them. Twin: sim::stages::render::occlusion::occlusion.
#include "shared/render.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RenderParams;
@group(0) @binding(3) var<uniform> range: RangeParams;
@group(0) @binding(4) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(5) var shadow: texture_2d<u32>;
@group(0) @binding(6) var<storage, read_write> occluders: array<u32>;
@group(0) @binding(7) var<storage, read_write> shade: array<f32>;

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
    var count = 0u;
    if (t.x >= 0) {
        let k = i32(rp.kernel / 2u);
        let res = i32(rp.shadow_res);
        for (var dy = -k; dy <= k; dy++) {
            for (var dx = -k; dx <= k; dx++) {
                let x = t.x + dx;
                let y = t.y + dy;
                if (x < 0 || y < 0 || x >= res || y >= res) {
                    continue;
                }
                let s = textureLoad(shadow, vec2<i32>(x, y), 0).r;
                if (s != 0u && i32(~s) < i32(t.depth) - rp.bias) {
                    count += 1u;
                }
            }
        }
    }
    if (rp.occluders != 0u) {
        occluders[li] = count;
    }
    let f = f32(count) / f32(rp.kernel * rp.kernel);
    let old = shade[li];
    // NaN: the marker's first rendered frame.
    shade[li] = select(rp.smoothing * old + (1.0 - rp.smoothing) * f, f, !wisp_is_finite(old));
}
