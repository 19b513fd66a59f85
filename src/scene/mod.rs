//! Scene files: TOML, read with serde, unknown keys rejected, every value
//! checked against a stated range. `docs/scene-format.md` documents each key.
//!
//! - `spec`: the key table (each key's default, range and meaning, once);
//! - `de`: reading TOML (tables must be tables, vectors three numbers, parse
//!   errors located by dotted key);
//! - `check`: the checks, from the key table;
//! - `pose`: poses, shapes and boxes of targets.

mod check;
mod de;
mod pose;
mod set;
pub mod spec;
#[cfg(test)]
mod tests;

use crate::error::{Result, WispError};
use crate::grid::Grid;
use glam::{UVec3, Vec3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

pub use pose::{euler_deg, ColliderField, Pose, Shape};
pub use set::{effective, Override};
pub use spec::{
    MAX_ATTRACT_SUBSTEPS, MAX_COLLIDERS, MAX_CONTROLS, MAX_EMITTERS, MAX_FORCES, MAX_MARKERS, MAX_TARGETS,
    MAX_VORTEX_RADIUS_CELLS, MAX_VORTICES,
};

/// A scene: the domain, the emitters, the targets the smoke is steered into,
/// and the knobs of each stage. [`Scene::load`] reads and checks a file;
/// a scene changed in code is checked again with [`Scene::recheck`].
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `name`: a label for the scene (output names, messages).
    #[serde(default)]
    pub name: String,
    /// `seed`: seed of the run's random numbers (darts, target sampling,
    /// swap batches, redistribution).
    #[serde(default = "d_seed")]
    pub seed: u32,
    /// `frames`: frames to simulate, 1 to 10⁶, numbered from 0.
    #[serde(default = "d_frames")]
    pub frames: u32,
    /// `dt`: seconds per frame, greater than 0 and at most 1.
    #[serde(default = "d_dt")]
    pub dt: f32,
    /// How markers and vortices are advected (the paper's AB2 by default).
    #[serde(default)]
    pub integrator: Integrator,
    /// `[domain]`: the box simulated and its grid.
    #[serde(deserialize_with = "de::table")]
    pub domain: Domain,
    /// `[[emitter]]`: where markers appear, 1 to [`MAX_EMITTERS`].
    #[serde(rename = "emitter", deserialize_with = "de::tables")]
    pub emitters: Vec<Emitter>,
    /// `[control]`: control particles and their attraction to the target.
    #[serde(default, deserialize_with = "de::table")]
    pub control: Control,
    /// `[redistribute]`: moving markers the control particles have left.
    #[serde(default, deserialize_with = "de::table")]
    pub redistribute: Redistribute,
    /// Vortex turbulence; absent: no vortex stage runs and no vortex buffer exists.
    #[serde(default, deserialize_with = "de::opt_table")]
    pub turbulence: Option<Turbulence>,
    /// Frames to render; absent: no render stage runs and no render buffer exists.
    #[serde(default, deserialize_with = "de::opt_table")]
    pub render: Option<Render>,
    /// What `--export vdb` writes.
    #[serde(default, deserialize_with = "de::table")]
    pub export: Export,
    /// `[[target]]`: the shapes the smoke is steered into, in order of
    /// `from_frame`, 1 to [`MAX_TARGETS`].
    #[serde(rename = "target", deserialize_with = "de::tables")]
    pub targets: Vec<Target>,
    /// `[[force]]`: wind, buoyancy and curl noise acting on the smoke, 0 to
    /// [`MAX_FORCES`]; none: no force stage runs and no force buffer exists.
    #[serde(default, rename = "force", deserialize_with = "de::tables")]
    pub forces: Vec<Force>,
    /// `[[collider]]`: solids the smoke flows around, 0 to [`MAX_COLLIDERS`];
    /// none: no collider stage runs and no collider buffer exists.
    #[serde(default, rename = "collider", deserialize_with = "de::tables")]
    pub colliders: Vec<Collider>,
    /// The file it was read from (for messages), not a key.
    #[serde(skip)]
    pub path: PathBuf,
}

/// The `[domain]` table: the simulated box, gridded into cubic cells.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Lowest corner; every component −10⁵ to 10⁵.
    #[serde(deserialize_with = "de::vec3")]
    pub min: [f32; 3],
    /// Highest corner; every component −10⁵ to 10⁵ and greater than `min`'s,
    /// the longest extent at least 0.001.
    #[serde(deserialize_with = "de::vec3")]
    pub max: [f32; 3],
    /// Cells along the longest axis, 8 to 512; cells are cubes.
    #[serde(default = "d_cells")]
    pub cells: u32,
}

/// The volume an emitter places its markers in (`emitter[].shape`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum EmitterShape {
    /// `"box"`: an axis-aligned box of full extents `size`.
    Box,
    /// `"sphere"`: a ball of `radius`.
    Sphere,
    /// `"mesh"`: the triangle mesh `mesh`, inside it (by its generalized
    /// winding number) or on its faces (`from`).
    Mesh,
}

impl EmitterShape {
    /// The value as a scene file writes it.
    pub fn name(self) -> &'static str {
        match self {
            EmitterShape::Box => "box",
            EmitterShape::Sphere => "sphere",
            EmitterShape::Mesh => "mesh",
        }
    }
}

