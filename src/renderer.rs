//! Smoke inside the app's own 3-D scene: [`SmokeRenderer`] draws simulations'
//! markers into the app's render pass, with the app's camera, against the
//! app's depth buffer, in the app's colour format.
//!
//! Two calls a frame, in the shape of glyphon's and egui-wgpu's renderers:
//! [`SmokeRenderer::prepare`] records (into the app's encoder, no submit, no
//! wait) the light's shadow map and occlusion, the back-to-front sort for the
//! app's camera and the gathering of the sorted sprites; [`SmokeRenderer::draw`]
//! draws them into the app's pass. The sprites are depth-*tested* against the
//! app's depth buffer and write no depth, so opaque geometry hides the smoke
//! behind it and smoke in front is drawn over it. Draw the smoke after the
//! opaque geometry.
//!
//! The look (colour, opacity, particle size, light and shadows) is the scene's
//! `[render]` table, or its defaults; [`SmokeRenderer::set_look`] sets another.
//! When the simulation itself renders (its scene has `[render]` and the look is
//! unchanged), the renderer reuses the shadows the simulation already computed
//! each frame and adds only the sort and gather for the app's camera.

use crate::error::{Result, WispError};
use crate::gpu::{uniform_bytes, whole, GpuContext};
use crate::prims::Primitives;
use crate::scene::Render;
use crate::sim::core::marker_ranges;
use crate::sim::stages::render::composite::{
    window_color_gathers, window_gathers, ColorPipelines, GatherBinds, GatherColorBinds,
};
use crate::sim::stages::render::depth_sort::DepthSortGpu;
use crate::sim::stages::render::occlusion::OcclusionGpu;
use crate::sim::stages::render::shadow_map::ShadowMapGpu;
use crate::sim::stages::render::{axis_q, DrawParams, Pipelines, RenderInputs, RenderParams};
use crate::sim::Simulation;
use crate::split::{Layout, Limits, SplitBuffer};
use glam::{Mat4, UVec2, Vec3};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The shader file of the draw (a render pipeline).
pub(crate) const SHADER: &str = "render/smoke_draw.wgsl";

/// What the app's render pass draws into: a renderer is built for one such set,
/// and draws into any pass whose attachments have these formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SmokeTarget {
    /// The pass's colour attachment format. The smoke's colours are written as
    /// linear values, as an app's shaders write theirs: an sRGB format encodes
    /// them (and blends in linear light).
    pub color: wgpu::TextureFormat,
    /// The pass's depth attachment format, or None for a pass without one
    /// (nothing then hides the smoke).
    pub depth: Option<wgpu::TextureFormat>,
    /// The app's depth test: `Less` (or `LessEqual`) for the usual depth, 1 far;
    /// `Greater` for reversed Z, 0 far.
    pub depth_compare: wgpu::CompareFunction,
    /// The pass's sample count (MSAA): 1, 2, 4, 8 or 16, as the format and
    /// adapter support (the depth test is per sample; a sprite's disc edge is
    /// per pixel).
    pub samples: u32,
}

impl SmokeTarget {
    /// A single-sampled pass with the usual depth test (`Less`).
    pub fn new(color: wgpu::TextureFormat, depth: Option<wgpu::TextureFormat>) -> Self {
        SmokeTarget {
            color,
            depth,
            depth_compare: wgpu::CompareFunction::Less,
            samples: 1,
        }
    }

    /// The same with `samples` samples per pixel.
    pub fn with_samples(self, samples: u32) -> Self {
        SmokeTarget { samples, ..self }
    }

    /// The same with another depth test (e.g. `Greater` for reversed Z).
    pub fn with_depth_compare(self, depth_compare: wgpu::CompareFunction) -> Self {
        SmokeTarget { depth_compare, ..self }
    }
}

/// Which way the app's view space looks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handedness {
    /// Right-handed: the camera looks down −Z (glam's `look_at_rh`, OpenGL's convention).
    Right,
    /// Left-handed: the camera looks down +Z (glam's `look_at_lh`, Direct3D's).
    Left,
}

