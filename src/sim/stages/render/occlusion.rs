//! Stage **occlusion** (paper §7.1): each marker counts the shadow-map texels
//! nearer the light than itself in a K×K neighbourhood of its texel (K up to
//! 15); the fraction is smoothed over time per marker into its shade.
//!
//! Kernel `wgsl/render/occlusion.wgsl`; twin [`occlusion`]; host [`OcclusionGpu`].

use super::{light_texel, render_q, Pipelines, RenderCpu, RenderInputs, RenderParams};
use crate::error::{Result, WispError};
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::hash;
use crate::sim::core::MarkerRange;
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
    *shade = smooth(r, *shade, count);
}

/// [`occlusion`] on every core: markers are independent, each counted (by
/// `occluders_clamped`) and smoothed as the twin does it (the same bits).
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
    // The twin's test per texel, `s != 0 && (!s as i32) < limit`, is
    // `nearer[t] < limit` on this map (an empty texel never counts: no
    // limit exceeds i32::MAX): one comparison a texel, which vectorises.
    let nearer: Vec<i32> = shadow
        .par_iter()
        .map(|&s| if s == 0 { i32::MAX } else { (!s) as i32 })
        .collect();
    occluders[..n]
        .par_chunks_mut(BLOCK)
        .zip(shade[..n].par_chunks_mut(BLOCK))
        .enumerate()
        .for_each(|(b, (o, s))| {
            for (k, (o, s)) in o.iter_mut().zip(s).enumerate() {
                let i = b * BLOCK + k;
                let p = positions[i].truncate();
                if !p.is_finite() {
                    continue;
                }
                let (t, depth) = light_texel(r, render_q(r, p), hash(sim.seed, frame.frame, 7, i as u32));
                let count = t.map_or(0, |(tx, ty)| occluders_clamped(r, &nearer, tx, ty, depth));
                *o = count;
                *s = smooth(r, *s, count);
            }
        });
}

/// [`occlusion_one`]'s count on the `nearer` map of [`occlusion_par`], with
/// the window clamped to the map once instead of a bounds test per texel (the
/// same count: the texels it skips are the ones the twin skips).
fn occluders_clamped(r: &RenderParams, nearer: &[i32], tx: i32, ty: i32, depth: u32) -> u32 {
    let (res, k) = (r.shadow_res as i32, (r.kernel / 2) as i32);
    let (x0, x1) = ((tx - k).max(0), (tx + k).min(res - 1));
    let (y0, y1) = ((ty - k).max(0), (ty + k).min(res - 1));
    if x0 > x1 {
        return 0;
    }
    let limit = depth as i32 - r.bias;
    let mut count = 0u32;
    for y in y0..=y1 {
        let row = (y * res) as usize;
        for &t in &nearer[row + x0 as usize..=row + x1 as usize] {
            count += (t < limit) as u32;
        }
    }
    count
}

