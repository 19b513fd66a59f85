//! Stages **forces** and **curl noise** (`[[force]]` only): wind, buoyancy and
//! curl noise, each in an optional region and with a keyframed strength m.
//!
//! *Forces* (before the attraction, one thread per control particle), for
//! each force in the order listed, with w(c) the region's weight at the
//! particle (1 inside, 3s² − 2s³ over the falloff, s = 1 − distance/falloff):
//! - wind: v ← u_w + (v − u_w)·e^(−k·w·m·dt) (exact relaxation, any k);
//! - buoyancy: v ← v + a·(w·m·dt);
//! - curl noise: c ← c + u_n(c)·dt, the flow carrying the particle (not
//!   momentum: the noise is a velocity field, so it does not accumulate).
//!
//! The attraction then adds its pull and damping (see `attraction`); the
//! control velocity field spreads v to the markers.
//!
//! *Curl noise* (after the vortices, one thread per cell): the grid the
//! markers move on, u = u_c (+ u_v) + u_n at each cell centre, so the markers
//! are carried by the same divergence-free flow as the control particles.
//!
//! The flow is u_n = ∇ × (w·Ψ) = w·∇ × Ψ + ∇w × Ψ (so a region with a falloff
//! keeps it divergence-free), with Ψ = P·ψ(x/scale): three gradient-noise
//! fields ψ_j (Perlin's, quintic fade) whose lattice gradients come from the
//! counter-based hash of (seed, pattern k, component, lattice point), with
//! their derivatives taken analytically. Patterns k and k + 1 are blended by
//! b = fade(τ), τ = frame·dt·speed − k; P = m·amplitude·scale / (C·√((1−b)² + b²))
//! makes the RMS speed `amplitude` at every moment (C: the RMS of the curl of
//! one unit pattern, [`CURL_RMS`]).
//!
//! Kernels `wgsl/forces/{control_forces,noise_field}.wgsl` (shared code in
//! `wgsl/shared/forces.wgsl`); twins [`control_forces`], [`noise_field`]; host
//! [`ForcesGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::grid::floor3;
use crate::kernel::{kernel, Kernel};
use crate::prims::WORKGROUP;
use crate::rng::{hash, mix, stage};
use crate::scene::{Force, ForceKind, RegionShape, Scene, MAX_FORCES};
use crate::sim::core::Core;
use crate::sim::params::{FrameParams, SimParams};
use crate::sim::shared::v3;
use glam::{IVec3, UVec3, UVec4, Vec3, Vec4};

/// WGSL `FORCE_WIND`.
pub const FORCE_WIND: u32 = 0;
/// WGSL `FORCE_BUOYANCY`.
pub const FORCE_BUOYANCY: u32 = 1;
/// WGSL `FORCE_CURL`.
pub const FORCE_CURL: u32 = 2;
/// WGSL `REGION_*`: everywhere, a box, a ball.
pub const REGION_NONE: u32 = 0;
pub const REGION_BOX: u32 = 1;
pub const REGION_SPHERE: u32 = 2;

/// The RMS of |∇ × ψ| for one unit pattern (ψ's three components of unit
/// lattice spacing): measured over 2²⁰ points of several seeds (the test
/// `curl_noise_rms_is_the_amplitude` holds the field to it).
pub const CURL_RMS: f32 = 1.221;

/// Mirrors WGSL `struct Force` (wgsl/shared/forces.wgsl).
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct ForceGpu {
    /// (kind, region shape, index of the force, 0).
    pub kind: UVec4,
    /// Wind: its velocity; buoyancy: its acceleration; curl noise:
    /// (amplitude, scale, speed, 1 / scale).
    pub vector: Vec4,
    /// The region's centre, and its falloff (w).
    pub center: Vec4,
    /// The region's half extents (box) or radius (x, ball), and 1 / falloff
    /// (w; 0 for a hard edge).
    pub size: Vec4,
    /// (wind drag k, 0, 0, 0).
    pub extra: Vec4,
}

/// Mirrors WGSL `struct ForceParams`.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct ForceParams {
    /// (forces, curl-noise forces, noise_field accumulates into `dst` (1) or
    /// writes src + noise (0), 0).
    pub count: UVec4,
    pub forces: [ForceGpu; MAX_FORCES],
}

