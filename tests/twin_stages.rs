//! Every control-layer stage kernel against its CPU twin, on seeded random
//! input at real sizes. Exact where the stage's decisions are integer
//! (placement, sampling order, swaps, redistribution picks); relative error on
//! float results.

mod common;
use common::{u, w};
use glam::{Vec3, Vec4};
use std::path::Path;
use wisp::prims::count::{count_add, CountAddBinds};
use wisp::prims::scan::{exclusive_scan, ScanPlan};
use wisp::prims::sort::{radix_sort, SortPlan};
use wisp::scene::Scene;
use wisp::scene::SwapPairs;
use wisp::sim::params::*;
use wisp::sim::shared::permute;
use wisp::sim::stages::correspondence::{
    initial_assignment, near_order, pair, swap, swap_batches_for, NearKeysBinds, SwapBinds,
};
use wisp::sim::stages::emit::{emit, EmitBinds, EmitterGpu};
use wisp::sim::stages::place::{
    control_count, dart_batches, dart_rounds, place_commit, place_darts, place_potential, CommitBinds, DartsBinds,
    PotentialBinds,
};
use wisp::sim::stages::redistribute::{control_bounds, redistribute, BoundsBinds, RedistributeBinds};
use wisp::sim::stages::target_switch::{switch_assign, switch_keys, AssignBinds, KeysBinds};
use wisp::sim::stages::targets::{target_pick, target_pose, target_sdf, PickBinds, PoseBinds, SdfBinds};
use wisp::sim::stages::{advect, attraction, control_velocity};
use wisp::twin;

fn scene(extra: &str) -> Scene {
    let text = format!(
        r#"
seed = 7
frames = 50
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 64
[[emitter]]
shape = "box"
center = [0.0, -0.4, 0.0]
size = [1.2, 0.8, 1.2]
markers = 300000
rate = 120000
[[emitter]]
shape = "sphere"
center = [0.3, 0.3, 0.2]
radius = 0.3
markers = 100000
start_frame = 1
{extra}
[[target]]
shape = "torus"
major_radius = 0.5
minor_radius = 0.18
[[target.keyframe]]
frame = 0
position = [0.05, 0.1, -0.05]
rotation = [30.0, 10.0, 0.0]
"#
    );
    Scene::parse(&text, Path::new("test.toml")).unwrap()
}

fn same_nan_pattern(a: &[Vec4], b: &[Vec4]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.x.is_nan() == y.x.is_nan())
}

#[test]
fn emit_matches_twin() {
    let Some(g) = common::gpu("emit_matches_twin") else {
        return;
    };
    let sc = scene("");
    let sim = SimParams::from_scene(&sc);
    let pipe = EmitBinds::KERNEL.pipeline(&g.ctx).unwrap();
    let m = sim.n_markers as usize;
    let nan = vec![Vec4::splat(f32::NAN); m];
    let pos = twin::upload(&g.ctx, "pos", &nan).unwrap();
    let vel = twin::upload(&g.ctx, "vel", &vec![Vec4::ONE; m]).unwrap();
    let em = EmitterGpu::from_scene(&sc);
    let emb = twin::upload_shader(&g.ctx, "emitters", &em).unwrap();
    let (mut cp, mut cv) = (nan.clone(), vec![Vec4::ONE; m]);
    // Two ranges, as markers beyond one binding are processed.
    let half = (m / 2) as u32;
    for frame in 0..4 {
        let fp = FrameParams::from_scene(&sc, frame);
        for (first, len) in [(0, half), (half, m as u32 - half)] {
            let rp = RangeParams {
                first,
                len,
                group_base: 0,
            };
            let pr = g.ctx.storage_buffer("pos.range", len as u64 * 16).unwrap();
            let vr = g.ctx.storage_buffer("vel.range", len as u64 * 16).unwrap();
            let mut enc = g.ctx.encoder("copy");
            enc.copy_buffer_to_buffer(&pos, first as u64 * 16, &pr, 0, len as u64 * 16);
            enc.copy_buffer_to_buffer(&vel, first as u64 * 16, &vr, 0, len as u64 * 16);
            g.ctx.submit_and_wait(enc).unwrap();
            let ctx = &g.ctx;
            EmitBinds {
                sim: w(&u(ctx, &sim)),
                frame: w(&u(ctx, &fp)),
                rp: w(&u(ctx, &rp)),
                emitters: w(&emb),
                positions: w(&pr),
                velocities: w(&vr),
            }
            .run(ctx, &pipe, fp.emit_count() as usize)
            .unwrap();
            let mut enc = g.ctx.encoder("copy");
            enc.copy_buffer_to_buffer(&pr, 0, &pos, first as u64 * 16, len as u64 * 16);
            enc.copy_buffer_to_buffer(&vr, 0, &vel, first as u64 * 16, len as u64 * 16);
            g.ctx.submit_and_wait(enc).unwrap();
            let r = first as usize..(first + len) as usize;
            emit(&sim, &fp, &rp, &em, &mut cp[r.clone()], &mut cv[r]);
        }
    }
    let gp: Vec<Vec4> = twin::read(&g.ctx, &pos, m).unwrap();
    let gv: Vec<Vec4> = twin::read(&g.ctx, &vel, m).unwrap();
    assert!(same_nan_pattern(&gp, &cp), "the same markers are emitted");
    let emitted = cp.iter().filter(|p| p.x.is_finite()).count();
    assert_eq!(emitted as u64, sc.emitted_through(3));
    let live: Vec<usize> = (0..m).filter(|&i| cp[i].x.is_finite()).collect();
    twin::assert_close_abs("emitted positions", &gp, &cp, 1e-6);
    assert!(live.iter().all(|&i| gv[i] == Vec4::ZERO && cv[i] == Vec4::ZERO));
    // Sphere markers are inside their sphere.
    let c = Vec3::new(0.3, 0.3, 0.2);
    assert!((300_000..300_000 + 100_000)
        .filter(|&i| cp[i].x.is_finite())
        .all(|i| (cp[i].truncate() - c).length() <= 0.3001));
}

/// A marker density with structure: a dense blob, a thin sheet, empty space.
fn marker_density(sim: &SimParams) -> Vec<f32> {
    let grid = sim.grid();
    let mut pts = common::points(31, 150_000, -0.5, 0.4);
    pts.extend(
        common::points(32, 50_000, 0.2, 0.8)
            .into_iter()
            .map(|p| Vec4::new(p.x, 0.5, p.z, 0.0)),
    );
    let mut fixed = vec![0i32; grid.n_cells()];
    let scale = wisp::prims::splat::SplatScale::for_particles(pts.len() as u64).unwrap();
    wisp::prims::splat::splat(
        &wisp::prims::splat::SplatParams::new(&grid, pts.len() as u32, scale),
        &pts,
        &mut fixed,
        &mut [0; 2],
    );
    let f: Vec<f32> = fixed.iter().map(|&v| v as f32 / scale.one()).collect();
    wisp::prims::blur::tent_blur_3d(grid.dims, 3, &f).unwrap()
}