/// The shade's smoothing over time of `count` occluders (NaN: the first frame).
fn smooth(r: &RenderParams, old: f32, count: u32) -> f32 {
    let f = count as f32 / (r.kernel * r.kernel) as f32;
    if old.is_finite() {
        r.smoothing * old + (1.0 - r.smoothing) * f
    } else {
        f
    }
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
        sim, frame, rp, range, positions, shadow: view, occluders, shade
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
    /// The shadow map's buffer, and the texture the kernel reads it from
    /// (copied each frame: the map is built with atomics, which a texture
    /// does not take).
    shadow: wgpu::Buffer,
    pub shadow_texture: wgpu::Texture,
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
        // RenderGpu::new has held the resolution to the 2-D texture limit;
        // the copy into the texture needs rows of a multiple of 256 bytes.
        let res = rp.shadow_res;
        if res == 0 || (res * 4) % wgpu::COPY_BYTES_PER_ROW_ALIGNMENT != 0 {
            return Err(WispError::invalid(
                "render.shadow_resolution",
                res,
                "a multiple of 64 texels (the scene format asks a power of two, 64 to 4096)",
            ));
        }
        let shadow_texture = ctx.texture(&wgpu::TextureDescriptor {
            label: Some("wisp.render.shadow"),
            size: wgpu::Extent3d {
                width: res,
                height: res,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        })?;
        let view = shadow_texture.create_view(&wgpu::TextureViewDescriptor::default());
        let ranges = ranges
            .iter()
            .map(|r| {
                let bg = OcclusionBinds {
                    sim: whole(inp.sim_uniform),
                    frame: whole(inp.frame_uniform),
                    rp: whole(ru),
                    range: whole(&r.uniform),
                    positions: r.of(inp.positions),
                    shadow: &view,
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
            shadow: shadow.clone(),
            shadow_texture,
            ranges,
        })
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        // Rows of a power of two ≥ 64 texels: 4-byte texels make them a
        // multiple of the copy's 256-byte row alignment.
        let res = self.shadow_texture.width();
        enc.copy_buffer_to_texture(
            wgpu::TexelCopyBufferInfo {
                buffer: &self.shadow,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(res * 4),
                    rows_per_image: Some(res),
                },
            },
            self.shadow_texture.as_image_copy(),
            self.shadow_texture.size(),
        );
        for (_, len, bg) in &self.ranges {
            OcclusionBinds::KERNEL.dispatch(enc, &p.occlusion, bg, *len as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{occlusion, occlusion_par, RenderParams};
    use crate::rng::{hash, next, u01};
    use crate::scene::Scene;
    use crate::sim::params::{FrameParams, SimParams};
    use bytemuck::Zeroable;
    use glam::Vec4;

    /// The parallel count (the window clamped once) is the twin's for markers
    /// whose window crosses the map's edges or lies off it, at every kernel
    /// size, with empty texels and NaN markers among them.
    #[test]
    fn parallel_occlusion_is_the_twin_at_the_map_edges() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/sphere.toml");
        let scene = Scene::load(&path).unwrap();
        let mut rp = RenderParams::from_scene(&scene, scene.render.as_ref().unwrap());
        let (mut sim, mut frame) = (SimParams::zeroed(), FrameParams::zeroed());
        (sim.seed, frame.frame) = (5, 3);
        let n = 20_000usize;
        rp.n_markers = n as u32;
        rp.occluders = 1;
        let u = |i: usize, k: u32| u01(next(hash(11, i as u32, 0, 0), k));
        // Twice the domain: many windows run off the map.
        let positions: Vec<Vec4> = (0..n)
            .map(|i| match i % 101 {
                0 => Vec4::splat(f32::NAN),
                _ => Vec4::new(4.0 * u(i, 0) - 2.0, 4.0 * u(i, 1) - 2.0, 4.0 * u(i, 2) - 2.0, 0.0),
            })
            .collect();
        for (res, kernel) in [(64u32, 1u32), (64, 7), (128, 15), (1024, 7)] {
            (rp.shadow_res, rp.shadow_log2, rp.kernel) = (res, res.trailing_zeros(), kernel);
            let shadow: Vec<u32> = (0..res * res)
                .map(|t| match hash(13, t, 0, 0) % 4 {
                    0 => 0,
                    _ => !(hash(17, t, 0, 0) >> 2),
                })
                .collect();
            let (mut o_twin, mut o_par) = (vec![7u32; n], vec![7u32; n]);
            let mut s_twin: Vec<f32> = (0..n).map(|i| if i % 3 == 0 { f32::NAN } else { u(i, 3) }).collect();
            let mut s_par = s_twin.clone();
            occlusion(&sim, &frame, &rp, &positions, &shadow, &mut o_twin, &mut s_twin);
            occlusion_par(&sim, &frame, &rp, &positions, &shadow, &mut o_par, &mut s_par);
            assert!(o_twin == o_par, "res {res}, kernel {kernel}: counts differ");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(
                bits(&s_twin) == bits(&s_par),
                "res {res}, kernel {kernel}: shades differ"
            );
            let hit = o_twin.iter().filter(|&&c| c > 0 && c != 7).count();
            assert!(hit > n / 10, "res {res}, kernel {kernel}: only {hit} markers occluded");
        }
    }
}
