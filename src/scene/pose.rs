//! Poses, shapes and boxes: where a target is at a frame and what it fills.

use super::{Keyframe, Target, TargetShape};
use glam::{Mat3, Quat, Vec3};

/// A rigid pose with uniform scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Where the local origin is, in domain units.
    pub position: Vec3,
    /// Rotation from local to world axes.
    pub rotation: Quat,
    /// Uniform scale, local to world (positive).
    pub scale: f32,
}

impl Pose {
    /// A local point in world coordinates: scaled, then rotated, then moved.
    pub fn to_world(&self, local: Vec3) -> Vec3 {
        self.position + self.rotation * (local * self.scale)
    }
    /// A world point in local coordinates (the inverse of [`Pose::to_world`]).
    pub fn to_local(&self, world: Vec3) -> Vec3 {
        (self.rotation.inverse() * (world - self.position)) / self.scale
    }
}

/// The analytic shapes, in local coordinates (unit pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A ball about the origin.
    Sphere {
        /// Radius of the ball (local units).
        radius: f32,
    },
    /// A box about the origin.
    Box {
        /// Half its extents along local x, y and z.
        half: Vec3,
    },
    /// A ring in the local x–z plane around the y axis.
    Torus {
        /// Radius of the ring (to the centre of the tube).
        major: f32,
        /// Radius of the tube.
        minor: f32,
    },
    /// The points within `radius` of the segment from (0, −half_length, 0)
    /// to (0, half_length, 0).
    Capsule {
        /// Half the segment's length.
        half_length: f32,
        /// Distance from the segment.
        radius: f32,
    },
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
    /// The analytic shape in local coordinates; for a mesh target, its
    /// local bounding box (a mesh's distance is a grid, not a formula).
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
        pose_at(&self.keyframes, frame, |k| k.frame, Keyframe::pose)
    }
}

/// The pose at `frame` of keyframes `k` in increasing frame order (linear in
/// position and scale, slerp in rotation; held before the first and after the
/// last; the rest pose without any): targets', mesh emitters' and colliders' alike.
pub(super) fn pose_at<K>(k: &[K], frame: u32, frame_of: impl Fn(&K) -> u32, pose_of: impl Fn(&K) -> Pose) -> Pose {
    if k.is_empty() {
        return Pose {
            position: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: 1.0,
        };
    }
    // The first keyframe at or after `frame` (a binary search: the scene
    // check poses every frame, and a scene may have many keyframes).
    let j = k.partition_point(|kf| frame_of(kf) < frame);
    if j == 0 {
        return pose_of(&k[0]);
    }
    if j == k.len() {
        return pose_of(&k[j - 1]);
    }
    let (w0, w1) = (&k[j - 1], &k[j]);
    let t = (frame - frame_of(w0)) as f32 / (frame_of(w1) - frame_of(w0)) as f32;
    let (a, b) = (pose_of(w0), pose_of(w1));
    Pose {
        position: a.position.lerp(b.position, t),
        rotation: a.rotation.slerp(b.rotation, t),
        scale: a.scale + (b.scale - a.scale) * t,
    }
}

impl super::Collider {
    /// The analytic shape in local coordinates (a mesh collider: its box).
    pub fn shape(&self) -> Shape {
        match self.shape {
            TargetShape::Sphere => Shape::Sphere {
                radius: self.radius.unwrap_or(0.5),
            },
            TargetShape::Box | TargetShape::Mesh => Shape::Box {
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
        }
    }

    /// The keyframed pose at `frame`, interpolated as a target's is.
    pub fn pose(&self, frame: u32) -> Pose {
        pose_at(&self.keyframes, frame, |k| k.frame, |k| k.pose())
    }

    /// The signed distance at world point `x` at `frame` (negative inside):
    /// the shape's local distance times the pose's uniform scale (exact).
    /// A mesh collider's is its mesh's exact distance (by the tree, at that
    /// frame's vertex blend), not the lattice the kernels sample. For many
    /// points at one frame, [`super::Collider::field`] poses a mesh once.
    pub fn sdf(&self, frame: u32, x: Vec3) -> f32 {
        self.field(frame).sdf(x)
    }

    /// The collider at `frame`, its signed distance ready for many points.
    pub fn field(&self, frame: u32) -> ColliderField<'_> {
        let pose = self.pose(frame);
        match (&self.shape, &self.loaded) {
            (TargetShape::Mesh, Some(m)) => ColliderField::Mesh(pose, m, m.at(frame)),
            _ => ColliderField::Analytic(pose, self.shape()),
        }
    }

    /// The local bounding box (a mesh's over its rest shape and keyframes).
    pub fn local_box(&self) -> (Vec3, Vec3) {
        match (&self.shape, &self.loaded) {
            (TargetShape::Mesh, Some(m)) => m.mesh.local_bounds(),
            _ => {
                let h = self.shape().half_extents();
                (-h, h)
            }
        }
    }

    /// The world box around the collider at `frame`.
    pub fn world_box(&self, frame: u32) -> (Vec3, Vec3) {
        world_box(self.local_box(), &self.pose(frame))
    }
}

impl super::ColliderKeyframe {
    /// The pose this keyframe reaches.
    pub fn pose(&self) -> Pose {
        Pose {
            position: Vec3::from_array(self.position),
            rotation: euler_deg(self.rotation),
            scale: self.scale,
        }
    }
}

