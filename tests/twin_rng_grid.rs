//! The shared WGSL hash and grid code against their Rust twins.

mod common;
use glam::{UVec3, Vec3, Vec4};
use wisp::prims::testing::{self, RngParams};
use wisp::Grid;

#[test]
fn hash_agrees_bit_for_bit_on_two_million_counters() {
    let Some(g) = common::gpu("hash_agrees_bit_for_bit_on_two_million_counters") else {
        return;
    };
    let n = 2_000_003u32; // past 10^6, odd, spans several 2^20 seed steps
    for seed in [0u32, 0xdead_beef] {
        let (h, x, f) = testing::rng_fill_gpu(&g.prims, seed, n).unwrap();
        let mut ch = vec![0u32; n as usize];
        let mut cx = vec![0u32; n as usize];
        let mut cf = vec![0f32; n as usize];
        testing::rng_fill(&RngParams { seed, n }, &mut ch, &mut cx, &mut cf);
        let first_bad = (0..n as usize).find(|&i| h[i] != ch[i] || x[i] != cx[i] || f[i].to_bits() != cf[i].to_bits());
        assert_eq!(first_bad, None, "seed {seed}: first mismatch");
    }
}

#[test]
fn grid_sampling_and_cell_lookup_agree() {
    let Some(g) = common::gpu("grid_sampling_and_cell_lookup_agree") else {
        return;
    };
    // Odd dims and an offset origin, points inside, on and beyond the boundary.
    let grid = Grid::new(Vec3::new(-1.0, -0.5, 0.25), 0.05, UVec3::new(40, 23, 31)).unwrap();
    let mut pts = common::points(3, 200_000, -1.3, 1.4);
    pts.push(Vec4::new(f32::NAN, 0.0, 0.5, 0.0));
    pts.push(Vec4::new(f32::INFINITY, 0.0, 0.5, 0.0));
    pts.push(grid.origin.extend(0.0));
    pts.push(grid.max_corner().extend(0.0));
    let vals: Vec<f32> = common::u32s(4, grid.n_cells())
        .iter()
        .map(|&h| wisp::rng::u01(h) * 2.0 - 0.5)
        .collect();
    let (gs, gc) = testing::grid_sample_gpu(&g.prims, &grid, &pts, &vals).unwrap();
    let mut cs = vec![0f32; pts.len()];
    let mut cc = vec![0u32; pts.len()];
    testing::grid_sample(&grid, &pts, &vals, &mut cs, &mut cc);
    assert_eq!(gc, cc, "cell lookup must be exact");
    // Sampling is a weighted sum of values of either sign; error relative to
    // the largest value the weights mix.
    wisp::twin::assert_close_abs("grid samples", &gs, &cs, 1e-5);
    assert!(gs.iter().all(|v| v.is_finite()));
    assert!(
        cc.iter().filter(|&&c| c == grid.n_cells() as u32).count() > 1000,
        "test must cover outside points"
    );
}
