// Render parameters and the fixed-point light/camera projections; twins in src/sim/stages/render/mod.rs.
// Marker positions are quantised relative to the domain centre
// (one subtraction and one product, which nothing can fuse) and projected on
// integer axes, so shadow texels, light depths and camera depth keys are the
// same bits on every backend and in the twin.
#include "shared/sim.wgsl"

struct RenderParams {
    // Light basis (u, v: the map's axes; w: the direction light travels) and the
    // camera's forward axis, each as round(axis * 2^14).
    light_u: vec4<i32>,
    light_v: vec4<i32>,
    light_w: vec4<i32>,
    cam_f: vec4<i32>,
    // Domain centre (xyz) and 2^12 / R, R the domain's half-diagonal (w).
    centre: vec4<f32>,
    view_proj: mat4x4<f32>,
    // rgb and peak opacity.
    color: vec4<f32>,
    background: vec4<f32>,
    n_markers: u32,
    shadow_res: u32,
    shadow_log2: u32,
    kernel: u32,
    smoothing: f32,
    strength: f32,
    particle_size: f32,
    // Pixels per domain unit at view depth 1: height / (2 tan(fov / 2)).
    px_scale: f32,
    width: u32,
    height: u32,
    // Depth units a texel must be in front by to occlude.
    bias: i32,
    // Bits of the depth keys the back-to-front sort compares (8 to 32).
    depth_bits: u32,
    // 1: occlusion also writes each marker's occluder count (twin tests);
    // simulations keep only the smoothed shade.
    occluders: u32,
}

const RQ_LIMIT: i32 = 8192;

fn render_q(r: RenderParams, p: vec3<f32>) -> vec3<i32> {
    let u = floor((p - r.centre.xyz) * r.centre.w);
    return vec3<i32>(clamp(u, vec3<f32>(-f32(RQ_LIMIT)), vec3<f32>(f32(RQ_LIMIT))));
}

fn idot(a: vec3<i32>, b: vec4<i32>) -> i32 {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

// Light-space texel (x, y), or x = -1 when outside the map, and depth key.
struct LightTexel {
    x: i32,
    y: i32,
    depth: u32,
}

fn light_texel(r: RenderParams, q: vec3<i32>, h: u32) -> LightTexel {
    // A jitter of up to half a texel either way, from the marker's hash.
    let sh = 27u - r.shadow_log2;
    let half = 1 << (sh - 1u);
    let jx = i32(h & ((1u << sh) - 1u)) - half;
    let jy = i32(wisp_next(h, 1u) & ((1u << sh) - 1u)) - half;
    var t: LightTexel;
    let res = i32(r.shadow_res);
    t.x = ((idot(q, r.light_u) + jx) >> sh) + res / 2;
    t.y = ((idot(q, r.light_v) + jy) >> sh) + res / 2;
    if (t.x < 0 || t.y < 0 || t.x >= res || t.y >= res) {
        t.x = -1;
    }
    t.depth = u32(idot(q, r.light_w) + (1 << 29u));
    return t;
}