/// Where a mesh emitter places its markers (`emitter[].from`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum EmitFrom {
    /// `"volume"`: uniformly inside (the default).
    #[default]
    Volume,
    /// `"surface"`: on the faces, area-weighted.
    Surface,
}

/// One `[[emitter.keyframe]]` table: a mesh emitter's rigid pose at a frame,
/// interpolated between keyframes exactly as a target's.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EmitterKeyframe {
    /// The frame this pose is reached (strictly increasing within an emitter).
    pub frame: u32,
    /// Where the mesh's own origin goes (finite).
    #[serde(default = "d_position", deserialize_with = "de::vec3")]
    pub position: [f32; 3],
    /// Euler angles in degrees, applied x, then y, then z.
    #[serde(default = "d_rotation", deserialize_with = "de::vec3")]
    pub rotation: [f32; 3],
    /// Uniform scale, greater than 0 and at most 100.
    #[serde(default = "d_scale")]
    pub scale: f32,
}

impl EmitterKeyframe {
    /// As a target keyframe (strength 1), to share its interpolation.
    pub fn as_target(&self) -> Keyframe {
        Keyframe {
            frame: self.frame,
            position: self.position,
            rotation: self.rotation,
            scale: self.scale,
            strength: d_strength(),
        }
    }
}

/// One `[[emitter]]` table: markers placed at random in a box, a ball, or a
/// mesh's volume or faces.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Emitter {
    /// The volume markers are placed in.
    pub shape: EmitterShape,
    /// Centre of the volume (finite); box and sphere only (a mesh emitter
    /// sits at its OBJ's own coordinates, moved by its keyframes).
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub center: Option<[f32; 3]>,
    /// Box: full extents (not half extents), each positive.
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub size: Option<[f32; 3]>,
    /// Sphere: radius, positive.
    #[serde(default)]
    pub radius: Option<f32>,
    /// Markers this emitter emits in all: 1 to 2²⁸ ([`MAX_MARKERS`]), and
    /// so must be the sum over all emitters.
    pub markers: u64,
    /// The first frame on which it emits (less than `frames`).
    #[serde(default)]
    pub start_frame: u32,
    /// Markers per frame from `start_frame` on, the last frame the remainder;
    /// 0 emits all at once on `start_frame`.
    #[serde(default)]
    pub rate: u64,
    /// RGB its markers carry for the whole run, each channel 0 to 1 (absent:
    /// `render.color`). Any emitter with a colour makes the scene coloured
    /// ([`Scene::colored`]).
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub color: Option<[f32; 3]>,
    /// Initial velocity of its new smoke (domain units per second); absent: at rest.
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub velocity: Option<[f32; 3]>,
    /// Surface emitters: initial speed along the outward normal (≥ 0).
    #[serde(default)]
    pub normal_speed: Option<f32>,
    /// Mesh emitters: the OBJ file (relative to the scene file).
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// Mesh emitters: inside the mesh or on its faces.
    #[serde(default)]
    pub from: Option<EmitFrom>,
    /// Mesh emitters: keyframed vertex positions (a deforming mesh).
    #[serde(default, rename = "mesh_keyframe", deserialize_with = "de::tables")]
    pub mesh_keyframes: Vec<MeshKeyframe>,
    /// Mesh emitters: the rigid pose over time; none: the OBJ's own coordinates.
    #[serde(default, rename = "keyframe", deserialize_with = "de::tables")]
    pub keyframes: Vec<EmitterKeyframe>,
    /// The loaded mesh (mesh emitters), filled in by the scene check.
    #[serde(skip)]
    pub loaded: Option<std::sync::Arc<crate::mesh::target::TargetMesh>>,
}

impl Emitter {
    /// Where the mesh of a mesh emitter is at `frame` (its keyframes
    /// interpolated as a target's are; none: the identity).
    pub fn pose(&self, frame: u32) -> Pose {
        let k: Vec<Keyframe> = self.keyframes.iter().map(EmitterKeyframe::as_target).collect();
        pose::pose_at(&k, frame, |k| k.frame, Keyframe::pose)
    }

    /// `from`, its default filled in.
    pub fn from_or_default(&self) -> EmitFrom {
        self.from.unwrap_or_default()
    }

    /// Whether its new smoke starts moving (`velocity` or `normal_speed` given non-zero).
    pub fn moves(&self) -> bool {
        self.velocity.is_some_and(|v| v != [0.0; 3]) || self.normal_speed.is_some_and(|s| s != 0.0)
    }
}

/// The advection integrator (`integrator`): the paper's second-order
/// Adams–Bashforth, or forward Euler, or the midpoint rule (RK2), so that the
/// accuracy report can show the paper's choice against its neighbours.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// `"ab2"`: x ← x + dt·(3/2·u(x) − 1/2·u_prev), Euler on a particle's
    /// first step (the paper's).
    #[default]
    Ab2,
    /// `"euler"`: x ← x + dt·u(x).
    Euler,
    /// `"rk2"`: the midpoint rule, x ← x + dt·u(x + dt/2·u(x)).
    Rk2,
}

impl Integrator {
    /// Every integrator: Euler, AB2, RK2.
    pub const ALL: [Integrator; 3] = [Integrator::Euler, Integrator::Ab2, Integrator::Rk2];

