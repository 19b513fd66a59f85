//! The render stages (paper §7.1; scenes with `[render]` only): **shadow map**,
//! **occlusion**, **depth sort** and **composite**, one module each, sharing
//! [`RenderParams`] and the fixed-point projections here (twins of
//! `wgsl/shared/render.wgsl`). Marker positions are quantised relative to the
//! domain centre and projected on integer axes, so shadow texels, light depths
//! and depth keys are the same bits on every backend and in the twins.
//!
//! Kernels in `wgsl/render/`; hosts grouped in [`RenderGpu`]; CPU state
//! [`RenderCpu`]. The [`Camera`] (where the picture is taken from, and its
//! size) can change on a running simulation: it only rewrites the render
//! uniform, as nothing the simulation keeps depends on it.

pub mod composite;
pub mod depth_sort;
pub mod occlusion;
pub mod shadow_map;

use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::host::try_vec;
use crate::image::Image;
use crate::prims::sort::{SortPieces, SortScratch};
use crate::prims::Primitives;
use crate::rng::next;
use crate::scene::{Render, Scene};
use crate::sim::core::Core;
use crate::split::{Layout, Limits, SplitBuffer};
use glam::{Vec2, IVec3, IVec4, Mat4, Vec3, Vec4};

/// The render target's format.
pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Mirrors WGSL `struct RenderParams` (wgsl/shared/render.wgsl).
/// (Zeroable: a zero value for tests to fill in.)
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct RenderParams {
    pub light_u: IVec4,
    pub light_v: IVec4,
    pub light_w: IVec4,
    pub cam_f: IVec4,
    pub centre: Vec4,
    pub view_proj: Mat4,
    pub color: Vec4,
    pub background: Vec4,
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
    /// Bits of the depth keys the sort compares (`render.depth_bits`, 8 to 32).
    pub depth_bits: u32,
    /// 1: occlusion also writes per-marker occluder counts (twin tests).
    pub occluders: u32,
}

/// Mirrors WGSL `struct DrawParams` (wgsl/render/smoke_draw.wgsl), the
/// uniform of `SmokeRenderer`'s draw; encase
/// lays it out (and rounds it to WGSL's 176 bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct DrawParams {
    /// World to view (`SmokeCamera::view`).
    pub view: Mat4,
    /// View to clip (`SmokeCamera::proj`).
    pub proj: Mat4,
    /// rgb and peak opacity.
    pub color: Vec4,
    /// The target's size in pixels.
    pub viewport: Vec2,
    /// Particle radius, domain units.
    pub particle_size: f32,
    /// How dark a fully shadowed marker is.
    pub strength: f32,
    /// 1: the projection's depth is −1 to 1.
    pub clip_gl: u32,
}

const RQ_LIMIT: i32 = 8192;

pub(crate) fn axis_q(a: Vec3) -> IVec4 {
    (a * 16384.0).round().as_ivec3().extend(0)
}

/// The camera part of `[render]`, and the picture's size in pixels. Only the
/// depth sort and the compositing read it (through the render parameters); the
/// shadow map and occlusion are the light's, so a simulation's state never
/// depends on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Where the camera is (domain units; `render.camera_position`).
    pub position: Vec3,
    /// The point it looks at, not the position (`render.camera_look_at`).
    pub look_at: Vec3,
    /// Vertical field of view, degrees.
    pub fov: f32,
    /// Picture width in pixels, 16 to 8192 (`render.width`).
    pub width: u32,
    /// Picture height in pixels, 16 to 8192 (`render.height`).
    pub height: u32,
}

impl Camera {
    /// The scene's camera at the scene's picture size.
    pub fn of(r: &Render) -> Self {
        Camera {
            position: Vec3::from_array(r.camera_position),
            look_at: Vec3::from_array(r.camera_look_at),
            fov: r.camera_fov,
            width: r.width,
            height: r.height,
        }
    }

