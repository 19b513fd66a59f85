// Redistribution: C_redist distinct markers (a keyed bijection of the emitted
// indices) are examined; one whose cell has control density below epsilon is
// moved to a random cell of the control particles' bounding box whose density
// is at least epsilon (jittered inside it), within `tries`; misses are counted.
// Cells are chosen with integers, so decisions match the twin exactly.
// Twin: sim::stages::redistribute::redistribute.
#include "shared/sim.wgsl"
#include "shared/float_key.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> rp: RangeParams;
@group(0) @binding(3) var<storage, read> counters: array<u32>;
@group(0) @binding(4) var<storage, read> density: array<f32>;
@group(0) @binding(5) var<storage, read> bounds: array<u32>;
@group(0) @binding(6) var<storage, read_write> positions: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> prev_vel: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> misses: array<atomic<u32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= frame.redistribute_count || counters[0] == 0u) {
        return;
    }
    let key = wisp_hash(sim.seed, frame.frame, 5u, 0xffffffffu);
    let m = emitted_slot(frame, wisp_permute(k, frame.n_emitted, key));
    if (m < rp.first || m >= rp.first + rp.len) {
        return;
    }
    let i = m - rp.first;
    let p = positions[i].xyz;
    let g = sim.grid;
    let c = grid_cell_of(g, p);
    if (c < g.n_cells && density[c] >= sim.epsilon) {
        return;
    }
    let lo = vec3<f32>(wisp_key_to_float(~bounds[0]), wisp_key_to_float(~bounds[1]), wisp_key_to_float(~bounds[2]));
    let hi = vec3<f32>(wisp_key_to_float(bounds[3]), wisp_key_to_float(bounds[4]), wisp_key_to_float(bounds[5]));
    // The box's corner cells, clamped per axis in cell space: a position
    // clamped into the grid can still round onto its far face where f32
    // steps are coarse (a domain far from the origin), and fall off it.
    let top = vec3<f32>(g.dims - vec3<u32>(1u));
    let clo = vec3<u32>(clamp(floor((lo - g.origin) * g.inv_cell), vec3<f32>(0.0), top));
    let chi = vec3<u32>(clamp(floor((hi - g.origin) * g.inv_cell), vec3<f32>(0.0), top));
    let ext = chi - clo + vec3<u32>(1u);
    for (var t = 0u; t < sim.tries; t++) {
        let h = wisp_hash(sim.seed, frame.frame, 5u, k * sim.tries + t);
        let q = clo + vec3<u32>(wisp_below(wisp_next(h, 0u), ext.x), wisp_below(wisp_next(h, 1u), ext.y),
                                wisp_below(wisp_next(h, 2u), ext.z));
        let qi = grid_index(g, q);
        if (density[qi] >= sim.epsilon) {
            let u = vec3<f32>(wisp_u01(wisp_next(h, 3u)), wisp_u01(wisp_next(h, 4u)), wisp_u01(wisp_next(h, 5u)));
            positions[i] = vec4<f32>(g.origin + (vec3<f32>(q) + u) * g.cell, 0.0);
            prev_vel[i] = vec4<f32>(0.0);
            return;
        }
    }
    atomicAdd(&misses[0], 1u);
}
