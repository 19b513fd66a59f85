//! What a wgpu application may bind of a running simulation: the buffers wisp
//! owns on the app's device, with their element layout and live counts. The
//! view borrows the simulation, so the buffers cannot be dropped or resized
//! under the app; it is read-only in intent (wisp's next frame overwrites
//! them), and nothing here reads back or stalls.

use super::gpu::GpuSim;
use crate::grid::Grid;
use crate::split::SplitBuffer;

/// The markers: positions and previous velocities, `vec4<f32>` each, as
/// [`SplitBuffer`]s: pieces of at most one storage binding each (one piece
/// unless the markers outgrow a binding), cut at the same marker indices.
/// Bind a piece with `positions.piece_binding(k)`; piece k holds markers
/// `positions.piece(k).first ..` on.
#[derive(Clone, Copy, Debug)]
pub struct ParticleView<'a> {
    /// xyz position; w = 1 once the particle has a previous velocity. Slots
    /// past the live count (and never-emitted ones) hold NaN.
    pub positions: &'a SplitBuffer,
    /// xyz velocity of the last step; w unused.
    pub velocities: &'a SplitBuffer,
    /// Live particles (host-known, no readback). For markers these are the
    /// first `live` slots when the scene has one emitter, or all emit at once;
    /// with several emitters at a rate they are `Simulation::emitted_ranges`.
    /// Slots not live hold NaN: a shader that skips non-finite positions may
    /// simply draw all `capacity`.
    pub live: u32,
    /// Slots allocated.
    pub capacity: u32,
    /// Bytes per element (16: `vec4<f32>`).
    pub stride: u64,
}

/// Control particles, their target assignment, and their live count.
#[derive(Clone, Copy, Debug)]
pub struct ControlView<'a> {
    /// xyz position (NaN past the live count); w unused.
    pub positions: &'a wgpu::Buffer,
    /// xyz velocity (`vec4<f32>`, w unused).
    pub velocities: &'a wgpu::Buffer,
    /// `u32` per control particle: the index of its target particle.
    pub assignment: &'a wgpu::Buffer,
    /// `u32` counters: `[0]` live control particles, `[1]` live vortices,
    /// `[2]` vortex-splat overflows this frame, `[3]` vortices clamped this frame.
    /// The live count is known on the device only.
    pub counters: &'a wgpu::Buffer,
    /// Slots allocated (`control.count`).
    pub capacity: u32,
    /// Bytes per element of `positions` and `velocities` (16: `vec4<f32>`).
    pub stride: u64,
}

/// A scalar or vector field on the simulation grid, `x` fastest.
#[derive(Clone, Copy, Debug)]
pub struct GridView<'a> {
    /// One element per cell of [`GpuView::grid`], at its flat index.
    pub buffer: &'a wgpu::Buffer,
    /// Bytes per cell (4: `f32`; 16: `vec4<f32>` with xyz the vector).
    pub stride: u64,
}

/// The vortex particles (scenes with `[turbulence]`).
#[derive(Clone, Copy, Debug)]
pub struct VortexView<'a> {
    /// xyz position (NaN past the live count; the count is `counters[1]`).
    pub positions: &'a wgpu::Buffer,
    /// xyz vorticity ω, w radius σ.
    pub omega: &'a wgpu::Buffer,
    /// Slots allocated (`turbulence.capacity`).
    pub capacity: u32,
}

/// The rendered frame (scenes with `[render]`): wisp's own target, or the
/// caller's view when one was set with `Simulation::set_render_target`.
#[derive(Clone, Copy, Debug)]
pub struct RenderView<'a> {
    /// `Rgba8Unorm`, usable as a copy source and a sampled texture.
    pub texture: &'a wgpu::Texture,
    /// The view the frame is drawn through (the caller's, when set).
    pub view: &'a wgpu::TextureView,
    /// Width in pixels (`render.width`).
    pub width: u32,
    /// Height in pixels (`render.height`).
    pub height: u32,
    /// `u32` marker indices, back to front, after this frame's depth sort
    /// (in pieces, like the markers).
    pub order: &'a SplitBuffer,
}

/// Borrowable buffers of a GPU simulation.
#[derive(Clone, Copy, Debug)]
pub struct GpuView<'a> {
    /// Frames recorded so far.
    pub frames: u32,
    /// The smoke's marker particles.
    pub markers: ParticleView<'a>,
    /// The control particles.
    pub controls: ControlView<'a>,
    /// Target particles (world space, `vec4<f32>`, xyz), one per control slot.
    pub targets: &'a wgpu::Buffer,
    /// The geometry every grid shares (origin, cell size, dims).
    pub grid: Grid,
    /// The velocity markers move on (u_c + u_v with turbulence, else u_c), `vec4`.
    pub velocity: GridView<'a>,
    /// The control velocity u_c alone, `vec4`.
    pub control_velocity: GridView<'a>,
    /// Blurred marker density, `f32`.
    pub marker_density: GridView<'a>,
    /// Blurred control density, `f32`.
    pub control_density: GridView<'a>,
    /// The current target's signed distance, `f32` (negative inside).
    pub sdf: GridView<'a>,
    /// The vortex particles; `None` without `[turbulence]`.
    pub vortices: Option<VortexView<'a>>,
    /// The rendered frame; `None` without `[render]`.
    pub render: Option<RenderView<'a>>,
}

impl<'a> GpuView<'a> {
    pub(crate) fn new(g: &'a GpuSim, live: u32, frames: u32) -> Self {
        let c = &g.core;
        let f32s = |b: &'a wgpu::Buffer| GridView { buffer: b, stride: 4 };
        let vec4s = |b: &'a wgpu::Buffer| GridView { buffer: b, stride: 16 };
        GpuView {
            frames,
            markers: ParticleView {
                positions: &c.marker_pos,
                velocities: &c.marker_vel,
                live,
                capacity: c.sim.n_markers,
                stride: 16,
            },
            controls: ControlView {
                positions: &c.control_pos,
                velocities: &c.control_vel,
                assignment: &c.assignment,
                counters: &c.counters,
                capacity: c.sim.n_controls,
                stride: 16,
            },
            targets: &c.target_world,
            grid: c.sim.grid(),
            velocity: vec4s(&c.advect_velocity),
            control_velocity: vec4s(&c.velocity),
            marker_density: f32s(&g.markers.blurred),
            control_density: f32s(&g.controls.blurred),
            sdf: f32s(&c.sdf),
            vortices: g.vortex.as_ref().map(|v| VortexView {
                positions: &v.pos,
                omega: &v.omega,
                capacity: v.vp.capacity,
            }),
            render: g.render.as_ref().map(|r| RenderView {
                texture: &r.composite.target,
                view: g.target_view.as_ref().unwrap_or(&r.composite.view),
                width: r.rp.width,
                height: r.rp.height,
                order: &r.depth_sort.order,
            }),
        }
    }
}