    /// The value as a scene file writes it.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Ab2 => "ab2",
            Integrator::Euler => "euler",
            Integrator::Rk2 => "rk2",
        }
    }

    /// The WGSL `INTEGRATOR` override of `advect.wgsl`.
    pub fn code(self) -> u32 {
        match self {
            Integrator::Ab2 => 0,
            Integrator::Euler => 1,
            Integrator::Rk2 => 2,
        }
    }
}

/// Where swap proposals are drawn (`control.swap_pairs`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum SwapPairs {
    /// The paper's: pairs of a random bijection of all control particles.
    #[default]
    Uniform,
    /// Most batches pair control particles that are near each other along a
    /// Morton curve of their positions; a quarter stay uniform.
    Near,
}

impl SwapPairs {
    /// The value as a scene file writes it.
    pub fn name(self) -> &'static str {
        match self {
            SwapPairs::Uniform => "uniform",
            SwapPairs::Near => "near",
        }
    }
}

/// When control particles are placed by dart throwing (`control.placement`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// Place control particles on frames where smoke is emitted.
    #[default]
    Once,
    /// Place control particles every frame until there are `count`.
    EveryFrame,
}

/// The `[control]` table (paper §4); each key's meaning is in `spec`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// N: control particles, and target particles.
    pub count: u32,
    /// r_m, domain units (blur radius of the marker density).
    pub marker_radius: f32,
    /// r_c, domain units (blur radius of the control density).
    pub control_radius: f32,
    /// When control particles are placed.
    pub placement: Placement,
    /// C_init: darts thrown per placement.
    pub darts: u32,
    /// A dart is accepted where control density < `density_ratio` · (N / M)
    /// · marker density; 0.001 to 1000.
    pub density_ratio: f32,
    /// C_opt: swap proposals per frame.
    pub swaps: u32,
    /// Where the proposals are drawn.
    pub swap_pairs: SwapPairs,
    /// S_a.
    pub attraction: f32,
    /// A_φ (domain units).
    pub attraction_offset: f32,
    /// A_ρ (per domain unit).
    pub attraction_ramp: f32,
    /// Velocity damping per step, 0 (keep all momentum) to 1 (keep none).
    pub damping: f32,
    /// r_v of the Shepard interpolation (domain units).
    pub velocity_radius: f32,
}

impl Default for Control {
    fn default() -> Self {
        use spec::*;
        Control {
            count: const { CONTROL_COUNT.u32() },
            marker_radius: const { CONTROL_MARKER_RADIUS.float() },
            control_radius: const { CONTROL_CONTROL_RADIUS.float() },
            placement: Placement::default(),
            darts: const { CONTROL_DARTS.u32() },
            density_ratio: const { CONTROL_DENSITY_RATIO.float() },
            swaps: const { CONTROL_SWAPS.u32() },
            swap_pairs: SwapPairs::default(),
            attraction: const { CONTROL_ATTRACTION.float() },
            attraction_offset: const { CONTROL_ATTRACTION_OFFSET.float() },
            attraction_ramp: const { CONTROL_ATTRACTION_RAMP.float() },
            damping: const { CONTROL_DAMPING.float() },
            velocity_radius: const { CONTROL_VELOCITY_RADIUS.float() },
        }
    }
}

/// The `[export]` table: the volumes `wisp run --export vdb` writes (see
/// `crate::volume` for the density's scale).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Export {
    /// Voxels along the domain's longest axis of the exported density;
    /// absent: the domain's `cells` (the simulation grid).
    pub vdb_cells: Option<u32>,
    /// Also write the velocity field as a vec3 grid `vel`.
    pub vdb_velocity: bool,
    /// Multiplies the exported density (1: density 1 = all markers spread
    /// through one eighth of the domain).
    pub vdb_density_scale: f32,
    /// How leaf values are stored: `"zlib"` (the default) or `"none"` (raw).
    pub vdb_compression: crate::vdb::Compression,
    /// Store values as 16-bit half floats (half the size, 3 significant digits).
    pub vdb_half: bool,
    /// Also write the markers' colour as a vec3 grid `color` (coloured scenes only).
    pub vdb_color: bool,
}

impl Default for Export {
    fn default() -> Self {
        use spec::*;
        Export {
            vdb_cells: None,
            vdb_velocity: const { EXPORT_VDB_VELOCITY.bool() },
            vdb_density_scale: const { EXPORT_VDB_DENSITY_SCALE.float() },
            vdb_compression: crate::vdb::Compression::Zlib,
            vdb_half: const { EXPORT_VDB_HALF.bool() },
            vdb_color: const { EXPORT_VDB_COLOR.bool() },
        }
    }
}

/// The `[redistribute]` table (paper §6.2).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Redistribute {
    /// Run the stage (default true).
    pub enabled: bool,
    /// C_redist: markers examined per frame (distinct; at most the markers emitted).
    pub count: u32,
    /// ε: control density (particles per cell) below which a marker is moved.
    pub epsilon: f32,
    /// Random cells tried per moved marker before it counts as a miss.
    pub tries: u32,
}

