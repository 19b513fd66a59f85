//! The vortex layer's kernels against their CPU twins (exact where integer),
//! the grid splat against the direct evaluation, and the hard cases.

mod common;
use common::{u, w};
use glam::{Vec3, Vec4};
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::params::*;
use wisp::sim::stages::vortex_removal::{self as vr, CompactBinds, KeepBinds};
use wisp::sim::stages::vortices::{
    self as vx, CombineBinds, PseBinds, SpawnBinds, SpinBinds, SplatBinds, VortexParams,
};
use wisp::sim::Simulation;
use wisp::twin;

fn scene(turbulence: &str, extra: &str) -> Scene {
    let text = format!(
        r#"
seed = 11
frames = 100
{extra}
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 64
[[emitter]]
shape = "sphere"
center = [0.0, 0.0, 0.0]
radius = 0.6
markers = 60000
[control]
count = 3000
[[target]]
shape = "sphere"
radius = 0.5
[turbulence]
{turbulence}
"#
    );
    Scene::parse(&text, Path::new("vortex-test.toml")).unwrap()
}

fn params(sc: &Scene) -> (SimParams, VortexParams) {
    let sim = SimParams::from_scene(sc);
    (sim, VortexParams::from_scene(sc, sc.turbulence.as_ref().unwrap()))
}

/// Random vortices: positions in [lo, hi)³, |ω| up to `wmax`, σ in [s0, s1).
fn vortices(seed: u32, n: usize, lo: f32, hi: f32, wmax: f32, s0: f32, s1: f32) -> (Vec<Vec4>, Vec<Vec4>) {
    let pos = common::points(seed, n, lo, hi)
        .into_iter()
        .map(|p| p.truncate().extend(0.0))
        .collect();
    let mut s = wisp::rng::Stream::new(seed + 1, 0);
    let omega = (0..n)
        .map(|_| {
            let w = Vec3::new(s.range(-1.0, 1.0), s.range(-1.0, 1.0), s.range(-1.0, 1.0)).normalize_or_zero()
                * s.range(0.0, wmax);
            w.extend(s.range(s0, s1))
        })
        .collect();
    (pos, omega)
}

fn gpu_splat(
    g: &common::Gpu,
    sim: &SimParams,
    vp: &VortexParams,
    counters: [u32; 4],
    pos: &[Vec4],
    omega: &[Vec4],
) -> (Vec<i32>, Vec<u32>) {
    let ctx = &g.ctx;
    let cells = sim.grid.n_cells as usize;
    let p = SplatBinds::KERNEL.pipeline(ctx).unwrap();
    let cb = twin::upload(ctx, "counters", &counters).unwrap();
    let pb = twin::upload(ctx, "vpos", pos).unwrap();
    let wb = twin::upload(ctx, "vomega", omega).unwrap();
    let grid = twin::upload(ctx, "vgrid", &vec![0i32; cells * 3]).unwrap();
    SplatBinds {
        sim: w(&u(ctx, sim)),
        vp: w(&u(ctx, vp)),
        counters: w(&cb),
        vpos: w(&pb),
        vomega: w(&wb),
        vgrid: w(&grid),
    }
    .run(ctx, &p, vp.capacity as usize)
    .unwrap();
    (
        twin::read(ctx, &grid, cells * 3).unwrap(),
        twin::read(ctx, &cb, 4).unwrap(),
    )
}

