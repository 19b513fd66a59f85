//! Stable LSD radix sort of u32 keys (with or without u32 values), 8 bits a
//! pass. Kernels: `wgsl/prims/radix_histogram.wgsl`, the scan, and one of three
//! scatters with the same output (`radix_scatter{,_subgroup,_serial}.wgsl`:
//! [`Ranking`]).
//!
//! Each pass: per-block digit histograms (digit-major), one exclusive scan of
//! all of them (giving each block its output slot per digit), then a stable
//! scatter. Portable: no subgroup operations and no inter-workgroup waiting
//! (single-pass "OneSweep" sorts hang or mis-sort on lavapipe). Sorting on
//! fewer key bits takes fewer passes: 16-bit keys sort in two.
//!
//! Keys larger than one storage binding are sorted in pieces, as one
//! sequence ([`SortPlan`]); the twin [`radix_sort_with`] runs the same pieces.

use super::scan::ScanPlan;
use super::{groups, Primitives, WORKGROUP as WG};
use crate::error::{Result, WispError};
use crate::gpu::{dispatch, whole};
use crate::split::SplitBuffer;

/// Threads per workgroup of the histogram and the portable scatter.
pub const WORKGROUP: u32 = WG;
/// Threads per workgroup of the subgroup-ranked scatter (one block each).
pub const SUBGROUP_WORKGROUP: u32 = 64;
/// Threads per workgroup of the serially ranked scatter (one block each).
pub const SERIAL_WORKGROUP: u32 = 8;
/// Keys per workgroup (WGSL `BLOCK`).
pub const BLOCK: u32 = 4096;
/// Key bits sorted per pass.
pub const RADIX_BITS: u32 = 8;
/// Digits per pass (2^[`RADIX_BITS`]).
pub const BUCKETS: u32 = 1 << RADIX_BITS;

/// How the scatter ranks each key among the equal digits before it in its
/// block. Every kernel gives the same (stable) order, the twin's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Ranking {
    /// `radix_scatter.wgsl`: a shared bit matrix and workgroup atomics per
    /// tile of 256 keys; runs anywhere.
    Portable,
    /// `radix_scatter_subgroup.wgsl`: subgroup ballots, four barriers a
    /// block; needs subgroups of at least 8 invocations (its workgroup of 64
    /// keeps a count per subgroup and digit, at most 8 subgroups).
    Subgroup,
    /// `radix_scatter_serial.wgsl`: 8 invocations a block, each a counting
    /// sort over its own run of 512 keys; runs anywhere, and is the fast one
    /// where invocations are a CPU core's SIMD lanes (lavapipe, 10⁶ key-value
    /// pairs: 181 ms against the subgroup kernel's 238 and the portable
    /// one's 544; `docs/performance.md`).
    Serial,
}

impl Ranking {
    /// Every ranking.
    pub const ALL: [Ranking; 3] = [Ranking::Portable, Ranking::Subgroup, Ranking::Serial];

    /// `Serial` on a CPU adapter, else `Subgroup` where the device has
    /// subgroups no smaller than 8, else `Portable`. `WISP_SORT_RANKING`
    /// (`portable`, `subgroup`, `serial`) names one instead (a driver whose
    /// subgroups misbehave; measurements); a name that is not one of them,
    /// or one the device cannot run, is ignored (`wisp info` says so).
    pub fn for_device(ctx: &crate::gpu::GpuContext) -> Self {
        Self::for_adapter(ctx.features(), &ctx.info)
    }

    /// [`Ranking::for_device`] from a device's (or adapter's) features and info.
    pub fn for_adapter(features: wgpu::Features, info: &wgpu::AdapterInfo) -> Self {
        let forced = std::env::var("WISP_SORT_RANKING")
            .ok()
            .and_then(|v| Self::ALL.into_iter().find(|r| r.name() == v.trim()))
            .filter(|r| r.supported(features, info));
        forced.unwrap_or(if crate::gpu::is_software(info) {
            Ranking::Serial
        } else if Self::subgroup_supported(features, info) {
            Ranking::Subgroup
        } else {
            Ranking::Portable
        })
    }

    /// Whether a device with these features and info can run the subgroup
    /// kernel (whatever `WISP_SORT_RANKING` says).
    pub fn subgroup_supported(features: wgpu::Features, info: &wgpu::AdapterInfo) -> bool {
        features.contains(wgpu::Features::SUBGROUP) && info.subgroup_min_size >= 8
    }

    /// Whether a device with these features and info can run this ranking.
    pub fn supported(self, features: wgpu::Features, info: &wgpu::AdapterInfo) -> bool {
        self != Ranking::Subgroup || Self::subgroup_supported(features, info)
    }