impl Default for Redistribute {
    fn default() -> Self {
        use spec::*;
        Redistribute {
            enabled: const { REDISTRIBUTE_ENABLED.bool() },
            count: const { REDISTRIBUTE_COUNT.u32() },
            epsilon: const { REDISTRIBUTE_EPSILON.float() },
            tries: const { REDISTRIBUTE_TRIES.u32() },
        }
    }
}

/// The `[turbulence]` table: vortex particles (paper §5).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Turbulence {
    /// Most vortex particles alive at once.
    pub capacity: u32,
    /// Mean vortex radius σ (domain units).
    pub radius: f32,
    /// Relative spread of σ, 0 to 0.9: σ is drawn uniformly in
    /// `radius` · (1 ± `radius_spread`).
    pub radius_spread: f32,
    /// Mean vorticity magnitude |ω| of a new vortex (per second).
    pub magnitude: f32,
    /// Relative spread of |ω|, 0 to 1: drawn uniformly in
    /// `magnitude` · (1 ± `magnitude_spread`).
    pub magnitude_spread: f32,
    /// |ω| above this is clamped to it (and counted in stats).
    pub max_magnitude: f32,
    /// Darts thrown per frame to spawn vortices.
    pub spawn_darts: u32,
    /// A dart spawns where marker density (markers per cell) is above this...
    pub spawn_density: f32,
    /// ...and turbulent energy (½|u_v|² of the vortex velocity) is below this.
    pub spawn_energy: f32,
    /// A vortex is removed where marker density falls below this (it left the smoke)...
    pub remove_density: f32,
    /// ...or when |ω| fades below this.
    pub remove_magnitude: f32,
    /// υ: strength of the particle strength exchange, 0 (off) to 10.
    pub pse_strength: f32,
    /// d_max: how far the exchange reaches (domain units).
    pub pse_distance: f32,
    /// Spinning (vortex stretching by the velocity Jacobian).
    pub spinning: bool,
    /// The splat's fixed-point velocity bits; None: the largest safe value.
    pub velocity_bits: Option<u32>,
}

impl Default for Turbulence {
    fn default() -> Self {
        use spec::*;
        Turbulence {
            capacity: const { TURBULENCE_CAPACITY.u32() },
            radius: const { TURBULENCE_RADIUS.float() },
            radius_spread: const { TURBULENCE_RADIUS_SPREAD.float() },
            magnitude: const { TURBULENCE_MAGNITUDE.float() },
            magnitude_spread: const { TURBULENCE_MAGNITUDE_SPREAD.float() },
            max_magnitude: const { TURBULENCE_MAX_MAGNITUDE.float() },
            spawn_darts: const { TURBULENCE_SPAWN_DARTS.u32() },
            spawn_density: const { TURBULENCE_SPAWN_DENSITY.float() },
            spawn_energy: const { TURBULENCE_SPAWN_ENERGY.float() },
            remove_density: const { TURBULENCE_REMOVE_DENSITY.float() },
            remove_magnitude: const { TURBULENCE_REMOVE_MAGNITUDE.float() },
            pse_strength: const { TURBULENCE_PSE_STRENGTH.float() },
            pse_distance: const { TURBULENCE_PSE_DISTANCE.float() },
            spinning: const { TURBULENCE_SPINNING.bool() },
            velocity_bits: None,
        }
    }
}

/// The `[render]` table: stochastic shadow mapping, depth sort and
/// back-to-front compositing of the markers (paper §7.1).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Render {
    /// Image width in pixels, 16 to 8192.
    pub width: u32,
    /// Image height in pixels, 16 to 8192.
    pub height: u32,
    /// Where the camera is (domain units).
    #[serde(deserialize_with = "de::vec3")]
    pub camera_position: [f32; 3],
    /// The point the camera looks at (not the camera's position).
    #[serde(deserialize_with = "de::vec3")]
    pub camera_look_at: [f32; 3],
    /// Vertical field of view, degrees.
    pub camera_fov: f32,
    /// The direction the light travels (from the light into the scene).
    #[serde(deserialize_with = "de::vec3")]
    pub light_direction: [f32; 3],
    /// Shadow-map texels per side: a power of two, 64 to 4096.
    pub shadow_resolution: u32,
    /// K of the K×K occlusion neighbourhood: odd, 1 to 15.
    pub shadow_kernel: u32,
    /// Bits of the camera depth keys the back-to-front sort compares: 8 to 32.
    pub depth_bits: u32,
    /// Temporal smoothing of each marker's shadow: s ← a·s + (1 − a)·new, 0 ≤ a < 1.
    pub shadow_smoothing: f32,
    /// How dark a fully shadowed marker is (0: no shadows, 1: black).
    pub shadow_strength: f32,
    /// Particle radius in domain units (a sprite's size on screen follows perspective).
    pub particle_size: f32,
    /// Each particle's peak opacity.
    pub opacity: f32,
    /// RGB of a fully lit particle, each channel 0 to 1.
    #[serde(deserialize_with = "de::vec3")]
    pub color: [f32; 3],
    /// RGB the image is cleared to, each channel 0 to 1.
    #[serde(deserialize_with = "de::vec3")]
    pub background: [f32; 3],
}