/// The depth range the app's projection maps to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClipDepth {
    /// 0 to 1 (wgpu's, Vulkan's, Direct3D's: glam's `perspective_rh`/`_lh`).
    ZeroToOne,
    /// −1 to 1 (OpenGL's: glam's `perspective_rh_gl`), remapped to 0 to 1 as an
    /// app using such a projection with wgpu must do for its own geometry.
    NegOneToOne,
}

/// The app's camera, as its own shaders see it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmokeCamera {
    /// World to view space.
    pub view: Mat4,
    /// View to clip space (perspective or orthographic).
    pub proj: Mat4,
    /// Which way the view space looks (the sort's back-to-front axis).
    pub handedness: Handedness,
    /// The projection's depth range.
    pub clip_depth: ClipDepth,
    /// The pass's size in pixels (sprites are sized in pixels, 0.5 to 64 in radius).
    pub viewport: UVec2,
}

impl SmokeCamera {
    /// A right-handed camera with a 0-to-1 depth range (glam's `look_at_rh` and
    /// `perspective_rh`).
    pub fn new(view: Mat4, proj: Mat4, viewport: UVec2) -> Self {
        SmokeCamera {
            view,
            proj,
            handedness: Handedness::Right,
            clip_depth: ClipDepth::ZeroToOne,
            viewport,
        }
    }

    /// The same camera with another handedness.
    pub fn with_handedness(self, handedness: Handedness) -> Self {
        SmokeCamera { handedness, ..self }
    }

    /// The same camera with another depth range.
    pub fn with_clip_depth(self, clip_depth: ClipDepth) -> Self {
        SmokeCamera { clip_depth, ..self }
    }

    /// The world-space direction the camera looks along (unit length).
    fn forward(&self) -> Result<Vec3> {
        let bad = |what: &str| {
            WispError::invalid(
                "camera",
                what,
                "finite view and projection matrices, an invertible view",
            )
        };
        if !(self.view.is_finite() && self.proj.is_finite()) {
            return Err(bad("a non-finite matrix"));
        }
        if self.view.determinant() == 0.0 {
            return Err(bad("a singular view matrix"));
        }
        if self.proj.determinant() == 0.0 {
            return Err(bad("a singular projection matrix"));
        }
        if !(1..=16384).contains(&self.viewport.x) || !(1..=16384).contains(&self.viewport.y) {
            return Err(WispError::invalid(
                "camera.viewport",
                format!("{}x{}", self.viewport.x, self.viewport.y),
                "1 to 16384 pixels each way",
            ));
        }
        // View depth is the third row's dot product (plus a constant), so
        // sorting along that row is back to front for any affine view, scaled
        // or sheared ones (a model matrix folded in) included.
        let row = self.view.row(2).truncate();
        let f = match self.handedness {
            Handedness::Right => -row,
            Handedness::Left => row,
        };
        match f.is_finite() && f.length() > 1e-12 {
            true => Ok(f.normalize()),
            false => Err(bad("a view matrix with no forward direction")),
        }
    }
}

/// One window of the back-to-front order: its sprites (a binding of at most
/// the adapter's storage limit), the gathers that fill it and the draw's group.
#[derive(Debug)]
struct Window {
    first: u32,
    len: u32,
    gathers: Vec<wgpu::BindGroup>,
    /// Coloured scenes: the gathers of the sprites' colours.
    color_gathers: Vec<wgpu::BindGroup>,
    draw: wgpu::BindGroup,
}

