//! Rendering (paper §7.1): stochastic shadow map, occlusion, depth sort and
//! back-to-front compositing of point sprites; their CPU twins; PNG, contact
//! sheet and GIF output. Built only for scenes with `[render]`.

use crate::error::{Result, WispError};
use crate::gpu::{dispatch, whole, GpuContext};
use crate::prims::sort::SortPlan;
use crate::prims::{groups, Primitives, WORKGROUP};
use crate::rng::{hash, next};
use crate::scene::{Render, Scene};
use crate::sim::params::{FrameParams, SimParams};
use crate::twin;
use glam::{IVec3, IVec4, Mat4, Vec3, Vec4};

/// Mirrors WGSL `struct RenderParams` (wgsl/shared/render.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RenderParams {
    pub light_u: [i32; 4],
    pub light_v: [i32; 4],
    pub light_w: [i32; 4],
    pub cam_f: [i32; 4],
    pub centre: [f32; 4],
    pub view_proj: [f32; 16],
    pub color: [f32; 4],
    pub background: [f32; 4],
    pub n_markers: u32,
    pub shadow_res: u32,
    pub shadow_log2: u32,
    pub kernel: u32,
    pub smoothing: f32,
    pub strength: f32,
    pub particle_size: f32,
    pub px_scale: f32,
    pub width: u32,
    pub height: u32,
    pub bias: i32,
    pub _pad: u32,
}

const RQ_LIMIT: i32 = 8192;

fn axis_q(a: Vec3) -> [i32; 4] {
    let q = (a * 16384.0).round().as_ivec3();
    [q.x, q.y, q.z, 0]
}

impl RenderParams {
    pub fn from_scene(scene: &Scene, r: &Render) -> Self {
        let g = scene.grid();
        let (lo, hi) = (g.origin, g.max_corner());
        let centre = (lo + hi) * 0.5;
        let radius = (hi - lo).length() * 0.5;
        let w = Vec3::from_array(r.light_direction).normalize();
        let helper = if w.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
        let u = helper.cross(w).normalize();
        let v = w.cross(u);
        let eye = Vec3::from_array(r.camera_position);
        let at = Vec3::from_array(r.camera_look_at);
        let f = (at - eye).normalize();
        let up = if f.y.abs() < 0.99 { Vec3::Y } else { Vec3::Z };
        let aspect = r.width as f32 / r.height as f32;
        let fov = r.camera_fov.to_radians();
        let view_proj = Mat4::perspective_rh(fov, aspect, 0.01, 100.0) * Mat4::look_at_rh(eye, at, up);
        let qscale = 4096.0 / radius;
        RenderParams {
            light_u: axis_q(u),
            light_v: axis_q(v),
            light_w: axis_q(w),
            cam_f: axis_q(f),
            centre: centre.extend(qscale).to_array(),
            view_proj: view_proj.to_cols_array(),
            color: Vec3::from_array(r.color).extend(r.opacity).to_array(),
            background: Vec3::from_array(r.background).extend(1.0).to_array(),
            n_markers: scene.total_markers() as u32,
            shadow_res: r.shadow_resolution,
            shadow_log2: r.shadow_resolution.trailing_zeros(),
            kernel: r.shadow_kernel,
            smoothing: r.shadow_smoothing,
            strength: r.shadow_strength,
            particle_size: r.particle_size,
            px_scale: r.height as f32 / (2.0 * (fov * 0.5).tan()),
            width: r.width,
            height: r.height,
            // Two particle radii of depth, in the 2^-26 R units of light depth.
            bias: (2.0 * r.particle_size / radius * 67_108_864.0) as i32,
            _pad: 0,
        }
    }
}

/// WGSL `render_q`.
pub fn render_q(r: &RenderParams, p: Vec3) -> IVec3 {
    let c = Vec4::from_array(r.centre);
    ((p - c.truncate()) * c.w)
        .floor()
        .clamp(Vec3::splat(-(RQ_LIMIT as f32)), Vec3::splat(RQ_LIMIT as f32))
        .as_ivec3()
}

fn idot(a: IVec3, b: [i32; 4]) -> i32 {
    a.dot(IVec4::from_array(b).truncate())
}