    /// An error naming this ranking and the ones the device runs, when it
    /// cannot run this one.
    pub fn check(self, features: wgpu::Features, info: &wgpu::AdapterInfo) -> crate::error::Result<()> {
        if self.supported(features, info) {
            return Ok(());
        }
        let runs: Vec<&str> = Self::runnable(self, features, info)
            .into_iter()
            .map(Self::name)
            .collect();
        Err(crate::error::WispError::invalid(
            "radix sort ranking",
            self.name(),
            &format!("one this adapter runs: {}", runs.join(", ")),
        ))
    }

    /// Every ranking the device runs, `first` (when it runs) ahead of the
    /// rest: the tests and benches hold each to the twin and time each.
    pub fn runnable(first: Ranking, features: wgpu::Features, info: &wgpu::AdapterInfo) -> Vec<Ranking> {
        std::iter::once(first)
            .chain(Self::ALL.into_iter().filter(|r| *r != first))
            .filter(|r| r.supported(features, info))
            .collect()
    }

    /// The scatter kernel's file.
    pub fn kernel(self) -> &'static str {
        match self {
            Ranking::Portable => "prims/radix_scatter.wgsl",
            Ranking::Subgroup => "prims/radix_scatter_subgroup.wgsl",
            Ranking::Serial => "prims/radix_scatter_serial.wgsl",
        }
    }

    /// The name `WISP_SORT_RANKING` takes.
    pub fn name(self) -> &'static str {
        match self {
            Ranking::Portable => "portable",
            Ranking::Subgroup => "subgroup",
            Ranking::Serial => "serial",
        }
    }

    /// What the ranking is, for `wisp info`.
    pub fn describe(self) -> &'static str {
        match self {
            Ranking::Portable => "portable (shared bit matrix)",
            Ranking::Subgroup => "subgroup ballots",
            Ranking::Serial => "serial runs (a CPU adapter)",
        }
    }
}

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
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct FloatKeyParams {
    #[align(16)]
    /// Values to turn into keys.
    pub n: u32,
    /// Non-zero: keys inverted, so the largest value sorts first.
    pub descending: u32,
}

/// Twin of `float_keys.wgsl`.
pub fn float_keys(params: &FloatKeyParams, values: &[f32], keys: &mut [u32]) {
    for i in 0..params.n as usize {
        let k = float_to_key(values[i]);
        keys[i] = if params.descending != 0 { !k } else { k };
    }
}

/// Mirrors WGSL `struct RadixParams` (radix_histogram.wgsl and radix_scatter.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct RadixParams {
    /// Keys in this piece.
    pub n: u32,
    /// The pass's digit is `(key >> shift) & mask`.
    pub shift: u32,
    /// Blocks in this piece.
    pub n_blocks: u32,
    /// See `shift`: `2^bits − 1` for the pass's bits.
    pub mask: u32,
    /// Which piece of the keys this is.
    pub piece: u32,
    /// Pieces in the sort.
    pub n_pieces: u32,
    /// The scatter's output window: first key (of the whole sort) and length.
    pub out_first: u32,
    /// See `out_first`.
    pub out_len: u32,
}

/// (shift, mask) of each pass sorting on the low `key_bits` bits.
pub fn radix_digits(key_bits: u32) -> Vec<(u32, u32)> {
    (0..key_bits.div_ceil(RADIX_BITS))
        .map(|p| {
            let shift = p * RADIX_BITS;
            let bits = (key_bits - shift).min(RADIX_BITS);
            (shift, (1u32 << bits) - 1)
        })
        .collect()
}

/// How a sort of `n` keys is cut into pieces of `piece` keys (each within one
/// storage binding; a whole number of blocks unless there is only one). The
/// histogram gives each piece a segment of [`SortPieces::segment`] entries,
/// whole scan blocks, so the segments of all pieces scan as one buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SortPieces {
    /// Keys sorted.
    pub n: u32,
    /// Keys per piece (all but the last).
    pub piece: u32,
}

impl SortPieces {
    /// `n` keys in pieces of `piece` (clamped to 1 ..= n).
    pub fn new(n: u32, piece: u32) -> Self {
        SortPieces {
            n,
            piece: piece.max(1).min(n.max(1)),
        }
    }

    /// All `n` keys as one piece.
    pub fn one(n: u32) -> Self {
        Self::new(n, n)
    }

    /// Pieces (at least one).
    pub fn n_pieces(&self) -> u32 {
        self.n.div_ceil(self.piece).max(1)
    }

    /// Piece `p` as (first key, keys).
    pub fn range(&self, p: u32) -> (u32, u32) {
        let first = p * self.piece;
        (first, self.piece.min(self.n.saturating_sub(first)))
    }

