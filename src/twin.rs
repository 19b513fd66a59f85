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

/// A storage buffer initialised with `value`, a parameter struct shared with
/// WGSL or a slice of them, laid out by encase ([`crate::gpu::storage_bytes`]).
pub fn upload_shader<T>(ctx: &GpuContext, label: &str, value: &T) -> Result<wgpu::Buffer>
where
    T: ?Sized + encase::ShaderType + encase::internal::WriteInto,
{
    upload(ctx, label, &crate::gpu::storage_bytes(value))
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

/// Write `data` into `buf` at byte `offset`, in pieces ([`GpuContext::write_at`]).
pub fn write_at<T: bytemuck::Pod>(ctx: &GpuContext, buf: &wgpu::Buffer, offset: u64, data: &[T]) {
    ctx.write_at(buf, offset, data)
}

/// Fill the whole of `buf` with the 32-bit `word` ([`GpuContext::fill_words`]).
pub fn fill_words(ctx: &GpuContext, buf: &wgpu::Buffer, word: u32) {
    ctx.fill_words(buf, word)
}

/// The worst element [`compare`] found: its relative (or, from
/// [`compare_abs`], absolute) error, where it is, and the two values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Worst {
    /// |gpu − cpu| / max(|cpu|, floor), or |gpu − cpu|; 0 when nothing differs.
    pub error: f32,
    /// The element (a `T` of the compared slices) and its f32 component.
    pub index: usize,
    pub component: usize,
    pub gpu: f32,
    pub cpu: f32,
}

impl std::fmt::Display for Worst {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:e} at element {} component {} (gpu {:e}, twin {:e})",
            self.error, self.index, self.component, self.gpu, self.cpu
        )
    }
}

/// Element by element, the worst relative error of `gpu` against the
/// reference `cpu`, |g − c| / max(|c|, floor), over slices of `T` made of
/// f32s (`f32`, `Vec4`, `[f32; 4]`, ...).
///
/// It sees everything: a length mismatch, a NaN or ±∞ in `gpu` where `cpu`
/// has a finite value, and a finite (or other non-finite) value where `cpu`
/// has NaN or ±∞ are each an `Err` naming the first such element. Matching
/// non-finite values (NaN against NaN, +∞ against +∞) count as equal, so a
/// slot the twin leaves dead (NaN) must be dead on the GPU too.
pub fn compare<T: bytemuck::Pod>(gpu: &[T], cpu: &[T], floor: f32) -> std::result::Result<Worst, String> {
    worst(gpu, cpu, |g, c, _| (g - c).abs() / c.abs().max(floor))
}

/// [`compare`] relative to each element's largest twin component: for
/// vectors, |g − c| / max(max_k |c_k|, floor), so a small component of a
/// long vector is held to the vector's length.
pub fn compare_elements<T: bytemuck::Pod>(gpu: &[T], cpu: &[T], floor: f32) -> std::result::Result<Worst, String> {
    worst(gpu, cpu, |g, c, row| (g - c).abs() / row.max(floor))
}

/// [`compare`] with the absolute error |g − c|.
pub fn compare_abs<T: bytemuck::Pod>(gpu: &[T], cpu: &[T]) -> std::result::Result<Worst, String> {
    worst(gpu, cpu, |g, c, _| (g - c).abs())
}

/// [`compare`], then the worst error must be at most `tol`; panics (for
/// tests) with `what`, the element and both values otherwise.
#[track_caller]
pub fn assert_close<T: bytemuck::Pod>(what: &str, gpu: &[T], cpu: &[T], floor: f32, tol: f32) -> Worst {
    check(what, compare(gpu, cpu, floor), tol, "relative")
}

/// [`compare_elements`], then the worst error must be at most `tol`.
#[track_caller]
pub fn assert_close_elements<T: bytemuck::Pod>(what: &str, gpu: &[T], cpu: &[T], floor: f32, tol: f32) -> Worst {
    check(what, compare_elements(gpu, cpu, floor), tol, "relative")
}

/// [`compare_abs`], then the worst absolute error must be at most `tol`.
#[track_caller]
pub fn assert_close_abs<T: bytemuck::Pod>(what: &str, gpu: &[T], cpu: &[T], tol: f32) -> Worst {
    check(what, compare_abs(gpu, cpu), tol, "absolute")
}

