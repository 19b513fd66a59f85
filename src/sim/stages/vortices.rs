//! Stage **vortices** (paper §5; scenes with `[turbulence]` only), after the
//! control velocity and before advection: spawning (§5.5: darts where marker
//! density is above a threshold and turbulent energy below one, appended by a
//! scan), the vortex splat onto the grid (§5.2: u(x) = (ω × (x − x_i))·ξ with
//! ξ(s) = (1 − s)², in integer fixed point with atomic i32 sums, so the grid
//! equals the twin's bit for bit), combining u = u_c + u_v, particle strength
//! exchange (§5.3, Jacobi form over binned neighbours) and spinning (§5.4:
//! ω ← ω + dt·J(u)·ω, rescaled to its old magnitude). The vortices are
//! advected by the `advect` stage and removed by `vortex_removal`.
//!
//! Kernels `wgsl/vortices/{vortex_spawn,vortex_commit,vortex_splat,combine,vortex_pse,vortex_spin}.wgsl`,
//! the scan, binning and `count_add` primitives; twins [`vortex_spawn`],
//! [`vortex_commit`], [`vortex_splat`], [`combine`], [`vortex_pse`],
//! [`vortex_spin`], and [`direct_velocity`] (a grid-free f64 reference); CPU
//! state [`VortexCpu`]; host [`VortexGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::grid::{Grid, GridGpu};
use crate::kernel::{kernel, Kernel};
use crate::prims::binning::{self, BinPlan};
use crate::prims::count::{self, count_add, CountParams};
use crate::prims::scan::{exclusive_scan, ScanPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::rng::{hash, next, u01};
use crate::scene::{Scene, Turbulence};
use crate::sim::core::Core;
use crate::sim::params::{grid_from, FrameParams, SimParams};
use crate::sim::shared::{below, sample_vec};
use crate::twin;
use glam::{DVec3, IVec3, UVec3, Vec3, Vec4};

/// Fixed-point units per cell of vortex positions and radii (WGSL `VQ`).
pub const VQ: f32 = 256.0;
pub const MAX_SIGMA_Q: u32 = 2047;
/// Largest per-component velocity one vortex adds, over |ω| σ: max of
/// √s (1 − s)² on [0, 1] (at s = 1/5), rounded up.
pub const KERNEL_PEAK: f64 = 0.2863;

/// Mirrors WGSL `struct VortexParams` (wgsl/shared/vortex.wgsl).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct VortexParams {
    pub bins: GridGpu,
    pub capacity: u32,
    pub spawn_darts: u32,
    pub vel_bits: u32,
    pub spinning: u32,
    pub radius: f32,
    pub radius_spread: f32,
    pub magnitude: f32,
    pub magnitude_spread: f32,
    pub max_magnitude: f32,
    pub spawn_density: f32,
    pub spawn_energy: f32,
    pub remove_density: f32,
    pub remove_magnitude: f32,
    pub pse_strength: f32,
    pub pse_distance: f32,
    pub inv_vel_scale: f32,
}

/// The fixed-point scale of the vortex velocity grid: the largest 2^bits (per
/// cell) at which `capacity` vortices of |ω| ≤ √3·max_magnitude (the integer
/// clamp is per component) and σ ≤ max_sigma_cells cannot overflow an i32
/// component: capacity · 0.2863 · √3·ω_max · σ_cells · 2^bits < 2^31.
pub fn vel_bits(capacity: u32, max_magnitude: f32, max_sigma_cells: f32) -> u32 {
    let per = KERNEL_PEAK * 3f64.sqrt() * max_magnitude.max(1e-6) as f64 * max_sigma_cells.max(1.0 / VQ) as f64;
    let bound = (capacity.max(1) as f64 * per).max(1e-12);
    let bits = ((i32::MAX as f64) / bound).log2().floor();
    bits.clamp(0.0, 35.0) as u32
}

