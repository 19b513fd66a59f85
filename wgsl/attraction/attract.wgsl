// Attraction of each control particle to its target, damping, and Euler
// integration of its own position; in substeps when the attraction's spring
// would not be resolved by one step a frame (see Scene::attract_substeps).
// With target strengths (frame.strength_mode != 0) each particle's pull is
// scaled by its strength s and its damping by min(s, 1); otherwise the
// paper's attraction, untouched. Twin: sim::stages::attraction::attract.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> assign: array<u32>;
@group(0) @binding(4) var<storage, read_write> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> ctrl_vel: array<vec4<f32>>;
@group(0) @binding(6) var<uniform> frame: FrameParams;
@group(0) @binding(7) var<storage, read> target_local: array<vec4<f32>>;

// F = (t - c)/d * saturate((d - A_phi) * A_rho) * S_a, zero at d = 0: the one
// place the force is written (twin: attraction::force).
fn attraction_force(t: vec3<f32>, c: vec3<f32>) -> vec3<f32> {
    let delta = t - c;
    let d = length(delta);
    var f = vec3<f32>(0.0);
    if (d > 0.0) {
        let w = saturate((d - sim.attraction_offset) * sim.attraction_ramp);
        f = delta / d * (w * sim.attraction);
    }
    return f;
}

// The strength of target particle j: the target's at this frame, times the
// ramp over the particle's local position, or its painted value (w of its
// local position, from target_paint.wgsl) (twin: attraction::strength).
fn strength(j: u32) -> f32 {
    var s = frame.strength.x;
    let a = frame.strength_values.x;
    let b = frame.strength_values.y;
    if (frame.strength_mode == 2u) {
        let along = dot(target_local[j].xyz, frame.strength_axis.xyz);
        let t = saturate((along - frame.strength.y) * frame.strength.z);
        s = s * (a + (b - a) * t);
    } else if (frame.strength_mode == 3u) {
        s = s * (a + (b - a) * target_local[j].w);
    }
    return s;
}

// The attraction with a strength s: the pull times s, damping times min(s, 1)
// (a released particle, s = 0, keeps its momentum for the forces to change).
fn attract_strength(i: u32, t: vec3<f32>, s: f32) {
    let damp = sim.damping * min(s, 1.0);
    if (sim.attract_substeps <= 1u) {
        let c = ctrl_pos[i].xyz;
        let v = (ctrl_vel[i].xyz + attraction_force(t, c) * (s * sim.dt)) * (1.0 - damp);
        ctrl_vel[i] = vec4<f32>(v, 0.0);
        ctrl_pos[i] = vec4<f32>(c + v * sim.dt, 0.0);
        return;
    }
    let h = sim.dt / f32(sim.attract_substeps);
    // The velocity kept per substep: (1 - damp)^(1/n), the paper's at s >= 1.
    var keep = sim.attract_keep;
    if (s < 1.0) {
        keep = pow(1.0 - damp, 1.0 / f32(sim.attract_substeps));
    }
    var c = ctrl_pos[i].xyz;
    var v = ctrl_vel[i].xyz;
    for (var k = 0u; k < sim.attract_substeps; k++) {
        v = (v + attraction_force(t, c) * (s * h)) * keep;
        c = c + v * h;
    }
    ctrl_vel[i] = vec4<f32>(v, 0.0);
    ctrl_pos[i] = vec4<f32>(c, 0.0);
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= counters[0]) {
        return;
    }
    let t = targets[assign[i]].xyz;
    if (frame.strength_mode != 0u) {
        attract_strength(i, t, strength(assign[i]));
        return;
    }
    if (sim.attract_substeps <= 1u) {
        let c = ctrl_pos[i].xyz;
        let v = (ctrl_vel[i].xyz + attraction_force(t, c) * sim.dt) * (1.0 - sim.damping);
        ctrl_vel[i] = vec4<f32>(v, 0.0);
        ctrl_pos[i] = vec4<f32>(c + v * sim.dt, 0.0);
        return;
    }
    // A stiff attraction or a long frame: substeps keep the spring resolved.
    let h = sim.dt / f32(sim.attract_substeps);
    var c = ctrl_pos[i].xyz;
    var v = ctrl_vel[i].xyz;
    for (var k = 0u; k < sim.attract_substeps; k++) {
        v = (v + attraction_force(t, c) * h) * sim.attract_keep;
        c = c + v * h;
    }
    ctrl_vel[i] = vec4<f32>(v, 0.0);
    ctrl_pos[i] = vec4<f32>(c, 0.0);
}
