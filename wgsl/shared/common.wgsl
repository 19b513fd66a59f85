// Shared helpers for every kernel.

// Linear workgroup index of a dispatch split over x and y (see gpu::dispatch_dims).
fn wisp_workgroup_index(wid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wid.x + wid.y * nwg.x;
}

// True when the f32 is neither NaN nor infinite, from its bits, so that no
// compiler assumption about NaN comparisons can change the answer.
fn wisp_is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn wisp_is_finite3(v: vec3<f32>) -> bool {
    return wisp_is_finite(v.x) && wisp_is_finite(v.y) && wisp_is_finite(v.z);
}