/// One simulation's buffers in a renderer.
#[derive(Debug)]
struct Slot {
    sim: u64,
    /// Dead once the simulation is dropped.
    alive: std::sync::Weak<()>,
    look: Render,
    rp: RenderParams,
    ru: wgpu::Buffer,
    du: wgpu::Buffer,
    /// The light's shadow map and occlusion when the simulation has none of its
    /// own (or another look); None: the simulation's shade is used.
    own: Option<(ShadowMapGpu, OcclusionGpu)>,
    depth_sort: DepthSortGpu,
    windows: Vec<Window>,
    /// The draw pipeline: `vs_color`'s for a coloured scene, else the renderer's.
    pipeline: wgpu::RenderPipeline,
    /// Coloured scenes: the colour gather's pipelines.
    color: Option<Arc<ColorPipelines>>,
    /// The simulation frame whose shadows `own` last computed.
    shaded: Option<u32>,
    /// Sprites to draw (the markers emitted so far).
    count: u32,
    epoch: u64,
    bytes: u64,
}

/// The draw pipelines of one device, one per target set and entry point
/// (coloured or not).
#[derive(Default)]
struct DrawPipelines(Mutex<HashMap<(SmokeTarget, bool), wgpu::RenderPipeline>>);

/// The device's draw pipeline for `target` (`colored`: `vs_color`), built on first use.
fn draw_pipeline(ctx: &GpuContext, target: &SmokeTarget, colored: bool) -> Result<wgpu::RenderPipeline> {
    let cache = ctx.cached(|_| Ok(DrawPipelines::default()))?;
    let found = cache.0.lock().ok().and_then(|m| m.get(&(*target, colored)).cloned());
    Ok(match found {
        Some(p) => p,
        None => {
            let p = pipeline(ctx, target, if colored { "vs_color" } else { "vs_main" })?;
            if let Ok(mut m) = cache.0.lock() {
                m.insert((*target, colored), p.clone());
            }
            p
        }
    })
}

/// Draws simulations' smoke into the app's render pass (see the [module
/// docs](self)). Built once per device and target set; any number of
/// simulations of that device draw through one renderer, each keeping its own
/// sort and sprite buffers here, made on its first [`SmokeRenderer::prepare`].
pub struct SmokeRenderer {
    ctx: GpuContext,
    target: SmokeTarget,
    pipeline: wgpu::RenderPipeline,
    compute: Arc<Pipelines>,
    prims: Arc<Primitives>,
    slots: Vec<Slot>,
    looks: HashMap<u64, Render>,
    /// Prepares since the last draw belong to this epoch; a draw draws them.
    epoch: u64,
    drawn: AtomicBool,
}

impl std::fmt::Debug for SmokeRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SmokeRenderer")
            .field("target", &self.target)
            .field("simulations", &self.slots.len())
            .finish()
    }
}

impl SmokeRenderer {
    /// A renderer for passes with `target`'s attachments on `ctx`'s device. The
    /// draw pipeline is built once per device and target set (a second
    /// renderer for the same set reuses it); the compute pipelines are the
    /// device's render stages, shared with the simulations.
    pub fn new(ctx: &GpuContext, target: SmokeTarget) -> Result<Self> {
        if let Some(d) = target.depth {
            if !d.has_depth_aspect() {
                return Err(WispError::invalid("target.depth", format!("{d:?}"), "a depth format"));
            }
        }
        if target.color.has_depth_aspect() || target.color.has_stencil_aspect() {
            return Err(WispError::invalid(
                "target.color",
                format!("{:?}", target.color),
                "a colour format",
            ));
        }
        if !matches!(target.samples, 1 | 2 | 4 | 8 | 16) {
            return Err(WispError::invalid("target.samples", target.samples, "1, 2, 4, 8 or 16"));
        }
        let pipeline = draw_pipeline(ctx, &target, false)?;
        Ok(SmokeRenderer {
            ctx: ctx.clone(),
            target,
            pipeline,
            compute: ctx.cached(Pipelines::new)?,
            prims: Primitives::shared(ctx)?,
            slots: Vec::new(),
            looks: HashMap::new(),
            epoch: 0,
            drawn: AtomicBool::new(false),
        })
    }

    /// The target set this renderer draws into.
    pub fn target(&self) -> SmokeTarget {
        self.target
    }

