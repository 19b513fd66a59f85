//! Marker-sized arrays on the device, cut to fit the adapter.
//!
//! One storage binding holds at most `max_storage_buffer_binding_size` bytes
//! (128 MiB on lavapipe: 8 Mi `vec4`) and one buffer at most `max_buffer_size`
//! (2 GiB there), so an array of tens of millions of markers is held as a
//! [`SplitBuffer`]: **pieces** of at most one binding each, packed whole into
//! as many buffers as needed. Every marker-sized buffer of a simulation (and
//! every scratch buffer of its sort and compositor) is one, made through a
//! shared [`Layout`], so all of them are cut at the same marker indices:
//!
//! - the layout's **base pieces** are sized for the widest element (`vec4`);
//!   a kernel that reads positions and writes keys for a range of markers is
//!   dispatched once per base piece and binds that piece of each buffer;
//! - narrower elements get wider pieces (a whole number of base pieces, up to
//!   one binding), which kernels that index across the array (the radix sort's
//!   scatter, the compositor's gather) use to need as few bindings as possible.
//!
//! Every piece but the last holds the same number of elements, a multiple of
//! [`Layout::UNIT`] (a whole number of sort blocks and workgroups), so a
//! piece's first element is always aligned for a binding offset.

use crate::error::{Result, WispError};
use crate::gpu::{range, GpuContext};

/// Byte limits a split is computed from (the device's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Largest storage binding (bytes).
    pub binding: u64,
    /// Largest buffer (bytes).
    pub buffer: u64,
    /// Binding offsets must be multiples of this (bytes).
    pub align: u64,
}

impl Limits {
    /// The limits of `ctx`'s device.
    pub fn of(ctx: &GpuContext) -> Self {
        let l = ctx.limits();
        Limits {
            binding: ctx.max_binding(),
            buffer: l.max_buffer_size,
            align: l.min_storage_buffer_offset_alignment as u64,
        }
    }
}

/// How an array of `len` elements of `elem` bytes is cut: pieces of `piece`
/// elements (the last may be shorter), `per_buffer` pieces to a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Geometry {
    /// Bytes per element.
    pub elem: u64,
    /// Elements in all.
    pub len: u64,
    /// Elements per piece (all but the last).
    pub piece: u64,
    /// Pieces per buffer (all but the last buffer).
    pub per_buffer: u64,
}

impl Geometry {
    /// Check a cut against the limits: a piece within one binding and at an
    /// aligned offset, at least one piece to a buffer.
    pub fn new(lim: Limits, what: &str, elem: u64, len: u64, piece: u64) -> Result<Self> {
        let piece = piece.max(1);
        let piece_bytes = piece * elem;
        if piece_bytes > lim.binding {
            return Err(WispError::TooLarge {
                what: format!("{what}: one piece of {piece} elements of {elem} bytes (one storage binding)"),
                needed: piece_bytes,
                limit: lim.binding,
            });
        }
        if len > piece && piece_bytes % lim.align != 0 {
            return Err(WispError::invalid(
                &format!("{what} piece"),
                piece,
                &format!("a multiple of {} bytes (binding offset alignment)", lim.align),
            ));
        }
        let per_buffer = (lim.buffer / piece_bytes).max(1);
        Ok(Geometry {
            elem,
            len,
            piece,
            per_buffer,
        })
    }

    /// Pieces (at least one, possibly empty).
    pub fn n_pieces(&self) -> u64 {
        self.len.div_ceil(self.piece).max(1)
    }

    /// Buffers the pieces are packed into.
    pub fn n_buffers(&self) -> u64 {
        self.n_pieces().div_ceil(self.per_buffer)
    }

    /// Elements held by buffer `k`.
    pub fn buffer_len(&self, k: u64) -> u64 {
        let first = k * self.per_buffer * self.piece;
        (self.per_buffer * self.piece).min(self.len.saturating_sub(first))
    }

    /// Bytes allocated for buffer `k` (a multiple of 4, at least 16).
    pub fn buffer_bytes(&self, k: u64) -> u64 {
        (self.buffer_len(k) * self.elem).next_multiple_of(4).max(16)
    }

    /// Bytes of every buffer together.
    pub fn bytes(&self) -> u64 {
        (0..self.n_buffers()).map(|k| self.buffer_bytes(k)).sum()
    }

    /// Piece `k` as (first element, elements).
    pub fn piece_range(&self, k: u64) -> (u64, u64) {
        let first = k * self.piece;
        (first, self.piece.min(self.len.saturating_sub(first)))
    }
}

/// One piece of a [`SplitBuffer`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Piece {
    /// Which piece, from 0.
    pub index: usize,
    /// First element (index into the whole array).
    pub first: u64,
    /// Elements in the piece.
    pub len: u64,
}

