// Order-preserving f32 -> u32 map for radix sorting floats; twin of
// sort::float_to_key. Negative floats have all bits flipped, others only the
// sign: -inf < ... < -0 < +0 < ... < +inf, NaNs beyond the infinities.
fn wisp_float_to_key(x: f32) -> u32 {
    let b = bitcast<u32>(x);
    if ((b & 0x80000000u) != 0u) {
        return ~b;
    }
    return b | 0x80000000u;
}

fn wisp_key_to_float(k: u32) -> f32 {
    if ((k & 0x80000000u) != 0u) {
        return bitcast<f32>(k & 0x7fffffffu);
    }
    return bitcast<f32>(~k);
}