impl Default for Render {
    fn default() -> Self {
        use spec::*;
        Render {
            width: const { RENDER_WIDTH.u32() },
            height: const { RENDER_HEIGHT.u32() },
            camera_position: const { RENDER_CAMERA_POSITION.vec3() },
            camera_look_at: const { RENDER_CAMERA_LOOK_AT.vec3() },
            camera_fov: const { RENDER_CAMERA_FOV.float() },
            light_direction: const { RENDER_LIGHT_DIRECTION.vec3() },
            shadow_resolution: const { RENDER_SHADOW_RESOLUTION.u32() },
            shadow_kernel: const { RENDER_SHADOW_KERNEL.u32() },
            depth_bits: const { RENDER_DEPTH_BITS.u32() },
            shadow_smoothing: const { RENDER_SHADOW_SMOOTHING.float() },
            shadow_strength: const { RENDER_SHADOW_STRENGTH.float() },
            particle_size: const { RENDER_PARTICLE_SIZE.float() },
            opacity: const { RENDER_OPACITY.float() },
            color: const { RENDER_COLOR.vec3() },
            background: const { RENDER_BACKGROUND.vec3() },
        }
    }
}

/// The solid a target is (`target[].shape`); its keys are on [`Target`].
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TargetShape {
    /// `"sphere"`: the ball of `radius`.
    Sphere,
    /// `"box"`: the box of full extents `size`.
    Box,
    /// `"torus"`: a ring in the local x–z plane of radius `major_radius`,
    /// its tube of radius `minor_radius`.
    Torus,
    /// `"capsule"`: the points within `radius` of the segment along local y
    /// from −`half_length` to `half_length`.
    Capsule,
    /// `"mesh"`: the inside of the triangle mesh `mesh`, by its generalized
    /// winding number.
    Mesh,
}

/// A mesh target's vertex positions at a frame: an OBJ file with the rest
/// mesh's topology.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshKeyframe {
    /// The frame these positions are reached (strictly increasing within a
    /// target).
    pub frame: u32,
    /// The OBJ file, relative to the scene file: as many vertices as the
    /// rest mesh, same faces.
    pub file: PathBuf,
}

/// One `[[target]]` table: a solid, its pose over time, and the frame it
/// takes over from the target before.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// The solid; it decides which of the size keys below are required.
    pub shape: TargetShape,
    /// First frame this target is active (the next target's takes over).
    #[serde(default)]
    pub from_frame: u32,
    /// Sphere and capsule radius.
    #[serde(default)]
    pub radius: Option<f32>,
    /// Box full extents.
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub size: Option<[f32; 3]>,
    /// Torus: ring radius, to the centre of the tube (ring in the local x-z plane).
    #[serde(default)]
    pub major_radius: Option<f32>,
    /// Torus: tube radius, less than `major_radius`.
    #[serde(default)]
    pub minor_radius: Option<f32>,
    /// Capsule: half length of the segment along local y.
    #[serde(default)]
    pub half_length: Option<f32>,
    /// Mesh targets: the OBJ file of the rest pose (relative to the scene file).
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// Mesh targets: keyframed vertex positions (deforming targets).
    #[serde(default, rename = "mesh_keyframe", deserialize_with = "de::tables")]
    pub mesh_keyframes: Vec<MeshKeyframe>,
    /// The target's pose over time, in increasing frame order; a target
    /// read without any gets [`Keyframe::rest`] from the check.
    #[serde(default, rename = "keyframe", deserialize_with = "de::tables")]
    pub keyframes: Vec<Keyframe>,
    /// Multiplier of the attraction towards this target (0 releases the
    /// smoke), times its keyframes' `strength`.
    #[serde(default = "d_strength")]
    pub strength: f32,
    /// A per-particle multiplier of the strength over the target's local
    /// coordinates; absent: every particle is pulled alike.
    #[serde(default, deserialize_with = "de::opt_table")]
    pub strength_map: Option<StrengthMap>,
    /// The loaded mesh (mesh targets), filled in by the scene check.
    #[serde(skip)]
    pub loaded: Option<std::sync::Arc<crate::mesh::target::TargetMesh>>,
}

/// One `[[target.keyframe]]` table: a target's pose at a frame; poses
/// between keyframes are interpolated ([`Target::pose`]).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// The frame this pose is reached (strictly increasing within a target).
    pub frame: u32,
    /// Where the shape's local origin goes (finite).
    #[serde(default = "d_position", deserialize_with = "de::vec3")]
    pub position: [f32; 3],
    /// Euler angles in degrees, applied x, then y, then z.
    #[serde(default = "d_rotation", deserialize_with = "de::vec3")]
    pub rotation: [f32; 3],
    /// Uniform scale of the shape, greater than 0 and at most 100.
    #[serde(default = "d_scale")]
    pub scale: f32,
    /// Multiplier of the target's `strength` at this frame (linear between
    /// keyframes, held before the first and after the last).
    #[serde(default = "d_strength")]
    pub strength: f32,
}

impl Keyframe {
    /// The keyframe a target without any gets: frame 0 at the defaults.
    pub fn rest() -> Self {
        Keyframe {
            frame: 0,
            position: d_position(),
            rotation: d_rotation(),
            scale: d_scale(),
            strength: d_strength(),
        }
    }
}