/// An array on the device in pieces of at most one storage binding, in as
/// many buffers as the adapter's buffer limit needs. Cheap to clone.
#[derive(Clone, Debug)]
pub struct SplitBuffer {
    label: String,
    geom: Geometry,
    buffers: Vec<wgpu::Buffer>,
}

impl SplitBuffer {
    /// Allocate `len` elements of `elem` bytes in pieces of `piece` elements.
    /// Every buffer's size is checked against the limits before the first is made.
    pub fn new(ctx: &GpuContext, label: &str, elem: u64, len: u64, piece: u64) -> Result<Self> {
        let geom = Geometry::new(Limits::of(ctx), label, elem, len, piece)?;
        let buffers = (0..geom.n_buffers())
            .map(|k| ctx.storage_buffer(label, geom.buffer_bytes(k)))
            .collect::<Result<Vec<_>>>()?;
        Ok(SplitBuffer {
            label: label.to_string(),
            geom,
            buffers,
        })
    }

    /// A caller's single buffer holding `len` elements, cut into binding-sized
    /// pieces of a multiple of `unit` elements.
    pub fn wrap(ctx: &GpuContext, label: &str, buffer: &wgpu::Buffer, elem: u64, len: u64, unit: u64) -> Result<Self> {
        if len * elem > buffer.size() {
            return Err(WispError::TooLarge {
                what: format!(
                    "{label}: {len} elements of {elem} bytes in a buffer of {} bytes",
                    buffer.size()
                ),
                needed: len * elem,
                limit: buffer.size(),
            });
        }
        let lim = Limits::of(ctx);
        let piece = ctx
            .binding_ranges(len.max(1), elem, unit)
            .first()
            .map(|r| r.1)
            .unwrap_or(1);
        let mut geom = Geometry::new(lim, label, elem, len, piece)?;
        geom.per_buffer = geom.n_pieces();
        Ok(SplitBuffer {
            label: label.to_string(),
            geom,
            buffers: vec![buffer.clone()],
        })
    }

    /// Upload `data` as a new split buffer cut like `layout`'s arrays.
    pub fn upload<T: bytemuck::Pod>(ctx: &GpuContext, label: &str, layout: &Layout, data: &[T]) -> Result<Self> {
        let elem = std::mem::size_of::<T>() as u64;
        let mut l = *layout;
        l.len = data.len() as u64;
        let b = l.buffer(ctx, label, elem)?;
        b.write(ctx, 0, data);
        Ok(b)
    }