#[test]
fn vortex_splat_is_exact_and_close_to_the_direct_evaluation() {
    let Some(g) = common::gpu("vortex_splat_is_exact_and_close_to_the_direct_evaluation") else {
        return;
    };
    let sc = scene(
        "capacity = 10000\nradius = 0.12\nradius_spread = 0.5\nmax_magnitude = 16.0\n",
        "",
    );
    let (sim, vp) = params(&sc);
    let n = 10_000;
    let (mut pos, mut omega) = vortices(5, n, -1.1, 1.1, 16.0, 0.03, 0.18);
    // Hard cases: on the boundary, far outside, zero radius, zero vorticity, NaN.
    pos[0] = Vec4::new(1.0, 0.0, -1.0, 0.0);
    pos[1] = Vec4::new(5.0, 5.0, 5.0, 0.0);
    omega[2].w = 0.0;
    omega[3] = Vec4::new(0.0, 0.0, 0.0, 0.1);
    pos[4] = Vec4::splat(f32::NAN);
    let live = n as u32 - 37; // the tail is beyond the count
    let (gg, gc) = gpu_splat(g, &sim, &vp, [0, live, 0, 0], &pos, &omega);
    let mut cg = vec![0i32; gg.len()];
    let mut cc = [0u32, live, 0, 0];
    vx::vortex_splat(&sim, &vp, &mut cc, &pos, &omega, &mut cg);
    let differing = gg.iter().zip(&cg).filter(|(a, b)| a != b).count();
    assert_eq!(differing, 0, "grid components differing between GPU and twin");
    assert_eq!(gc[2], 0, "no overflow within the bound");
    assert_eq!(cc[2], 0);
    assert!(cg.iter().filter(|&&v| v != 0).count() > 100_000);

    // Against the direct sum at cell centres.
    let grid = sim.grid();
    let vs: Vec<(Vec3, Vec3, f32)> = (0..live as usize)
        .filter(|&i| pos[i].is_finite())
        .map(|i| (pos[i].truncate(), omega[i].truncate(), omega[i].w))
        .collect();
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for c in (0..grid.n_cells()).step_by(7) {
        let d = vx::direct_velocity(&vs, grid.cell_centre(grid.coord(c)));
        let gv =
            glam::DVec3::new(cg[3 * c] as f64, cg[3 * c + 1] as f64, cg[3 * c + 2] as f64) * vp.inv_vel_scale as f64;
        worst = worst.max((gv - d).abs().max_element());
        scale = scale.max(d.abs().max_element());
    }
    // Stated bound: quantisation of positions and radii (1/256 cell), ω (1/256)
    // and the kernel (1/1024) keeps the grid within 1% of the largest velocity.
    assert!(worst <= 0.01 * scale, "max error {worst} vs max velocity {scale}");
}

