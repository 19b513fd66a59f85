//! `wisp view` as a script or a reviewer meets it: under a virtual X server
//! (`xvfb-run`, Debian's xvfb), on the adapter `wisp run` uses (lavapipe in
//! CI), its screenshot is the picture `wisp run` renders for that frame; an
//! edit of the scene file while it runs restarts it with the new values, and
//! a broken edit leaves the last good simulation running; with no window
//! system it exits 2. Without xvfb-run these tests say SKIPPED, except under
//! `CI=true`, where that is a failure.
#![cfg(feature = "view")]

mod common;
use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn wisp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_wisp"))
}

/// A small sphere scene: quick on lavapipe, and paced by `dt` (10 frames a
/// second at most) so that an edit lands while it runs.
const SCENE: &str = r#"
name = "view-test"
seed = 3
frames = 90
dt = 0.1
[domain]
min = [-1.0, -1.0, -1.0]
max = [1.0, 1.0, 1.0]
cells = 32
[[emitter]]
shape = "box"
center = [0.0, -0.55, 0.0]
size = [1.4, 0.7, 1.4]
markers = 20000
[control]
count = 1500
marker_radius = 0.1
control_radius = 0.1
darts = 20000
swaps = 5000
attraction = 30.0
[redistribute]
count = 5000
[[target]]
shape = "sphere"
radius = 0.5
[render]
width = 160
height = 120
camera_position = [0.0, 0.3, 2.7]
camera_look_at = [0.0, -0.05, 0.0]
light_direction = [-1.0, -0.55, 0.3]
shadow_resolution = 256
shadow_kernel = 5
particle_size = 0.012
opacity = 0.3
"#;

/// The tests that start an X server run one at a time (two cores in CI).
static X: Mutex<()> = Mutex::new(());

/// `xvfb-run`, or None after saying SKIPPED (a failure under CI=true).
fn xvfb_run(test: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|p| {
        std::env::split_paths(&p)
            .map(|d| d.join("xvfb-run"))
            .find(|f| f.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{test}: xvfb-run not found and CI=true (.ci/run installs Debian's xvfb)"
        );
        // Straight to the process's stderr, past the test harness's capture.
        let _ = writeln!(
            std::io::stderr().lock(),
            "{test}: SKIPPED (xvfb-run not found; apt-get install xvfb xauth)"
        );
    }
    found
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wisp-view-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Png {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

fn png(path: &Path) -> Png {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut r = png::Decoder::new(BufReader::new(f)).read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba, "{}", path.display());
    buf.truncate(info.buffer_size());
    Png {
        width: info.width,
        height: info.height,
        rgba: buf,
    }
}

/// Mean absolute difference per RGB channel, in 1/255 steps.
fn mean_abs_diff(a: &Png, b: &Png) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height), "picture sizes");
    let (mut sum, mut n) = (0u64, 0u64);
    for (p, q) in a.rgba.chunks(4).zip(b.rgba.chunks(4)) {
        for c in 0..3 {
            sum += (p[c] as i64 - q[c] as i64).unsigned_abs();
            n += 1;
        }
    }
    sum as f64 / n as f64
}

/// Frame `f` as `wisp run --frames N` renders it (its last frame is N-1).
fn run_frame(scene: &Path, frames: u32, out: &Path) -> Png {
    run_frame_on(scene, frames, out, "gpu")
}

fn run_frame_on(scene: &Path, frames: u32, out: &Path, backend: &str) -> Png {
    let o = wisp()
        .args(["run", "--no-timing", "--backend", backend, "--frames"])
        .arg(frames.to_string())
        .arg("--out")
        .arg(out)
        .arg(scene)
        .output()
        .unwrap();
    assert!(o.status.success(), "wisp run: {}", String::from_utf8_lossy(&o.stderr));
    png(&out.join(format!("frames/{:05}.png", frames - 1)))
}

