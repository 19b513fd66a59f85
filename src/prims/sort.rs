//! Stable LSD radix sort of u32 keys (with or without u32 values), 8 bits a
//! pass. Kernels: `wgsl/prims/radix_histogram.wgsl`, the scan, `wgsl/prims/radix_scatter.wgsl`.
//!
//! Each pass: per-block digit histograms (digit-major), one exclusive scan of
//! all of them (giving each block its output slot per digit), then a stable
//! scatter. Portable: no subgroup operations and no inter-workgroup waiting
//! (single-pass "OneSweep" sorts hang or mis-sort on lavapipe). Sorting on
//! fewer key bits takes fewer passes: 16-bit keys sort in two.
//!
//! Keys are bound whole, so a plan holds at most one storage binding of keys
//! (32 Mi keys on lavapipe's 128 MiB).

use super::scan::ScanPlan;
use super::{groups, Primitives, WORKGROUP as WG};
use crate::error::{Result, WispError};
use crate::gpu::{dispatch, range, whole};

pub const WORKGROUP: u32 = WG;
/// Keys per workgroup (WGSL `BLOCK`).
pub const BLOCK: u32 = 4096;
pub const RADIX_BITS: u32 = 8;
pub const BUCKETS: u32 = 1 << RADIX_BITS;

/// Order-preserving f32 → u32 key (twin of WGSL `wisp_float_to_key`):
/// −∞ < … < −0 < +0 < … < +∞; NaNs sort beyond the infinities by sign.
pub fn float_to_key(x: f32) -> u32 {
    let b = x.to_bits();
    if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Inverse of [`float_to_key`].
pub fn key_to_float(k: u32) -> f32 {
    if k & 0x8000_0000 != 0 {
        f32::from_bits(k & 0x7fff_ffff)
    } else {
        f32::from_bits(!k)
    }
}

/// Mirrors WGSL `struct FloatKeyParams` (wgsl/prims/float_keys.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FloatKeyParams {
    pub n: u32,
    pub descending: u32,
    pub _pad: [u32; 2],
}

/// Twin of `float_keys.wgsl`.
pub fn float_keys(params: &FloatKeyParams, values: &[f32], keys: &mut [u32]) {
    for i in 0..params.n as usize {
        let k = float_to_key(values[i]);
        keys[i] = if params.descending != 0 { !k } else { k };
    }
}

/// Mirrors WGSL `struct RadixParams` (radix_histogram.wgsl and radix_scatter.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RadixParams {
    pub n: u32,
    pub shift: u32,
    pub n_blocks: u32,
    pub mask: u32,
}

/// The per-pass parameters for sorting `n` keys on their low `key_bits` bits.
pub fn radix_passes(n: u32, key_bits: u32) -> Vec<RadixParams> {
    let n_blocks = n.div_ceil(BLOCK);
    (0..key_bits.div_ceil(RADIX_BITS))
        .map(|p| {
            let shift = p * RADIX_BITS;
            let bits = (key_bits - shift).min(RADIX_BITS);
            RadixParams {
                n,
                shift,
                n_blocks,
                mask: (1u32 << bits) - 1,
            }
        })
        .collect()
}

/// Twin of `radix_histogram.wgsl`: `hist[d * n_blocks + block]`.
pub fn radix_histogram(params: &RadixParams, keys: &[u32], hist: &mut [u32]) {
    let nb = params.n_blocks as usize;
    hist[..BUCKETS as usize * nb].fill(0);
    for (i, &k) in keys[..params.n as usize].iter().enumerate() {
        let d = ((k >> params.shift) & params.mask) as usize;
        hist[d * nb + i / BLOCK as usize] += 1;
    }
}

/// Twin of `radix_scatter.wgsl`. The kernel ranks each key among equal digits
/// of its tile with a shared bit matrix; walking the block in order and
/// bumping a per-digit cursor gives the same (stable) positions.
pub fn radix_scatter(
    params: &RadixParams,
    keys_in: &[u32],
    vals_in: Option<&[u32]>,
    keys_out: &mut [u32],
    mut vals_out: Option<&mut [u32]>,
    offsets: &[u32],
) {
    let nb = params.n_blocks as usize;
    let n = params.n as usize;
    for block in 0..nb {
        let mut base: Vec<u32> = (0..BUCKETS as usize).map(|d| offsets[d * nb + block]).collect();
        let end = ((block + 1) * BLOCK as usize).min(n);
        for i in block * BLOCK as usize..end {
            let k = keys_in[i];
            let d = ((k >> params.shift) & params.mask) as usize;
            let dst = base[d] as usize;
            keys_out[dst] = k;
            if let (Some(vi), Some(vo)) = (vals_in, vals_out.as_deref_mut()) {
                vo[dst] = vi[i];
            }
            base[d] += 1;
        }
    }
}

