//! Host mirrors of `wgsl/shared/sim.wgsl`'s structs (the run's constants, the
//! frame's parameters, the target's pose, marker ranges) and how a scene fills
//! them. Shared by both backends, so the GPU and the CPU twin get the same
//! numbers. Parameter blocks of one stage live in that stage's module.

use crate::grid::{Grid, GridGpu};
use crate::scene::Scene;
use glam::{Mat3, UVec3, UVec4, Vec3, Vec4};

/// Fixed-point units per control particle in the dart-throwing potential.
pub const POTENTIAL_SCALE: f32 = 65_536.0;
/// Bits of the fixed-point positions the swap test compares (WGSL `QUANT_BITS`).
pub const QUANT_BITS: u32 = 14;

/// Mirrors WGSL `struct SimParams` (wgsl/shared/sim.wgsl).
/// (Zeroable: a zero value for tests to fill in.)
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct SimParams {
    pub grid: GridGpu,
    pub bins: GridGpu,
    pub n_markers: u32,
    pub n_controls: u32,
    pub seed: u32,
    pub control_radius_cells: u32,
    pub dt: f32,
    pub attraction: f32,
    pub attraction_offset: f32,
    pub attraction_ramp: f32,
    pub damping: f32,
    pub velocity_radius: f32,
    pub epsilon: f32,
    pub tries: u32,
    pub quant_scale: f32,
    pub potential_scale: f32,
    /// Attraction substeps a frame ([`Scene::attract_substeps`]); 1 for every shipped scene.
    pub attract_substeps: u32,
    /// (1 − damping)^(1/substeps), the velocity kept per substep.
    pub attract_keep: f32,
}

/// WGSL `TARGET_MESH`: the kind of a mesh target (its SDF is a grid).
pub const TARGET_MESH: u32 = 4;

/// Mirrors WGSL `struct TargetFrame` (its `_pad0`, `_pad1` are the rounding to
/// 16 bytes encase adds).
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct TargetFrame {
    pub rot_x: Vec4,
    pub rot_y: Vec4,
    pub rot_z: Vec4,
    pub pos_scale: Vec4,
    pub shape: Vec4,
    pub kind: u32,
    pub target_id: u32,
}

/// Mirrors WGSL `struct FrameParams`.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct FrameParams {
    pub target: TargetFrame,
    pub frame: u32,
    pub n_emitted: u32,
    pub redistribute_count: u32,
    pub place_threshold: f32,
    pub emit: [UVec4; 8],
    /// The attraction's path: [`STRENGTH_OFF`] (the paper's one global pull),
    /// [`STRENGTH_UNIFORM`], [`STRENGTH_RAMP`] or [`STRENGTH_PAINT`] (see `stages::attraction`).
    pub strength_mode: u32,
    /// Forces of the scene (the first `n_forces` of `forces` and of the forces uniform).
    pub n_forces: u32,
    /// The frame's target's strength: (multiplier at this frame, ramp `from`,
    /// 1 / (`to` − `from`), 0).
    pub strength: Vec4,
    /// The ramp's unit axis in the target's local coordinates (w = 0).
    pub strength_axis: Vec4,
    /// The ramp's values at `from` and `to` (z, w = 0).
    pub strength_values: Vec4,
    /// Per force, this frame: (strength multiplier, curl-noise blend b of
    /// pattern k to k + 1, curl-noise potential factor, 0); see `stages::forces`.
    pub forces: [Vec4; 16],
    /// Per force (4 a vector): the curl-noise pattern k of this frame.
    pub force_slices: [UVec4; 4],
    /// Per emitter: a mesh emitter's pose and vertex blend at this frame
    /// (zero for a box or sphere); see `stages::emit`.
    pub emitters: [EmitterFrame; 8],
}

/// Mirrors WGSL `struct EmitterFrame`: a mesh emitter on one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType, bytemuck::Zeroable)]
pub struct EmitterFrame {
    /// Rotation matrix columns (xyz).
    pub rot_x: Vec4,
    pub rot_y: Vec4,
    pub rot_z: Vec4,
    /// Position (xyz) and uniform scale (w).
    pub pos_scale: Vec4,
    /// (blend weight w, vertex slot a, slot b, 0): the mesh is a + (b − a)·w.
    pub blend: Vec4,
}

impl EmitterFrame {
    /// Emitter `e` of `scene` at `frame` (zero unless a mesh emitter).
    pub fn from_scene(scene: &Scene, e: usize, frame: u32) -> Self {
        let em = &scene.emitters[e];
        let Some(m) = &em.loaded else { return EmitterFrame::default() };
        let pose = em.pose(frame);
        let r = Mat3::from_quat(pose.rotation);
        let (a, b, w) = m.blend(frame);
        EmitterFrame {
            rot_x: r.x_axis.extend(0.0),
            rot_y: r.y_axis.extend(0.0),
            rot_z: r.z_axis.extend(0.0),
            pos_scale: pose.position.extend(pose.scale),
            blend: Vec4::new(w, a as f32, b as f32, 0.0),
        }
    }
}