#[test]
fn dart_throwing_places_the_same_control_particles() {
    let Some(g) = common::gpu("dart_throwing_places_the_same_control_particles") else {
        return;
    };
    let ctx = &g.ctx;
    // Few enough control particles, and a ratio loose enough, that the darts
    // reach the cap part-way.
    let sc = scene("[control]\ncount = 2000\ncontrol_radius = 0.1\ndarts = 150000\ndensity_ratio = 4.0\n");
    let sim = SimParams::from_scene(&sc);
    let grid = sim.grid();
    let fp = FrameParams::from_scene(&sc, 2);
    let mdens = marker_density(&sim);
    // Some control density already present (the every-frame policy's case).
    let cdens: Vec<f32> = mdens.iter().map(|&m| m * 0.004).collect();
    let n = sim.n_controls as usize;
    let rounds = dart_rounds(&grid, sim.control_radius_cells, sc.control.darts);
    let batches = dart_batches(&grid, sim.control_radius_cells, rounds);
    let max = batches.iter().map(|b| b.count).max().unwrap() as usize;

    let pp = wisp::sim::stages::place::Pipelines::new(ctx).unwrap();
    let cparams = control_count(&sim);
    let md = twin::upload(ctx, "mdens", &mdens).unwrap();
    let cd = twin::upload(ctx, "cdens", &cdens).unwrap();
    let pot = ctx.storage_buffer("pot", grid.n_cells() as u64 * 4).unwrap();
    twin::poison(ctx, &pot);
    let counters = twin::upload(ctx, "counters", &[0u32; 4]).unwrap();
    let flags = ctx.storage_buffer("flags", max as u64 * 4).unwrap();
    let offsets = ctx.storage_buffer("offsets", max as u64 * 4).unwrap();
    let darts = ctx.storage_buffer("darts", max as u64 * 16).unwrap();
    let cpos = twin::upload(ctx, "cpos", &vec![Vec4::splat(f32::NAN); n]).unwrap();
    let cvel = twin::upload(ctx, "cvel", &vec![Vec4::ONE; n]).unwrap();
    let scan = ScanPlan::new(&g.prims, &offsets, max as u64).unwrap();
    // New smoke's velocity sums (a moving emitter's): a count in half the
    // cells, so some placed particles start moving and some at rest.
    let ev = wisp::sim::stages::emit::EmitVelParams {
        scale: 4096.0,
        inv_scale: 1.0 / 4096.0,
        limit: 1 << 20,
    };
    let mut rs = wisp::rng::Stream::new(11, 0);
    let c_ev: Vec<glam::IVec4> = (0..grid.n_cells())
        .map(|_| {
            let c = (rs.next_u32() % 4) as i32 - 1;
            let mut v = || (rs.next_u32() % 20001) as i32 - 10000;
            glam::IVec4::new(v(), v(), v(), c.max(0))
        })
        .collect();
    let evg = twin::upload(ctx, "emit_vel", &c_ev).unwrap();
    PotentialBinds {
        sim: w(&u(ctx, &sim)),
        density: w(&cd),
        potential: w(&pot),
    }
    .run(ctx, &pp.potential, grid.n_cells())
    .unwrap();

    let mut c_pot = vec![0i32; grid.n_cells()];
    place_potential(&sim, &cdens, &mut c_pot);
    assert_eq!(
        twin::read::<i32>(ctx, &pot, grid.n_cells()).unwrap(),
        c_pot,
        "potential"
    );
    let mut c_counters = [0u32; 4];
    let (mut c_pos, mut c_vel) = (vec![Vec4::splat(f32::NAN); n], vec![Vec4::ONE; n]);
    let mut c_flags = vec![0u32; max];
    let mut c_darts = vec![Vec4::ZERO; max];
    let mut counts = Vec::new();
    for bp in &batches {
        let mut enc = ctx.encoder("clear");
        enc.clear_buffer(&flags, 0, None);
        ctx.submit_and_wait(enc).unwrap();
        DartsBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            bp: w(&u(ctx, bp)),
            marker_density: w(&md),
            potential: w(&pot),
            counters: w(&counters),
            flags: w(&flags),
            darts: w(&darts),
        }
        .run(ctx, &pp.darts, bp.count as usize)
        .unwrap();
        let mut enc = ctx.encoder("scan");
        enc.copy_buffer_to_buffer(&flags, 0, &offsets, 0, flags.size());
        scan.record(&g.prims, &mut enc);
        ctx.submit_and_wait(enc).unwrap();
        CommitBinds {
            sim: w(&u(ctx, &sim)),
            bp: w(&u(ctx, bp)),
            flags: w(&flags),
            offsets: w(&offsets),
            darts: w(&darts),
            counters: w(&counters),
            ctrl_pos: w(&cpos),
            ctrl_vel: w(&cvel),
            potential: w(&pot),
            ev: w(&u(ctx, &ev)),
            emit_vel: w(&evg),
        }
        .run(ctx, &pp.commit, bp.count as usize)
        .unwrap();
        CountAddBinds {
            cp: w(&u(ctx, &cparams)),
            total: w(&scan.total),
            counters: w(&counters),
        }
        .run(ctx, &g.prims.count_add, 1)
        .unwrap();

        c_flags.fill(0);
        place_darts(&sim, &fp, bp, &mdens, &c_pot, &c_counters, &mut c_flags, &mut c_darts);
        assert_eq!(
            twin::read::<u32>(ctx, &flags, max).unwrap(),
            c_flags,
            "accepted darts of batch {}",
            bp.batch
        );
        let mut off = c_flags.clone();
        let total = exclusive_scan(&mut off);
        place_commit(
            &sim,
            bp,
            &c_flags,
            &off,
            &c_darts,
            &c_counters,
            &mut c_pos,
            &mut c_vel,
            &mut c_pot,
            &ev,
            &c_ev,
        );
        let before = c_counters[0];
        count_add(&cparams, &[total], &mut c_counters);
        counts.push((before, total, c_counters[0]));
        assert_eq!(
            twin::read::<u32>(ctx, &counters, 1).unwrap()[0],
            c_counters[0],
            "count after batch {}",
            bp.batch
        );
    }
    assert_eq!(
        twin::read::<i32>(ctx, &pot, grid.n_cells()).unwrap(),
        c_pot,
        "potential after footprints"
    );
    let gp: Vec<Vec4> = twin::read(ctx, &cpos, n).unwrap();
    assert!(same_nan_pattern(&gp, &c_pos));
    twin::assert_close_abs("placed control particles", &gp, &c_pos, 1e-6);
    let gv: Vec<Vec4> = twin::read(ctx, &cvel, n).unwrap();
    twin::assert_close_abs("placed control velocities (new smoke's mean)", &gv, &c_vel, 1e-6);
    let moving = c_vel[..c_counters[0] as usize]
        .iter()
        .filter(|v| **v != Vec4::ZERO)
        .count();
    assert!(
        moving > 0 && moving < c_counters[0] as usize,
        "{moving} of {} placed particles start moving",
        c_counters[0]
    );
    // The test covers both acceptance and the cap: the first batch accepts
    // darts, the count ends at N, and some batch accepted more than the room
    // left (so the cap, not the darts, stopped it).
    assert!(counts[0].2 > 0, "first batch accepts darts: {counts:?}");
    assert_eq!(c_counters[0] as usize, n, "the cap is reached: {counts:?}");
    assert!(
        counts.iter().any(|&(before, total, _)| before + total > n as u32),
        "no batch overran the cap: {counts:?}"
    );
    // Placed particles are where markers are.
    for p in &c_pos[..c_counters[0] as usize] {
        assert!(mdens[grid.cell_of(p.truncate()) as usize] > 0.0);
    }
}