/// The whole sort on the CPU through the same passes as the GPU plan.
pub fn radix_sort(keys: &mut [u32], mut vals: Option<&mut [u32]>, key_bits: u32) {
    let n = keys.len();
    let mut tk = vec![0u32; n];
    let mut tv = vec![0u32; if vals.is_some() { n } else { 0 }];
    for params in radix_passes(n as u32, key_bits) {
        let mut hist = vec![0u32; BUCKETS as usize * params.n_blocks as usize];
        radix_histogram(&params, keys, &mut hist);
        super::scan::exclusive_scan(&mut hist);
        match vals.as_deref_mut() {
            Some(v) => radix_scatter(&params, keys, Some(v), &mut tk, Some(&mut tv), &hist),
            None => radix_scatter(&params, keys, None, &mut tk, None, &hist),
        }
        keys.copy_from_slice(&tk);
        if let Some(v) = vals.as_deref_mut() {
            v.copy_from_slice(&tv);
        }
    }
}

/// Minimum number of key bits that hold every value up to `max_key`.
pub fn bits_for(max_key: u32) -> u32 {
    (32 - max_key.leading_zeros()).max(1)
}

#[derive(Debug)]
struct Pass {
    histogram: wgpu::BindGroup,
    scatter: wgpu::BindGroup,
}

/// A stable sort of the first `n` keys (and values) of the caller's buffers,
/// in place, on the low `key_bits` bits.
#[derive(Debug)]
pub struct SortPlan {
    pub n: u32,
    pub key_bits: u32,
    pub with_values: bool,
    keys: wgpu::Buffer,
    values: Option<wgpu::Buffer>,
    tmp_keys: wgpu::Buffer,
    tmp_values: Option<wgpu::Buffer>,
    /// Per-block digit counts, scanned in place into output offsets.
    pub hist: wgpu::Buffer,
    scan: ScanPlan,
    passes: Vec<Pass>,
}

impl SortPlan {
    pub fn new(
        p: &Primitives,
        keys: &wgpu::Buffer,
        values: Option<&wgpu::Buffer>,
        n: u32,
        key_bits: u32,
    ) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("SortPlan::new", || Self::build(p, keys, values, n, key_bits))
    }

    fn build(
        p: &Primitives,
        keys: &wgpu::Buffer,
        values: Option<&wgpu::Buffer>,
        n: u32,
        key_bits: u32,
    ) -> Result<Self> {
        let ctx = &p.ctx;
        if key_bits == 0 || key_bits > 32 {
            return Err(WispError::invalid("sort key_bits", key_bits, "1 to 32"));
        }
        let bytes = n as u64 * 4;
        if bytes > ctx.max_binding() || bytes > keys.size() || values.is_some_and(|v| bytes > v.size()) {
            return Err(WispError::TooLarge {
                what: "radix sort keys (bytes)".into(),
                needed: bytes,
                limit: ctx.max_binding().min(keys.size()),
            });
        }
        let tmp_keys = ctx.storage_buffer("wisp.sort.tmp_keys", bytes)?;
        // Value buffers of the two directions. A keys-only scatter still binds
        // the value slots: two tiny placeholders (one buffer may not be bound
        // read-only and writable in one dispatch).
        let (val_a, val_b) = match values {
            Some(v) => (v.clone(), ctx.storage_buffer("wisp.sort.tmp_values", bytes)?),
            None => (
                ctx.storage_buffer("wisp.sort.no_values_in", 16)?,
                ctx.storage_buffer("wisp.sort.no_values_out", 16)?,
            ),
        };
        let tmp_values = values.map(|_| val_b.clone());
        let n_blocks = n.div_ceil(BLOCK);
        let hist = ctx.storage_buffer("wisp.sort.hist", (BUCKETS * n_blocks.max(1)) as u64 * 4)?;
        let scan = ScanPlan::new(p, &hist, (BUCKETS * n_blocks) as u64)?;
        let scatter = if values.is_some() {
            &p.radix_scatter
        } else {
            &p.radix_scatter_keys
        };
        let mut passes = Vec::new();
        for (i, params) in radix_passes(n, key_bits).into_iter().enumerate() {
            let u = ctx.uniform("wisp.sort.params", &params);
            let (ks, kd) = if i % 2 == 0 {
                (keys, &tmp_keys)
            } else {
                (&tmp_keys, keys)
            };
            let (vs, vd) = if i % 2 == 0 { (&val_a, &val_b) } else { (&val_b, &val_a) };
            // The first n elements only: the caller's buffers may be larger than one binding.
            fn bound(b: &wgpu::Buffer, bytes: u64) -> wgpu::BufferBinding<'_> {
                range(b, 0, bytes.max(4).min(b.size()))
            }
            let (ks, kd) = (bound(ks, bytes), bound(kd, bytes));
            let (vs, vd) = (bound(vs, bytes), bound(vd, bytes));
            let histogram = ctx.bind(
                "wisp.radix_histogram",
                &p.radix_histogram,
                &[whole(&u), ks.clone(), whole(&hist)],
            );
            let scatter_bg = ctx.bind(
                "wisp.radix_scatter",
                scatter,
                &[whole(&u), ks, vs, kd, vd, whole(&hist)],
            );
            passes.push(Pass {
                histogram,
                scatter: scatter_bg,
            });
        }
        Ok(SortPlan {
            n,
            key_bits,
            with_values: values.is_some(),
            keys: keys.clone(),
            values: values.cloned(),
            tmp_keys,
            tmp_values,
            hist,
            scan,
            passes,
        })
    }

    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        if self.n <= 1 {
            return;
        }
        let g = groups(self.n as usize, BLOCK);
        for pass in &self.passes {
            dispatch(
                enc,
                "wisp.radix_histogram",
                &p.radix_histogram,
                &pass.histogram,
                g,
                None,
            );
            self.scan.record(p, enc);
            let scatter = if self.with_values {
                &p.radix_scatter
            } else {
                &p.radix_scatter_keys
            };
            dispatch(enc, "wisp.radix_scatter", scatter, &pass.scatter, g, None);
        }
        if self.passes.len() % 2 == 1 {
            // An odd number of passes ends in the scratch buffers: copy back.
            let bytes = self.n as u64 * 4;
            enc.copy_buffer_to_buffer(&self.tmp_keys, 0, &self.keys, 0, bytes);
            if let (Some(t), Some(v)) = (&self.tmp_values, &self.values) {
                enc.copy_buffer_to_buffer(t, 0, v, 0, bytes);
            }
        }
    }
}