impl ForceParams {
    pub fn from_scene(scene: &Scene) -> Self {
        let mut forces = [ForceGpu::default(); MAX_FORCES];
        for (i, (f, g)) in scene.forces.iter().zip(forces.iter_mut()).enumerate() {
            *g = force_gpu(f, i as u32);
        }
        let curls = scene.forces.iter().filter(|f| f.kind == ForceKind::CurlNoise).count();
        ForceParams {
            count: UVec4::new(
                scene.forces.len() as u32,
                curls as u32,
                scene.turbulence.is_some() as u32,
                0,
            ),
            forces,
        }
    }
}

fn force_gpu(f: &Force, index: u32) -> ForceGpu {
    let (kind, vector, drag) = match f.kind {
        ForceKind::Wind => (
            FORCE_WIND,
            Vec3::from_array(f.velocity.unwrap_or_default()).extend(0.0),
            f.drag_or_default(),
        ),
        ForceKind::Buoyancy => (
            FORCE_BUOYANCY,
            Vec3::from_array(f.acceleration.unwrap_or_default()).extend(0.0),
            0.0,
        ),
        ForceKind::CurlNoise => {
            let s = f.scale_or_default();
            (
                FORCE_CURL,
                Vec4::new(f.amplitude_or_default(), s, f.speed_or_default(), 1.0 / s),
                0.0,
            )
        }
    };
    let (region, center, size) = match &f.region {
        None => (REGION_NONE, Vec4::ZERO, Vec4::ZERO),
        Some(r) => {
            let inv = if r.falloff > 0.0 { 1.0 / r.falloff } else { 0.0 };
            let c = Vec3::from_array(r.center).extend(r.falloff);
            match r.shape {
                RegionShape::Box => (
                    REGION_BOX,
                    c,
                    (Vec3::from_array(r.size.unwrap_or([1.0; 3])) * 0.5).extend(inv),
                ),
                RegionShape::Sphere => (REGION_SPHERE, c, Vec4::new(r.radius.unwrap_or(1.0), 0.0, 0.0, inv)),
            }
        }
    };
    ForceGpu {
        kind: UVec4::new(kind, region, index, 0),
        vector,
        center,
        size,
        extra: Vec4::new(drag, 0.0, 0.0, 0.0),
    }
}

/// Quintic fade 6t⁵ − 15t⁴ + 10t³.
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Each force's frame values ([`FrameParams::forces`], `force_slices`):
/// (strength multiplier m, blend b, potential factor P, 0) and pattern k.
pub fn frame_forces(scene: &Scene, frame: u32) -> ([Vec4; MAX_FORCES], [UVec4; 4]) {
    let mut v = [Vec4::ZERO; MAX_FORCES];
    let mut k = [UVec4::ZERO; 4];
    for (i, f) in scene.forces.iter().enumerate() {
        let m = f.strength_at(frame);
        let (b, p, slice) = match f.kind {
            ForceKind::CurlNoise => {
                let t = frame as f64 * scene.dt as f64 * f.speed_or_default() as f64;
                let slice = t.floor();
                let b = fade(t - slice);
                let norm = ((1.0 - b) * (1.0 - b) + b * b).sqrt();
                let p = m as f64 * f.amplitude_or_default() as f64 * f.scale_or_default() as f64
                    / (CURL_RMS as f64 * norm);
                (b as f32, p as f32, slice as u32)
            }
            _ => (0.0, 0.0, 0),
        };
        v[i] = Vec4::new(m, b, p, 0.0);
        k[i / 4][i % 4] = slice;
    }
    (v, k)
}

// ---- CPU twins ----

/// WGSL `lattice_gradient`: the gradient at lattice point `c` of component
/// `comp` of pattern `slice`, each coordinate (byte + ½)/128 − 1 (exact in f32).
fn lattice_gradient(seed: u32, slice: u32, comp: u32, c: IVec3) -> Vec3 {
    let key = mix(c.x as u32 ^ mix(c.y as u32 ^ mix(c.z as u32)));
    let h = hash(seed, slice, stage::CURL_NOISE + comp, key);
    let b = UVec3::new(h & 255, (h >> 8) & 255, (h >> 16) & 255).as_vec3();
    b * (1.0 / 128.0) - Vec3::splat(127.5 / 128.0)
}