/// `FrameParams::strength_mode`: the paper's attraction, untouched.
pub const STRENGTH_OFF: u32 = 0;
/// `FrameParams::strength_mode`: one strength for every particle of the target.
pub const STRENGTH_UNIFORM: u32 = 1;
/// `FrameParams::strength_mode`: the strength times a ramp over local coordinates.
pub const STRENGTH_RAMP: u32 = 2;
/// `FrameParams::strength_mode`: the strength times each target particle's
/// painted value (a mesh's vertex reds, in `targets.local`'s w; `target_paint`).
pub const STRENGTH_PAINT: u32 = 3;

/// Mirrors WGSL `struct RangeParams` (emit, advect, redistribute, marker_stats).
/// Aligned to 16 as WGSL requires of a uniform's struct, so encase adds the
/// WGSL struct's trailing `_pad`.
#[derive(Clone, Copy, Debug, PartialEq, encase::ShaderType)]
pub struct RangeParams {
    #[align(16)]
    pub first: u32,
    pub len: u32,
    pub group_base: u32,
}

/// The velocity kept per substep, so that n substeps damp as one frame does.
pub fn attract_keep(damping: f32, substeps: u32) -> f32 {
    if substeps <= 1 {
        1.0 - damping
    } else {
        (1.0 - damping as f64).powf(1.0 / substeps as f64) as f32
    }
}

/// The Shepard bin grid: cells at least r_v wide over the domain.
pub fn bin_grid(grid: &Grid, r_v: f32) -> Grid {
    let ext = grid.max_corner() - grid.origin;
    let dims = (ext / r_v)
        .floor()
        .max(Vec3::ONE)
        .as_uvec3()
        .min(UVec3::splat(crate::grid::MAX_DIM));
    let cell = (ext / dims.as_vec3()).max_element();
    Grid {
        origin: grid.origin,
        cell,
        dims,
    }
}

impl SimParams {
    pub fn from_scene(scene: &Scene) -> Self {
        let grid = scene.grid();
        let c = &scene.control;
        let extent = (grid.max_corner() - grid.origin).max_element();
        SimParams {
            grid: grid.gpu(),
            bins: bin_grid(&grid, c.velocity_radius).gpu(),
            n_markers: scene.total_markers() as u32,
            n_controls: c.count,
            seed: scene.seed,
            control_radius_cells: scene.radius_cells(c.control_radius),
            dt: scene.dt,
            attraction: c.attraction,
            attraction_offset: c.attraction_offset,
            attraction_ramp: c.attraction_ramp,
            damping: c.damping,
            velocity_radius: c.velocity_radius,
            epsilon: scene.redistribute.epsilon,
            tries: scene.redistribute.tries,
            quant_scale: (1u32 << QUANT_BITS) as f32 / extent,
            potential_scale: POTENTIAL_SCALE,
            attract_substeps: scene.attract_substeps(),
            attract_keep: attract_keep(c.damping, scene.attract_substeps()),
        }
    }

    pub fn grid(&self) -> Grid {
        grid_from(&self.grid)
    }

    pub fn bins(&self) -> Grid {
        grid_from(&self.bins)
    }
}

pub fn grid_from(g: &GridGpu) -> Grid {
    Grid {
        origin: g.origin,
        cell: g.cell,
        dims: g.dims,
    }
}

impl TargetFrame {
    pub fn from_scene(scene: &Scene, frame: u32) -> Self {
        let id = scene.target_at(frame);
        let t = &scene.targets[id];
        let pose = t.pose(frame);
        let m = Mat3::from_quat(pose.rotation);
        let (kind, shape) = match &t.loaded {
            // Mesh targets: the keyframe blend (weight, slot a, slot b) in `shape`.
            Some(m) => {
                let (a, b, w) = m.blend(frame);
                (TARGET_MESH, [w, a as f32, b as f32, 0.0])
            }
            None => t.shape().gpu(),
        };
        TargetFrame {
            rot_x: m.x_axis.extend(0.0),
            rot_y: m.y_axis.extend(0.0),
            rot_z: m.z_axis.extend(0.0),
            pos_scale: pose.position.extend(pose.scale),
            shape: Vec4::from_array(shape),
            kind,
            target_id: id as u32,
        }
    }

    fn axes(&self) -> (Vec3, Vec3, Vec3, Vec3, f32) {
        (
            self.rot_x.truncate(),
            self.rot_y.truncate(),
            self.rot_z.truncate(),
            self.pos_scale.truncate(),
            self.pos_scale.w,
        )
    }

    /// WGSL `target_to_local`.
    pub fn to_local(&self, p: Vec3) -> Vec3 {
        let (x, y, z, pos, s) = self.axes();
        let d = p - pos;
        Vec3::new(x.dot(d), y.dot(d), z.dot(d)) / s
    }

