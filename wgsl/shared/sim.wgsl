// Simulation-wide structs shared by the stage kernels; twins in src/sim/params.rs and src/sim/shared.rs.
#include "shared/grid.wgsl"
#include "shared/rng.wgsl"

// Constant for a run (one uniform buffer, written once).
struct SimParams {
    grid: Grid,
    // Coarse grid of Shepard bins (cell >= r_v, so a cell sees 3x3x3 bins).
    bins: Grid,
    n_markers: u32,     // marker capacity (every emitter's markers)
    n_controls: u32,    // N: control capacity and target count
    seed: u32,
    control_radius_cells: u32,
    dt: f32,
    attraction: f32,
    attraction_offset: f32,
    attraction_ramp: f32,
    damping: f32,
    velocity_radius: f32,
    epsilon: f32,
    tries: u32,
    // 2^QUANT_BITS / (largest domain extent): fixed-point positions for swap tests.
    quant_scale: f32,
    // Fixed-point units per control particle in the placement potential.
    potential_scale: f32,
    // Attraction substeps per frame (CFL-style: the attraction's spring,
    // stiffness attraction * attraction_ramp, stays resolved), and the
    // velocity kept per substep, (1 - damping)^(1 / substeps).
    attract_substeps: u32,
    attract_keep: f32,
}

// The target's pose and shape on one frame.
struct TargetFrame {
    // Rotation matrix columns (xyz), and position (xyz) + uniform scale (w).
    rot_x: vec4<f32>,
    rot_y: vec4<f32>,
    rot_z: vec4<f32>,
    pos_scale: vec4<f32>,
    // Shape parameters (see scene::Shape::gpu) and kind in `kind`.
    shape: vec4<f32>,
    kind: u32,
    // Which entry of the scene's target sequence (hash stream of its samples).
    target_id: u32,
    _pad0: u32,
    _pad1: u32,
}

// Varies per frame (copied from a host-written ring slot at the frame's start).
struct FrameParams {
    tgt: TargetFrame,
    frame: u32,
    // Markers emitted so far (through this frame's emission).
    n_emitted: u32,
    // Redistribution picks this frame (<= n_emitted).
    redistribute_count: u32,
    // Dart acceptance: density_ratio * (N / n_emitted) * potential_scale.
    place_threshold: f32,
    // Per emitter: (first marker emitted this frame, count, emitter, markers
    // it has emitted through this frame). Each emitter fills its own slot
    // range, so the emitted markers are one prefix per emitter, not one prefix.
    emit: array<vec4<u32>, 8>,
    // The attraction's path: 0 the paper's global pull, 1 one strength for
    // the target's particles, 2 that strength times a ramp, 3 times each
    // particle's painted value (attract.wgsl, target_paint.wgsl).
    strength_mode: u32,
    // Forces of the scene (forces/*.wgsl).
    n_forces: u32,
    // (strength at this frame, ramp from, 1 / (to - from), 0).
    strength: vec4<f32>,
    // The ramp's unit axis in the target's local coordinates.
    strength_axis: vec4<f32>,
    // The ramp's values at from and at to (painted: at 0 and at 1).
    strength_values: vec4<f32>,
    // Per force: (strength multiplier, curl-noise blend b, curl-noise potential factor, 0).
    forces: array<vec4<f32>, 16>,
    // Per force: the curl-noise pattern k (4 forces a vector).
    force_slices: array<vec4<u32>, 4>,
    // Per emitter: a mesh emitter's pose and vertex blend (emit/emit_mesh.wgsl).
    emitters: array<EmitterFrame, 8>,
}

// A mesh emitter on one frame (twin: sim::params::EmitterFrame).
struct EmitterFrame {
    // Rotation matrix columns (xyz), and position (xyz) + uniform scale (w).
    rot_x: vec4<f32>,
    rot_y: vec4<f32>,
    rot_z: vec4<f32>,
    pos_scale: vec4<f32>,
    // (blend weight w, vertex slot a, slot b, 0).
    blend: vec4<f32>,
}

// Emission thread t of this frame: (the index into f.emit of its emitter's
// range, its marker slot), or x = 8 when t is past the frame's emission.
// Shared by emit.wgsl and emit_color.wgsl (twin: FrameParams::emission).
fn emission_of(f: FrameParams, t0: u32) -> vec2<u32> {
    var t = t0;
    for (var e = 0u; e < 8u; e++) {
        let c = f.emit[e].y;
        if (t < c) {
            return vec2<u32>(e, f.emit[e].x + t);
        }
        t -= c;
    }
    return vec2<u32>(8u, 0u);
}

// The particle range one dispatch may touch (particle buffers are bound in
// ranges no larger than a storage binding); emit, advect, redistribute and
// marker_stats.
struct RangeParams {
    // Global index of the first particle bound, and how many are bound.
    first: u32,
    len: u32,
    // Index of this range's first workgroup in partials (marker_stats).
    group_base: u32,
    // A uniform's struct is a multiple of 16 bytes (the host's encase adds it).
    _pad: u32,
}