#[track_caller]
fn check(what: &str, r: std::result::Result<Worst, String>, tol: f32, kind: &str) -> Worst {
    match r {
        Err(e) => panic!("{what}: {e}"),
        // Within only when ordered and at most `tol`: a NaN error (which
        // `worst` never gives) fails too.
        Ok(w)
            if !matches!(
                w.error.partial_cmp(&tol),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            ) =>
        {
            panic!("{what}: {kind} error {w}, allowed {tol:e}")
        }
        Ok(w) => w,
    }
}

fn worst<T: bytemuck::Pod>(
    gpu: &[T],
    cpu: &[T],
    err: impl Fn(f32, f32, f32) -> f32,
) -> std::result::Result<Worst, String> {
    let k = (std::mem::size_of::<T>() / 4).max(1);
    if gpu.len() != cpu.len() {
        return Err(format!(
            "{} elements from the GPU, {} from the twin",
            gpu.len(),
            cpu.len()
        ));
    }
    let g: &[f32] = bytemuck::cast_slice(gpu);
    let c_all: &[f32] = bytemuck::cast_slice(cpu);
    let c = c_all;
    let mut w = Worst {
        error: 0.0,
        index: 0,
        component: 0,
        gpu: 0.0,
        cpu: 0.0,
    };
    for (i, (&g, &c)) in g.iter().zip(c).enumerate() {
        let at = |what: &str| format!("element {} component {}: gpu {g:?}, twin {c:?} ({what})", i / k, i % k);
        if !c.is_finite() || !g.is_finite() {
            let same = (c.is_nan() && g.is_nan()) || c == g;
            if !same {
                return Err(at(if c.is_finite() {
                    "non-finite where the twin is finite"
                } else {
                    "the twin's non-finite value not matched"
                }));
            }
            continue;
        }
        let row = &c_all[(i / k) * k..(i / k + 1) * k];
        let e = err(g, c, row.iter().map(|x| x.abs()).fold(0.0, f32::max));
        if e > w.error || e.is_nan() {
            w = Worst {
                error: e,
                index: i / k,
                component: i % k,
                gpu: g,
                cpu: c,
            };
        }
    }
    Ok(w)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compare_reports_the_worst_element() {
        let w = compare(&[1.0f32, 2.0, 3.3], &[1.0, 2.0, 3.0], 1e-6).unwrap();
        assert_eq!((w.index, w.gpu, w.cpu), (2, 3.3, 3.0));
        assert!((w.error - 0.1).abs() < 1e-6);
        let v = [glam::Vec4::new(0.0, 1.0, 2.0, 3.0), glam::Vec4::new(4.0, 5.0, 6.0, 7.5)];
        let r = [glam::Vec4::new(0.0, 1.0, 2.0, 3.0), glam::Vec4::new(4.0, 5.0, 6.0, 7.0)];
        let w = compare_abs(&v, &r).unwrap();
        assert_eq!((w.index, w.component, w.error), (1, 3, 0.5));
    }

    #[test]
    fn compare_fails_on_every_non_finite_mismatch() {
        let nan = f32::NAN;
        let inf = f32::INFINITY;
        // One NaN among many finite values: the old fold(0.0, f32::max) dropped it.
        let mut g = vec![1.0f32; 50_000];
        let c = g.clone();
        g[31_337] = nan;
        assert!(compare(&g, &c, 1e-6).unwrap_err().contains("element 31337"));
        // The twin's ∞ or NaN against a finite GPU value.
        assert!(compare(&[1.0f32], &[inf], 1e-6).is_err());
        assert!(compare(&[1.0f32], &[nan], 1e-6).is_err());
        assert!(compare(&[-inf], &[inf], 1e-6).is_err());
        assert!(compare(&[inf], &[nan], 1e-6).is_err());
        assert!(compare(&[1.0f32, 2.0], &[1.0], 1e-6).is_err());
        // Matching non-finite values are equal (dead slots, a twin's own ∞).
        let w = compare(&[nan, inf, -inf, 2.0], &[nan, inf, -inf, 2.0], 1e-6).unwrap();
        assert_eq!(w.error, 0.0);
        // Finite values whose difference overflows are an infinite error, not dropped.
        assert_eq!(compare_abs(&[f32::MAX], &[-f32::MAX]).unwrap().error, inf);
    }

    #[test]
    #[should_panic(expected = "allowed")]
    fn assert_close_panics_past_the_tolerance() {
        assert_close("t", &[1.1f32], &[1.0], 1e-6, 1e-3);
    }
}
