//! What a scene's markers cost in memory: every buffer whose size grows with
//! the marker count, in bytes per marker, on each backend; the checks made
//! before the first allocation; and the largest marker count a budget holds.
//!
//! The lists here are what `wisp plan` prints and what the executors check
//! against before allocating; a test builds simulations at two sizes and
//! holds every buffer that grew to these lists, so a new marker-sized buffer
//! cannot go uncounted.

use crate::error::{Result, WispError};
use crate::gpu::GpuContext;
use crate::host::{self, human};
use crate::scene::Scene;

/// One buffer whose size grows with the marker count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PerMarker {
    /// Its label (the allocation log's, on the device).
    pub label: &'static str,
    /// Bytes per marker.
    pub bytes: f64,
    /// What it holds, and for how long.
    pub what: &'static str,
}

const fn pm(label: &'static str, bytes: f64, what: &'static str) -> PerMarker {
    PerMarker { label, bytes, what }
}

/// The device buffers of a GPU simulation of `scene` that grow with its markers.
pub fn device(scene: &Scene) -> Vec<PerMarker> {
    let mut v = vec![
        pm("markers.pos", 16.0, "position (xyz; w: has a previous velocity); kept"),
        pm(
            "markers.prev_vel",
            16.0,
            "velocity of the previous step (Adams-Bashforth); kept",
        ),
        pm(
            "stats.marker_partials",
            1.0 / 16.0,
            "statistics: one partial sum (vec4) per 256 markers",
        ),
    ];
    if scene.colored() {
        v.push(pm("markers.color", 4.0, "colour (RGBA8); kept"));
    }
    if !scene.colliders.is_empty() {
        v.push(pm(
            "colliders.marker_start",
            16.0,
            "position at the frame's start (the colliders march each step from it); within a frame",
        ));
    }
    if scene.render.is_some() {
        v.extend([
            pm("render.shade", 4.0, "smoothed shadow; kept (the smoothing runs over frames)"),
            pm(
                "render.depth_keys",
                4.0,
                "camera depth keys; after the sort, the compositor's gather window (when positions span several bindings)",
            ),
            pm("render.order", 4.0, "marker indices back to front; until compositing"),
            pm("render.depth_keys.tmp", 4.0, "radix sort: the other side of the keys' ping-pong"),
            pm("render.order.tmp", 4.0, "radix sort: the other side of the indices' ping-pong"),
            pm("render.depth_keys.hist", 0.25, "radix sort: 256 digit counts per 4096 keys"),
            pm("wisp.scan.partials", 1.0 / 8192.0, "radix sort: the scan of its counts"),
        ]);
        if scene.colored() {
            v.push(pm(
                "render.sprite_colors",
                1.0,
                "the compositor's gather window of colours (only when positions span several bindings)",
            ));
        }
    }
    v
}

/// The host arrays of a CPU simulation of `scene` that grow with its
/// markers: the twin's (`parallel` false), or the parallel CPU path's, which
/// also holds, while it composites, each chunk's band lists of sprite copies
/// (a 32-byte sprite per band a marker touches, with the lists' growth).
/// Measured peak resident memory (`/usr/bin/time`, sphere at 1 and 4·10⁶
/// markers, docs/performance.md): 117.6 bytes a marker on the parallel path,
/// 56.2 on the twin.
pub fn host(scene: &Scene, parallel: bool) -> Vec<PerMarker> {
    let mut v = vec![
        pm("markers.pos", 16.0, "position"),
        pm("markers.prev_vel", 16.0, "velocity of the previous step"),
        pm("stats.marker_partials", 1.0 / 16.0, "statistics (while they are read)"),
    ];
    if scene.colored() {
        v.push(pm("markers.color", 4.0, "colour (RGBA8)"));
    }
    if !scene.colliders.is_empty() {
        v.push(pm("colliders.marker_start", 16.0, "position at the frame's start"));
    }
    if scene.render.is_some() {
        v.extend([
            pm("render.shade", 4.0, "smoothed shadow"),
            pm("render.occluders", 4.0, "occluder counts (the twin's output)"),
            pm("render.depth_keys", 4.0, "camera depth keys"),
            pm("render.order", 4.0, "marker indices back to front"),
            pm("render.depth_keys.tmp", 4.0, "radix sort ping-pong"),
            pm("render.order.tmp", 4.0, "radix sort ping-pong"),
            pm("render.depth_keys.hist", 0.25, "radix sort digit counts"),
        ]);
        if parallel {
            v.push(pm(
                "render.band_sprites",
                62.0,
                "the parallel compositor's band lists of sprite copies (while compositing; the parallel depth sort's packed keys, 8 bytes, come and go before it)",
            ));
        }
    }
    v
}

