// Vortex removal, step 1: keep a vortex while it is live, finite, inside the
// smoke (marker density at its cell >= remove_density) and strong enough
// (|w| >= remove_magnitude). Twin: sim::stages::vortex_removal::vortex_keep.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> vp: VortexParams;
@group(0) @binding(2) var<storage, read> counters: array<u32>;
@group(0) @binding(3) var<storage, read> marker_density: array<f32>;
@group(0) @binding(4) var<storage, read> vpos: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> vomega: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> flags: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (i >= vp.capacity) {
        return;
    }
    var keep = false;
    if (i < counters[1]) {
        let c = grid_cell_of(sim.grid, vpos[i].xyz);
        let w = vomega[i];
        keep = c < sim.grid.n_cells && marker_density[c] >= vp.remove_density && wisp_is_finite3(w.xyz)
            && length(w.xyz) >= vp.remove_magnitude;
    }
    flags[i] = select(0u, 1u, keep);
}
