//! The volume export's kernels against their twins: block flags and the
//! gather exactly (pure integer decisions and copies), the whole export
//! density (exact splat, tent blur within float rounding) at real sizes.

mod common;
use glam::{UVec3, Vec3, Vec4};
use wisp::twin::{self, Bind};
use wisp::volume::{self, ActiveBlocks, VolumeParams, VolumePipelines};
use wisp::Grid;

fn pipes(g: &common::Gpu) -> &'static VolumePipelines {
    static P: std::sync::OnceLock<VolumePipelines> = std::sync::OnceLock::new();
    P.get_or_init(|| VolumePipelines::new(&g.ctx).expect("volume pipelines"))
}

/// A density with a dense ball, scattered cells, −0.0 and the grid's far edges touched.
fn density(grid: &Grid, seed: u32) -> Vec<f32> {
    let mut s = wisp::rng::Stream::new(seed, wisp::rng::stage::TEST);
    let last = grid.dims - UVec3::ONE;
    (0..grid.n_cells())
        .map(|i| {
            let c = grid.coord(i);
            let r = (c.as_vec3() - grid.dims.as_vec3() * 0.3).length();
            if r < 10.0 || c == last {
                s.range(0.01, 40.0)
            } else if s.next_u32() % 3000 == 0 {
                1e-7
            } else if i % 3 == 0 {
                -0.0
            } else {
                0.0
            }
        })
        .collect()
}