/// The largest velocity bits at which the scene's vortices cannot overflow a
/// cell ([`vel_bits`] for its capacity, clamp and largest radius in cells):
/// the default, and the most `turbulence.velocity_bits` may ask for.
pub fn safe_vel_bits(grid: &Grid, t: &Turbulence) -> u32 {
    let sigma_cells = (t.radius * (1.0 + t.radius_spread) * grid.inv_cell()).min(MAX_SIGMA_Q as f32 / VQ);
    vel_bits(t.capacity, t.max_magnitude, sigma_cells)
}

impl VortexParams {
    pub fn from_scene(scene: &Scene, t: &Turbulence) -> Self {
        let grid = scene.grid();
        let bins = crate::sim::params::bin_grid(&grid, t.pse_distance);
        // A scene may ask for a coarser velocity (the accuracy report's knob).
        let bits = t.velocity_bits.unwrap_or_else(|| safe_vel_bits(&grid, t));
        VortexParams {
            bins: bins.gpu(),
            capacity: t.capacity,
            spawn_darts: t.spawn_darts,
            vel_bits: bits,
            spinning: t.spinning as u32,
            radius: t.radius,
            radius_spread: t.radius_spread,
            magnitude: t.magnitude,
            magnitude_spread: t.magnitude_spread,
            max_magnitude: t.max_magnitude,
            spawn_density: t.spawn_density,
            spawn_energy: t.spawn_energy,
            remove_density: t.remove_density,
            remove_magnitude: t.remove_magnitude,
            pse_strength: t.pse_strength,
            pse_distance: t.pse_distance,
            inv_vel_scale: grid.cell * (0.5f32).powi(bits as i32),
        }
    }

    pub fn bins(&self) -> Grid {
        grid_from(&self.bins)
    }
}

/// WGSL `mul_shift`: (a · b) >> sh, saturating at 2^31 − 1.
pub fn mul_shift(a: u32, b: u32, sh: u32) -> u32 {
    let r = (a as u64 * b as u64) >> sh;
    r.min(i32::MAX as u64) as u32
}

/// WGSL `omega_q`.
pub fn omega_q(vp: &VortexParams, w: Vec3) -> IVec3 {
    let lim = vp.max_magnitude * VQ;
    // WGSL round() rounds halves to even.
    (w * VQ)
        .map(f32::round_ties_even)
        .clamp(Vec3::splat(-lim), Vec3::splat(lim))
        .as_ivec3()
}

/// Twin of `vortex_spawn.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn vortex_spawn(
    sim: &SimParams,
    frame: &FrameParams,
    vp: &VortexParams,
    marker_density: &[f32],
    energy: &[f32],
    counters: &[u32],
    flags: &mut [u32],
    dart_pos: &mut [Vec4],
    dart_omega: &mut [Vec4],
) {
    let g = sim.grid();
    for k in 0..vp.spawn_darts {
        let h = hash(sim.seed, frame.frame, 6, k);
        let f = UVec3::new(
            below(next(h, 0), g.dims.x),
            below(next(h, 1), g.dims.y),
            below(next(h, 2), g.dims.z),
        );
        let c = g.index(f);
        let accept = counters[1] < vp.capacity && marker_density[c] > vp.spawn_density && energy[c] < vp.spawn_energy;
        flags[k as usize] = accept as u32;
        let u = Vec3::new(u01(next(h, 3)), u01(next(h, 4)), u01(next(h, 5)));
        let z = 2.0 * u01(next(h, 6)) - 1.0;
        // TAU as f32 is the value WGSL reads for 6.2831853.
        let phi = std::f32::consts::TAU * u01(next(h, 7));
        let s = (1.0 - z * z).max(0.0).sqrt();
        let dir = Vec3::new(s * phi.cos(), s * phi.sin(), z);
        let mag = vp.magnitude * (1.0 + vp.magnitude_spread * (2.0 * u01(next(h, 8)) - 1.0));
        let sigma = vp.radius * (1.0 + vp.radius_spread * (2.0 * u01(next(h, 9)) - 1.0));
        dart_pos[k as usize] = (g.origin + (f.as_vec3() + u) * g.cell).extend(0.0);
        dart_omega[k as usize] = (dir * mag).extend(sigma);
    }
}