    /// Blocks of [`BLOCK`] keys in piece `p`.
    pub fn blocks(&self, p: u32) -> u32 {
        self.range(p).1.div_ceil(BLOCK)
    }

    /// Histogram entries per piece: BUCKETS per block of a full piece, padded
    /// to whole scan blocks.
    pub fn segment(&self) -> u32 {
        (BUCKETS * self.piece.div_ceil(BLOCK)).next_multiple_of(super::scan::BLOCK)
    }

    /// Histogram entries of all the pieces together (their segments).
    pub fn hist_len(&self) -> u64 {
        let np = self.n_pieces();
        let last = (BUCKETS * self.blocks(np - 1)).next_multiple_of(super::scan::BLOCK);
        self.segment() as u64 * (np - 1) as u64 + last.max(super::scan::BLOCK) as u64
    }

    /// Digit totals per (digit, piece), and the key count after them.
    pub fn totals_len(&self) -> u32 {
        BUCKETS * self.n_pieces() + 1
    }

    /// The parameters of piece `p` scattering into window (piece) `q`.
    pub fn params(&self, (shift, mask): (u32, u32), p: u32, q: u32) -> RadixParams {
        let (_, n) = self.range(p);
        let (out_first, out_len) = self.range(q);
        RadixParams {
            n,
            shift,
            n_blocks: n.div_ceil(BLOCK),
            mask,
            piece: p,
            n_pieces: self.n_pieces(),
            out_first,
            out_len,
        }
    }
}

/// Twin of `radix_histogram.wgsl` over one piece: `hist` is the piece's
/// segment (`hist[d * n_blocks + block]`); the piece's digit counts are added
/// to `totals[d * n_pieces + piece]`.
pub fn radix_histogram(params: &RadixParams, keys: &[u32], hist: &mut [u32], totals: &mut [u32]) {
    let nb = params.n_blocks as usize;
    hist[..BUCKETS as usize * nb].fill(0);
    for (i, &k) in keys[..params.n as usize].iter().enumerate() {
        let d = ((k >> params.shift) & params.mask) as usize;
        hist[d * nb + i / BLOCK as usize] += 1;
        totals[d * params.n_pieces as usize + params.piece as usize] += 1;
    }
}

/// Twin of `radix_scatter.wgsl`: piece `params.piece` of the keys into the
/// output window `keys_out` (keys `out_first..out_first + out_len` of the
/// whole output). `offsets` is the piece's scanned segment, `bases` the
/// scanned totals with the key count appended. The kernel ranks each key among
/// equal digits of its tile with a shared bit matrix; walking the block in
/// order and bumping a per-digit cursor gives the same (stable) positions.
pub fn radix_scatter(
    params: &RadixParams,
    keys_in: &[u32],
    vals_in: Option<&[u32]>,
    keys_out: &mut [u32],
    mut vals_out: Option<&mut [u32]>,
    offsets: &[u32],
    bases: &[u32],
) {
    let nb = params.n_blocks as usize;
    let n = params.n as usize;
    let (np, p) = (params.n_pieces as usize, params.piece as usize);
    let take: Vec<bool> = (0..BUCKETS as usize)
        .map(|d| {
            let (start, end) = (bases[d * np + p], bases[d * np + p + 1]);
            start < end && start < params.out_first + params.out_len && end > params.out_first
        })
        .collect();
    for block in 0..nb {
        let mut base: Vec<u32> = (0..BUCKETS as usize)
            .map(|d| bases[d * np + p].wrapping_add(offsets[d * nb + block].wrapping_sub(offsets[d * nb])))
            .collect();
        let end = ((block + 1) * BLOCK as usize).min(n);
        for i in block * BLOCK as usize..end {
            let k = keys_in[i];
            let d = ((k >> params.shift) & params.mask) as usize;
            if !take[d] {
                continue;
            }
            let dst = base[d].wrapping_sub(params.out_first);
            if dst < params.out_len {
                keys_out[dst as usize] = k;
                if let (Some(vi), Some(vo)) = (vals_in, vals_out.as_deref_mut()) {
                    vo[dst as usize] = vi[i];
                }
            }
            base[d] += 1;
        }
    }
}

/// Host scratch of a sort: the other side of the ping-pong, the histogram and
/// the totals (allocated fallibly: a marker-sized host array).
#[derive(Debug, Default)]
pub struct SortScratch {
    /// The other side of the keys' ping-pong (`n` keys).
    pub keys: Vec<u32>,
    /// The other side of the values' (`n`, or empty for keys alone).
    pub vals: Vec<u32>,
    /// Every piece's histogram segment ([`SortPieces::hist_len`]).
    pub hist: Vec<u32>,
    /// Digit totals per (digit, piece), then the key count.
    pub totals: Vec<u32>,
}