/// WGSL `light_texel`: (x, y) or None, and the depth key.
pub fn light_texel(r: &RenderParams, q: IVec3, h: u32) -> (Option<(i32, i32)>, u32) {
    let sh = 27 - r.shadow_log2;
    let half = 1i32 << (sh - 1);
    let jx = (h & ((1 << sh) - 1)) as i32 - half;
    let jy = (next(h, 1) & ((1 << sh) - 1)) as i32 - half;
    let res = r.shadow_res as i32;
    let x = ((idot(q, r.light_u) + jx) >> sh) + res / 2;
    let y = ((idot(q, r.light_v) + jy) >> sh) + res / 2;
    let depth = (idot(q, r.light_w) + (1 << 29)) as u32;
    let inside = x >= 0 && y >= 0 && x < res && y < res;
    (inside.then_some((x, y)), depth)
}

fn live(frame: &FrameParams, r: &RenderParams) -> usize {
    frame.n_emitted.min(r.n_markers) as usize
}

/// Twin of `shadow_map.wgsl` (`shadow` holds inverted depths; 0 = empty).
pub fn shadow_map(sim: &SimParams, frame: &FrameParams, r: &RenderParams, positions: &[Vec4], shadow: &mut [u32]) {
    for (i, p) in positions.iter().enumerate().take(live(frame, r)) {
        let p = p.truncate();
        if !p.is_finite() {
            continue;
        }
        let (t, depth) = light_texel(r, render_q(r, p), hash(sim.seed, frame.frame, 7, i as u32));
        if let Some((x, y)) = t {
            let k = y as usize * r.shadow_res as usize + x as usize;
            shadow[k] = shadow[k].max(!depth);
        }
    }
}

/// Twin of `occlusion.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn occlusion(
    sim: &SimParams,
    frame: &FrameParams,
    r: &RenderParams,
    positions: &[Vec4],
    shadow: &[u32],
    occluders: &mut [u32],
    shade: &mut [f32],
) {
    let res = r.shadow_res as i32;
    let k = (r.kernel / 2) as i32;
    for i in 0..live(frame, r) {
        let p = positions[i].truncate();
        if !p.is_finite() {
            continue;
        }
        let (t, depth) = light_texel(r, render_q(r, p), hash(sim.seed, frame.frame, 7, i as u32));
        let mut count = 0u32;
        if let Some((tx, ty)) = t {
            for dy in -k..=k {
                for dx in -k..=k {
                    let (x, y) = (tx + dx, ty + dy);
                    if x < 0 || y < 0 || x >= res || y >= res {
                        continue;
                    }
                    let s = shadow[y as usize * r.shadow_res as usize + x as usize];
                    if s != 0 && ((!s) as i32) < depth as i32 - r.bias {
                        count += 1;
                    }
                }
            }
        }
        occluders[i] = count;
        let f = count as f32 / (r.kernel * r.kernel) as f32;
        let old = shade[i];
        shade[i] = if old.is_finite() {
            r.smoothing * old + (1.0 - r.smoothing) * f
        } else {
            f
        };
    }
}

/// Twin of `depth_keys.wgsl`.
pub fn depth_keys(frame: &FrameParams, r: &RenderParams, positions: &[Vec4], keys: &mut [u32], order: &mut [u32]) {
    for i in 0..r.n_markers as usize {
        let p = positions[i].truncate();
        order[i] = i as u32;
        keys[i] = if i as u32 >= frame.n_emitted || !p.is_finite() {
            u32::MAX
        } else {
            !((idot(render_q(r, p), r.cam_f) + (1 << 29)) as u32)
        };
    }
}

fn quantise(x: f32) -> f32 {
    (x.clamp(0.0, 1.0) * 255.0).round() / 255.0
}