/// Twin of `vortex_commit.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn vortex_commit(
    vp: &VortexParams,
    flags: &[u32],
    offsets: &[u32],
    dart_pos: &[Vec4],
    dart_omega: &[Vec4],
    counters: &[u32],
    vpos: &mut [Vec4],
    vomega: &mut [Vec4],
    vprev: &mut [Vec4],
) {
    for k in 0..vp.spawn_darts as usize {
        if flags[k] == 0 {
            continue;
        }
        let slot = (counters[1] + offsets[k]) as usize;
        if slot >= vp.capacity as usize {
            continue;
        }
        vpos[slot] = dart_pos[k];
        vomega[slot] = dart_omega[k];
        vprev[slot] = Vec4::ZERO;
    }
}

/// Twin of `vortex_splat.wgsl`: `vgrid` is 3 i32 per cell (the caller zeroes it).
pub fn vortex_splat(
    sim: &SimParams,
    vp: &VortexParams,
    counters: &mut [u32],
    vpos: &[Vec4],
    vomega: &[Vec4],
    vgrid: &mut [i32],
) {
    let g = sim.grid();
    let n = counters[1].min(vp.capacity) as usize;
    let sh = 36 - vp.vel_bits;
    let dims = g.dims.as_ivec3();
    for i in 0..n {
        let p = vpos[i].truncate();
        let w = vomega[i];
        if !p.is_finite() || !w.is_finite() {
            continue;
        }
        let u = (p - g.origin) * (VQ * g.inv_cell());
        if u.cmplt(Vec3::splat(-1_048_576.0)).any() || u.cmpgt(Vec3::splat(1_048_576.0)).any() {
            continue;
        }
        let qp = u.floor().as_ivec3();
        let sq = ((w.w * (VQ * g.inv_cell())).floor().max(0.0) as u32).min(MAX_SIGMA_Q);
        if sq == 0 {
            continue;
        }
        let s2 = sq * sq;
        let inv = u32::MAX / s2;
        let wq = omega_q(vp, w.truncate());
        let half = 128;
        let lo = ((qp - IVec3::splat(sq as i32) - IVec3::splat(half)) >> 8i32).max(IVec3::ZERO);
        let hi = (((qp + IVec3::splat(sq as i32) - IVec3::splat(half)) >> 8i32) + IVec3::ONE).min(dims - IVec3::ONE);
        for cz in lo.z..=hi.z {
            for cy in lo.y..=hi.y {
                for cx in lo.x..=hi.x {
                    let r = IVec3::new(cx, cy, cz) * 256 + IVec3::splat(half) - qp;
                    let d = r.abs().as_uvec3();
                    let r2 = d.x * d.x + d.y * d.y + d.z * d.z;
                    if r2 >= s2 {
                        continue;
                    }
                    let xi1 = ((((s2 - r2) << 10) as u64 * inv as u64) >> 32) as u32;
                    let xi = xi1 * xi1;
                    let cr = IVec3::new(
                        wq.y * r.z - wq.z * r.y,
                        wq.z * r.x - wq.x * r.z,
                        wq.x * r.y - wq.y * r.x,
                    );
                    let c = g.index(UVec3::new(cx as u32, cy as u32, cz as u32));
                    for a in 0..3 {
                        let m = mul_shift(cr[a].unsigned_abs(), xi, sh) as i32;
                        let v = if cr[a] < 0 { -m } else { m };
                        if v == 0 {
                            continue;
                        }
                        let old = vgrid[3 * c + a];
                        vgrid[3 * c + a] = old.wrapping_add(v);
                        if (v > 0 && old > i32::MAX - v) || (v < 0 && old < i32::MIN - v) {
                            counters[2] += 1;
                        }
                    }
                }
            }
        }
    }
}

/// Twin of `combine.wgsl` (workgroup by workgroup, like the kernel's partial sums).
#[allow(clippy::needless_range_loop)]
pub fn combine(
    sim: &SimParams,
    vp: &VortexParams,
    control_velocity: &[Vec4],
    vgrid: &[i32],
    combined: &mut [Vec4],
    energy: &mut [f32],
    partials: &mut [f32],
) {
    let n = sim.grid.n_cells as usize;
    for wg in 0..n.div_ceil(256) {
        let mut acc = 0.0f32;
        for i in wg * 256..((wg + 1) * 256).min(n) {
            let uv =
                Vec3::new(vgrid[3 * i] as f32, vgrid[3 * i + 1] as f32, vgrid[3 * i + 2] as f32) * vp.inv_vel_scale;
            combined[i] = (control_velocity[i].truncate() + uv).extend(0.0);
            let e = 0.5 * uv.dot(uv);
            energy[i] = e;
            acc += e;
        }
        partials[wg] = acc;
    }
}

