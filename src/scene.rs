//! Scene files: TOML, read with serde, unknown keys rejected, every value
//! checked against a stated range. `docs/scene-format.md` documents each key.

use crate::error::{Result, WispError};
use crate::grid::Grid;
use glam::{Mat3, Quat, UVec3, Vec3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Most emitters a scene may have (they share one per-frame parameter block).
pub const MAX_EMITTERS: usize = 8;
pub const MAX_TARGETS: usize = 16;
/// Markers per scene: bounded by device memory in practice; this keeps every
/// marker index and count inside 32 bits with room to spare.
pub const MAX_MARKERS: u64 = 1 << 28;
pub const MAX_CONTROLS: u32 = 1 << 20;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    #[serde(default)]
    pub name: String,
    #[serde(default = "d_seed")]
    pub seed: u32,
    #[serde(default = "d_frames")]
    pub frames: u32,
    #[serde(default = "d_dt")]
    pub dt: f32,
    pub domain: Domain,
    #[serde(rename = "emitter")]
    pub emitters: Vec<Emitter>,
    #[serde(default)]
    pub control: Control,
    #[serde(default)]
    pub redistribute: Redistribute,
    /// Vortex turbulence; absent: no vortex stage runs and no vortex buffer exists.
    #[serde(default)]
    pub turbulence: Option<Turbulence>,
    /// Frames to render; absent: no render stage runs and no render buffer exists.
    #[serde(default)]
    pub render: Option<Render>,
    /// What `--export vdb` writes.
    #[serde(default)]
    pub export: Export,
    #[serde(rename = "target")]
    pub targets: Vec<Target>,
    /// The file it was read from (for messages), not a key.
    #[serde(skip)]
    pub path: PathBuf,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Cells along the longest axis; cells are cubes.
    #[serde(default = "d_cells")]
    pub cells: u32,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum EmitterShape {
    Box,
    Sphere,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Emitter {
    pub shape: EmitterShape,
    pub center: [f32; 3],
    /// Box: full extents.
    #[serde(default)]
    pub size: Option<[f32; 3]>,
    /// Sphere: radius.
    #[serde(default)]
    pub radius: Option<f32>,
    pub markers: u64,
    #[serde(default)]
    pub start_frame: u32,
    /// Markers per frame; 0 emits all at once on `start_frame`.
    #[serde(default)]
    pub rate: u64,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// Place control particles on frames where smoke is emitted.
    #[default]
    Once,
    /// Place control particles every frame until there are `count`.
    EveryFrame,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// N: control particles, and target particles.
    pub count: u32,
    /// r_m, domain units (blur radius of the marker density).
    pub marker_radius: f32,
    /// r_c, domain units (blur radius of the control density).
    pub control_radius: f32,
    pub placement: Placement,
    /// C_init: darts thrown per placement.
    pub darts: u32,
    /// Accept a dart while control density < ratio · (N / M) · marker density.
    pub density_ratio: f32,
    /// C_opt: swap proposals per frame.
    pub swaps: u32,
    /// S_a.
    pub attraction: f32,
    /// A_φ (domain units).
    pub attraction_offset: f32,
    /// A_ρ (per domain unit).
    pub attraction_ramp: f32,
    /// Velocity damping per step, 0..1.
    pub damping: f32,
    /// r_v of the Shepard interpolation (domain units).
    pub velocity_radius: f32,
}

impl Default for Control {
    fn default() -> Self {
        Control {
            count: 10_000,
            marker_radius: 0.1,
            control_radius: 0.1,
            placement: Placement::Once,
            darts: 200_000,
            density_ratio: 1.0,
            swaps: 50_000,
            attraction: 30.0,
            attraction_offset: 0.0,
            attraction_ramp: 10.0,
            damping: 0.3,
            velocity_radius: 0.12,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Redistribute {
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
        Redistribute {
            enabled: true,
            count: 400_000,
            epsilon: 0.01,
            tries: 16,
        }
    }
}

/// The `[turbulence]` table: vortex particles (paper §5).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Turbulence {
    /// Most vortex particles alive at once.
    pub capacity: u32,
    /// Mean vortex radius σ (domain units) and its relative spread (σ is drawn
    /// uniformly in mean · (1 ± spread)).
    pub radius: f32,
    pub radius_spread: f32,
    /// Mean vorticity magnitude |ω| and its relative spread.
    pub magnitude: f32,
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
    /// Particle strength exchange: υ and d_max (domain units).
    pub pse_strength: f32,
    pub pse_distance: f32,
    /// Spinning (vortex stretching by the velocity Jacobian).
    pub spinning: bool,
}

impl Default for Turbulence {
    fn default() -> Self {
        Turbulence {
            capacity: 2000,
            radius: 0.1,
            radius_spread: 0.3,
            magnitude: 4.0,
            magnitude_spread: 0.3,
            max_magnitude: 16.0,
            spawn_darts: 500,
            spawn_density: 0.5,
            spawn_energy: 0.02,
            remove_density: 0.05,
            remove_magnitude: 0.05,
            pse_strength: 0.1,
            pse_distance: 0.2,
            spinning: true,
        }
    }
}

/// The `[render]` table: stochastic shadow mapping, depth sort and
/// back-to-front compositing of the markers (paper §7.1).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Render {
    pub width: u32,
    pub height: u32,
    pub camera_position: [f32; 3],
    pub camera_look_at: [f32; 3],
    /// Vertical field of view, degrees.
    pub camera_fov: f32,
    /// The direction the light travels (from the light into the scene).
    pub light_direction: [f32; 3],
    /// Shadow-map texels per side: a power of two, 64 to 4096.
    pub shadow_resolution: u32,
    /// K of the K×K occlusion neighbourhood: odd, 1 to 15.
    pub shadow_kernel: u32,
    /// Temporal smoothing of each marker's shadow: s ← a·s + (1 − a)·new, 0 ≤ a < 1.
    pub shadow_smoothing: f32,
    /// How dark a fully shadowed marker is (0: no shadows, 1: black).
    pub shadow_strength: f32,
    /// Particle radius in domain units (a sprite's size on screen follows perspective).
    pub particle_size: f32,
    /// Each particle's peak opacity.
    pub opacity: f32,
    pub color: [f32; 3],
    pub background: [f32; 3],
}

impl Default for Render {
    fn default() -> Self {
        Render {
            width: 640,
            height: 480,
            camera_position: [0.0, 0.4, 3.4],
            camera_look_at: [0.0, 0.0, 0.0],
            camera_fov: 40.0,
            light_direction: [-0.5, -1.0, -0.4],
            shadow_resolution: 1024,
            shadow_kernel: 7,
            shadow_smoothing: 0.6,
            shadow_strength: 0.85,
            particle_size: 0.008,
            opacity: 0.25,
            color: [0.92, 0.92, 0.95],
            background: [0.04, 0.05, 0.07],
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
    pub vdb_compression: crate::vdb::Compression,
    /// Store values as 16-bit half floats (half the size, 3 significant digits).
    pub vdb_half: bool,
}

impl Default for Export {
    fn default() -> Self {
        Export {
            vdb_cells: None,
            vdb_velocity: false,
            vdb_density_scale: 1.0,
            vdb_compression: crate::vdb::Compression::Zlib,
            vdb_half: false,
        }
    }
}

impl Export {
    fn check(&self, scene: &Scene) -> Result<()> {
        if let Some(n) = self.vdb_cells {
            let voxels = crate::volume::padded_voxels(&crate::volume::export_grid(scene));
            if !(8..=1024).contains(&n) || voxels > crate::volume::MAX_EXPORT_VOXELS {
                return Err(scene.err(
                    "export.vdb_cells",
                    format!(
                        "{n} is out of range: 8 to 1024 voxels along the longest axis, at most 2^25 voxels in all (this domain: {voxels})"
                    ),
                ));
            }
        }
        let s = self.vdb_density_scale;
        if !(s.is_finite() && s > 0.0 && s <= 1e6) {
            return Err(scene.err(
                "export.vdb_density_scale",
                format!("{s} is out of range: greater than 0, at most 1e6"),
            ));
        }
        Ok(())
    }
}

/// Largest vortex radius in cells: bounds the splat footprint and the
/// fixed-point range (see sim::vortex).
pub const MAX_VORTEX_RADIUS_CELLS: f32 = 8.0;
pub const MAX_VORTICES: u32 = 1 << 20;

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TargetShape {
    Sphere,
    Box,
    Torus,
    Capsule,
    Mesh,
}

/// A mesh target's vertex positions at a frame: an OBJ file with the rest
/// mesh's topology.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshKeyframe {
    pub frame: u32,
    pub file: PathBuf,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub shape: TargetShape,
    /// First frame this target is active (the next target's takes over).
    #[serde(default)]
    pub from_frame: u32,
    /// Sphere and capsule radius.
    #[serde(default)]
    pub radius: Option<f32>,
    /// Box full extents.
    #[serde(default)]
    pub size: Option<[f32; 3]>,
    /// Torus: ring radius and tube radius (ring in the local x-z plane).
    #[serde(default)]
    pub major_radius: Option<f32>,
    #[serde(default)]
    pub minor_radius: Option<f32>,
    /// Capsule: half length of the segment along local y.
    #[serde(default)]
    pub half_length: Option<f32>,
    /// Mesh targets: the OBJ file of the rest pose (relative to the scene file).
    #[serde(default)]
    pub mesh: Option<PathBuf>,
    /// Mesh targets: keyframed vertex positions (deforming targets).
    #[serde(default, rename = "mesh_keyframe")]
    pub mesh_keyframes: Vec<MeshKeyframe>,
    #[serde(default, rename = "keyframe")]
    pub keyframes: Vec<Keyframe>,
    /// The loaded mesh (mesh targets), filled in by the scene check.
    #[serde(skip)]
    pub loaded: Option<std::sync::Arc<crate::mesh::target::TargetMesh>>,
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    pub frame: u32,
    #[serde(default)]
    pub position: [f32; 3],
    /// Euler angles in degrees, applied x, then y, then z.
    #[serde(default)]
    pub rotation: [f32; 3],
    #[serde(default = "d_scale")]
    pub scale: f32,
}

fn d_seed() -> u32 {
    1
}
fn d_frames() -> u32 {
    150
}
fn d_dt() -> f32 {
    1.0 / 30.0
}
fn d_cells() -> u32 {
    64
}
fn d_scale() -> f32 {
    1.0
}

/// A rigid pose with uniform scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: Vec3,
    pub rotation: Quat,
    pub scale: f32,
}

impl Pose {
    pub fn to_world(&self, local: Vec3) -> Vec3 {
        self.position + self.rotation * (local * self.scale)
    }
    pub fn to_local(&self, world: Vec3) -> Vec3 {
        (self.rotation.inverse() * (world - self.position)) / self.scale
    }
}

/// The analytic shapes, in local coordinates (unit pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Sphere { radius: f32 },
    Box { half: Vec3 },
    Torus { major: f32, minor: f32 },
    Capsule { half_length: f32, radius: f32 },
}

impl Shape {
    /// Signed distance in local coordinates (negative inside).
    pub fn sdf(&self, p: Vec3) -> f32 {
        match *self {
            Shape::Sphere { radius } => p.length() - radius,
            Shape::Box { half } => {
                let q = p.abs() - half;
                q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
            }
            Shape::Torus { major, minor } => {
                let q = glam::Vec2::new(glam::Vec2::new(p.x, p.z).length() - major, p.y);
                q.length() - minor
            }
            Shape::Capsule { half_length, radius } => {
                let y = p.y.clamp(-half_length, half_length);
                (p - Vec3::new(0.0, y, 0.0)).length() - radius
            }
        }
    }

    /// Half extents of the local bounding box.
    pub fn half_extents(&self) -> Vec3 {
        match *self {
            Shape::Sphere { radius } => Vec3::splat(radius),
            Shape::Box { half } => half,
            Shape::Torus { major, minor } => Vec3::new(major + minor, minor, major + minor),
            Shape::Capsule { half_length, radius } => Vec3::new(radius, half_length + radius, radius),
        }
    }

    /// Kind code and four parameters, as the kernels read them (WGSL `TargetShape`).
    pub fn gpu(&self) -> (u32, [f32; 4]) {
        match *self {
            Shape::Sphere { radius } => (0, [radius, 0.0, 0.0, 0.0]),
            Shape::Box { half } => (1, [half.x, half.y, half.z, 0.0]),
            Shape::Torus { major, minor } => (2, [major, minor, 0.0, 0.0]),
            Shape::Capsule { half_length, radius } => (3, [half_length, radius, 0.0, 0.0]),
        }
    }
}

impl Target {
    pub fn shape(&self) -> Shape {
        match self.shape {
            TargetShape::Sphere => Shape::Sphere {
                radius: self.radius.unwrap_or(0.5),
            },
            TargetShape::Box => Shape::Box {
                half: Vec3::from_array(self.size.unwrap_or([1.0; 3])) * 0.5,
            },
            TargetShape::Torus => Shape::Torus {
                major: self.major_radius.unwrap_or(0.5),
                minor: self.minor_radius.unwrap_or(0.2),
            },
            TargetShape::Capsule => Shape::Capsule {
                half_length: self.half_length.unwrap_or(0.3),
                radius: self.radius.unwrap_or(0.2),
            },
            // A mesh's distance is a grid, not a formula; its box stands in.
            TargetShape::Mesh => {
                let (lo, hi) = self.local_box();
                Shape::Box { half: (hi - lo) * 0.5 }
            }
        }
    }

    /// The local bounding box (a mesh's over its rest pose and keyframes).
    pub fn local_box(&self) -> (Vec3, Vec3) {
        match (&self.shape, &self.loaded) {
            (TargetShape::Mesh, Some(m)) => m.local_bounds(),
            (TargetShape::Mesh, None) => (Vec3::ZERO, Vec3::ZERO),
            _ => {
                let h = self.shape().half_extents();
                (-h, h)
            }
        }
    }

    /// The keyframed pose at `frame` (linear in position and scale, slerp in rotation).
    pub fn pose(&self, frame: u32) -> Pose {
        let k = &self.keyframes;
        let pose_of = |kf: &Keyframe| Pose {
            position: Vec3::from_array(kf.position),
            rotation: euler_deg(kf.rotation),
            scale: kf.scale,
        };
        if k.is_empty() {
            return Pose {
                position: Vec3::ZERO,
                rotation: Quat::IDENTITY,
                scale: 1.0,
            };
        }
        if frame <= k[0].frame {
            return pose_of(&k[0]);
        }
        for w in k.windows(2) {
            if frame <= w[1].frame {
                let t = (frame - w[0].frame) as f32 / (w[1].frame - w[0].frame) as f32;
                let (a, b) = (pose_of(&w[0]), pose_of(&w[1]));
                return Pose {
                    position: a.position.lerp(b.position, t),
                    rotation: a.rotation.slerp(b.rotation, t),
                    scale: a.scale + (b.scale - a.scale) * t,
                };
            }
        }
        pose_of(k.last().expect("non-empty"))
    }
}

/// The world box around a local box under a pose (the posed box, boxed again).
fn world_box((lo, hi): (Vec3, Vec3), pose: &Pose) -> (Vec3, Vec3) {
    let rot = Mat3::from_quat(pose.rotation);
    let abs = Mat3::from_cols(rot.x_axis.abs(), rot.y_axis.abs(), rot.z_axis.abs());
    let half = abs * ((hi - lo) * 0.5 * pose.scale);
    let centre = pose.to_world((lo + hi) * 0.5);
    (centre - half, centre + half)
}

pub fn euler_deg(r: [f32; 3]) -> Quat {
    let [x, y, z] = r.map(f32::to_radians);
    Quat::from_rotation_z(z) * Quat::from_rotation_y(y) * Quat::from_rotation_x(x)
}

impl Scene {
    /// Read and check a scene file.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = std::fs::read_to_string(path).map_err(|e| WispError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Scene::parse(&text, path)
    }

    /// Parse and check scene text; `path` names it in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            let (line, col) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
            let key = error_key(e.message(), text, e.span().map(|s| s.start));
            WispError::Scene {
                file: path.to_path_buf(),
                key,
                line: (line > 0).then_some((line, col)),
                message: e.message().trim().to_string(),
            }
        })?;
        scene.path = path.to_path_buf();
        scene.check()?;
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

    pub fn total_markers(&self) -> u64 {
        self.emitters.iter().map(|e| e.markers).sum()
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
        let b = done_before(frame + 1);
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

    /// A radius in domain units as whole cells (1 to 16).
    pub fn radius_cells(&self, r: f32) -> u32 {
        (r / self.grid().cell).round().clamp(1.0, 16.0) as u32
    }

    fn check(&mut self) -> Result<()> {
        let fin3 = |v: [f32; 3]| v.iter().all(|x| x.is_finite());
        if !(1..=1_000_000).contains(&self.frames) {
            return Err(self.err("frames", format!("{} is out of range: 1 to 1000000", self.frames)));
        }
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 1.0) {
            return Err(self.err(
                "dt",
                format!(
                    "{} is out of range: greater than 0, at most 1 (seconds per frame)",
                    self.dt
                ),
            ));
        }
        let d = &self.domain;
        if !fin3(d.min) || !fin3(d.max) {
            return Err(self.err("domain", "min and max must be finite"));
        }
        for a in 0..3 {
            if d.max[a] <= d.min[a] {
                return Err(self.err(
                    "domain",
                    format!(
                        "empty or inverted: max[{a}] = {} must be greater than min[{a}] = {}",
                        d.max[a], d.min[a]
                    ),
                ));
            }
        }
        if !(8..=512).contains(&d.cells) {
            return Err(self.err(
                "domain.cells",
                format!("{} is out of range: 8 to 512 cells along the longest axis", d.cells),
            ));
        }
        let grid = self.grid();
        let (lo, hi) = (grid.origin, grid.max_corner());
        let extent = (hi - lo).max_element();

        if self.emitters.is_empty() || self.emitters.len() > MAX_EMITTERS {
            return Err(self.err(
                "emitter",
                format!(
                    "{} emitters: a scene needs 1 to {MAX_EMITTERS} [[emitter]] tables",
                    self.emitters.len()
                ),
            ));
        }
        for (i, e) in self.emitters.iter().enumerate() {
            let key = |k: &str| format!("emitter[{i}].{k}");
            if !fin3(e.center) {
                return Err(self.err(key("center"), "must be finite"));
            }
            if e.markers == 0 || e.markers > MAX_MARKERS {
                return Err(self.err(
                    key("markers"),
                    format!("{} is out of range: 1 to {MAX_MARKERS}", e.markers),
                ));
            }
            let half = match e.shape {
                EmitterShape::Box => {
                    let s = e
                        .size
                        .ok_or_else(|| self.err(key("size"), "a box emitter needs size = [x, y, z]"))?;
                    if !fin3(s) || s.iter().any(|&x| x <= 0.0) {
                        return Err(self.err(key("size"), format!("{s:?}: every extent must be positive")));
                    }
                    if e.radius.is_some() {
                        return Err(self.err(key("radius"), "a box emitter takes size, not radius"));
                    }
                    Vec3::from_array(s) * 0.5
                }
                EmitterShape::Sphere => {
                    let r = e
                        .radius
                        .ok_or_else(|| self.err(key("radius"), "a sphere emitter needs radius"))?;
                    if !(r.is_finite() && r > 0.0) {
                        return Err(self.err(key("radius"), format!("{r} must be positive")));
                    }
                    if e.size.is_some() {
                        return Err(self.err(key("size"), "a sphere emitter takes radius, not size"));
                    }
                    Vec3::splat(r)
                }
            };
            let c = Vec3::from_array(e.center);
            if (c - half).cmplt(lo).any() || (c + half).cmpgt(hi).any() {
                return Err(self.err(
                    key("center"),
                    format!("the emitter reaches outside the domain {lo} .. {hi}"),
                ));
            }
            if e.start_frame >= self.frames {
                return Err(self.err(
                    key("start_frame"),
                    format!("{} is not before the last frame ({})", e.start_frame, self.frames),
                ));
            }
        }
        let total = self.total_markers();
        if total > MAX_MARKERS {
            return Err(self.err("emitter", format!("{total} markers in all: at most {MAX_MARKERS}")));
        }

        let c = self.control.clone();
        if c.count == 0 || c.count > MAX_CONTROLS {
            return Err(self.err(
                "control.count",
                format!("{} is out of range: 1 to {MAX_CONTROLS}", c.count),
            ));
        }
        if c.count as u64 > total {
            return Err(self.err(
                "control.count",
                format!("{} is more than the {total} markers emitted", c.count),
            ));
        }
        for (k, r) in [
            ("control.marker_radius", c.marker_radius),
            ("control.control_radius", c.control_radius),
        ] {
            let cells = r / grid.cell;
            if !(r.is_finite() && r > 0.0) || cells > 16.5 {
                return Err(self.err(
                    k,
                    format!(
                        "{r} is out of range: greater than 0, at most 16 cells ({} domain units)",
                        16.0 * grid.cell
                    ),
                ));
            }
        }
        let ranges: [(&str, f32, f32, f32); 6] = [
            ("control.density_ratio", c.density_ratio, 1e-3, 1e3),
            ("control.attraction", c.attraction, 0.0, 1e4),
            ("control.attraction_offset", c.attraction_offset, 0.0, extent),
            ("control.attraction_ramp", c.attraction_ramp, 1e-3, 1e6),
            ("control.damping", c.damping, 0.0, 1.0),
            (
                "control.velocity_radius",
                c.velocity_radius,
                grid.cell * 0.5,
                extent * 0.5,
            ),
        ];
        for (k, v, lo_, hi_) in ranges {
            if !(v.is_finite() && v >= lo_ && v <= hi_) {
                return Err(self.err(k, format!("{v} is out of range: {lo_} to {hi_}")));
            }
        }
        if c.darts > 100_000_000 {
            return Err(self.err("control.darts", format!("{} is out of range: 0 to 100000000", c.darts)));
        }
        if c.swaps > 100_000_000 {
            return Err(self.err("control.swaps", format!("{} is out of range: 0 to 100000000", c.swaps)));
        }
        if let Some(t) = self.turbulence.clone() {
            if t.capacity == 0 || t.capacity > MAX_VORTICES {
                return Err(self.err(
                    "turbulence.capacity",
                    format!("{} is out of range: 1 to {MAX_VORTICES}", t.capacity),
                ));
            }
            let max_r = grid.cell * MAX_VORTEX_RADIUS_CELLS / (1.0 + t.radius_spread.max(0.0));
            let checks: [(&str, f32, f32, f32); 12] = [
                ("turbulence.radius", t.radius, grid.cell * 0.5, max_r),
                ("turbulence.radius_spread", t.radius_spread, 0.0, 0.9),
                ("turbulence.magnitude", t.magnitude, 0.0, 1e3),
                ("turbulence.magnitude_spread", t.magnitude_spread, 0.0, 1.0),
                (
                    "turbulence.max_magnitude",
                    t.max_magnitude,
                    t.magnitude * (1.0 + t.magnitude_spread),
                    256.0,
                ),
                ("turbulence.spawn_density", t.spawn_density, 0.0, 1e6),
                ("turbulence.spawn_energy", t.spawn_energy, 0.0, 1e6),
                ("turbulence.remove_density", t.remove_density, 0.0, 1e6),
                ("turbulence.remove_magnitude", t.remove_magnitude, 0.0, t.max_magnitude),
                ("turbulence.pse_strength", t.pse_strength, 0.0, 10.0),
                ("turbulence.pse_distance", t.pse_distance, grid.cell * 0.5, extent * 0.5),
                ("turbulence.spawn_darts", t.spawn_darts as f32, 0.0, 1e7),
            ];
            for (k, v, lo_, hi_) in checks {
                if !(v.is_finite() && v >= lo_ && v <= hi_) {
                    return Err(self.err(k, format!("{v} is out of range: {lo_} to {hi_}")));
                }
            }
        }
        if let Some(r) = self.render.clone() {
            let key = |k: &str| format!("render.{k}");
            if !(16..=8192).contains(&r.width) {
                return Err(self.err(key("width"), format!("{} is out of range: 16 to 8192 pixels", r.width)));
            }
            if !(16..=8192).contains(&r.height) {
                return Err(self.err(
                    key("height"),
                    format!("{} is out of range: 16 to 8192 pixels", r.height),
                ));
            }
            if !fin3(r.camera_position) || !fin3(r.camera_look_at) {
                return Err(self.err(
                    key("camera_position"),
                    "camera_position and camera_look_at must be finite",
                ));
            }
            let view = Vec3::from_array(r.camera_look_at) - Vec3::from_array(r.camera_position);
            if view.length() < 1e-6 {
                return Err(self.err(
                    key("camera_look_at"),
                    "equals camera_position: the camera looks nowhere (zero-length view direction)",
                ));
            }
            if !(r.camera_fov.is_finite() && r.camera_fov >= 1.0 && r.camera_fov <= 170.0) {
                return Err(self.err(
                    key("camera_fov"),
                    format!("{} is out of range: 1 to 170 degrees", r.camera_fov),
                ));
            }
            if !fin3(r.light_direction) || Vec3::from_array(r.light_direction).length() < 1e-6 {
                return Err(self.err(key("light_direction"), "must be a finite, non-zero direction"));
            }
            if !(r.shadow_resolution.is_power_of_two() && (64..=4096).contains(&r.shadow_resolution)) {
                return Err(self.err(
                    key("shadow_resolution"),
                    format!("{} is not allowed: a power of two from 64 to 4096", r.shadow_resolution),
                ));
            }
            if r.shadow_kernel % 2 == 0 || !(1..=15).contains(&r.shadow_kernel) {
                return Err(self.err(
                    key("shadow_kernel"),
                    format!("{} is not allowed: an odd number from 1 to 15", r.shadow_kernel),
                ));
            }
            let unit: [(&str, f32, f32, f32); 4] = [
                ("shadow_smoothing", r.shadow_smoothing, 0.0, 0.99),
                ("shadow_strength", r.shadow_strength, 0.0, 1.0),
                ("opacity", r.opacity, 0.001, 1.0),
                ("particle_size", r.particle_size, 1e-5, extent * 0.1),
            ];
            for (k, v, lo_, hi_) in unit {
                if !(v.is_finite() && v >= lo_ && v <= hi_) {
                    return Err(self.err(key(k), format!("{v} is out of range: {lo_} to {hi_}")));
                }
            }
            for (k, c) in [("color", r.color), ("background", r.background)] {
                if !c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
                    return Err(self.err(key(k), format!("{c:?}: each channel 0 to 1")));
                }
            }
        }
        let r = &self.redistribute;
        if !(r.epsilon.is_finite() && (0.0..=1000.0).contains(&r.epsilon)) {
            return Err(self.err(
                "redistribute.epsilon",
                format!("{} is out of range: 0 to 1000", r.epsilon),
            ));
        }
        if !(1..=256).contains(&r.tries) {
            return Err(self.err("redistribute.tries", format!("{} is out of range: 1 to 256", r.tries)));
        }

        if self.targets.is_empty() || self.targets.len() > MAX_TARGETS {
            return Err(self.err(
                "target",
                format!(
                    "{} targets: a scene needs 1 to {MAX_TARGETS} [[target]] tables",
                    self.targets.len()
                ),
            ));
        }
        if self.targets[0].from_frame != 0 {
            return Err(self.err("target[0].from_frame", "the first target must start at frame 0"));
        }
        for i in 0..self.targets.len() {
            let t = self.targets[i].clone();
            let key = |k: &str| format!("target[{i}].{k}");
            if i > 0 && t.from_frame <= self.targets[i - 1].from_frame {
                return Err(self.err(key("from_frame"), "targets must be listed in increasing from_frame"));
            }
            let pos = |k: &str, v: Option<f32>, needed: bool| -> Result<()> {
                match v {
                    None if needed => Err(self.err(key(k), format!("a {:?} target needs {k}", t.shape).to_lowercase())),
                    Some(x) if !(x.is_finite() && x > 0.0) => Err(self.err(key(k), format!("{x} must be positive"))),
                    _ => Ok(()),
                }
            };
            match t.shape {
                TargetShape::Sphere => pos("radius", t.radius, true)?,
                TargetShape::Box => {
                    let s = t
                        .size
                        .ok_or_else(|| self.err(key("size"), "a box target needs size = [x, y, z]"))?;
                    if !fin3(s) || s.iter().any(|&x| x <= 0.0) {
                        return Err(self.err(key("size"), format!("{s:?}: every extent must be positive")));
                    }
                }
                TargetShape::Torus => {
                    pos("major_radius", t.major_radius, true)?;
                    pos("minor_radius", t.minor_radius, true)?;
                    if t.minor_radius >= t.major_radius {
                        return Err(self.err(key("minor_radius"), "must be smaller than major_radius"));
                    }
                }
                TargetShape::Capsule => {
                    pos("radius", t.radius, true)?;
                    pos("half_length", t.half_length, true)?;
                }
                TargetShape::Mesh => {}
            }
            // A key of another shape is a mistake (a sphere has no size).
            let own: &[&str] = match t.shape {
                TargetShape::Sphere => &["radius"],
                TargetShape::Box => &["size"],
                TargetShape::Torus => &["major_radius", "minor_radius"],
                TargetShape::Capsule => &["radius", "half_length"],
                TargetShape::Mesh => &["mesh", "mesh_keyframe"],
            };
            let given = [
                ("radius", t.radius.is_some()),
                ("size", t.size.is_some()),
                ("major_radius", t.major_radius.is_some()),
                ("minor_radius", t.minor_radius.is_some()),
                ("half_length", t.half_length.is_some()),
                ("mesh", t.mesh.is_some()),
                ("mesh_keyframe", !t.mesh_keyframes.is_empty()),
            ];
            if let Some((k, _)) = given.iter().find(|(k, g)| *g && !own.contains(k)) {
                let shape = format!("{:?}", t.shape).to_lowercase();
                return Err(self.err(
                    key(k),
                    format!("a {shape} target has no {k}; its keys are {}", own.join(", ")),
                ));
            }
            if t.shape == TargetShape::Mesh {
                let loaded = self.load_mesh(i)?;
                self.targets[i].loaded = Some(std::sync::Arc::new(loaded));
            }
            if t.keyframes.is_empty() {
                self.targets[i].keyframes.push(Keyframe {
                    frame: 0,
                    position: [0.0; 3],
                    rotation: [0.0; 3],
                    scale: 1.0,
                });
            }
            let t = self.targets[i].clone();
            let local = t.local_box();
            for (j, kf) in t.keyframes.iter().enumerate() {
                let kk = |k: &str| format!("target[{i}].keyframe[{j}].{k}");
                if j > 0 && kf.frame <= t.keyframes[j - 1].frame {
                    return Err(self.err(kk("frame"), "keyframes must be in increasing frame order"));
                }
                if !fin3(kf.position) || !fin3(kf.rotation) {
                    let k = if fin3(kf.position) { "rotation" } else { "position" };
                    return Err(self.err(kk(k), "position and rotation must be finite"));
                }
                if !(kf.scale.is_finite() && kf.scale > 0.0 && kf.scale <= 100.0) {
                    return Err(self.err(
                        kk("scale"),
                        format!("{} is out of range: greater than 0, at most 100", kf.scale),
                    ));
                }
                // The posed shape's bounding box must lie in the domain.
                let pose = Pose {
                    position: Vec3::from_array(kf.position),
                    rotation: euler_deg(kf.rotation),
                    scale: kf.scale,
                };
                let (wlo, whi) = world_box(local, &pose);
                if wlo.cmplt(lo).any() || whi.cmpgt(hi).any() {
                    return Err(self.err(
                        kk("position"),
                        format!("the target reaches outside the domain {lo} .. {hi} (its box is {wlo} .. {whi})"),
                    ));
                }
                let h = (local.1 - local.0) * 0.5 * kf.scale;
                if h.min_element() * 2.0 < grid.cell {
                    let k = if kf.scale < 1.0 {
                        kk("scale")
                    } else {
                        key(match t.shape {
                            TargetShape::Box => "size",
                            TargetShape::Sphere | TargetShape::Capsule => "radius",
                            TargetShape::Torus => "minor_radius",
                            TargetShape::Mesh => "mesh",
                        })
                    };
                    return Err(self.err(
                        k,
                        format!(
                            "the target is thinner than one grid cell ({} units): it has no inside to sample",
                            grid.cell
                        ),
                    ));
                }
            }
            // Between keyframes a turning shape can reach further than at
            // either end: check every frame the target is active.
            let end = self
                .targets
                .get(i + 1)
                .map(|n| n.from_frame)
                .unwrap_or(self.frames)
                .min(self.frames);
            for f in t.from_frame..end {
                let (wlo, whi) = world_box(local, &t.pose(f));
                if wlo.cmplt(lo).any() || whi.cmpgt(hi).any() {
                    return Err(self.err(
                        format!("target[{i}].keyframe"),
                        format!(
                            "at frame {f}, between keyframes, the target reaches outside the domain {lo} .. {hi} (its box is {wlo} .. {whi}); leave room or add a keyframe"
                        ),
                    ));
                }
            }
        }
        self.export.check(self)
    }
}

