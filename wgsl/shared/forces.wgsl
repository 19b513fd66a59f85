// Wind, buoyancy and curl noise (scenes with [[force]]); twin: src/sim/stages/forces.rs.
#include "shared/sim.wgsl"

const FORCE_WIND: u32 = 0u;
const FORCE_BUOYANCY: u32 = 1u;
const FORCE_CURL: u32 = 2u;
const REGION_BOX: u32 = 1u;
const REGION_SPHERE: u32 = 2u;
// rng::stage::CURL_NOISE: components 8 .. 8 + 3 * 16.
const CURL_NOISE_STAGE: u32 = 8u;

struct Force {
    // (kind, region shape, index of the force, 0).
    kind: vec4<u32>,
    // Wind: velocity; buoyancy: acceleration; curl: (amplitude, scale, speed, 1 / scale).
    vector: vec4<f32>,
    // Region centre, falloff (w).
    center: vec4<f32>,
    // Region half extents (box) or radius (x), 1 / falloff (w; 0: hard edge).
    size: vec4<f32>,
    // (wind drag, 0, 0, 0).
    extra: vec4<f32>,
}

struct ForceParams {
    // (forces, curl-noise forces, noise_field accumulates into dst, 0).
    count: vec4<u32>,
    forces: array<Force, 16>,
}

// The gradient at lattice point c of component comp of pattern slice; each
// coordinate (byte + 1/2) / 128 - 1, exact in f32.
fn lattice_gradient(seed: u32, slice: u32, comp: u32, c: vec3<i32>) -> vec3<f32> {
    let key = wisp_mix(bitcast<u32>(c.x) ^ wisp_mix(bitcast<u32>(c.y) ^ wisp_mix(bitcast<u32>(c.z))));
    let h = wisp_hash(seed, slice, CURL_NOISE_STAGE + comp, key);
    let b = vec3<f32>(vec3<u32>(h & 255u, (h >> 8u) & 255u, (h >> 16u) & 255u));
    return b * (1.0 / 128.0) - vec3<f32>(127.5 / 128.0);
}

struct Noise {
    value: f32,
    grad: vec3<f32>,
}

// Perlin gradient noise (quintic fade) and its analytic gradient at p.
fn gradient_noise(seed: u32, slice: u32, comp: u32, p: vec3<f32>) -> Noise {
    let i = floor(p);
    let f = p - i;
    let ic = vec3<i32>(i);
    let u = f * f * f * (f * (f * 6.0 - vec3<f32>(15.0)) + vec3<f32>(10.0));
    let du = 30.0 * f * f * (f * (f - vec3<f32>(2.0)) + vec3<f32>(1.0));
    var n = 0.0;
    var g = vec3<f32>(0.0);
    for (var corner = 0u; corner < 8u; corner++) {
        let o = vec3<u32>(corner & 1u, (corner >> 1u) & 1u, (corner >> 2u) & 1u);
        let gr = lattice_gradient(seed, slice, comp, ic + vec3<i32>(o));
        let d = f - vec3<f32>(o);
        let v = gr.x * d.x + gr.y * d.y + gr.z * d.z;
        let w3 = select(vec3<f32>(1.0) - u, u, o == vec3<u32>(1u));
        let d3 = select(-du, du, o == vec3<u32>(1u));
        let w = w3.x * w3.y * w3.z;
        n += w * v;
        g += w * gr + v * vec3<f32>(d3.x * w3.y * w3.z, w3.x * d3.y * w3.z, w3.x * w3.y * d3.z);
    }
    return Noise(n, g);
}

struct Weight {
    w: f32,
    grad: vec3<f32>,
}

// The region's weight at x (1 inside, 3s^2 - 2s^3 over the falloff) and its gradient.
fn region_weight(f: Force, x: vec3<f32>) -> Weight {
    let d = x - f.center.xyz;
    var sdf = 0.0;
    var grad = vec3<f32>(0.0);
    if (f.kind.y == REGION_BOX) {
        let q = abs(d) - f.size.xyz;
        let o = max(q, vec3<f32>(0.0));
        let l = length(o);
        sdf = l + min(max(q.x, max(q.y, q.z)), 0.0);
        if (l > 0.0) {
            grad = select(vec3<f32>(1.0), vec3<f32>(-1.0), d < vec3<f32>(0.0)) * o / l;
        }
    } else if (f.kind.y == REGION_SPHERE) {
        let l = length(d);
        sdf = l - f.size.x;
        if (l > 0.0) {
            grad = d / l;
        }
    } else {
        return Weight(1.0, vec3<f32>(0.0));
    }
    if (sdf <= 0.0) {
        return Weight(1.0, vec3<f32>(0.0));
    }
    let s = 1.0 - sdf * f.size.w;
    if (s <= 0.0) {
        return Weight(0.0, vec3<f32>(0.0));
    }
    return Weight(s * s * (3.0 - 2.0 * s), grad * (-6.0 * s * (1.0 - s) * f.size.w));
}

// Force f's curl-noise flow at x: curl(w * P * psi(x / scale)), patterns k
// and k + 1 blended by b (fr: the frame's parameters).
fn curl_velocity(seed: u32, fr: FrameParams, f: Force, x: vec3<f32>) -> vec3<f32> {
    let i = f.kind.z;
    let fv = fr.forces[i];
    let b = fv.y;
    let p = fv.z;
    let slice = fr.force_slices[i / 4u][i % 4u];
    let inv = f.vector.w;
    let xi = x * inv;
    var psi = vec3<f32>(0.0);
    var grad: array<vec3<f32>, 3>;
    for (var j = 0u; j < 3u; j++) {
        let comp = i * 3u + j;
        var nz = gradient_noise(seed, slice, comp, xi);
        if (b != 0.0) {
            let n1 = gradient_noise(seed, slice + 1u, comp, xi);
            nz.value += (n1.value - nz.value) * b;
            nz.grad += (n1.grad - nz.grad) * b;
        }
        psi[j] = nz.value * p;
        grad[j] = nz.grad * (p * inv);
    }
    let curl = vec3<f32>(grad[2].y - grad[1].z, grad[0].z - grad[2].x, grad[1].x - grad[0].y);
    let rw = region_weight(f, x);
    return rw.w * curl + cross(rw.grad, psi);
}
