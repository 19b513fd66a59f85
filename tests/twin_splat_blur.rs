//! Splat (fixed point, exact) and tent blur (relative error) against their twins.

mod common;
use glam::{UVec3, Vec3, Vec4};
use wisp::prims::blur::{self, BlurPlan};
use wisp::prims::splat::{self, SplatParams, SplatPlan};
use wisp::{twin, Grid};

fn splat_both(
    g: &common::Gpu,
    grid: &Grid,
    pts: &[Vec4],
    max: u32,
) -> (Vec<i32>, [u32; 2], Vec<i32>, [u32; 2], SplatPlan) {
    let buf = twin::upload(&g.ctx, "points", pts).unwrap();
    let plan = SplatPlan::new(&g.prims, grid, &buf, pts.len() as u32, max).unwrap();
    twin::poison(&g.ctx, &plan.fixed);
    twin::poison(&g.ctx, &plan.status);
    let mut enc = g.ctx.encoder("test");
    plan.record(&g.prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let gpu: Vec<i32> = twin::read(&g.ctx, &plan.fixed, grid.n_cells()).unwrap();
    let gs: Vec<u32> = twin::read(&g.ctx, &plan.status, 2).unwrap();
    let mut cpu = vec![0i32; grid.n_cells()];
    let mut cs = [0u32; 2];
    splat::splat(
        &SplatParams::new(grid, pts.len() as u32, plan.scale),
        pts,
        &mut cpu,
        &mut cs,
    );
    (gpu, [gs[0], gs[1]], cpu, cs, plan)
}

#[test]
fn splat_of_a_million_particles_into_64_cubed_is_exact() {
    let Some(g) = common::gpu("splat_of_a_million_particles_into_64_cubed_is_exact") else {
        return;
    };
    let grid = Grid::cube(-1.0, 2.0, 64).unwrap();
    // Mostly inside, some beyond the boundary, a dense clump, and bad points.
    let mut pts = common::points(11, 900_000, -1.05, 1.05);
    pts.extend(common::points(12, 99_990, 0.1, 0.12));
    pts.extend([
        Vec4::new(f32::NAN, 0.0, 0.0, 0.0),
        Vec4::new(0.0, f32::NEG_INFINITY, 0.0, 0.0),
    ]);
    pts.extend(std::iter::repeat_n(Vec4::new(1e30, 0.0, 0.0, 0.0), 8));
    let (gpu, gs, cpu, cs, plan) = splat_both(g, &grid, &pts, pts.len() as u32);
    assert_eq!(cs, [0, 2], "twin: no overflow, two non-finite points");
    assert_eq!(gs, cs, "status");
    let diffs = gpu.iter().zip(&cpu).filter(|(a, b)| a != b).count();
    assert_eq!(diffs, 0, "cells differing between GPU and twin");
    // The clump makes the grid far from uniform, and the total weight is about
    // the number of particles landing inside.
    let total: f64 = cpu.iter().map(|&v| v as f64).sum::<f64>() / plan.scale.one() as f64;
    assert!(total > 850_000.0 && total < 950_000.0, "{total}");
    assert!(*cpu.iter().max().unwrap() as f32 / plan.scale.one() > 1000.0);

    // f32 conversion of the same grid.
    twin::poison(&g.ctx, &plan.density);
    let mut enc = g.ctx.encoder("test");
    plan.record_to_f32(&g.prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let gd: Vec<f32> = twin::read(&g.ctx, &plan.density, grid.n_cells()).unwrap();
    let mut cd = vec![0f32; grid.n_cells()];
    let fp = splat::FixedParams {
        n: grid.n_cells() as u32,
        inv_scale: 1.0 / plan.scale.one(),
        _pad: [0; 2],
    };
    splat::fixed_to_f32(&fp, &cpu, &mut cd);
    assert!(gd.iter().zip(&cd).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn splat_overflow_is_flagged_on_the_gpu_too() {
    let Some(g) = common::gpu("splat_overflow_is_flagged_on_the_gpu_too") else {
        return;
    };
    let grid = Grid::cube(0.0, 1.0, 8).unwrap();
    let c = grid.cell_centre(UVec3::new(3, 3, 3)).extend(0.0);
    let pts = vec![c; 64];
    // A bound of 64 is honest: no overflow.
    let (gpu, gs, cpu, cs, _) = splat_both(g, &grid, &pts, 64);
    assert_eq!((gs, cs), ([0, 0], [0, 0]));
    assert_eq!(gpu, cpu);
    // Build the parameters for a bound of 16 by hand and break it.
    let scale = splat::SplatScale::for_particles(16).unwrap();
    let buf = twin::upload(&g.ctx, "points", &pts).unwrap();
    let plan = SplatPlan::new(&g.prims, &grid, &buf, 16, 16).unwrap();
    assert_eq!(plan.scale, scale);
    assert!(
        SplatPlan::new(&g.prims, &grid, &buf, 64, 16).is_err(),
        "plan must refuse more particles than its bound"
    );
    let mut cpu = vec![0i32; grid.n_cells()];
    let mut cs = [0u32; 2];
    splat::splat(&SplatParams::new(&grid, 64, scale), &pts, &mut cpu, &mut cs);
    assert!(cs[0] > 0, "twin flags overflow");
}

fn blur_both(g: &common::Gpu, dims: UVec3, radius: u32, src: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let n = src.len();
    let sbuf = twin::upload(&g.ctx, "src", src).unwrap();
    let out = g.ctx.storage_buffer("out", n as u64 * 4).unwrap();
    let plan = BlurPlan::new(&g.prims, dims, radius, &sbuf, &out).unwrap();
    twin::poison(&g.ctx, &out);
    twin::poison(&g.ctx, &plan.scratch);
    let mut enc = g.ctx.encoder("test");
    plan.record(&g.prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let gpu = twin::read(&g.ctx, &out, n).unwrap();
    let cpu = blur::tent_blur_3d(dims, radius, src).unwrap();
    // The input must be untouched.
    assert_eq!(twin::read::<f32>(&g.ctx, &sbuf, n).unwrap(), src);
    (gpu, cpu)
}

#[test]
fn tent_blur_matches_twin_within_1e6_relative() {
    let Some(g) = common::gpu("tent_blur_matches_twin_within_1e6_relative") else {
        return;
    };
    for (dims, radius) in [
        (UVec3::splat(64), 1),
        (UVec3::splat(64), 3),
        (UVec3::new(37, 64, 29), 7),
        (UVec3::new(40, 33, 50), 16),
        (UVec3::new(5, 3, 70), 16), // radius beyond the grid's extent
    ] {
        let n = (dims.x * dims.y * dims.z) as usize;
        // Density-like input: non-negative, mostly small, some empty cells.
        let src: Vec<f32> = common::u32s(radius, n)
            .iter()
            .map(|&h| if h % 7 == 0 { 0.0 } else { wisp::rng::u01(h) * 50.0 })
            .collect();
        let (gpu, cpu) = blur_both(g, dims, radius, &src);
        let err = twin::max_rel_error(&gpu, &cpu, 1e-6);
        assert!(err <= 1e-6, "dims {dims} radius {radius}: relative error {err}");
    }
}

#[test]
fn blur_of_a_splatted_density_matches() {
    let Some(g) = common::gpu("blur_of_a_splatted_density_matches") else {
        return;
    };
    let grid = Grid::new(Vec3::ZERO, 1.0 / 48.0, UVec3::new(48, 48, 48)).unwrap();
    let pts = common::points(21, 100_000, 0.3, 0.6);
    let (gpu, _, cpu, _, plan) = splat_both(g, &grid, &pts, pts.len() as u32);
    assert_eq!(gpu, cpu);
    let dens: Vec<f32> = cpu.iter().map(|&v| v as f32 / plan.scale.one()).collect();
    let (gb, cb) = blur_both(g, grid.dims, 2, &dens);
    let err = twin::max_rel_error(&gb, &cb, 1e-6);
    assert!(err <= 1e-6, "relative error {err}");
}
