//! The viewer's mouse camera: orbit around a point, pan across the view,
//! zoom towards the point. It starts from the scene's camera exactly (the
//! position and point are kept as given, not re-derived from angles), so an
//! untouched view is the picture `wisp run` renders.

use crate::sim::Camera;
use glam::Vec3;

/// Steepest view: a little short of straight up or down, where the render
/// camera would switch its up axis.
const MAX_PITCH: f32 = 80.0 * std::f32::consts::PI / 180.0;

/// A positive, finite length (a camera on its point, or a zero-height window, moves nothing).
fn usable(x: f32) -> bool {
    x.is_finite() && x > 0.0
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    pub position: Vec3,
    pub look_at: Vec3,
    /// Vertical field of view, degrees.
    pub fov: f32,
}

impl Orbit {
    pub fn of(c: &Camera) -> Self {
        Orbit {
            position: c.position,
            look_at: c.look_at,
            fov: c.fov,
        }
    }

    /// The render camera at a picture size.
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        Camera {
            position: self.position,
            look_at: self.look_at,
            fov: self.fov,
            width,
            height,
        }
    }

    /// Turn around the point: a drag of the window's height turns half a circle.
    pub fn rotate(&mut self, dx: f32, dy: f32, height: f32) {
        let d = self.position - self.look_at;
        let r = d.length();
        if !usable(r) || !usable(height) {
            return;
        }
        let k = std::f32::consts::PI / height;
        let yaw = d.x.atan2(d.z) - dx * k;
        let pitch = ((d.y / r).clamp(-1.0, 1.0).asin() + dy * k).clamp(-MAX_PITCH, MAX_PITCH);
        let dir = Vec3::new(pitch.cos() * yaw.sin(), pitch.sin(), pitch.cos() * yaw.cos());
        self.position = self.look_at + dir * r;
    }

    /// Move point and camera together so the scene follows the mouse (at the
    /// point's depth).
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let f = self.look_at - self.position;
        let r = f.length();
        if !usable(r) || !usable(height) {
            return;
        }
        let f = f / r;
        let up = if f.y.abs() < 0.99 { Vec3::Y } else { Vec3::Z };
        let right = f.cross(up).normalize();
        let up = right.cross(f);
        let per_px = 2.0 * r * (self.fov.to_radians() * 0.5).tan() / height;
        let shift = (-dx * right + dy * up) * per_px;
        self.position += shift;
        self.look_at += shift;
    }

    /// Closer (steps > 0) or farther, by 10% a step; never through the point.
    pub fn zoom(&mut self, steps: f32) {
        let d = self.position - self.look_at;
        let r = d.length();
        if !usable(r) {
            return;
        }
        let r2 = (r * 0.9f32.powf(steps)).clamp(1e-3, 1e4);
        self.position = self.look_at + d * (r2 / r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            position: Vec3::new(0.0, 0.3, 2.7),
            look_at: Vec3::new(0.0, -0.05, 0.0),
            fov: 40.0,
            width: 640,
            height: 480,
        }
    }

    #[test]
    fn an_untouched_orbit_is_the_scene_camera_exactly() {
        assert_eq!(Orbit::of(&cam()).camera(640, 480), cam());
    }

    #[test]
    fn rotating_keeps_the_distance_and_turns_by_the_drag() {
        let mut o = Orbit::of(&cam());
        let r0 = (o.position - o.look_at).length();
        // Half the window's height sideways: a quarter turn about the vertical.
        o.rotate(240.0, 0.0, 480.0);
        let d = o.position - o.look_at;
        assert!((d.length() - r0).abs() < 1e-5);
        assert!(d.z.abs() < 0.02 * r0, "a quarter turn about y: {d}");
        // Back again.
        o.rotate(-240.0, 0.0, 480.0);
        assert!((o.position - cam().position).length() < 1e-5);
    }

    #[test]
    fn pitch_stops_short_of_the_pole() {
        let mut o = Orbit::of(&cam());
        o.rotate(0.0, 1e5, 480.0);
        let d = (o.position - o.look_at).normalize();
        assert!(d.y < 0.99 && d.y > 0.98, "{d}");
        assert!(o.camera(640, 480).check().is_ok());
    }

    #[test]
    fn pan_moves_both_and_zoom_only_the_distance() {
        let mut o = Orbit::of(&cam());
        o.pan(100.0, -50.0, 480.0);
        let moved = o.look_at - cam().look_at;
        assert!(moved.length() > 0.1);
        assert!(((o.position - cam().position) - moved).length() < 1e-5);
        // Panning right moves the point to the camera's left: the scene follows the mouse.
        assert!(moved.x < 0.0, "{moved}");
        let before = o;
        o.zoom(1.0);
        let (a, b) = (before.position - before.look_at, o.position - o.look_at);
        assert!((b.length() / a.length() - 0.9).abs() < 1e-5);
        assert!(a.normalize().dot(b.normalize()) > 0.99999);
        o.zoom(-1000.0);
        assert!((o.position - o.look_at).length() <= 1e4 * 1.0001);
    }
}