#[test]
fn target_sampling_matches_twin_and_gives_exactly_n() {
    let Some(g) = common::gpu("target_sampling_matches_twin_and_gives_exactly_n") else {
        return;
    };
    let ctx = &g.ctx;
    // Many more inside cells than N, and fewer than N (a small target, large N).
    for (extra, expect_fewer) in [
        ("[control]\ncount = 5000\n", false),
        ("[control]\ncount = 60000\n", true),
    ] {
        let sc = scene(extra);
        let sim = SimParams::from_scene(&sc);
        let grid = sim.grid();
        let cells = grid.n_cells();
        let n = sim.n_controls as usize;
        let fp = FrameParams::from_scene(&sc, 0);
        let tp = wisp::sim::stages::targets::Pipelines::new(ctx).unwrap();
        let sdf = ctx.storage_buffer("sdf", cells as u64 * 4).unwrap();
        let keys = ctx.storage_buffer("keys", cells as u64 * 4).unwrap();
        let tcells = ctx.storage_buffer("cells", cells as u64 * 4).unwrap();
        let inside = twin::upload(ctx, "inside", &[0u32; 4]).unwrap();
        // Room past N, poisoned: a kernel that wrote more (or fewer) than N
        // samples leaves the poison in the wrong place.
        const SPARE: usize = 64;
        let local = ctx.storage_buffer("local", (n + SPARE) as u64 * 16).unwrap();
        let world = ctx.storage_buffer("world", (n + SPARE) as u64 * 16).unwrap();
        for b in [&sdf, &keys, &tcells, &local, &world] {
            twin::poison(ctx, b);
        }
        SdfBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            sdf: w(&sdf),
            keys: w(&keys),
            cells: w(&tcells),
            inside: w(&inside),
        }
        .run(ctx, &tp.sdf, cells)
        .unwrap();
        let (mut cs, mut ck, mut cc, mut ci) = (vec![0f32; cells], vec![0u32; cells], vec![0u32; cells], [0u32]);
        target_sdf(&sim, &fp, &mut cs, &mut ck, &mut cc, &mut ci);
        let gs: Vec<f32> = twin::read(ctx, &sdf, cells).unwrap();
        twin::assert_close_abs("target sdf", &gs, &cs, 1e-5);
        assert_eq!(twin::read::<u32>(ctx, &inside, 1).unwrap()[0], ci[0], "inside cells");
        assert_eq!(twin::read::<u32>(ctx, &keys, cells).unwrap(), ck, "sort keys");
        assert_eq!(ci[0] < n as u32, expect_fewer, "inside {} vs N {n}", ci[0]);
        let sort = SortPlan::new(&g.prims, &keys, Some(&tcells), cells as u32, 32).unwrap();
        let mut enc = ctx.encoder("sort");
        sort.record(&g.prims, &mut enc);
        ctx.submit_and_wait(enc).unwrap();
        radix_sort(&mut ck, Some(&mut cc), 32);
        assert_eq!(
            twin::read::<u32>(ctx, &tcells, cells).unwrap(),
            cc,
            "random order of inside cells"
        );
        PickBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            cells: w(&tcells),
            inside: w(&inside),
            local_pos: w(&local),
        }
        .run(ctx, &tp.pick, n)
        .unwrap();
        PoseBinds {
            sim: w(&u(ctx, &sim)),
            frame: w(&u(ctx, &fp)),
            local_pos: w(&local),
            world_pos: w(&world),
        }
        .run(ctx, &tp.pose, n)
        .unwrap();
        let mut cl = vec![Vec4::ZERO; n];
        let mut cw = vec![Vec4::ZERO; n];
        target_pick(&sim, &fp, &cc, &ci, &mut cl);
        target_pose(&sim, &fp, &cl, &mut cw);
        let gw_all: Vec<Vec4> = twin::read(ctx, &world, n + SPARE).unwrap();
        let gl_all: Vec<Vec4> = twin::read(ctx, &local, n + SPARE).unwrap();
        let gw = &gw_all[..n];
        twin::assert_close_abs("target local positions", &gl_all[..n], &cl, 1e-5);
        twin::assert_close_abs("target world positions", gw, &cw, 1e-5);
        // Exactly N samples: every one of the first N slots written with a
        // finite point, none past them.
        let poison = f32::from_bits(twin::POISON);
        for buf in [&gw_all, &gl_all] {
            assert!(
                buf[..n].iter().all(|p| p.is_finite()),
                "a sample slot below N left unwritten"
            );
            assert!(
                buf[n..]
                    .iter()
                    .all(|p| p.to_array().map(f32::to_bits) == [poison.to_bits(); 4]),
                "a sample written past N"
            );
        }
        // Both the GPU's samples and the twin's (the comparison above is
        // within 1e-5, not the shape).
        for (who, s) in [("gpu", gw), ("twin", &cw[..])] {
            let worst = s.iter().map(|p| fp.target.sdf(p.truncate())).fold(f32::MIN, |m, d| {
                if d.is_nan() {
                    f32::INFINITY
                } else {
                    m.max(d)
                }
            });
            assert!(worst < grid.cell, "{who}: a sample is {worst} outside");
            // Stratified: with more inside cells than N, no two samples share
            // a cell; with fewer, every inside cell has one.
            let mut used: Vec<u32> = s.iter().map(|p| grid.cell_of(p.truncate())).collect();
            used.sort();
            used.dedup();
            if expect_fewer {
                assert_eq!(used.len(), ci[0] as usize, "{who}: every inside cell sampled");
            } else {
                assert_eq!(used.len(), n, "{who}");
            }
        }
    }
}

#[test]
fn swaps_reach_the_same_assignment_after_100_frames() {
    let Some(g) = common::gpu("swaps_reach_the_same_assignment_after_100_frames") else {
        return;
    };
    swap_case(g, SwapPairs::Uniform, 10_000);
}

/// Near pairs (`control.swap_pairs = "near"`): the curve order (Morton keys of
/// the live particles, dead ones last, then the radix sort) and every batch,
/// near or uniform, give the twin's assignment bit for bit; some particles
/// are not yet placed, so pairs past the live ones are skipped on both sides.
#[test]
fn near_swaps_reach_the_same_assignment_after_100_frames() {
    let Some(g) = common::gpu("near_swaps_reach_the_same_assignment_after_100_frames") else {
        return;
    };
    swap_case(g, SwapPairs::Near, 10_000 - 1234);
}

