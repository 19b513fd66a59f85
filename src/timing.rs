//! Per-span GPU times from timestamp queries, for benchmarks and `wisp bench`.
//!
//! A span is bracketed by two empty compute passes that carry timestamp writes,
//! so any recorded work (one kernel or a whole multi-pass primitive) can be
//! timed without threading query indices through its recorder.

use crate::error::Result;
use crate::gpu::GpuContext;
use crate::twin;

#[derive(Debug)]
pub struct GpuTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    capacity: u32,
    next: u32,
    labels: Vec<String>,
    period_ns: f64,
}

impl GpuTimer {
    /// None when the device has no timestamp queries.
    pub fn new(ctx: &GpuContext, spans: u32) -> Option<Self> {
        if !ctx.has_timestamps() {
            return None;
        }
        let capacity = spans * 2;
        let queries = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("wisp.timer"),
            ty: wgpu::QueryType::Timestamp,
            count: capacity,
        });
        let resolve = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.timer.resolve"),
            size: capacity as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(GpuTimer {
            queries,
            resolve,
            capacity,
            next: 0,
            labels: Vec::new(),
            period_ns: ctx.queue.get_timestamp_period() as f64,
        })
    }

    fn mark(&mut self, enc: &mut wgpu::CommandEncoder) {
        let index = self.next;
        assert!(index < self.capacity, "GpuTimer: more spans than capacity");
        self.next += 1;
        let _ = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("wisp.timer"),
            // End-of-pass writes happen once all earlier work has finished
            // (bottom of pipe); a beginning-of-pass write may happen as soon
            // as the command is reached, before earlier dispatches complete.
            timestamp_writes: Some(wgpu::ComputePassTimestampWrites {
                query_set: &self.queries,
                beginning_of_pass_write_index: None,
                end_of_pass_write_index: Some(index),
            }),
        });
    }

    /// Time the work `f` records into `enc` as span `label`.
    pub fn span(&mut self, enc: &mut wgpu::CommandEncoder, label: &str, f: impl FnOnce(&mut wgpu::CommandEncoder)) {
        self.mark(enc);
        f(enc);
        self.mark(enc);
        self.labels.push(label.to_string());
    }

    /// Resolve and read back every span as (label, milliseconds); resets the timer.
    pub fn finish(&mut self, ctx: &GpuContext, mut enc: wgpu::CommandEncoder) -> Result<Vec<(String, f64)>> {
        if self.next > 0 {
            enc.resolve_query_set(&self.queries, 0..self.next, &self.resolve, 0);
        }
        ctx.submit_and_wait(enc)?;
        let ticks: Vec<u64> = twin::read(ctx, &self.resolve, self.next as usize)?;
        let out = self
            .labels
            .drain(..)
            .enumerate()
            .map(|(i, l)| {
                let dt = ticks[2 * i + 1].saturating_sub(ticks[2 * i]);
                (l, dt as f64 * self.period_ns * 1e-6)
            })
            .collect();
        self.next = 0;
        Ok(out)
    }
}