#[test]
fn volume_blocks_and_gather_kernels_match_twins_exactly() {
    let Some(g) = common::gpu("volume_blocks_and_gather_kernels_match_twins_exactly") else {
        return;
    };
    let grid = Grid::new(Vec3::ZERO, 0.1, UVec3::new(100, 37, 61)).unwrap();
    let d = density(&grid, 5);
    let p = VolumeParams::new(&grid);
    let nb = p.n_blocks as usize;
    let dbuf = twin::upload(&g.ctx, "density", &d).unwrap();

    // Blocks: flags and (unscanned) offsets.
    let flags = g.ctx.storage_buffer("flags", nb as u64 * 4).unwrap();
    let offsets = g.ctx.storage_buffer("offsets", nb as u64 * 4).unwrap();
    twin::poison(&g.ctx, &flags);
    twin::poison(&g.ctx, &offsets);
    twin::run_kernel(
        &g.ctx,
        &pipes(g).blocks,
        "volume_blocks",
        &[
            Bind::Uniform(&wisp::gpu::uniform_bytes(&p)),
            Bind::Buffer(&dbuf),
            Bind::Buffer(&flags),
            Bind::Buffer(&offsets),
        ],
        wisp::prims::groups(nb, volume::BLOCKS_WORKGROUP),
    )
    .unwrap();
    let mut cf = vec![0u32; nb];
    let mut co = vec![0u32; nb];
    volume::volume_blocks(&p, &d, &mut cf, &mut co);
    assert_eq!(twin::read::<u32>(&g.ctx, &flags, nb).unwrap(), cf);
    assert_eq!(twin::read::<u32>(&g.ctx, &offsets, nb).unwrap(), co);
    let active = cf.iter().filter(|&&f| f == 1).count();
    assert!(active > 10 && active < nb / 2, "{active} of {nb} blocks");

    // Gather, from the twin's scanned offsets.
    let count = wisp::prims::scan::exclusive_scan(&mut co) as usize;
    twin::write(&g.ctx, &offsets, &co);
    let packed = g.ctx.storage_buffer("packed", (count * 512 * 4) as u64).unwrap();
    let ids = g.ctx.storage_buffer("ids", (count * 4) as u64).unwrap();
    twin::poison(&g.ctx, &packed);
    twin::poison(&g.ctx, &ids);
    twin::run_kernel(
        &g.ctx,
        &pipes(g).gather,
        "volume_gather",
        &[
            Bind::Uniform(&wisp::gpu::uniform_bytes(&p)),
            Bind::Buffer(&dbuf),
            Bind::Buffer(&flags),
            Bind::Buffer(&offsets),
            Bind::Buffer(&packed),
            Bind::Buffer(&ids),
        ],
        wisp::prims::groups(nb * 512, volume::GATHER_WORKGROUP),
    )
    .unwrap();
    let mut cp = vec![0f32; count * 512];
    let mut ci = vec![0u32; count];
    volume::volume_gather(&p, &d, &cf, &co, &mut cp, &mut ci);
    let gp: Vec<f32> = twin::read(&g.ctx, &packed, count * 512).unwrap();
    assert!(
        gp.iter().zip(&cp).all(|(a, b)| a.to_bits() == b.to_bits()),
        "packed values"
    );
    assert_eq!(twin::read::<u32>(&g.ctx, &ids, count).unwrap(), ci);

    // The host plan (blocks, scan, gather, readback of the active blocks only),
    // outputs poisoned first.
    let plan = volume::BlocksPlan::new(&g.ctx, &g.prims, pipes(g), &dbuf, &grid).unwrap();
    for b in [&plan.flags, &plan.offsets, &plan.packed, &plan.block_ids] {
        twin::poison(&g.ctx, b);
    }
    let mut enc = g.ctx.encoder("test");
    plan.record(&g.prims, pipes(g), &mut enc);
    g.ctx.submit_and_wait(enc).unwrap();
    let got = plan.read(&g.ctx).unwrap();
    let want = ActiveBlocks::from_dense(&grid, &d).unwrap();
    assert_eq!(got.ids, want.ids);
    assert!(got
        .values
        .iter()
        .zip(&want.values)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    let once = volume::blocks_gpu(&g.ctx, &g.prims, pipes(g), &dbuf, &grid).unwrap();
    assert_eq!(once, want);
}

fn markers(seed: u32, n: usize) -> Vec<Vec4> {
    // A dense clump, a thin spread over the whole domain, some beyond it, and
    // not-yet-emitted (NaN) slots.
    let mut pts = common::points(seed, n * 7 / 10, -0.3, 0.2);
    pts.extend(common::points(seed + 1, n * 3 / 10 - 100, -1.1, 1.1));
    pts.extend(std::iter::repeat_n(Vec4::splat(f32::NAN), 100));
    pts
}

#[test]
fn export_density_of_a_million_markers_matches_twin() {
    let Some(g) = common::gpu("export_density_of_a_million_markers_matches_twin") else {
        return;
    };
    for (grid, radius, n) in [
        (Grid::cube(-1.0, 2.0, 64).unwrap(), 3, 1_000_000),
        // Finer than a simulation grid, not a multiple of 8, wide kernel.
        (
            Grid::new(Vec3::splat(-1.0), 2.0 / 150.0, UVec3::new(150, 75, 113)).unwrap(),
            9,
            300_000,
        ),
    ] {
        let pts = markers(radius, n);
        let buf = twin::upload(&g.ctx, "markers", &pts).unwrap();
        let buf = wisp::SplitBuffer::wrap(&g.ctx, "markers", &buf, 16, pts.len() as u64, 1).unwrap();
        let got =
            volume::density_blocks_gpu(&g.ctx, &g.prims, pipes(g), &buf, pts.len() as u32, &grid, radius).unwrap();
        let want = ActiveBlocks::from_dense(&grid, &volume::density_cpu(&grid, radius, &pts).unwrap()).unwrap();
        assert_eq!(got.ids, want.ids, "{}: the same blocks", grid.dims);
        // Zero exactly where the twin is zero: the same active voxels.
        let zeros = |v: &[f32]| v.iter().map(|x| *x == 0.0).collect::<Vec<_>>();
        assert_eq!(
            zeros(&got.values),
            zeros(&want.values),
            "{}: the same active voxels",
            grid.dims
        );
        twin::assert_close(&format!("{}", grid.dims), &got.values, &want.values, 1e-6, 1e-6);
        assert!(want.ids.len() > 50, "{} blocks", want.ids.len());
    }
}

#[test]
fn a_density_plan_reused_for_new_positions_matches_twin() {
    let Some(g) = common::gpu("a_density_plan_reused_for_new_positions_matches_twin") else {
        return;
    };
    // One plan, as the exporter keeps it across frames: the second run must
    // show only the second set of markers (nothing left from the first).
    let grid = Grid::cube(-1.0, 2.0, 72).unwrap();
    let first = markers(40, 200_000);
    let second: Vec<Vec4> = markers(41, 200_000)
        .iter()
        .map(|p| *p + Vec4::new(0.5, 0.6, 0.0, 0.0))
        .collect();
    let buf = twin::upload(&g.ctx, "markers", &first).unwrap();
    let split = wisp::SplitBuffer::wrap(&g.ctx, "markers", &buf, 16, first.len() as u64, 1).unwrap();
    let plan = volume::DensityPlan::new(&g.ctx, &g.prims, pipes(g), &split, first.len() as u32, &grid, 4).unwrap();
    for (pts, tag) in [(&first, "first"), (&second, "second")] {
        twin::write(&g.ctx, &buf, pts);
        twin::poison(&g.ctx, &plan.density);
        twin::poison(&g.ctx, &plan.blocks.packed);
        let got = plan.run(&g.ctx, &g.prims, pipes(g)).unwrap();
        let want = ActiveBlocks::from_dense(&grid, &volume::density_cpu(&grid, 4, pts).unwrap()).unwrap();
        assert_eq!(got.ids, want.ids, "{tag}");
        twin::assert_close(tag, &got.values, &want.values, 1e-6, 1e-6);
    }
}