    /// Draw `sim` with `look` (colour, opacity, particle size, light, shadows:
    /// the camera and picture-size keys are not used) instead of its scene's
    /// `[render]`. Checked as a scene's `[render]` is.
    pub fn set_look(&mut self, sim: &Simulation, look: &Render) -> Result<()> {
        let mut scene = sim.scene().clone();
        scene.render = Some(look.clone());
        scene.check_render_table()?;
        self.looks.insert(sim.id(), look.clone());
        self.slots.retain(|s| s.sim != sim.id());
        Ok(())
    }

    /// Free the buffers kept for `sim` (they are made again if it is prepared again).
    pub fn forget(&mut self, sim: &Simulation) {
        self.slots.retain(|s| s.sim != sim.id());
        self.looks.remove(&sim.id());
    }

    /// Device bytes this renderer keeps for `sim` (0 before its first prepare):
    /// the buffers that scale with its markers and the shadow map (a few
    /// small uniforms aside).
    pub fn bytes_for(&self, sim: &Simulation) -> u64 {
        self.slots.iter().find(|s| s.sim == sim.id()).map_or(0, |s| s.bytes)
    }

    /// Record, into `enc`, what drawing `sim` from `camera` needs: the light's
    /// shadows when the simulation has run a frame since they were last made
    /// (and does not make them itself), the depth sort along the camera's
    /// forward axis, and the gathering of the sorted sprites. Nothing is
    /// submitted or waited on. Prepare every simulation to draw, then call
    /// [`SmokeRenderer::draw`]; the first prepare after a draw starts the next
    /// frame's set; a simulation prepared for an earlier set and not since is
    /// not drawn. Record it after the simulation's steps (in the same encoder,
    /// or the steps in one submitted earlier); one prepare of a simulation per
    /// submit (its camera goes through a uniform written at submit). The
    /// shadows, when the renderer makes them, advance once per prepare that
    /// follows new frames (steps recorded between two prepares smooth them
    /// once). A simulation's buffers here are made on its first prepare and
    /// freed by [`SmokeRenderer::forget`] or when the simulation is dropped.
    pub fn prepare(&mut self, sim: &Simulation, enc: &mut wgpu::CommandEncoder, camera: &SmokeCamera) -> Result<()> {
        if self.drawn.swap(false, Ordering::Relaxed) {
            self.epoch += 1;
        }
        let g = sim.gpu_sim().ok_or_else(|| {
            WispError::invalid(
                "simulation",
                format!("one on the {} backend", sim.backend().name()),
                "a simulation on the GPU backend (the renderer draws its device buffers)",
            )
        })?;
        if g.ctx.device != self.ctx.device {
            return Err(WispError::invalid(
                "simulation",
                "one on another device",
                "a simulation on the renderer's device",
            ));
        }
        let forward = camera.forward()?;
        // Simulations dropped since: their buffers go (the slots' bind groups
        // would otherwise keep theirs alive too).
        self.slots.retain(|s| s.alive.strong_count() > 0);
        let k = match self.slots.iter().position(|s| s.sim == sim.id()) {
            Some(k) => k,
            None => {
                // Every bind group and buffer under one error scope: a failure
                // is an error, not wgpu's panicking handler.
                let slot = self.ctx.scoped("SmokeRenderer buffers", || self.slot(sim))?;
                self.slots.push(slot);
                self.slots.len() - 1
            }
        };
        let (p, pr) = (&*self.compute, &*self.prims);
        let s = &mut self.slots[k];
        s.rp.cam_f = axis_q(forward);
        let dp = DrawParams {
            view: camera.view,
            proj: camera.proj,
            color: Vec3::from_array(s.look.color).extend(s.look.opacity),
            viewport: camera.viewport.as_vec2(),
            particle_size: s.look.particle_size,
            strength: s.look.shadow_strength,
            clip_gl: (camera.clip_depth == ClipDepth::NegOneToOne) as u32,
        };
        self.ctx.queue.write_buffer(&s.ru, 0, &uniform_bytes(&s.rp));
        self.ctx.queue.write_buffer(&s.du, 0, &uniform_bytes(&dp));
        if let Some((shadow_map, occlusion)) = &s.own {
            if s.shaded != Some(sim.frame()) {
                shadow_map.record(p, enc);
                occlusion.record(p, enc);
                s.shaded = Some(sim.frame());
            }
        }
        s.depth_sort.record(p, pr, enc);
        s.count = sim.live_markers().min(s.rp.n_markers);
        for w in s.windows.iter().filter(|w| w.first < s.count) {
            let len = w.len.min(s.count - w.first) as usize;
            for bg in &w.gathers {
                GatherBinds::KERNEL.dispatch(enc, &p.gather, bg, len);
            }
            if let Some(cp) = &s.color {
                for bg in &w.color_gathers {
                    GatherColorBinds::KERNEL.dispatch(enc, &cp.gather, bg, len);
                }
            }
        }
        s.epoch = self.epoch;
        Ok(())
    }