/// A target's `[target.strength_map]`: each target particle's strength is
/// the target's times the map's value where the particle was sampled.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StrengthMap {
    /// The kind of map (`"ramp"` or `"vertex_color"`).
    pub kind: StrengthMapKind,
    /// Ramp: the direction in the target's local coordinates (non-zero).
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub axis: Option<[f32; 3]>,
    /// Ramp: where along `axis` (local units, along the unit axis) the ramp starts.
    #[serde(default)]
    pub from: Option<f32>,
    /// Ramp: where it ends (not equal to `from`).
    #[serde(default)]
    pub to: Option<f32>,
    /// Ramp: the multiplier at `from` and at `to` (linear between, clamped
    /// beyond). Vertex colour: the multiplier at red 0 and red 1 (default [0, 1]).
    #[serde(default)]
    pub values: Option<Vec<f32>>,
}

/// The kind of a strength map (`target[].strength_map.kind`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum StrengthMapKind {
    /// `"ramp"`: linear along an axis of the target's local coordinates.
    Ramp,
    /// `"vertex_color"`: a mesh target's vertex reds at the nearest surface point.
    VertexColor,
}

/// What a `[[force]]` is (`force[].kind`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ForceKind {
    /// `"wind"`: the smoke's velocity relaxes towards `velocity` at rate `drag`.
    Wind,
    /// `"buoyancy"`: the smoke accelerates by `acceleration`.
    Buoyancy,
    /// `"curl_noise"`: a divergence-free procedural flow (Bridson et al. 2007).
    CurlNoise,
}

impl ForceKind {
    /// The value as a scene file writes it.
    pub fn name(self) -> &'static str {
        match self {
            ForceKind::Wind => "wind",
            ForceKind::Buoyancy => "buoyancy",
            ForceKind::CurlNoise => "curl_noise",
        }
    }
}

/// One `[[force]]` table; which keys it takes depends on its `kind`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Force {
    /// Wind, buoyancy or curl noise.
    pub kind: ForceKind,
    /// Wind: the wind's velocity (domain units per second).
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub velocity: Option<[f32; 3]>,
    /// Wind: the rate (per second) at which the smoke's velocity relaxes to the wind's.
    #[serde(default)]
    pub drag: Option<f32>,
    /// Buoyancy: the acceleration (domain units per second²).
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub acceleration: Option<[f32; 3]>,
    /// Curl noise: the RMS speed of the flow (domain units per second).
    #[serde(default)]
    pub amplitude: Option<f32>,
    /// Curl noise: the feature size (domain units).
    #[serde(default)]
    pub scale: Option<f32>,
    /// Curl noise: how fast the pattern changes (new patterns per second).
    #[serde(default)]
    pub speed: Option<f32>,
    /// Where the force acts; absent: everywhere.
    #[serde(default, deserialize_with = "de::opt_table")]
    pub region: Option<Region>,
    /// The force's strength over time; none: 1 throughout.
    #[serde(default, rename = "keyframe", deserialize_with = "de::tables")]
    pub keyframes: Vec<ForceKeyframe>,
}

/// The shape of a force's region (`force[].region.shape`).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RegionShape {
    /// `"box"`: an axis-aligned box of full extents `size`.
    Box,
    /// `"sphere"`: a ball of `radius`.
    Sphere,
}

/// A force's `[force.region]`: full strength inside, fading to nothing over
/// `falloff` outside.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Box or sphere.
    pub shape: RegionShape,
    /// Its centre (domain units).
    #[serde(deserialize_with = "de::vec3")]
    pub center: [f32; 3],
    /// Box: full extents, each positive.
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub size: Option<[f32; 3]>,
    /// Sphere: radius, positive.
    #[serde(default)]
    pub radius: Option<f32>,
    /// Distance outside the region over which the force fades to 0 (0: a hard edge).
    #[serde(default = "d_falloff")]
    pub falloff: f32,
}

/// One `[[force.keyframe]]`: the force's strength multiplier at a frame.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ForceKeyframe {
    /// The frame (strictly increasing within a force).
    pub frame: u32,
    /// The multiplier (linear between keyframes, held before the first and after the last).
    #[serde(default = "d_strength")]
    pub strength: f32,
}

/// How a collider treats the smoke's velocity at its surface (`collider[].slip`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Slip {
    /// `"free"`: the smoke slides along the surface (only the velocity into
    /// it, relative to the collider's, is removed).
    #[default]
    Free,
    /// `"stick"`: the smoke at the surface moves with the collider.
    Stick,
}

