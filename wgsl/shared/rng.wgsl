// The counter-based hash behind every random choice; twin of src/rng.rs.
// Integer-only, so Rust and WGSL agree bit for bit.

// A 32-bit bijective mixer (Wellons' "lowbias32").
fn wisp_mix(x_in: u32) -> u32 {
    var x = x_in;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// Hash of (seed, frame, stage, index). For a fixed (seed, frame, stage) it is
// a bijection of index, so distinct indices never collide.
fn wisp_hash(seed: u32, frame: u32, stage: u32, index: u32) -> u32 {
    var h = wisp_mix(seed ^ 0x9e3779b9u);
    h = wisp_mix(h ^ frame);
    h = wisp_mix(h ^ (stage * 0x85ebca6bu));
    return wisp_mix(h ^ index);
}

// The j-th further draw from a hash value (for several numbers per index).
fn wisp_next(h: u32, j: u32) -> u32 {
    return wisp_mix(h ^ (j * 0xc2b2ae35u + 0x27d4eb2fu));
}

// Uniform in [0, 1) with 24 bits, exact in f32.
fn wisp_u01(h: u32) -> f32 {
    return f32(h >> 8u) * (1.0 / 16777216.0);
}
