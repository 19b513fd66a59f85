// A target switch, step 1: Morton keys of the live control particles' and the
// new target particles' fixed-point positions (dead controls sort last), so a
// sort of each puts both in one space-filling-curve order (`morton`, shared/sim.wgsl). Twin: sim::stages::target_switch::switch_keys.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> ckeys: array<u32>;
@group(0) @binding(5) var<storage, read_write> cvals: array<u32>;
@group(0) @binding(6) var<storage, read_write> tkeys: array<u32>;
@group(0) @binding(7) var<storage, read_write> tvals: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= sim.n_controls) {
        return;
    }
    let live = i < min(counters[0], sim.n_controls);
    ckeys[i] = select(0xffffffffu, morton(sim.grid, sim.quant_scale, ctrl_pos[i].xyz), live);
    cvals[i] = i;
    tkeys[i] = morton(sim.grid, sim.quant_scale, targets[i].xyz);
    tvals[i] = i;
}
