//! Exclusive scan, radix sort, float keys and binning against their twins and
//! against plain CPU references, exactly.

mod common;
use glam::{UVec3, Vec3};
use wisp::prims::binning::{self, BinPlan};
use wisp::prims::scan::{self, ScanPlan};
use wisp::prims::sort::{self, FloatKeyPlan, SortPlan};
use wisp::{twin, Grid};

fn gpu_scan(g: &common::Gpu, data: &[u32]) -> (Vec<u32>, u32) {
    let buf = twin::upload(&g.ctx, "scan.data", data).unwrap();
    let plan = ScanPlan::new(&g.prims, &buf, data.len() as u64).unwrap();
    twin::poison(&g.ctx, &plan.total);
    let mut enc = g.ctx.encoder("test");
    plan.record(&g.prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    (
        twin::read(&g.ctx, &buf, data.len()).unwrap(),
        twin::read::<u32>(&g.ctx, &plan.total, 1).unwrap()[0],
    )
}

fn reference_scan(data: &[u32]) -> (Vec<u32>, u32) {
    let mut acc = 0u32;
    let out = data
        .iter()
        .map(|&x| {
            let v = acc;
            acc = acc.wrapping_add(x);
            v
        })
        .collect();
    (out, acc)
}

#[test]
fn scan_is_exact_at_odd_and_round_sizes() {
    let Some(g) = common::gpu("scan_is_exact_at_odd_and_round_sizes") else {
        return;
    };
    for n in [0usize, 1, 2, 255, 2047, 2048, 2049, 100_000, 1_000_003, 2048 * 2048 + 1] {
        // Full-range values so the sum wraps: wrapping addition must be exact too.
        let data = common::u32s(n as u32, n);
        let want = reference_scan(&data);
        let got = gpu_scan(g, &data);
        assert!(got == want, "n = {n}");
        let mut twin_data = data.clone();
        assert_eq!(scan::exclusive_scan(&mut twin_data), want.1);
        assert!(twin_data == want.0, "twin n = {n}");
    }
}

#[test]
fn scan_of_2_pow_26_spans_several_bindings() {
    let Some(g) = common::gpu("scan_of_2_pow_26_spans_several_bindings") else {
        return;
    };
    let n = 1usize << 26; // 256 MiB: twice lavapipe's 128 MiB binding limit
    let data: Vec<u32> = common::u32s(26, n).iter().map(|x| x & 0xff).collect();
    let (out, total) = gpu_scan(g, &data);
    let (want, want_total) = reference_scan(&data);
    assert_eq!(total, want_total);
    let bad = out.iter().zip(&want).position(|(a, b)| a != b);
    assert_eq!(bad, None, "first mismatch");
}

/// Keys sets that break naive sorts.
fn hard_keys(n: usize, seed: u32) -> Vec<(&'static str, Vec<u32>)> {
    let r = common::u32s(seed, n);
    vec![
        ("random", r.clone()),
        ("all equal", vec![0x1234_5678; n]),
        ("sorted", (0..n as u32).collect()),
        ("reversed", (0..n as u32).rev().collect()),
        ("top bits only", r.iter().map(|x| x & 0xff00_0000).collect()),
        ("low bits only", r.iter().map(|x| x & 0x3).collect()),
        (
            "max and zero",
            r.iter().map(|x| if x & 1 == 0 { u32::MAX } else { 0 }).collect(),
        ),
    ]
}

fn gpu_sort(g: &common::Gpu, keys: &[u32], values: Option<&[u32]>, bits: u32) -> (Vec<u32>, Option<Vec<u32>>) {
    gpu_sort_with(g, &g.prims, keys, values, bits)
}

fn gpu_sort_with(
    g: &common::Gpu,
    prims: &wisp::Primitives,
    keys: &[u32],
    values: Option<&[u32]>,
    bits: u32,
) -> (Vec<u32>, Option<Vec<u32>>) {
    let n = keys.len();
    let kb = twin::upload(&g.ctx, "keys", keys).unwrap();
    let vb = values.map(|v| twin::upload(&g.ctx, "values", v).unwrap());
    let plan = SortPlan::new(prims, &kb, vb.as_ref(), n as u32, bits).unwrap();
    plan.hist.fill_u32(&g.ctx, twin::POISON);
    let mut enc = g.ctx.encoder("test");
    plan.record(prims, &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let k = twin::read(&g.ctx, &kb, n).unwrap();
    let v = vb.map(|b| twin::read(&g.ctx, &b, n).unwrap());
    (k, v)
}

fn check_sort(g: &common::Gpu, name: &str, keys: &[u32], bits: u32) {
    let n = keys.len();
    let mask = if bits == 32 { u32::MAX } else { (1u32 << bits) - 1 };
    let mut want: Vec<(u32, u32)> = keys.iter().copied().zip(0..n as u32).collect();
    want.sort_by_key(|&(k, _)| k & mask); // std's stable sort is the reference
    let vals: Vec<u32> = (0..n as u32).collect();
    // Every ranking the device runs (all three on lavapipe).
    for prims in g.sort_prims() {
        let r = prims.ranking.name();
        let (k, v) = gpu_sort_with(g, prims, keys, Some(&vals), bits);
        let got: Vec<(u32, u32)> = k.into_iter().zip(v.unwrap()).collect();
        assert!(
            got == want,
            "{name}, n = {n}, {bits} bits, {r} ranking: key-value sort differs from std stable sort"
        );
        let (k, _) = gpu_sort_with(g, prims, keys, None, bits);
        assert!(
            k.iter().zip(&want).all(|(a, b)| *a == b.0),
            "{name}, n = {n}, {bits} bits, {r} ranking: keys-only sort"
        );
    }
}

#[test]
fn sort_small_and_odd_sizes_on_hard_keys() {
    let Some(g) = common::gpu("sort_small_and_odd_sizes_on_hard_keys") else {
        return;
    };
    // lavapipe (CI's adapter) is a CPU adapter with subgroups of 8: it picks
    // the serial ranking and runs the other two, so CI holds all three
    // kernels to the reference.
    if g.ctx.info.name.contains("llvmpipe") && std::env::var("WISP_SORT_RANKING").is_err() {
        assert_eq!(g.prims.ranking, sort::Ranking::Serial);
        assert_eq!(g.sort_prims().len(), 3);
    }
    for n in [0usize, 1, 2, 255, 256, 257, 4095, 4096, 4097, 100_000] {
        for (name, keys) in hard_keys(n, n as u32 + 1) {
            check_sort(g, name, &keys, 32);
        }
    }
}

#[test]
fn sort_a_million_on_hard_keys_and_fewer_bits() {
    let Some(g) = common::gpu("sort_a_million_on_hard_keys_and_fewer_bits") else {
        return;
    };
    for (name, keys) in hard_keys(1_000_000, 99) {
        check_sort(g, name, &keys, 32);
    }
    let keys = common::u32s(7, 1_000_000);
    // 16-bit keys sort in two passes (high bits ignored), 12 and 20 in odd pass counts.
    for bits in [16, 12, 20, 24, 1] {
        check_sort(g, "random, fewer bits", &keys, bits);
    }
}

#[test]
fn sort_four_million_key_value_pairs_exactly() {
    let Some(g) = common::gpu("sort_four_million_key_value_pairs_exactly") else {
        return;
    };
    let n = 4_000_037;
    let keys = common::u32s(4, n);
    check_sort(g, "random", &keys, 32);
    // Many duplicates: stability matters for every element.
    let dup: Vec<u32> = keys.iter().map(|k| k % 1000).collect();
    check_sort(g, "1000 distinct", &dup, 32);
    // The twin's own passes agree too.
    let mut tk = keys.clone();
    let mut tv: Vec<u32> = (0..n as u32).collect();
    sort::radix_sort(&mut tk, Some(&mut tv), 32);
    let (gk, gv) = gpu_sort(g, &keys, Some(&(0..n as u32).collect::<Vec<_>>()), 32);
    assert!(gk == tk && gv.unwrap() == tv);
}

#[test]
fn float_keys_sort_depths_in_order() {
    let Some(g) = common::gpu("float_keys_sort_depths_in_order") else {
        return;
    };
    let mut vals: Vec<f32> = common::u32s(8, 300_000)
        .iter()
        .map(|&h| (wisp::rng::u01(h) - 0.5) * 1e4)
        .collect();
    vals.extend([
        f32::INFINITY,
        f32::NEG_INFINITY,
        -0.0,
        0.0,
        f32::MIN_POSITIVE,
        -f32::MIN_POSITIVE,
        1e-45,
        -1e-45,
    ]);
    let n = vals.len();
    for descending in [false, true] {
        let vb = twin::upload(&g.ctx, "depth", &vals).unwrap();
        let kb = g.ctx.storage_buffer("keys", n as u64 * 4).unwrap();
        let ib = twin::upload(&g.ctx, "idx", &(0..n as u32).collect::<Vec<_>>()).unwrap();
        twin::poison(&g.ctx, &kb);
        let fk = FloatKeyPlan::new(&g.prims, &vb, &kb, n as u32, descending).unwrap();
        let sp = SortPlan::new(&g.prims, &kb, Some(&ib), n as u32, 32).unwrap();
        let mut enc = g.ctx.encoder("test");
        fk.record(&g.prims, &mut enc);
        sp.record(&g.prims, &mut enc);
        g.ctx.submit_and_wait(enc).unwrap();
        let keys: Vec<u32> = twin::read(&g.ctx, &kb, n).unwrap();
        let idx: Vec<u32> = twin::read(&g.ctx, &ib, n).unwrap();
        // Twin keys, then a stable sort of them, is the same permutation.
        let mut ck = vec![0u32; n];
        sort::float_keys(
            &sort::FloatKeyParams {
                n: n as u32,
                descending: descending as u32,
            },
            &vals,
            &mut ck,
        );
        let mut want: Vec<u32> = (0..n as u32).collect();
        want.sort_by_key(|&i| ck[i as usize]);
        assert_eq!(idx, want);
        let sorted: Vec<f32> = idx.iter().map(|&i| vals[i as usize]).collect();
        let ordered = sorted
            .windows(2)
            .all(|w| if descending { w[0] >= w[1] } else { w[0] <= w[1] });
        assert!(ordered, "descending = {descending}");
        assert!(keys.windows(2).all(|w| w[0] <= w[1]));
    }
}

#[test]
fn binning_matches_twin_exactly() {
    let Some(g) = common::gpu("binning_matches_twin_exactly") else {
        return;
    };
    let grid = Grid::new(Vec3::new(-1.0, -1.0, -1.0), 2.0 / 64.0, UVec3::new(64, 64, 64)).unwrap();
    for (n, lo, hi) in [
        (0usize, -1.0, 1.0),
        (1, -1.0, 1.0),
        (1_000_000, -1.1, 1.1),
        (200_000, 0.0, 0.05),
    ] {
        let mut pts = common::points(n as u32, n, lo, hi);
        if n > 1 {
            pts[n / 2].x = f32::NAN;
        }
        let pb = twin::upload(&g.ctx, "points", &pts).unwrap();
        let plan = BinPlan::new(&g.prims, &grid, &pb, n as u32).unwrap();
        for b in [&plan.keys, &plan.order, &plan.ranges] {
            twin::poison(&g.ctx, b);
        }
        let mut enc = g.ctx.encoder("test");
        plan.record(&g.prims, &mut enc);
        g.ctx.submit_and_wait(enc).unwrap();
        let got = binning::Bins {
            keys: twin::read(&g.ctx, &plan.keys, n).unwrap(),
            order: twin::read(&g.ctx, &plan.order, n).unwrap(),
            ranges: twin::read(&g.ctx, &plan.ranges, 2 * grid.n_cells()).unwrap(),
        };
        let want = binning::bin(&grid, &pts);
        assert!(got == want, "n = {n}");
        // And the table means what it says.
        for c in 0..grid.n_cells() {
            let (s, e) = (want.ranges[2 * c] as usize, want.ranges[2 * c + 1] as usize);
            for &i in &want.order[s..e] {
                assert_eq!(grid.cell_of(pts[i as usize].truncate()) as usize, c);
            }
        }
        let binned: usize = (0..grid.n_cells())
            .map(|c| (want.ranges[2 * c + 1] - want.ranges[2 * c]) as usize)
            .sum();
        let inside = pts
            .iter()
            .filter(|p| grid.cell_of(p.truncate()) < grid.n_cells() as u32)
            .count();
        assert_eq!(binned, inside);
    }
}

#[test]
fn runnable_rankings_put_the_devices_own_first_and_leave_out_what_it_cannot_run() {
    let Some(g) = common::gpu("runnable_rankings_put_the_devices_own_first_and_leave_out_what_it_cannot_run") else {
        return;
    };
    use sort::Ranking;
    let (f, info) = (g.ctx.features(), g.ctx.info.clone());
    let own = g.prims.ranking;
    let all = Ranking::runnable(own, f, &info);
    // The device's own, chosen by Primitives::new, runs.
    assert_eq!(all[0], own);
    for r in Ranking::ALL {
        let n = all.iter().filter(|x| **x == r).count();
        assert_eq!(n, usize::from(r.supported(f, &info)), "{r:?} listed {n} times");
    }
    // An adapter whose subgroups are too small runs the other two only.
    let small = wgpu::AdapterInfo {
        subgroup_min_size: 4,
        ..info
    };
    assert_eq!(
        Ranking::runnable(Ranking::Subgroup, f, &small),
        vec![Ranking::Portable, Ranking::Serial]
    );
    // Asking for a ranking the adapter cannot run names it and what it runs
    // (the check Primitives::with_ranking makes).
    let e = Ranking::Subgroup.check(f, &small).unwrap_err().to_string();
    assert!(e.contains("subgroup") && e.contains("portable, serial"), "{e}");
    assert!(Ranking::Serial.check(f, &small).is_ok());
    for r in Ranking::runnable(own, f, &g.ctx.info) {
        assert!(wisp::prims::Primitives::with_ranking(&g.ctx, r).is_ok(), "{r:?}");
    }
}
