//! The device buffers every stage shares (`Core`) and the marker ranges the
//! stages dispatch over: below the stage modules, which record into them,
//! and below the executor (`sim::gpu`), which owns them.

use super::params::{FrameParams, RangeParams, SimParams};
use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::scene::Scene;
use crate::split::{Layout, SplitBuffer};
use crate::twin;

/// One base piece of the marker buffers and its uniform.
#[derive(Debug)]
pub struct MarkerRange {
    pub rp: RangeParams,
    pub uniform: wgpu::Buffer,
}

impl MarkerRange {
    /// This range of a marker-sized split buffer (any element size), as a binding.
    pub fn of<'a>(&self, b: &'a SplitBuffer) -> wgpu::BufferBinding<'a> {
        b.binding(self.rp.first as u64, self.rp.len as u64)
    }
}

/// The buffers the stages share, owned by the simulation.
#[derive(Debug)]
pub struct Core {
    pub sim: SimParams,
    pub sim_u: wgpu::Buffer,
    /// This frame's [`FrameParams`], copied in at the frame's start.
    pub frame_u: wgpu::Buffer,
    /// [live control particles, live vortices, splat overflows, clamped vortices].
    pub counters: wgpu::Buffer,
    /// How every marker-sized buffer is cut (the same marker indices for all).
    pub layout: Layout,
    /// Marker positions (vec4: xyz; w = has a previous velocity; NaN = not emitted).
    pub marker_pos: SplitBuffer,
    /// Marker velocities of the previous step (vec4, xyz).
    pub marker_vel: SplitBuffer,
    /// Marker colours (RGBA8 in a u32; 0 = not emitted): coloured scenes only.
    pub marker_color: Option<SplitBuffer>,
    /// The layout's base pieces with their uniforms: kernels over markers
    /// are dispatched once per range and bind that piece of each buffer.
    pub ranges: Vec<MarkerRange>,
    pub control_pos: wgpu::Buffer,
    pub control_vel: wgpu::Buffer,
    /// π: the target index of each control particle.
    pub assignment: wgpu::Buffer,
    pub target_local: wgpu::Buffer,
    pub target_world: wgpu::Buffer,
    /// The control velocity grid u_c (vec4 per cell).
    pub velocity: wgpu::Buffer,
    /// The grid markers move on: u_c + u_v with turbulence, else `velocity`.
    pub advect_velocity: wgpu::Buffer,
    /// The current target's signed distance on the grid.
    pub sdf: wgpu::Buffer,
    /// Redistribution misses this frame.
    pub misses: wgpu::Buffer,
}

impl Core {
    /// `assignment`: the correspondence's starting permutation (the executor
    /// passes it, so this module needs no stage's code).
    pub(super) fn new(ctx: &GpuContext, scene: &Scene, assignment: &[u32]) -> Result<Self> {
        let sim = SimParams::from_scene(scene);
        let cells = sim.grid.n_cells as u64;
        let (m, n) = (sim.n_markers as u64, sim.n_controls);
        let sb = |label: &str, bytes: u64| ctx.storage_buffer(label, bytes);
        // Grids are bound whole by the kernels that sample them: refuse one
        // larger than a storage binding before allocating anything.
        let g = sim.grid();
        if cells * 16 > ctx.max_binding() {
            return Err(WispError::TooLarge {
                what: format!(
                    "the grid of {}x{}x{} cells ([domain] cells; a vec4 grid is bound whole, 16 bytes a cell)",
                    g.dims.x, g.dims.y, g.dims.z
                ),
                needed: cells * 16,
                limit: ctx.max_binding(),
            });
        }
        let layout = Layout::new(ctx, m)?;
        let marker_pos = layout.buffer(ctx, "markers.pos", 16)?;
        let marker_vel = layout.buffer(ctx, "markers.prev_vel", 16)?;
        // Not yet emitted: NaN positions, which every kernel skips.
        marker_pos.fill_u32(ctx, f32::NAN.to_bits());
        let marker_color = match scene.colored() {
            true => {
                let c = layout.buffer(ctx, "markers.color", 4)?;
                c.fill_u32(ctx, 0);
                Some(c)
            }
            false => None,
        };
        let control_pos = sb("controls.pos", n as u64 * 16)?;
        super::shared::fill_nan(ctx, &control_pos);
        let control_vel = sb("controls.vel", n as u64 * 16)?;
        let assignment = twin::upload(ctx, "controls.assignment", assignment)?;
        let target_local = sb("targets.local", n as u64 * 16)?;
        let target_world = sb("targets.world", n as u64 * 16)?;
        let velocity = sb("grid.velocity", cells * 16)?;
        // With turbulence, markers and vortices move on u_c + u_v; without it
        // there is no combined grid and they read u_c directly.
        // Curl noise adds its flow into a grid of its own (or into the combined one).
        let curl = scene.forces.iter().any(|f| f.kind == crate::scene::ForceKind::CurlNoise);
        let advect_velocity = match scene.turbulence {
            Some(_) => sb("grid.combined", cells * 16)?,
            None if curl => sb("grid.flow", cells * 16)?,
            None => velocity.clone(),
        };
        let counters = sb("counters", 16)?;
        let frame_u = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wisp.frame"),
            size: <FrameParams as encase::ShaderSize>::SHADER_SIZE.get(),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let sim_u = ctx.uniform("wisp.sim", &sim);
        let ranges = marker_ranges(ctx, &layout);
        Ok(Core {
            sim,
            sim_u,
            frame_u,
            counters,
            layout,
            marker_pos,
            marker_vel,
            marker_color,
            ranges,
            control_pos,
            control_vel,
            assignment,
            target_local,
            target_world,
            velocity,
            advect_velocity,
            sdf: sb("target.sdf", cells * 4)?,
            misses: sb("redistribute.misses", 16)?,
        })
    }

    /// Range `r` of the marker positions, as a binding.
    pub fn marker_pos_range(&self, r: &MarkerRange) -> wgpu::BufferBinding<'_> {
        r.of(&self.marker_pos)
    }

    /// Range `r` of the marker velocities, as a binding.
    pub fn marker_vel_range(&self, r: &MarkerRange) -> wgpu::BufferBinding<'_> {
        r.of(&self.marker_vel)
    }
}

/// The layout's base pieces as ranges with their uniforms; `group_base`
/// numbers each range's workgroups on from the ranges before it (stats
/// partials are indexed by it).
pub fn marker_ranges(ctx: &GpuContext, layout: &Layout) -> Vec<MarkerRange> {
    let mut group_base = 0u32;
    layout
        .ranges()
        .into_iter()
        .map(|(first, len)| {
            let rp = RangeParams {
                first: first as u32,
                len: len as u32,
                group_base,
            };
            group_base += (len as u32).div_ceil(crate::prims::WORKGROUP);
            MarkerRange {
                rp,
                uniform: ctx.uniform("wisp.range", &rp),
            }
        })
        .collect()
}
