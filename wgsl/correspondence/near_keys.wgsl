// Near swap pairs (control.swap_pairs = "near"), once a frame before the swap
// batches: the Morton key of each live control particle's fixed-point
// position (dead ones sort last) and its index, for the radix sort that puts
// the control particles in curve order. Twin: sim::stages::correspondence::near_keys.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= sim.n_controls) {
        return;
    }
    let live = i < min(counters[0], sim.n_controls);
    keys[i] = select(0xffffffffu, morton(sim.grid, sim.quant_scale, ctrl_pos[i].xyz), live);
    vals[i] = i;
}
