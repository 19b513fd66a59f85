//! The frame is one list. [`Stage::ALL`] is the frame's stage order, written
//! once; [`FramePlan::new`] decides, once per frame and from the scene and the
//! frame number alone, which of those stages run and why. `wisp plan`, the
//! GPU executor and the CPU executor all walk that list, so the three cannot
//! drift apart (a test checks that the stages a timed run reports are the
//! plan's, in its order, for every shipped scene).
//!
//! A stage named here is one module of `src/sim/stages/` (its parameters, CPU
//! twin and GPU host together) beside a `wgsl/` folder of the same name;
//! [`Stage::module`] and [`Stage::kernels`] say which, and `wisp plan`
//! prints them.

use super::params::FrameParams;
use super::stages;
use crate::scene::{Placement, Scene};

/// One stage of the frame, in frame order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// New markers from the emitters.
    Emit,
    /// The new markers take their emitter's colour (coloured scenes only).
    Color,
    /// Markers splatted into a grid and blurred (tent filter of radius r_m).
    MarkerDensity,
    /// Control particles placed by dart throwing.
    Place,
    /// N target particles sampled inside the target (frame 0 and each
    /// target change).
    TargetSampling,
    /// The target samples moved to the frame's pose.
    TargetPose,
    /// Mesh colliders' signed-distance lattices built (first frame run) and
    /// rebuilt where a deforming mesh changed shape (mesh colliders only).
    ColliderSdf,
    /// Target particles inside a collider replaced by ones outside
    /// (`[[collider]]` only; the frames that sample).
    ColliderTargets,
    /// The correspondence restarted from the control particles' positions
    /// when a later target takes over.
    TargetSwitch,
    /// Swap proposals that improve which target each control particle goes to.
    Correspondence,
    /// Wind, buoyancy and curl noise on the control particles (`[[force]]` only).
    Forces,
    /// Control particles pulled to their targets, and moved.
    Attraction,
    /// Control particles splatted into a grid and blurred (radius r_c).
    ControlDensity,
    /// Control velocities spread to the grid by Shepard interpolation.
    ControlVelocity,
    /// Vortex particles spawned, exchanged and splatted onto the velocity
    /// grid (`[turbulence]` only).
    Vortices,
    /// The curl-noise flow added to the grid the markers move on
    /// (`[[force]]` of kind `curl_noise` only).
    CurlNoise,
    /// The grid the markers move on slipped along the colliders (`[[collider]]` only).
    ColliderFlow,
    /// Markers (and vortices) moved through the velocity grid.
    Advect,
    /// Vortices that left the smoke or faded, dropped (`[turbulence]` only).
    VortexRemoval,
    /// Markers where the control density is below ε moved to where it is not.
    Redistribute,
    /// Every particle stopped at or pushed out of the colliders (`[[collider]]` only).
    Colliders,
    /// The markers' stochastic shadow map from the light (`[render]` only).
    ShadowMap,
    /// Each marker's shadow from the shadow map, smoothed over time.
    Occlusion,
    /// Markers sorted back to front by camera depth.
    DepthSort,
    /// The sorted markers drawn as sprites into the frame's image.
    Composite,
}

impl Stage {
    /// Every stage in frame order: the one place the order is written.
    pub const ALL: [Stage; 25] = [
        Stage::Emit,
        Stage::Color,
        Stage::MarkerDensity,
        Stage::Place,
        Stage::TargetSampling,
        Stage::TargetPose,
        Stage::ColliderSdf,
        Stage::ColliderTargets,
        Stage::TargetSwitch,
        Stage::Correspondence,
        Stage::Forces,
        Stage::Attraction,
        Stage::ControlDensity,
        Stage::ControlVelocity,
        Stage::Vortices,
        Stage::CurlNoise,
        Stage::ColliderFlow,
        Stage::Advect,
        Stage::VortexRemoval,
        Stage::Redistribute,
        Stage::Colliders,
        Stage::ShadowMap,
        Stage::Occlusion,
        Stage::DepthSort,
        Stage::Composite,
    ];