/// `wisp view` under its own virtual X server, its stderr collected as it
/// comes. 24-bit colour: Vulkan cannot present to xvfb-run's default 8-bit screen.
struct View {
    child: std::process::Child,
    err: Arc<Mutex<String>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl View {
    fn start(xvfb: &Path, args: &[&str], cwd: &Path) -> View {
        let mut child = Command::new(xvfb)
            .args(["-a", "-s", "-screen 0 640x480x24 -nolisten tcp"])
            .arg(env!("CARGO_BIN_EXE_wisp"))
            .arg("view")
            .args(args)
            .current_dir(cwd)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = Arc::new(Mutex::new(String::new()));
        let (e, pipe) = (err.clone(), child.stderr.take().unwrap());
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                let mut s = e.lock().unwrap();
                s.push_str(&line);
                s.push('\n');
            }
        });
        View {
            child,
            err,
            reader: Some(reader),
        }
    }

    fn stderr(&self) -> String {
        self.err.lock().unwrap().clone()
    }

    /// Wait until stderr holds `what` (or the process ended, or a minute passed).
    fn wait_for(&mut self, what: &str) {
        let t0 = Instant::now();
        while !self.stderr().contains(what) {
            if let Some(st) = self.child.try_wait().unwrap() {
                panic!("wisp view ended ({st}) before saying {what:?}:\n{}", self.stderr());
            }
            if t0.elapsed() > Duration::from_secs(120) {
                let _ = self.child.kill();
                panic!("wisp view did not say {what:?} within 120 s:\n{}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait for the end; (exit status, stderr).
    fn finish(mut self) -> (std::process::ExitStatus, String) {
        let t0 = Instant::now();
        let st = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            if t0.elapsed() > Duration::from_secs(300) {
                let _ = self.child.kill();
                panic!("wisp view did not quit after --frames:\n{}", self.stderr());
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        (st, self.stderr())
    }
}

#[test]
fn the_screenshot_is_the_frame_wisp_run_renders() {
    let Some(xvfb) = xvfb_run("the_screenshot_is_the_frame_wisp_run_renders") else {
        return;
    };
    let _x = X.lock().unwrap_or_else(|e| e.into_inner());
    let d = dir("shot");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    // Both on the GPU executor: the README promises the screenshot is
    // byte for byte `wisp run`'s PNG.
    let v = View::start(
        &xvfb,
        &[
            "scene.toml",
            "--backend",
            "gpu",
            "--frames",
            "6",
            "--screenshot",
            "shot.png",
        ],
        &d,
    );
    let (st, err) = v.finish();
    assert!(st.success(), "{st}:\n{err}");
    assert!(err.contains("screenshot of frame 5 (160x120"), "{err}");
    let shot = png(&d.join("shot.png"));
    let want = run_frame(&scene, 6, &d.join("run"));
    assert_eq!((shot.width, shot.height), (want.width, want.height), "picture sizes");
    let differ = shot.rgba.iter().zip(&want.rgba).filter(|(a, b)| a != b).count();
    assert!(
        differ == 0,
        "{differ} channel values differ (mean {:.3}/255) between view and run:\n{err}",
        mean_abs_diff(&shot, &want)
    );
    // Not a blank picture matching a blank picture.
    let lit = shot.rgba.chunks(4).filter(|p| p[0] > 60).count();
    assert!(lit > 200, "{lit} lit pixels");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn edits_while_it_runs_restart_it_and_a_broken_edit_does_not_stop_it() {
    let Some(xvfb) = xvfb_run("edits_while_it_runs_restart_it_and_a_broken_edit_does_not_stop_it") else {
        return;
    };
    let _x = X.lock().unwrap_or_else(|e| e.into_inner());
    let d = dir("edit");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let frames = 30; // at 10 frames a second at most: 3 s for each edit to land
    let n = frames.to_string();
    let mut v = View::start(
        &xvfb,
        &[
            "scene.toml",
            "--backend",
            "gpu",
            "--frames",
            &n,
            "--screenshot",
            "shot.png",
        ],
        &d,
    );
    v.wait_for("watching");
    let edited = SCENE.replace("attraction = 30.0", "attraction = 4.0");
    std::fs::write(&scene, &edited).unwrap();
    v.wait_for("reloaded");
    // A broken edit while the edited scene runs: said as `wisp run` says it,
    // and the run goes on.
    let broken = edited.replace("radius = 0.5", "radius = \"big\"");
    let broken_path = d.join("broken.toml");
    std::fs::write(&broken_path, &broken).unwrap();
    let o = wisp().arg("run").arg("broken.toml").current_dir(&d).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let run_says = String::from_utf8_lossy(&o.stderr).replace("broken.toml", "scene.toml");
    std::fs::write(&scene, &broken).unwrap();
    v.wait_for("keeping the last good scene running");
    let (st, err) = v.finish();
    assert!(st.success(), "a broken edit stopped it ({st}):\n{err}");
    assert!(err.contains("control.attraction: 30.0 -> 4.0"), "{err}");
    assert!(
        err.contains(run_says.trim()),
        "wisp run says {run_says:?}; wisp view said:\n{err}"
    );
    assert_eq!(err.matches("reloaded").count(), 1, "{err}");
    // The screenshot is the edited scene's last frame, not the original's.
    let shot = png(&d.join("shot.png"));
    std::fs::write(&scene, &edited).unwrap();
    let want = run_frame(&scene, frames, &d.join("run-edited"));
    assert!(
        shot.rgba == want.rgba,
        "view and run of the edit differ ({:.3}/255):\n{err}",
        mean_abs_diff(&shot, &want)
    );
    std::fs::write(&scene, SCENE).unwrap();
    let before = run_frame(&scene, frames, &d.join("run-original"));
    let moved = mean_abs_diff(&shot, &before);
    assert!(moved > 1.0, "the edit changed nothing on screen ({moved:.3}/255)");
    let _ = std::fs::remove_dir_all(&d);
}

/// `--backend auto` picks as `wisp run` does: beside a software adapter
/// only (lavapipe), the parallel CPU path, said on stderr; the picture is
/// then `wisp run --backend cpu`'s, byte for byte.
#[test]
fn auto_picks_the_faster_path_as_run_does_and_says_so() {
    let Some(xvfb) = xvfb_run("auto_picks_the_faster_path_as_run_does_and_says_so") else {
        return;
    };
    let _x = X.lock().unwrap_or_else(|e| e.into_inner());
    let d = dir("auto");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let v = View::start(&xvfb, &["scene.toml", "--frames", "4", "--screenshot", "shot.png"], &d);
    let (st, err) = v.finish();
    assert!(st.success(), "{st}:\n{err}");
    let software = err.contains("auto: the only adapter");
    let hardware = err.contains("on the window's GPU device");
    assert!(software != hardware, "says which path auto took:\n{err}");
    let gpu = common::gpu("auto_picks_the_faster_path_as_run_does_and_says_so");
    if let Some(g) = gpu {
        assert_eq!(software, wisp::backend::is_software(&g.ctx.info), "{err}");
    }
    let shot = png(&d.join("shot.png"));
    let want = run_frame_on(&scene, 4, &d.join("run"), if software { "cpu" } else { "gpu" });
    assert!(
        shot.rgba == want.rgba,
        "view (auto) and run differ ({:.3}/255):\n{err}",
        mean_abs_diff(&shot, &want)
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn no_window_system_exits_2_with_a_clear_message() {
    let d = dir("nodisplay");
    let scene = d.join("scene.toml");
    std::fs::write(&scene, SCENE).unwrap();
    let o = wisp()
        .arg("view")
        .arg(&scene)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no window system") && err.contains("DISPLAY"), "{err}");
    // A scene it cannot draw is the scene's error, exit 2, before any window.
    std::fs::write(&scene, SCENE.split("[render]").next().unwrap()).unwrap();
    let o = wisp().arg("view").arg(&scene).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("[render]"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