impl SortScratch {
    /// Scratch for a sort cut as `pieces`; `what` names the arrays in a
    /// host-memory error.
    pub fn new(what: &str, pieces: SortPieces, with_values: bool) -> Result<Self> {
        let n = pieces.n as usize;
        Ok(SortScratch {
            keys: crate::host::try_vec(&format!("{what}.tmp"), n, 0)?,
            vals: crate::host::try_vec(&format!("{what}.tmp_values"), if with_values { n } else { 0 }, 0)?,
            hist: crate::host::try_vec(&format!("{what}.hist"), pieces.hist_len() as usize, 0)?,
            totals: vec![0; pieces.totals_len() as usize],
        })
    }
}

/// The whole sort on the CPU through the same passes and pieces as the GPU
/// plan, in the scratch given (sized for `pieces`).
pub fn radix_sort_with(
    keys: &mut [u32],
    mut vals: Option<&mut [u32]>,
    key_bits: u32,
    pieces: SortPieces,
    scratch: &mut SortScratch,
) {
    let n = keys.len();
    debug_assert_eq!(n, pieces.n as usize);
    let np = pieces.n_pieces();
    let seg = pieces.segment() as usize;
    let nt = (BUCKETS * np) as usize;
    let SortScratch {
        keys: tk,
        vals: tv,
        hist,
        totals,
    } = scratch;
    for digit in radix_digits(key_bits) {
        totals[..nt].fill(0);
        for p in 0..np {
            let (first, len) = pieces.range(p);
            let (first, len) = (first as usize, len as usize);
            let h = &mut hist[p as usize * seg..];
            radix_histogram(&pieces.params(digit, p, 0), &keys[first..first + len], h, totals);
        }
        super::scan::exclusive_scan(&mut hist[..]);
        totals[nt] = super::scan::exclusive_scan(&mut totals[..nt]);
        for p in 0..np {
            let (pf, pl) = pieces.range(p);
            let (pf, pl) = (pf as usize, pl as usize);
            for q in 0..np {
                let (qf, ql) = pieces.range(q);
                let (qf, ql) = (qf as usize, ql as usize);
                let params = pieces.params(digit, p, q);
                let off = &hist[p as usize * seg..];
                match vals.as_deref() {
                    Some(v) => radix_scatter(
                        &params,
                        &keys[pf..pf + pl],
                        Some(&v[pf..pf + pl]),
                        &mut tk[qf..qf + ql],
                        Some(&mut tv[qf..qf + ql]),
                        off,
                        totals,
                    ),
                    None => radix_scatter(
                        &params,
                        &keys[pf..pf + pl],
                        None,
                        &mut tk[qf..qf + ql],
                        None,
                        off,
                        totals,
                    ),
                }
            }
        }
        keys.copy_from_slice(&tk[..n]);
        if let Some(v) = vals.as_deref_mut() {
            v.copy_from_slice(&tv[..n]);
        }
    }
}

/// [`radix_sort_with`] in pieces of `piece` keys, with scratch of its own.
pub fn radix_sort_pieces(keys: &mut [u32], vals: Option<&mut [u32]>, key_bits: u32, piece: usize) {
    let pieces = SortPieces::new(keys.len() as u32, piece as u32);
    let mut scratch = SortScratch {
        keys: vec![0; keys.len()],
        vals: vec![0; if vals.is_some() { keys.len() } else { 0 }],
        hist: vec![0; pieces.hist_len() as usize],
        totals: vec![0; pieces.totals_len() as usize],
    };
    radix_sort_with(keys, vals, key_bits, pieces, &mut scratch);
}

/// The whole sort on the CPU through the same passes as the GPU plan, as one piece.
pub fn radix_sort(keys: &mut [u32], vals: Option<&mut [u32]>, key_bits: u32) {
    let n = keys.len();
    radix_sort_pieces(keys, vals, key_bits, n);
}

/// Minimum number of key bits that hold every value up to `max_key`.
pub fn bits_for(max_key: u32) -> u32 {
    (32 - max_key.leading_zeros()).max(1)
}

#[derive(Debug)]
struct Pass {
    /// Per piece: its histogram bind group and workgroups.
    histograms: Vec<(wgpu::BindGroup, u32)>,
    /// Per (piece, window): the scatter bind group and workgroups.
    scatters: Vec<(wgpu::BindGroup, u32)>,
}