/// Twin of `vortex_pse.wgsl`.
pub fn vortex_pse(
    vp: &VortexParams,
    counters: &[u32],
    ranges: &[u32],
    order: &[u32],
    vpos: &[Vec4],
    vomega: &[Vec4],
    vomega_out: &mut [Vec4],
) {
    let b = vp.bins();
    let bmax = (b.dims - UVec3::ONE).as_vec3();
    for i in 0..vp.capacity as usize {
        let wi = vomega[i];
        if i >= counters[1] as usize {
            vomega_out[i] = wi;
            continue;
        }
        let p = vpos[i].truncate();
        let bc = ((p - b.origin) * b.inv_cell())
            .floor()
            .clamp(Vec3::ZERO, bmax)
            .as_ivec3();
        let si3 = wi.w * wi.w * wi.w;
        let mut dw = Vec3::ZERO;
        for bi in b.around(bc) {
            for s in ranges[2 * bi]..ranges[2 * bi + 1] {
                let j = order[s as usize] as usize;
                if j == i {
                    continue;
                }
                let wj = vomega[j];
                let d = (1.0 - (vpos[j].truncate() - p).length() / vp.pse_distance).clamp(0.0, 1.0);
                if d > 0.0 {
                    dw += d * (wj.w * wj.w * wj.w * wj.truncate() - si3 * wi.truncate());
                }
            }
        }
        vomega_out[i] = (wi.truncate() + vp.pse_strength * dw).extend(wi.w);
    }
}

/// Twin of `vortex_spin.wgsl`.
pub fn vortex_spin(
    sim: &SimParams,
    vp: &VortexParams,
    counters: &mut [u32],
    combined: &[Vec4],
    vpos: &[Vec4],
    vomega: &mut [Vec4],
) {
    let g = sim.grid();
    let n = counters[1].min(vp.capacity) as usize;
    let su = |p: Vec3| sample_vec(&g, combined, p);
    for i in 0..n {
        let p = vpos[i].truncate();
        let v = vomega[i];
        let mut w = v.truncate();
        let m0 = w.length();
        if vp.spinning != 0 && m0 > 0.0 && p.is_finite() {
            let h = g.cell;
            let jx = (su(p + Vec3::new(h, 0.0, 0.0)) - su(p - Vec3::new(h, 0.0, 0.0))) / (2.0 * h);
            let jy = (su(p + Vec3::new(0.0, h, 0.0)) - su(p - Vec3::new(0.0, h, 0.0))) / (2.0 * h);
            let jz = (su(p + Vec3::new(0.0, 0.0, h)) - su(p - Vec3::new(0.0, 0.0, h))) / (2.0 * h);
            let w1 = w + sim.dt * (jx * w.x + jy * w.y + jz * w.z);
            let m1 = w1.length();
            if m1 > 0.0 && m1.is_finite() {
                w = w1 * (m0 / m1);
            }
        }
        if !w.is_finite() {
            w = Vec3::ZERO;
        }
        let m = w.length();
        if m > vp.max_magnitude {
            w *= vp.max_magnitude / m;
            counters[3] += 1;
        }
        vomega[i] = w.extend(v.w);
    }
}

/// Direct evaluation of the vortex velocity at `x`: the sum over vortices of
/// (ω × (x − x_i)) ξ(|x − x_i|²/σ²), in f64, no grid. (Paper eq. 4 with the
/// compact kernel; vortices as (position, ω, σ).)
pub fn direct_velocity(vortices: &[(Vec3, Vec3, f32)], x: Vec3) -> DVec3 {
    let x = x.as_dvec3();
    let mut u = DVec3::ZERO;
    for &(p, w, s) in vortices {
        let r = x - p.as_dvec3();
        let s2 = (s as f64) * (s as f64);
        if s2 <= 0.0 {
            continue;
        }
        let q = r.length_squared() / s2;
        if q < 1.0 {
            u += w.as_dvec3().cross(r) * (1.0 - q) * (1.0 - q);
        }
    }
    u
}