fn swap_case(g: &common::Gpu, pairs_from: SwapPairs, live: usize) {
    let ctx = &g.ctx;
    let sc = scene("[control]\ncount = 10000\nswaps = 50000\n");
    let sim = SimParams::from_scene(&sc);
    let n = sim.n_controls as usize;
    let mut cp = common::points(41, n, -0.9, 0.9);
    for p in &mut cp[live..] {
        *p = Vec4::splat(f32::NAN);
    }
    let tp = common::points(42, n, -0.5, 0.5);
    let assign0 = initial_assignment(sc.seed, n as u32);
    let p_swap = SwapBinds::KERNEL.pipeline(ctx).unwrap();
    let counters = twin::upload(ctx, "counters", &[live as u32, 0, 0, 0]).unwrap();
    let cpos = twin::upload(ctx, "cpos", &cp).unwrap();
    let tpos = twin::upload(ctx, "tpos", &tp).unwrap();
    let assign = twin::upload(ctx, "assign", &assign0).unwrap();
    // The curve order: keys and sort on the GPU, the same on the twin.
    let keys = twin::upload(ctx, "keys", &vec![0u32; n]).unwrap();
    let order = twin::upload(ctx, "order", &vec![0u32; n]).unwrap();
    let corder = near_order(&sim, &[live as u32], &cp);
    if pairs_from == SwapPairs::Near {
        twin::poison(ctx, &order);
        NearKeysBinds {
            sim: w(&u(ctx, &sim)),
            counters: w(&counters),
            ctrl_pos: w(&cpos),
            keys: w(&keys),
            vals: w(&order),
        }
        .run(ctx, &NearKeysBinds::KERNEL.pipeline(ctx).unwrap(), n)
        .unwrap();
        let sort = SortPlan::new(&g.prims, &keys, Some(&order), n as u32, 32).unwrap();
        let mut enc = ctx.encoder("sort");
        sort.record(&g.prims, &mut enc);
        ctx.submit_and_wait(enc).unwrap();
        let go: Vec<u32> = twin::read(ctx, &order, n).unwrap();
        assert!(go == corder, "GPU and twin curve orders differ");
        let mut sorted = corder.clone();
        sorted.sort();
        assert_eq!(sorted, (0..n as u32).collect::<Vec<_>>());
        assert!(
            corder[..live].iter().all(|&i| (i as usize) < live),
            "live particles first"
        );
    }
    let batches = swap_batches_for(n as u32, sc.control.swaps, pairs_from);
    assert_eq!(batches.iter().map(|b| b.pairs).sum::<u32>(), 50_000);
    let mut ca = assign0.clone();
    let energy = |a: &[u32]| -> f64 {
        (0..live)
            .map(|i| (cp[i] - tp[a[i] as usize]).length_squared() as f64)
            .sum()
    };
    let e0 = energy(&ca);
    let mut near_batches = 0;
    for frame in 0..100 {
        let mut fp = FrameParams::from_scene(&sc, 0);
        fp.frame = frame;
        for sp in &batches {
            SwapBinds {
                sim: w(&u(ctx, &sim)),
                frame: w(&u(ctx, &fp)),
                sp: w(&u(ctx, sp)),
                counters: w(&counters),
                ctrl_pos: w(&cpos),
                targets: w(&tpos),
                order: w(&order),
                assign: w(&assign),
            }
            .run(ctx, &p_swap, sp.pairs as usize)
            .unwrap();
            swap(&sim, &fp, sp, &[live as u32], &cp, &tp, &corder, &mut ca);
            // A near batch's first pair is two particles close along the curve.
            if let Some((i, j)) = pair(&sim, &fp, sp, live as u32, &corder, 0) {
                let (ri, rj) = (rank(&corder, i), rank(&corder, j));
                near_batches += (ri.abs_diff(rj) < 64) as u32;
            }
        }
    }
    let ga: Vec<u32> = twin::read(ctx, &assign, n).unwrap();
    assert!(
        ga == ca,
        "{pairs_from:?}: GPU and twin assignments differ after 100 frames"
    );
    let mut sorted = ga.clone();
    sorted.sort();
    assert_eq!(sorted, (0..n as u32).collect::<Vec<_>>(), "still a permutation");
    assert!(energy(&ca) < 0.2 * e0, "energy {} from {e0}", energy(&ca));
    let all = 100 * batches.len() as u32;
    match pairs_from {
        // About three batches in four are near; a uniform pair is rarely that close.
        SwapPairs::Near => assert!(near_batches > all / 2 && near_batches < all, "{near_batches} of {all}"),
        SwapPairs::Uniform => assert!(near_batches < all / 20, "{near_batches} of {all}"),
    }
}

fn rank(order: &[u32], i: u32) -> usize {
    order.iter().position(|&x| x == i).unwrap()
}