/// A stable sort of the first `n` keys (and values) of the caller's buffers,
/// in place, on the low `key_bits` bits. The keys may be a [`SplitBuffer`] of
/// many pieces: they sort as one sequence (per-piece histograms, one scan
/// over all of them, digit totals per piece, and a scatter per piece and
/// destination window), exactly as the twin [`radix_sort_with`] does.
#[derive(Debug)]
pub struct SortPlan {
    /// Keys sorted.
    pub n: u32,
    /// Low key bits sorted on, 1 to 32 (one pass per 8).
    pub key_bits: u32,
    /// The ranking of the [`Primitives`] that built it: its bind groups fit
    /// only their pipelines, so it records with those.
    pub ranking: Ranking,
    /// Whether values move with the keys.
    pub with_values: bool,
    /// How the keys are cut.
    pub pieces: SortPieces,
    keys: SplitBuffer,
    values: Option<SplitBuffer>,
    tmp_keys: SplitBuffer,
    tmp_values: Option<SplitBuffer>,
    /// Per-piece, per-block digit counts (each piece's segment), scanned in place.
    pub hist: SplitBuffer,
    /// Per (digit, piece) totals, scanned in place into each run's first
    /// output slot, then the key count.
    pub totals: wgpu::Buffer,
    hist_scan: ScanPlan,
    totals_scan: ScanPlan,
    passes: Vec<Pass>,
}

impl SortPlan {
    /// Device bytes the plan allocated itself (ping-pong copies and digit
    /// counts; not the caller's keys and values).
    pub fn scratch_bytes(&self) -> u64 {
        self.tmp_keys.bytes()
            + self.tmp_values.as_ref().map_or(0, |v| v.bytes())
            + self.hist.bytes()
            + self.totals.size()
    }