impl Scene {
    /// A path in the scene file, relative to the file's directory.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }

    /// Load target `i`'s mesh and keyframes; errors name the key and the file.
    fn load_mesh(&self, i: usize) -> Result<crate::mesh::target::TargetMesh> {
        let t = &self.targets[i];
        let key = |k: &str| format!("target[{i}].{k}");
        let Some(rel) = &t.mesh else {
            return Err(self.err(
                key("mesh"),
                "a mesh target needs mesh = \"file.obj\" (relative to the scene file)",
            ));
        };
        let mut keys = Vec::new();
        for (j, k) in t.mesh_keyframes.iter().enumerate() {
            if j > 0 && k.frame <= t.mesh_keyframes[j - 1].frame {
                return Err(self.err(
                    key(&format!("mesh_keyframe[{j}].frame")),
                    "mesh keyframes must be in increasing frame order",
                ));
            }
            keys.push((k.frame, self.resolve(&k.file)));
        }
        let as_scene = |k: String, e: WispError| match e {
            WispError::Io { path, source } => self.err(k, format!("cannot read {}: {source}", path.display())),
            other => self.err(k, other.to_string()),
        };
        let path = self.resolve(rel);
        // Name the keyframe whose file failed, else the mesh key.
        crate::mesh::target::TargetMesh::load(&path, &keys).map_err(|e| {
            let bad = match &e {
                WispError::Io { path: p, .. } | WispError::Mesh { file: p, .. } => {
                    keys.iter().position(|(_, k)| k == p)
                }
                _ => None,
            };
            match bad {
                Some(j) => as_scene(key(&format!("mesh_keyframe[{j}].file")), e),
                None => as_scene(key("mesh"), e),
            }
        })
    }
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| before.len() - i).unwrap_or(before.len() + 1);
    (line, col)
}

