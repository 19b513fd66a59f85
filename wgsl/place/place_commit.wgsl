// Dart throwing, step 2 of a batch: accepted darts become control particles in
// slots count + (exclusive scan of the accept flags), in coarse-cell order, up
// to N; each adds its integer tent footprint to the potential. Integer atomic
// sums do not depend on order. Twin: sim::stages::place::place_commit.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> bp: BatchParams;
@group(0) @binding(2) var<storage, read> flags: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read> darts: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> counters: array<u32>;
@group(0) @binding(6) var<storage, read_write> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> ctrl_vel: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> potential: array<atomic<i32>>;
// The new smoke's velocity sums (emit_velocity.wgsl), or a one-element
// stand-in in scenes whose emitters do not move their smoke.
struct EmitVelParams {
    scale: f32,
    inv_scale: f32,
    limit: i32,
}
@group(0) @binding(9) var<uniform> ev: EmitVelParams;
@group(0) @binding(10) var<storage, read> emit_vel: array<vec4<i32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= bp.count || flags[k] == 0u) {
        return;
    }
    let slot = counters[0] + offsets[k];
    if (slot >= sim.n_controls) {
        return;
    }
    let d = darts[k];
    ctrl_pos[slot] = vec4<f32>(d.xyz, 0.0);
    ctrl_vel[slot] = vec4<f32>(0.0);
    let g = sim.grid;
    // Among new smoke of a moving emitter: its cell's mean velocity.
    if (arrayLength(&emit_vel) >= g.n_cells) {
        let e = emit_vel[bitcast<u32>(d.w)];
        if (e.w > 0) {
            ctrl_vel[slot] = vec4<f32>(vec3<f32>(e.xyz) / f32(e.w) * ev.inv_scale, 0.0);
        }
    }
    let c = vec3<i32>(grid_coord(g, bitcast<u32>(d.w)));
    let r = i32(sim.control_radius_cells);
    let r1 = u32(r + 1);
    let norm = r1 * r1 * r1 * r1 * r1 * r1;
    let scale = u32(sim.potential_scale);
    for (var dz = -r; dz <= r; dz++) {
        for (var dy = -r; dy <= r; dy++) {
            for (var dx = -r; dx <= r; dx++) {
                let q = c + vec3<i32>(dx, dy, dz);
                if (!grid_in(g, q)) {
                    continue;
                }
                let w = (r1 - u32(abs(dx))) * (r1 - u32(abs(dy))) * (r1 - u32(abs(dz)));
                atomicAdd(&potential[grid_index(g, vec3<u32>(q))], i32(w * scale / norm));
            }
        }
    }
}