    /// The same rules as a scene's `[render]` camera keys.
    pub fn check(&self) -> Result<()> {
        if !(self.position.is_finite() && self.look_at.is_finite()) {
            return Err(WispError::invalid(
                "camera",
                format!("{self:?}"),
                "finite position and look_at",
            ));
        }
        if (self.look_at - self.position).length() < 1e-6 {
            return Err(WispError::invalid(
                "camera.look_at",
                format!("{:?}", self.look_at),
                "a point other than the camera position",
            ));
        }
        if !(self.fov.is_finite() && (1.0..=170.0).contains(&self.fov)) {
            return Err(WispError::invalid("camera.fov", self.fov, "1 to 170 degrees"));
        }
        for (k, v) in [("camera.width", self.width), ("camera.height", self.height)] {
            if !(16..=8192).contains(&v) {
                return Err(WispError::invalid(k, v, "16 to 8192 pixels"));
            }
        }
        Ok(())
    }
}

impl RenderParams {
    pub fn from_scene(scene: &Scene, r: &Render) -> Self {
        let mut rp = Self::from_scene_light(scene, r);
        rp.set_camera(&Camera::of(r));
        rp
    }

    /// The camera's fields: its depth axis, projection, pixel scale and size.
    pub fn set_camera(&mut self, c: &Camera) {
        let (eye, at) = (c.position, c.look_at);
        let f = (at - eye).normalize();
        let up = if f.y.abs() < 0.99 { Vec3::Y } else { Vec3::Z };
        let aspect = c.width as f32 / c.height as f32;
        let fov = c.fov.to_radians();
        self.cam_f = axis_q(f);
        self.view_proj = Mat4::perspective_rh(fov, aspect, 0.01, 100.0) * Mat4::look_at_rh(eye, at, up);
        self.px_scale = c.height as f32 / (2.0 * (fov * 0.5).tan());
        self.width = c.width;
        self.height = c.height;
    }

    /// Everything but the camera's fields (left zero).
    fn from_scene_light(scene: &Scene, r: &Render) -> Self {
        let g = scene.grid();
        let (lo, hi) = (g.origin, g.max_corner());
        let centre = (lo + hi) * 0.5;
        let radius = (hi - lo).length() * 0.5;
        let w = Vec3::from_array(r.light_direction).normalize();
        let helper = if w.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
        let u = helper.cross(w).normalize();
        let v = w.cross(u);
        let qscale = 4096.0 / radius;
        RenderParams {
            light_u: axis_q(u),
            light_v: axis_q(v),
            light_w: axis_q(w),
            cam_f: IVec4::ZERO,
            centre: centre.extend(qscale),
            view_proj: Mat4::ZERO,
            color: Vec3::from_array(r.color).extend(r.opacity),
            background: Vec3::from_array(r.background).extend(1.0),
            n_markers: scene.total_markers() as u32,
            shadow_res: r.shadow_resolution,
            shadow_log2: r.shadow_resolution.trailing_zeros(),
            kernel: r.shadow_kernel,
            smoothing: r.shadow_smoothing,
            strength: r.shadow_strength,
            particle_size: r.particle_size,
            px_scale: 0.0,
            width: 0,
            height: 0,
            // Two particle radii of depth, in the 2^-26 R units of light depth.
            bias: (2.0 * r.particle_size / radius * 67_108_864.0) as i32,
            depth_bits: r.depth_bits,
            occluders: 0,
        }
    }
}

/// WGSL `render_q`.
pub fn render_q(r: &RenderParams, p: Vec3) -> IVec3 {
    let c = r.centre;
    crate::grid::floor3((p - c.truncate()) * c.w)
        .clamp(Vec3::splat(-(RQ_LIMIT as f32)), Vec3::splat(RQ_LIMIT as f32))
        .as_ivec3()
}