/// Per-frame vortex statistics from the partials and a readback of ω.
pub fn vortex_stats(counters: &[u32], vomega: &[Vec4], energy_partials: &[f32], cell: f32) -> (u32, f64, f64) {
    let n = counters[1] as usize;
    let mean = if n > 0 {
        vomega[..n].iter().map(|w| w.truncate().length() as f64).sum::<f64>() / n as f64
    } else {
        0.0
    };
    let e: f64 = energy_partials.iter().map(|&x| x as f64).sum::<f64>() * (cell as f64).powi(3);
    (n as u32, mean, e)
}

/// Count parameters for the vortex count (slot 1).
pub fn vortex_count(vp: &VortexParams, add: bool) -> CountParams {
    CountParams {
        slot: 1,
        cap: vp.capacity,
        add: add as u32,
    }
}

/// The vortex layer's state on the CPU (scenes with `[turbulence]` only).
#[derive(Debug)]
pub struct VortexCpu {
    pub vp: VortexParams,
    pub pos: Vec<Vec4>,
    pub omega: Vec<Vec4>,
    pub prev: Vec<Vec4>,
    pub vgrid: Vec<i32>,
    pub energy: Vec<f32>,
    pub combined: Vec<Vec4>,
    pub energy_partials: Vec<f32>,
}

impl VortexCpu {
    pub fn new(sim: &SimParams, vp: VortexParams) -> Self {
        let cap = vp.capacity as usize;
        let cells = sim.grid.n_cells as usize;
        VortexCpu {
            vp,
            pos: vec![Vec4::splat(f32::NAN); cap],
            omega: vec![Vec4::ZERO; cap],
            prev: vec![Vec4::ZERO; cap],
            vgrid: vec![0; cells * 3],
            energy: vec![0.0; cells],
            combined: vec![Vec4::ZERO; cells],
            energy_partials: vec![0.0; cells.div_ceil(256)],
        }
    }

    /// Spawn, splat, combine, exchange, spin (the GPU's [`VortexGpu::record`]).
    pub fn field(
        &mut self,
        sim: &SimParams,
        fp: &FrameParams,
        marker_density: &[f32],
        control_velocity: &[Vec4],
        counters: &mut [u32; 4],
    ) {
        let vp = self.vp;
        counters[2] = 0;
        counters[3] = 0;
        if vp.spawn_darts > 0 {
            let d = vp.spawn_darts as usize;
            let (mut flags, mut dp, mut dw) = (vec![0u32; d], vec![Vec4::ZERO; d], vec![Vec4::ZERO; d]);
            vortex_spawn(
                sim,
                fp,
                &vp,
                marker_density,
                &self.energy,
                counters,
                &mut flags,
                &mut dp,
                &mut dw,
            );
            let mut offsets = flags.clone();
            let total = exclusive_scan(&mut offsets);
            vortex_commit(
                &vp,
                &flags,
                &offsets,
                &dp,
                &dw,
                counters,
                &mut self.pos,
                &mut self.omega,
                &mut self.prev,
            );
            count_add(&vortex_count(&vp, true), &[total], counters);
        }
        self.vgrid.fill(0);
        vortex_splat(sim, &vp, counters, &self.pos, &self.omega, &mut self.vgrid);
        combine(
            sim,
            &vp,
            control_velocity,
            &self.vgrid,
            &mut self.combined,
            &mut self.energy,
            &mut self.energy_partials,
        );
        let bins = binning::bin(&vp.bins(), &self.pos);
        let mut out = self.omega.clone();
        vortex_pse(
            &vp,
            counters,
            &bins.ranges,
            &bins.order,
            &self.pos,
            &self.omega,
            &mut out,
        );
        self.omega = out;
        vortex_spin(sim, &vp, counters, &self.combined, &self.pos, &mut self.omega);
    }
}