// One batch of dart throwing (place_darts, place_commit).
struct BatchParams {
    // Coarse grid dims and the coarse cell size in fine cells.
    coarse: vec3<u32>,
    size: u32,
    // Parity of this batch's colour per axis.
    colour: vec3<u32>,
    // Coarse cells of this colour (threads).
    count: u32,
    // Coarse cells of this colour along each axis.
    per_axis: vec3<u32>,
    // Index of this batch within the placement (a hash stream of its own).
    batch: u32,
}

const QUANT_BITS: u32 = 14u;
const QUANT_MAX: i32 = 16384;

fn target_to_local(t: TargetFrame, p: vec3<f32>) -> vec3<f32> {
    let d = p - t.pos_scale.xyz;
    // Transpose of the rotation, then undo the scale.
    return vec3<f32>(dot(t.rot_x.xyz, d), dot(t.rot_y.xyz, d), dot(t.rot_z.xyz, d)) / t.pos_scale.w;
}

fn target_to_world(t: TargetFrame, l: vec3<f32>) -> vec3<f32> {
    let s = l * t.pos_scale.w;
    return t.pos_scale.xyz + t.rot_x.xyz * s.x + t.rot_y.xyz * s.y + t.rot_z.xyz * s.z;
}

// Kind of a mesh target: its signed distance is a grid (mesh_sdf.wgsl), not a formula.
const TARGET_MESH: u32 = 4u;

// Signed distance to the analytic shape in local coordinates.
fn shape_sdf(kind: u32, s: vec4<f32>, p: vec3<f32>) -> f32 {
    switch kind {
        case 0u: { return length(p) - s.x; }
        case 1u: {
            let q = abs(p) - s.xyz;
            return length(max(q, vec3<f32>(0.0))) + min(max(q.x, max(q.y, q.z)), 0.0);
        }
        case 2u: {
            let q = vec2<f32>(length(p.xz) - s.x, p.y);
            return length(q) - s.y;
        }
        default: {
            let y = clamp(p.y, -s.x, s.x);
            return length(p - vec3<f32>(0.0, y, 0.0)) - s.y;
        }
    }
}

// World-space signed distance to the posed target.
fn target_sdf(t: TargetFrame, p: vec3<f32>) -> f32 {
    return shape_sdf(t.kind, t.shape, target_to_local(t, p)) * t.pos_scale.w;
}

// Uniform integer in [0, n) for n <= 65536, exact in 32 bits.
fn wisp_below(h: u32, n: u32) -> u32 {
    return ((h >> 16u) * n) >> 16u;
}

// A keyed bijection of [0, n): a 4-round Feistel network on the smallest even
// power of two >= n, cycle-walked into range. Every pair of indices can be
// adjacent under some key, so batches of pairs drawn from it reach every pair.
fn wisp_permute(x_in: u32, n: u32, key: u32) -> u32 {
    var bits = 2u;
    while ((1u << bits) < n) {
        bits += 2u;
    }
    let half = bits / 2u;
    let mask = (1u << half) - 1u;
    var x = x_in;
    loop {
        var l = x >> half;
        var r = x & mask;
        for (var round = 0u; round < 4u; round++) {
            let f = wisp_mix(r ^ wisp_next(key, round)) & mask;
            let t = l ^ f;
            l = r;
            r = t;
        }
        x = (l << half) | r;
        if (x < n) {
            break;
        }
    }
    return x;
}

fn quantize(g: Grid, scale: f32, p: vec3<f32>) -> vec3<i32> {
    let u = floor((p - g.origin) * scale);
    return vec3<i32>(clamp(u, vec3<f32>(0.0), vec3<f32>(f32(QUANT_MAX))));
}

fn dist2_q(a: vec3<i32>, b: vec3<i32>) -> u32 {
    let d = vec3<u32>(abs(a - b));
    return d.x * d.x + d.y * d.y + d.z * d.z;
}

// The slot of the j-th emitted marker (j < n_emitted), counting emitter by
// emitter: each emitter's emitted markers are the start of its slot range.
fn emitted_slot(frame: FrameParams, j: u32) -> u32 {
    var left = j;
    for (var e = 0u; e < 8u; e++) {
        let em = frame.emit[e];
        if (left < em.w) {
            return em.x + em.y - em.w + left;
        }
        left -= em.w;
    }
    return j;
}

// Spread the low 10 bits of x to every third bit.
fn spread3(x_in: u32) -> u32 {
    var x = x_in & 0x3ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    x = (x | (x << 2u)) & 0x09249249u;
    return x;
}

// 30-bit Morton key of a fixed-point position (the target switch's curve and
// the near swap pairs'). Twin: sim::stages::target_switch::morton.
fn morton(g: Grid, scale: f32, p: vec3<f32>) -> u32 {
    let q = vec3<u32>(quantize(g, scale, p)) >> vec3<u32>(QUANT_BITS - 10u);
    let c = min(q, vec3<u32>(1023u));
    return spread3(c.x) | (spread3(c.y) << 1u) | (spread3(c.z) << 2u);
}