/// The key a parse error is about: serde names it for unknown and missing
/// fields ("unknown field `x`"); for a bad value (wrong type, unknown variant,
/// negative count) it is the key on the line the error points at.
fn error_key(msg: &str, text: &str, offset: Option<usize>) -> String {
    let m = msg.trim_start();
    if m.starts_with("unknown field") || m.starts_with("missing field") {
        return msg.split('`').nth(1).map(str::to_string).unwrap_or_default();
    }
    let Some(off) = offset else { return String::new() };
    let off = off.min(text.len());
    let start = text[..off].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let end = text[off..].find('\n').map(|i| off + i).unwrap_or(text.len());
    let line = &text[start..end];
    match line.split_once('=') {
        Some((k, _)) if !k.trim().is_empty() && !k.trim_start().starts_with('[') => {
            k.trim().trim_matches('"').to_string()
        }
        _ => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOMAIN: &str = "[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n";
    const EMITTER: &str = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 20000\n";
    const TARGET: &str = "[[target]]\nshape = \"sphere\"\nradius = 0.5\n";

    /// A scene from its parts; `top` holds top-level keys (which TOML wants
    /// before any table), `rest` further tables after the target.
    fn build(top: &str, domain: &str, emitters: &str, targets: &str, rest: &str) -> String {
        format!("{top}\n{domain}\n{emitters}\n{targets}\n{rest}")
    }

    /// The minimal scene with extra top-level keys and extra tables.
    fn with(top: &str, rest: &str) -> String {
        build(top, DOMAIN, EMITTER, TARGET, rest)
    }

    fn parse(text: &str) -> Result<Scene> {
        Scene::parse(text, Path::new("x.toml"))
    }

    /// The message of a scene that must fail.
    fn err(text: &str) -> String {
        match parse(text) {
            Ok(_) => panic!("scene should have been rejected:\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    /// The scene fails, and its message starts with the file, names `key` and
    /// contains every `allowed` fragment (what the value may be).
    #[track_caller]
    fn rejects(text: &str, key: &str, allowed: &[&str]) -> String {
        let m = err(text);
        assert!(m.starts_with("x.toml"), "message does not name the file: {m}");
        assert!(m.contains(key), "message does not name key {key:?}: {m}");
        for a in allowed {
            assert!(m.contains(a), "message does not say {a:?}: {m}");
        }
        m
    }

    #[track_caller]
    fn close(a: f32, b: f32) {
        assert!((a - b).abs() < 1e-5, "{a} != {b}");
    }

    #[track_caller]
    fn close3(a: Vec3, b: Vec3) {
        assert!((a - b).abs().max_element() < 1e-5, "{a} != {b}");
    }

    // ---- a valid scene and its defaults ----

    #[test]
    fn minimal_scene_parses_and_fills_defaults() {
        let s = parse(&with("", "")).expect("minimal scene");
        assert_eq!(s.path, Path::new("x.toml"));
        assert_eq!(s.name, "");
        assert_eq!(s.seed, 1);
        assert_eq!(s.frames, 150);
        close(s.dt, 1.0 / 30.0);
        assert_eq!(s.domain.cells, 64);

        assert_eq!(s.emitters.len(), 1);
        let e = &s.emitters[0];
        assert_eq!(e.shape, EmitterShape::Sphere);
        assert_eq!(e.radius, Some(0.3));
        assert_eq!(e.size, None);
        assert_eq!(e.markers, 20_000);
        assert_eq!(e.start_frame, 0);
        assert_eq!(e.rate, 0);
        assert_eq!(s.total_markers(), 20_000);

        let c = &s.control;
        assert_eq!(c.count, 10_000);
        close(c.marker_radius, 0.1);
        close(c.control_radius, 0.1);
        assert_eq!(c.placement, Placement::Once);
        assert_eq!(c.darts, 200_000);
        close(c.density_ratio, 1.0);
        assert_eq!(c.swaps, 50_000);
        close(c.attraction, 30.0);
        close(c.attraction_offset, 0.0);
        close(c.attraction_ramp, 10.0);
        close(c.damping, 0.3);
        close(c.velocity_radius, 0.12);

        let r = &s.redistribute;
        assert!(r.enabled);
        assert_eq!(r.count, 400_000);
        close(r.epsilon, 0.01);
        assert_eq!(r.tries, 16);

        assert_eq!(s.targets.len(), 1);
        let t = &s.targets[0];
        assert_eq!(t.shape, TargetShape::Sphere);
        assert_eq!(t.from_frame, 0);
        assert_eq!(t.shape(), Shape::Sphere { radius: 0.5 });
        // No keyframes given: one at frame 0, at the origin, unrotated, scale 1.
        assert_eq!(
            t.keyframes,
            vec![Keyframe {
                frame: 0,
                position: [0.0; 3],
                rotation: [0.0; 3],
                scale: 1.0
            }]
        );
        assert_eq!(
            t.pose(0),
            Pose {
                position: Vec3::ZERO,
                rotation: Quat::IDENTITY,
                scale: 1.0
            }
        );
        assert_eq!(s.target_at(0), 0);
        assert_eq!(s.target_at(149), 0);
    }

    #[test]
    fn integers_are_accepted_where_floats_are_expected() {
        let text = build(
            "dt = 1",
            "[domain]\nmin = [-1, -1, -1]\nmax = [1, 1, 1]\n",
            "[[emitter]]\nshape = \"box\"\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\nmarkers = 20000\n",
            "[[target]]\nshape = \"sphere\"\nradius = 1\n",
            "",
        );
        let s = parse(&text).expect("integer floats");
        close(s.dt, 1.0);
        assert_eq!(s.emitters[0].size, Some([1.0; 3]));
    }

    #[test]
    fn full_scene_parses() {
        let text = r#"
name = "full"
seed = 7
frames = 200
dt = 0.04

[domain]
min = [-2.0, 0.0, -1.0]
max = [2.0, 2.0, 1.0]
cells = 128

[[emitter]]
shape = "box"
center = [0.0, 0.25, 0.0]
size = [1.0, 0.5, 1.0]
markers = 300000

[[emitter]]
shape = "sphere"
center = [-1.0, 1.0, 0.0]
radius = 0.25
markers = 100000
start_frame = 10
rate = 5000

[control]
count = 8000
marker_radius = 0.08
control_radius = 0.06
placement = "every_frame"
darts = 100000
density_ratio = 1.5
swaps = 20000
attraction = 40.0
attraction_offset = 0.05
attraction_ramp = 5.0
damping = 0.25
velocity_radius = 0.1

[redistribute]
enabled = false
count = 200000
epsilon = 0.02
tries = 8

[[target]]
shape = "torus"
major_radius = 0.5
minor_radius = 0.15

[[target.keyframe]]
frame = 0
position = [0.0, 1.0, 0.0]

[[target.keyframe]]
frame = 60
position = [0.5, 1.0, 0.0]
rotation = [90.0, 0.0, 0.0]
scale = 1.2

[[target]]
shape = "capsule"
from_frame = 100
radius = 0.2
half_length = 0.4

[[target.keyframe]]
frame = 100
position = [0.0, 1.0, 0.0]
rotation = [0.0, 0.0, 90.0]

[[target]]
shape = "box"
from_frame = 150
size = [1.0, 0.5, 0.5]

[[target.keyframe]]
frame = 150
position = [0.0, 1.0, 0.0]
"#;
        let s = parse(text).expect("full scene");
        assert_eq!((s.name.as_str(), s.seed, s.frames), ("full", 7, 200));
        assert_eq!(s.domain.cells, 128);
        assert_eq!(s.emitters.len(), 2);
        assert_eq!(s.total_markers(), 400_000);
        assert_eq!(s.control.placement, Placement::EveryFrame);
        assert!(!s.redistribute.enabled);
        assert_eq!(s.redistribute.tries, 8);
        assert_eq!(s.targets.len(), 3);
        assert_eq!(s.targets[0].keyframes.len(), 2);
        assert_eq!(s.targets[2].keyframes.len(), 1);
        assert_eq!(
            s.targets[0].shape(),
            Shape::Torus {
                major: 0.5,
                minor: 0.15
            }
        );
        assert_eq!(
            s.targets[1].shape(),
            Shape::Capsule {
                half_length: 0.4,
                radius: 0.2
            }
        );
        assert_eq!(
            s.targets[2].shape(),
            Shape::Box {
                half: Vec3::new(0.5, 0.25, 0.25)
            }
        );
        assert_eq!(s.target_at(0), 0);
        assert_eq!(s.target_at(99), 0);
        assert_eq!(s.target_at(100), 1);
        assert_eq!(s.target_at(149), 1);
        assert_eq!(s.target_at(150), 2);
        assert_eq!(s.target_at(199), 2);
    }

    // ---- the grid ----

    #[test]
    fn grid_has_cubic_cells_and_cells_along_the_longest_axis() {
        let s = parse(&with("", "")).unwrap();
        let g = s.grid();
        close(g.cell, 2.0 / 64.0);
        assert_eq!(g.dims, UVec3::splat(64));
        close3(g.origin, Vec3::splat(-1.0));

        let text = build(
            "",
            "[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [4.0, 2.0, 1.0]\ncells = 32\n",
            "[[emitter]]\nshape = \"sphere\"\ncenter = [2.0, 0.5, 0.5]\nradius = 0.3\nmarkers = 20000\n",
            "[[target]]\nshape = \"sphere\"\nradius = 0.4\n[[target.keyframe]]\nframe = 0\nposition = [2.0, 1.0, 0.5]\n",
            "",
        );
        let s = parse(&text).unwrap();
        let g = s.grid();
        close(g.cell, 4.0 / 32.0);
        assert_eq!(g.dims, UVec3::new(32, 16, 8));
        // Radii in domain units become whole cells, 1 to 16.
        assert_eq!(s.radius_cells(0.25), 2);
        assert_eq!(s.radius_cells(0.001), 1);
        assert_eq!(s.radius_cells(100.0), 16);
    }

    // ---- parse errors ----

    #[test]
    fn malformed_toml_gives_line_and_column() {
        let text = "name = \"a\"\nframes = 10\n[control\ncount = 5\n";
        let m = err(text);
        assert!(m.starts_with("x.toml:3:"), "no line:col: {m}");
    }

    #[test]
    fn duplicate_key_gives_line_and_column() {
        let m = err(&with("frames = 10\nframes = 11", ""));
        assert!(m.starts_with("x.toml:2:"), "no line:col: {m}");
        assert!(m.contains("duplicate"), "{m}");
    }

    #[test]
    fn unknown_key_at_top_level() {
        let m = rejects(
            &with("bogus = 1", ""),
            "bogus",
            &["unknown field", "expected one of", "`frames`"],
        );
        assert!(m.starts_with("x.toml:1:"), "{m}");
    }

    #[test]
    fn unknown_key_in_control() {
        let m = rejects(
            &with("", "[control]\nbogus = 1\n"),
            "bogus",
            &["unknown field", "`marker_radius`", "`damping`"],
        );
        assert!(m.starts_with("x.toml:"), "{m}");
    }

    #[test]
    fn unknown_keys_in_other_tables() {
        rejects(
            &build("", &format!("{DOMAIN}colour = 1\n"), EMITTER, TARGET, ""),
            "colour",
            &["unknown field", "`cells`"],
        );
        rejects(
            &build("", DOMAIN, &format!("{EMITTER}speed = 1\n"), TARGET, ""),
            "speed",
            &["unknown field", "`rate`"],
        );
        rejects(
            &with("", "[redistribute]\nbogus = 1\n"),
            "bogus",
            &["unknown field", "`epsilon`"],
        );
        rejects(
            &build("", DOMAIN, EMITTER, &format!("{TARGET}texture = \"a.png\"\n"), ""),
            "texture",
            &["unknown field", "`from_frame`"],
        );
        rejects(
            &build("", DOMAIN, EMITTER, &format!("{TARGET}mesh = \"a.obj\"\n"), ""),
            "target[0].mesh",
            &["a sphere target has no mesh"],
        );
        rejects(
            &with("", "[[target.keyframe]]\nframe = 0\nspin = 1\n"),
            "spin",
            &["unknown field", "`rotation`"],
        );
        // Unknown keys inside [turbulence] are named too.
        rejects(
            &with("", "[turbulence]\nvortices = 10\n"),
            "vortices",
            &["unknown field"],
        );
        rejects(
            &with("", "[render]\nwidht = 640\n"),
            "widht",
            &["unknown field", "`width`"],
        );
    }

    #[test]
    fn missing_required_keys() {
        rejects(&build("", "", EMITTER, TARGET, ""), "domain", &["missing field"]);
        rejects(
            &build("", "[domain]\nmin = [-1.0, -1.0, -1.0]\n", EMITTER, TARGET, ""),
            "max",
            &["missing field"],
        );
        rejects(
            &build("", DOMAIN, &EMITTER.replace("markers = 20000\n", ""), TARGET, ""),
            "markers",
            &["missing field"],
        );
        rejects(
            &build(
                "",
                DOMAIN,
                &EMITTER.replace("center = [0.0, 0.0, 0.0]\n", ""),
                TARGET,
                "",
            ),
            "center",
            &["missing field"],
        );
        rejects(&build("", DOMAIN, "", TARGET, ""), "emitter", &["missing field"]);
        rejects(&build("", DOMAIN, EMITTER, "", ""), "target", &["missing field"]);
        rejects(
            &build("", DOMAIN, EMITTER, "[[target]]\nradius = 0.5\n", ""),
            "shape",
            &["missing field"],
        );
        rejects(
            &with("", "[[target.keyframe]]\nposition = [0.0, 0.0, 0.0]\n"),
            "frame",
            &["missing field"],
        );
    }

    #[test]
    fn unknown_shape_is_rejected_with_choices() {
        let m = err(&build(
            "",
            DOMAIN,
            &EMITTER.replace("\"sphere\"", "\"cone\""),
            TARGET,
            "",
        ));
        // Line 7: the scene text starts with an empty line of top-level keys.
        assert!(m.starts_with("x.toml:7:9:"), "{m}");
        assert!(m.contains("`box` or `sphere`"), "{m}");
        let m = err(&with("", "[control]\nplacement = \"sometimes\"\n"));
        assert!(m.contains("`once` or `every_frame`"), "{m}");
    }

    #[test]
    fn type_errors_name_the_key() {
        // Unknown enum variant: the key is `shape`, not the value `cone`.
        let m = err(&build(
            "",
            DOMAIN,
            &EMITTER.replace("\"sphere\"", "\"cone\""),
            TARGET,
            "",
        ));
        assert!(!m.contains(": cone: "), "value reported as the key: {m}");
        assert!(m.contains("shape"), "key not named: {m}");
        // Wrong type / negative: the key is `count`.
        let m = err(&with("", "[control]\ncount = \"many\"\n"));
        assert!(m.contains("count"), "key not named: {m}");
        let m = err(&with("", "[control]\ncount = -1\n"));
        assert!(!m.contains(": -1: "), "value reported as the key: {m}");
        assert!(m.contains("count"), "key not named: {m}");
    }

    // ---- ranges ----

    #[test]
    fn frames_out_of_range() {
        rejects(&with("frames = 0", ""), "frames", &["out of range", "1 to 1000000"]);
        rejects(&with("frames = 1000001", ""), "frames", &["1 to 1000000"]);
        assert!(parse(&with("frames = 1", "")).is_ok());
    }

    #[test]
    fn dt_out_of_range() {
        rejects(
            &with("dt = 0.0", ""),
            "dt",
            &["out of range", "greater than 0", "at most 1"],
        );
        rejects(&with("dt = -1.0", ""), "dt", &["out of range", "greater than 0"]);
        rejects(&with("dt = 1.5", ""), "dt", &["at most 1"]);
        rejects(&with("dt = nan", ""), "dt", &["out of range"]);
        rejects(&with("dt = inf", ""), "dt", &["out of range"]);
        assert!(parse(&with("dt = 1.0", "")).is_ok());
    }

    #[test]
    fn control_count_out_of_range() {
        rejects(
            &with("", "[control]\ncount = 0\n"),
            "control.count",
            &["out of range", "1 to 1048576"],
        );
        rejects(
            &with("", "[control]\ncount = 1048577\n"),
            "control.count",
            &["1 to 1048576"],
        );
        // 20000 markers in the minimal scene.
        rejects(
            &with("", "[control]\ncount = 20001\n"),
            "control.count",
            &["more than the 20000 markers"],
        );
        assert!(parse(&with("", "[control]\ncount = 20000\n")).is_ok());
    }

    #[test]
    fn control_values_out_of_range() {
        rejects(
            &with("", "[control]\ndamping = 2.0\n"),
            "control.damping",
            &["out of range", "0 to 1"],
        );
        rejects(&with("", "[control]\ndamping = -0.1\n"), "control.damping", &["0 to 1"]);
        assert!(parse(&with("", "[control]\ndamping = 1.0\n")).is_ok());
        rejects(
            &with("", "[control]\ndensity_ratio = 0.0\n"),
            "control.density_ratio",
            &["0.001 to 1000"],
        );
        rejects(
            &with("", "[control]\nattraction = -1.0\n"),
            "control.attraction",
            &["0 to 10000"],
        );
        // attraction_offset: 0 to the domain's longest extent (2).
        rejects(
            &with("", "[control]\nattraction_offset = 2.5\n"),
            "control.attraction_offset",
            &["0 to 2"],
        );
        rejects(
            &with("", "[control]\nattraction_ramp = 0.0\n"),
            "control.attraction_ramp",
            &["0.001 to 1000000"],
        );
        // velocity_radius: half a cell (1/64) to half the longest extent (1).
        rejects(
            &with("", "[control]\nvelocity_radius = 0.01\n"),
            "control.velocity_radius",
            &["0.015625 to 1"],
        );
        rejects(
            &with("", "[control]\nvelocity_radius = 1.5\n"),
            "control.velocity_radius",
            &["0.015625 to 1"],
        );
        rejects(
            &with("", "[control]\ndarts = 100000001\n"),
            "control.darts",
            &["0 to 100000000"],
        );
        rejects(
            &with("", "[control]\nswaps = 100000001\n"),
            "control.swaps",
            &["0 to 100000000"],
        );
        assert!(parse(&with("", "[control]\ndarts = 0\nswaps = 0\n")).is_ok());
    }

    #[test]
    fn radii_out_of_range() {
        // One cell is 2/64 = 0.03125 units; 16 cells = 0.5.
        rejects(
            &with("", "[control]\nmarker_radius = 0.6\n"),
            "control.marker_radius",
            &["out of range", "at most 16 cells", "0.5 domain units"],
        );
        rejects(
            &with("", "[control]\ncontrol_radius = 0.6\n"),
            "control.control_radius",
            &["at most 16 cells"],
        );
        rejects(
            &with("", "[control]\nmarker_radius = 0.0\n"),
            "control.marker_radius",
            &["greater than 0"],
        );
        rejects(
            &with("", "[control]\ncontrol_radius = -0.1\n"),
            "control.control_radius",
            &["greater than 0"],
        );
        let s = parse(&with("", "[control]\nmarker_radius = 0.5\ncontrol_radius = 0.001\n"))
            .expect("16 cells and under one cell");
        assert_eq!(s.radius_cells(s.control.marker_radius), 16);
        assert_eq!(s.radius_cells(s.control.control_radius), 1);
    }

    #[test]
    fn redistribute_out_of_range() {
        rejects(
            &with("", "[redistribute]\ntries = 0\n"),
            "redistribute.tries",
            &["out of range", "1 to 256"],
        );
        rejects(
            &with("", "[redistribute]\ntries = 257\n"),
            "redistribute.tries",
            &["1 to 256"],
        );
        rejects(
            &with("", "[redistribute]\nepsilon = -0.5\n"),
            "redistribute.epsilon",
            &["0 to 1000"],
        );
        rejects(
            &with("", "[redistribute]\nepsilon = 1001.0\n"),
            "redistribute.epsilon",
            &["0 to 1000"],
        );
        assert!(parse(&with("", "[redistribute]\ntries = 256\nepsilon = 0.0\n")).is_ok());
    }

    #[test]
    fn domain_cells_out_of_range() {
        rejects(
            &build("", &format!("{DOMAIN}cells = 7\n"), EMITTER, TARGET, ""),
            "domain.cells",
            &["8 to 512"],
        );
        rejects(
            &build("", &format!("{DOMAIN}cells = 513\n"), EMITTER, TARGET, ""),
            "domain.cells",
            &["8 to 512"],
        );
    }

    #[test]
    fn zero_markers() {
        rejects(
            &build(
                "",
                DOMAIN,
                &EMITTER.replace("markers = 20000", "markers = 0"),
                TARGET,
                "",
            ),
            "emitter[0].markers",
            &["out of range", "1 to 268435456"],
        );
    }

    #[test]
    fn too_many_markers() {
        let e = EMITTER.replace("markers = 20000", "markers = 268435457");
        rejects(
            &build("", DOMAIN, &e, TARGET, ""),
            "emitter[0].markers",
            &["1 to 268435456"],
        );
        // Each emitter in range, the sum not.
        let e = EMITTER.replace("markers = 20000", "markers = 200000000");
        rejects(
            &build("", DOMAIN, &format!("{e}\n{e}"), TARGET, ""),
            "emitter",
            &["400000000 markers in all", "at most 268435456"],
        );
    }

    #[test]
    fn too_many_emitters() {
        let nine = [EMITTER; 9].join("\n");
        rejects(
            &build("", DOMAIN, &nine, TARGET, ""),
            "emitter",
            &["9 emitters", "1 to 8"],
        );
    }

    #[test]
    fn empty_and_inverted_domain() {
        let empty = "[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, -1.0, 1.0]\n";
        rejects(
            &build("", empty, EMITTER, TARGET, ""),
            "domain",
            &["empty or inverted", "max[1] = -1 must be greater than min[1] = -1"],
        );
        let inverted = "[domain]\nmin = [1.0, -1.0, -1.0]\nmax = [-1.0, 1.0, 1.0]\n";
        rejects(
            &build("", inverted, EMITTER, TARGET, ""),
            "domain",
            &["empty or inverted", "max[0] = -1 must be greater than min[0] = 1"],
        );
        let nan = "[domain]\nmin = [nan, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n";
        rejects(&build("", nan, EMITTER, TARGET, ""), "domain", &["finite"]);
    }

    #[test]
    fn emitter_outside_domain() {
        let e = EMITTER.replace("center = [0.0, 0.0, 0.0]", "center = [0.8, 0.0, 0.0]");
        rejects(
            &build("", DOMAIN, &e, TARGET, ""),
            "emitter[0].center",
            &["outside the domain"],
        );
        let e = "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [2.5, 0.5, 0.5]\nmarkers = 20000\n";
        rejects(
            &build("", DOMAIN, e, TARGET, ""),
            "emitter[0].center",
            &["outside the domain"],
        );
        // Touching the boundary is inside.
        let e = "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [2.0, 2.0, 2.0]\nmarkers = 20000\n";
        assert!(parse(&build("", DOMAIN, e, TARGET, "")).is_ok());
    }

    #[test]
    fn emitter_shape_keys() {
        let box_no_size = "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nmarkers = 20000\n";
        rejects(
            &build("", DOMAIN, box_no_size, TARGET, ""),
            "emitter[0].size",
            &["needs size"],
        );
        let box_radius = "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 1.0, 1.0]\nradius = 0.5\nmarkers = 20000\n";
        rejects(
            &build("", DOMAIN, box_radius, TARGET, ""),
            "emitter[0].radius",
            &["takes size, not radius"],
        );
        let box_flat =
            "[[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.0, 0.0]\nsize = [1.0, 0.0, 1.0]\nmarkers = 20000\n";
        rejects(
            &build("", DOMAIN, box_flat, TARGET, ""),
            "emitter[0].size",
            &["every extent must be positive"],
        );
        let sphere_no_radius = EMITTER.replace("radius = 0.3\n", "");
        rejects(
            &build("", DOMAIN, &sphere_no_radius, TARGET, ""),
            "emitter[0].radius",
            &["needs radius"],
        );
        let sphere_size = format!("{EMITTER}size = [1.0, 1.0, 1.0]\n");
        rejects(
            &build("", DOMAIN, &sphere_size, TARGET, ""),
            "emitter[0].size",
            &["takes radius, not size"],
        );
        let sphere_neg = EMITTER.replace("radius = 0.3", "radius = -0.3");
        rejects(
            &build("", DOMAIN, &sphere_neg, TARGET, ""),
            "emitter[0].radius",
            &["must be positive"],
        );
    }

    #[test]
    fn emitter_start_frame_before_last_frame() {
        let e = format!("{EMITTER}start_frame = 150\n");
        rejects(
            &build("", DOMAIN, &e, TARGET, ""),
            "emitter[0].start_frame",
            &["not before the last frame (150)"],
        );
        let e = format!("{EMITTER}start_frame = 149\n");
        assert!(parse(&build("", DOMAIN, &e, TARGET, "")).is_ok());
    }

    // ---- targets ----

    #[test]
    fn target_outside_domain() {
        let m = rejects(
            &with("", "[[target.keyframe]]\nframe = 0\nposition = [0.7, 0.0, 0.0]\n"),
            "target[0].keyframe[0].position",
            &["outside the domain"],
        );
        assert!(m.contains("its box is"), "{m}");
        // The second keyframe moves it out.
        let kfs = "[[target.keyframe]]\nframe = 0\n[[target.keyframe]]\nframe = 10\nposition = [0.0, 0.0, -0.6]\n";
        rejects(
            &with("", kfs),
            "target[0].keyframe[1].position",
            &["outside the domain"],
        );
        // Scaled up out of the domain.
        rejects(
            &with("", "[[target.keyframe]]\nframe = 0\nscale = 2.5\n"),
            "target[0].keyframe[0].position",
            &["outside the domain"],
        );
    }

    #[test]
    fn rotated_box_target_that_pokes_out_only_after_rotation() {
        let t = "[[target]]\nshape = \"box\"\nsize = [1.9, 1.9, 0.2]\n";
        let unrotated = format!("{t}[[target.keyframe]]\nframe = 0\n");
        assert!(
            parse(&build("", DOMAIN, EMITTER, &unrotated, "")).is_ok(),
            "fits unrotated"
        );
        // 45 degrees about z: its x-y corners reach sqrt(2) * 0.95 = 1.34 > 1.
        let rotated = format!("{t}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 45.0]\n");
        rejects(
            &build("", DOMAIN, EMITTER, &rotated, ""),
            "target[0].keyframe[0].position",
            &["outside the domain"],
        );
        // 90 degrees about z swaps x and y, which fits again.
        let quarter = format!("{t}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 90.0]\n");
        assert!(
            parse(&build("", DOMAIN, EMITTER, &quarter, "")).is_ok(),
            "fits after a quarter turn"
        );
        // A capsule along local y fits a tall domain upright, not laid along x.
        let tall = "[domain]\nmin = [-0.5, -1.0, -0.5]\nmax = [0.5, 1.0, 0.5]\n";
        let e = EMITTER.replace("radius = 0.3", "radius = 0.2");
        let cap = "[[target]]\nshape = \"capsule\"\nradius = 0.1\nhalf_length = 0.8\n";
        assert!(parse(&build("", tall, &e, cap, "")).is_ok());
        let laid = format!("{cap}[[target.keyframe]]\nframe = 0\nrotation = [0.0, 0.0, 90.0]\n");
        rejects(
            &build("", tall, &e, &laid, ""),
            "target[0].keyframe[0].position",
            &["outside the domain"],
        );
    }

    #[test]
    fn torus_minor_radius_must_be_below_major() {
        let t = "[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.3\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].minor_radius",
            &["smaller than major_radius"],
        );
        let t = "[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.4\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].minor_radius",
            &["smaller than major_radius"],
        );
        let t = "[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].minor_radius",
            &["a torus target needs minor_radius"],
        );
        let t = "[[target]]\nshape = \"torus\"\nminor_radius = 0.1\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].major_radius",
            &["a torus target needs major_radius"],
        );
        let t = "[[target]]\nshape = \"torus\"\nmajor_radius = 0.3\nminor_radius = 0.1\n";
        assert!(parse(&build("", DOMAIN, EMITTER, t, "")).is_ok());
    }

    #[test]
    fn keyframes_must_increase() {
        let kfs = "[[target.keyframe]]\nframe = 10\n[[target.keyframe]]\nframe = 10\n";
        rejects(
            &with("", kfs),
            "target[0].keyframe[1].frame",
            &["increasing frame order"],
        );
        let kfs = "[[target.keyframe]]\nframe = 10\n[[target.keyframe]]\nframe = 20\n[[target.keyframe]]\nframe = 5\n";
        rejects(
            &with("", kfs),
            "target[0].keyframe[2].frame",
            &["increasing frame order"],
        );
    }

    #[test]
    fn keyframe_scale_out_of_range() {
        rejects(
            &with("", "[[target.keyframe]]\nframe = 0\nscale = 0.0\n"),
            "target[0].keyframe[0].scale",
            &["greater than 0, at most 100"],
        );
        rejects(
            &with("", "[[target.keyframe]]\nframe = 0\nscale = -1.0\n"),
            "target[0].keyframe[0].scale",
            &["greater than 0, at most 100"],
        );
    }

    #[test]
    fn second_target_from_frame_must_increase() {
        let second = "[[target]]\nshape = \"sphere\"\nradius = 0.4\n";
        let t = format!("{TARGET}\n{second}");
        rejects(
            &build("", DOMAIN, EMITTER, &t, ""),
            "target[1].from_frame",
            &["increasing from_frame"],
        );
        let t = format!("{TARGET}\n{second}from_frame = 0\n");
        rejects(
            &build("", DOMAIN, EMITTER, &t, ""),
            "target[1].from_frame",
            &["increasing from_frame"],
        );
        let t = format!("{TARGET}\n{second}from_frame = 50\n\n{second}from_frame = 40\n");
        rejects(
            &build("", DOMAIN, EMITTER, &t, ""),
            "target[2].from_frame",
            &["increasing from_frame"],
        );
        let t = format!("{TARGET}\n{second}from_frame = 50\n");
        assert!(parse(&build("", DOMAIN, EMITTER, &t, "")).is_ok());
        // The first target starts at frame 0.
        let t = format!("{TARGET}from_frame = 5\n");
        rejects(
            &build("", DOMAIN, EMITTER, &t, ""),
            "target[0].from_frame",
            &["first target must start at frame 0"],
        );
    }

    #[test]
    fn too_many_targets() {
        let mut t = String::from(TARGET);
        for i in 1..=16 {
            t.push_str(&format!("\n{TARGET}from_frame = {i}\n"));
        }
        rejects(
            &build("", DOMAIN, EMITTER, &t, ""),
            "target",
            &["17 targets", "1 to 16"],
        );
    }

    #[test]
    fn box_target_without_size() {
        let t = "[[target]]\nshape = \"box\"\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].size",
            &["a box target needs size"],
        );
        let t = "[[target]]\nshape = \"box\"\nsize = [0.5, -0.5, 0.5]\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].size",
            &["every extent must be positive"],
        );
    }

    #[test]
    fn target_shape_keys_required() {
        let t = "[[target]]\nshape = \"sphere\"\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].radius",
            &["a sphere target needs radius"],
        );
        let t = "[[target]]\nshape = \"capsule\"\nradius = 0.2\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].half_length",
            &["a capsule target needs half_length"],
        );
        let t = "[[target]]\nshape = \"capsule\"\nhalf_length = 0.2\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].radius",
            &["a capsule target needs radius"],
        );
        let t = "[[target]]\nshape = \"sphere\"\nradius = 0.0\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].radius",
            &["must be positive"],
        );
    }

    #[test]
    fn target_thinner_than_a_cell_is_rejected() {
        // One cell is 0.03125; a sphere of radius 0.01 is 0.02 across.
        let t = "[[target]]\nshape = \"sphere\"\nradius = 0.01\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0]",
            &["thinner than one grid cell"],
        );
    }

    #[test]
    fn target_thinner_than_a_cell_names_its_key() {
        let t = "[[target]]\nshape = \"sphere\"\nradius = 0.01\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].radius",
            &["thinner than one grid cell"],
        );
        let t = "[[target]]\nshape = \"torus\"\nmajor_radius = 0.5\nminor_radius = 0.01\n";
        rejects(
            &build("", DOMAIN, EMITTER, t, ""),
            "target[0].minor_radius",
            &["thinner than one grid cell"],
        );
    }

    // ---- poses ----

    fn two_keyframe_target() -> Target {
        let kfs = "[[target.keyframe]]\nframe = 10\nposition = [0.0, 0.0, 0.0]\nrotation = [0.0, 0.0, 0.0]\nscale = 1.0\n\
                   [[target.keyframe]]\nframe = 20\nposition = [0.4, -0.2, 0.0]\nrotation = [0.0, 0.0, 90.0]\nscale = 0.5\n";
        let t = "[[target]]\nshape = \"sphere\"\nradius = 0.2\n";
        parse(&build("", DOMAIN, EMITTER, t, kfs))
            .expect("two keyframes")
            .targets[0]
            .clone()
    }

    #[test]
    fn pose_interpolates_between_keyframes() {
        let t = two_keyframe_target();
        let mid = t.pose(15);
        close3(mid.position, Vec3::new(0.2, -0.1, 0.0));
        close(mid.scale, 0.75);
        // Slerp halfway from identity to 90 degrees about z is 45 degrees about z.
        assert!(
            mid.rotation.angle_between(Quat::from_rotation_z(45f32.to_radians())) < 1e-4,
            "{:?}",
            mid.rotation
        );
        close3(mid.rotation * Vec3::X, Vec3::new(0.5f32.sqrt(), 0.5f32.sqrt(), 0.0));

        // A quarter of the way.
        let q = t.pose(12);
        close3(q.position, Vec3::new(0.08, -0.04, 0.0));
        close(q.scale, 0.9);

        // Held before the first keyframe and after the last.
        assert_eq!(t.pose(0), t.pose(10));
        close3(t.pose(10).position, Vec3::ZERO);
        close(t.pose(10).scale, 1.0);
        assert_eq!(t.pose(20), t.pose(1000));
        close3(t.pose(20).position, Vec3::new(0.4, -0.2, 0.0));
        close(t.pose(20).scale, 0.5);
        close3(t.pose(20).rotation * Vec3::X, Vec3::Y);
    }

    #[test]
    fn pose_maps_local_to_world_and_back() {
        let t = two_keyframe_target();
        let p = t.pose(20);
        // Local x, scaled by 0.5, turned 90 degrees about z, then moved.
        close3(p.to_world(Vec3::X), Vec3::new(0.4, 0.3, 0.0));
        let w = Vec3::new(0.1, 0.2, -0.3);
        close3(p.to_world(p.to_local(w)), w);
    }

    #[test]
    fn euler_angles_apply_x_then_y_then_z() {
        // x by 90 takes y to z; then y by 90 takes z to x.
        close3(euler_deg([90.0, 90.0, 0.0]) * Vec3::Y, Vec3::X);
        // The other order would give z.
        close3(
            (Quat::from_rotation_x(90f32.to_radians()) * Quat::from_rotation_y(90f32.to_radians())) * Vec3::Y,
            Vec3::Z,
        );
        close3(euler_deg([0.0, 0.0, 90.0]) * Vec3::X, Vec3::Y);
        close3(euler_deg([0.0, 90.0, 0.0]) * Vec3::Z, Vec3::X);
        close3(euler_deg([90.0, 0.0, 0.0]) * Vec3::Y, Vec3::Z);
    }

    // ---- shapes ----

    #[test]
    fn sphere_sdf_signs() {
        let s = Shape::Sphere { radius: 0.5 };
        close(s.sdf(Vec3::ZERO), -0.5);
        assert!(s.sdf(Vec3::new(0.2, 0.1, -0.1)) < 0.0);
        assert!(s.sdf(Vec3::new(1.0, 0.0, 0.0)) > 0.0);
        close(s.sdf(Vec3::new(1.0, 0.0, 0.0)), 0.5);
        close(s.sdf(Vec3::new(0.0, 0.0, -0.5)), 0.0);
        close3(s.half_extents(), Vec3::splat(0.5));
    }

    #[test]
    fn box_sdf_signs() {
        let s = Shape::Box {
            half: Vec3::new(0.5, 0.3, 0.2),
        };
        close(s.sdf(Vec3::ZERO), -0.2);
        assert!(s.sdf(Vec3::new(0.45, 0.25, 0.15)) < 0.0);
        assert!(s.sdf(Vec3::new(0.0, 0.35, 0.0)) > 0.0);
        close(s.sdf(Vec3::new(1.0, 0.0, 0.0)), 0.5);
        // Beyond a corner the distance is to the corner.
        close(s.sdf(Vec3::new(0.8, 0.7, 0.2)), 0.5);
        close(s.sdf(Vec3::new(0.5, 0.0, 0.0)), 0.0);
        close(s.sdf(Vec3::new(0.1, -0.3, 0.1)), 0.0);
        assert!(s.sdf(Vec3::new(0.4999, 0.0, 0.0)).abs() < 1e-3);
        close3(s.half_extents(), Vec3::new(0.5, 0.3, 0.2));
    }

    #[test]
    fn torus_sdf_signs_ring_in_x_z() {
        let s = Shape::Torus { major: 0.5, minor: 0.2 };
        // Inside the tube, on the ring, in the x-z plane.
        close(s.sdf(Vec3::new(0.5, 0.0, 0.0)), -0.2);
        close(s.sdf(Vec3::new(0.0, 0.0, -0.5)), -0.2);
        assert!(s.sdf(Vec3::new(0.5, 0.1, 0.0)) < 0.0);
        // The hole and the y axis are outside; so is where an x-y ring would be.
        close(s.sdf(Vec3::ZERO), 0.3);
        assert!(s.sdf(Vec3::new(0.0, 0.5, 0.0)) > 0.0);
        assert!(s.sdf(Vec3::new(1.0, 0.0, 0.0)) > 0.0);
        // On the surface.
        close(s.sdf(Vec3::new(0.7, 0.0, 0.0)), 0.0);
        close(s.sdf(Vec3::new(0.3, 0.0, 0.0)), 0.0);
        close(s.sdf(Vec3::new(0.0, 0.2, 0.5)), 0.0);
        close3(s.half_extents(), Vec3::new(0.7, 0.2, 0.7));
    }

    #[test]
    fn capsule_sdf_signs_along_y() {
        let s = Shape::Capsule {
            half_length: 0.3,
            radius: 0.2,
        };
        close(s.sdf(Vec3::ZERO), -0.2);
        // Along local y it reaches 0.5; across only 0.2.
        close(s.sdf(Vec3::new(0.0, 0.4, 0.0)), -0.1);
        assert!(s.sdf(Vec3::new(0.4, 0.0, 0.0)) > 0.0);
        close(s.sdf(Vec3::new(0.4, 0.0, 0.0)), 0.2);
        close(s.sdf(Vec3::new(0.0, 0.8, 0.0)), 0.3);
        // Surface: the cap's tip and the side.
        close(s.sdf(Vec3::new(0.0, -0.5, 0.0)), 0.0);
        close(s.sdf(Vec3::new(0.0, 0.0, 0.2)), 0.0);
        close(s.sdf(Vec3::new(0.2, 0.25, 0.0)), 0.0);
        close3(s.half_extents(), Vec3::new(0.2, 0.5, 0.2));
    }

    #[test]
    fn target_shape_and_gpu_codes() {
        let s = parse(&build(
            "",
            DOMAIN,
            EMITTER,
            "[[target]]\nshape = \"box\"\nsize = [1.0, 0.6, 0.4]\n",
            "",
        ))
        .unwrap();
        let shape = s.targets[0].shape();
        assert_eq!(
            shape,
            Shape::Box {
                half: Vec3::new(0.5, 0.3, 0.2)
            }
        );
        assert_eq!(shape.gpu(), (1, [0.5, 0.3, 0.2, 0.0]));
        assert_eq!(Shape::Sphere { radius: 0.5 }.gpu(), (0, [0.5, 0.0, 0.0, 0.0]));
        assert_eq!(Shape::Torus { major: 0.5, minor: 0.2 }.gpu(), (2, [0.5, 0.2, 0.0, 0.0]));
        assert_eq!(
            Shape::Capsule {
                half_length: 0.3,
                radius: 0.2
            }
            .gpu(),
            (3, [0.3, 0.2, 0.0, 0.0])
        );
    }

    // ---- emission ----

    fn two_emitters() -> Scene {
        let e = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 1000\nstart_frame = 3\n\n\
                 [[emitter]]\nshape = \"box\"\ncenter = [0.0, 0.5, 0.0]\nsize = [0.5, 0.5, 0.5]\nmarkers = 1000\nstart_frame = 2\nrate = 300\n";
        parse(&build("frames = 20", DOMAIN, e, TARGET, "[control]\ncount = 500\n")).expect("two emitters")
    }

    #[test]
    fn emission_all_at_once() {
        let s = two_emitters();
        assert_eq!(s.emission(0, 0), (0, 0));
        assert_eq!(s.emission(0, 2), (0, 0));
        assert_eq!(s.emission(0, 3), (0, 1000));
        assert_eq!(s.emission(0, 4), (1000, 0));
        assert_eq!(s.emission(0, 19), (1000, 0));
    }

    #[test]
    fn emission_at_a_rate() {
        let s = two_emitters();
        // Emitter 1's markers follow emitter 0's: indices 1000..2000.
        assert_eq!(s.emission(1, 0), (1000, 0));
        assert_eq!(s.emission(1, 1), (1000, 0));
        assert_eq!(s.emission(1, 2), (1000, 300));
        assert_eq!(s.emission(1, 3), (1300, 300));
        assert_eq!(s.emission(1, 4), (1600, 300));
        assert_eq!(s.emission(1, 5), (1900, 100));
        assert_eq!(s.emission(1, 6), (2000, 0));
        assert_eq!(s.emission(1, 19), (2000, 0));
    }

    #[test]
    fn emission_counts_sum_to_markers_and_ranges_are_contiguous() {
        let s = two_emitters();
        for (e, em) in s.emitters.iter().enumerate() {
            let base: u64 = s.emitters[..e].iter().map(|x| x.markers).sum();
            let mut next = base;
            let mut sum = 0;
            for f in 0..s.frames {
                let (first, count) = s.emission(e, f);
                assert_eq!(first, next, "emitter {e} frame {f}");
                next = first + count;
                sum += count;
            }
            assert_eq!(sum, em.markers, "emitter {e}");
        }
        assert_eq!(s.emitted_through(1), 0);
        assert_eq!(s.emitted_through(2), 300);
        assert_eq!(s.emitted_through(3), 1600);
        assert_eq!(s.emitted_through(5), 2000);
        assert_eq!(s.emitted_through(19), s.total_markers());
    }

    #[test]
    fn emission_rate_that_does_not_divide_markers() {
        let e =
            "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 10001\nrate = 1000\n";
        let s = parse(&build("", DOMAIN, e, TARGET, "")).unwrap();
        let counts: Vec<u64> = (0..s.frames).map(|f| s.emission(0, f).1).collect();
        assert_eq!(counts.iter().sum::<u64>(), 10001);
        assert_eq!(
            &counts[..12],
            &[1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1000, 1, 0]
        );
    }

    #[test]
    fn emission_with_a_huge_rate_does_not_overflow() {
        let e = "[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 20000\nrate = 9223372036854775807\n";
        match parse(&build("", DOMAIN, e, TARGET, "")) {
            // Either the scene is refused for its rate, or emission copes with it.
            Err(e) => assert!(e.to_string().contains("rate"), "{e}"),
            Ok(s) => {
                assert_eq!(s.emission(0, 0), (0, 20000));
                assert_eq!(s.emission(0, 2), (20000, 0));
            }
        }
    }

    // ---- the documentation ----

    /// The ```toml blocks of docs/scene-format.md, in order.
    fn doc_blocks() -> Vec<String> {
        let doc = include_str!("../docs/scene-format.md");
        let mut blocks = Vec::new();
        let mut cur: Option<String> = None;
        for line in doc.lines() {
            match (&mut cur, line.trim()) {
                (None, "```toml") => cur = Some(String::new()),
                (Some(b), "```") => {
                    blocks.push(std::mem::take(b));
                    cur = None;
                }
                (Some(b), _) => {
                    b.push_str(line);
                    b.push('\n');
                }
                _ => {}
            }
        }
        blocks
    }

    #[test]
    fn the_documented_examples_parse() {
        let blocks = doc_blocks();
        assert_eq!(blocks.len(), 3, "a minimal, a full and a turbulent example");
        for b in &blocks {
            if let Err(e) = Scene::parse(b, Path::new("x.toml")) {
                panic!("documented example rejected: {e}\n{b}");
            }
        }
        let full = Scene::parse(&blocks[1], Path::new("x.toml")).unwrap();
        assert_eq!(full.grid().dims, UVec3::new(128, 64, 64));
        assert_eq!(full.radius_cells(full.control.marker_radius), 3);
        assert_eq!(full.radius_cells(full.control.control_radius), 2);
        assert_eq!(full.emission(1, 10), (300_000, 5000));
        assert_eq!(full.target_at(120), 1);
    }

    #[test]
    fn turbulence_and_render_tables_are_optional() {
        let minimal = &doc_blocks()[0];
        let s = Scene::parse(&format!("{minimal}\n[turbulence]\n[render]\n"), Path::new("x.toml")).unwrap();
        assert_eq!(
            s.turbulence,
            Some(Turbulence::default()),
            "an empty table means the defaults"
        );
        assert_eq!(s.render, Some(Render::default()));
        let s = Scene::parse(minimal, Path::new("x.toml")).unwrap();
        assert!(s.turbulence.is_none() && s.render.is_none());
    }

    #[test]
    fn keys_of_another_shape_are_refused() {
        let text = "frames = 10\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 5000\n[control]\ncount = 100\n[[target]]\nshape = \"sphere\"\nradius = 0.4\nsize = [1.0, 1.0, 1.0]\n";
        let e = Scene::parse(text, Path::new("x.toml")).unwrap_err().to_string();
        assert!(
            e.contains("target[0].size") && e.contains("sphere target has no size"),
            "{e}"
        );
    }

    #[test]
    fn poses_between_keyframes_are_checked() {
        let base = "frames = 30\n[domain]\nmin = [-1.0, -1.0, -1.0]\nmax = [1.0, 1.0, 1.0]\n[[emitter]]\nshape = \"sphere\"\ncenter = [0.0, 0.0, 0.0]\nradius = 0.3\nmarkers = 5000\n[control]\ncount = 100\n[[target]]\nshape = \"box\"\nsize = [1.5, 1.5, 0.2]\n[[target.keyframe]]\nframe = 0\n[[target.keyframe]]\nframe = 20\nrotation = [0.0, 0.0, 90.0]\n";
        // Square across: fits at 0 and 90 degrees, not at 45.
        let e = Scene::parse(base, Path::new("x.toml")).unwrap_err().to_string();
        assert!(
            e.contains("target[0].keyframe") && e.contains("between keyframes") && e.contains("at frame"),
            "{e}"
        );
        assert!(Scene::parse(&base.replace("[1.5, 1.5, 0.2]", "[1.3, 1.3, 0.2]"), Path::new("x.toml")).is_ok());
    }
}
