// Vortex spawning, step 1: darts at random cells; one becomes a vortex where
// marker density is above spawn_density and turbulent energy below
// spawn_energy, while there is room. Direction uniform on the sphere,
// magnitude and radius uniform around the scene's means. Acceptance uses the
// grids' values and integers only, so it matches the twin exactly.
// Twin: sim::stages::vortices::vortex_spawn.
#include "shared/vortex.wgsl"

@group(0) @binding(0) var<uniform> sim: SimParams;
@group(0) @binding(1) var<uniform> frame: FrameParams;
@group(0) @binding(2) var<uniform> vp: VortexParams;
@group(0) @binding(3) var<storage, read> marker_density: array<f32>;
@group(0) @binding(4) var<storage, read> energy: array<f32>;
@group(0) @binding(5) var<storage, read> counters: array<u32>;
@group(0) @binding(6) var<storage, read_write> flags: array<u32>;
@group(0) @binding(7) var<storage, read_write> dart_pos: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> dart_omega: array<vec4<f32>>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let k = wisp_workgroup_index(wid, nwg) * 256u + lid;
    if (k >= vp.spawn_darts) {
        return;
    }
    let g = sim.grid;
    let h = wisp_hash(sim.seed, frame.frame, 6u, k);
    let f = vec3<u32>(wisp_below(wisp_next(h, 0u), g.dims.x), wisp_below(wisp_next(h, 1u), g.dims.y),
                      wisp_below(wisp_next(h, 2u), g.dims.z));
    let c = grid_index(g, f);
    let accept = counters[1] < vp.capacity && marker_density[c] > vp.spawn_density && energy[c] < vp.spawn_energy;
    flags[k] = select(0u, 1u, accept);
    let u = vec3<f32>(wisp_u01(wisp_next(h, 3u)), wisp_u01(wisp_next(h, 4u)), wisp_u01(wisp_next(h, 5u)));
    let z = 2.0 * wisp_u01(wisp_next(h, 6u)) - 1.0;
    let phi = 6.2831853 * wisp_u01(wisp_next(h, 7u));
    let s = sqrt(max(0.0, 1.0 - z * z));
    let dir = vec3<f32>(s * cos(phi), s * sin(phi), z);
    let mag = vp.magnitude * (1.0 + vp.magnitude_spread * (2.0 * wisp_u01(wisp_next(h, 8u)) - 1.0));
    let sigma = vp.radius * (1.0 + vp.radius_spread * (2.0 * wisp_u01(wisp_next(h, 9u)) - 1.0));
    dart_pos[k] = vec4<f32>(g.origin + (vec3<f32>(f) + u) * g.cell, 0.0);
    dart_omega[k] = vec4<f32>(dir * mag, sigma);
}
