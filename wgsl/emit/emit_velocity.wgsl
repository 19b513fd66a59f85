// The new smoke's velocity per cell, for placement: every marker emitted this
// frame adds its velocity in fixed point (round(v * scale), at most limit a
// component, so a frame's sums cannot overflow) and a count of one to its
// cell. Integer sums do not depend on order. The grid is cleared at each
// frame's start; place_commit starts a control particle at its cell's mean.
// Twin: sim::stages::emit::emit_velocity.
#include "shared/sim.wgsl"

struct EmitVelParams {
    scale: f32,
    inv_scale: f32,
    limit: i32,
}

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<uniform> ev: EmitVelParams;
@group(0) @binding(4) var<storage, read> positions: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> velocities: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> emit_vel: array<atomic<i32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let at = emission_of(frame, wisp_workgroup_index(wid, nwg) * 256u + lid);
    if (at.x >= 8u) {
        return;
    }
    let i = at.y;
    if (i < rp.first || i >= rp.first + rp.len) {
        return;
    }
    let c = grid_cell_of(sim.grid, positions[i - rp.first].xyz);
    if (c >= sim.grid.n_cells) {
        return;
    }
    let q = clamp(vec3<i32>(round(velocities[i - rp.first].xyz * ev.scale)), vec3<i32>(-ev.limit), vec3<i32>(ev.limit));
    atomicAdd(&emit_vel[4u * c], q.x);
    atomicAdd(&emit_vel[4u * c + 1u], q.y);
    atomicAdd(&emit_vel[4u * c + 2u], q.z);
    atomicAdd(&emit_vel[4u * c + 3u], 1);
}
