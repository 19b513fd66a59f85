// The advect velocity grid into the 3-D texture advect.wgsl reads, texel by
// texel (a copy: the same f32s). A kernel rather than a buffer-to-texture
// copy, which would need rows of a multiple of 256 bytes.
// Twin: sim::stages::advect::velocity_texture.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<storage, read> velocity: array<vec4<f32>>;
@group(0) @binding(2) var texture: texture_storage_3d<rgba32float, write>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let i = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let g = sim.grid;
    if (i >= g.n_cells) {
        return;
    }
    textureStore(texture, grid_coord(g, i), velocity[i]);
}
