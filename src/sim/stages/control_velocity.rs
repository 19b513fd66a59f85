//! Stage **control velocity** (paper §4.4, Shepard interpolation): at each
//! cell centre x, u_c(x) = Σ w_i v_i / Σ w_i with w_i = (r_v² − |x − c_i|²)³
//! for |x − c_i| < r_v, else 0; u_c = 0 where Σ w_i = 0. A gather: control
//! particles are binned by cell of a grid at least r_v wide (sorted by bin
//! key), so each cell reads only the 3×3×3 bins around it.
//!
//! Kernels `wgsl/control_velocity/{bin_gather,shepard}.wgsl` (the particles
//! copied into bin order, so a bin's particles sit in consecutive slots; then
//! the gather), and the binning primitives (`bin_keys`, radix sort,
//! `bin_ranges`); twins [`bin_gather`], [`shepard`]; host
//! [`ControlVelocityGpu`].

use crate::error::Result;
use crate::gpu::{whole, GpuContext};
use crate::kernel::{kernel, Kernel};
use crate::prims::binning::{self, BinPlan};
use crate::prims::{Primitives, WORKGROUP};
use crate::sim::core::Core;
use crate::sim::params::SimParams;
use crate::sim::shared::v3;
use glam::{UVec3, Vec3, Vec4};

pub const PRIM_KERNELS: &[&str] = &[
    "prims/bin_keys.wgsl",
    "prims/radix_histogram.wgsl",
    "prims/radix_scatter.wgsl",
    "prims/bin_ranges.wgsl",
];

// ---- CPU twin ----

/// Twin of `bin_gather.wgsl`: the first `sim.n_controls` sorted slots get the
/// position and velocity of particle `order[s]`.
pub fn bin_gather(
    sim: &SimParams,
    order: &[u32],
    ctrl_pos: &[Vec4],
    ctrl_vel: &[Vec4],
    sorted_pos: &mut [Vec4],
    sorted_vel: &mut [Vec4],
) {
    for s in 0..sim.n_controls as usize {
        let p = order[s] as usize;
        sorted_pos[s] = ctrl_pos[p];
        sorted_vel[s] = ctrl_vel[p];
    }
}

/// Twin of `shepard.wgsl`, over the particles in bin order ([`bin_gather`]).
pub fn shepard(sim: &SimParams, ranges: &[u32], sorted_pos: &[Vec4], sorted_vel: &[Vec4], velocity: &mut [Vec4]) {
    let g = sim.grid();
    for (i, out) in velocity.iter_mut().enumerate().take(g.n_cells()) {
        *out = shepard_cell(sim, ranges, sorted_pos, sorted_vel, i);
    }
}

/// One cell of [`shepard`]: the kernel's thread.
fn shepard_cell(sim: &SimParams, ranges: &[u32], sorted_pos: &[Vec4], sorted_vel: &[Vec4], i: usize) -> Vec4 {
    gather_cell(sim, ranges, i, |s| (v3(sorted_pos[s]), v3(sorted_vel[s])))
}

/// The Shepard sum of cell `i` over the particles of the 27 bins around it,
/// `particle(s)` giving the (position, velocity) of sorted slot `s`.
#[inline(always)]
fn gather_cell(sim: &SimParams, ranges: &[u32], i: usize, particle: impl Fn(usize) -> (Vec3, Vec3)) -> Vec4 {
    let g = sim.grid();
    let b = sim.bins();
    let r2 = sim.velocity_radius * sim.velocity_radius;
    let bmax = (b.dims - UVec3::ONE).as_vec3();
    let x = g.cell_centre(g.coord(i));
    let bc = crate::grid::floor3((x - b.origin) * b.inv_cell())
        .clamp(Vec3::ZERO, bmax)
        .as_ivec3();
    let mut sum_w = 0.0f32;
    let mut sum_v = Vec3::ZERO;
    for bi in b.around(bc) {
        for s in ranges[2 * bi]..ranges[2 * bi + 1] {
            let (p, v) = particle(s as usize);
            let e = x - p;
            let d2 = e.dot(e);
            if d2 < r2 {
                let a = r2 - d2;
                let w = a * a * a;
                sum_w += w;
                sum_v += w * v;
            }
        }
    }
    let u = if sum_w > 0.0 { sum_v / sum_w } else { Vec3::ZERO };
    u.extend(0.0)
}