    /// The label its buffers were made with.
    pub fn label(&self) -> &str {
        &self.label
    }
    /// Elements in all.
    pub fn len(&self) -> u64 {
        self.geom.len
    }
    /// Whether it holds no element.
    pub fn is_empty(&self) -> bool {
        self.geom.len == 0
    }
    /// Bytes per element.
    pub fn elem(&self) -> u64 {
        self.geom.elem
    }
    /// Elements per piece (all but the last).
    pub fn piece_len(&self) -> u64 {
        self.geom.piece
    }
    /// How it is cut.
    pub fn geometry(&self) -> Geometry {
        self.geom
    }
    /// Pieces (at least one, possibly empty).
    pub fn n_pieces(&self) -> usize {
        self.geom.n_pieces() as usize
    }
    /// Piece `k`: its first element and length.
    pub fn piece(&self, k: usize) -> Piece {
        let (first, len) = self.geom.piece_range(k as u64);
        Piece { index: k, first, len }
    }
    /// Every piece, in order.
    pub fn pieces(&self) -> impl Iterator<Item = Piece> + '_ {
        (0..self.n_pieces()).map(|k| self.piece(k))
    }
    /// The buffers, in order (buffer k holds pieces k·per_buffer, ...).
    pub fn buffers(&self) -> &[wgpu::Buffer] {
        &self.buffers
    }
    /// Bytes of all its buffers.
    pub fn bytes(&self) -> u64 {
        self.buffers.iter().map(|b| b.size()).sum()
    }

    /// The buffer holding element `i` and the byte offset of `i` in it.
    pub fn locate(&self, i: u64) -> (&wgpu::Buffer, u64) {
        let per = self.geom.per_buffer * self.geom.piece;
        let k = ((i / per) as usize).min(self.buffers.len() - 1);
        (&self.buffers[k], (i - k as u64 * per) * self.geom.elem)
    }

    /// Elements [first, first + len) as one binding: they must lie in one
    /// buffer and one binding (a piece, or part of one, always does). An empty
    /// range binds one element (bindings cannot be empty; kernels bound-check).
    pub fn binding(&self, first: u64, len: u64) -> wgpu::BufferBinding<'_> {
        let (buf, off) = self.locate(first);
        let size = (len.max(1) * self.geom.elem).min(buf.size() - off.min(buf.size()));
        debug_assert!(
            off + size <= buf.size(),
            "{}: [{first}, +{len}) crosses a buffer",
            self.label
        );
        range(buf, off, size.max(4))
    }

    /// Piece `k` as one binding (see [`SplitBuffer::binding`]).
    pub fn piece_binding(&self, k: usize) -> wgpu::BufferBinding<'_> {
        let p = self.piece(k);
        self.binding(p.first, p.len)
    }

    /// The whole array as one binding, when it is one piece.
    pub fn single(&self) -> Option<wgpu::BufferBinding<'_>> {
        (self.n_pieces() == 1).then(|| self.piece_binding(0))
    }

    /// Fill every element's every 32-bit word with `word` (through the queue).
    pub fn fill_u32(&self, ctx: &GpuContext, word: u32) {
        for b in &self.buffers {
            ctx.fill_words(b, word);
        }
    }

    /// Write `data` at element `first` (split at buffer boundaries).
    pub fn write<T: bytemuck::Pod>(&self, ctx: &GpuContext, first: u64, data: &[T]) {
        debug_assert_eq!(std::mem::size_of::<T>() as u64, self.geom.elem);
        let per = (self.geom.per_buffer * self.geom.piece) as usize;
        let mut at = first as usize;
        let mut rest = data;
        while !rest.is_empty() {
            let room = per - at % per;
            let (now, later) = rest.split_at(room.min(rest.len()));
            let (buf, off) = self.locate(at as u64);
            ctx.write_at(buf, off, now);
            at += now.len();
            rest = later;
        }
    }

    /// Elements [first, first + len) streamed to the host in chunks of at most
    /// [`READ_CHUNK`] bytes, each handed to `f` in order (stalls; for stats,
    /// export and tests). Host memory stays one chunk, whatever the length.
    pub fn read_chunks<T: bytemuck::Pod>(
        &self,
        ctx: &GpuContext,
        first: u64,
        len: u64,
        mut f: impl FnMut(&[T]) -> Result<()>,
    ) -> Result<()> {
        debug_assert_eq!(std::mem::size_of::<T>() as u64, self.geom.elem);
        let per = self.geom.per_buffer * self.geom.piece;
        let mut at = first;
        let end = first + len;
        while at < end {
            let n = (per - at % per).min(end - at);
            let (buf, off) = self.locate(at);
            read_range(ctx, buf, off, n as usize, &mut f)?;
            at += n;
        }
        Ok(())
    }

    /// Elements [first, first + len) as one host vector (allocated fallibly).
    pub fn read<T: bytemuck::Pod>(&self, ctx: &GpuContext, first: u64, len: u64) -> Result<Vec<T>> {
        let mut out = crate::host::try_with_capacity(&format!("readback of {}", self.label), len as usize)?;
        self.read_chunks(ctx, first, len, |c: &[T]| {
            out.extend_from_slice(c);
            Ok(())
        })?;
        Ok(out)
    }
}

/// Largest staging buffer of a readback (also capped by the device's buffer limit).
pub const READ_CHUNK: u64 = 64 << 20;

/// `len` elements of `buf` from byte `offset`, to the host in chunks handed to `f`.
pub fn read_range<T: bytemuck::Pod>(
    ctx: &GpuContext,
    buf: &wgpu::Buffer,
    offset: u64,
    len: usize,
    mut f: impl FnMut(&[T]) -> Result<()>,
) -> Result<()> {
    let elem = std::mem::size_of::<T>() as u64;
    let total = len as u64 * elem;
    if total == 0 {
        return Ok(());
    }
    let cap = READ_CHUNK.min(ctx.limits().max_buffer_size);
    // Whole elements and whole copy units (4 bytes) per chunk.
    let unit = elem * 4 / gcd(elem, 4);
    let chunk = (cap / unit).max(1) * unit;
    let staging_size = chunk.min(total.next_multiple_of(4));
    let staging = ctx.checked("readback staging", || {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.readback"),
            size: staging_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    })?;
    let map_err = |e: String| WispError::Map {
        context: "readback".into(),
        message: e,
    };
    let mut done = 0u64;
    while done < total {
        let bytes = chunk.min(total - done);
        let copy = bytes.next_multiple_of(4).min(buf.size() - (offset + done));
        let mut enc = ctx.encoder("wisp.readback");
        enc.copy_buffer_to_buffer(buf, offset + done, &staging, 0, copy);
        ctx.submit_and_wait(enc)?;
        let (tx, rx) = std::sync::mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, ..copy, move |r| {
            let _ = tx.send(r);
        });
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| map_err(e.to_string()))?;
        rx.recv()
            .map_err(|e| map_err(e.to_string()))?
            .map_err(|e| map_err(e.to_string()))?;
        {
            let view = staging.get_mapped_range(..copy).map_err(|e| map_err(e.to_string()))?;
            let r = f(bytemuck::cast_slice(&view[..bytes as usize]));
            drop(view);
            staging.unmap();
            r?;
        }
        done += bytes;
    }
    Ok(())
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// How a simulation's marker-sized arrays are cut: `len` markers in base
/// pieces of `base` (a multiple of [`Layout::UNIT`], the most `vec4` one
/// binding holds). Every marker-sized [`SplitBuffer`] is made through it, so
/// all of them split at the same marker indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    /// Markers (elements of every array cut by it).
    pub len: u64,
    /// Markers per base piece: a multiple of [`Layout::UNIT`].
    pub base: u64,
    /// The device limits it was computed from.
    pub limits: Limits,
}