/// The world box around a local box under a pose (the posed box, boxed again).
pub(super) fn world_box((lo, hi): (Vec3, Vec3), pose: &Pose) -> (Vec3, Vec3) {
    let rot = Mat3::from_quat(pose.rotation);
    let abs = Mat3::from_cols(rot.x_axis.abs(), rot.y_axis.abs(), rot.z_axis.abs());
    let half = abs * ((hi - lo) * 0.5 * pose.scale);
    let centre = pose.to_world((lo + hi) * 0.5);
    (centre - half, centre + half)
}

impl Keyframe {
    /// The pose this keyframe reaches.
    pub fn pose(&self) -> Pose {
        Pose {
            position: Vec3::from_array(self.position),
            rotation: euler_deg(self.rotation),
            scale: self.scale,
        }
    }
}

/// Whether a box lies inside another (touching allowed); a box with a NaN
/// corner (from an overflowed size) is not inside anything.
pub(super) fn inside((lo, hi): (Vec3, Vec3), (in_lo, in_hi): (Vec3, Vec3)) -> bool {
    lo.cmpge(in_lo).all() && hi.cmple(in_hi).all()
}

/// The rotation of Euler angles `r` in degrees, about x first, then y, then
/// z (the quaternion Rz·Ry·Rx), as a keyframe's `rotation` is read.
pub fn euler_deg(r: [f32; 3]) -> Quat {
    let [x, y, z] = r.map(f32::to_radians);
    Quat::from_rotation_z(z) * Quat::from_rotation_y(y) * Quat::from_rotation_x(x)
}

/// A piecewise-linear curve of (frame, value) points in increasing frame
/// order at `frame`: linear between points, held before the first and after
/// the last; `empty` when there are none.
pub(super) fn curve(points: impl ExactSizeIterator<Item = (u32, f32)> + Clone, frame: u32, empty: f32) -> f32 {
    let k: Vec<(u32, f32)> = points.collect();
    if k.is_empty() {
        return empty;
    }
    let j = k.partition_point(|p| p.0 < frame);
    if j == 0 {
        return k[0].1;
    }
    if j == k.len() {
        return k[j - 1].1;
    }
    let ((f0, a), (f1, b)) = (k[j - 1], k[j]);
    let t = (frame - f0) as f32 / (f1 - f0) as f32;
    a + (b - a) * t
}

impl Target {
    /// The target's strength at `frame`: `strength` times its keyframes'
    /// `strength` curve (before any strength map).
    pub fn strength_at(&self, frame: u32) -> f32 {
        self.strength * curve(self.keyframes.iter().map(|k| (k.frame, k.strength)), frame, 1.0)
    }

    /// The largest strength a particle of this target can have at any frame
    /// (its base, keyframes and map together).
    /// Values not yet checked count as 1 (their own key's check refuses them).
    pub fn max_strength(&self) -> f32 {
        let ok = |x: f32| if x.is_finite() && x >= 0.0 { x } else { 1.0 };
        let kf = match self.keyframes.is_empty() {
            true => 1.0,
            false => self.keyframes.iter().map(|k| ok(k.strength)).fold(0.0f32, f32::max),
        };
        let map = self
            .strength_map
            .as_ref()
            .and_then(|m| m.values.as_ref())
            .map_or(1.0, |v| v.iter().copied().map(ok).fold(0.0f32, f32::max));
        ok(self.strength) * kf * map
    }

    /// Whether anything about this target's strength differs from the
    /// paper's one global pull (so the attraction needs its strength path).
    pub fn uses_strength(&self) -> bool {
        self.strength != 1.0 || self.strength_map.is_some() || self.keyframes.iter().any(|k| k.strength != 1.0)
    }
}

impl super::Force {
    /// The force's strength multiplier at `frame` (its keyframes; 1 without any).
    pub fn strength_at(&self, frame: u32) -> f32 {
        curve(self.keyframes.iter().map(|k| (k.frame, k.strength)), frame, 1.0)
    }
}

impl super::Force {
    /// Wind: `drag`, or its default.
    pub fn drag_or_default(&self) -> f32 {
        self.drag.unwrap_or(const { super::spec::FORCE_DRAG.float() })
    }
    /// Curl noise: `amplitude`, or its default.
    pub fn amplitude_or_default(&self) -> f32 {
        self.amplitude.unwrap_or(const { super::spec::FORCE_AMPLITUDE.float() })
    }
    /// Curl noise: `scale`, or its default.
    pub fn scale_or_default(&self) -> f32 {
        self.scale.unwrap_or(const { super::spec::FORCE_SCALE.float() })
    }
    /// Curl noise: `speed`, or its default.
    pub fn speed_or_default(&self) -> f32 {
        self.speed.unwrap_or(const { super::spec::FORCE_SPEED.float() })
    }
}

/// A collider posed at one frame ([`super::Collider::field`]).
pub enum ColliderField<'a> {
    /// An analytic shape at its pose.
    Analytic(Pose, Shape),
    /// A mesh at its pose and vertex blend.
    Mesh(
        Pose,
        &'a crate::mesh::target::SolidMesh,
        std::borrow::Cow<'a, crate::mesh::target::PosedSolid>,
    ),
}

impl ColliderField<'_> {
    /// The signed distance at world point `x` (negative inside): the local
    /// distance times the pose's uniform scale (exact).
    pub fn sdf(&self, x: Vec3) -> f32 {
        match self {
            ColliderField::Analytic(p, s) => s.sdf(p.to_local(x)) * p.scale,
            ColliderField::Mesh(p, m, at) => at.sdf(&m.bvh, p.to_local(x)) * p.scale,
        }
    }
}