/// [`shepard`] on every core, bin by bin as `shepard.wgsl` splits it: the
/// cells whose centres fall in one bin share its 27 neighbours, so each
/// particle is read once for eight of them and tested against all eight in
/// one vectorisable loop (a particle outside r_v adds a selected +0, which
/// leaves a sum that is never −0 unchanged). Each cell's sum is the twin's
/// term by term in the twin's order, so the field is the twin's bit for bit.
/// Bins with the same z coordinate own one z-slab of cells, the unit of
/// parallel work. The stage at sphere-turbulent (8 000 particles, 64³) on 2
/// threads: 9 ms, where gathering a cell at a time, as the twin does, took 37.
pub fn shepard_par(sim: &SimParams, ranges: &[u32], sorted_pos: &[Vec4], sorted_vel: &[Vec4], velocity: &mut [Vec4]) {
    use rayon::prelude::*;
    let g = sim.grid();
    let b = sim.bins();
    let packed: Vec<(Vec3, Vec3)> = sorted_pos
        .iter()
        .zip(sorted_vel)
        .map(|(p, v)| (v3(*p), v3(*v)))
        .collect();
    // The twin's bin coordinate of a cell, axis by axis (each component of
    // the centre and of the floor depends on that axis alone; it never
    // decreases along it), then per axis the first cell of each bin.
    let bmax = (b.dims - UVec3::ONE).as_vec3();
    let bin_of = |c: u32| {
        crate::grid::floor3((g.cell_centre(UVec3::splat(c)) - b.origin) * b.inv_cell())
            .clamp(Vec3::ZERO, bmax)
            .as_uvec3()
    };
    let coords: Vec<UVec3> = (0..g.dims.max_element()).map(bin_of).collect();
    let firsts = |a: usize| -> Vec<u32> {
        (0..=b.dims[a])
            .map(|k| {
                (0..g.dims[a])
                    .find(|&c| coords[c as usize][a] >= k)
                    .unwrap_or(g.dims[a])
            })
            .collect()
    };
    let (fx, fy, fz) = (firsts(0), firsts(1), firsts(2));
    let slab = (g.dims.x * g.dims.y) as usize;
    let mut rest = &mut velocity[..g.n_cells()];
    let mut slabs = Vec::with_capacity(b.dims.z as usize);
    for bz in 0..b.dims.z as usize {
        let (out, r) = rest.split_at_mut((fz[bz + 1] - fz[bz]) as usize * slab);
        slabs.push((bz as u32, out));
        rest = r;
    }
    slabs.into_par_iter().for_each(|(bz, out)| {
        let z0 = fz[bz as usize];
        let mut cells = Vec::new();
        for by in 0..b.dims.y {
            for bx in 0..b.dims.x {
                let lo = UVec3::new(fx[bx as usize], fy[by as usize], z0);
                let hi = UVec3::new(fx[bx as usize + 1], fy[by as usize + 1], fz[bz as usize + 1]);
                cells.clear();
                for z in lo.z..hi.z {
                    for y in lo.y..hi.y {
                        cells.extend((lo.x..hi.x).map(|x| UVec3::new(x, y, z)));
                    }
                }
                for chunk in cells.chunks(8) {
                    let u = shepard_eight(sim, ranges, &packed, UVec3::new(bx, by, bz), chunk);
                    for (c, u) in chunk.iter().zip(u) {
                        out[g.index(*c) - z0 as usize * slab] = u;
                    }
                }
            }
        }
    });
}

