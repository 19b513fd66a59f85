//! Presenting wisp's frame on a window surface. wisp composites into an
//! `Rgba8Unorm` texture whose bytes are the PNG's bytes (sRGB-encoded
//! colours, stored as they are). A surface is often `Bgra8Unorm` or
//! `Bgra8UnormSrgb`; a copy cannot swap channels and an sRGB target would
//! encode the colours a second time, so a one-triangle pipeline (`wgsl/view/blit.wgsl`)
//! loads each texel and writes it through a non-sRGB view of the surface:
//! the window shows exactly the bytes `wisp run` writes.

use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use wgpu::TextureFormat as F;

pub const SHADER: &str = "view/blit.wgsl";

/// How the frame's bytes reach the surface unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FormatChoice {
    /// The surface's format.
    pub surface: F,
    /// The format the blit writes through: the surface's, or its non-sRGB form.
    pub view: F,
    /// The written values are decoded to linear first (the view encodes on
    /// write, or stores linear light), so the displayed colour is the same.
    pub decode: bool,
}

/// The best of the surface's formats for showing sRGB-encoded bytes as they are.
pub fn choose_format(formats: &[F]) -> Option<FormatChoice> {
    // An 8-bit non-sRGB format: the bytes go through untouched.
    for f in [F::Bgra8Unorm, F::Rgba8Unorm] {
        if formats.contains(&f) {
            return Some(FormatChoice {
                surface: f,
                view: f,
                decode: false,
            });
        }
    }
    // An 8-bit sRGB format, written through its non-sRGB view (wgpu allows a
    // surface's view formats to differ from it in sRGB-ness only).
    for f in [F::Bgra8UnormSrgb, F::Rgba8UnormSrgb] {
        if formats.contains(&f) {
            return Some(FormatChoice {
                surface: f,
                view: f.remove_srgb_suffix(),
                decode: false,
            });
        }
    }
    // Anything else (10-bit, float): written as colours, decoded where the
    // format encodes on write or holds linear values.
    let f = *formats.first()?;
    Some(FormatChoice {
        surface: f,
        view: f,
        decode: f.is_srgb() || matches!(f, F::Rgba16Float | F::Rgba32Float),
    })
}

/// Mirrors WGSL `struct Blit` (its `_pad`: encase rounds to the vec2's 8 bytes).
#[derive(Clone, Copy, Debug, encase::ShaderType)]
pub struct BlitParams {
    /// Frame texels per surface pixel.
    pub scale: glam::Vec2,
    /// 1: decode the frame's sRGB bytes (a linear surface format).
    pub decode: u32,
}

/// The surface's configuration and the blit that fills it.
#[derive(Debug)]
pub struct Presenter {
    pub config: wgpu::SurfaceConfiguration,
    pub choice: FormatChoice,
    /// The surface can be copied from, so a screenshot can be read from the
    /// presented image itself.
    pub readable: bool,
    pipeline: wgpu::RenderPipeline,
    uniform: wgpu::Buffer,
}

