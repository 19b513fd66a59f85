//! The frame is one list: for every shipped scene, on both backends, the
//! stages a timed frame reports (`stage_ms`, in order) are exactly the frame
//! plan's, in the plan's order; and the plan's per-frame decisions are the
//! ones the scene implies (emission, placement, sampling, switches).

mod common;
use std::path::{Path, PathBuf};
use wisp::scene::Scene;
use wisp::sim::{FramePlan, Simulation, Stage};

fn scenes() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    assert!(v.len() >= 9, "the shipped scenes: {v:?}");
    v
}

/// The scene, small: markers and controls scaled down, emission rates kept in
/// proportion, and any later target's start moved to frame 2, 3, ... so a
/// switch happens within the frames run.
fn small(path: &Path) -> Scene {
    let mut sc = Scene::load(path).unwrap();
    let have = sc.total_markers();
    let total = 20_000u64.min(have);
    for e in &mut sc.emitters {
        e.markers = (e.markers * total / have).max(1);
        if e.rate > 0 {
            e.rate = (e.rate * total / have).max(1);
        }
        e.start_frame = e.start_frame.min(2);
    }
    sc.control.count = sc.control.count.min(1500);
    sc.control.darts = sc.control.darts.min(20_000);
    sc.redistribute.count = sc.redistribute.count.min(5_000);
    for (k, t) in sc.targets.iter_mut().enumerate().skip(1) {
        t.from_frame = 1 + k as u32;
    }
    sc
}

fn check(sim: &mut Simulation, sc: &Scene, frames: u32, what: &str) -> Vec<Vec<&'static str>> {
    sim.set_timed(true);
    let mut plans = Vec::new();
    for f in 0..frames {
        let plan = sim.plan();
        assert_eq!(
            plan,
            FramePlan::new(sc, f),
            "{what}: the simulation's plan is the scene's"
        );
        sim.step().unwrap();
        let s = sim.stats().unwrap();
        assert_eq!(
            s.stage_ms.keys(),
            plan.names(),
            "{what} frame {f}: timed stages are not the plan's"
        );
        assert!(s.stage_ms.iter().all(|(_, ms)| ms.is_finite() && ms >= 0.0));
        plans.push(plan.names());
    }
    plans
}

/// The stages frame `f` of `sc` must run, in order, written from the scene
/// alone (what the README and docs/scene-format.md say each effect needs),
/// not from `FramePlan`: emission on frames whose emitters add markers,
/// placement by its policy, sampling on frame 0 and each target change,
/// swaps when the scene asks for some, forces on frames where one acts, curl
/// noise with a curl-noise force, vortices with turbulence, the render stages
/// with [render], the colour stage in coloured scenes, the collider stages
/// with [[collider]] (the collider sdf with a mesh collider).
fn expected(sc: &Scene, f: u32) -> Vec<&'static str> {
    let before = if f == 0 { 0 } else { sc.emitted_through(f - 1) };
    let emits = sc.emitted_through(f) > before;
    let starts = f > 0 && sc.targets.iter().any(|t| t.from_frame == f);
    let every_frame = matches!(sc.control.placement, wisp::scene::Placement::EveryFrame);
    let mut v = Vec::new();
    let mut push = |on: bool, name| {
        if on {
            v.push(name)
        }
    };
    push(emits, "emit");
    // Coloured scenes (an emitter with a color) colour the new markers.
    push(emits && sc.emitters.iter().any(|e| e.color.is_some()), "color");
    push(true, "marker density");
    push(emits || every_frame, "place");
    push(f == 0 || starts, "target sampling");
    push(true, "target pose");
    // A mesh collider's lattice: the stage every frame (it records only when the shape changed).
    push(sc.has_mesh_collider(), "collider sdf");
    push(!sc.colliders.is_empty() && (f == 0 || starts), "collider targets");
    push(starts, "target switch");
    push(sc.control.swaps > 0 && sc.control.count > 1, "correspondence");
    // Forces on frames where one of them has a non-zero strength.
    push(sc.forces.iter().any(|x| x.strength_at(f) != 0.0), "forces");
    push(true, "attraction");
    push(true, "control density");
    push(true, "control velocity");
    push(sc.turbulence.is_some(), "vortices");
    push(
        sc.forces.iter().any(|x| x.kind == wisp::scene::ForceKind::CurlNoise),
        "curl noise",
    );
    // Colliders: the flow before the advection, the particles after the last move.
    push(!sc.colliders.is_empty(), "collider flow");
    push(true, "advect");
    push(sc.turbulence.is_some(), "vortex removal");
    let live = sc.emitted_through(f);
    push(
        sc.redistribute.enabled && sc.redistribute.count > 0 && live > 0,
        "redistribute",
    );
    push(!sc.colliders.is_empty(), "colliders");
    for r in ["shadow map", "occlusion", "depth sort", "composite"] {
        push(sc.render.is_some(), r);
    }
    v
}