impl Layout {
    /// Every piece is a whole number of radix-sort blocks (4096 keys), hence
    /// of workgroups (256) and scan blocks (2048).
    pub const UNIT: u64 = 4096;
    /// The widest marker element (`vec4<f32>`).
    pub const WIDEST: u64 = 16;

    /// The layout of `len` markers on `ctx`'s device.
    pub fn new(ctx: &GpuContext, len: u64) -> Result<Self> {
        Self::with_limits(Limits::of(ctx), len)
    }

    /// The layout of `len` markers under `limits`; too small a binding
    /// limit for one unit of `vec4` is an error.
    pub fn with_limits(limits: Limits, len: u64) -> Result<Self> {
        let base = limits.binding / Self::WIDEST / Self::UNIT * Self::UNIT;
        if base == 0 {
            return Err(WispError::TooLarge {
                what: format!(
                    "one piece of {} markers (vec4) in a storage binding (the adapter's binding limit)",
                    Self::UNIT
                ),
                needed: Self::UNIT * Self::WIDEST,
                limit: limits.binding,
            });
        }
        Ok(Layout { len, base, limits })
    }

    /// Elements per piece for elements of `elem` bytes: a whole number of base
    /// pieces, as many as one binding holds.
    pub fn piece(&self, elem: u64) -> u64 {
        self.base * (self.limits.binding / (elem * self.base)).max(1)
    }

    /// How an array of `elem`-byte elements is cut.
    pub fn geometry(&self, what: &str, elem: u64) -> Result<Geometry> {
        Geometry::new(self.limits, what, elem, self.len, self.piece(elem))
    }

    /// A marker-sized array of `elem`-byte elements.
    pub fn buffer(&self, ctx: &GpuContext, label: &str, elem: u64) -> Result<SplitBuffer> {
        SplitBuffer::new(ctx, label, elem, self.len, self.piece(elem))
    }

    /// The base pieces, as (first, len); none when there are no markers.
    pub fn ranges(&self) -> Vec<(u64, u64)> {
        let mut v = Vec::new();
        let mut first = 0;
        while first < self.len {
            let n = self.base.min(self.len - first);
            v.push((first, n));
            first += n;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAVAPIPE: Limits = Limits {
        binding: 128 << 20,
        buffer: (1 << 31) - 1,
        align: 256,
    };
    const SMALL: Limits = Limits {
        binding: 1 << 20,
        buffer: 4 << 20,
        align: 256,
    };

    #[test]
    fn pieces_nest_and_fit_the_limits() {
        for lim in [LAVAPIPE, SMALL] {
            for len in [1u64, 4095, 4096, 300_000, 12_000_000, 200_000_000] {
                let l = Layout::with_limits(lim, len).unwrap();
                assert_eq!(l.base % Layout::UNIT, 0);
                let ranges = l.ranges();
                assert_eq!(ranges.iter().map(|r| r.1).sum::<u64>(), len);
                for elem in [1u64, 4, 16] {
                    let g = l.geometry("t", elem).unwrap();
                    assert!(g.piece * elem <= lim.binding, "a piece fits a binding");
                    assert_eq!(g.piece % l.base, 0, "wide pieces are whole base pieces");
                    assert!(g.per_buffer * g.piece * elem <= lim.buffer, "buffers fit");
                    for k in 0..g.n_buffers() {
                        assert!(g.buffer_bytes(k) <= lim.buffer);
                    }
                    assert!(g.bytes() >= len * elem && g.bytes() < len * elem + 16 * g.n_buffers());
                    // Every base piece lies inside one piece of this array.
                    for &(first, n) in &ranges {
                        assert_eq!(first / g.piece, (first + n - 1) / g.piece);
                    }
                }
            }
        }
    }

    #[test]
    fn a_binding_below_one_unit_is_refused() {
        let lim = Limits {
            binding: 32 << 10,
            ..SMALL
        };
        assert!(Layout::with_limits(lim, 10).is_err());
    }
}
