// A target switch, step 1: Morton keys of the live control particles' and the
// new target particles' fixed-point positions (dead controls sort last), so a
// sort of each puts both in one space-filling-curve order. Twin: sim::stages::target_switch::switch_keys.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> counters: array<u32>;
@group(0) @binding(2) var<storage, read> ctrl_pos: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> ckeys: array<u32>;
@group(0) @binding(5) var<storage, read_write> cvals: array<u32>;
@group(0) @binding(6) var<storage, read_write> tkeys: array<u32>;
@group(0) @binding(7) var<storage, read_write> tvals: array<u32>;

// Spread the low 10 bits of x to every third bit.
fn spread3(x_in: u32) -> u32 {
    var x = x_in & 0x3ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    x = (x | (x << 2u)) & 0x09249249u;
    return x;
}

fn morton(p: vec3<f32>) -> u32 {
    let q = vec3<u32>(quantize(sim.grid, sim.quant_scale, p)) >> vec3<u32>(QUANT_BITS - 10u);
    let c = min(q, vec3<u32>(1023u));
    return spread3(c.x) | (spread3(c.y) << 1u) | (spread3(c.z) << 2u);
}

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= sim.n_controls) {
        return;
    }
    let live = i < min(counters[0], sim.n_controls);
    ckeys[i] = select(0xffffffffu, morton(ctrl_pos[i].xyz), live);
    cvals[i] = i;
    tkeys[i] = morton(targets[i].xyz);
    tvals[i] = i;
}
