// Volume export, step 2: copy every flagged 8^3 block of the density into
// consecutive slots of `packed`, in OpenVDB's leaf order (x slowest, z
// fastest: offset = lx << 6 | ly << 3 | lz), and its block index into
// `block_ids`; cells past the grid's edge read 0. One thread per
// (block, voxel); `offsets` is the exclusive scan of the flags.
// Twin: volume::volume_gather.
#include "shared/common.wgsl"

struct VolumeParams {
    dims: vec3<u32>,
    n_blocks: u32,
    blocks: vec3<u32>,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> params: VolumeParams;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read> flags: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> packed: array<f32>;
@group(0) @binding(5) var<storage, read_write> block_ids: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
        @builtin(local_invocation_index) lid: u32) {
    let t = wisp_workgroup_index(wid, nwg) * 256u + lid;
    let b = t >> 9u;
    if (b >= params.n_blocks || flags[b] == 0u) {
        return;
    }
    let l = t & 511u;
    let o = offsets[b];
    let nb = params.blocks;
    let d = params.dims;
    let c = vec3<u32>(b % nb.x, (b / nb.x) % nb.y, b / (nb.x * nb.y)) * 8u
        + vec3<u32>(l >> 6u, (l >> 3u) & 7u, l & 7u);
    var v = 0.0;
    if (all(c < d)) {
        v = density[c.x + d.x * (c.y + d.y * c.z)];
    }
    packed[o * 512u + l] = v;
    if (l == 0u) {
        block_ids[o] = b;
    }
}
