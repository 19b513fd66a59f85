//! Stage **composite** (paper §7.1): the depth-sorted markers drawn back to
//! front as point sprites (one instanced triangle around each sprite's disc)
//! with "over" blending into an RGBA8 target, each shaded by its smoothed
//! shadow. Coverage: pixel centres inside the unit disc; alpha = opacity
//! (1 − r²).
//!
//! Shader `wgsl/render/composite.wgsl` (a render pipeline); twin [`composite`]
//! (a CPU rasteriser with the same rules); host [`CompositeGpu`].
//!
//! Coloured scenes (some `[[emitter]] color`) give each sprite its marker's
//! colour (RGBA8, `stages::color`) as the fully lit colour in place of
//! `render.color`: lit colour = marker colour × (1 − strength · shadow). Their
//! entry points (`vs_direct_color`, `vs_sprites_color`) and the colour gather
//! (`composite_gather_color.wgsl`) are built only for such scenes
//! ([`ColorPipelines`]).

use super::{Pipelines, RenderInputs, RenderParams, FORMAT};
use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::grid::ceil_f32;
use crate::image::Image;
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::sim::params::FrameParams;
use crate::split::SplitBuffer;
use crate::twin;
use crate::sim::stages::color::unpack;
use glam::{Mat4, Vec3, Vec4};

/// The shader file and its bindings, in order (a test checks them).
pub const SHADER: &str = "render/composite.wgsl";
pub const BINDINGS: &[&str] = &["rp", "order", "positions", "shade", "sprites", "colors", "sprite_colors"];

// ---- CPU twin ----

fn quantise(x: f32) -> f32 {
    (x.clamp(0.0, 1.0) * 255.0).round() / 255.0
}

/// Twin of `composite.wgsl`: rasterise the first `count` sorted sprites back to
/// front into an RGBA8 image (row-major, top row first), with the shader's
/// coverage (pixel centres inside the sprite's disc, found in its square)
/// and "over" blending quantised to 8 bits after every sprite, as an 8-bit
/// render target does. `colors` (coloured scenes; `vs_direct_color`): each
/// marker's RGBA8 colour, drawn in place of `r.color`'s rgb.
pub fn composite(
    r: &RenderParams,
    order: &[u32],
    positions: &[Vec4],
    shade: &[f32],
    colors: Option<&[u32]>,
    count: usize,
) -> Vec<u8> {
    let (w, h) = (r.width as usize, r.height as usize);
    let bg = r.background;
    let mut img: Vec<[f32; 3]> = vec![[quantise(bg.x), quantise(bg.y), quantise(bg.z)]; w * h];
    let m = r.view_proj;
    let color = r.color;
    for &mi in &order[..count] {
        let p = positions[mi as usize].truncate();
        if !p.is_finite() {
            continue;
        }
        let c = m * p.extend(1.0);
        // As the shader: no sprite behind the camera or for a non-finite projection.
        if !c.is_finite() || c.w <= 1e-4 {
            continue;
        }
        let rad = (r.particle_size * r.px_scale / c.w).clamp(0.5, 64.0);
        let px = (c.x / c.w * 0.5 + 0.5) * w as f32;
        let py = (0.5 - c.y / c.w * 0.5) * h as f32;
        let s = shade[mi as usize];
        let lit = 1.0 - r.strength * if s.is_finite() { s } else { 0.0 };
        let base = colors.map_or(color.truncate(), |c| Vec3::from_array(unpack(c[mi as usize])));
        let rgb = base * lit;
        let x0 = (ceil_f32(px - rad - 0.5).max(0.0)) as usize;
        let x1 = (ceil_f32(px + rad - 0.5).min(w as f32)).max(0.0) as usize;
        let y0 = (ceil_f32(py - rad - 0.5).max(0.0)) as usize;
        let y1 = (ceil_f32(py + rad - 0.5).min(h as f32)).max(0.0) as usize;
        for y in y0..y1 {
            for x in x0..x1 {
                let uv = glam::Vec2::new((x as f32 + 0.5 - px) / rad, (y as f32 + 0.5 - py) / rad);
                let r2 = uv.dot(uv);
                if r2 >= 1.0 {
                    continue;
                }
                let a = color.w * (1.0 - r2);
                let d = &mut img[y * w + x];
                for ch in 0..3 {
                    d[ch] = quantise(rgb[ch] * a + d[ch] * (1.0 - a));
                }
            }
        }
    }
    img.iter()
        .flat_map(|c| {
            [
                (c[0] * 255.0).round() as u8,
                (c[1] * 255.0).round() as u8,
                (c[2] * 255.0).round() as u8,
                255,
            ]
        })
        .collect()
}