/// Combining on a real splat (10 000 vortices on 64³ cells) and a random
/// control field: the combined field and the energy to the twin's rounding,
/// and each workgroup's energy sum the twin's, summed in the same order.
#[test]
fn combine_matches_twin() {
    let Some(g) = common::gpu("combine_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("capacity = 10000\nradius = 0.12\nmax_magnitude = 16.0\n", "");
    let (sim, vp) = params(&sc);
    let (pos, omega) = vortices(9, 10_000, -1.0, 1.0, 16.0, 0.03, 0.18);
    let cells = sim.grid.n_cells as usize;
    let mut vgrid = vec![0i32; cells * 3];
    vx::vortex_splat(&sim, &vp, &mut [0, 10_000, 0, 0], &pos, &omega, &mut vgrid);
    let mut s = wisp::rng::Stream::new(21, 0);
    let control: Vec<Vec4> = (0..cells)
        .map(|_| Vec4::new(s.range(-2.0, 2.0), s.range(-2.0, 2.0), s.range(-2.0, 2.0), 0.0))
        .collect();
    let groups = cells.div_ceil(256);
    let (cb, vb) = (
        twin::upload(ctx, "control", &control).unwrap(),
        twin::upload(ctx, "vgrid", &vgrid).unwrap(),
    );
    let comb = ctx.storage_buffer("combined", cells as u64 * 16).unwrap();
    let energy = ctx.storage_buffer("energy", cells as u64 * 4).unwrap();
    let partials = ctx.storage_buffer("partials", groups as u64 * 4).unwrap();
    let p = CombineBinds::KERNEL.pipeline(ctx).unwrap();
    CombineBinds {
        sim: w(&u(ctx, &sim)),
        vp: w(&u(ctx, &vp)),
        control_velocity: w(&cb),
        vgrid: w(&vb),
        combined: w(&comb),
        energy: w(&energy),
        partials: w(&partials),
    }
    .run(ctx, &p, cells)
    .unwrap();
    let (mut cc, mut ce, mut cp) = (vec![Vec4::ZERO; cells], vec![0f32; cells], vec![0f32; groups]);
    vx::combine(&sim, &vp, &control, &vgrid, &mut cc, &mut ce, &mut cp);
    let gc: Vec<Vec4> = twin::read(ctx, &comb, cells).unwrap();
    let ge: Vec<f32> = twin::read(ctx, &energy, cells).unwrap();
    let gp: Vec<f32> = twin::read(ctx, &partials, groups).unwrap();
    twin::assert_close_elements("combined velocity", &gc, &cc, 1e-3, 1e-6);
    twin::assert_close("turbulent energy", &ge, &ce, 1e-6, 1e-6);
    // Where the energies agree to the bit, so do the sums of a workgroup.
    for k in 0..groups {
        let cells_k = k * 256..((k + 1) * 256).min(cells);
        if cells_k.clone().all(|i| ge[i].to_bits() == ce[i].to_bits()) {
            assert_eq!(
                gp[k].to_bits(),
                cp[k].to_bits(),
                "workgroup {k}: {} against {}",
                gp[k],
                cp[k]
            );
        } else {
            twin::assert_close(
                &format!("workgroup {k}'s energy"),
                &gp[k..k + 1],
                &cp[k..k + 1],
                1e-6,
                1e-6,
            );
        }
    }
    assert!(
        cp.iter().filter(|&&x| x > 0.0).count() > groups / 4,
        "energy in many workgroups"
    );
}

#[test]
fn all_vortices_at_one_point_at_the_maximum_do_not_overflow() {
    let Some(g) = common::gpu("all_vortices_at_one_point_at_the_maximum_do_not_overflow") else {
        return;
    };
    let sc = scene(
        "capacity = 4000\nradius = 0.18\nradius_spread = 0.3\nmagnitude = 4.0\nmax_magnitude = 16.0\n",
        "",
    );
    let (sim, vp) = params(&sc);
    let n = vp.capacity as usize;
    let smax = vp.radius * (1.0 + vp.radius_spread);
    let pos = vec![Vec4::new(0.013, -0.021, 0.007, 0.0); n];
    // Per-component clamp: the largest |ω| the splat can see is √3 · max.
    let omega = vec![Vec4::new(100.0, 100.0, 100.0, smax); n];
    let (gg, gc) = gpu_splat(g, &sim, &vp, [0, n as u32, 0, 0], &pos, &omega);
    let mut cg = vec![0i32; gg.len()];
    let mut cc = [0u32, n as u32, 0, 0];
    vx::vortex_splat(&sim, &vp, &mut cc, &pos, &omega, &mut cg);
    assert_eq!(gg, cg);
    assert_eq!((gc[2], cc[2]), (0, 0), "the bound holds at its worst case");
    let peak = cg.iter().map(|v| v.unsigned_abs()).max().unwrap();
    assert!(peak > (i32::MAX as u32) / 8, "the scale uses the range: peak {peak}");
    // Twice the capacity breaks the bound: counted, not silent.
    let mut big = vec![0i32; cg.len()];
    let mut bc = [0u32, 2 * n as u32, 0, 0];
    let vp2 = VortexParams {
        capacity: 2 * n as u32,
        ..vp
    };
    vx::vortex_splat(
        &sim,
        &vp2,
        &mut bc,
        &[pos.clone(), pos].concat(),
        &[omega.clone(), omega].concat(),
        &mut big,
    );
    assert!(bc[2] > 0, "overflow counted");
}

#[test]
fn spawn_matches_twin() {
    let Some(g) = common::gpu("spawn_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene(
        "capacity = 3000\nspawn_darts = 20000\nspawn_density = 0.3\nspawn_energy = 0.01\n",
        "",
    );
    let (sim, vp) = params(&sc);
    let fp = FrameParams::from_scene(&sc, 4);
    let cells = sim.grid.n_cells as usize;
    let md: Vec<f32> = common::u32s(1, cells)
        .iter()
        .map(|&h| wisp::rng::u01(h) * 1.0)
        .collect();
    let en: Vec<f32> = common::u32s(2, cells)
        .iter()
        .map(|&h| wisp::rng::u01(h) * 0.02)
        .collect();
    let d = vp.spawn_darts as usize;
    let counters = [0u32, 1234, 0, 0];
    let (mdb, enb, cb) = (
        twin::upload(ctx, "md", &md).unwrap(),
        twin::upload(ctx, "en", &en).unwrap(),
        twin::upload(ctx, "c", &counters).unwrap(),
    );
    let flags = ctx.storage_buffer("flags", d as u64 * 4).unwrap();
    let dp = ctx.storage_buffer("dp", d as u64 * 16).unwrap();
    let dw = ctx.storage_buffer("dw", d as u64 * 16).unwrap();
    for b in [&flags, &dp, &dw] {
        twin::poison(ctx, b);
    }
    let p = SpawnBinds::KERNEL.pipeline(ctx).unwrap();
    SpawnBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        vp: w(&u(ctx, &vp)),
        marker_density: w(&mdb),
        energy: w(&enb),
        counters: w(&cb),
        flags: w(&flags),
        dart_pos: w(&dp),
        dart_omega: w(&dw),
    }
    .run(ctx, &p, d)
    .unwrap();
    let (mut cf, mut cp, mut cw) = (vec![0u32; d], vec![Vec4::ZERO; d], vec![Vec4::ZERO; d]);
    vx::vortex_spawn(&sim, &fp, &vp, &md, &en, &counters, &mut cf, &mut cp, &mut cw);
    let gf: Vec<u32> = twin::read(ctx, &flags, d).unwrap();
    assert_eq!(gf, cf, "accepted darts");
    let accepted = cf.iter().sum::<u32>();
    assert!(accepted > 1000 && (accepted as usize) < d, "{accepted}");
    let gp: Vec<Vec4> = twin::read(ctx, &dp, d).unwrap();
    let gw: Vec<Vec4> = twin::read(ctx, &dw, d).unwrap();
    twin::assert_close_abs("spawned positions", &gp, &cp, 1e-6);
    twin::assert_close_abs("spawned vorticities", &gw, &cw, 1e-4);
    // Magnitudes and radii around the means, of the GPU's darts as of the twin's.
    for w in cw.iter().chain(&gw) {
        let m = w.truncate().length();
        assert!(
            m >= vp.magnitude * (1.0 - vp.magnitude_spread) - 1e-4
                && m <= vp.magnitude * (1.0 + vp.magnitude_spread) + 1e-4
        );
        assert!(
            w.w >= vp.radius * (1.0 - vp.radius_spread) - 1e-6 && w.w <= vp.radius * (1.0 + vp.radius_spread) + 1e-6
        );
    }
}

