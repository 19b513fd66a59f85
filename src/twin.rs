//! Helpers for running a kernel beside its CPU twin: upload, poison, read back.
//!
//! Readbacks stall the device; they are for tests, stats and export, never for
//! the per-frame stage chain.

use crate::error::Result;
use crate::gpu::GpuContext;

/// The 32-bit pattern written into outputs before a run, so that any element a
/// kernel failed to write shows up (as a NaN for floats, a huge value for ints).
pub const POISON: u32 = 0xDEAD_BEEF;

/// A storage buffer initialised with `data`.
pub fn upload<T: bytemuck::Pod>(ctx: &GpuContext, label: &str, data: &[T]) -> Result<wgpu::Buffer> {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    let buf = ctx.storage_buffer(label, bytes.len() as u64)?;
    write(ctx, &buf, data);
    Ok(buf)
}

/// Overwrite the start of `buf` with `data`.
pub fn write<T: bytemuck::Pod>(ctx: &GpuContext, buf: &wgpu::Buffer, data: &[T]) {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    // write_buffer needs a multiple of 4 bytes; every wisp element type is.
    if !bytes.is_empty() {
        ctx.queue.write_buffer(buf, 0, bytes);
    }
}

/// Fill the whole of `buf` with [`POISON`].
pub fn poison(ctx: &GpuContext, buf: &wgpu::Buffer) {
    fill_words(ctx, buf, POISON);
}

/// Copy the first `len` elements of `buf` back to the host (waits for the
/// device). In staging chunks of at most [`crate::split::READ_CHUNK`] bytes,
/// into a vector allocated fallibly.
pub fn read<T: bytemuck::Pod>(ctx: &GpuContext, buf: &wgpu::Buffer, len: usize) -> Result<Vec<T>> {
    let mut out = crate::host::try_with_capacity("readback", len)?;
    crate::split::read_range(ctx, buf, 0, len, |c: &[T]| {
        out.extend_from_slice(c);
        Ok(())
    })?;
    Ok(out)
}

/// Write `data` into `buf` at byte `offset`, in pieces, so a large write
/// needs no staging copy of its own size.
pub fn write_at<T: bytemuck::Pod>(ctx: &GpuContext, buf: &wgpu::Buffer, offset: u64, data: &[T]) {
    let bytes: &[u8] = bytemuck::cast_slice(data);
    const CHUNK: usize = 1 << 24;
    let mut at = 0usize;
    while at < bytes.len() {
        let n = CHUNK.min(bytes.len() - at);
        ctx.queue.write_buffer(buf, offset + at as u64, &bytes[at..at + n]);
        at += n;
    }
}

/// Fill the whole of `buf` with the 32-bit `word`, in pieces.
pub fn fill_words(ctx: &GpuContext, buf: &wgpu::Buffer, word: u32) {
    let words = (buf.size() / 4) as usize;
    const CHUNK: usize = 1 << 20;
    let chunk = vec![word; CHUNK.min(words)];
    let mut at = 0usize;
    while at < words {
        let n = CHUNK.min(words - at);
        ctx.queue
            .write_buffer(buf, (at * 4) as u64, bytemuck::cast_slice(&chunk[..n]));
        at += n;
    }
}

/// Largest relative error between two float slices, relative to
/// `max(|cpu|, floor)` per element. NaN anywhere counts as infinite.
pub fn max_rel_error(gpu: &[f32], cpu: &[f32], floor: f32) -> f32 {
    assert_eq!(gpu.len(), cpu.len(), "length mismatch");
    gpu.iter()
        .zip(cpu)
        .map(|(&g, &c)| {
            if g.is_nan() || c.is_nan() {
                f32::INFINITY
            } else {
                (g - c).abs() / c.abs().max(floor)
            }
        })
        .fold(0.0, f32::max)
}

/// One binding of a kernel run by [`run_kernel`]: uniform bytes, or a buffer.
pub enum Bind<'a> {
    Uniform(&'a [u8]),
    Buffer(&'a wgpu::Buffer),
}

/// Run one kernel once over `workgroups` workgroups with bindings in binding
/// order, and wait. For twin tests and tools; stages record through their plans.
pub fn run_kernel(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    label: &str,
    binds: &[Bind<'_>],
    workgroups: u32,
) -> Result<()> {
    ctx.scoped(label, || {
        let uniforms: Vec<Option<wgpu::Buffer>> = binds
            .iter()
            .map(|b| match b {
                Bind::Uniform(bytes) => {
                    let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some(label),
                        size: (bytes.len() as u64).next_multiple_of(16),
                        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    });
                    ctx.queue.write_buffer(&buf, 0, bytes);
                    Some(buf)
                }
                Bind::Buffer(_) => None,
            })
            .collect();
        let entries: Vec<wgpu::BufferBinding> = binds
            .iter()
            .zip(&uniforms)
            .map(|(b, u)| match (b, u) {
                (_, Some(u)) => u.as_entire_buffer_binding(),
                (Bind::Buffer(b), None) => b.as_entire_buffer_binding(),
                (Bind::Uniform(_), None) => unreachable!("uniforms were made above"),
            })
            .collect();
        let bg = ctx.bind(label, pipeline, &entries);
        let mut enc = ctx.encoder(label);
        crate::gpu::dispatch(&mut enc, label, pipeline, &bg, workgroups, None);
        ctx.submit_and_wait(enc)
    })
}
