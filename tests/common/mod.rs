//! Shared setup for GPU tests: one device per test binary, and the rule for
//! a missing adapter (loud skip, or a failure under `WISP_REQUIRE_GPU=1`).
#![allow(dead_code)]

use std::io::Write as _;
use std::sync::OnceLock;
use wisp::{GpuContext, Primitives};

pub struct Gpu {
    pub ctx: GpuContext,
    pub prims: Primitives,
}

static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();

/// The shared device, or None (after saying so) when there is no adapter.
/// With `WISP_REQUIRE_GPU=1`, no adapter is a test failure.
pub fn gpu(test: &str) -> Option<&'static Gpu> {
    let g = GPU.get_or_init(|| {
        let ctx = GpuContext::headless().map_err(|e| e.to_string())?;
        let prims = Primitives::new(&ctx).map_err(|e| format!("building pipelines: {e}"))?;
        Ok(Gpu { ctx, prims })
    });
    match g {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("WISP_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("{test}: no GPU adapter found and WISP_REQUIRE_GPU=1: {e}");
            }
            // Straight to the process's stderr, past the test harness's capture.
            let _ = writeln!(std::io::stderr().lock(), "{test}: SKIPPED (no GPU adapter): {e}");
            None
        }
    }
}

static OTHER_RANKINGS: OnceLock<Vec<Primitives>> = OnceLock::new();

impl Gpu {
    /// The primitives with every radix-scatter ranking this device runs:
    /// the one `Primitives::new` picked first, then the others (so every
    /// kernel is held to the twin on one device: all three on lavapipe).
    pub fn sort_prims(&self) -> Vec<&Primitives> {
        use wisp::prims::sort::Ranking;
        let others = OTHER_RANKINGS.get_or_init(|| {
            Ranking::runnable(self.prims.ranking, self.ctx.features(), &self.ctx.info)
                .into_iter()
                .skip(1)
                .map(|r| Primitives::with_ranking(&self.ctx, r).expect("the sort's pipelines"))
                .collect()
        });
        std::iter::once(&self.prims).chain(others).collect()
    }
}

/// Seeded random vec4 points in [lo, hi)³ (w = 0).
pub fn points(seed: u32, n: usize, lo: f32, hi: f32) -> Vec<glam::Vec4> {
    let mut s = wisp::rng::Stream::new(seed, wisp::rng::stage::TEST);
    (0..n)
        .map(|_| glam::Vec4::new(s.range(lo, hi), s.range(lo, hi), s.range(lo, hi), 0.0))
        .collect()
}

/// Seeded random u32s.
pub fn u32s(seed: u32, n: usize) -> Vec<u32> {
    let mut s = wisp::rng::Stream::new(seed, wisp::rng::stage::TEST);
    (0..n).map(|_| s.next_u32()).collect()
}

/// A uniform buffer holding `v` (twin tests bind it through a stage's binding struct).
pub fn u<T: wisp::gpu::ShaderParams>(ctx: &wisp::GpuContext, v: &T) -> wgpu::Buffer {
    ctx.uniform("test.uniform", v)
}

#[allow(unused_imports)]
pub use wisp::gpu::whole as w;

/// Wait (up to `limit`) until process `pid` is stopped (state T in
/// /proc/PID/stat), as `WISP_TEST_HALT` leaves it; false if it exited or the
/// time ran out first.
pub fn wait_stopped(child: &mut std::process::Child, limit: std::time::Duration) -> bool {
    let t0 = std::time::Instant::now();
    let stat = format!("/proc/{}/stat", child.id());
    while t0.elapsed() < limit {
        if let Ok(Some(_)) = child.try_wait() {
            return false;
        }
        if let Ok(s) = std::fs::read_to_string(&stat) {
            // The state follows the command's closing parenthesis.
            if s.rsplit_once(") ").is_some_and(|(_, rest)| rest.starts_with('T')) {
                return true;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    false
}

/// Send `sig` (TERM, KILL, CONT or STOP) to `pid`.
pub fn signal(pid: u32, sig: &str) {
    let n = match sig {
        "TERM" => libc::SIGTERM,
        "KILL" => libc::SIGKILL,
        "CONT" => libc::SIGCONT,
        "STOP" => libc::SIGSTOP,
        other => panic!("no signal {other}"),
    };
    // SAFETY: kill takes no pointers.
    let r = unsafe { libc::kill(pid as libc::pid_t, n) };
    assert_eq!(r, 0, "kill -{sig} {pid}: {}", std::io::Error::last_os_error());
}