/// The Shepard sums of up to eight cells of bin `bc` (the twin's
/// [`gather_cell`] for each, lane by lane), in two blocks of four lanes:
/// glam's `Vec4` operations are the IEEE operations of the scalar code, one
/// SIMD instruction for four cells.
fn shepard_eight(sim: &SimParams, ranges: &[u32], packed: &[(Vec3, Vec3)], bc: UVec3, cells: &[UVec3]) -> [Vec4; 8] {
    #[derive(Clone, Copy, Default)]
    struct Four {
        w: Vec4,
        vx: Vec4,
        vy: Vec4,
        vz: Vec4,
    }
    let g = sim.grid();
    let b = sim.bins();
    let r2 = sim.velocity_radius * sim.velocity_radius;
    let r2v = Vec4::splat(r2);
    // Past the end: repeats of the last cell, computed and not used.
    let centre = |j: usize| g.cell_centre(cells[j.min(cells.len() - 1)]);
    let block = |k: usize| {
        let c: [Vec3; 4] = std::array::from_fn(|j| centre(4 * k + j));
        (
            Vec4::new(c[0].x, c[1].x, c[2].x, c[3].x),
            Vec4::new(c[0].y, c[1].y, c[2].y, c[3].y),
            Vec4::new(c[0].z, c[1].z, c[2].z, c[3].z),
        )
    };
    let xs = [block(0), block(1)];
    let mut sums = [Four::default(); 2];
    for bi in b.around(bc.as_ivec3()) {
        for &(p, v) in &packed[ranges[2 * bi] as usize..ranges[2 * bi + 1] as usize] {
            for (s, &(x, y, z)) in sums.iter_mut().zip(&xs) {
                let (ex, ey, ez) = (x - Vec4::splat(p.x), y - Vec4::splat(p.y), z - Vec4::splat(p.z));
                // The twin's e.dot(e): (x² + y²) + z².
                let d2 = ex * ex + ey * ey + ez * ez;
                let a = r2v - d2;
                let w = a * a * a;
                let inside = d2.cmplt(r2v);
                s.w += Vec4::select(inside, w, Vec4::ZERO);
                s.vx += Vec4::select(inside, w * v.x, Vec4::ZERO);
                s.vy += Vec4::select(inside, w * v.y, Vec4::ZERO);
                s.vz += Vec4::select(inside, w * v.z, Vec4::ZERO);
            }
        }
    }
    std::array::from_fn(|j| {
        let s = &sums[j / 4];
        let k = j % 4;
        let u = if s.w[k] > 0.0 {
            Vec3::new(s.vx[k], s.vy[k], s.vz[k]) / s.w[k]
        } else {
            Vec3::ZERO
        };
        u.extend(0.0)
    })
}

/// The CPU executor's control velocity: bin, then gather.
pub fn run_cpu(s: &mut crate::sim::cpu::CpuSim) {
    let bins = binning::bin(&s.sim.bins(), &s.control_pos);
    let n = s.sim.n_controls as usize;
    let (mut sorted_pos, mut sorted_vel) = (vec![Vec4::ZERO; n], vec![Vec4::ZERO; n]);
    bin_gather(
        &s.sim,
        &bins.order,
        &s.control_pos,
        &s.control_vel,
        &mut sorted_pos,
        &mut sorted_vel,
    );
    let f = if s.parallel { shepard_par } else { shepard };
    f(&s.sim, &bins.ranges, &sorted_pos, &sorted_vel, &mut s.velocity);
}

// ---- GPU host ----

kernel! {
    /// `wgsl/control_velocity/bin_gather.wgsl`: one thread per sorted slot.
    pub struct GatherBinds("control_velocity/bin_gather.wgsl", "wisp.bin_gather", WORKGROUP) {
        sim, order, ctrl_pos, ctrl_vel, sorted_pos, sorted_vel
    }
}

kernel! {
    /// `wgsl/control_velocity/shepard.wgsl`: [`SHEPARD_PER_BIN`] threads per
    /// piece of a bin, eight of the bin's cells each; dispatch
    /// [`shepard_threads`].
    pub struct ShepardBinds("control_velocity/shepard.wgsl", "wisp.shepard", WORKGROUP_64) {
        sim, ranges, sorted_pos, sorted_vel, velocity
    }
}

