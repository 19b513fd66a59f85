//! The counter-based hash behind every random choice; twin of `wgsl/shared/rng.wgsl`.
//!
//! A random number is a pure function of (seed, frame, stage, index), so the CPU
//! twin and the GPU kernel make the same random decisions in any order, and a run
//! is reproducible from its seed.

/// A 32-bit bijective mixer (Wellons' "lowbias32").
#[inline]
pub fn mix(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Hash of (seed, frame, stage, index); a bijection of `index` for fixed others.
#[inline]
pub fn hash(seed: u32, frame: u32, stage: u32, index: u32) -> u32 {
    let mut h = mix(seed ^ 0x9e37_79b9);
    h = mix(h ^ frame);
    h = mix(h ^ stage.wrapping_mul(0x85eb_ca6b));
    mix(h ^ index)
}

/// The j-th further draw from a hash value.
#[inline]
pub fn next(h: u32, j: u32) -> u32 {
    mix(h ^ j.wrapping_mul(0xc2b2_ae35).wrapping_add(0x27d4_eb2f))
}

/// Uniform in [0, 1) with 24 bits, exact in f32.
#[inline]
pub fn u01(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

/// Stage numbers for the hash, one per random decision site, so two stages
/// never draw the same stream.
pub mod stage {
    pub const TEST: u32 = 0;
    pub const EMIT: u32 = 1;
    pub const DARTS: u32 = 2;
    pub const TARGETS: u32 = 3;
    pub const SWAPS: u32 = 4;
    pub const REDISTRIBUTE: u32 = 5;
    pub const VORTEX_SPAWN: u32 = 6;
    pub const SHADOW_JITTER: u32 = 7;
    /// Curl noise's lattice gradients: 8 + 3 × force index + component, so
    /// 8 to 55 (the next site takes 56).
    pub const CURL_NOISE: u32 = 8;
    /// Colliders: which target particle stands in for one inside a collider.
    pub const COLLIDER_TARGETS: u32 = 56;
}

/// A seeded stream for host-side test and scene inputs (same hash, sequential index).
#[derive(Clone, Debug)]
pub struct Stream {
    seed: u32,
    stage: u32,
    counter: u32,
    frame: u32,
}

impl Stream {
    pub fn new(seed: u32, stage: u32) -> Self {
        Stream {
            seed,
            stage,
            counter: 0,
            frame: 0,
        }
    }

    pub fn next_u32(&mut self) -> u32 {
        let h = hash(self.seed, self.frame, self.stage, self.counter);
        self.counter = self.counter.wrapping_add(1);
        if self.counter == 0 {
            self.frame = self.frame.wrapping_add(1);
        }
        h
    }

    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        u01(self.next_u32())
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f32()
    }

    /// Uniform in 0..n (n > 0), by 64-bit multiply (no modulo bias worth noting).
    pub fn below(&mut self, n: u32) -> u32 {
        ((self.next_u32() as u64 * n as u64) >> 32) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix_is_a_bijection_on_a_sample() {
        // Distinct inputs give distinct outputs (a bijection has no collisions).
        let mut v: Vec<u32> = (0..1u32 << 20).map(|i| hash(7, 3, 2, i)).collect();
        v.sort_unstable();
        v.dedup();
        assert_eq!(v.len(), 1 << 20);
    }

    #[test]
    fn u01_is_in_range_and_roughly_uniform() {
        let mut s = Stream::new(1, stage::TEST);
        let n = 100_000;
        let mut buckets = [0u32; 10];
        for _ in 0..n {
            let x = s.f32();
            assert!((0.0..1.0).contains(&x));
            buckets[(x * 10.0) as usize] += 1;
        }
        for b in buckets {
            assert!((b as i32 - n / 10).abs() < 600, "{buckets:?}");
        }
        assert_eq!(u01(u32::MAX), 16_777_215.0 / 16_777_216.0);
    }

    #[test]
    fn components_all_matter() {
        let h = hash(1, 2, 3, 4);
        assert_ne!(h, hash(0, 2, 3, 4));
        assert_ne!(h, hash(1, 0, 3, 4));
        assert_ne!(h, hash(1, 2, 0, 4));
        assert_ne!(h, hash(1, 2, 3, 0));
        assert_ne!(next(h, 0), next(h, 1));
    }
}
