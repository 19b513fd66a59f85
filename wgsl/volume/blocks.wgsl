// Volume export, step 1: which 8^3 blocks of the export grid hold a non-zero
// density. One thread per block; flags[b] = offsets[b] = 1 or 0 (offsets is
// then scanned in place). Zero is tested on the bits (+0 and -0 alike), so
// the decision is the twin's exactly. Twin: volume::volume_blocks.
#include "shared/common.wgsl"

struct VolumeParams {
    dims: vec3<u32>,
    n_blocks: u32,
    blocks: vec3<u32>,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> params: VolumeParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read_write> flags: array<u32>;
@group(0) @binding(3) var<storage, read_write> offsets: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let b = wisp_workgroup_index(wid, nwg) * 64u + lid;
    if (b >= params.n_blocks) {
        return;
    }
    let nb = params.blocks;
    let d = params.dims;
    let lo = vec3<u32>(b % nb.x, (b / nb.x) % nb.y, b / (nb.x * nb.y)) * 8u;
    let hi = min(lo + vec3<u32>(8u), d);
    var any = 0u;
    for (var z = lo.z; z < hi.z; z++) {
        for (var y = lo.y; y < hi.y; y++) {
            for (var x = lo.x; x < hi.x; x++) {
                if ((bitcast<u32>(density[x + d.x * (y + d.y * z)]) & 0x7fffffffu) != 0u) {
                    any = 1u;
                }
            }
        }
    }
    flags[b] = any;
    offsets[b] = any;
}