/// The warm start at a target switch: Morton keys (exact), both sorts, and
/// the rank matching give the twin's assignment bit for bit, a permutation,
/// and a far lower energy than the random one it replaces.
#[test]
fn target_switch_matching_matches_twin() {
    let Some(g) = common::gpu("target_switch_matching_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("[control]\ncount = 100000\n");
    let sim = SimParams::from_scene(&sc);
    let n = sim.n_controls as usize;
    let live = n as u32 * 7 / 10;
    let cp = common::points(51, n, -0.9, 0.9);
    let tp = common::points(52, n, -0.6, 0.6);
    let counters = twin::upload(ctx, "counters", &[live, 0, 0, 0]).unwrap();
    let cpos = twin::upload(ctx, "cpos", &cp).unwrap();
    let tpos = twin::upload(ctx, "tpos", &tp).unwrap();
    let bufs: Vec<_> = (0..4).map(|_| ctx.storage_buffer("k", n as u64 * 4).unwrap()).collect();
    for b in &bufs {
        twin::poison(ctx, b);
    }
    let assign0 = initial_assignment(sc.seed, n as u32);
    let assign = twin::upload(ctx, "assign", &assign0).unwrap();
    let sp = wisp::sim::stages::target_switch::Pipelines::new(ctx).unwrap();
    KeysBinds {
        sim: w(&u(ctx, &sim)),
        counters: w(&counters),
        ctrl_pos: w(&cpos),
        targets: w(&tpos),
        ckeys: w(&bufs[0]),
        cvals: w(&bufs[1]),
        tkeys: w(&bufs[2]),
        tvals: w(&bufs[3]),
    }
    .run(ctx, &sp.keys, n)
    .unwrap();
    let mut c: Vec<Vec<u32>> = vec![vec![0u32; n]; 4];
    let [ck, cv, tk, tv] = &mut c[..] else { unreachable!() };
    switch_keys(&sim, &[live], &cp, &tp, ck, cv, tk, tv);
    for (b, want) in bufs.iter().zip(&c) {
        assert_eq!(&twin::read::<u32>(ctx, b, n).unwrap(), want, "Morton keys");
    }
    let cs = SortPlan::new(&g.prims, &bufs[0], Some(&bufs[1]), n as u32, 32).unwrap();
    let ts = SortPlan::new(&g.prims, &bufs[2], Some(&bufs[3]), n as u32, 32).unwrap();
    let mut enc = ctx.encoder("sorts");
    cs.record(&g.prims, &mut enc);
    ts.record(&g.prims, &mut enc);
    ctx.submit_and_wait(enc).unwrap();
    let [ck, cv, tk, tv] = &mut c[..] else { unreachable!() };
    radix_sort(ck, Some(cv), 32);
    radix_sort(tk, Some(tv), 32);
    AssignBinds {
        sim: w(&u(ctx, &sim)),
        counters: w(&counters),
        cvals: w(&bufs[1]),
        tvals: w(&bufs[3]),
        assign: w(&assign),
    }
    .run(ctx, &sp.assign, n)
    .unwrap();
    let mut ca = assign0.clone();
    switch_assign(&sim, &[live], &c[1], &c[3], &mut ca);
    let ga: Vec<u32> = twin::read(ctx, &assign, n).unwrap();
    assert!(ga == ca, "GPU and twin assignments differ");
    let mut sorted = ga.clone();
    sorted.sort();
    assert_eq!(sorted, (0..n as u32).collect::<Vec<_>>(), "a permutation");
    let energy = |a: &[u32]| -> f64 {
        (0..live as usize)
            .map(|i| (cp[i] - tp[a[i] as usize]).length_squared() as f64)
            .sum()
    };
    let (e0, e1) = (energy(&assign0), energy(&ga));
    assert!(e1 < 0.5 * e0, "matching energy {e1}, random {e0}");
    // The rank matching is a bijection for every live count, dead controls included.
    for (l, m) in [
        (0u32, 7u32),
        (1, 7),
        (3, 7),
        (7, 7),
        (999, 1000),
        (1 << 19, (1 << 20) - 1),
        (12345, 1 << 20),
    ] {
        let sm = SimParams { n_controls: m, ..sim };
        let ord: Vec<u32> = (0..m).collect();
        let mut a = vec![u32::MAX; m as usize];
        switch_assign(&sm, &[l], &ord, &ord, &mut a);
        let mut s = a.clone();
        s.sort();
        assert_eq!(s, ord, "not a permutation for {l} live of {m}");
        // Live ranks get an even subsample: target rank floor(k m / l).
        for k in (0..l).step_by((l as usize / 50).max(1)) {
            assert_eq!(
                a[k as usize] as u64,
                k as u64 * m as u64 / l as u64,
                "{l} of {m}, rank {k}"
            );
        }
    }
}

#[test]
fn keyed_permutation_is_a_bijection() {
    for n in [1u32, 2, 3, 17, 1000, 65_537, 400_000] {
        let key = wisp::rng::hash(1, 2, 3, n);
        let mut v: Vec<u32> = (0..n).map(|x| permute(x, n, key)).collect();
        v.sort();
        assert_eq!(v, (0..n).collect::<Vec<_>>(), "n = {n}");
    }
}

#[test]
fn attraction_matches_twin() {
    attraction_case("[control]\ncount = 50000\nattraction_offset = 0.05\n", "", 1);
    // Strong attraction, no damping: the frame is split into substeps.
    attraction_case(
        "[control]\ncount = 50000\nattraction = 10000.0\ndamping = 0.0\n",
        "",
        11,
    );
}

/// Target strengths: a ramp across the target (values 2 to 0, so some
/// particles are pulled harder than the paper's, some not at all), a
/// keyframed release, and substeps with a strength below 1 (the damping's
/// power).
#[test]
fn attraction_with_strength_matches_twin() {
    let ramp =
        "[target.strength_map]\nkind = \"ramp\"\naxis = [1.0, 1.0, 0.0]\nfrom = -0.3\nto = 0.4\nvalues = [2.0, 0.0]\n";
    attraction_case("[control]\ncount = 50000\n", &format!("strength = 0.8\n{ramp}"), 1);
    let kf = "[[target.keyframe]]\nframe = 20\nstrength = 0.0\n";
    attraction_case("[control]\ncount = 50000\n", kf, 1);
    attraction_case(
        "[control]\ncount = 50000\nattraction = 3000.0\n",
        &format!("strength = 0.5\n{ramp}"),
        6,
    );
    attraction_case("[control]\ncount = 50000\n", PAINTED, 1);
}

/// `attraction_case`'s target strength 0.8 times each target particle's
/// painted value (a `vertex_color` map's path: random values in the w of the
/// local positions, a fifth of them 0, the map's values 0 to 2).
const PAINTED: &str = "strength = 0.8\n# painted\n";

/// `target_extra` goes at the end of the scene's target (strength keys), and
/// the kernel runs frame 10.
fn attraction_case(control: &str, target_extra: &str, substeps: u32) {
    let Some(g) = common::gpu("attraction_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let mut sc = scene(control);
    if !target_extra.is_empty() {
        // The strength keys, read from a small scene of their own and set on
        // the test scene's target (whose pose keyframe they ride on).
        let extra = Scene::parse(
            &format!(
                "[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 1000\n[control]\ncount = 100\n[[target]]\nshape = \"sphere\"\nradius = 0.5\n{target_extra}"
            ),
            Path::new("extra.toml"),
        )
        .unwrap();
        let t = &extra.targets[0];
        sc.targets[0].strength = t.strength;
        sc.targets[0].strength_map = t.strength_map.clone();
        for k in t.keyframes.iter().filter(|k| k.strength != 1.0) {
            let mut kf = sc.targets[0].keyframes[0];
            (kf.frame, kf.strength) = (k.frame, k.strength);
            sc.targets[0].keyframes.push(kf);
        }
        sc.recheck().unwrap();
    }
    let sim = SimParams::from_scene(&sc);
    assert_eq!(sim.attract_substeps, substeps);
    let mut fp = FrameParams::from_scene(&sc, 10);
    assert_eq!(fp.strength_mode != STRENGTH_OFF, !target_extra.is_empty());
    let n = sim.n_controls as usize;
    let live = n - 123;
    let mut cp = common::points(51, n, -0.9, 0.9);
    cp[5] = Vec4::ZERO; // exactly on its target below
    let cv: Vec<Vec4> = common::points(52, n, -1.0, 1.0);
    let mut tp = common::points(53, n, -0.5, 0.5);
    let mut tl = common::points(54, n, -0.5, 0.5);
    if target_extra == PAINTED {
        (fp.strength_mode, fp.strength_values) = (STRENGTH_PAINT, Vec4::new(0.0, 2.0, 0.0, 0.0));
        let values = common::points(55, n, -0.25, 1.0);
        for (l, v) in tl.iter_mut().zip(&values) {
            l.w = v.x.max(0.0);
        }
    }
    let assign: Vec<u32> = (0..n as u32).rev().collect();
    tp[assign[5] as usize] = Vec4::ZERO;
    let p = attraction::AttractBinds::KERNEL.pipeline(ctx).unwrap();
    let counters = twin::upload(ctx, "counters", &[live as u32, 0, 0, 0]).unwrap();
    let (tb, ab, lb) = (
        twin::upload(ctx, "t", &tp).unwrap(),
        twin::upload(ctx, "a", &assign).unwrap(),
        twin::upload(ctx, "l", &tl).unwrap(),
    );
    let (pb, vb) = (
        twin::upload(ctx, "p", &cp).unwrap(),
        twin::upload(ctx, "v", &cv).unwrap(),
    );
    attraction::AttractBinds {
        sim: w(&u(ctx, &sim)),
        counters: w(&counters),
        targets: w(&tb),
        assign: w(&ab),
        ctrl_pos: w(&pb),
        ctrl_vel: w(&vb),
        frame: w(&u(ctx, &fp)),
        target_local: w(&lb),
    }
    .run(ctx, &p, n)
    .unwrap();
    let (mut c_p, mut c_v) = (cp.clone(), cv.clone());
    attraction::attract(&sim, &[live as u32], &tp, &assign, &mut c_p, &mut c_v, &fp, &tl);
    let (gp, gv): (Vec<Vec4>, Vec<Vec4>) = (twin::read(ctx, &pb, n).unwrap(), twin::read(ctx, &vb, n).unwrap());
    twin::assert_close_abs("attracted positions", &gp, &c_p, 1e-5);
    twin::assert_close_abs("attracted velocities", &gv, &c_v, 1e-4);
    assert!(gp[live..] == cp[live..], "dead particles untouched");
    assert!(gv.iter().all(|v| v.is_finite()), "d = 0 gives no force, not NaN");
    if fp.strength_mode == STRENGTH_RAMP || fp.strength_mode == STRENGTH_PAINT {
        // The map reaches 0 for some particles: those keep their velocity exactly.
        let free = (0..live)
            .filter(|&i| attraction::strength(&fp, &tl, assign[i] as usize) == 0.0)
            .count();
        assert!(free > 1000, "only {free} particles at strength 0");
        let kept = (0..live)
            .filter(|&i| attraction::strength(&fp, &tl, assign[i] as usize) == 0.0 && c_v[i] == cv[i])
            .count();
        assert_eq!(kept, free, "a particle at strength 0 is neither pulled nor damped");
    }
}

/// The Shepard gather at three bin sizes against a 64³ grid of 0.031 cells:
/// bins of 4–5 cells a side (the shipped scenes' shape, ragged), bins of
/// 10–11 (over a thousand cells a bin: many rounds of the kernel's eight
/// invocations), bins narrower than a cell (a bin holds one cell or none),
/// a flat domain (64 × 32 × 64 cells: bins as wide as the widest axis
/// needs, the last ones short), and bins of 32 cells a side (two a side: the
/// kernel spreads each over hundreds of workgroups).
#[test]
fn shepard_gather_matches_twin() {
    let Some(g) = common::gpu("shepard_gather_matches_twin") else {
        return;
    };
    let flat = ([-1.0, -0.45, -1.0], [1.0, 0.55, 1.0]);
    for (count, radius, domain) in [
        (20_000, 0.15, None),
        (2_000, 0.3, None),
        (20_000, 0.02, None),
        (20_000, 0.15, Some(flat)),
        (1_000, 0.9, None),
    ] {
        shepard_case(g, count, radius, domain);
    }
}

fn shepard_case(g: &common::Gpu, count: u32, radius: f32, domain: Option<([f32; 3], [f32; 3])>) {
    let ctx = &g.ctx;
    let mut sc = scene(&format!("[control]\ncount = {count}\nvelocity_radius = {radius}\n"));
    if let Some((min, max)) = domain {
        (sc.domain.min, sc.domain.max) = (min, max);
    }
    let sim = SimParams::from_scene(&sc);
    if domain.is_some() {
        assert_eq!(sim.grid().dims, glam::UVec3::new(64, 32, 64), "the flat domain's grid");
    }
    let n = sim.n_controls as usize;
    let mut cp = common::points(61, n, -0.6, 0.5);
    for p in cp.iter_mut().skip(n - n / 40) {
        *p = Vec4::splat(f32::NAN); // not yet placed
    }
    let cv = common::points(62, n, -2.0, 2.0);
    let pb = twin::upload(ctx, "p", &cp).unwrap();
    let vb = twin::upload(ctx, "v", &cv).unwrap();
    let bins = wisp::prims::binning::BinPlan::new(&g.prims, &sim.bins(), &pb, n as u32).unwrap();
    let vel = ctx.storage_buffer("vel", sim.grid().n_cells() as u64 * 16).unwrap();
    twin::poison(ctx, &vel);
    let mut enc = ctx.encoder("bin");
    bins.record(&g.prims, &mut enc);
    ctx.submit_and_wait(enc).unwrap();
    let (spb, svb) = (
        ctx.storage_buffer("sorted_pos", n as u64 * 16).unwrap(),
        ctx.storage_buffer("sorted_vel", n as u64 * 16).unwrap(),
    );
    let p = control_velocity::GatherBinds::KERNEL.pipeline(ctx).unwrap();
    control_velocity::GatherBinds {
        sim: w(&u(ctx, &sim)),
        order: w(&bins.order),
        ctrl_pos: w(&pb),
        ctrl_vel: w(&vb),
        sorted_pos: w(&spb),
        sorted_vel: w(&svb),
    }
    .run(ctx, &p, n)
    .unwrap();
    let cb = wisp::prims::binning::bin(&sim.bins(), &cp);
    let (mut sp, mut sv) = (vec![Vec4::ZERO; n], vec![Vec4::ZERO; n]);
    control_velocity::bin_gather(&sim, &cb.order, &cp, &cv, &mut sp, &mut sv);
    // The binning is exact (a stable sort), so the copies are the twin's bit for bit.
    let bits = |v: &[Vec4]| v.iter().map(|x| x.to_array().map(f32::to_bits)).collect::<Vec<_>>();
    let (gsp, gsv): (Vec<Vec4>, Vec<Vec4>) = (twin::read(ctx, &spb, n).unwrap(), twin::read(ctx, &svb, n).unwrap());
    assert!(
        bits(&gsp) == bits(&sp) && bits(&gsv) == bits(&sv),
        "bin_gather differs from its twin"
    );
    let p = control_velocity::ShepardBinds::KERNEL.pipeline(ctx).unwrap();
    control_velocity::ShepardBinds {
        sim: w(&u(ctx, &sim)),
        ranges: w(&bins.ranges),
        sorted_pos: w(&spb),
        sorted_vel: w(&svb),
        velocity: w(&vel),
    }
    .run(ctx, &p, control_velocity::shepard_threads(&sim))
    .unwrap();
    let mut cvel = vec![Vec4::ZERO; sim.grid().n_cells()];
    control_velocity::shepard(&sim, &cb.ranges, &sp, &sv, &mut cvel);
    let gvel: Vec<Vec4> = twin::read(ctx, &vel, cvel.len()).unwrap();
    twin::assert_close_abs(&format!("r_v {radius}: velocity (up to 2)"), &gvel, &cvel, 1e-4);
    // The kernel does the twin's operations in the twin's order (eight cells
    // a thread, particles outside r_v adding a selected +0), so only a
    // compiler that fuses a multiply and an add could change a bit; a CPU
    // adapter (lavapipe) does not.
    if wisp::backend::is_software(&ctx.info) {
        let bits = |v: &[Vec4]| v.iter().map(|x| x.to_array().map(f32::to_bits)).collect::<Vec<_>>();
        let same = bits(&gvel).iter().zip(bits(&cvel)).filter(|(a, b)| **a == *b).count();
        assert_eq!(same, cvel.len(), "r_v {radius}: cells equal to the twin's bit for bit");
    }
    let nonzero = cvel.iter().filter(|v| **v != Vec4::ZERO).count();
    assert!(
        nonzero > 10_000 && nonzero < cvel.len(),
        "r_v {radius}: covers filled and empty cells: {nonzero}"
    );
}

/// Every integrator (the paper's AB2, forward Euler, midpoint RK2), each its
/// own pipeline, against the twin.
#[test]
fn advection_in_ranges_matches_twin() {
    let Some(g) = common::gpu("advection_in_ranges_matches_twin") else {
        return;
    };
    for it in wisp::scene::Integrator::ALL {
        advection_case(g, it);
    }
}

fn advection_case(g: &common::Gpu, it: wisp::scene::Integrator) {
    let ctx = &g.ctx;
    let sc = scene("");
    let sim = SimParams::from_scene(&sc);
    let grid = sim.grid();
    let m = 1_000_000usize;
    let mut pos = common::points(71, m, -1.1, 1.1);
    for p in pos.iter_mut().step_by(97) {
        *p = Vec4::splat(f32::NAN);
    }
    // A smooth swirling field.
    let vel: Vec<Vec4> = (0..grid.n_cells())
        .map(|i| {
            let x = grid.cell_centre(grid.coord(i));
            Vec4::new(-x.y, x.x, 0.3 * (3.0 * x.x).sin(), 0.0)
        })
        .collect();
    let vb = twin::upload(ctx, "vel", &vel).unwrap();
    // The grid into the texture the kernel reads, by the fill kernel.
    let tex = advect::velocity_texture_for(ctx, sim.grid.dims.to_array()).unwrap();
    let view = tex.create_view(&Default::default());
    let fill = advect::VelocityTextureBinds::KERNEL.pipeline(ctx).unwrap();
    advect::VelocityTextureBinds {
        sim: w(&u(ctx, &sim)),
        velocity: w(&vb),
        texture: &view,
    }
    .run(ctx, &fill, grid.n_cells())
    .unwrap();
    let mut texels = vec![Vec4::NAN; grid.n_cells()];
    advect::velocity_texture(&sim, &vel, &mut texels);
    // The texture read back (rows padded to the copy's 256-byte alignment)
    // holds the twin's texels exactly.
    let [dx, dy, dz] = sim.grid.dims.to_array();
    let row = (dx * 16).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let rb = ctx.storage_buffer("texels", row as u64 * (dy * dz) as u64).unwrap();
    let mut enc = ctx.encoder("texels");
    enc.copy_texture_to_buffer(
        tex.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &rb,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(dy),
            },
        },
        tex.size(),
    );
    ctx.submit_and_wait(enc).unwrap();
    let padded: Vec<Vec4> = twin::read(ctx, &rb, (row / 16 * dy * dz) as usize).unwrap();
    let got: Vec<Vec4> = padded
        .chunks(row as usize / 16)
        .flat_map(|r| r[..dx as usize].to_vec())
        .collect();
    assert!(got
        .iter()
        .zip(&texels)
        .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits)));
    let p = advect::pipeline(ctx, it).unwrap();
    let ranges = [(0usize, 400_000usize), (400_000, 600_000)];
    let bufs: Vec<_> = ranges
        .iter()
        .map(|&(f, l)| {
            (
                twin::upload(ctx, "pos", &pos[f..f + l]).unwrap(),
                twin::upload(ctx, "prev", &vec![Vec4::ZERO; l]).unwrap(),
            )
        })
        .collect();
    let mut cp = pos.clone();
    let mut cv = vec![Vec4::ZERO; m];
    for _step in 0..3 {
        for (&(f, l), (pb, qb)) in ranges.iter().zip(&bufs) {
            let rp = RangeParams {
                first: f as u32,
                len: l as u32,
                group_base: 0,
            };
            advect::AdvectBinds {
                sim: w(&u(ctx, &sim)),
                rp: w(&u(ctx, &rp)),
                velocity: &view,
                positions: w(pb),
                prev_vel: w(qb),
            }
            .run(ctx, &p, l)
            .unwrap();
            advect::advect(&sim, &rp, &texels, &mut cp[f..f + l], &mut cv[f..f + l], it);
        }
    }
    let mut gp = Vec::new();
    for (&(_, l), (pb, _)) in ranges.iter().zip(&bufs) {
        gp.extend(twin::read::<Vec4>(ctx, pb, l).unwrap());
    }
    assert!(same_nan_pattern(&gp, &cp));
    let live: Vec<usize> = (0..m).filter(|&i| cp[i].x.is_finite()).collect();
    twin::assert_close_abs(&format!("{it:?}: advected positions"), &gp, &cp, 1e-5);
    // The texel fetches return the grid's f32s and the weights are the
    // twin's, so a CPU adapter (no fused multiply-adds) moves every particle
    // to the twin's bits.
    if wisp::backend::is_software(&ctx.info) {
        let same = live
            .iter()
            .filter(|&&i| gp[i].to_array().map(f32::to_bits) == cp[i].to_array().map(f32::to_bits))
            .count();
        assert_eq!(same, live.len(), "{it:?}: particles at the twin's bits");
    }
    // Moved inside the grid, still outside it far away (zero velocity there).
    let far = live
        .iter()
        .filter(|&&i| pos[i].truncate().abs().max_element() > 1.02)
        .count();
    assert!(live
        .iter()
        .filter(|&&i| pos[i].truncate().abs().max_element() > 1.02)
        .all(|&i| cp[i].truncate() == pos[i].truncate()));
    assert!(far > 1000);
}

