//! The colour kernels against their CPU twins on seeded random input at real
//! sizes: `emit_color.wgsl` (each emitted marker takes its emitter's colour)
//! exactly, in two marker ranges as markers beyond one binding are processed.

mod common;
use common::{u, w};
use std::path::Path;
use wisp::scene::Scene;
use wisp::sim::params::*;
use wisp::sim::stages::color::{emit_color, pack, palette, EmitColorBinds};
use wisp::twin;

/// Three emitters, two at a rate and one starting late, each its own colour.
fn scene() -> Scene {
    let text = r#"
seed = 11
frames = 50
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "box"
center = [0.0, -0.4, 0.0]
size = [1.2, 0.8, 1.2]
markers = 300000
rate = 120000
color = [1.0, 0.1, 0.0]
[[emitter]]
shape = "sphere"
center = [0.3, 0.3, 0.2]
radius = 0.3
markers = 100000
start_frame = 1
color = [0.0, 0.2, 1.0]
[[emitter]]
shape = "sphere"
center = [-0.3, 0.3, 0.2]
radius = 0.3
markers = 200000
rate = 70000
start_frame = 2
[[target]]
shape = "sphere"
radius = 0.5
[[target.keyframe]]
frame = 0
position = [0.0, 0.0, 0.0]
"#;
    Scene::parse(text, Path::new("test.toml")).unwrap()
}