impl Presenter {
    /// Configure `surface` (`width`×`height`) on `ctx`'s device and build the blit.
    pub fn new(
        ctx: &GpuContext,
        surface: &wgpu::Surface<'_>,
        adapter: &wgpu::Adapter,
        width: u32,
        height: u32,
    ) -> Result<Self> {
        let caps = surface.get_capabilities(adapter);
        let choice = choose_format(&caps.formats).ok_or_else(|| WispError::Window {
            message: "the window's surface offers no format on this adapter".into(),
        })?;
        let readable = caps.usages.contains(wgpu::TextureUsages::COPY_SRC)
            && matches!(
                choice.surface,
                F::Bgra8Unorm | F::Rgba8Unorm | F::Bgra8UnormSrgb | F::Rgba8UnormSrgb
            );
        let mut usage = wgpu::TextureUsages::RENDER_ATTACHMENT;
        if readable {
            usage |= wgpu::TextureUsages::COPY_SRC;
        }
        let alpha_mode = if caps.alpha_modes.contains(&wgpu::CompositeAlphaMode::Opaque) {
            wgpu::CompositeAlphaMode::Opaque
        } else {
            caps.alpha_modes
                .first()
                .copied()
                .unwrap_or(wgpu::CompositeAlphaMode::Auto)
        };
        let config = wgpu::SurfaceConfiguration {
            usage,
            format: choice.surface,
            color_space: wgpu::SurfaceColorSpace::Auto,
            width: width.max(1),
            height: height.max(1),
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode,
            view_formats: if choice.view != choice.surface {
                vec![choice.view]
            } else {
                Vec::new()
            },
        };
        let src = crate::shaders::assemble(SHADER)?;
        let pipeline = ctx.scoped(SHADER, || {
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(SHADER),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            Ok(ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("wisp.view_blit"),
                layout: None,
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: choice.view,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                multiview_mask: None,
                cache: None,
            }))
        })?;
        let uniform = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.view_blit"),
            size: <BlitParams as encase::ShaderSize>::SHADER_SIZE.get(),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let p = Presenter {
            config,
            choice,
            readable,
            pipeline,
            uniform,
        };
        p.configure(ctx, surface)?;
        Ok(p)
    }

    /// (Re)configure the surface at the configuration's size.
    pub fn configure(&self, ctx: &GpuContext, surface: &wgpu::Surface<'_>) -> Result<()> {
        ctx.checked("window surface", || surface.configure(&ctx.device, &self.config))
    }

    /// A new size (pixels, at least 1×1).
    pub fn resize(&mut self, ctx: &GpuContext, surface: &wgpu::Surface<'_>, width: u32, height: u32) -> Result<()> {
        self.config.width = width.max(1);
        self.config.height = height.max(1);
        self.configure(ctx, surface)
    }

    /// Draw `frame` (an `Rgba8Unorm` texture) over the whole of `target` (a
    /// surface texture of this configuration).
    pub fn record(
        &self,
        ctx: &GpuContext,
        enc: &mut wgpu::CommandEncoder,
        frame: &wgpu::TextureView,
        frame_size: (u32, u32),
        target: &wgpu::Texture,
    ) {
        let params = BlitParams {
            scale: glam::Vec2::new(
                frame_size.0 as f32 / target.width() as f32,
                frame_size.1 as f32 / target.height() as f32,
            ),
            decode: self.choice.decode as u32,
        };
        ctx.queue
            .write_buffer(&self.uniform, 0, &crate::gpu::uniform_bytes(&params));
        let view = target.create_view(&wgpu::TextureViewDescriptor {
            format: Some(self.choice.view),
            ..Default::default()
        });
        let bg = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("wisp.view_blit"),
            layout: &self.pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(frame),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: self.uniform.as_entire_binding(),
                },
            ],
        });
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("wisp.view_blit"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bg, &[]);
        pass.draw(0..3, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_bytes_reach_the_surface_unencoded() {
        // Mesa's X11 and Wayland surfaces offer both; the non-sRGB one wins.
        let c = choose_format(&[F::Bgra8UnormSrgb, F::Bgra8Unorm]).unwrap();
        assert_eq!((c.surface, c.view, c.decode), (F::Bgra8Unorm, F::Bgra8Unorm, false));
        // sRGB only: written through the non-sRGB view, so nothing encodes twice.
        let c = choose_format(&[F::Bgra8UnormSrgb]).unwrap();
        assert_eq!((c.surface, c.view, c.decode), (F::Bgra8UnormSrgb, F::Bgra8Unorm, false));
        // A float surface holds linear light: the blit decodes.
        let c = choose_format(&[F::Rgba16Float]).unwrap();
        assert_eq!((c.surface, c.decode), (F::Rgba16Float, true));
        let c = choose_format(&[F::Rgb10a2Unorm]).unwrap();
        assert!(!c.decode);
        assert_eq!(choose_format(&[]), None);
    }
}