#[test]
fn redistribution_moves_the_same_markers() {
    let Some(g) = common::gpu("redistribution_moves_the_same_markers") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("[control]\ncount = 5000\n[redistribute]\ncount = 300000\nepsilon = 0.05\ntries = 4\n");
    let sim = SimParams::from_scene(&sc);
    let grid = sim.grid();
    let fp = FrameParams::from_scene(&sc, 1);
    let m = sim.n_markers as usize;
    let n = sim.n_controls as usize;
    let cdens = marker_density(&sim).iter().map(|d| d * 0.05).collect::<Vec<_>>();
    let cp = common::points(81, n, -0.5, 0.45);
    let mut pos = common::points(82, m, -1.0, 1.0);
    // Emitted: each emitter's first markers (the box at a rate, the sphere
    // since frame 1): two ranges, not one prefix.
    let emitted = |i: usize| {
        fp.emit.iter().any(|e| {
            let end = (e[0] + e[1]) as usize;
            i >= end - e[3] as usize && i < end
        })
    };
    for (i, p) in pos.iter_mut().enumerate() {
        if !emitted(i) {
            *p = Vec4::splat(f32::NAN);
        }
    }
    // Frame 1: the box's first 240 000 and all the sphere's 100 000.
    assert!(
        emitted(300_000) && !emitted(250_000),
        "the test spans both emitters' ranges"
    );
    let counters = twin::upload(ctx, "counters", &[n as u32 - 7, 0, 0, 0]).unwrap();
    let cpb = twin::upload(ctx, "cp", &cp).unwrap();
    let db = twin::upload(ctx, "dens", &cdens).unwrap();
    let bounds = twin::upload(ctx, "bounds", &[0u32; 8]).unwrap();
    let misses = twin::upload(ctx, "misses", &[0u32; 4]).unwrap();
    let pb = twin::upload(ctx, "pos", &pos).unwrap();
    let vb = twin::upload(ctx, "vel", &vec![Vec4::ONE; m]).unwrap();
    let rpipes = wisp::sim::stages::redistribute::Pipelines::new(ctx).unwrap();
    BoundsBinds {
        sim: w(&u(ctx, &sim)),
        counters: w(&counters),
        ctrl_pos: w(&cpb),
        bounds: w(&bounds),
    }
    .run(ctx, &rpipes.bounds, n)
    .unwrap();
    let rp = RangeParams {
        first: 0,
        len: m as u32,
        group_base: 0,
    };
    RedistributeBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        rp: w(&u(ctx, &rp)),
        counters: w(&counters),
        density: w(&db),
        bounds: w(&bounds),
        positions: w(&pb),
        prev_vel: w(&vb),
        misses: w(&misses),
    }
    .run(ctx, &rpipes.redistribute, fp.redistribute_count as usize)
    .unwrap();
    let mut cb = [0u32; 6];
    control_bounds(&sim, &[n as u32 - 7], &cp, &mut cb);
    assert_eq!(twin::read::<u32>(ctx, &bounds, 6).unwrap(), cb, "bounding box");
    let (mut c_pos, mut c_vel, mut c_miss) = (pos.clone(), vec![Vec4::ONE; m], [0u32]);
    redistribute(
        &sim,
        &fp,
        &rp,
        &[n as u32 - 7],
        &cdens,
        &cb,
        &mut c_pos,
        &mut c_vel,
        &mut c_miss,
    );
    let gp: Vec<Vec4> = twin::read(ctx, &pb, m).unwrap();
    let moved_g: Vec<usize> = (0..m)
        .filter(|&i| gp[i].to_array().map(f32::to_bits) != pos[i].to_array().map(f32::to_bits))
        .collect();
    let moved_c: Vec<usize> = (0..m)
        .filter(|&i| c_pos[i].to_array().map(f32::to_bits) != pos[i].to_array().map(f32::to_bits))
        .collect();
    assert_eq!(moved_g, moved_c, "the same markers move");
    assert_eq!(twin::read::<u32>(ctx, &misses, 1).unwrap()[0], c_miss[0], "misses");
    assert!(
        moved_c.len() > 1000 && c_miss[0] > 0,
        "covers moves and misses: {} moved, {} missed",
        moved_c.len(),
        c_miss[0]
    );
    twin::assert_close_abs("redistributed markers", &gp, &c_pos, 1e-6);
    for &i in &moved_c {
        assert!(cdens[grid.cell_of(c_pos[i].truncate()) as usize] >= sim.epsilon);
    }
    assert!(moved_c.iter().all(|&i| emitted(i)), "only emitted markers are picked");
    assert!(moved_c.iter().any(|&i| i >= 300_000), "from both emitters");
}