pub fn idot(a: IVec3, b: IVec4) -> i32 {
    a.dot(b.truncate())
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

/// The render stages' state on the CPU.
#[derive(Debug)]
pub struct RenderCpu {
    pub rp: RenderParams,
    /// res² inverted light depths of this frame (0 = empty).
    pub shadow: Vec<u32>,
    /// Smoothed shadow per marker (NaN before its first rendered frame).
    pub shade: Vec<f32>,
    /// Marker indices, back to front after the depth sort.
    pub order: Vec<u32>,
    pub image: Option<Image>,
    /// The twins' per-frame scratch, allocated once (fallibly): occluder
    /// counts, depth keys and the sort's ping-pong.
    pub occluders: Vec<u32>,
    pub keys: Vec<u32>,
    pub sort: SortScratch,
}

impl RenderCpu {
    pub fn new(scene: &Scene, r: &Render) -> Result<Self> {
        let rp = RenderParams::from_scene(scene, r);
        let n = rp.n_markers as usize;
        Ok(RenderCpu {
            rp,
            shadow: Vec::new(),
            shade: try_vec("render.shade", n, f32::NAN)?,
            order: try_vec("render.order", n, 0)?,
            image: None,
            occluders: try_vec("render.occluders", n, 0)?,
            keys: try_vec("render.depth_keys", n, 0)?,
            sort: SortScratch::new("render.depth_keys", SortPieces::one(rp.n_markers), true)?,
        })
    }
}

/// The render pipelines, built once per device for scenes with `[render]`.
#[derive(Debug)]
pub struct Pipelines {
    pub shadow_map: wgpu::ComputePipeline,
    pub occlusion: wgpu::ComputePipeline,
    pub depth_keys: wgpu::ComputePipeline,
    /// Compositing reading positions through the order (one binding each).
    pub composite: wgpu::RenderPipeline,
    /// Compositing a gathered window of sprites (positions in several bindings).
    pub composite_sprites: wgpu::RenderPipeline,
    pub gather: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            shadow_map: shadow_map::ShadowMapBinds::KERNEL.pipeline(ctx)?,
            occlusion: occlusion::OcclusionBinds::KERNEL.pipeline(ctx)?,
            depth_keys: depth_sort::DepthKeysBinds::KERNEL.pipeline(ctx)?,
            composite: composite::pipeline(ctx, "vs_direct")?,
            composite_sprites: composite::pipeline(ctx, "vs_sprites")?,
            gather: composite::GatherBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// What the render stages read from the simulation (or a test's own buffers).
#[derive(Clone, Copy, Debug)]
pub struct RenderInputs<'a> {
    pub sim_uniform: &'a wgpu::Buffer,
    pub frame_uniform: &'a wgpu::Buffer,
    /// Marker positions (vec4), in base pieces of a [`Layout`] (the render
    /// buffers are cut the same way).
    pub positions: &'a SplitBuffer,
    /// Marker colours (RGBA8, cut like the positions): coloured scenes only.
    pub colors: Option<&'a SplitBuffer>,
}

/// What the render stages keep beyond what the next frame needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderOptions {
    /// Per-marker occluder counts (4 bytes a marker): the twin tests compare
    /// them; a simulation needs only the smoothed shade.
    pub occluders: bool,
}

impl RenderOptions {
    /// Every intermediate output, for tests and benches.
    pub fn full() -> Self {
        RenderOptions { occluders: true }
    }
    /// Only what the frames need.
    pub fn simulation() -> Self {
        RenderOptions { occluders: false }
    }
}

impl<'a> RenderInputs<'a> {
    pub fn of(core: &'a Core) -> Self {
        RenderInputs {
            sim_uniform: &core.sim_u,
            frame_uniform: &core.frame_u,
            positions: &core.marker_pos,
            colors: core.marker_color.as_ref(),
        }
    }
}

/// The render stages on the device, and the offscreen target they draw into.
#[derive(Debug)]
pub struct RenderGpu {
    pub rp: RenderParams,
    /// `rp` on the device (every render kernel's `rp` binding).
    uniform: wgpu::Buffer,
    pub shadow_map: shadow_map::ShadowMapGpu,
    pub occlusion: occlusion::OcclusionGpu,
    pub depth_sort: depth_sort::DepthSortGpu,
    pub composite: composite::CompositeGpu,
}