#[test]
fn pse_spin_and_removal_match_twins() {
    let Some(g) = common::gpu("pse_spin_and_removal_match_twins") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("capacity = 10000\npse_strength = 0.5\npse_distance = 0.2\nmax_magnitude = 16.0\nremove_magnitude = 0.5\nremove_density = 0.2\n", "dt = 0.05");
    let (sim, vp) = params(&sc);
    let n = vp.capacity as usize;
    let live = 9_000u32;
    let (mut pos, mut omega) = vortices(21, n, -0.7, 0.7, 8.0, 0.05, 0.15);
    omega[7] = Vec4::new(200.0, 0.0, 0.0, 0.1); // far above the mean: clamped
    omega[8] = Vec4::new(0.0, 0.0, 0.0, 0.1); // zero vorticity
    for p in pos.iter_mut().skip(live as usize) {
        *p = Vec4::splat(f32::NAN);
    }
    let counters = [0u32, live, 0, 0];
    let cb = twin::upload(ctx, "c", &counters).unwrap();
    let pb = twin::upload(ctx, "pos", &pos).unwrap();
    let wb = twin::upload(ctx, "omega", &omega).unwrap();
    // PSE over binned neighbours.
    let bins = wisp::prims::binning::BinPlan::new(&g.prims, &vp.bins(), &pb, vp.capacity).unwrap();
    let mut enc = ctx.encoder("bins");
    bins.record(&g.prims, &mut enc);
    ctx.submit_and_wait(enc).unwrap();
    let wo = ctx.storage_buffer("omega_out", n as u64 * 16).unwrap();
    twin::poison(ctx, &wo);
    let p = PseBinds::KERNEL.pipeline(ctx).unwrap();
    PseBinds {
        vp: w(&u(ctx, &vp)),
        counters: w(&cb),
        ranges: w(&bins.ranges),
        order: w(&bins.order),
        vpos: w(&pb),
        vomega: w(&wb),
        vomega_out: w(&wo),
    }
    .run(ctx, &p, n)
    .unwrap();
    let cbins = wisp::prims::binning::bin(&vp.bins(), &pos);
    let mut cw = omega.clone();
    vx::vortex_pse(&vp, &counters, &cbins.ranges, &cbins.order, &pos, &omega, &mut cw);
    let gw: Vec<Vec4> = twin::read(ctx, &wo, n).unwrap();
    twin::assert_close_elements("PSE vorticities", &gw, &cw, 1.0, 1e-5);
    assert!(
        cw.iter().zip(&omega).filter(|(a, b)| a != b).count() > 1000,
        "the exchange changed vorticities"
    );

    // Spinning on a sheared, rotating field; magnitude kept to 1e-5.
    let grid = sim.grid();
    let comb: Vec<Vec4> = (0..grid.n_cells())
        .map(|i| {
            let x = grid.cell_centre(grid.coord(i));
            Vec4::new(x.y * 2.0 + x.z, -x.x, 0.5 * x.x * x.y, 0.0)
        })
        .collect();
    let combb = twin::upload(ctx, "comb", &comb).unwrap();
    twin::write(ctx, &wb, &cw);
    let p = SpinBinds::KERNEL.pipeline(ctx).unwrap();
    SpinBinds {
        sim: w(&u(ctx, &sim)),
        vp: w(&u(ctx, &vp)),
        counters: w(&cb),
        combined: w(&combb),
        vpos: w(&pb),
        vomega: w(&wb),
    }
    .run(ctx, &p, n)
    .unwrap();
    let before = cw.clone();
    let mut cc = counters;
    vx::vortex_spin(&sim, &vp, &mut cc, &comb, &pos, &mut cw);
    let gs: Vec<Vec4> = twin::read(ctx, &wb, n).unwrap();
    let gcount: Vec<u32> = twin::read(ctx, &cb, 4).unwrap();
    assert!(
        gcount[3] >= 1 && gcount[3] == cc[3],
        "clamped: GPU {} twin {}",
        gcount[3],
        cc[3]
    );
    twin::assert_close_abs("spun vorticities", &gs, &cw, 1e-4);
    // Spinning keeps |ω| (clamped at the cap), on the GPU as in the twin.
    for (who, spun) in [("twin", &cw), ("gpu", &gs)] {
        for i in 0..live as usize {
            let (m0, m1) = (before[i].truncate().length(), spun[i].truncate().length());
            if m0 <= vp.max_magnitude {
                assert!(
                    (m1 - m0).abs() <= 1e-5 * m0.max(1e-6),
                    "{who}: vortex {i}: |w| {m0} -> {m1}"
                );
            } else {
                assert!(
                    (m1 - vp.max_magnitude).abs() <= 1e-4 * vp.max_magnitude,
                    "{who}: vortex {i}"
                );
            }
        }
    }
    assert!(
        cw.iter()
            .zip(&before)
            .filter(|(a, b)| (**a - **b).length() > 1e-3)
            .count()
            > 1000,
        "spinning turned vorticities"
    );

    // Removal: the same vortices kept, compacted in order, NaN past the count.
    let md: Vec<f32> = (0..grid.n_cells())
        .map(|i| if grid.coord(i).x % 5 == 0 { 0.0 } else { 1.0 })
        .collect();
    let mdb = twin::upload(ctx, "md", &md).unwrap();
    let flags = ctx.storage_buffer("flags", n as u64 * 4).unwrap();
    let p = KeepBinds::KERNEL.pipeline(ctx).unwrap();
    KeepBinds {
        sim: w(&u(ctx, &sim)),
        vp: w(&u(ctx, &vp)),
        counters: w(&cb),
        marker_density: w(&mdb),
        vpos: w(&pb),
        vomega: w(&wb),
        flags: w(&flags),
    }
    .run(ctx, &p, n)
    .unwrap();
    let mut cf = vec![0u32; n];
    vr::vortex_keep(&sim, &vp, &counters, &md, &pos, &cw, &mut cf);
    assert_eq!(twin::read::<u32>(ctx, &flags, n).unwrap(), cf, "keep flags");
    assert!(cf[8] == 0, "zero vorticity is removed");
    let mut off = cf.clone();
    let total = wisp::prims::scan::exclusive_scan(&mut off);
    assert!(total > 1000 && total < live, "{total}");
    let offb = twin::upload(ctx, "off", &off).unwrap();
    let tb = twin::upload(ctx, "total", &[total, 0, 0, 0]).unwrap();
    let prev = twin::upload(ctx, "prev", &pos).unwrap();
    let outs: Vec<_> = (0..3)
        .map(|_| ctx.storage_buffer("out", n as u64 * 16).unwrap())
        .collect();
    let p = CompactBinds::KERNEL.pipeline(ctx).unwrap();
    CompactBinds {
        vp: w(&u(ctx, &vp)),
        offsets: w(&offb),
        total: w(&tb),
        vpos: w(&pb),
        vomega: w(&wb),
        vprev: w(&prev),
        out_pos: w(&outs[0]),
        out_omega: w(&outs[1]),
        out_prev: w(&outs[2]),
    }
    .run(ctx, &p, n)
    .unwrap();
    let (mut op, mut ow, mut ov) = (vec![Vec4::ZERO; n], vec![Vec4::ZERO; n], vec![Vec4::ZERO; n]);
    vr::vortex_compact(&vp, &off, &[total], &pos, &gs, &pos, &mut op, &mut ow, &mut ov);
    let bits = |v: &[Vec4]| v.iter().map(|x| x.to_array().map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&twin::read::<Vec4>(ctx, &outs[0], n).unwrap()), bits(&op));
    assert_eq!(bits(&twin::read::<Vec4>(ctx, &outs[1], n).unwrap()), bits(&ow));
    assert!(op[total as usize..].iter().all(|p| p.x.is_nan()));
}

#[test]
fn hard_cases_stay_finite_and_bounded() {
    // On the CPU twin (the same stages the GPU runs), so they run everywhere.
    let run = |turb: &str, extra: &str, frames: u32| {
        let sc = scene(turb, extra);
        let mut sim = Simulation::twin(&sc).unwrap();
        let mut last = None;
        for _ in 0..frames {
            sim.step().unwrap();
            let s = sim.stats().unwrap();
            assert_eq!(s.nan_count, 0, "frame {}: {s:?}", s.frame);
            assert!(s.vortex_energy.unwrap().is_finite() && s.mean_vorticity.unwrap().is_finite());
            assert_eq!(s.splat_overflows, Some(0));
            last = Some(s);
        }
        last.unwrap()
    };
    // Zero vortices: no spawning at all.
    let s = run("spawn_darts = 0", "", 20);
    assert_eq!((s.vortices, s.vortex_energy), (Some(0), Some(0.0)));
    // Very small and very large time steps.
    let s = run("capacity = 500", "dt = 0.0005", 30);
    assert!(s.vortices.unwrap() > 0);
    let s = run("capacity = 500", "dt = 1.0", 30);
    assert!(s.vortex_energy.unwrap() < 10.0, "{s:?}");
}