/// `shepard.wgsl`'s workgroup: eight bins.
const WORKGROUP_64: u32 = 64;

/// Threads of `shepard.wgsl` that share one bin (`PER_BIN` there).
pub const SHEPARD_PER_BIN: u32 = 8;

/// Pieces of each bin in `shepard.wgsl` (its `shepard_pieces`, the same
/// integers): rounds of 64 cells for a bin of at most `per` cells a side,
/// `per` = the most grid cells a bin spans along an axis, plus one. Wide
/// bins (a large r_v) so still spread over many workgroups.
pub fn shepard_pieces(sim: &SimParams) -> u32 {
    let (g, b) = (sim.grid().dims, sim.bins().dims);
    let per = ((g + b - UVec3::ONE) / b).max_element() + 1;
    (per * per * per).div_ceil(64)
}

/// The threads `shepard.wgsl` is dispatched with: [`SHEPARD_PER_BIN`] for
/// each piece of each bin.
pub fn shepard_threads(sim: &SimParams) -> usize {
    sim.bins().n_cells() * shepard_pieces(sim) as usize * SHEPARD_PER_BIN as usize
}

pub const KERNELS: &[Kernel] = &[GatherBinds::KERNEL, ShepardBinds::KERNEL];

#[derive(Debug)]
pub struct Pipelines {
    pub gather: wgpu::ComputePipeline,
    pub shepard: wgpu::ComputePipeline,
}

impl Pipelines {
    pub fn new(ctx: &GpuContext) -> Result<Self> {
        Ok(Pipelines {
            gather: GatherBinds::KERNEL.pipeline(ctx)?,
            shepard: ShepardBinds::KERNEL.pipeline(ctx)?,
        })
    }
}

#[derive(Debug)]
pub struct ControlVelocityGpu {
    pub bins: BinPlan,
    /// The control particles' positions and velocities in bin order.
    pub sorted_pos: wgpu::Buffer,
    pub sorted_vel: wgpu::Buffer,
    bg_gather: wgpu::BindGroup,
    bg: wgpu::BindGroup,
    n_controls: u32,
    shepard_threads: usize,
}

impl ControlVelocityGpu {
    pub fn new(ctx: &GpuContext, p: &Pipelines, pr: &Primitives, core: &Core) -> Result<Self> {
        let n = core.sim.n_controls;
        let bins = BinPlan::new(pr, &core.sim.bins(), &core.control_pos, n)?;
        let sorted_pos = ctx.storage_buffer("control.sorted_pos", n.max(1) as u64 * 16)?;
        let sorted_vel = ctx.storage_buffer("control.sorted_vel", n.max(1) as u64 * 16)?;
        let bg_gather = GatherBinds {
            sim: whole(&core.sim_u),
            order: whole(&bins.order),
            ctrl_pos: whole(&core.control_pos),
            ctrl_vel: whole(&core.control_vel),
            sorted_pos: whole(&sorted_pos),
            sorted_vel: whole(&sorted_vel),
        }
        .bind(ctx, &p.gather);
        let bg = ShepardBinds {
            sim: whole(&core.sim_u),
            ranges: whole(&bins.ranges),
            sorted_pos: whole(&sorted_pos),
            sorted_vel: whole(&sorted_vel),
            velocity: whole(&core.velocity),
        }
        .bind(ctx, &p.shepard);
        Ok(ControlVelocityGpu {
            bins,
            sorted_pos,
            sorted_vel,
            bg_gather,
            bg,
            n_controls: n,
            shepard_threads: shepard_threads(&core.sim),
        })
    }

    pub fn record(&self, p: &Pipelines, pr: &Primitives, enc: &mut wgpu::CommandEncoder) {
        self.bins.record(pr, enc);
        GatherBinds::KERNEL.dispatch(enc, &p.gather, &self.bg_gather, self.n_controls as usize);
        ShepardBinds::KERNEL.dispatch(enc, &p.shepard, &self.bg, self.shepard_threads);
    }
}
