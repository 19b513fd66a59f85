//! Stage **shadow map** (paper §7.1): a stochastic shadow map from the light.
//! Each marker writes its (inverted) light depth at its jittered texel by an
//! atomic max, so the nearest marker to the light wins each texel.
//!
//! Kernel `wgsl/render/shadow_map.wgsl`; twin [`shadow_map`]; host [`ShadowMapGpu`].

use super::{light_texel, render_q, Pipelines, RenderCpu, RenderInputs, RenderParams};
use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::hash;
use crate::sim::core::MarkerRange;
use crate::sim::params::{FrameParams, SimParams};
use glam::Vec4;

// ---- CPU twin ----

/// Twin of `shadow_map.wgsl` (`shadow` holds inverted depths; 0 = empty).
pub fn shadow_map(sim: &SimParams, frame: &FrameParams, r: &RenderParams, positions: &[Vec4], shadow: &mut [u32]) {
    for (i, p) in positions.iter().enumerate().take(r.n_markers as usize) {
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

/// [`shadow_map`] on every core: the markers in chunks, each into a map of
/// its own, merged by max. Max does not depend on order, so the map is the
/// twin's bit for bit for any number of chunks.
pub fn shadow_map_par(sim: &SimParams, frame: &FrameParams, r: &RenderParams, positions: &[Vec4], shadow: &mut [u32]) {
    use rayon::prelude::*;
    let n = r.n_markers as usize;
    let texels = shadow.len();
    let parts = rayon::current_num_threads()
        .min(((256usize << 20) / (texels * 4).max(1)).max(1))
        .min(n / 16_384 + 1);
    let chunk = n.div_ceil(parts.max(1)).max(1);
    let maps: Vec<Vec<u32>> = (0..parts)
        .into_par_iter()
        .map(|k| {
            let mut m = vec![0u32; texels];
            let (lo, hi) = ((k * chunk).min(n), ((k + 1) * chunk).min(n));
            for (i, p) in positions.iter().enumerate().take(hi).skip(lo) {
                let p = p.truncate();
                if !p.is_finite() {
                    continue;
                }
                let (t, depth) = light_texel(r, render_q(r, p), hash(sim.seed, frame.frame, 7, i as u32));
                if let Some((x, y)) = t {
                    let k = y as usize * r.shadow_res as usize + x as usize;
                    m[k] = m[k].max(!depth);
                }
            }
            m
        })
        .collect();
    const BLOCK: usize = 1 << 14;
    shadow.par_chunks_mut(BLOCK).enumerate().for_each(|(b, out)| {
        for m in &maps {
            for (o, v) in out.iter_mut().zip(&m[b * BLOCK..]) {
                *o = (*o).max(*v);
            }
        }
    });
}

/// The CPU executor's shadow map (twin, or on every core).
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    let parallel = s.parallel;
    if let Some(r) = &mut s.render {
        let RenderCpu { rp, shadow, .. } = r;
        shadow.clear();
        shadow.resize((rp.shadow_res * rp.shadow_res) as usize, 0);
        let f = if parallel { shadow_map_par } else { shadow_map };
        f(&sim, fp, rp, &s.marker_pos, shadow);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/render/shadow_map.wgsl`: one thread per marker slot of a range (unemitted slots are NaN and skip).
    pub struct ShadowMapBinds("render/shadow_map.wgsl", "wisp.shadow_map", WORKGROUP) {
        sim, frame, rp, range, positions, shadow
    }
}

pub const KERNELS: &[Kernel] = &[ShadowMapBinds::KERNEL];

#[derive(Debug)]
pub struct ShadowMapGpu {
    /// res² inverted light depths (0 = empty).
    pub shadow: wgpu::Buffer,
    /// Per range of markers: (first, len, bind group).
    ranges: Vec<(u32, u32, wgpu::BindGroup)>,
}

impl ShadowMapGpu {
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        inp: &RenderInputs<'_>,
        ranges: &[MarkerRange],
        rp: &RenderParams,
        ru: &wgpu::Buffer,
    ) -> Result<Self> {
        let res2 = rp.shadow_res as u64 * rp.shadow_res as u64;
        let shadow = ctx.storage_buffer("render.shadow_map", res2 * 4)?;
        let ranges = ranges
            .iter()
            .map(|r| {
                let bg = ShadowMapBinds {
                    sim: whole(inp.sim_uniform),
                    frame: whole(inp.frame_uniform),
                    rp: whole(ru),
                    range: whole(&r.uniform),
                    positions: r.of(inp.positions),
                    shadow: whole(&shadow),
                }
                .bind(ctx, &p.shadow_map);
                (r.rp.first, r.rp.len, bg)
            })
            .collect();
        Ok(ShadowMapGpu { shadow, ranges })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        enc.clear_buffer(&self.shadow, 0, None);
        for (_, len, bg) in &self.ranges {
            ShadowMapBinds::KERNEL.dispatch(enc, &p.shadow_map, bg, *len as usize);
        }
    }
}
