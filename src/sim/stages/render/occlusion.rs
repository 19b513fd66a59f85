//! Stage **occlusion** (paper §7.1): each marker counts the shadow-map texels
//! nearer the light than itself in a K×K neighbourhood of its texel (K up to
//! 15); the fraction is smoothed over time per marker into its shade.
//!
//! Kernel `wgsl/render/occlusion.wgsl`; twin [`occlusion`]; host [`OcclusionGpu`].

use super::{light_texel, render_q, Pipelines, RenderCpu, RenderInputs, RenderParams};
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::hash;
use crate::sim::gpu::MarkerRange;
use crate::sim::params::{FrameParams, SimParams};
use crate::split::{Layout, SplitBuffer};
use glam::Vec4;

// ---- CPU twin ----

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
    for i in 0..r.n_markers as usize {
        occlusion_one(sim, frame, r, positions, shadow, i, &mut occluders[i], &mut shade[i]);
    }
}

/// One marker of [`occlusion`]: the kernel's thread.
#[allow(clippy::too_many_arguments)]
fn occlusion_one(
    sim: &SimParams,
    frame: &FrameParams,
    r: &RenderParams,
    positions: &[Vec4],
    shadow: &[u32],
    i: usize,
    occluders: &mut u32,
    shade: &mut f32,
) {
    let res = r.shadow_res as i32;
    let k = (r.kernel / 2) as i32;
    let p = positions[i].truncate();
    if !p.is_finite() {
        return;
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
    *occluders = count;
    let f = count as f32 / (r.kernel * r.kernel) as f32;
    let old = *shade;
    *shade = if old.is_finite() {
        r.smoothing * old + (1.0 - r.smoothing) * f
    } else {
        f
    };
}

/// [`occlusion`] on every core: markers are independent, each counted and
/// smoothed as the twin does it (the same bits).
#[allow(clippy::too_many_arguments)]
pub fn occlusion_par(
    sim: &SimParams,
    frame: &FrameParams,
    r: &RenderParams,
    positions: &[Vec4],
    shadow: &[u32],
    occluders: &mut [u32],
    shade: &mut [f32],
) {
    use rayon::prelude::*;
    const BLOCK: usize = 8192;
    let n = r.n_markers as usize;
    occluders[..n]
        .par_chunks_mut(BLOCK)
        .zip(shade[..n].par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(b, (o, s))| {
            for (k, (o, s)) in o.iter_mut().zip(s).enumerate() {
                occlusion_one(sim, frame, r, positions, shadow, b * BLOCK + k, o, s);
            }
        });
}

/// The CPU executor's occlusion (twin, or on every core).
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    let parallel = s.parallel;
    if let Some(r) = &mut s.render {
        let RenderCpu {
            rp,
            shadow,
            shade,
            occluders,
            ..
        } = r;
        let f = if parallel { occlusion_par } else { occlusion };
        f(&sim, fp, rp, &s.marker_pos, shadow, occluders, shade);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/render/occlusion.wgsl`: one thread per marker slot of a range (unemitted slots are NaN and skip).
    pub struct OcclusionBinds("render/occlusion.wgsl", "wisp.occlusion", WORKGROUP) {
        sim, frame, rp, range, positions, shadow, occluders, shade
    }
}

pub const KERNELS: &[Kernel] = &[OcclusionBinds::KERNEL];

#[derive(Debug)]
pub struct OcclusionGpu {
    /// Occluder counts per marker, when the options keep them (else None:
    /// a simulation's next frame needs only the shade).
    pub occluders: Option<SplitBuffer>,
    /// Smoothed shadow per marker (NaN before its first rendered frame).
    pub shade: SplitBuffer,
    ranges: Vec<(u32, u32, wgpu::BindGroup)>,
}

impl OcclusionGpu {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        inp: &RenderInputs<'_>,
        layout: &Layout,
        ranges: &[MarkerRange],
        rp: &RenderParams,
        ru: &wgpu::Buffer,
        shadow: &wgpu::Buffer,
    ) -> Result<Self> {
        let occluders = match rp.occluders {
            0 => None,
            _ => Some(layout.buffer(ctx, "render.occluders", 4)?),
        };
        let placeholder = ctx.storage_buffer("render.no_occluders", 16)?;
        let shade = layout.buffer(ctx, "render.shade", 4)?;
        shade.fill_u32(ctx, f32::NAN.to_bits());
        let ranges = ranges
            .iter()
            .map(|r| {
                let bg = OcclusionBinds {
                    sim: whole(inp.sim_uniform),
                    frame: whole(inp.frame_uniform),
                    rp: whole(ru),
                    range: whole(&r.uniform),
                    positions: r.of(inp.positions),
                    shadow: whole(shadow),
                    occluders: match &occluders {
                        Some(o) => r.of(o),
                        None => whole(&placeholder),
                    },
                    shade: r.of(&shade),
                }
                .bind(ctx, &p.occlusion);
                (r.rp.first, r.rp.len, bg)
            })
            .collect();
        Ok(OcclusionGpu {
            occluders,
            shade,
            ranges,
        })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        for (_, len, bg) in &self.ranges {
            OcclusionBinds::KERNEL.dispatch(enc, &p.occlusion, bg, *len as usize);
        }
    }
}