    /// WGSL `target_to_world`.
    pub fn to_world(&self, l: Vec3) -> Vec3 {
        let (x, y, z, pos, s) = self.axes();
        let q = l * s;
        pos + x * q.x + y * q.y + z * q.z
    }

    /// WGSL `target_sdf`.
    pub fn sdf(&self, p: Vec3) -> f32 {
        shape_sdf(self.kind, self.shape, self.to_local(p)) * self.pos_scale.w
    }
}

/// WGSL `shape_sdf`.
pub fn shape_sdf(kind: u32, s: Vec4, p: Vec3) -> f32 {
    match kind {
        0 => p.length() - s.x,
        1 => {
            let q = p.abs() - s.truncate();
            q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
        }
        2 => glam::Vec2::new(glam::Vec2::new(p.x, p.z).length() - s.x, p.y).length() - s.y,
        _ => {
            let y = p.y.clamp(-s.x, s.x);
            (p - Vec3::new(0.0, y, 0.0)).length() - s.y
        }
    }
}

/// The frame's target's strength for the attraction: (mode, strength,
/// axis, values) as [`FrameParams`] holds them.
fn target_strength(scene: &Scene, frame: u32) -> (u32, Vec4, Vec4, Vec4) {
    if !scene.uses_strength() {
        return (STRENGTH_OFF, Vec4::new(1.0, 0.0, 0.0, 0.0), Vec4::ZERO, Vec4::ZERO);
    }
    let t = &scene.targets[scene.target_at(frame)];
    let s = t.strength_at(frame);
    match &t.strength_map {
        Some(m) if m.kind == crate::scene::StrengthMapKind::VertexColor => {
            let v = m.values.as_deref().unwrap_or(&[0.0, 1.0]);
            (
                STRENGTH_PAINT,
                Vec4::new(s, 0.0, 0.0, 0.0),
                Vec4::ZERO,
                Vec4::new(v[0], v[1], 0.0, 0.0),
            )
        }
        Some(m) => {
            let (from, to) = (m.from.unwrap_or(0.0), m.to.unwrap_or(1.0));
            let axis = Vec3::from_array(m.axis.unwrap_or([1.0, 0.0, 0.0])).normalize_or_zero();
            let v = m.values.as_deref().unwrap_or(&[1.0, 1.0]);
            (
                STRENGTH_RAMP,
                Vec4::new(s, from, 1.0 / (to - from), 0.0),
                axis.extend(0.0),
                Vec4::new(v[0], v[1], 0.0, 0.0),
            )
        }
        None => (STRENGTH_UNIFORM, Vec4::new(s, 0.0, 0.0, 0.0), Vec4::ZERO, Vec4::ZERO),
    }
}

impl FrameParams {
    pub fn from_scene(scene: &Scene, frame: u32) -> Self {
        let mut emit = [UVec4::ZERO; 8];
        let mut base = 0u64;
        for (e, slot) in emit.iter_mut().enumerate().take(scene.emitters.len()) {
            let (first, count) = scene.emission(e, frame);
            // [3]: the emitter's markers emitted through this frame, the
            // prefix of its slot range (base .. base + markers) that is live.
            *slot = UVec4::new(first as u32, count as u32, e as u32, (first + count - base) as u32);
            base += scene.emitters[e].markers;
        }
        let n_emitted = scene.emitted_through(frame) as u32;
        let redistribute_count = if scene.redistribute.enabled {
            scene.redistribute.count.min(n_emitted)
        } else {
            0
        };
        let place_threshold = if n_emitted > 0 {
            scene.control.density_ratio * (scene.control.count as f32 / n_emitted as f32) * POTENTIAL_SCALE
        } else {
            0.0
        };
        let (strength_mode, strength, strength_axis, strength_values) = target_strength(scene, frame);
        let (forces, force_slices) = crate::sim::stages::forces::frame_forces(scene, frame);
        FrameParams {
            target: TargetFrame::from_scene(scene, frame),
            frame,
            n_emitted,
            redistribute_count,
            place_threshold,
            emit,
            strength_mode,
            n_forces: scene.forces.len() as u32,
            strength,
            strength_axis,
            strength_values,
            forces,
            force_slices,
            emitters: std::array::from_fn(|e| match e < scene.emitters.len() {
                true => EmitterFrame::from_scene(scene, e, frame),
                false => EmitterFrame::default(),
            }),
        }
    }

    /// Markers this frame emits.
    pub fn emit_count(&self) -> u32 {
        self.emit.iter().map(|e| e.y).sum()
    }

    /// Emission thread `t` of this frame: the index into `emit` of its
    /// emitter's range and its marker slot (None past the frame's emission).
    /// Twin of `emission_of` in `wgsl/shared/sim.wgsl`.
    pub fn emission(&self, t: u32) -> Option<(usize, u32)> {
        let mut t = t;
        for (e, r) in self.emit.iter().enumerate() {
            if t < r.y {
                return Some((e, r.x + t));
            }
            t -= r.y;
        }
        None
    }
}