    /// Draw every simulation prepared since the last draw into `pass`, whose
    /// attachments must be of this renderer's target set. Each simulation's
    /// markers are drawn back to front; simulations are drawn in the order
    /// they were first prepared (their clouds are not sorted against each
    /// other).
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        self.drawn.store(true, Ordering::Relaxed);
        for s in self.slots.iter().filter(|s| s.epoch == self.epoch) {
            pass.set_pipeline(&s.pipeline);
            for w in s.windows.iter().filter(|w| w.first < s.count) {
                pass.set_bind_group(0, &w.draw, &[]);
                pass.draw(0..3, 0..w.len.min(s.count - w.first));
            }
        }
    }

    /// A simulation's buffers: its own shadows when it has none (or another
    /// look), the depth sort, and the sprite windows.
    fn slot(&self, sim: &Simulation) -> Result<Slot> {
        let ctx = &self.ctx;
        let g = sim.gpu_sim().expect("checked by prepare");
        let scene = sim.scene();
        let custom = self.looks.get(&sim.id());
        let look = custom.or(scene.render.as_ref()).cloned().unwrap_or_default();
        let mut rp = RenderParams::from_scene(scene, &look);
        rp.occluders = 0;
        let n = rp.n_markers as u64;
        let inp = RenderInputs::of(&g.core);
        let layout = Layout {
            len: n,
            base: inp.positions.piece_len(),
            limits: Limits::of(ctx),
        };
        let ranges = marker_ranges(ctx, &layout);
        let ru = ctx.uniform("wisp.smoke.render", &rp);
        let p = &*self.compute;
        let sims_own = match (&g.render, custom) {
            (Some(r), None) => Some(&r.occlusion.shade),
            _ => None,
        };
        let own = match sims_own {
            Some(_) => None,
            None => {
                if rp.shadow_res > ctx.limits().max_texture_dimension_2d
                    || rp.shadow_res as u64 * rp.shadow_res as u64 * 4 > ctx.max_binding()
                {
                    return Err(WispError::invalid(
                        "render.shadow_resolution",
                        rp.shadow_res,
                        "a shadow map within this adapter's texture and storage-binding limits",
                    ));
                }
                let sm = ShadowMapGpu::new(ctx, p, &inp, &ranges, &rp, &ru)?;
                let oc = OcclusionGpu::new(ctx, p, &inp, &layout, &ranges, &rp, &ru, &sm.shadow)?;
                Some((sm, oc))
            }
        };
        let shade: &SplitBuffer = match (&own, sims_own) {
            (Some((_, oc)), _) => &oc.shade,
            (None, Some(s)) => s,
            (None, None) => unreachable!("one of the two is made above"),
        };
        let depth_sort = DepthSortGpu::new(ctx, p, &self.prims, &inp, &layout, &ranges, &rp, &ru)?;
        let du = ctx.uniform("wisp.smoke.draw", &DrawParams::default());
        // A coloured scene: each window's colours beside its sprites, drawn by `vs_color`.
        let colors = inp
            .colors
            .map(|c| Ok::<_, WispError>((c, ColorPipelines::shared(ctx)?)))
            .transpose()?;
        let pipeline = match colors {
            Some(_) => draw_pipeline(ctx, &self.target, true)?,
            None => self.pipeline.clone(),
        };
        // A window per base piece of the marker layout: its sprites (16 bytes
        // each, as the positions) fit one binding, and it starts where a piece
        // of the order starts (an aligned offset, inside one buffer).
        let per_window = layout.base.max(1);
        let mut windows = Vec::new();
        let mut bytes = 0u64;
        let mut first = 0u64;
        while first < n {
            let len = per_window.min(n - first);
            let sprites = ctx.storage_buffer("wisp.smoke.sprites", len * 16)?;
            bytes += len * 16;
            let gathers = window_gathers(ctx, p, &inp, &depth_sort.order, shade, first, len, &whole(&sprites));
            let mut entries = vec![
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: du.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: sprites.as_entire_binding(),
                },
            ];
            let mut color_gathers = Vec::new();
            let sprite_colors = match &colors {
                Some((c, cp)) => {
                    let sc = ctx.storage_buffer("wisp.smoke.sprite_colors", len * 4)?;
                    bytes += len * 4;
                    color_gathers = window_color_gathers(ctx, cp, c, &depth_sort.order, first, len, &whole(&sc));
                    Some(sc)
                }
                None => None,
            };
            if let Some(sc) = &sprite_colors {
                entries.push(wgpu::BindGroupEntry {
                    binding: 2,
                    resource: sc.as_entire_binding(),
                });
            }
            let draw = ctx.checked("smoke draw bind group", || {
                ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("wisp.smoke.draw"),
                    layout: &pipeline.get_bind_group_layout(0),
                    entries: &entries,
                })
            })?;
            windows.push(Window {
                first: first as u32,
                len: len as u32,
                gathers,
                color_gathers,
                draw,
            });
            first += len;
        }
        // Keys and order (4 + 4 bytes a marker) and the sort's scratch (about as
        // much again), and the shadow map, its texture and the shade when owned.
        bytes += depth_sort.keys.bytes() + depth_sort.order.bytes() + depth_sort.scratch_bytes();
        if let Some((sm, oc)) = &own {
            bytes += 2 * sm.shadow.size() + oc.shade.bytes();
        }
        Ok(Slot {
            sim: sim.id(),
            alive: sim.alive(),
            look,
            rp,
            ru,
            du,
            own,
            depth_sort,
            windows,
            pipeline,
            color: colors.map(|(_, cp)| cp),
            shaded: None,
            count: 0,
            epoch: u64::MAX,
            bytes,
        })
    }
}

/// The draw pipeline for one target set, vertex entry point `vs`.
fn pipeline(ctx: &GpuContext, t: &SmokeTarget, vs: &str) -> Result<wgpu::RenderPipeline> {
    let src = crate::shaders::assemble(SHADER)?;
    ctx.count_pipeline();
    ctx.scoped(SHADER, || {
        let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(SHADER),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        Ok(ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("wisp.smoke.draw"),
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
                    format: t.color,
                    // "Over": the smoke over what the pass holds, alpha too (an
                    // app compositing its target later sees the smoke's coverage).
                    blend: Some(wgpu::BlendState {
                        color: wgpu::BlendComponent {
                            src_factor: wgpu::BlendFactor::SrcAlpha,
                            dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                            operation: wgpu::BlendOperation::Add,
                        },
                        alpha: wgpu::BlendComponent::OVER,
                    }),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: t.depth.map(|format| wgpu::DepthStencilState {
                format,
                // Tested, not written: smoke hides nothing, geometry hides smoke.
                depth_write_enabled: Some(false),
                depth_compare: Some(t.depth_compare),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: t.samples,
                ..Default::default()
            },
            multiview_mask: None,
            cache: None,
        }))
    })
}