/// The CPU executor's vortex stage.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim, fp: &FrameParams) {
    let sim = s.sim;
    if let Some(v) = &mut s.vortex {
        v.field(&sim, fp, &s.marker_density, &s.velocity, &mut s.counters);
    }
}

// ---- GPU host ----

kernel! {
    /// `wgsl/vortices/vortex_spawn.wgsl`: one thread per dart.
    pub struct SpawnBinds("vortices/vortex_spawn.wgsl", "wisp.vortex_spawn", WORKGROUP) {
        sim, frame, vp, marker_density, energy, counters, flags, dart_pos, dart_omega
    }
}

kernel! {
    /// `wgsl/vortices/vortex_commit.wgsl`: one thread per dart.
    pub struct CommitBinds("vortices/vortex_commit.wgsl", "wisp.vortex_commit", WORKGROUP) {
        vp, flags, offsets, dart_pos, dart_omega, counters, vpos, vomega, vprev
    }
}

kernel! {
    /// `wgsl/vortices/vortex_splat.wgsl`: one thread per vortex slot.
    pub struct SplatBinds("vortices/vortex_splat.wgsl", "wisp.vortex_splat", WORKGROUP) {
        sim, vp, counters, vpos, vomega, vgrid
    }
}

kernel! {
    /// `wgsl/vortices/combine.wgsl`: one thread per cell.
    pub struct CombineBinds("vortices/combine.wgsl", "wisp.combine", WORKGROUP) {
        sim, vp, control_velocity, vgrid, combined, energy, partials
    }
}

kernel! {
    /// `wgsl/vortices/vortex_pse.wgsl`: one thread per vortex slot.
    pub struct PseBinds("vortices/vortex_pse.wgsl", "wisp.vortex_pse", WORKGROUP) {
        vp, counters, ranges, order, vpos, vomega, vomega_out
    }
}

kernel! {
    /// `wgsl/vortices/vortex_spin.wgsl`: one thread per vortex slot.
    pub struct SpinBinds("vortices/vortex_spin.wgsl", "wisp.vortex_spin", WORKGROUP) {
        sim, vp, counters, combined, vpos, vomega
    }
}

pub const KERNELS: &[Kernel] = &[
    SpawnBinds::KERNEL,
    CommitBinds::KERNEL,
    SplatBinds::KERNEL,
    CombineBinds::KERNEL,
    PseBinds::KERNEL,
    SpinBinds::KERNEL,
];
pub const PRIM_KERNELS: &[&str] = &[
    "prims/scan_reduce.wgsl",
    "prims/scan_down.wgsl",
    "prims/count_add.wgsl",
    "prims/bin_keys.wgsl",
    "prims/radix_histogram.wgsl",
    "prims/radix_scatter.wgsl",
    "prims/bin_ranges.wgsl",
];