/// One sprite's footprint and colour, as [`composite`] computes them.
#[derive(Clone, Copy)]
struct Sprite {
    px: f32,
    py: f32,
    rad: f32,
    rgb: [f32; 3],
    x0: u16,
    x1: u16,
    y0: u16,
    y1: u16,
}

fn sprite(r: &RenderParams, m: &Mat4, base: Vec3, p: Vec4, s: f32) -> Option<Sprite> {
    let (w, h) = (r.width as usize, r.height as usize);
    let p = p.truncate();
    if !p.is_finite() {
        return None;
    }
    let c = *m * p.extend(1.0);
    if !c.is_finite() || c.w <= 1e-4 {
        return None;
    }
    let rad = (r.particle_size * r.px_scale / c.w).clamp(0.5, 64.0);
    let px = (c.x / c.w * 0.5 + 0.5) * w as f32;
    let py = (0.5 - c.y / c.w * 0.5) * h as f32;
    let lit = 1.0 - r.strength * if s.is_finite() { s } else { 0.0 };
    let rgb = (base * lit).to_array();
    let x0 = (ceil_f32(px - rad - 0.5).max(0.0)) as usize;
    let x1 = (ceil_f32(px + rad - 0.5).min(w as f32)).max(0.0) as usize;
    let y0 = (ceil_f32(py - rad - 0.5).max(0.0)) as usize;
    let y1 = (ceil_f32(py + rad - 0.5).min(h as f32)).max(0.0) as usize;
    // Images are at most 8192 pixels a side (the scene check).
    let c16 = |v: usize| v.min(u16::MAX as usize) as u16;
    (x0 < x1 && y0 < y1).then_some(Sprite {
        px,
        py,
        rad,
        rgb,
        x0: c16(x0),
        x1: c16(x1),
        y0: c16(y0),
        y1: c16(y1),
    })
}

/// The twin's `(x.clamp(0, 1) * 255).round() as u8` without a libm call per
/// channel (what the parallel compositor runs per pixel): for 0 <= v <= 255
/// the fraction v - trunc(v) is exact, so rounding half away from zero is
/// trunc(v) + (fraction >= 0.5), bit for bit; NaN gives 0 both ways.
fn to_u8(x: f32) -> u8 {
    let v = x.clamp(0.0, 1.0) * 255.0;
    let t = v as u32;
    (t + (v - t as f32 >= 0.5) as u32) as u8
}

/// One pixel's "over" blend of colour `rgb` at alpha `a`, as the twin does it
/// per channel (`to_u8(rgb·a + d·(1 − a))`, `d` the pixel's 8-bit value as
/// k/255), the three channels in the lanes of one SSE2 register: the same
/// IEEE operations per lane, so the same bytes. SSE2 is part of every x86-64.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn blend(d: [u8; 3], rgb: &[f32; 3], a: f32, unit: &[f32]) -> [u8; 3] {
    use std::arch::x86_64::*;
    // SAFETY: value-only intrinsics (no memory access) of SSE2, which the
    // x86_64 target always enables.
    unsafe {
        let c = _mm_setr_ps(rgb[0], rgb[1], rgb[2], 0.0);
        let dv = _mm_setr_ps(unit[d[0] as usize], unit[d[1] as usize], unit[d[2] as usize], 0.0);
        let x = _mm_add_ps(_mm_mul_ps(c, _mm_set1_ps(a)), _mm_mul_ps(dv, _mm_set1_ps(1.0 - a)));
        // to_u8 per lane: clamp (no NaN reaches here: colours, alphas and
        // pixels are finite), scale, truncate, and round the fraction up at ½.
        let v = _mm_mul_ps(
            _mm_min_ps(_mm_max_ps(x, _mm_setzero_ps()), _mm_set1_ps(1.0)),
            _mm_set1_ps(255.0),
        );
        let t = _mm_cvttps_epi32(v);
        let up = _mm_castps_si128(_mm_cmpge_ps(_mm_sub_ps(v, _mm_cvtepi32_ps(t)), _mm_set1_ps(0.5)));
        let k = _mm_sub_epi32(t, up);
        let bytes = _mm_packus_epi16(_mm_packs_epi32(k, k), _mm_setzero_si128());
        let [b0, b1, b2, _] = _mm_cvtsi128_si32(bytes).to_le_bytes();
        [b0, b1, b2]
    }
}