/// Twin of `composite.wgsl`: rasterise the first `count` sorted sprites back to
/// front into an RGBA8 image (row-major, top row first), with the shader's
/// coverage (pixel centres inside the sprite's square, then inside its disc)
/// and "over" blending quantised to 8 bits after every sprite, as an 8-bit
/// render target does.
pub fn composite(r: &RenderParams, order: &[u32], positions: &[Vec4], shade: &[f32], count: usize) -> Vec<u8> {
    let (w, h) = (r.width as usize, r.height as usize);
    let bg = Vec4::from_array(r.background);
    let mut img: Vec<[f32; 3]> = vec![[quantise(bg.x), quantise(bg.y), quantise(bg.z)]; w * h];
    let m = Mat4::from_cols_array(&r.view_proj);
    let color = Vec4::from_array(r.color);
    for &mi in &order[..count] {
        let p = positions[mi as usize].truncate();
        if !p.is_finite() {
            continue;
        }
        let c = m * p.extend(1.0);
        if c.w <= 1e-4 {
            continue;
        }
        let rad = (r.particle_size * r.px_scale / c.w).clamp(0.5, 64.0);
        let px = (c.x / c.w * 0.5 + 0.5) * w as f32;
        let py = (0.5 - c.y / c.w * 0.5) * h as f32;
        let s = shade[mi as usize];
        let lit = 1.0 - r.strength * if s.is_finite() { s } else { 0.0 };
        let rgb = color.truncate() * lit;
        let x0 = ((px - rad - 0.5).ceil().max(0.0)) as usize;
        let x1 = ((px + rad - 0.5).ceil().min(w as f32)).max(0.0) as usize;
        let y0 = ((py - rad - 0.5).ceil().max(0.0)) as usize;
        let y1 = ((py + rad - 0.5).ceil().min(h as f32)).max(0.0) as usize;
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

/// An RGBA8 image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

impl Image {
    /// PNG bytes (8-bit RGBA).
    pub fn png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgba);
            enc.set_depth(png::BitDepth::Eight);
            let err = |e: png::EncodingError| WispError::InvalidParameter {
                name: "png".into(),
                value: e.to_string(),
                allowed: "an image png can encode".into(),
            };
            let mut w = enc.write_header().map_err(err)?;
            w.write_image_data(&self.rgba).map_err(err)?;
        }
        Ok(out)
    }

    /// Box-filtered down by an integer factor.
    pub fn shrink(&self, f: u32) -> Image {
        let f = f.max(1);
        let (w, h) = ((self.width / f).max(1), (self.height / f).max(1));
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0u32; 4];
                let mut n = 0;
                for sy in y * f..((y + 1) * f).min(self.height) {
                    for sx in x * f..((x + 1) * f).min(self.width) {
                        let i = ((sy * self.width + sx) * 4) as usize;
                        for (a, &v) in acc.iter_mut().zip(&self.rgba[i..i + 4]) {
                            *a += v as u32;
                        }
                        n += 1;
                    }
                }
                let o = ((y * w + x) * 4) as usize;
                for c in 0..4 {
                    rgba[o + c] = (acc[c] / n.max(1)) as u8;
                }
            }
        }
        Image {
            width: w,
            height: h,
            rgba,
        }
    }

    /// Mean absolute difference per channel (RGB), in 0..255 units.
    pub fn mean_abs_diff(&self, other: &Image) -> f64 {
        let mut sum = 0u64;
        let mut n = 0u64;
        for (a, b) in self.rgba.chunks(4).zip(other.rgba.chunks(4)) {
            for c in 0..3 {
                sum += (a[c] as i32 - b[c] as i32).unsigned_abs() as u64;
                n += 1;
            }
        }
        sum as f64 / n.max(1) as f64
    }
}

/// A grid of images, `cols` wide, with a thin gap.
pub fn contact_sheet(images: &[Image], cols: usize) -> Option<Image> {
    let first = images.first()?;
    let (tw, th) = (first.width, first.height);
    let cols = cols.max(1).min(images.len());
    let rows = images.len().div_ceil(cols);
    let gap = 4u32;
    let (w, h) = (cols as u32 * (tw + gap) + gap, rows as u32 * (th + gap) + gap);
    let mut rgba = vec![0u8; (w * h * 4) as usize];
    for px in rgba.chunks_mut(4) {
        px.copy_from_slice(&[24, 24, 28, 255]);
    }
    for (k, im) in images.iter().enumerate() {
        let (cx, cy) = (
            (k % cols) as u32 * (tw + gap) + gap,
            (k / cols) as u32 * (th + gap) + gap,
        );
        for y in 0..th.min(im.height) {
            let src = &im.rgba[(y * im.width * 4) as usize..((y * im.width + tw.min(im.width)) * 4) as usize];
            let o = (((cy + y) * w + cx) * 4) as usize;
            rgba[o..o + src.len()].copy_from_slice(src);
        }
    }
    Some(Image {
        width: w,
        height: h,
        rgba,
    })
}