/// The vortex kernels, built once per device for scenes with turbulence.
#[derive(Debug)]
pub struct Pipelines {
    pub spawn: wgpu::ComputePipeline,
    pub commit: wgpu::ComputePipeline,
    pub splat: wgpu::ComputePipeline,
    pub combine: wgpu::ComputePipeline,
    pub pse: wgpu::ComputePipeline,
    pub spin: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            spawn: SpawnBinds::KERNEL.pipeline(ctx)?,
            commit: CommitBinds::KERNEL.pipeline(ctx)?,
            splat: SplatBinds::KERNEL.pipeline(ctx)?,
            combine: CombineBinds::KERNEL.pipeline(ctx)?,
            pse: PseBinds::KERNEL.pipeline(ctx)?,
            spin: SpinBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

/// The vortex particles and grids on the device, and the field's bind groups.
#[derive(Debug)]
pub struct VortexGpu {
    pub vp: VortexParams,
    /// The parameter uniform (shared with `vortex_removal`).
    pub vp_u: wgpu::Buffer,
    /// Vortex positions (xyz; w = has previous velocity), NaN past the count.
    pub pos: wgpu::Buffer,
    /// Vorticity ω (xyz) and radius σ (w).
    pub omega: wgpu::Buffer,
    pub prev: wgpu::Buffer,
    omega_tmp: wgpu::Buffer,
    /// Vortex velocity, 3 × i32 per cell, fixed point (2^vel_bits per cell/s).
    pub vgrid: wgpu::Buffer,
    /// ½|u_v|² per cell.
    pub energy: wgpu::Buffer,
    pub energy_partials: wgpu::Buffer,
    spawn_flags: wgpu::Buffer,
    spawn_offsets: wgpu::Buffer,
    spawn_scan: ScanPlan,
    bins: BinPlan,
    bg_spawn: wgpu::BindGroup,
    bg_commit: wgpu::BindGroup,
    bg_count_spawn: wgpu::BindGroup,
    bg_splat: wgpu::BindGroup,
    bg_combine: wgpu::BindGroup,
    bg_pse: wgpu::BindGroup,
    bg_spin: wgpu::BindGroup,
    cells: u32,
}

impl VortexGpu {
    /// `marker_density` is the blurred marker density; `core.advect_velocity`
    /// is the combined grid this stage writes.
    pub fn new(
        ctx: &GpuContext,
        p: &Pipelines,
        pr: &Primitives,
        vp: VortexParams,
        core: &Core,
        marker_density: &wgpu::Buffer,
    ) -> Result<Self> {
        let cap = vp.capacity as u64;
        let cells = core.sim.grid.n_cells as u64;
        let sb = |l: &str, b: u64| ctx.storage_buffer(l, b);
        let pos = sb("vortex.pos", cap * 16)?;
        crate::sim::shared::fill_nan(ctx, &pos);
        let omega = sb("vortex.omega", cap * 16)?;
        let prev = sb("vortex.prev_vel", cap * 16)?;
        let omega_tmp = sb("vortex.omega_pse", cap * 16)?;
        let vgrid = sb("grid.vortex_velocity", cells * 12)?;
        let energy = sb("grid.turbulent_energy", cells * 4)?;
        let energy_partials = sb("stats.energy_partials", cells.div_ceil(WORKGROUP as u64) * 4)?;
        let darts = vp.spawn_darts.max(1) as u64;
        let spawn_flags = sb("vortex.spawn_flags", darts * 4)?;
        let spawn_offsets = sb("vortex.spawn_offsets", darts * 4)?;
        let dart_pos = sb("vortex.dart_pos", darts * 16)?;
        let dart_omega = sb("vortex.dart_omega", darts * 16)?;
        let spawn_scan = ScanPlan::new(pr, &spawn_offsets, vp.spawn_darts as u64)?;
        let bins = BinPlan::new(pr, &vp.bins(), &pos, vp.capacity)?;
        let vp_u = ctx.uniform("wisp.vortex", &vp);
        let bg_spawn = SpawnBinds {
            sim: whole(&core.sim_u),
            frame: whole(&core.frame_u),
            vp: whole(&vp_u),
            marker_density: whole(marker_density),
            energy: whole(&energy),
            counters: whole(&core.counters),
            flags: whole(&spawn_flags),
            dart_pos: whole(&dart_pos),
            dart_omega: whole(&dart_omega),
        }
        .bind(ctx, &p.spawn);
        let bg_commit = CommitBinds {
            vp: whole(&vp_u),
            flags: whole(&spawn_flags),
            offsets: whole(&spawn_offsets),
            dart_pos: whole(&dart_pos),
            dart_omega: whole(&dart_omega),
            counters: whole(&core.counters),
            vpos: whole(&pos),
            vomega: whole(&omega),
            vprev: whole(&prev),
        }
        .bind(ctx, &p.commit);
        let cadd = ctx.uniform("wisp.vortex.count_add", &vortex_count(&vp, true));
        let bg_count_spawn = count::bind(pr, &cadd, &spawn_scan.total, &core.counters);
        let bg_splat = SplatBinds {
            sim: whole(&core.sim_u),
            vp: whole(&vp_u),
            counters: whole(&core.counters),
            vpos: whole(&pos),
            vomega: whole(&omega),
            vgrid: whole(&vgrid),
        }
        .bind(ctx, &p.splat);
        let bg_combine = CombineBinds {
            sim: whole(&core.sim_u),
            vp: whole(&vp_u),
            control_velocity: whole(&core.velocity),
            vgrid: whole(&vgrid),
            combined: whole(&core.advect_velocity),
            energy: whole(&energy),
            partials: whole(&energy_partials),
        }
        .bind(ctx, &p.combine);
        let bg_pse = PseBinds {
            vp: whole(&vp_u),
            counters: whole(&core.counters),
            ranges: whole(&bins.ranges),
            order: whole(&bins.order),
            vpos: whole(&pos),
            vomega: whole(&omega),
            vomega_out: whole(&omega_tmp),
        }
        .bind(ctx, &p.pse);
        let bg_spin = SpinBinds {
            sim: whole(&core.sim_u),
            vp: whole(&vp_u),
            counters: whole(&core.counters),
            combined: whole(&core.advect_velocity),
            vpos: whole(&pos),
            vomega: whole(&omega),
        }
        .bind(ctx, &p.spin);
        Ok(VortexGpu {
            vp,
            vp_u,
            pos,
            omega,
            prev,
            omega_tmp,
            vgrid,
            energy,
            energy_partials,
            spawn_flags,
            spawn_offsets,
            spawn_scan,
            bins,
            bg_spawn,
            bg_commit,
            bg_count_spawn,
            bg_splat,
            bg_combine,
            bg_pse,
            bg_spin,
            cells: cells as u32,
        })
    }