/// [`blend`] channel by channel, where there is no SSE2.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn blend(d: [u8; 3], rgb: &[f32; 3], a: f32, unit: &[f32]) -> [u8; 3] {
    [0, 1, 2].map(|ch| to_u8(rgb[ch] * a + unit[d[ch] as usize] * (1.0 - a)))
}

/// [`composite`] on every core: the image in bands of rows, each band drawing
/// every sprite that touches it in the same back-to-front order with the same
/// arithmetic per pixel, so the image is the twin's byte for byte. Pixels are
/// kept as their 8-bit values (the twin keeps k/255 in f32, the same number).
pub fn composite_par(
    r: &RenderParams,
    order: &[u32],
    positions: &[Vec4],
    shade: &[f32],
    colors: Option<&[u32]>,
    count: usize,
) -> Vec<u8> {
    composite_bands(r, order, positions, shade, colors, count, 1 << 15)
}

/// k/255 for every 8-bit k: a pixel's value as the twin holds it.
fn unit() -> Vec<f32> {
    (0..256).map(|k| k as f32 / 255.0).collect()
}

/// Rows per band of [`composite_par`]: a band's pixels (3 bytes each) stay in
/// the core's cache while its sprites stream past.
const BAND: usize = 16;

/// [`composite_par`] with the sorted order cut into chunks of `chunk` sprites.
/// Each chunk, in parallel, gathers its markers in a loop that does nothing
/// else (the gather is random access into the marker buffers, and a bare loop
/// keeps many of those loads in flight), computes their footprints and copies
/// each into the list of every band it touches; a band then draws chunk after
/// chunk, so it reads its sprites in sequence, still back to front.
fn composite_bands(
    r: &RenderParams,
    order: &[u32],
    positions: &[Vec4],
    shade: &[f32],
    colors: Option<&[u32]>,
    count: usize,
    chunk: usize,
) -> Vec<u8> {
    use rayon::prelude::*;
    let (w, h) = (r.width as usize, r.height as usize);
    let m = r.view_proj;
    let color = r.color;
    let n_bands = h.div_ceil(BAND);
    let lists: Vec<Vec<Vec<Sprite>>> = order[..count]
        .par_chunks(chunk.max(1))
        .map(|ids| {
            let marks: Vec<(Vec4, f32, Vec3)> = ids
                .iter()
                .map(|&mi| {
                    let base = colors.map_or(color.truncate(), |c| Vec3::from_array(unpack(c[mi as usize])));
                    (positions[mi as usize], shade[mi as usize], base)
                })
                .collect();
            let mut bands: Vec<Vec<Sprite>> = vec![Vec::new(); n_bands];
            for sp in marks.into_iter().filter_map(|(p, s, base)| sprite(r, &m, base, p, s)) {
                for list in &mut bands[sp.y0 as usize / BAND..=(sp.y1 as usize - 1) / BAND] {
                    list.push(sp);
                }
            }
            bands
        })
        .collect();
    let unit = unit();
    let k8 = to_u8;
    let bg = r.background;
    let bgk = [k8(bg.x), k8(bg.y), k8(bg.z)];
    let mut img = vec![0u8; w * h * 4];
    img.par_chunks_mut(w * 4 * BAND).enumerate().for_each(|(b, band)| {
        let (r0, r1) = (b * BAND, (b * BAND + band.len() / (w * 4)).min(h));
        let mut px = vec![bgk; w * (r1 - r0)];
        // The squared horizontal offsets of a sprite's columns, once per
        // band; r² is then u² + v², the twin's `uv.dot(uv)` to the bit.
        let mut u2 = vec![0f32; w];
        for sp in lists.iter().flat_map(|l| &l[b]) {
            let (x0, x1) = (sp.x0 as usize, sp.x1 as usize);
            let (y0, y1) = ((sp.y0 as usize).max(r0), (sp.y1 as usize).min(r1));
            let cols = &mut u2[..x1 - x0];
            for (k, c) in cols.iter_mut().enumerate() {
                let u = ((x0 + k) as f32 + 0.5 - sp.px) / sp.rad;
                *c = u * u;
            }
            for y in y0..y1 {
                let v = (y as f32 + 0.5 - sp.py) / sp.rad;
                let v2 = v * v;
                let row = &mut px[(y - r0) * w + x0..(y - r0) * w + x1];
                for (d, &c) in row.iter_mut().zip(cols.iter()) {
                    let r2 = c + v2;
                    if r2 >= 1.0 {
                        continue;
                    }
                    *d = blend(*d, &sp.rgb, color.w * (1.0 - r2), &unit);
                }
            }
        }
        for (o, p) in band.chunks_mut(4).zip(&px) {
            for ch in 0..3 {
                o[ch] = (unit[p[ch] as usize] * 255.0).round() as u8;
            }
            o[3] = 255;
        }
    });
    img
}

