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
