// Wind, buoyancy and curl noise on the control particles, in the order the
// scene lists them. Twin: sim::stages::forces::control_forces.
#include "shared/forces.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> forces: ForceParams;
@group(0) @binding(3) var<storage, read> counters: array<u32>;
@group(0) @binding(4) var<storage, read_write> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> ctrl_vel: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= counters[0]) {
        return;
    }
    let c = ctrl_pos[i].xyz;
    var v = ctrl_vel[i].xyz;
    var flow = vec3<f32>(0.0);
    for (var k = 0u; k < frame.n_forces; k++) {
        let m = frame.forces[k].x;
        if (m == 0.0) {
            continue;
        }
        let f = forces.forces[k];
        if (f.kind.x == FORCE_WIND) {
            // Exact relaxation towards the wind's velocity: stable for any drag.
            let w = region_weight(f, c).w * m;
            let keep = exp(-f.extra.x * w * sim.dt);
            v = f.vector.xyz + (v - f.vector.xyz) * keep;
        } else if (f.kind.x == FORCE_BUOYANCY) {
            let w = region_weight(f, c).w * m;
            v = v + f.vector.xyz * (w * sim.dt);
        } else {
            // A flow carries the particle; it is not momentum.
            flow += curl_velocity(sim.seed, frame, f, c);
        }
    }
    ctrl_vel[i] = vec4<f32>(v, 0.0);
    ctrl_pos[i] = vec4<f32>(c + flow * sim.dt, 0.0);
}