/// The CPU executor's compositing.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let f = if s.parallel { composite_par } else { composite };
    if let Some(r) = &mut s.render {
        let rp = r.rp;
        let rgba = f(
            &rp,
            &r.order,
            &s.marker_pos,
            &r.shade,
            s.marker_color.as_ref().map(|c| &c.colors[..]),
            fp.n_emitted.min(rp.n_markers) as usize,
        );
        r.image = Some(Image {
            width: rp.width,
            height: rp.height,
            rgba,
        });
    }
}

// ---- GPU host ----
//
// How compositing reaches markers in several bindings. The vertex shader of
// one draw can read only the bindings of its bind group, and an array of
// bindings (binding arrays) is not portable. Measured choices (lavapipe,
// docs/performance.md): drawing straight from positions[order[j]] when every
// marker buffer is one binding (no extra pass, no extra memory: the common
// case, and byte-identical frames to before); otherwise the sorted order is
// cut into windows, each window gathered piece by piece into sprites (xyz,
// shade) by a compute pass and drawn from them in order, window after window
// into the same target, so the back-to-front order holds across pieces. The
// window lives in the depth keys' buffer, free once the sort is done: no
// memory beyond what the sort already holds. Several bindings chosen by a
// switch would cap the marker count at the stage's binding limit (8 on
// WebGPU); a compact encoding would change the frames.

kernel! {
    /// `wgsl/render/composite_gather.wgsl`: one thread per sorted slot of a window.
    pub struct GatherBinds("render/composite_gather.wgsl", "wisp.composite_gather", WORKGROUP) {
        gp, order, positions, shade, sprites
    }
}

kernel! {
    /// `wgsl/render/composite_gather_color.wgsl`: one thread per sorted slot of a window.
    pub struct GatherColorBinds("render/composite_gather_color.wgsl", "wisp.composite_gather_color", WORKGROUP) {
        gp, order, colors, sprite_colors
    }
}

pub const KERNELS: &[Kernel] = &[GatherBinds::KERNEL];
/// The coloured scenes' gather: not in the stage's list `wisp plan` prints
/// for every scene (the color stage's line names the coloured drawing).
pub const COLOR_KERNELS: &[Kernel] = &[GatherColorBinds::KERNEL];

/// Twin of `composite_gather_color.wgsl`: buffers in binding order. Slot `t`
/// of the window takes the colour of marker `order[t]` when that marker is in
/// the piece bound (`colors` is the piece: its marker `piece_first + m` at `m`).
pub fn composite_gather_color(gp: &GatherParams, order: &[u32], colors: &[u32], sprite_colors: &mut [u32]) {
    for t in 0..gp.window_len as usize {
        let m = order[t].wrapping_sub(gp.piece_first);
        if m < gp.piece_len {
            sprite_colors[t] = colors[m as usize];
        }
    }
}

/// The coloured compositing pipelines, built once per device on first use by
/// a coloured scene (uncoloured scenes never build them).
#[derive(Debug)]
pub struct ColorPipelines {
    /// `vs_direct_color`: positions and colours through the order.
    pub composite: wgpu::RenderPipeline,
    /// `vs_sprites_color`: a gathered window of sprites and their colours.
    pub composite_sprites: wgpu::RenderPipeline,
    pub gather: wgpu::ComputePipeline,
}