#[test]
fn emit_color_matches_twin() {
    let Some(g) = common::gpu("emit_color_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let sc = scene();
    let pal = palette(&sc);
    // The third emitter has no colour: render.color's default.
    assert_eq!(pal[2], pack(wisp::scene::spec::RENDER_COLOR.vec3()));
    let sim = SimParams::from_scene(&sc);
    let m = sim.n_markers as usize;
    let pipe = EmitColorBinds::KERNEL.pipeline(ctx).unwrap();
    let palb = twin::upload(ctx, "palette", &pal).unwrap();
    // Poisoned: a slot the kernel must not write keeps the poison on both sides.
    let colors = ctx.storage_buffer("colors", m as u64 * 4).unwrap();
    twin::poison(ctx, &colors);
    let mut cc = vec![twin::POISON; m];
    let half = (m / 2) as u32 + 777;
    for frame in 0..5 {
        let fp = FrameParams::from_scene(&sc, frame);
        for (first, len) in [(0, half), (half, m as u32 - half)] {
            let rp = RangeParams {
                first,
                len,
                group_base: 0,
            };
            let cr = ctx.storage_buffer("colors.range", len as u64 * 4).unwrap();
            let mut enc = ctx.encoder("copy");
            enc.copy_buffer_to_buffer(&colors, first as u64 * 4, &cr, 0, len as u64 * 4);
            ctx.submit_and_wait(enc).unwrap();
            EmitColorBinds {
                frame: w(&u(ctx, &fp)),
                rp: w(&u(ctx, &rp)),
                palette: w(&palb),
                colors: w(&cr),
            }
            .run(ctx, &pipe, fp.emit_count() as usize)
            .unwrap();
            let mut enc = ctx.encoder("copy");
            enc.copy_buffer_to_buffer(&cr, 0, &colors, first as u64 * 4, len as u64 * 4);
            ctx.submit_and_wait(enc).unwrap();
            let r = first as usize..(first + len) as usize;
            emit_color(&fp, &rp, &pal, &mut cc[r]);
        }
    }
    let gc: Vec<u32> = twin::read(ctx, &colors, m).unwrap();
    // Exact: integers copied.
    let first = (0..m).find(|&i| gc[i] != cc[i]);
    assert_eq!(first, None, "marker colours differ first at slot {first:?}");
    // What the twin wrote is right: every emitted slot holds its emitter's
    // colour, every slot not yet emitted the poison.
    let emitted = sc.emitted_through(4) as usize;
    assert_eq!(cc.iter().filter(|&&c| c != twin::POISON).count(), emitted);
    let mut base = 0usize;
    for (e, em) in sc.emitters.iter().enumerate() {
        let (first, count) = sc.emission(e, 4);
        let done = (first + count) as usize;
        assert!(cc[base..done].iter().all(|&c| c == pal[e]), "emitter {e}");
        assert!(cc[done..base + em.markers as usize].iter().all(|&c| c == twin::POISON));
        base += em.markers as usize;
    }
}

/// `color_splat.wgsl` against its twin on 600 000 seeded random markers
/// (some outside the grid, some NaN) with random colours, every channel,
/// exactly (integer sums); then the whole GPU colour chain (splat, blur,
/// gather of the density's blocks) against the CPU's, within the blur's float
/// rounding.
#[test]
fn color_splat_and_channels_match_twin() {
    use wisp::volume::*;
    let Some(g) = common::gpu("color_splat_and_channels_match_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let grid = wisp::Grid::cube(-1.0, 2.0, 40).unwrap();
    let n = 600_000usize;
    let mut pts = common::points(21, n, -1.1, 1.1);
    for p in pts.iter_mut().step_by(97) {
        *p = glam::Vec4::splat(f32::NAN);
    }
    let cols: Vec<u32> = common::u32s(22, n).into_iter().map(|c| c | 0xff00_0000).collect();
    let pipe = ColorSplatBinds::KERNEL.pipeline(ctx).unwrap();
    let pb = twin::upload(ctx, "points", &pts).unwrap();
    let cb = twin::upload(ctx, "colors", &cols).unwrap();
    let shift = color_shift(n as u64);
    assert_eq!(shift, 0, "full 8-bit precision at this count");
    for channel in 0..4 {
        let p = ColorSplatParams {
            grid: grid.gpu(),
            n: n as u32,
            channel,
            shift,
        };
        let fixed = ctx.storage_buffer("fixed", grid.n_cells() as u64 * 4).unwrap();
        let status = ctx.storage_buffer("status", 16).unwrap();
        ColorSplatBinds {
            params: w(&u(ctx, &p)),
            points: w(&pb),
            colors: w(&cb),
            grid: w(&fixed),
            status: w(&status),
        }
        .run(ctx, &pipe, n)
        .unwrap();
        let mut want = vec![0i32; grid.n_cells()];
        let mut st = [0u32];
        color_splat(&p, &pts, &cols, &mut want, &mut st);
        let got: Vec<i32> = twin::read(ctx, &fixed, grid.n_cells()).unwrap();
        let first = (0..want.len()).find(|&i| got[i] != want[i]);
        assert_eq!(first, None, "channel {channel}: first differing cell {first:?}");
        assert_eq!(twin::read::<u32>(ctx, &status, 1).unwrap()[0], 0);
        assert_eq!(st[0], 0);
        // Every marker inside the grid counted once: the weight channel
        // sums to 255 per marker inside.
        if channel == 3 {
            let inside = pts
                .iter()
                .filter(|p| grid.cell_of(p.truncate()) < grid.n_cells() as u32)
                .count();
            assert_eq!(want.iter().map(|&v| v as i64).sum::<i64>(), 255 * inside as i64);
        }
    }

    // The chain: a simulation's own buffers (one layout) through ColorPlan.
    let layout = wisp::Layout::new(ctx, n as u64).unwrap();
    let ps = wisp::split::SplitBuffer::upload(ctx, "points", &layout, &pts).unwrap();
    let cs = wisp::split::SplitBuffer::upload(ctx, "colors", &layout, &cols).unwrap();
    let prims = wisp::Primitives::shared(ctx).unwrap();
    let pipes = VolumePipelines::shared(ctx).unwrap();
    let radius = 2;
    let dplan = DensityPlan::new(ctx, &prims, &pipes, &ps, n as u32, &grid, radius).unwrap();
    let blocks = dplan.run(ctx, &prims, &pipes).unwrap();
    let cplan = ColorPlan::new(ctx, &prims, &pipes, &ps, &cs, n as u32, &dplan, radius).unwrap();
    let gch = cplan.run(ctx, &prims, &pipes, blocks.ids.len()).unwrap();
    let cpu_blocks = ActiveBlocks::from_dense(&grid, &density_cpu(&grid, radius, &pts).unwrap()).unwrap();
    assert_eq!(blocks.ids, cpu_blocks.ids, "the same active blocks");
    let cch = color_channels_cpu(&cpu_blocks, radius, &pts, &cols).unwrap();
    for ch in 0..4 {
        twin::assert_close(&format!("blurred colour channel {ch}"), &gch[ch], &cch[ch], 1.0, 1e-5);
    }
    let (gg, cg) = (
        color_grid(&blocks, &gch, [0.5; 3], false).unwrap(),
        color_grid(&cpu_blocks, &cch, [0.5; 3], false).unwrap(),
    );
    let gv: Vec<[f32; 3]> = gg.active_voxels().map(|(_, v)| v).collect();
    let cv: Vec<[f32; 3]> = cg.active_voxels().map(|(_, v)| v).collect();
    twin::assert_close_abs("colour grid", &gv, &cv, 1e-5);
    // Random colours average to about mid-grey where many markers meet.
    let mid = cv.iter().filter(|c| c.iter().all(|&x| (x - 0.5).abs() < 0.1)).count();
    assert!(mid > cv.len() / 2, "{mid} of {} voxels near grey", cv.len());
}

/// `composite_gather_color.wgsl` against its twin: a window of 300 000 slots
/// of a shuffled order over 700 000 markers, gathered piece by piece from two
/// pieces of the colours (as the compositor does when markers span several
/// bindings), exactly; slots whose marker is in neither piece keep the poison.
#[test]
fn composite_gather_color_matches_twin() {
    use wisp::sim::stages::render::composite::{composite_gather_color, GatherColorBinds, GatherParams};
    let Some(g) = common::gpu("composite_gather_color_matches_twin") else {
        return;
    };
    let ctx = &g.ctx;
    let n = 700_000u32;
    let mut order: Vec<u32> = (0..n).collect();
    order.sort_by_key(|&i| wisp::rng::hash(3, i, 0, 0));
    let colors = common::u32s(4, n as usize);
    let (first, len) = (123_456usize, 300_000usize);
    let window = &order[first..first + len];
    let pipe = wisp::sim::stages::render::composite::ColorPipelines::new(ctx)
        .unwrap()
        .gather;
    let ob = twin::upload(ctx, "order", window).unwrap();
    let out = ctx.storage_buffer("sprite_colors", len as u64 * 4).unwrap();
    twin::poison(ctx, &out);
    let mut want = vec![twin::POISON; len];
    // Two pieces covering markers [0, 400 000) and [400 000, 650 000): the
    // last 50 000 markers are in none.
    for (pf, pl) in [(0u32, 400_000u32), (400_000, 250_000)] {
        let gp = GatherParams {
            window_len: len as u32,
            piece_first: pf,
            piece_len: pl,
        };
        let piece = &colors[pf as usize..(pf + pl) as usize];
        let cb = twin::upload(ctx, "colors.piece", piece).unwrap();
        GatherColorBinds {
            gp: w(&u(ctx, &gp)),
            order: w(&ob),
            colors: w(&cb),
            sprite_colors: w(&out),
        }
        .run(ctx, &pipe, len)
        .unwrap();
        composite_gather_color(&gp, window, piece, &mut want);
    }
    let got: Vec<u32> = twin::read(ctx, &out, len).unwrap();
    let bad = (0..len).find(|&i| got[i] != want[i]);
    assert_eq!(bad, None, "first differing slot {bad:?}");
    // The twin did the gather: slots of covered markers hold their colours.
    for (t, &m) in window.iter().enumerate() {
        let c = if m < 650_000 { colors[m as usize] } else { twin::POISON };
        assert_eq!(want[t], c, "slot {t}");
    }
}
