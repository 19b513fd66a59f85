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

    // The blur reading that grid as f32 (the conversion in its x pass) is the
    // blur of the converted grid, on the CPU to the bit and on the GPU within
    // the blur's own tolerance (on a CPU adapter, to the bit).
    let scale = 1.0 / plan.scale.one();
    let converted: Vec<f32> = cpu.iter().map(|&v| v as f32 * scale).collect();
    let want = blur::tent_blur_3d(grid.dims, 3, &converted).unwrap();
    let fused = blur::tent_blur_3d_fixed(grid.dims, 3, &cpu, scale).unwrap();
    assert!(fused.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
    let out = g.ctx.storage_buffer("out", grid.n_cells() as u64 * 4).unwrap();
    let bp = BlurPlan::from_fixed(&g.prims, grid.dims, 3, &plan.fixed, scale, &out).unwrap();
    twin::poison(&g.ctx, &out);
    let mut enc = g.ctx.encoder("test");
    bp.record(&g.prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let gb: Vec<f32> = twin::read(&g.ctx, &out, grid.n_cells()).unwrap();
    twin::assert_close("blur of the fixed-point grid", &gb, &want, 1e-6, 1e-6);
    if wisp::backend::is_software(&g.ctx.info) {
        assert!(gb.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
    // The grid the blur read is the splat's, untouched.
    assert_eq!(twin::read::<i32>(&g.ctx, &plan.fixed, grid.n_cells()).unwrap(), cpu);
    assert!(BlurPlan::from_fixed(&g.prims, grid.dims, 3, &plan.fixed, 0.0, &out).is_err());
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
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(
        bits(&twin::read::<f32>(&g.ctx, &sbuf, n).unwrap()) == bits(src),
        "the source changed"
    );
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
        (UVec3::new(9, 15, 17), 2), // lines one cell past a run of eight, and one short of two
        (UVec3::new(1, 7, 8), 1),   // a line of one cell, a run cut short, exactly one run
    ] {
        let n = (dims.x * dims.y * dims.z) as usize;
        // Density-like input: non-negative, mostly small, some empty cells.
        let src: Vec<f32> = common::u32s(radius, n)
            .iter()
            .map(|&h| if h % 7 == 0 { 0.0 } else { wisp::rng::u01(h) * 50.0 })
            .collect();
        let (gpu, cpu) = blur_both(g, dims, radius, &src);
        twin::assert_close(&format!("dims {dims} radius {radius}"), &gpu, &cpu, 1e-6, 1e-6);
        // Each output adds the twin's terms in the twin's order (terms outside
        // its window add a selected +0), so only a compiler that fuses a
        // multiply and an add could change a bit; a CPU adapter does not.
        if wisp::backend::is_software(&g.ctx.info) {
            let same = gpu.iter().zip(&cpu).filter(|(a, b)| a.to_bits() == b.to_bits()).count();
            assert_eq!(
                same, n,
                "dims {dims} radius {radius}: cells equal to the twin's bit for bit"
            );
        }
    }
}

/// Signed zeros, NaNs and infinities: a term outside an output's window is a
/// selected +0 (never 0 × the value), so a NaN or an infinity reaches only
/// the outputs whose windows hold it, as in the twin.
#[test]
fn tent_blur_keeps_special_values_to_their_windows() {
    let Some(g) = common::gpu("tent_blur_keeps_special_values_to_their_windows") else {
        return;
    };
    let dims = UVec3::new(19, 9, 11);
    let n = (dims.x * dims.y * dims.z) as usize;
    let mut src: Vec<f32> = common::u32s(5, n).iter().map(|&h| wisp::rng::u01(h) * 10.0).collect();
    for v in src.iter_mut().step_by(13) {
        *v = -0.0;
    }
    (src[100], src[700], src[1500]) = (f32::NAN, f32::INFINITY, f32::NEG_INFINITY);
    let (gpu, cpu) = blur_both(g, dims, 2, &src);
    let nan = cpu.iter().filter(|v| v.is_nan()).count();
    assert!(nan > 0 && nan < n / 4, "NaN outputs: {nan} of {n}");
    for (i, (a, b)) in gpu.iter().zip(&cpu).enumerate() {
        assert_eq!(a.is_nan(), b.is_nan(), "cell {i}: {a} against the twin's {b}");
        if b.is_infinite() || wisp::backend::is_software(&g.ctx.info) {
            assert!(
                a.is_nan() || a.to_bits() == b.to_bits(),
                "cell {i}: {a} against the twin's {b}"
            );
        } else if !b.is_nan() {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1e-6),
                "cell {i}: {a} against the twin's {b}"
            );
        }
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
    twin::assert_close("blur of the splat", &gb, &cb, 1e-6, 1e-6);
}