/// WGSL `gradient_noise`: Perlin gradient noise and its analytic gradient at `p`.
pub fn gradient_noise(seed: u32, slice: u32, comp: u32, p: Vec3) -> (f32, Vec3) {
    let i = floor3(p);
    let f = p - i;
    let ic = i.as_ivec3();
    let u = f * f * f * (f * (f * 6.0 - Vec3::splat(15.0)) + Vec3::splat(10.0));
    let du = 30.0 * f * f * (f * (f - Vec3::splat(2.0)) + Vec3::ONE);
    let mut n = 0.0f32;
    let mut g = Vec3::ZERO;
    for corner in 0..8u32 {
        let o = UVec3::new(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
        let gr = lattice_gradient(seed, slice, comp, ic + o.as_ivec3());
        let d = f - o.as_vec3();
        let v = gr.x * d.x + gr.y * d.y + gr.z * d.z;
        let wx = if o.x == 1 { u.x } else { 1.0 - u.x };
        let wy = if o.y == 1 { u.y } else { 1.0 - u.y };
        let wz = if o.z == 1 { u.z } else { 1.0 - u.z };
        let dx = if o.x == 1 { du.x } else { -du.x };
        let dy = if o.y == 1 { du.y } else { -du.y };
        let dz = if o.z == 1 { du.z } else { -du.z };
        let w = wx * wy * wz;
        n += w * v;
        g += w * gr + v * Vec3::new(dx * wy * wz, wx * dy * wz, wx * wy * dz);
    }
    (n, g)
}

/// WGSL `region_weight`: the region's weight at `x` and its gradient.
pub fn region_weight(f: &ForceGpu, x: Vec3) -> (f32, Vec3) {
    let d = x - f.center.truncate();
    let (sdf, grad) = match f.kind.y {
        REGION_BOX => {
            let q = d.abs() - f.size.truncate();
            let out = q.max(Vec3::ZERO);
            let l = out.length();
            let sdf = l + q.max_element().min(0.0);
            // Outside (where the gradient is used) out is non-zero.
            let g = if l > 0.0 { d.signum() * out / l } else { Vec3::ZERO };
            (sdf, g)
        }
        REGION_SPHERE => {
            let l = d.length();
            (l - f.size.x, if l > 0.0 { d / l } else { Vec3::ZERO })
        }
        _ => return (1.0, Vec3::ZERO),
    };
    if sdf <= 0.0 {
        return (1.0, Vec3::ZERO);
    }
    let s = 1.0 - sdf * f.size.w;
    if s <= 0.0 {
        return (0.0, Vec3::ZERO);
    }
    // 3s² − 2s³, and its derivative along the distance, −6s(1 − s)/falloff.
    let w = s * s * (3.0 - 2.0 * s);
    (w, grad * (-6.0 * s * (1.0 - s) * f.size.w))
}

/// WGSL `curl_velocity`: force `f`'s curl-noise flow at `x` on frame `fp`.
pub fn curl_velocity(sim: &SimParams, fp: &FrameParams, f: &ForceGpu, x: Vec3) -> Vec3 {
    let i = f.kind.z as usize;
    let fv = fp.forces[i];
    let (b, p) = (fv.y, fv.z);
    let slice = fp.force_slices[i / 4][i % 4];
    let inv = f.vector.w;
    let xi = x * inv;
    let mut psi = [0.0f32; 3];
    let mut grad = [Vec3::ZERO; 3];
    for (j, (psi, grad)) in psi.iter_mut().zip(grad.iter_mut()).enumerate() {
        let comp = f.kind.z * 3 + j as u32;
        let (mut n, mut g) = gradient_noise(sim.seed, slice, comp, xi);
        if b != 0.0 {
            let (n1, g1) = gradient_noise(sim.seed, slice.wrapping_add(1), comp, xi);
            n += (n1 - n) * b;
            g += (g1 - g) * b;
        }
        *psi = n * p;
        *grad = g * (p * inv);
    }
    let curl = Vec3::new(
        grad[2].y - grad[1].z,
        grad[0].z - grad[2].x,
        grad[1].x - grad[0].y,
    );
    let (w, gw) = region_weight(f, x);
    w * curl + gw.cross(Vec3::from_array(psi))
}

/// One control particle of [`control_forces`]: the kernel's thread.
fn control_one(sim: &SimParams, fp: &FrameParams, forces: &ForceParams, pos: &mut Vec4, vel: &mut Vec4) {
    let c = v3(*pos);
    let mut v = v3(*vel);
    let mut flow = Vec3::ZERO;
    for k in 0..fp.n_forces as usize {
        let m = fp.forces[k].x;
        if m == 0.0 {
            continue;
        }
        let f = &forces.forces[k];
        match f.kind.x {
            FORCE_WIND => {
                let w = region_weight(f, c).0 * m;
                let keep = (-f.extra.x * w * sim.dt).exp();
                let u = f.vector.truncate();
                v = u + (v - u) * keep;
            }
            FORCE_BUOYANCY => {
                let w = region_weight(f, c).0 * m;
                v += f.vector.truncate() * (w * sim.dt);
            }
            _ => flow += curl_velocity(sim, fp, f, c),
        }
    }
    *vel = v.extend(0.0);
    *pos = (c + flow * sim.dt).extend(0.0);
}

/// Twin of `control_forces.wgsl`.
pub fn control_forces(
    sim: &SimParams,
    fp: &FrameParams,
    forces: &ForceParams,
    counters: &[u32],
    ctrl_pos: &mut [Vec4],
    ctrl_vel: &mut [Vec4],
) {
    for i in 0..counters[0] as usize {
        control_one(sim, fp, forces, &mut ctrl_pos[i], &mut ctrl_vel[i]);
    }
}

/// One cell of [`noise_field`]: the kernel's thread.
fn noise_one(sim: &SimParams, fp: &FrameParams, forces: &ForceParams, cell: usize, base: Vec3) -> Vec4 {
    let g = sim.grid();
    let x = g.cell_centre(g.coord(cell));
    let mut u = Vec3::ZERO;
    for k in 0..fp.n_forces as usize {
        let f = &forces.forces[k];
        if f.kind.x == FORCE_CURL && fp.forces[k].x != 0.0 {
            u += curl_velocity(sim, fp, f, x);
        }
    }
    (base + u).extend(0.0)
}

/// Twin of `noise_field.wgsl`: `dst` = `src` + u_n, or `dst` += u_n when the
/// forces accumulate (with turbulence, `dst` already holds u_c + u_v).
pub fn noise_field(sim: &SimParams, fp: &FrameParams, forces: &ForceParams, src: &[Vec4], dst: &mut [Vec4]) {
    for i in 0..sim.grid.n_cells as usize {
        let base = if forces.count.z != 0 { v3(dst[i]) } else { v3(src[i]) };
        dst[i] = noise_one(sim, fp, forces, i, base);
    }
}

/// [`control_forces`] and [`noise_field`] on every core (the same bits:
/// every particle and cell is independent).
fn control_forces_par(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams, forces: &ForceParams) {
    use rayon::prelude::*;
    let n = s.counters[0] as usize;
    let sim = s.sim;
    s.control_pos[..n]
        .par_iter_mut()
        .zip(s.control_vel[..n].par_iter_mut())
        .for_each(|(p, v)| control_one(&sim, fp, forces, p, v));
}

/// The forces' state on the CPU (scenes with `[[force]]` only).
#[derive(Debug)]
pub struct ForcesCpu {
    pub params: ForceParams,
    /// The grid the markers move on when there is curl noise and no
    /// turbulence (u_c + u_n); with turbulence the vortex layer's combined grid.
    pub flow: Option<Vec<Vec4>>,
}

impl ForcesCpu {
    pub fn new(scene: &Scene, sim: &SimParams) -> Self {
        let curl = scene.forces.iter().any(|f| f.kind == ForceKind::CurlNoise);
        ForcesCpu {
            params: ForceParams::from_scene(scene),
            flow: (curl && scene.turbulence.is_none()).then(|| vec![Vec4::ZERO; sim.grid.n_cells as usize]),
        }
    }
}

/// The CPU executor's forces stage.
pub fn run_cpu_forces(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let Some(f) = s.forces.as_ref() else { return };
    let params = f.params;
    if s.parallel {
        control_forces_par(s, fp, &params);
    } else {
        let sim = s.sim;
        control_forces(&sim, fp, &params, &s.counters, &mut s.control_pos, &mut s.control_vel);
    }
}

/// The CPU executor's curl-noise stage.
pub fn run_cpu_noise(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    use rayon::prelude::*;
    let sim = s.sim;
    let Some(f) = s.forces.as_mut() else { return };
    let params = f.params;
    let (src, dst): (&[Vec4], &mut [Vec4]) = match (f.flow.as_mut(), s.vortex.as_mut()) {
        (Some(flow), _) => (&s.velocity, flow),
        (None, Some(v)) => (&[], &mut v.combined),
        (None, None) => return,
    };
    if s.parallel {
        let acc = params.count.z != 0;
        dst.par_iter_mut().enumerate().for_each(|(i, d)| {
            let base = if acc { v3(*d) } else { v3(src[i]) };
            *d = noise_one(&sim, fp, &params, i, base);
        });
    } else {
        noise_field(&sim, fp, &params, src, dst);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/forces/control_forces.wgsl`: one thread per control particle.
    pub struct ControlForcesBinds("forces/control_forces.wgsl", "wisp.control_forces", WORKGROUP) {
        sim, frame, forces, counters, ctrl_pos, ctrl_vel
    }
}

kernel! {
    /// `wgsl/forces/noise_field.wgsl`: one thread per grid cell.
    pub struct NoiseFieldBinds("forces/noise_field.wgsl", "wisp.noise_field", WORKGROUP) {
        sim, frame, forces, src, dst
    }
}

pub const KERNELS: &[Kernel] = &[ControlForcesBinds::KERNEL, NoiseFieldBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub control: wgpu::ComputePipeline,
    pub noise: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            control: ControlForcesBinds::KERNEL.pipeline(ctx)?,
            noise: NoiseFieldBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The forces' uniform and the two kernels' bind groups.
#[derive(Debug)]
pub struct ForcesGpu {
    control: wgpu::BindGroup,
    noise: Option<wgpu::BindGroup>,
    n: u32,
    cells: u32,
}

impl ForcesGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, core: &Core, scene: &Scene) -> Self {
        let params = ForceParams::from_scene(scene);
        let u = ctx.uniform("wisp.forces", &params);
        let control = ControlForcesBinds {
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            forces: whole(&u),
            counters: whole(&core.counters),
            ctrl_pos: whole(&core.control_pos),
            ctrl_vel: whole(&core.control_vel),
        }
        .bind(ctx, &p.control);
        // With curl noise, `advect_velocity` is a grid of its own (see Core::new).
        let noise = (params.count.y > 0).then(|| {
            NoiseFieldBinds {
                sim: whole(&core.sim_u),
                frame: whole(&core.frame_u),
                forces: whole(&u),
                src: whole(&core.velocity),
                dst: whole(&core.advect_velocity),
            }
            .bind(ctx, &p.noise)
        });
        ForcesGpu {
            control,
            noise,
            n: core.sim.n_controls,
            cells: core.sim.grid.n_cells,
        }
    }

    /// The forces on the control particles.
    pub fn record_control(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        ControlForcesBinds::KERNEL.dispatch(enc, &p.control, &self.control, self.n as usize);
    }

    /// The curl-noise flow onto the grid the markers move on.
    pub fn record_noise(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        if let Some(bg) = &self.noise {
            NoiseFieldBinds::KERNEL.dispatch(enc, &p.noise, bg, self.cells as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The curl of each noise field evaluated by central differences of its
    /// analytic value agrees with the analytic gradient: the derivative is right.
    #[test]
    fn noise_gradient_is_the_derivative_of_the_noise() {
        let mut s = crate::rng::Stream::new(3, stage::TEST);
        let h = 1e-3f32;
        let mut worst = 0.0f32;
        for _ in 0..2000 {
            let p = Vec3::new(s.range(-5.0, 5.0), s.range(-5.0, 5.0), s.range(-5.0, 5.0));
            let (_, g) = gradient_noise(9, 4, 1, p);
            let fd = Vec3::new(
                gradient_noise(9, 4, 1, p + Vec3::X * h).0 - gradient_noise(9, 4, 1, p - Vec3::X * h).0,
                gradient_noise(9, 4, 1, p + Vec3::Y * h).0 - gradient_noise(9, 4, 1, p - Vec3::Y * h).0,
                gradient_noise(9, 4, 1, p + Vec3::Z * h).0 - gradient_noise(9, 4, 1, p - Vec3::Z * h).0,
            ) / (2.0 * h);
            worst = worst.max((fd - g).length());
        }
        assert!(worst < 2e-3, "analytic and numeric gradients differ by {worst}");
    }
}

#[cfg(test)]
mod field_tests {
    use super::*;
    use crate::scene::Scene;
    use std::path::Path;

    /// A scene with one curl-noise force (and `extra` keys in it).
    pub(crate) fn noise_scene(extra: &str) -> Scene {
        let text = format!(
            "frames = 40\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\ncells = 32\n\
             [[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 2000\n\
             [control]\ncount = 100\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n\
             [[force]]\nkind = \"curl_noise\"\namplitude = 0.5\nscale = 0.3\nspeed = 1.0\n{extra}\n"
        );
        Scene::parse(&text, Path::new("noise.toml")).unwrap()
    }

    /// The field's speed at random points, its RMS over them.
    fn rms(scene: &Scene, frame: u32, n: usize) -> f64 {
        let sim = SimParams::from_scene(scene);
        let fp = FrameParams::from_scene(scene, frame);
        let fg = ForceParams::from_scene(scene);
        let mut s = crate::rng::Stream::new(5, stage::TEST);
        let mut acc = 0.0f64;
        for _ in 0..n {
            let x = Vec3::new(s.range(-1.0, 1.0), s.range(-1.0, 1.0), s.range(-1.0, 1.0));
            acc += curl_velocity(&sim, &fp, &fg.forces[0], x).length_squared() as f64;
        }
        (acc / n as f64).sqrt()
    }

    #[test]
    fn curl_noise_rms_is_the_amplitude() {
        // Frames at blend 0, ½ (30 fps, speed 1: frame 15) and between, three seeds.
        for seed in [1, 2, 3] {
            let mut sc = noise_scene("");
            sc.seed = seed;
            for frame in [0, 15, 7] {
                let r = rms(&sc, frame, 50_000);
                assert!((r - 0.5).abs() < 0.03, "seed {seed}, frame {frame}: RMS {r}, amplitude 0.5");
            }
        }
        // The strength keyframes scale it; a zero strength stops it.
        let sc = noise_scene("[[force.keyframe]]\nframe = 0\nstrength = 0.0\n[[force.keyframe]]\nframe = 10\nstrength = 2.0\n");
        assert_eq!(rms(&sc, 0, 1000), 0.0);
        let r = rms(&sc, 30, 50_000);
        assert!((r - 1.0).abs() < 0.06, "strength 2: RMS {r}");
    }

    /// Central differences of the analytic field: its divergence is nothing
    /// beside its derivatives' size (amplitude / scale), inside and across a
    /// region's falloff.
    #[test]
    fn curl_noise_is_divergence_free() {
        let region = "[force.region]\nshape = \"sphere\"\ncenter = [0.1, 0.0, 0.0]\nradius = 0.3\nfalloff = 0.4\n";
        for extra in ["", region] {
            let sc = noise_scene(extra);
            let sim = SimParams::from_scene(&sc);
            let fp = FrameParams::from_scene(&sc, 7);
            let fg = ForceParams::from_scene(&sc);
            let u = |x: Vec3| curl_velocity(&sim, &fp, &fg.forces[0], x);
            let h = 1e-3f32;
            let mut s = crate::rng::Stream::new(8, stage::TEST);
            let (mut div, mut grad) = (0.0f64, 0.0f64);
            for _ in 0..20_000 {
                let x = Vec3::new(s.range(-0.8, 0.8), s.range(-0.8, 0.8), s.range(-0.8, 0.8));
                let d = [Vec3::X, Vec3::Y, Vec3::Z].map(|e| (u(x + e * h) - u(x - e * h)) / (2.0 * h));
                div += (d[0].x + d[1].y + d[2].z).abs() as f64;
                grad += d.iter().map(|g| g.length() as f64).sum::<f64>();
            }
            let rel = div / grad;
            assert!(rel < 2e-3, "{extra:?}: mean |div u| / mean |grad u| = {rel}");
        }
    }
}