impl ColorPipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(ColorPipelines {
            composite: pipeline(ctx, "vs_direct_color")?,
            composite_sprites: pipeline(ctx, "vs_sprites_color")?,
            gather: GatherColorBinds::KERNEL.pipeline(ctx)?,
        })
    }

    /// The device's, compiled on first use.
    pub fn shared(ctx: &GpuContext) -> Result<std::sync::Arc<Self>> {
        ctx.cached(Self::new)
    }
}

/// The colour gathers that fill `sprite_colors` for one window (as
/// [`window_gathers`] fills its sprites), one per piece of `colors`.
#[allow(clippy::too_many_arguments)]
pub fn window_color_gathers(
    ctx: &GpuContext,
    p: &ColorPipelines,
    colors: &SplitBuffer,
    order: &SplitBuffer,
    first: u64,
    len: u64,
    sprite_colors: &wgpu::BufferBinding<'_>,
) -> Vec<wgpu::BindGroup> {
    colors
        .pieces()
        .map(|pc| {
            let u = ctx.uniform(
                "wisp.composite_gather_color",
                &GatherParams {
                    window_len: len as u32,
                    piece_first: pc.first as u32,
                    piece_len: pc.len as u32,
                },
            );
            GatherColorBinds {
                gp: whole(&u),
                order: order.binding(first, len),
                colors: colors.piece_binding(pc.index),
                sprite_colors: sprite_colors.clone(),
            }
            .bind(ctx, &p.gather)
        })
        .collect()
}

/// Mirrors WGSL `struct GatherParams` (wgsl/render/composite_gather.wgsl).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing padding.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct GatherParams {
    #[align(16)]
    pub window_len: u32,
    pub piece_first: u32,
    pub piece_len: u32,
}

/// The gathers that fill one window of `sprites` (the `len` sorted slots from
/// `first` on), one per piece of the positions: the compositor's, and
/// `SmokeRenderer`'s.
#[allow(clippy::too_many_arguments)]
pub fn window_gathers(
    ctx: &GpuContext,
    p: &Pipelines,
    inp: &RenderInputs<'_>,
    order: &SplitBuffer,
    shade: &SplitBuffer,
    first: u64,
    len: u64,
    sprites: &wgpu::BufferBinding<'_>,
) -> Vec<wgpu::BindGroup> {
    inp.positions
        .pieces()
        .map(|pc| {
            let u = ctx.uniform(
                "wisp.composite_gather",
                &GatherParams {
                    window_len: len as u32,
                    piece_first: pc.first as u32,
                    piece_len: pc.len as u32,
                },
            );
            GatherBinds {
                gp: whole(&u),
                order: order.binding(first, len),
                positions: inp.positions.piece_binding(pc.index),
                shade: shade.binding(pc.first, pc.len),
                sprites: sprites.clone(),
            }
            .bind(ctx, &p.gather)
        })
        .collect()
}

/// A compositing render pipeline with vertex entry point `vs` (`vs_direct`
/// or `vs_sprites`).
pub fn pipeline(ctx: &GpuContext, vs: &str) -> Result<wgpu::RenderPipeline> {
    let src = crate::shaders::assemble(SHADER)?;
    ctx.count_pipeline();
    ctx.scoped(SHADER, || {
        let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(SHADER),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        Ok(ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("wisp.composite"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some(vs),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: FORMAT,
                    blend: Some(wgpu::BlendState {
                        color: wgpu::BlendComponent {
                            src_factor: wgpu::BlendFactor::SrcAlpha,
                            dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                            operation: wgpu::BlendOperation::Add,
                        },
                        alpha: wgpu::BlendComponent {
                            src_factor: wgpu::BlendFactor::Zero,
                            dst_factor: wgpu::BlendFactor::One,
                            operation: wgpu::BlendOperation::Add,
                        },
                    }),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        }))
    })
}

/// One window of the sorted order in the gathered path: its first slot, its
/// length, a gather per piece of the positions, and the draw's bind group.
#[derive(Debug)]
struct Window {
    first: u32,
    len: u32,
    gathers: Vec<wgpu::BindGroup>,
    /// Coloured scenes: the window's colour gathers.
    color_gathers: Vec<wgpu::BindGroup>,
    draw: wgpu::BindGroup,
}

