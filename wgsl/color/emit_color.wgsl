// Colour each marker emitted this frame with its emitter's colour (RGBA8,
// packed as pack4x8unorm packs: red in the low byte). Threads walk the
// frame's emission ranges as emit.wgsl does, so marker g gets the colour of
// the emitter whose range holds it. Markers never change slots after they
// are emitted (redistribution and advection move them in place, the depth
// sort permutes an index list), so this one write is their colour for the
// whole run. Twin: sim::stages::color::emit_color.
#include "shared/sim.wgsl"

@group(0) @binding(0) var<uniform> frame: FrameParams;
@group(0) @binding(1) var<uniform> rp: RangeParams;
// One packed colour per emitter of the scene.
@group(0) @binding(2) var<storage, read> palette: array<u32>;
@group(0) @binding(3) var<storage, read_write> colors: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    // This thread's emitter among the frame's emission ranges, and its slot.
    let at = emission_of(frame, wisp_workgroup_index(wid, nwg) * 256u + lid);
    if (at.x >= 8u) {
        return;
    }
    let em = frame.emit[at.x];
    let g = at.y;
    if (g < rp.first || g >= rp.first + rp.len) {
        return;
    }
    colors[g - rp.first] = palette[em.z];
}