#[test]
fn a_moving_target_carries_its_samples_and_the_smoke_follows() {
    let text = r#"
seed = 5
frames = 60
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 48
[[emitter]]
shape = "sphere"
center = [-0.4, 0.0, 0.0]
radius = 0.3
markers = 40000
[control]
count = 2000
[[target]]
shape = "capsule"
radius = 0.2
half_length = 0.25
[[target.keyframe]]
frame = 0
position = [-0.4, 0.0, 0.0]
[[target.keyframe]]
frame = 60
position = [0.4, 0.1, 0.0]
rotation = [0.0, 0.0, 90.0]
scale = 1.2
"#;
    let sc = Scene::parse(text, Path::new("moving.toml")).unwrap();
    let mut sims = vec![wisp::sim::Simulation::twin(&sc).unwrap()];
    if let Some(g) = common::gpu("a_moving_target_carries_its_samples_and_the_smoke_follows") {
        sims.push(wisp::sim::Simulation::gpu(&sc, &g.ctx).unwrap());
    }
    for sim in &mut sims {
        let mut local0: Option<Vec<Vec4>> = None;
        for f in 0..60u32 {
            sim.step().unwrap();
            let (_, targets, _) = sim.controls().unwrap();
            let t = FrameParams::from_scene(&sc, f).target;
            // Samples are fixed in the target's frame: the rigid motion moves them.
            let local: Vec<Vec4> = targets.iter().map(|p| t.to_local(p.truncate()).extend(0.0)).collect();
            match &local0 {
                None => local0 = Some(local),
                Some(l0) => {
                    twin::assert_close_abs(&format!("frame {f}: targets in the target's frame"), &local, l0, 1e-4);
                }
            }
            let centroid = targets.iter().map(|p| p.truncate()).sum::<Vec3>() / targets.len() as f32;
            let pose = sc.targets[0].pose(f).position;
            assert!(
                (centroid - pose).length() < 0.03,
                "frame {f}: target centroid {centroid} vs pose {pose}"
            );
        }
        let markers = sim.markers().unwrap();
        let mc = markers.iter().map(|p| p.truncate()).sum::<Vec3>() / markers.len() as f32;
        assert!(
            (mc - Vec3::new(0.4, 0.1, 0.0)).length() < 0.15,
            "the smoke followed: centroid {mc}"
        );
        assert!(sim.stats().unwrap().inside_fraction > 0.8);
    }
}