#[derive(Debug)]
enum Draw {
    /// Every marker buffer is one binding: draw from positions[order[j]].
    Direct(wgpu::BindGroup),
    /// Gather each window of the order into sprites, then draw it.
    Windows(Vec<Window>),
}

/// The compositing bind groups and wisp's own offscreen target.
#[derive(Debug)]
pub struct CompositeGpu {
    pub target: wgpu::Texture,
    pub view: wgpu::TextureView,
    draw: Draw,
    rp: RenderParams,
    /// Coloured scenes: the coloured pipelines, and the gathered path's
    /// window of sprite colours (when it gathers).
    color: Option<(std::sync::Arc<ColorPipelines>, Option<wgpu::Buffer>)>,
}

/// wisp's own render target at `rp`'s size, and its view.
fn target(ctx: &GpuContext, rp: &RenderParams) -> Result<(wgpu::Texture, wgpu::TextureView)> {
    let target = ctx.checked("render target", || {
        ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("wisp.render_target"),
            size: wgpu::Extent3d {
                width: rp.width,
                height: rp.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        })
    })?;
    let view = target.create_view(&Default::default());
    Ok((target, view))
}

fn entries<'a>(bs: &'a [(u32, wgpu::BufferBinding<'a>)]) -> Vec<wgpu::BindGroupEntry<'a>> {
    bs.iter()
        .map(|(i, b)| wgpu::BindGroupEntry {
            binding: *i,
            resource: wgpu::BindingResource::Buffer(b.clone()),
        })
        .collect()
}

impl CompositeGpu {
    /// A new target at `rp`'s size (a camera of another size); the bind group
    /// does not name the target, so it stays.
    pub fn resize(&mut self, ctx: &GpuContext, rp: &RenderParams) -> Result<()> {
        (self.target, self.view) = target(ctx, rp)?;
        self.rp = *rp;
        Ok(())
    }

    /// `scratch` (the depth keys, free after the sort) holds the gather window
    /// when the markers span several bindings.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        inp: &RenderInputs<'_>,
        rp: &RenderParams,
        ru: &wgpu::Buffer,
        order: &SplitBuffer,
        shade: &SplitBuffer,
        scratch: &SplitBuffer,
    ) -> Result<Self> {
        let (target, view) = target(ctx, rp)?;
        let n = rp.n_markers as u64;
        let cp = match inp.colors {
            Some(_) => Some(ColorPipelines::shared(ctx)?),
            None => None,
        };
        let colors_single = inp.colors.map(|c| c.single());
        let direct = (inp.positions.single(), order.single(), shade.single());
        let mut sprite_colors = None;
        let draw = match direct {
            (Some(pos), Some(ord), Some(sh)) if !matches!(colors_single, Some(None)) => {
                let mut bs = vec![(0, whole(ru)), (1, ord), (2, pos), (3, sh)];
                let layout = match (&cp, colors_single.flatten()) {
                    (Some(cp), Some(col)) => {
                        bs.push((5, col));
                        cp.composite.get_bind_group_layout(0)
                    }
                    _ => p.composite.get_bind_group_layout(0),
                };
                Draw::Direct(ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("wisp.composite"),
                    layout: &layout,
                    entries: &entries(&bs),
                }))
            }
            _ => {
                // A window of W sprites (16 bytes) in the first piece of the
                // scratch (4 bytes a marker): a quarter of that piece, which
                // also divides the order's pieces, so no window crosses one.
                // Rounded down to 64 slots (256 bytes, the largest storage
                // offset alignment a device may ask): with the keys in one
                // piece (every 4-byte buffer in one binding, positions in
                // several), a quarter of the marker count need not be aligned.
                let q = scratch.piece(0).len / 4;
                let w = if q >= 64 { q / 64 * 64 } else { q.max(1) };
                if w * 16 > scratch.piece(0).len.max(1) * 4 {
                    return Err(WispError::TooLarge {
                        what: "compositing window (sprites in the depth keys' first piece)".into(),
                        needed: w * 16,
                        limit: scratch.piece(0).len * 4,
                    });
                }
                let sprites = scratch.binding(0, 4 * w);
                // Coloured: a window of colours beside the sprites (4 bytes
                // a sprite, allocated only in coloured scenes).
                if let (Some(_), Some(_)) = (&cp, inp.colors) {
                    sprite_colors = Some(ctx.storage_buffer("render.sprite_colors", w * 4)?);
                }
                let mut windows = Vec::new();
                let mut first = 0u64;
                while first < n {
                    let len = w.min(n - first);
                    let gathers = window_gathers(ctx, p, inp, order, shade, first, len, &sprites);
                    let mut bs = vec![(0, whole(ru)), (4, sprites.clone())];
                    let (layout, color_gathers) = match (&cp, inp.colors, &sprite_colors) {
                        (Some(cp), Some(col), Some(sc)) => {
                            bs.push((6, whole(sc)));
                            (
                                cp.composite_sprites.get_bind_group_layout(0),
                                window_color_gathers(ctx, cp, col, order, first, len, &whole(sc)),
                            )
                        }
                        _ => (p.composite_sprites.get_bind_group_layout(0), Vec::new()),
                    };
                    let draw = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("wisp.composite_sprites"),
                        layout: &layout,
                        entries: &entries(&bs),
                    });
                    windows.push(Window {
                        first: first as u32,
                        len: len as u32,
                        gathers,
                        color_gathers,
                        draw,
                    });
                    first += len;
                }
                Draw::Windows(windows)
            }
        };
        Ok(CompositeGpu {
            target,
            view,
            draw,
            rp: *rp,
            color: cp.map(|c| (c, sprite_colors)),
        })
    }

    /// Whether compositing gathers windows (markers in several bindings).
    pub fn gathers(&self) -> bool {
        matches!(self.draw, Draw::Windows(_))
    }

    fn pass<'e>(
        &self,
        enc: &'e mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
        clear: bool,
    ) -> wgpu::RenderPass<'e> {
        let bg = self.rp.background;
        let load = match clear {
            true => wgpu::LoadOp::Clear(wgpu::Color {
                r: bg.x as f64,
                g: bg.y as f64,
                b: bg.z as f64,
                a: 1.0,
            }),
            false => wgpu::LoadOp::Load,
        };
        enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("wisp.composite"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        })
    }

    /// Composite the first `emitted` sorted sprites into `view` (wisp's own
    /// target when None; a caller may pass its own Rgba8Unorm view).
    pub fn record(
        &self,
        p: &Pipelines,
        enc: &mut wgpu::CommandEncoder,
        emitted: u32,
        view: Option<&wgpu::TextureView>,
    ) {
        let view = view.unwrap_or(&self.view);
        let count = emitted.min(self.rp.n_markers);
        match &self.draw {
            Draw::Direct(bg) => {
                let mut pass = self.pass(enc, view, true);
                match &self.color {
                    Some((cp, _)) => pass.set_pipeline(&cp.composite),
                    None => pass.set_pipeline(&p.composite),
                }
                pass.set_bind_group(0, bg, &[]);
                pass.draw(0..3, 0..count);
            }
            Draw::Windows(windows) => {
                // The target is cleared even when nothing is drawn.
                drop(self.pass(enc, view, true));
                for w in windows.iter().filter(|w| w.first < count) {
                    let len = w.len.min(count - w.first);
                    for g in &w.gathers {
                        GatherBinds::KERNEL.dispatch(enc, &p.gather, g, len as usize);
                    }
                    if let Some((cp, _)) = &self.color {
                        for g in &w.color_gathers {
                            GatherColorBinds::KERNEL.dispatch(enc, &cp.gather, g, len as usize);
                        }
                    }
                    let mut pass = self.pass(enc, view, false);
                    match &self.color {
                        Some((cp, _)) => pass.set_pipeline(&cp.composite_sprites),
                        None => pass.set_pipeline(&p.composite_sprites),
                    }
                    pass.set_bind_group(0, &w.draw, &[]);
                    pass.draw(0..3, 0..len);
                }
            }
        }
    }
    /// Read wisp's render target back (stalls).
    pub fn read_image(&self, ctx: &GpuContext) -> Result<Image> {
        let (w, h) = (self.rp.width, self.rp.height);
        let row = (w * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buf = ctx.storage_buffer("render.readback", row as u64 * h as u64)?;
        let mut enc = ctx.encoder("wisp.read_image");
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        ctx.submit_and_wait(enc)?;
        let raw: Vec<u8> = twin::read(ctx, &buf, (row * h) as usize)?;
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h as usize {
            rgba.extend_from_slice(&raw[y * row as usize..y * row as usize + w as usize * 4]);
        }
        Ok(Image {
            width: w,
            height: h,
            rgba,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::{composite, composite_bands, RenderParams};
    use crate::rng::{hash, next, u01};
    use crate::sim::stages::render::Camera;
    use bytemuck::Zeroable;
    use glam::{Vec3, Vec4};

    /// The banded compositor is the twin byte for byte whatever the chunking
    /// of the order: sprites up to the 64-pixel radius, crossing bands and the
    /// image's edges, off screen, behind the camera, NaN positions and shades.
    #[test]
    fn banded_compositor_is_the_twin_for_any_chunking() {
        let mut rp = RenderParams::zeroed();
        rp.set_camera(&Camera {
            position: Vec3::new(0.0, 0.2, 2.5),
            look_at: Vec3::ZERO,
            fov: 45.0,
            width: 97,
            height: 61,
        });
        rp.color = Vec4::new(0.9, 0.7, 0.5, 0.35);
        rp.background = Vec4::new(0.1, 0.2, 0.3, 1.0);
        rp.particle_size = 0.02;
        rp.strength = 0.8;
        let n = 3000u32;
        let u = |i: u32, k: u32| u01(next(hash(7, i, 0, 0), k));
        let positions: Vec<Vec4> = (0..n)
            .map(|i| match i % 97 {
                0 => Vec4::splat(f32::NAN),
                1 => Vec4::new(0.0, 0.0, 4.0, 0.0),  // behind the camera
                2 => Vec4::new(0.0, 0.2, 2.48, 0.0), // a huge sprite, clamped to 64 px
                _ => Vec4::new(3.0 * u(i, 0) - 1.5, 2.4 * u(i, 1) - 1.2, 2.0 * u(i, 2) - 1.0, 0.0),
            })
            .collect();
        let shade: Vec<f32> = (0..n).map(|i| if i % 13 == 0 { f32::NAN } else { u(i, 3) }).collect();
        // Any back-to-front order will do for the check: a shuffle.
        let mut order: Vec<u32> = (0..n).collect();
        order.sort_by_key(|&i| hash(9, i, 0, 0));
        // Coloured markers: any RGBA8 (alpha ignored).
        let colors: Vec<u32> = (0..n).map(|i| hash(11, i, 0, 0)).collect();
        for count in [0, 1, 2000, n as usize] {
            let twin_c = composite(&rp, &order, &positions, &shade, Some(&colors), count);
            assert!(count < 2000 || twin_c != composite(&rp, &order, &positions, &shade, None, count));
            let twin = composite(&rp, &order, &positions, &shade, None, count);
            assert!(
                count < 2000 || twin.chunks(4).any(|p| p[..3] != twin[..3]),
                "nothing drawn"
            );
            for chunk in [1, 7, 256, 1 << 15] {
                let par = composite_bands(&rp, &order, &positions, &shade, None, count, chunk);
                assert!(par == twin, "count {count}, chunk {chunk}");
                let par = composite_bands(&rp, &order, &positions, &shade, Some(&colors), count, chunk);
                assert!(par == twin_c, "coloured: count {count}, chunk {chunk}");
            }
        }
    }

    /// `to_u8` is the twin's rounding for every f32 from -0.5 to 1.5 (all
    /// 2^23 in [0.5, 1) and a stride through the rest), NaN and the infinities.
    #[test]
    fn to_u8_is_the_twins_rounding() {
        let twin = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
        let check = |x: f32| assert_eq!(super::to_u8(x), twin(x), "{x:e}");
        for x in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 1.0] {
            check(x);
        }
        let (lo, hi) = (0.5f32.to_bits(), 1.0f32.to_bits());
        for b in lo..hi {
            check(f32::from_bits(b));
        }
        for b in (0..1.5f32.to_bits()).step_by(61) {
            check(f32::from_bits(b));
            check(-f32::from_bits(b));
        }
        // Every 8-bit value comes back from its k/255 (the parallel
        // compositor holds pixels as bytes, the twin as k/255).
        for k in 0..=255u8 {
            assert_eq!(super::to_u8(k as f32 / 255.0), k);
        }
        // Halves of every step land on the same side.
        for k in 0..255 {
            check((k as f32 + 0.5) / 255.0);
        }
    }
}