/// One `[[collider]]` table: a solid the smoke flows around, its pose over
/// time, and how the smoke slides along it. Its shape keys are a target's.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Collider {
    /// The solid; it decides which of the size keys below are required.
    pub shape: TargetShape,
    /// Sphere and capsule radius.
    #[serde(default)]
    pub radius: Option<f32>,
    /// Box full extents.
    #[serde(default, deserialize_with = "de::opt_vec3")]
    pub size: Option<[f32; 3]>,
    /// Torus: ring radius.
    #[serde(default)]
    pub major_radius: Option<f32>,
    /// Torus: tube radius, less than `major_radius`.
    #[serde(default)]
    pub minor_radius: Option<f32>,
    /// Capsule: half length of the segment along local y.
    #[serde(default)]
    pub half_length: Option<f32>,
    /// Mesh colliders: the OBJ file (relative to the scene file).
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// Mesh colliders: keyframed vertex positions.
    #[serde(default, rename = "mesh_keyframe", deserialize_with = "de::tables")]
    pub mesh_keyframes: Vec<MeshKeyframe>,
    /// The collider's pose over time, in increasing frame order; one read
    /// without any gets [`ColliderKeyframe::rest`] from the check.
    #[serde(default, rename = "keyframe", deserialize_with = "de::tables")]
    pub keyframes: Vec<ColliderKeyframe>,
    /// Free slip (default) or stick.
    #[serde(default)]
    pub slip: Slip,
    /// Mesh colliders: cells of the signed-distance lattice along the mesh
    /// box's longest side (none: [`spec::COLLIDER_SDF_CELLS`]'s default).
    #[serde(default)]
    pub sdf_cells: Option<u32>,
    /// The loaded mesh and its tree (mesh colliders), filled in by the scene check.
    #[serde(skip)]
    pub loaded: Option<std::sync::Arc<crate::mesh::target::SolidMesh>>,
}

/// One `[[collider.keyframe]]` table: a collider's pose at a frame,
/// interpolated between keyframes as a target's is.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ColliderKeyframe {
    /// The frame this pose is reached (strictly increasing within a collider).
    pub frame: u32,
    /// Where the shape's local origin goes.
    #[serde(default = "d_position", deserialize_with = "de::vec3")]
    pub position: [f32; 3],
    /// Euler angles in degrees, applied x, then y, then z.
    #[serde(default = "d_rotation", deserialize_with = "de::vec3")]
    pub rotation: [f32; 3],
    /// Uniform scale, greater than 0 and at most 100.
    #[serde(default = "d_scale")]
    pub scale: f32,
}

impl Collider {
    /// `sdf_cells`, its default filled in.
    pub fn sdf_cells_or_default(&self) -> u32 {
        self.sdf_cells.unwrap_or(const { spec::COLLIDER_SDF_CELLS.u32() })
    }
}

impl ColliderKeyframe {
    /// The keyframe a collider without any gets: frame 0 at the defaults.
    pub fn rest() -> Self {
        ColliderKeyframe {
            frame: 0,
            position: d_position(),
            rotation: d_rotation(),
            scale: d_scale(),
        }
    }
}

fn d_seed() -> u32 {
    const { spec::SEED.u32() }
}
fn d_frames() -> u32 {
    const { spec::FRAMES.u32() }
}
fn d_dt() -> f32 {
    const { spec::DT.float() }
}
fn d_cells() -> u32 {
    const { spec::DOMAIN_CELLS.u32() }
}
fn d_position() -> [f32; 3] {
    const { spec::KEYFRAME_POSITION.vec3() }
}
fn d_rotation() -> [f32; 3] {
    const { spec::KEYFRAME_ROTATION.vec3() }
}
fn d_scale() -> f32 {
    const { spec::KEYFRAME_SCALE.float() }
}
fn d_strength() -> f32 {
    const { spec::TARGET_STRENGTH.float() }
}
fn d_falloff() -> f32 {
    const { spec::REGION_FALLOFF.float() }
}