    /// Sort a caller's single buffers (cut into binding-sized pieces within them).
    pub fn new(
        p: &Primitives,
        keys: &wgpu::Buffer,
        values: Option<&wgpu::Buffer>,
        n: u32,
        key_bits: u32,
    ) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("SortPlan::new", || {
            let bytes = n as u64 * 4;
            if bytes > keys.size() || values.is_some_and(|v| bytes > v.size()) {
                return Err(WispError::TooLarge {
                    what: "radix sort keys (bytes)".into(),
                    needed: bytes,
                    limit: keys.size().min(values.map_or(u64::MAX, |v| v.size())),
                });
            }
            let k = SplitBuffer::wrap(&ctx, "wisp.sort.keys", keys, 4, n as u64, BLOCK as u64)?;
            let v = values
                .map(|v| SplitBuffer::wrap(&ctx, "wisp.sort.values", v, 4, n as u64, BLOCK as u64))
                .transpose()?;
            Self::build(p, &k, v.as_ref(), n, key_bits)
        })
    }

    /// Sort split buffers (cut alike, pieces of whole blocks).
    pub fn split(
        p: &Primitives,
        keys: &SplitBuffer,
        values: Option<&SplitBuffer>,
        n: u32,
        key_bits: u32,
    ) -> Result<Self> {
        let ctx = p.ctx.clone();
        ctx.scoped("SortPlan::split", || Self::build(p, keys, values, n, key_bits))
    }

    fn build(p: &Primitives, keys: &SplitBuffer, values: Option<&SplitBuffer>, n: u32, key_bits: u32) -> Result<Self> {
        let ctx = &p.ctx;
        if key_bits == 0 || key_bits > 32 {
            return Err(WispError::invalid("sort key_bits", key_bits, "1 to 32"));
        }
        if (n as u64) > keys.len() || values.is_some_and(|v| (n as u64) > v.len()) {
            return Err(WispError::TooLarge {
                what: format!("radix sort keys ({})", keys.label()),
                needed: n as u64,
                limit: keys.len(),
            });
        }
        let piece = keys.piece_len();
        let aligned = keys.n_pieces() == 1 || piece % BLOCK as u64 == 0;
        if keys.elem() != 4 || !aligned || values.is_some_and(|v| v.piece_len() != piece || v.elem() != 4) {
            return Err(WispError::invalid(
                "radix sort buffers",
                keys.label(),
                "u32 keys (and values) cut alike, in pieces of whole 4096-key blocks",
            ));
        }
        let pieces = SortPieces::new(n, piece.min(u32::MAX as u64) as u32);
        let np = pieces.n_pieces();
        let label = keys.label().to_string();
        let tmp_keys = SplitBuffer::new(ctx, &format!("{label}.tmp"), 4, n as u64, piece)?;
        // Value buffers of the two directions. A keys-only scatter still binds
        // the value slots: two tiny placeholders (one buffer may not be bound
        // read-only and writable in one dispatch).
        let tmp_values = match values {
            Some(v) => Some(SplitBuffer::new(
                ctx,
                &format!("{}.tmp", v.label()),
                4,
                n as u64,
                piece,
            )?),
            None => None,
        };
        let placeholders = match values {
            Some(_) => None,
            None => Some((
                ctx.storage_buffer("wisp.sort.no_values_in", 16)?,
                ctx.storage_buffer("wisp.sort.no_values_out", 16)?,
            )),
        };
        let hist = SplitBuffer::new(
            ctx,
            &format!("{label}.hist"),
            4,
            pieces.hist_len(),
            pieces.segment() as u64,
        )?;
        let hist_scan = ScanPlan::split(p, &hist)?;
        let totals = ctx.storage_buffer("wisp.sort.totals", pieces.totals_len() as u64 * 4)?;
        let totals_scan = ScanPlan::new(p, &totals, (BUCKETS * np) as u64)?;
        let scatter = if values.is_some() {
            &p.radix_scatter
        } else {
            &p.radix_scatter_keys
        };
        fn bind_piece(pieces: SortPieces, b: &SplitBuffer, k: u32) -> wgpu::BufferBinding<'_> {
            let (first, len) = pieces.range(k);
            b.binding(first as u64, len as u64)
        }
        let mut passes = Vec::new();
        for (i, digit) in radix_digits(key_bits).into_iter().enumerate() {
            let (ks, kd) = if i % 2 == 0 {
                (keys, &tmp_keys)
            } else {
                (&tmp_keys, keys)
            };
            let vals = match (values, &tmp_values) {
                (Some(v), Some(t)) => Some(if i % 2 == 0 { (v, t) } else { (t, v) }),
                _ => None,
            };
            let mut histograms = Vec::new();
            let mut scatters = Vec::new();
            for pc in 0..np {
                let u = ctx.uniform("wisp.sort.params", &pieces.params(digit, pc, 0));
                histograms.push((
                    ctx.bind(
                        "wisp.radix_histogram",
                        &p.radix_histogram,
                        &[
                            whole(&u),
                            bind_piece(pieces, ks, pc),
                            hist.piece_binding(pc as usize),
                            whole(&totals),
                        ],
                    ),
                    pieces.blocks(pc),
                ));
                for q in 0..np {
                    let u = ctx.uniform("wisp.sort.params", &pieces.params(digit, pc, q));
                    let (vs, vd) = match (vals, &placeholders) {
                        (Some((vs, vd)), _) => (bind_piece(pieces, vs, pc), bind_piece(pieces, vd, q)),
                        (None, Some((a, b))) => (whole(a), whole(b)),
                        (None, None) => unreachable!("placeholders exist for a keys-only sort"),
                    };
                    scatters.push((
                        ctx.bind(
                            "wisp.radix_scatter",
                            scatter,
                            &[
                                whole(&u),
                                bind_piece(pieces, ks, pc),
                                vs,
                                bind_piece(pieces, kd, q),
                                vd,
                                hist.piece_binding(pc as usize),
                                whole(&totals),
                            ],
                        ),
                        pieces.blocks(pc),
                    ));
                }
            }
            passes.push(Pass { histograms, scatters });
        }
        Ok(SortPlan {
            n,
            key_bits,
            ranking: p.ranking,
            with_values: values.is_some(),
            pieces,
            keys: keys.clone(),
            values: values.cloned(),
            tmp_keys,
            tmp_values,
            hist,
            totals,
            hist_scan,
            totals_scan,
            passes,
        })
    }

    /// Record the sort with the [`Primitives`] that built the plan (or one
    /// of the same ranking on the same device).
    pub fn record(&self, p: &Primitives, enc: &mut wgpu::CommandEncoder) {
        debug_assert_eq!(p.ranking, self.ranking, "a SortPlan records with its own Primitives");
        if self.n <= 1 {
            return;
        }
        let scatter = if self.with_values {
            &p.radix_scatter
        } else {
            &p.radix_scatter_keys
        };
        let nt = (BUCKETS * self.pieces.n_pieces()) as u64 * 4;
        for pass in &self.passes {
            enc.clear_buffer(&self.totals, 0, Some(nt));
            for (bg, g) in &pass.histograms {
                dispatch(enc, "wisp.radix_histogram", &p.radix_histogram, bg, *g, None);
            }
            self.hist_scan.record(p, enc);
            self.totals_scan.record(p, enc);
            // The key count after the totals: where the last run ends.
            enc.copy_buffer_to_buffer(&self.totals_scan.total, 0, &self.totals, nt, 4);
            for (bg, g) in &pass.scatters {
                dispatch(enc, "wisp.radix_scatter", scatter, bg, *g, None);
            }
        }
        if self.passes.len() % 2 == 1 {
            // An odd number of passes ends in the scratch buffers: copy back.
            for k in 0..self.pieces.n_pieces() {
                let (first, len) = self.pieces.range(k);
                copy_range(enc, &self.tmp_keys, &self.keys, first as u64, len as u64);
                if let (Some(t), Some(v)) = (&self.tmp_values, &self.values) {
                    copy_range(enc, t, v, first as u64, len as u64);
                }
            }
        }
    }
}

