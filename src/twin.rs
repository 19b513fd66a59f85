//! Helpers for running a kernel beside its CPU twin: upload, poison, read back.
//!
//! Readbacks stall the device; they are for tests, stats and export, never for
//! the per-frame stage chain.

use crate::error::{Result, WispError};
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
    let words = (buf.size() / 4) as usize;
    // In pieces, so poisoning a 256 MiB buffer does not need a 256 MiB staging vector.
    const CHUNK: usize = 1 << 22;
    let chunk = vec![POISON; CHUNK.min(words)];
    let mut at = 0usize;
    while at < words {
        let n = CHUNK.min(words - at);
        ctx.queue
            .write_buffer(buf, (at * 4) as u64, bytemuck::cast_slice(&chunk[..n]));
        at += n;
    }
}

/// Copy the first `len` elements of `buf` back to the host (waits for the device).
pub fn read<T: bytemuck::Pod>(ctx: &GpuContext, buf: &wgpu::Buffer, len: usize) -> Result<Vec<T>> {
    let bytes = (len * std::mem::size_of::<T>()) as u64;
    if bytes == 0 {
        return Ok(Vec::new());
    }
    let size = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
    let staging = ctx.checked("readback staging", || {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    })?;
    let mut enc = ctx.encoder("wisp.readback");
    enc.copy_buffer_to_buffer(buf, 0, &staging, 0, size);
    ctx.submit_and_wait(enc)?;
    let (tx, rx) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| WispError::Map {
            context: "readback".into(),
            message: e.to_string(),
        })?;
    rx.recv()
        .map_err(|e| WispError::Map {
            context: "readback".into(),
            message: e.to_string(),
        })?
        .map_err(|e| WispError::Map {
            context: "readback".into(),
            message: e.to_string(),
        })?;
    let view = staging.get_mapped_range(..).map_err(|e| WispError::Map {
        context: "readback".into(),
        message: e.to_string(),
    })?;
    let out: Vec<T> = bytemuck::cast_slice(&view[..bytes as usize]).to_vec();
    drop(view);
    staging.unmap();
    Ok(out)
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