    /// The stage's name (`stage_ms` keys, `wisp plan`, `wisp bench`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Emit => "emit",
            Stage::Color => "color",
            Stage::MarkerDensity => "marker density",
            Stage::Place => "place",
            Stage::TargetSampling => "target sampling",
            Stage::TargetPose => "target pose",
            Stage::ColliderSdf => "collider sdf",
            Stage::ColliderTargets => "collider targets",
            Stage::TargetSwitch => "target switch",
            Stage::Correspondence => "correspondence",
            Stage::Forces => "forces",
            Stage::Attraction => "attraction",
            Stage::ControlDensity => "control density",
            Stage::ControlVelocity => "control velocity",
            Stage::Vortices => "vortices",
            Stage::CurlNoise => "curl noise",
            Stage::ColliderFlow => "collider flow",
            Stage::Advect => "advect",
            Stage::VortexRemoval => "vortex removal",
            Stage::Redistribute => "redistribute",
            Stage::Colliders => "colliders",
            Stage::ShadowMap => "shadow map",
            Stage::Occlusion => "occlusion",
            Stage::DepthSort => "depth sort",
            Stage::Composite => "composite",
        }
    }

    /// The stage with this name.
    pub fn from_name(name: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The module holding the stage's parameters, CPU twin and GPU host.
    pub fn module(self) -> &'static str {
        match self {
            Stage::Emit => "src/sim/stages/emit.rs",
            Stage::Color => "src/sim/stages/color.rs",
            Stage::MarkerDensity | Stage::ControlDensity => "src/sim/stages/density.rs",
            Stage::Place => "src/sim/stages/place.rs",
            Stage::TargetSampling | Stage::TargetPose => "src/sim/stages/targets.rs",
            Stage::TargetSwitch => "src/sim/stages/target_switch.rs",
            Stage::Correspondence => "src/sim/stages/correspondence.rs",
            Stage::Forces | Stage::CurlNoise => "src/sim/stages/forces.rs",
            Stage::Attraction => "src/sim/stages/attraction.rs",
            Stage::ControlVelocity => "src/sim/stages/control_velocity.rs",
            Stage::Vortices => "src/sim/stages/vortices.rs",
            Stage::ColliderFlow | Stage::Colliders | Stage::ColliderTargets | Stage::ColliderSdf => {
                "src/sim/stages/colliders.rs"
            }
            Stage::Advect => "src/sim/stages/advect.rs",
            Stage::VortexRemoval => "src/sim/stages/vortex_removal.rs",
            Stage::Redistribute => "src/sim/stages/redistribute.rs",
            Stage::ShadowMap => "src/sim/stages/render/shadow_map.rs",
            Stage::Occlusion => "src/sim/stages/render/occlusion.rs",
            Stage::DepthSort => "src/sim/stages/render/depth_sort.rs",
            Stage::Composite => "src/sim/stages/render/composite.rs",
        }
    }

    /// The stage's own kernels (files under `wgsl/`), then the primitives it records.
    pub fn kernels(self) -> Vec<&'static str> {
        let own = |k: &[crate::kernel::Kernel]| k.iter().map(|k| k.file).collect::<Vec<_>>();
        let mut v = match self {
            Stage::Emit => own(stages::emit::KERNELS),
            Stage::Color => own(stages::color::KERNELS),
            Stage::MarkerDensity | Stage::ControlDensity => Vec::new(),
            Stage::Place => own(stages::place::KERNELS),
            Stage::TargetSampling => own(&stages::targets::KERNELS[..2]),
            Stage::TargetPose => own(&stages::targets::KERNELS[2..]),
            Stage::TargetSwitch => own(stages::target_switch::KERNELS),
            Stage::Correspondence => own(stages::correspondence::KERNELS),
            Stage::Forces => own(&stages::forces::KERNELS[..1]),
            Stage::CurlNoise => own(&stages::forces::KERNELS[1..]),
            Stage::Attraction => own(stages::attraction::KERNELS),
            Stage::ControlVelocity => own(stages::control_velocity::KERNELS),
            Stage::Vortices => own(stages::vortices::KERNELS),
            Stage::ColliderFlow => own(&stages::colliders::KERNELS[..1]),
            Stage::Colliders => own(&stages::colliders::KERNELS[1..2]),
            Stage::ColliderTargets => own(&stages::colliders::KERNELS[2..3]),
            Stage::ColliderSdf => {
                let mut v = own(&stages::colliders::KERNELS[3..]);
                v.insert(1, stages::mesh_targets::RefitBinds::KERNEL.file);
                v
            }
            Stage::Advect => own(stages::advect::KERNELS),
            Stage::VortexRemoval => own(stages::vortex_removal::KERNELS),
            Stage::Redistribute => own(stages::redistribute::KERNELS),
            Stage::ShadowMap => own(stages::render::shadow_map::KERNELS),
            Stage::Occlusion => own(stages::render::occlusion::KERNELS),
            Stage::DepthSort => own(stages::render::depth_sort::KERNELS),
            Stage::Composite => {
                let mut v = vec![stages::render::composite::SHADER];
                v.extend(own(stages::render::composite::KERNELS));
                v
            }
        };
        let prims: &[&str] = match self {
            Stage::MarkerDensity | Stage::ControlDensity => stages::density::PRIM_KERNELS,
            Stage::Place => &["prims/scan_reduce.wgsl", "prims/scan_down.wgsl", "prims/count_add.wgsl"],
            Stage::TargetSampling => stages::targets::PRIM_KERNELS,
            Stage::TargetSwitch => stages::target_switch::PRIM_KERNELS,
            // The radix sort of the curve order: with near swap pairs only.
            Stage::Correspondence => stages::correspondence::PRIM_KERNELS,
            Stage::ControlVelocity => stages::control_velocity::PRIM_KERNELS,
            Stage::Vortices => stages::vortices::PRIM_KERNELS,
            Stage::VortexRemoval => stages::vortex_removal::PRIM_KERNELS,
            Stage::DepthSort => stages::render::depth_sort::PRIM_KERNELS,
            _ => &[],
        };
        v.extend(prims);
        v
    }

    /// Whether the scene uses the stage at all: stages for effects a scene
    /// does not call for are never built or run.
    pub fn in_scene(self, scene: &Scene) -> bool {
        match self {
            Stage::TargetSwitch => scene.targets.len() > 1,
            Stage::Color => scene.colored(),
            Stage::Correspondence => {
                !stages::correspondence::swap_batches(scene.control.count, scene.control.swaps).is_empty()
            }
            Stage::Vortices | Stage::VortexRemoval => scene.turbulence.is_some(),
            Stage::Forces => !scene.forces.is_empty(),
            Stage::CurlNoise => scene
                .forces
                .iter()
                .any(|f| f.kind == crate::scene::ForceKind::CurlNoise),
            Stage::ColliderFlow | Stage::Colliders | Stage::ColliderTargets => !scene.colliders.is_empty(),
            Stage::ColliderSdf => scene.has_mesh_collider(),
            Stage::Redistribute => scene.redistribute.enabled && scene.redistribute.count > 0,
            Stage::ShadowMap | Stage::Occlusion | Stage::DepthSort | Stage::Composite => scene.render.is_some(),
            _ => true,
        }
    }

    /// When the stage runs, in words (`wisp plan`).
    pub fn when(self, scene: &Scene) -> String {
        let meshes = scene.targets.iter().filter(|t| t.loaded.is_some()).count();
        let deforming = scene
            .targets
            .iter()
            .filter(|t| t.loaded.as_ref().is_some_and(|m| m.deforming()))
            .count();
        match self {
            Stage::Emit => {
                let mut w = String::from("frames that emit markers");
                if scene.has_mesh_emitter() {
                    w += "; mesh emitters by emit/emit_mesh.wgsl (a tree and area table per vertex keyframe)";
                }
                if stages::emit::moves(scene) {
                    w += "; the new smoke's velocity summed per cell (emit/emit_velocity.wgsl), placement starting control particles at its mean";
                }
                w
            }
            Stage::Color => {
                let mut w = String::from("frames that emit markers (some [[emitter]] has a color)");
                if scene.render.is_some() {
                    w += "; composite then draws each marker in its colour (vs_direct_color, or vs_sprites_color with render/composite_gather_color.wgsl)";
                }
                w
            }
            Stage::Place => match scene.control.placement {
                Placement::Once => "frames that emit markers (policy once)".into(),
                Placement::EveryFrame => "every frame until N control particles (policy every_frame)".into(),
            },
            Stage::TargetSampling => {
                let mut w = String::from("frame 0 and each target change");
                if meshes > 0 {
                    w += &format!(
                        "; {meshes} mesh target(s): their SDF first (mesh_targets: mesh_pose, mesh_refit, mesh_sdf)"
                    );
                }
                if scene
                    .targets
                    .iter()
                    .any(|t| t.loaded.as_ref().is_some_and(|m| m.reds.is_some()))
                {
                    w += "; vertex_color strength maps paint the samples (target_paint)";
                }
                if deforming > 0 {
                    w += "; deforming meshes embed the samples (target_embed)";
                }
                w
            }
            Stage::TargetPose => match deforming {
                0 => "every frame".into(),
                _ => "every frame (deforming meshes: mesh_pose, target_pose_mesh instead of target_pose)".into(),
            },
            Stage::TargetSwitch => {
                "at each target change: the correspondence restarts from the control particles' positions".into()
            }
            Stage::ControlDensity => "every frame, after the control particles move".into(),
            Stage::Forces => {
                let names: Vec<&str> = scene.forces.iter().map(|f| f.kind.name()).collect();
                format!("frames where a force's strength is not 0 ({})", names.join(", "))
            }
            Stage::CurlNoise => "every frame (the grid the markers move on is u_c + the noise)".into(),
            Stage::ColliderFlow => format!(
                "every frame: {} collider(s); the grid the markers move on, within {} cells of a surface, loses its velocity into it (free) or takes the collider's (stick)",
                scene.colliders.len(),
                stages::colliders::BAND_CELLS
            ),
            Stage::ColliderSdf => {
                let deforming = scene
                    .colliders
                    .iter()
                    .filter(|c| c.loaded.as_ref().is_some_and(|m| m.mesh.deforming()))
                    .count();
                format!(
                    "every frame: a mesh collider's signed-distance lattice is built on the first frame a run records and again only when its vertex blend changes ({deforming} deforming); otherwise the stage records nothing"
                )
            }
            Stage::ColliderTargets => "frame 0 and each target change: target particles inside a collider at that frame take the place of ones outside (not for deforming mesh targets, whose samples follow their tetrahedra)".into(),
            Stage::Colliders => "every frame, after the last move: each particle's step from the frame's start (positions kept then) marched against the colliders, stopped at a surface, pushed out if inside".into(),
            Stage::Attraction if scene.uses_strength() => {
                "every frame, each particle pulled by its target's strength".into()
            }
            _ => "every frame".into(),
        }
    }

    /// Why the stage runs on the frame with parameters `fp`, or None when it
    /// does not (the per-frame decisions, made here once for both executors).
    fn why(self, scene: &Scene, fp: &FrameParams) -> Option<String> {
        if !self.in_scene(scene) {
            return None;
        }
        let change = scene
            .targets
            .iter()
            .position(|t| t.from_frame == fp.frame && fp.frame > 0);
        match self {
            Stage::Emit => (fp.emit_count() > 0).then(|| format!("emits {} markers", fp.emit_count())),
            Stage::Color => (fp.emit_count() > 0).then(|| format!("colours {} markers", fp.emit_count())),
            Stage::Place => stages::place::places(scene, fp).then(|| match scene.control.placement {
                Placement::Once => "policy once: this frame emits".to_string(),
                Placement::EveryFrame => "policy every_frame".to_string(),
            }),
            Stage::TargetSampling | Stage::ColliderTargets => {
                if fp.frame == 0 {
                    Some("frame 0".into())
                } else {
                    change.map(|k| format!("target[{k}] starts"))
                }
            }
            Stage::TargetSwitch => change.map(|k| {
                let before = scene.target_at(fp.frame - 1);
                format!("target[{k}] replaces target[{before}]")
            }),
            Stage::Redistribute => (fp.redistribute_count > 0).then(|| format!("{} picks", fp.redistribute_count)),
            Stage::Forces => {
                let on = fp.forces[..fp.n_forces as usize].iter().filter(|f| f.x != 0.0).count();
                (on > 0).then(|| format!("{on} of {} forces act", fp.n_forces))
            }
            _ => Some("every frame".into()),
        }
    }
}