#[test]
fn timed_stages_are_the_frame_plan_in_order_for_every_scene() {
    let gpu = common::gpu("timed_stages_are_the_frame_plan_in_order_for_every_scene");
    for path in scenes() {
        let sc = small(&path);
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let frames = (sc.targets.len() as u32 + 2).max(4);
        let cpu = check(
            &mut Simulation::cpu(&sc).unwrap(),
            &sc,
            frames,
            &format!("{name} (CPU)"),
        );
        if let Some(g) = gpu {
            let gp = check(
                &mut Simulation::gpu(&sc, &g.ctx).unwrap(),
                &sc,
                frames,
                &format!("{name} (GPU)"),
            );
            assert_eq!(cpu, gp, "{name}: both backends walk the same list");
        }
        // Decisions: sampling on frame 0 and at each switch only; a switch
        // exactly where a later target starts.
        for (f, names) in cpu.iter().enumerate() {
            let f = f as u32;
            assert_eq!(
                names,
                &expected(&sc, f),
                "{name} frame {f}: the stages the scene implies"
            );
            let starts = sc.targets.iter().skip(1).any(|t| t.from_frame == f);
            assert_eq!(names.contains(&"target sampling"), f == 0 || starts, "{name} frame {f}");
            assert_eq!(names.contains(&"target switch"), starts, "{name} frame {f}");
            assert_eq!(
                names.contains(&"emit"),
                FramePlan::new(&sc, f).params.emit_count() > 0,
                "{name} frame {f}"
            );
            assert_eq!(names.contains(&"vortices"), sc.turbulence.is_some(), "{name}");
            assert_eq!(names.contains(&"composite"), sc.render.is_some(), "{name}");
        }
    }
}

#[test]
fn the_stage_order_is_written_once_and_every_stage_names_its_module_and_kernels() {
    let mut seen = std::collections::BTreeSet::new();
    for s in Stage::ALL {
        assert!(seen.insert(s.name()), "{s}: two stages with one name");
        assert_eq!(Stage::from_name(s.name()), Some(s));
        assert!(s.module().starts_with("src/sim/stages/"), "{s}");
        assert!(!s.kernels().is_empty(), "{s}: no kernels");
    }
    // Each frame's plan is a subsequence of Stage::ALL.
    for path in scenes() {
        let sc = small(&path);
        for f in 0..5 {
            let plan = FramePlan::new(&sc, f);
            let idx: Vec<usize> = plan
                .stages
                .iter()
                .map(|p| Stage::ALL.iter().position(|s| *s == p.stage).unwrap())
                .collect();
            assert!(idx.windows(2).all(|w| w[0] < w[1]), "{}: out of order", path.display());
            assert!(plan.stages.iter().all(|p| !p.why.is_empty()));
        }
        let sched = wisp::sim::schedule(&sc);
        assert!(sched.iter().all(|s| s.stage.in_scene(&sc)));
    }
}

#[test]
fn placement_policy_and_redistribution_decide_per_frame() {
    let text = r#"
seed = 1
frames = 6
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 16
[[emitter]]
shape = "box"
center = [0.0, 0.0, 0.0]
size = [1.0, 1.0, 1.0]
markers = 3000
rate = 1000
[control]
count = 100
[[target]]
shape = "sphere"
radius = 0.5
"#;
    let sc = Scene::parse(text, Path::new("p.toml")).unwrap();
    // Policy once: placement on the frames that emit (0, 1, 2), not after.
    for f in 0..6 {
        let p = FramePlan::new(&sc, f);
        assert_eq!(p.runs(Stage::Emit), f < 3, "frame {f}");
        assert_eq!(p.runs(Stage::Place), f < 3, "frame {f}");
        assert!(!p.runs(Stage::Vortices) && !p.runs(Stage::ShadowMap));
    }
    let every = Scene::parse(
        &text.replace("count = 100\n", "count = 100\nplacement = \"every_frame\"\n"),
        Path::new("p.toml"),
    )
    .unwrap();
    assert!((0..6).all(|f| FramePlan::new(&every, f).runs(Stage::Place)));
    let off = Scene::parse(&format!("{text}[redistribute]\nenabled = false\n"), Path::new("p.toml")).unwrap();
    assert!((0..6).all(|f| !FramePlan::new(&off, f).runs(Stage::Redistribute)));
    assert!(wisp::sim::schedule(&off).iter().all(|s| s.stage != Stage::Redistribute));
}
