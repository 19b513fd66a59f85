//! Stage **color** (beside the paper: coloured smoke): each marker emitted
//! this frame takes its emitter's colour, `[[emitter]] color` (else
//! `render.color`), as RGBA8 in one `u32` (red in the low byte, alpha 255:
//! what WGSL's `pack4x8unorm` packs, and the PLY's `uchar` channels).
//!
//! The colour is part of the marker's identity: a marker keeps its slot for
//! the whole run (advection and redistribution move it in place; the depth
//! sort permutes an index list, not the markers), so the colour written at
//! emission is the colour it carries until the end, and checkpoints save it
//! as the section `markers.color`. Only scenes where some emitter has a
//! `color` ([`Scene::colored`]) build the buffer and run the stage.
//!
//! Kernel `wgsl/color/emit_color.wgsl`; twin [`emit_color`]; host [`ColorGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::scene::Scene;
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, RangeParams};

/// `rgb` (each 0 to 1) as RGBA8: round(c · 255) per channel, red in the low
/// byte, alpha 255.
pub fn pack(rgb: [f32; 3]) -> u32 {
    let b = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u32;
    b(rgb[0]) | b(rgb[1]) << 8 | b(rgb[2]) << 16 | 0xff00_0000
}

/// 1/255 in f32, as `wgsl/shared/render.wgsl` writes it (`INV_255`): a channel
/// k decodes to k · INV_255 on both sides (a product, correctly rounded in
/// WGSL and Rust alike; a quotient need not be in WGSL).
pub const INV_255: f32 = 1.0 / 255.0;

/// The RGB of a packed colour, as the compositor's shader decodes it.
pub fn unpack(c: u32) -> [f32; 3] {
    [0, 8, 16].map(|s| ((c >> s) & 0xff) as f32 * INV_255)
}

/// The 8-bit channels of a packed colour (the PLY's `red`, `green`, `blue`).
pub fn bytes(c: u32) -> [u8; 3] {
    [c as u8, (c >> 8) as u8, (c >> 16) as u8]
}

/// The scene's palette: one packed colour per emitter.
pub fn palette(scene: &Scene) -> Vec<u32> {
    (0..scene.emitters.len()).map(|e| pack(scene.emitter_color(e))).collect()
}

// ---- CPU twin ----

/// Twin of `emit_color.wgsl` over one marker range: buffers in binding order.
pub fn emit_color(frame: &FrameParams, rp: &RangeParams, palette: &[u32], colors: &mut [u32]) {
    for t in 0..frame.emit_count() {
        let Some((slot, g)) = frame.emission(t) else { break };
        let em = frame.emit[slot];
        if g < rp.first || g >= rp.first + rp.len {
            continue;
        }
        colors[(g - rp.first) as usize] = palette[em.z as usize];
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/color/emit_color.wgsl`: one thread per marker emitted this frame.
    pub struct EmitColorBinds("color/emit_color.wgsl", "wisp.emit_color", WORKGROUP) {
        frame, rp, palette, colors
    }
}

pub const KERNELS: &[Kernel] = &[EmitColorBinds::KERNEL];

/// The colour pipeline (built once per device, only for coloured scenes).
#[derive(Debug)]
pub struct Pipelines {
    pub emit_color: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            emit_color: EmitColorBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// Per marker range, the bind group of `emit_color.wgsl`.
#[derive(Debug)]
pub struct ColorGpu {
    ranges: Vec<wgpu::BindGroup>,
}

impl ColorGpu {
    /// Over `core.marker_color` (present in coloured scenes).
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, scene: &Scene) -> Result<Option<Self>> {
        let Some(colors) = &core.marker_color else {
            return Ok(None);
        };
        let palette = crate::twin::upload(ctx, "markers.palette", &palette(scene))?;
        let ranges = core
            .ranges
            .iter()
            .map(|r| {
                EmitColorBinds {
                    frame: whole(&core.frame_u),
                    rp: whole(&r.uniform),
                    palette: whole(&palette),
                    colors: r.of(colors),
                }
                .bind(ctx, &p.emit_color)
            })
            .collect();
        Ok(Some(ColorGpu { ranges }))
    }

    pub fn record(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder, fp: &FrameParams) {
        for bg in &self.ranges {
            EmitColorBinds::KERNEL.dispatch(enc, &p.emit_color, bg, fp.emit_count() as usize);
        }
    }
}

/// The CPU executor's colouring: the twin over all markers as one range.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let all = s.all_markers();
    if let Some(c) = &mut s.marker_color {
        emit_color(fp, &all, &c.palette, &mut c.colors);
    }
}

/// The CPU executor's colour state: the palette and one colour per marker slot.
#[derive(Debug)]
pub struct ColorCpu {
    pub palette: Vec<u32>,
    /// 0 where not yet emitted.
    pub colors: Vec<u32>,
}

impl ColorCpu {
    /// For a coloured scene; None otherwise.
    pub fn new(scene: &Scene, markers: usize) -> Result<Option<Self>> {
        if !scene.colored() {
            return Ok(None);
        }
        Ok(Some(ColorCpu {
            palette: palette(scene),
            colors: crate::host::try_vec("markers.color", markers, 0u32)?,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_is_pack4x8unorm_and_decodes_as_k_over_255() {
        assert_eq!(pack([1.0, 0.0, 0.5]), 0xff80_00ff);
        assert_eq!(bytes(pack([0.2, 0.4, 0.6])), [51, 102, 153]);
        // The WGSL literal of INV_255 is this f32 (the shader test holds the text to it).
        assert_eq!(INV_255.to_bits(), 0x3b80_8081);
        for k in 0..=255u32 {
            let c = k | (255 - k) << 8 | 0xff00_0000;
            let [r, g, b] = unpack(c);
            assert!((r - k as f32 / 255.0).abs() <= f32::EPSILON, "{k}");
            assert_eq!(pack([r, g, b]), c, "{k}: round trip");
        }
    }
}
