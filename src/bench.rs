//! Helpers for benchmarks, the CLI's `bench` and tests that run a shipped
//! scene at another size.

use crate::scene::Scene;

/// The scene with its emitters scaled to `total` markers, all emitted on
/// frame 0 (the control count capped at the marker count).
pub fn scaled(scene: &Scene, total: u64) -> Scene {
    let mut s = scene.clone();
    let have = s.total_markers().max(1);
    let mut left = total;
    let n = s.emitters.len();
    for (i, e) in s.emitters.iter_mut().enumerate() {
        let m = if i + 1 == n {
            left
        } else {
            (e.markers as u128 * total as u128 / have as u128) as u64
        };
        e.markers = m.max(1);
        left = left.saturating_sub(m);
        e.rate = 0;
        e.start_frame = 0;
    }
    s.control.count = s.control.count.min(s.total_markers() as u32);
    s
}