/// An animated GIF of the frames (`delay` in hundredths of a second), looping.
pub fn gif(frames: &[Image], delay: u16) -> Result<Vec<u8>> {
    let first = frames
        .first()
        .ok_or_else(|| WispError::invalid("--preview", "no frames", "at least one rendered frame"))?;
    let err = |e: gif::EncodingError| WispError::InvalidParameter {
        name: "gif".into(),
        value: e.to_string(),
        allowed: "frames gif can encode".into(),
    };
    let mut out = Vec::new();
    {
        let mut enc = gif::Encoder::new(&mut out, first.width as u16, first.height as u16, &[]).map_err(err)?;
        enc.set_repeat(gif::Repeat::Infinite).map_err(err)?;
        for im in frames {
            let mut rgba = im.rgba.clone();
            let mut f = gif::Frame::from_rgba_speed(im.width as u16, im.height as u16, &mut rgba, 10);
            f.delay = delay;
            enc.write_frame(&f).map_err(err)?;
        }
    }
    Ok(out)
}

#[derive(Debug)]
struct RenderPipes {
    shadow_map: wgpu::ComputePipeline,
    occlusion: wgpu::ComputePipeline,
    depth_keys: wgpu::ComputePipeline,
    composite: wgpu::RenderPipeline,
}

/// The render stages on the GPU, and the offscreen target they draw into.
#[derive(Debug)]
pub struct RenderGpu {
    pub rp: RenderParams,
    pipes: RenderPipes,
    /// res² inverted light depths (0 = empty).
    pub shadow: wgpu::Buffer,
    pub occluders: wgpu::Buffer,
    /// Smoothed shadow per marker (NaN before its first rendered frame).
    pub shade: wgpu::Buffer,
    pub keys: wgpu::Buffer,
    /// Marker indices, back to front after the sort.
    pub order: wgpu::Buffer,
    sort: SortPlan,
    pub target: wgpu::Texture,
    view: wgpu::TextureView,
    bg_shadow: wgpu::BindGroup,
    bg_occlusion: wgpu::BindGroup,
    bg_keys: wgpu::BindGroup,
    bg_composite: wgpu::BindGroup,
}

pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Uniform and buffers the render stages read from the simulation.
pub struct RenderInputs<'a> {
    pub sim_uniform: &'a wgpu::Buffer,
    pub frame_uniform: &'a wgpu::Buffer,
    pub positions: &'a wgpu::Buffer,
}