/// f32 values → sort keys (ascending, or descending for back-to-front).
#[derive(Debug)]
pub struct FloatKeyPlan {
    n: u32,
    bind: wgpu::BindGroup,
}

impl FloatKeyPlan {
    pub fn new(p: &Primitives, values: &wgpu::Buffer, keys: &wgpu::Buffer, n: u32, descending: bool) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("FloatKeyPlan::new", || Self::build(p, values, keys, n, descending))
    }

    fn build(p: &Primitives, values: &wgpu::Buffer, keys: &wgpu::Buffer, n: u32, descending: bool) -> Result<Self> {
        let u = p.ctx.uniform(
            "wisp.float_keys.params",
            &FloatKeyParams {
                n,
                descending: descending as u32,
                _pad: [0; 2],
            },
        );
        let bind = p.ctx.bind(
            "wisp.float_keys",
            &p.float_keys,
            &[whole(&u), whole(values), whole(keys)],
        );
        Ok(FloatKeyPlan { n, bind })
    }

    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        dispatch(
            enc,
            "wisp.float_keys",
            &p.float_keys,
            &self.bind,
            groups(self.n as usize, super::WORKGROUP),
            None,
        );
    }
}

/// [`radix_sort`] of (key, value) pairs on every core, for values that were
/// distinct and ascending before the sort (indices 0..n, as the depth sort's
/// are): the stable order by key is then exactly the order by (key, value),
/// which an unstable parallel sort of packed pairs reaches. The twin's result,
/// bit for bit, for any thread count.
pub fn sort_indexed_par(keys: &mut [u32], vals: &mut [u32]) {
    use rayon::prelude::*;
    debug_assert!(
        vals.windows(2).all(|w| w[0] < w[1]),
        "values must start ascending and distinct"
    );
    let mut packed: Vec<u64> = keys
        .par_iter()
        .zip(vals.par_iter())
        .map(|(&k, &v)| ((k as u64) << 32) | v as u64)
        .collect();
    packed.par_sort_unstable();
    keys.par_iter_mut()
        .zip(vals.par_iter_mut())
        .zip(packed.par_iter())
        .for_each(|((k, v), &p)| {
            *k = (p >> 32) as u32;
            *v = p as u32;
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_keys_preserve_order_including_edge_values() {
        let mut v = vec![
            f32::NEG_INFINITY,
            -1e30,
            -1.0,
            -f32::MIN_POSITIVE,
            -1e-45,
            -0.0,
            0.0,
            1e-45,
            f32::MIN_POSITIVE,
            1.0,
            1e30,
            f32::INFINITY,
        ];
        let keys: Vec<u32> = v.iter().map(|&x| float_to_key(x)).collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]), "{keys:x?}");
        for &x in &v {
            assert_eq!(key_to_float(float_to_key(x)).to_bits(), x.to_bits());
        }
        v.reverse();
        assert!(float_to_key(f32::NAN) > float_to_key(f32::INFINITY));
        assert!(float_to_key(-f32::NAN) < float_to_key(f32::NEG_INFINITY));
    }

    #[test]
    fn twin_sort_is_a_stable_sort() {
        let mut s = crate::rng::Stream::new(5, 0);
        for &(n, bits) in &[
            (0usize, 32u32),
            (1, 32),
            (5000, 32),
            (9000, 12),
            (20_000, 16),
            (70_000, 3),
        ] {
            let keys: Vec<u32> = (0..n).map(|_| s.next_u32()).collect();
            let mut k = keys.clone();
            let mut v: Vec<u32> = (0..n as u32).collect();
            radix_sort(&mut k, Some(&mut v), bits);
            let mask = if bits == 32 { u32::MAX } else { (1 << bits) - 1 };
            let mut want: Vec<(u32, u32)> = keys.iter().copied().zip(0..).collect();
            want.sort_by_key(|&(k, _)| k & mask);
            let got: Vec<(u32, u32)> = k.into_iter().zip(v).collect();
            assert_eq!(got, want, "n={n} bits={bits}");
        }
    }
}