/// The per-frame statistics' kernels against their twins: 300 001 marker
/// slots (unemitted NaN ones, emitted ones off in NaN, a partial last
/// workgroup) and every control slot, counts exact, sums to f32 rounding.
#[test]
fn stats_partials_match_twins() {
    use wisp::sim::stages::stats::{control_stats, marker_stats, ControlStatsBinds, MarkerStatsBinds};
    let Some(g) = common::gpu("stats_partials_match_twins") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene("[control]\ncount = 5000\n");
    let sim = SimParams::from_scene(&sc);
    let fp = FrameParams::from_scene(&sc, 3);
    let n = 300_001usize;
    let mut pos = common::points(41, n, -1.2, 1.2);
    let vel = common::points(42, n, -3.0, 3.0);
    for (i, p) in pos.iter_mut().enumerate() {
        match i % 50 {
            0 => *p = Vec4::splat(f32::NAN),               // not emitted
            1 => *p = Vec4::new(f32::NAN, 0.0, 0.0, 1.0),  // emitted, lost
            _ => p.w = if i % 3 == 0 { 0.0 } else { 1.0 }, // emitted
        }
    }
    let rp = RangeParams {
        first: 0,
        len: n as u32,
        group_base: 0,
    };
    let groups = n.div_ceil(256);
    let (pb, vb) = (
        twin::upload(ctx, "pos", &pos).unwrap(),
        twin::upload(ctx, "vel", &vel).unwrap(),
    );
    let parts = ctx.storage_buffer("partials", groups as u64 * 16).unwrap();
    let sdf = ctx.storage_buffer("sdf", 16).unwrap();
    let p = MarkerStatsBinds::KERNEL.pipeline(ctx).unwrap();
    MarkerStatsBinds {
        sim: w(&u(ctx, &sim)),
        frame: w(&u(ctx, &fp)),
        rp: w(&u(ctx, &rp)),
        positions: w(&pb),
        prev_vel: w(&vb),
        partials: w(&parts),
        sdf: w(&sdf),
    }
    .run(ctx, &p, n)
    .unwrap();
    let gp: Vec<Vec4> = twin::read(ctx, &parts, groups).unwrap();
    let mut cp = vec![Vec4::ZERO; groups];
    marker_stats(&sim, &fp, &rp, &pos, &vel, &mut cp, &[]);
    let close =
        |a: Vec4, b: Vec4| a.x == b.x && a.y == b.y && ((a - b).abs().cmple(b.abs() * 1e-5 + Vec4::splat(1e-5))).all();
    for k in 0..groups {
        assert!(
            close(gp[k], cp[k]),
            "marker workgroup {k}: GPU {} twin {}",
            gp[k],
            cp[k]
        );
    }
    assert!(cp.iter().map(|p| p.y).sum::<f32>() > 1000.0 && cp.iter().map(|p| p.x).sum::<f32>() > 1000.0);

    let nc = sim.n_controls as usize;
    let cpos = common::points(43, nc, -1.0, 1.0);
    let tpos = common::points(44, nc, -0.5, 0.5);
    let assign: Vec<u32> = (0..nc as u32).map(|i| (i * 7919) % nc as u32).collect();
    let live = [nc as u32 - 123, 0, 0, 0];
    let cgroups = nc.div_ceil(256);
    let parts = ctx.storage_buffer("cpartials", cgroups as u64 * 16).unwrap();
    let p = ControlStatsBinds::KERNEL.pipeline(ctx).unwrap();
    ControlStatsBinds {
        sim: w(&u(ctx, &sim)),
        counters: w(&twin::upload(ctx, "counters", &live).unwrap()),
        ctrl_pos: w(&twin::upload(ctx, "cpos", &cpos).unwrap()),
        targets: w(&twin::upload(ctx, "tpos", &tpos).unwrap()),
        assign: w(&twin::upload(ctx, "assign", &assign).unwrap()),
        partials: w(&parts),
    }
    .run(ctx, &p, nc)
    .unwrap();
    let gp: Vec<Vec4> = twin::read(ctx, &parts, cgroups).unwrap();
    let mut cp = vec![Vec4::ZERO; cgroups];
    control_stats(&sim, &live, &cpos, &tpos, &assign, &mut cp);
    for k in 0..cgroups {
        assert!(
            close(gp[k], cp[k]),
            "control workgroup {k}: GPU {} twin {}",
            gp[k],
            cp[k]
        );
    }
    assert_eq!(cp.iter().map(|p| p.y).sum::<f32>(), live[0] as f32);
}