/// Copy elements [first, first + len) between split buffers (within one piece of each).
fn copy_range(enc: &mut wgpu::CommandEncoder, src: &SplitBuffer, dst: &SplitBuffer, first: u64, len: u64) {
    if len == 0 {
        return;
    }
    let (sb, so) = src.locate(first);
    let (db, doff) = dst.locate(first);
    enc.copy_buffer_to_buffer(sb, so, db, doff, len * src.elem());
}

/// f32 values → sort keys (ascending, or descending for back-to-front).
#[derive(Debug)]
pub struct FloatKeyPlan {
    n: u32,
    bind: wgpu::BindGroup,
}

impl FloatKeyPlan {
    /// Keys for the first `n` f32 of `values` into `keys`; `descending`
    /// inverts them (largest first).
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
            },
        );
        let bind = p.ctx.bind(
            "wisp.float_keys",
            &p.float_keys,
            &[whole(&u), whole(values), whole(keys)],
        );
        Ok(FloatKeyPlan { n, bind })
    }

    /// Record the one pass.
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
/// the one order of the packed pairs `key << 32 | value`, whatever the
/// chunking. The twin's result, bit for bit, for any thread count.
///
/// One parallel pass scatters the pairs into up to 1024 buckets by their top
/// bits above the smallest key (chunks of the input counted apart, each
/// writing its own run of every bucket, so the input order holds within a
/// bucket); then every bucket, in parallel and in cache, is sorted stably by
/// its keys' low bits (8-bit LSD passes).
pub fn sort_indexed_par(keys: &mut [u32], vals: &mut [u32]) {
    use rayon::prelude::*;
    debug_assert!(
        vals.windows(2).all(|w| w[0] < w[1]),
        "values must start ascending and distinct"
    );
    let n = keys.len();
    let (lo, hi) = keys
        .par_iter()
        .fold(|| (u32::MAX, 0), |(a, b), &k| (a.min(k), b.max(k)))
        .reduce(|| (u32::MAX, 0), |x, y| (x.0.min(y.0), x.1.max(y.1)));
    if n < 2 || lo == hi {
        return; // already in order: values ascending, keys all equal
    }
    let span_bits = 32 - (hi - lo).leading_zeros();
    let top = span_bits.min(10);
    let shift = span_bits - top;
    let n_buckets = 1usize << top;
    let bucket = move |k: u32| ((k - lo) >> shift) as usize;
    let chunk = n.div_ceil(4 * rayon::current_num_threads()).max(1 << 14);
    let counts: Vec<Vec<u32>> = keys
        .par_chunks(chunk)
        .map(|ks| {
            let mut c = vec![0u32; n_buckets];
            for &k in ks {
                c[bucket(k)] += 1;
            }
            c
        })
        .collect();
    // The output cut into one run per (bucket, chunk), bucket-major: each
    // chunk gets its run of every bucket as a slice of its own.
    let mut packed = vec![0u64; n];
    let mut runs: Vec<Vec<&mut [u64]>> = (0..counts.len()).map(|_| Vec::with_capacity(n_buckets)).collect();
    let mut buckets: Vec<usize> = Vec::with_capacity(n_buckets);
    {
        let mut rest: &mut [u64] = &mut packed;
        for b in 0..n_buckets {
            let mut size = 0;
            for (c, cc) in counts.iter().enumerate() {
                let (run, tail) = rest.split_at_mut(cc[b] as usize);
                runs[c].push(run);
                rest = tail;
                size += cc[b] as usize;
            }
            buckets.push(size);
        }
    }
    keys.par_chunks(chunk)
        .zip(vals.par_chunks(chunk))
        .zip(runs.par_iter_mut())
        .for_each(|((ks, vs), run)| {
            let mut at = vec![0usize; n_buckets];
            for (&k, &v) in ks.iter().zip(vs) {
                let b = bucket(k);
                run[b][at[b]] = ((k as u64) << 32) | v as u64;
                at[b] += 1;
            }
        });
    drop(runs);
    let mut slices: Vec<&mut [u64]> = Vec::with_capacity(n_buckets);
    let mut rest: &mut [u64] = &mut packed;
    for &size in &buckets {
        let (b, tail) = rest.split_at_mut(size);
        slices.push(b);
        rest = tail;
    }
    slices
        .into_par_iter()
        .for_each_init(Vec::new, |tmp, b| lsd_low_bits(b, lo, shift, tmp));
    keys.par_iter_mut()
        .zip(vals.par_iter_mut())
        .zip(packed.par_iter())
        .for_each(|((k, v), &p)| {
            *k = (p >> 32) as u32;
            *v = p as u32;
        });
}

