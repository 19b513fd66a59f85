// The curl-noise flow added to the grid the markers move on, at each cell
// centre: dst = src + u_n, or dst += u_n with turbulence (dst then holds
// u_c + u_v). Twin: sim::stages::forces::noise_field.
#include "shared/forces.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> forces: ForceParams;
@group(0) @binding(3) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dst: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let cell = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (cell >= sim.grid.n_cells) {
        return;
    }
    let x = grid_cell_centre(sim.grid, grid_coord(sim.grid, cell));
    var u = vec3<f32>(0.0);
    for (var k = 0u; k < frame.n_forces; k++) {
        let f = forces.forces[k];
        if (f.kind.x == FORCE_CURL && frame.forces[k].x != 0.0) {
            u += curl_velocity(sim.seed, frame, f, x);
        }
    }
    var base = src[cell].xyz;
    if (forces.count.z != 0u) {
        base = dst[cell].xyz;
    }
    dst[cell] = vec4<f32>(base + u, 0.0);
}