impl std::fmt::Display for Stage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A stage the frame runs, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Planned {
    /// The stage.
    pub stage: Stage,
    /// Why it runs on this frame ("emits 4000 markers", "every frame").
    pub why: String,
}

/// One frame's plan: its parameters and the stages it runs, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePlan {
    /// The frame's parameters, as the kernels and twins read them.
    pub params: FrameParams,
    /// The stages that run, in frame order.
    pub stages: Vec<Planned>,
}

impl FramePlan {
    /// The plan of `scene`'s frame `frame`.
    pub fn new(scene: &Scene, frame: u32) -> Self {
        let params = FrameParams::from_scene(scene, frame);
        let stages = Stage::ALL
            .into_iter()
            .filter_map(|s| s.why(scene, &params).map(|why| Planned { stage: s, why }))
            .collect();
        FramePlan { params, stages }
    }

    /// The frame planned.
    pub fn frame(&self) -> u32 {
        self.params.frame
    }

    /// Whether stage `s` runs on this frame.
    pub fn runs(&self, s: Stage) -> bool {
        self.stages.iter().any(|p| p.stage == s)
    }

    /// The stage names in order.
    pub fn names(&self) -> Vec<&'static str> {
        self.stages.iter().map(|p| p.stage.name()).collect()
    }
}

/// A stage a scene uses, with its module, kernels and when it runs (`wisp plan`).
#[derive(Clone, Debug, PartialEq)]
pub struct StageInfo {
    /// The stage.
    pub stage: Stage,
    /// Its name ([`Stage::name`]).
    pub name: &'static str,
    /// Its source file ([`Stage::module`]).
    pub module: &'static str,
    /// Its kernels, then the primitives' ([`Stage::kernels`]).
    pub kernels: Vec<&'static str>,
    /// When it runs in this scene, in words ([`Stage::when`]).
    pub when: String,
}

/// The stages a scene uses, in frame order. Stages for effects the scene does
/// not use are absent.
pub fn schedule(scene: &Scene) -> Vec<StageInfo> {
    Stage::ALL
        .into_iter()
        .filter(|s| s.in_scene(scene))
        .map(|s| StageInfo {
            stage: s,
            name: s.name(),
            module: s.module(),
            kernels: s.kernels(),
            when: s.when(scene),
        })
        .collect()
}
