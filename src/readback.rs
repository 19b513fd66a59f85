//! Reading device data back without stalling: copies are recorded into an
//! encoder, the caller submits it, the staging buffer is mapped
//! asynchronously, and [`PendingReadback::poll`] asks the device whether it is
//! done without waiting. For a frame loop (a window) that must never block on
//! the GPU; `twin::read` is the blocking form for tests, stats and export.

use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::image::Image;
use std::sync::{Arc, Mutex};

/// What a readback holds, laid out in its staging buffer.
#[derive(Clone, Debug)]
enum Layout {
    /// Byte ranges (offset, len) of each copied buffer.
    Buffers(Vec<(u64, u64)>),
    /// An 8-bit, 4-channel texture: rows padded to `row` bytes; `bgra` swaps
    /// red and blue back to RGBA.
    Texture {
        width: u32,
        height: u32,
        row: u32,
        bgra: bool,
    },
}

/// Copies recorded into an encoder that has not been submitted yet.
#[must_use = "map the readback after submitting the encoder that holds its copies"]
#[derive(Debug)]
pub struct Readback {
    staging: wgpu::Buffer,
    layout: Layout,
}

type MapResult = Arc<Mutex<Option<std::result::Result<(), wgpu::BufferAsyncError>>>>;

/// A readback being mapped: poll it (non-blocking) or wait for it.
#[derive(Debug)]
pub struct PendingReadback {
    staging: wgpu::Buffer,
    layout: Layout,
    done: MapResult,
}

fn staging(ctx: &GpuContext, size: u64) -> Result<wgpu::Buffer> {
    ctx.checked("readback staging", || {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.readback_async"),
            size: size.max(wgpu::COPY_BUFFER_ALIGNMENT),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    })
}

fn map_err(e: impl std::fmt::Display) -> WispError {
    WispError::Map {
        context: "readback".into(),
        message: e.to_string(),
    }
}

impl Readback {
    /// Record copies of the first `bytes` of each buffer (each a multiple of 4).
    pub fn buffers(ctx: &GpuContext, enc: &mut wgpu::CommandEncoder, parts: &[(&wgpu::Buffer, u64)]) -> Result<Self> {
        let mut ranges = Vec::with_capacity(parts.len());
        let mut at = 0u64;
        for (_, bytes) in parts {
            let len = bytes.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
            ranges.push((at, *bytes));
            at += len;
        }
        let staging = staging(ctx, at)?;
        for ((buf, _), (off, len)) in parts.iter().zip(&ranges) {
            if *len > 0 {
                enc.copy_buffer_to_buffer(
                    buf,
                    0,
                    &staging,
                    *off,
                    len.next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
                );
            }
        }
        Ok(Readback {
            staging,
            layout: Layout::Buffers(ranges),
        })
    }

    /// Record a copy of a whole `Rgba8Unorm(Srgb)` or `Bgra8Unorm(Srgb)` texture
    /// (made with `COPY_SRC`); it reads back as RGBA8 rows, top row first.
    pub fn texture(ctx: &GpuContext, enc: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) -> Result<Self> {
        use wgpu::TextureFormat as F;
        let bgra = match texture.format() {
            F::Rgba8Unorm | F::Rgba8UnormSrgb => false,
            F::Bgra8Unorm | F::Bgra8UnormSrgb => true,
            f => {
                return Err(WispError::invalid(
                    "readback texture format",
                    format!("{f:?}"),
                    "Rgba8Unorm or Bgra8Unorm (or their sRGB forms)",
                ))
            }
        };
        let (width, height) = (texture.width(), texture.height());
        let row = (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let staging = staging(ctx, row as u64 * height as u64)?;
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &staging,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(height),
                },
            },
            texture.size(),
        );
        Ok(Readback {
            staging,
            layout: Layout::Texture {
                width,
                height,
                row,
                bgra,
            },
        })
    }

    /// Start mapping; call after the encoder holding the copies was submitted.
    pub fn map(self) -> PendingReadback {
        let done: MapResult = Default::default();
        let d = done.clone();
        self.staging.map_async(wgpu::MapMode::Read, .., move |r| {
            if let Ok(mut g) = d.lock() {
                *g = Some(r);
            }
        });
        PendingReadback {
            staging: self.staging,
            layout: self.layout,
            done,
        }
    }
}

/// The bytes of a finished readback.
#[derive(Clone, Debug, PartialEq)]
pub enum ReadbackData {
    /// One byte vector per buffer, in the order given.
    Buffers(Vec<Vec<u8>>),
    /// A texture's pixels as RGBA8 (from [`Readback::texture`]).
    Image(Image),
}

impl PendingReadback {
    /// The data once the device has finished the copies and the map; `None`
    /// while it has not. Never waits: the device is polled, not waited on.
    pub fn poll(&self, ctx: &GpuContext) -> Option<Result<ReadbackData>> {
        if let Err(e) = ctx.device.poll(wgpu::PollType::Poll) {
            return Some(Err(map_err(e)));
        }
        let state = self.done.lock().ok()?.take();
        match state? {
            Ok(()) => Some(self.take()),
            Err(e) => Some(Err(map_err(e))),
        }
    }

    /// Wait for the data (blocks until the device is done).
    pub fn wait(self, ctx: &GpuContext) -> Result<ReadbackData> {
        loop {
            ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(map_err)?;
            if let Some(r) = self.done.lock().ok().and_then(|mut g| g.take()) {
                r.map_err(map_err)?;
                return self.take();
            }
        }
    }

    fn take(&self) -> Result<ReadbackData> {
        let view = self.staging.get_mapped_range(..).map_err(map_err)?;
        let out = match &self.layout {
            Layout::Buffers(ranges) => ReadbackData::Buffers(
                ranges
                    .iter()
                    .map(|&(o, l)| view[o as usize..(o + l) as usize].to_vec())
                    .collect(),
            ),
            &Layout::Texture {
                width,
                height,
                row,
                bgra,
            } => {
                let mut rgba = Vec::with_capacity((width * height * 4) as usize);
                for y in 0..height as usize {
                    let r = &view[y * row as usize..y * row as usize + width as usize * 4];
                    if bgra {
                        rgba.extend(r.chunks(4).flat_map(|p| [p[2], p[1], p[0], p[3]]));
                    } else {
                        rgba.extend_from_slice(r);
                    }
                }
                ReadbackData::Image(Image { width, height, rgba })
            }
        };
        drop(view);
        self.staging.unmap();
        Ok(out)
    }
}