    /// Spawn, splat, combine, exchange and spin. Leaves the combined velocity
    /// in `core.advect_velocity`.
    pub fn record(&self, p: &Pipelines, pr: &Primitives, counters: &wgpu::Buffer, enc: &mut wgpu::CommandEncoder) {
        let cap = self.vp.capacity as usize;
        // Per-frame counts: splat overflows and clamped magnitudes.
        enc.clear_buffer(counters, 8, Some(8));
        if self.vp.spawn_darts > 0 {
            let d = self.vp.spawn_darts as usize;
            SpawnBinds::KERNEL.dispatch(enc, &p.spawn, &self.bg_spawn, d);
            enc.copy_buffer_to_buffer(&self.spawn_flags, 0, &self.spawn_offsets, 0, self.spawn_flags.size());
            self.spawn_scan.record(pr, enc);
            CommitBinds::KERNEL.dispatch(enc, &p.commit, &self.bg_commit, d);
            count::record(pr, enc, &self.bg_count_spawn);
        }
        self.record_splat(p, enc);
        CombineBinds::KERNEL.dispatch(enc, &p.combine, &self.bg_combine, self.cells as usize);
        self.bins.record(pr, enc);
        PseBinds::KERNEL.dispatch(enc, &p.pse, &self.bg_pse, cap);
        enc.copy_buffer_to_buffer(&self.omega_tmp, 0, &self.omega, 0, self.omega.size());
        SpinBinds::KERNEL.dispatch(enc, &p.spin, &self.bg_spin, cap);
    }

    /// The splat alone: the vortex velocity grid cleared, then every vortex
    /// slot splatted (the accuracy harness measures it on the current vortices).
    pub fn record_splat(&self, p: &Pipelines, enc: &mut wgpu::CommandEncoder) {
        enc.clear_buffer(&self.vgrid, 0, None);
        SplatBinds::KERNEL.dispatch(enc, &p.splat, &self.bg_splat, self.vp.capacity as usize);
    }

    /// (vortex ω, energy partials) for the stats.
    pub fn read_stats(&self, ctx: &GpuContext) -> Result<(Vec<Vec4>, Vec<f32>)> {
        Ok((
            twin::read(ctx, &self.omega, self.vp.capacity as usize)?,
            twin::read(ctx, &self.energy_partials, self.cells.div_ceil(WORKGROUP) as usize)?,
        ))
    }

    /// What [`VortexGpu::read_stats`] reads, as (buffer, bytes), for a readback
    /// that does not wait.
    pub fn stats_buffers(&self) -> [(&wgpu::Buffer, u64); 2] {
        [
            (&self.omega, self.vp.capacity as u64 * 16),
            (&self.energy_partials, self.cells.div_ceil(WORKGROUP) as u64 * 4),
        ]
    }
}