impl RenderGpu {
    pub fn new(ctx: &GpuContext, prims: &Primitives, rp: RenderParams, inp: &RenderInputs<'_>) -> Result<Self> {
        let lim = ctx.limits().max_texture_dimension_2d;
        for (k, v) in [
            ("render.width", rp.width),
            ("render.height", rp.height),
            ("render.shadow_resolution", rp.shadow_res),
        ] {
            if v > lim {
                return Err(WispError::invalid(
                    k,
                    v,
                    &format!("at most {lim}, this adapter's texture limit"),
                ));
            }
        }
        let n = rp.n_markers as u64;
        if n * 16 > ctx.max_binding() {
            return Err(WispError::TooLarge {
                what: "rendered markers (one binding of positions)".into(),
                needed: n * 16,
                limit: ctx.max_binding(),
            });
        }
        let src = crate::shaders::assemble("composite.wgsl")?;
        let composite = ctx.scoped("composite.wgsl", || {
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("composite.wgsl"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            Ok(ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("wisp.composite"),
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
        })?;
        let pipes = RenderPipes {
            shadow_map: ctx.compute_pipeline("shadow_map.wgsl", &[])?,
            occlusion: ctx.compute_pipeline("occlusion.wgsl", &[])?,
            depth_keys: ctx.compute_pipeline("depth_keys.wgsl", &[])?,
            composite,
        };
        let sb = |l: &str, b: u64| ctx.storage_buffer(l, b);
        let res2 = rp.shadow_res as u64 * rp.shadow_res as u64;
        let shadow = sb("render.shadow_map", res2 * 4)?;
        let occluders = sb("render.occluders", n * 4)?;
        let shade = sb("render.shade", n * 4)?;
        crate::sim::gpu::fill_nan(ctx, &shade);
        let keys = sb("render.depth_keys", n * 4)?;
        let order = sb("render.order", n * 4)?;
        let sort = SortPlan::new(prims, &keys, Some(&order), rp.n_markers, 32)?;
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
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        })?;
        let view = target.create_view(&Default::default());
        let ru = ctx.uniform("wisp.render", &rp);
        let b = |l: &str, p: &wgpu::ComputePipeline, e: &[&wgpu::Buffer]| {
            ctx.bind(l, p, &e.iter().map(|x| whole(x)).collect::<Vec<_>>())
        };
        let bg_shadow = b(
            "wisp.shadow_map",
            &pipes.shadow_map,
            &[inp.sim_uniform, inp.frame_uniform, &ru, inp.positions, &shadow],
        );
        let bg_occlusion = b(
            "wisp.occlusion",
            &pipes.occlusion,
            &[
                inp.sim_uniform,
                inp.frame_uniform,
                &ru,
                inp.positions,
                &shadow,
                &occluders,
                &shade,
            ],
        );
        let bg_keys = b(
            "wisp.depth_keys",
            &pipes.depth_keys,
            &[inp.frame_uniform, &ru, inp.positions, &keys, &order],
        );
        let layout = pipes.composite.get_bind_group_layout(0);
        let bg_composite = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("wisp.composite"),
            layout: &layout,
            entries: &[&ru, &order, inp.positions, &shade]
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: b.as_entire_binding(),
                })
                .collect::<Vec<_>>(),
        });
        Ok(RenderGpu {
            rp,
            pipes,
            shadow,
            occluders,
            shade,
            keys,
            order,
            sort,
            target,
            view,
            bg_shadow,
            bg_occlusion,
            bg_keys,
            bg_composite,
        })
    }

    /// The stochastic shadow map of this frame's markers.
    pub fn record_shadow_map(&self, enc: &mut wgpu::CommandEncoder, emitted: u32) {
        let g = groups(emitted.min(self.rp.n_markers) as usize, WORKGROUP);
        enc.clear_buffer(&self.shadow, 0, None);
        dispatch(enc, "wisp.shadow_map", &self.pipes.shadow_map, &self.bg_shadow, g, None);
    }

    /// Occlusion counts and the smoothed per-marker shade.
    pub fn record_occlusion(&self, enc: &mut wgpu::CommandEncoder, emitted: u32) {
        let g = groups(emitted.min(self.rp.n_markers) as usize, WORKGROUP);
        dispatch(
            enc,
            "wisp.occlusion",
            &self.pipes.occlusion,
            &self.bg_occlusion,
            g,
            None,
        );
    }

    /// Depth keys and the back-to-front radix sort.
    pub fn record_sort(&self, prims: &Primitives, enc: &mut wgpu::CommandEncoder) {
        dispatch(
            enc,
            "wisp.depth_keys",
            &self.pipes.depth_keys,
            &self.bg_keys,
            groups(self.rp.n_markers as usize, WORKGROUP),
            None,
        );
        self.sort.record(prims, enc);
    }

    /// Composite the first `emitted` sorted sprites into `view` (wisp's own
    /// target when None; a caller may pass its own Rgba8Unorm view).
    pub fn record_composite(&self, enc: &mut wgpu::CommandEncoder, emitted: u32, view: Option<&wgpu::TextureView>) {
        let bg = self.rp.background;
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("wisp.composite"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: view.unwrap_or(&self.view),
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: bg[0] as f64,
                        g: bg[1] as f64,
                        b: bg[2] as f64,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipes.composite);
        pass.set_bind_group(0, &self.bg_composite, &[]);
        pass.draw(0..6, 0..emitted.min(self.rp.n_markers));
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