/// Stable sort of packed (key << 32 | value) pairs by the low `bits` bits of
/// key − `lo`, 8 bits a pass (within a bucket the higher bits of key − lo are
/// equal, those of the key itself need not be); `tmp` is scratch.
fn lsd_low_bits(a: &mut [u64], lo: u32, bits: u32, tmp: &mut Vec<u64>) {
    if a.len() < 2 || bits == 0 {
        return;
    }
    if a.len() <= 32 {
        // Few pairs: an insertion sort by the whole key is the same order
        // (the high bits are equal within a bucket, the values ascending).
        for i in 1..a.len() {
            let x = a[i];
            let mut j = i;
            while j > 0 && (a[j - 1] >> 32) > (x >> 32) {
                a[j] = a[j - 1];
                j -= 1;
            }
            a[j] = x;
        }
        return;
    }
    tmp.clear();
    tmp.resize(a.len(), 0);
    let passes = bits.div_ceil(8);
    let (mut src, mut dst): (&mut [u64], &mut [u64]) = (a, tmp.as_mut_slice());
    let digit = move |x: u64, sh: u32| ((((x >> 32) as u32).wrapping_sub(lo) >> sh) & 0xff) as usize;
    for pass in 0..passes {
        let sh = 8 * pass;
        let mut count = [0usize; 256];
        for &x in src.iter() {
            count[digit(x, sh)] += 1;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            (*c, sum) = (sum, sum + *c);
        }
        for &x in src.iter() {
            let d = digit(x, sh);
            dst[count[d]] = x;
            count[d] += 1;
        }
        std::mem::swap(&mut src, &mut dst);
    }
    if passes % 2 == 1 {
        // The result is in the scratch: copy it back.
        dst.copy_from_slice(src);
    }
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

    /// The parallel indexed sort is the twin's stable sort for keys of any
    /// spread (all equal, a few, clustered in a few low bits, clustered high,
    /// the full range, buckets of one), at several sizes and thread counts.
    #[test]
    fn parallel_indexed_sort_is_the_twin() {
        let mut s = crate::rng::Stream::new(8, 0);
        for n in [0usize, 1, 2, 33, 1000, 70_000, 300_001] {
            let sets: [Vec<u32>; 7] = [
                vec![42; n],
                (0..n).map(|_| s.next_u32() % 3).collect(),
                (0..n).map(|_| 0x7700_0000 | (s.next_u32() & 0xfff)).collect(),
                (0..n).map(|_| s.next_u32() & 0xff80_0000).collect(),
                (0..n).map(|_| s.next_u32()).collect(),
                (0..n).map(|_| s.next_u32() >> 8).collect(),
                (0..n as u32).rev().map(|i| i.wrapping_mul(2_654_435_761)).collect(),
            ];
            for keys in sets {
                let (mut k1, mut v1) = (keys.clone(), (0..n as u32).collect::<Vec<_>>());
                radix_sort(&mut k1, Some(&mut v1), 32);
                for threads in [1, 2, 3] {
                    let (mut k2, mut v2) = (keys.clone(), (0..n as u32).collect::<Vec<_>>());
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                    pool.install(|| sort_indexed_par(&mut k2, &mut v2));
                    assert!(
                        k1 == k2 && v1 == v2,
                        "n {n}, {threads} threads, keys {:x?}…",
                        &keys[..n.min(3)]
                    );
                }
            }
        }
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

    #[test]
    fn twin_sort_in_pieces_is_the_same_stable_sort() {
        let mut s = crate::rng::Stream::new(6, 0);
        for &(n, piece) in &[(9000usize, 4096usize), (20_000, 8192), (50_001, 4096), (12_288, 4096)] {
            // Random keys, keys with one digit everywhere (every piece's run of
            // that digit spans windows), and few distinct keys.
            let sets: [Vec<u32>; 3] = [
                (0..n).map(|_| s.next_u32()).collect(),
                (0..n).map(|_| 0x5500_0000 | (s.next_u32() & 0xff)).collect(),
                (0..n).map(|_| s.next_u32() % 3).collect(),
            ];
            for keys in sets {
                let mut k = keys.clone();
                let mut v: Vec<u32> = (0..n as u32).collect();
                radix_sort_pieces(&mut k, Some(&mut v), 32, piece);
                let mut want: Vec<(u32, u32)> = keys.iter().copied().zip(0..).collect();
                want.sort_by_key(|&(k, _)| k);
                let got: Vec<(u32, u32)> = k.into_iter().zip(v).collect();
                assert!(got == want, "n={n} piece={piece}");
                let mut k2 = keys.clone();
                radix_sort_pieces(&mut k2, None, 32, piece);
                assert!(
                    k2.iter().copied().eq(want.iter().map(|w| w.0)),
                    "keys only, n={n} piece={piece}"
                );
            }
        }
    }
}