/// Bytes per marker of a list.
pub fn per_marker(list: &[PerMarker]) -> f64 {
    list.iter().map(|b| b.bytes).sum()
}

/// Bytes `markers` markers need in the listed buffers.
pub fn bytes_for(list: &[PerMarker], markers: u64) -> u64 {
    (per_marker(list) * markers as f64).ceil() as u64
}

/// The list in words: `markers.pos 3.0 GiB + ...`.
fn itemised(list: &[PerMarker], markers: u64) -> String {
    list.iter()
        .filter(|b| b.bytes >= 0.25)
        .map(|b| format!("{} {}", b.label, human((b.bytes * markers as f64) as u64)))
        .collect::<Vec<_>>()
        .join(" + ")
}

/// Whether the device's memory is this process's host memory (a software
/// adapter such as lavapipe allocates its buffers with the host allocator).
pub fn device_is_host(ctx: &GpuContext) -> bool {
    ctx.info.device_type == wgpu::DeviceType::Cpu
}

/// The memory a GPU simulation may use on `ctx`: (bytes, where the figure
/// comes from, whether it is measured rather than assumed). wgpu reports no
/// device memory; a software adapter's is the host's ([`host::budget`]);
/// elsewhere it is `WISP_DEVICE_MEMORY` (bytes) when set, else an assumption.
pub fn device_budget(ctx: &GpuContext) -> (u64, String, bool) {
    if let Ok(v) = std::env::var("WISP_DEVICE_MEMORY") {
        if let Ok(b) = v.trim().parse::<u64>() {
            return (b, format!("{} (WISP_DEVICE_MEMORY)", human(b)), false);
        }
    }
    if device_is_host(ctx) {
        if let Some(b) = host::budget() {
            return (
                b.bytes,
                format!(
                    "{}: a software adapter's buffers are this process's host memory",
                    b.source
                ),
                true,
            );
        }
    }
    let assumed = ASSUMED_DEVICE_MEMORY;
    (
        assumed,
        format!(
            "{} assumed: wgpu does not report an adapter's memory (set WISP_DEVICE_MEMORY=bytes to say)",
            human(assumed)
        ),
        false,
    )
}

/// What `wisp plan` assumes an adapter holds when nothing says (4 GiB).
pub const ASSUMED_DEVICE_MEMORY: u64 = 4 << 30;

/// Before any device allocation: on a software adapter, whose memory is the
/// host's and known, refuse a scene whose marker buffers the host cannot
/// hold (an error naming the buffers, the bytes and the limit, not an abort).
/// Hardware adapters report no memory; there, wgpu's out-of-memory errors
/// (caught by error scopes) are what is left.
pub fn check_device(ctx: &GpuContext, scene: &Scene) -> Result<()> {
    if !device_is_host(ctx) {
        return Ok(());
    }
    let m = scene.total_markers();
    let list = device(scene);
    let need = bytes_for(&list, m);
    match host::budget() {
        Some(b) if need > b.bytes => Err(WispError::HostMemory {
            what: format!(
                "device buffers of {m} markers on {} (a software adapter: its buffers are host memory): {}",
                ctx.info.name,
                itemised(&list, m)
            ),
            needed: need,
            limit: b.source,
        }),
        _ => Ok(()),
    }
}

/// Before any host allocation of a CPU simulation (the parallel path, or
/// the twin): refuse a scene whose marker arrays the host cannot hold.
pub fn check_host(scene: &Scene, parallel: bool) -> Result<()> {
    let m = scene.total_markers();
    let list = host(scene, parallel);
    let who = if parallel {
        "the parallel CPU path's"
    } else {
        "the CPU twin's"
    };
    host::check(
        &format!("{who} arrays for {m} markers ({})", itemised(&list, m)),
        bytes_for(&list, m),
    )
}

/// The most markers `budget` bytes hold at `per_marker` bytes each beside
/// `fixed` bytes that do not grow (the scene format caps a scene at
/// [`crate::scene::MAX_MARKERS`] besides).
pub fn largest(budget: u64, fixed: u64, per_marker: f64) -> u64 {
    let room = budget.saturating_sub(fixed) as f64;
    (room / per_marker).floor() as u64
}