impl RenderGpu {
    /// The render stages with every intermediate output kept ([`RenderOptions::full`]).
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        rp: RenderParams,
        inp: &RenderInputs<'_>,
    ) -> Result<Self> {
        Self::with_options(ctx, p, pr, rp, inp, RenderOptions::full())
    }

    pub fn with_options(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        mut rp: RenderParams,
        inp: &RenderInputs<'_>,
        opts: RenderOptions,
    ) -> Result<Self> {
        rp.occluders = opts.occluders as u32;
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
        let map = rp.shadow_res as u64 * rp.shadow_res as u64 * 4;
        if map > ctx.max_binding() {
            return Err(WispError::invalid(
                "render.shadow_resolution",
                rp.shadow_res,
                &format!(
                    "a map of at most {} bytes (4 a texel), this adapter's storage-binding limit",
                    ctx.max_binding()
                ),
            ));
        }
        let n = rp.n_markers as u64;
        if inp.positions.len() < n || inp.positions.elem() != 16 {
            return Err(WispError::TooLarge {
                what: "rendered markers (vec4 positions)".into(),
                needed: n,
                limit: inp.positions.len(),
            });
        }
        // The render buffers are cut like the positions: one range per piece.
        let layout = Layout {
            len: n,
            base: inp.positions.piece_len(),
            limits: Limits::of(ctx),
        };
        let ranges = crate::sim::core::marker_ranges(ctx, &layout);
        let ru = ctx.uniform("wisp.render", &rp);
        let shadow_map = shadow_map::ShadowMapGpu::new(ctx, p, inp, &ranges, &rp, &ru)?;
        let occlusion = occlusion::OcclusionGpu::new(ctx, p, inp, &layout, &ranges, &rp, &ru, &shadow_map.shadow)?;
        let depth_sort = depth_sort::DepthSortGpu::new(ctx, p, pr, inp, &layout, &ranges, &rp, &ru)?;
        let composite = composite::CompositeGpu::new(
            ctx,
            p,
            inp,
            &rp,
            &ru,
            &depth_sort.order,
            &occlusion.shade,
            &depth_sort.keys,
        )?;
        Ok(RenderGpu {
            rp,
            uniform: ru,
            shadow_map,
            occlusion,
            depth_sort,
            composite,
        })
    }

    /// Take the picture from `c` from the next submit on: the uniform is
    /// rewritten, and wisp's own target is remade when the size changes (a
    /// caller's target set with `set_render_target` must then be of the new size).
    pub fn set_camera(&mut self, ctx: &GpuContext, c: &Camera) -> Result<()> {
        c.check()?;
        let lim = ctx.limits().max_texture_dimension_2d;
        if c.width.max(c.height) > lim {
            return Err(WispError::invalid(
                "camera size",
                format!("{}x{}", c.width, c.height),
                &format!("at most {lim}, this adapter's texture limit"),
            ));
        }
        let resized = (c.width, c.height) != (self.rp.width, self.rp.height);
        let mut rp = self.rp;
        rp.set_camera(c);
        if resized {
            self.composite.resize(ctx, &rp)?;
        }
        self.rp = rp;
        ctx.queue
            .write_buffer(&self.uniform, 0, &crate::gpu::uniform_bytes(&self.rp));
        Ok(())
    }

    /// Draw the last frame again (depth sort and compositing, e.g. after a
    /// camera change while paused). The shadow map and occlusion are not run:
    /// the markers' smoothed shadows, which carry over frames, stay as they were.
    pub fn record_redraw(
        &self,
        p: &Pipelines,
        pr: &Primitives,
        enc: &mut wgpu::CommandEncoder,
        emitted: u32,
        view: Option<&wgpu::TextureView>,
    ) {
        self.depth_sort.record(p, pr, enc);
        self.composite.record(p, enc, emitted, view);
    }
}