impl Scene {
    /// Read and check a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        Scene::load_with(path, &[])
    }

    /// Read a scene file, apply `set` (`--set KEY=VALUE`, in order, the last
    /// of a key winning) to its document, and check the result as a file
    /// holding those values would be checked. An error about an override
    /// names it ([`WispError::Override`]).
    pub fn load_with(path: &Path, set: &[Override]) -> Result<Scene> {
        let bytes = crate::error::read_limited(path, spec::MAX_SCENE_BYTES)?;
        let text = String::from_utf8(bytes).map_err(|e| WispError::Scene {
            file: path.to_path_buf(),
            key: String::new(),
            line: None,
            message: format!(
                "not a scene file: not UTF-8 text (byte {})",
                e.utf8_error().valid_up_to()
            ),
        })?;
        Scene::parse_with(&text, path, set)
    }

    /// Check a scene changed in code (a knob turned, a count scaled) as
    /// reading a file would; mesh targets are loaded again.
    pub fn recheck(&mut self) -> Result<()> {
        self.check()
    }

    /// Parse and check scene text; `path` names it in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene> {
        Scene::parse_with(text, path, &[])
    }

    /// Parse scene text, apply `set` to it and check it (see [`Scene::load_with`]).
    pub fn parse_with(text: &str, path: &Path, set: &[Override]) -> Result<Scene> {
        let mut scene = de::read_with(text, path, set)?;
        scene.path = path.to_path_buf();
        scene.check().map_err(|e| match e {
            // A check's error on an overridden key (or inside its value, or
            // on the table it is in) is the last such override's.
            WispError::Scene {
                key,
                message,
                line: None,
                ..
            } if set.iter().any(|o| o.concerns(&key)) => {
                let o = set.iter().rev().find(|o| o.concerns(&key)).expect("one concerns it");
                o.error(path, &key, message)
            }
            WispError::Scene {
                file,
                key,
                line,
                message,
            } if !set.is_empty() && line.is_none() => WispError::Scene {
                file,
                key,
                line,
                message: format!(
                    "{message} (in the scene as {} make it)",
                    set.iter()
                        .map(|o| format!("--set {}", o.arg()))
                        .collect::<Vec<_>>()
                        .join(" ")
                ),
            },
            other => other,
        })?;
        Ok(scene)
    }

    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> WispError {
        WispError::Scene {
            file: self.path.clone(),
            key: key.into(),
            line: None,
            message: message.into(),
        }
    }

    /// The grid over the domain: cubic cells, `cells` along the longest axis.
    pub fn grid(&self) -> Grid {
        let min = Vec3::from_array(self.domain.min);
        let ext = Vec3::from_array(self.domain.max) - min;
        let cell = ext.max_element() / self.domain.cells as f32;
        let dims = (ext / cell).round().max(Vec3::ONE).as_uvec3();
        Grid {
            origin: min,
            cell,
            dims: dims.min(UVec3::splat(crate::grid::MAX_DIM)),
        }
    }

    /// Whether some `[[collider]]` is a mesh.
    pub fn has_mesh_collider(&self) -> bool {
        self.colliders.iter().any(|c| c.shape == TargetShape::Mesh)
    }

    /// Whether some emitter is a mesh (`shape = "mesh"`).
    pub fn has_mesh_emitter(&self) -> bool {
        self.emitters.iter().any(|e| e.shape == EmitterShape::Mesh)
    }

    /// Whether the markers carry colours: some `[[emitter]]` has a `color`.
    /// Only then is there a colour buffer, a colour stage, and colour in the
    /// PLY, the frames and (with `vdb_color`) the VDB.
    pub fn colored(&self) -> bool {
        self.emitters.iter().any(|e| e.color.is_some())
    }

    /// Emitter `e`'s colour: its own, else `render.color` (else that key's default).
    pub fn emitter_color(&self, e: usize) -> [f32; 3] {
        self.emitters[e]
            .color
            .unwrap_or_else(|| self.render.as_ref().map_or(spec::RENDER_COLOR.vec3(), |r| r.color))
    }

    /// All markers of all emitters (each at most `MAX_MARKERS`, so no overflow).
    pub fn total_markers(&self) -> u64 {
        self.emitters.iter().map(|e| e.markers).fold(0, u64::saturating_add)
    }

    /// Markers emitted by emitter `e` on `frame` (first index, count).
    pub fn emission(&self, e: usize, frame: u32) -> (u64, u64) {
        let em = &self.emitters[e];
        let base: u64 = self.emitters[..e].iter().map(|x| x.markers).sum();
        let done_before = |f: u32| -> u64 {
            if f <= em.start_frame {
                0
            } else if em.rate == 0 {
                em.markers
            } else {
                ((f - em.start_frame) as u64).saturating_mul(em.rate).min(em.markers)
            }
        };
        let a = done_before(frame);
        let b = done_before(frame.saturating_add(1));
        (base + a, b - a)
    }

    /// Markers emitted before `frame` begins plus those emitted on it.
    pub fn emitted_through(&self, frame: u32) -> u64 {
        (0..self.emitters.len())
            .map(|e| {
                let (f, c) = self.emission(e, frame);
                f + c - self.emitters[..e].iter().map(|x| x.markers).sum::<u64>()
            })
            .sum()
    }

    /// Index of the target active on `frame`.
    pub fn target_at(&self, frame: u32) -> usize {
        self.targets.iter().rposition(|t| t.from_frame <= frame).unwrap_or(0)
    }

    /// ω·dt of the attraction's spring: near its target a control particle
    /// feels a spring of stiffness S_a·A_ρ, which one explicit step a frame
    /// resolves only while ω·dt stays small. See [`Scene::attract_substeps`].
    pub fn attraction_omega_dt(&self) -> f64 {
        let c = &self.control;
        // A target's strength multiplies the spring's stiffness (1 in scenes without strengths).
        let s = self.max_strength() as f64;
        self.dt as f64 * (c.attraction as f64 * c.attraction_ramp as f64 * s).max(0.0).sqrt()
    }

    /// Attraction substeps per frame, so that ω·h ≤ 1 in each: ⌈ω·dt⌉ (1 for
    /// every shipped scene, whose ω·dt is 0.58). Scenes needing more than
    /// [`MAX_ATTRACT_SUBSTEPS`] are refused.
    pub fn attract_substeps(&self) -> u32 {
        self.attraction_omega_dt()
            .ceil()
            .clamp(1.0, MAX_ATTRACT_SUBSTEPS as f64) as u32
    }

    /// The largest strength any target particle has at any frame (1 without strengths).
    pub fn max_strength(&self) -> f32 {
        match self.targets.iter().any(Target::uses_strength) {
            true => self.targets.iter().map(Target::max_strength).fold(0.0, f32::max),
            false => 1.0,
        }
    }

    /// Whether the attraction runs its strength path (some target's strength is not the paper's 1).
    pub fn uses_strength(&self) -> bool {
        self.targets.iter().any(Target::uses_strength)
    }

    /// A radius in domain units as whole cells (1 to 16).
    pub fn radius_cells(&self, r: f32) -> u32 {
        (r / self.grid().cell).round().clamp(1.0, 16.0) as u32
    }

    /// A path in the scene file, relative to the file's directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }
}
