//! `wisp run` as a library function: a scene run frame by frame into an
//! output directory (stats.jsonl, PNG frames, PLY point clouds, the contact
//! sheet and the GIF preview), with checkpoints every K frames, resumption
//! from a checkpoint to the same bytes, frame ranges (the unit a render farm
//! hands out), and a clean stop on request (SIGINT/SIGTERM in the CLI) that
//! finishes the frame's files and writes a checkpoint. Every file is written
//! whole or not at all; on an error, what was done so far stays on disk whole.

use crate::checkpoint::{self, Meta};
use crate::error::{Result, WispError};
use crate::export;
use crate::scene::{Override, Scene};
use crate::sim::{BackendKind, FrameStats, Simulation};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Output formats beside stats.jsonl and frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Export {
    /// DIR/markers/NNNNN.ply and DIR/controls/NNNNN.ply.
    Ply,
    /// DIR/volumes/NNNNN.vdb (see `crate::volume`).
    Vdb,
}

/// What a run writes and how; recorded in every checkpoint so that
/// `--resume` continues the same run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunOptions {
    /// The scene file (absolute when recorded in a checkpoint), as the OS
    /// gives it: a path that is not UTF-8 (legal on Unix) is kept as bytes.
    #[serde(with = "os_path")]
    pub scene: PathBuf,
    /// The scene overrides (`--set KEY=VALUE`, as given, in order); left
    /// out of the record when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
    pub seed: Option<u32>,
    pub no_render: bool,
    pub export: Vec<Export>,
    /// Export every K-th frame (and the last).
    pub every: u32,
    /// Write a checkpoint every K frames (0: only when stopped).
    pub checkpoint_every: u32,
    /// Frames of the whole run (the scene's `frames` unless overridden).
    pub total_frames: u32,
    /// Checkpoints kept in DIR/checkpoint: the newest N (0: all). Older ones
    /// are deleted only after a newer one is written whole.
    #[serde(default = "default_keep")]
    pub keep_checkpoints: u32,
    /// Leave per-stage times out of stats.jsonl (`--no-timing`): kept, so a
    /// resumed run writes its stats as the run it continues did.
    #[serde(default)]
    pub no_timing: bool,
}

/// How many checkpoints a run keeps unless told (`--keep-checkpoints`).
pub const DEFAULT_KEEP_CHECKPOINTS: u32 = 2;

fn default_keep() -> u32 {
    DEFAULT_KEEP_CHECKPOINTS
}

/// A path in JSON as the OS gives it: a string when it is UTF-8, else
/// `{"unix_bytes": [...]}` (Unix paths are any bytes but NUL).
mod os_path {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};
    use std::path::PathBuf;

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Repr {
        Text(String),
        Bytes { unix_bytes: Vec<u8> },
    }

    pub fn serialize<S: Serializer>(p: &std::path::Path, s: S) -> Result<S::Ok, S::Error> {
        match p.to_str() {
            Some(t) => Repr::Text(t.to_string()),
            None => {
                #[cfg(unix)]
                {
                    use std::os::unix::ffi::OsStrExt;
                    Repr::Bytes {
                        unix_bytes: p.as_os_str().as_bytes().to_vec(),
                    }
                }
                #[cfg(not(unix))]
                Repr::Text(p.to_string_lossy().into_owned())
            }
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<PathBuf, D::Error> {
        Ok(match Repr::deserialize(d)? {
            Repr::Text(t) => PathBuf::from(t),
            Repr::Bytes { unix_bytes } => {
                #[cfg(unix)]
                {
                    use std::os::unix::ffi::OsStrExt;
                    PathBuf::from(std::ffi::OsStr::from_bytes(&unix_bytes))
                }
                #[cfg(not(unix))]
                PathBuf::from(String::from_utf8_lossy(&unix_bytes).into_owned())
            }
        })
    }
}

/// Which frames this invocation writes: `first .. end` of the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub first: u32,
    pub end: u32,
}

impl FrameRange {
    /// `N` (frames 0..N), `A..B` (half-open) or `A..=B` (inclusive).
    pub fn parse(s: &str) -> Result<Self> {
        let bad = || {
            WispError::invalid(
                "--frames",
                s,
                "a frame count N, or a range A..B (frames A to B-1) or A..=B (A to B), with A < B",
            )
        };
        let num = |t: &str| t.trim().parse::<u32>().map_err(|_| bad());
        let r = if let Some((a, b)) = s.split_once("..=") {
            let (a, b) = (num(a)?, num(b)?);
            FrameRange {
                first: a,
                end: b.checked_add(1).ok_or_else(bad)?,
            }
        } else if let Some((a, b)) = s.split_once("..") {
            FrameRange {
                first: num(a)?,
                end: num(b)?,
            }
        } else {
            FrameRange { first: 0, end: num(s)? }
        };
        if r.end == 0 || r.first >= r.end {
            return Err(bad());
        }
        Ok(r)
    }
}

/// Extra images for scenes with `[render]`.
#[derive(Clone, Debug, Default)]
pub struct Images {
    pub contact_sheet: bool,
    pub preview: Option<PathBuf>,
}

/// How a run ended.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Every frame of the range ran.
    Done { frames: u32 },
    /// Stopped on request after `frame` frames; a checkpoint was written.
    Stopped { frame: u32, checkpoint: PathBuf },
}

/// One run's inputs beyond its options.
pub struct Run<'a> {
    pub options: RunOptions,
    /// The frames to write (None: the whole run).
    pub range: Option<FrameRange>,
    pub out: PathBuf,
    /// Continue from this checkpoint file, or, given a directory, from its
    /// latest whole checkpoint at or before the range's first frame (see
    /// [`checkpoint::latest_usable`]).
    pub resume: Option<PathBuf>,
    pub timed: bool,
    pub images: Images,
    /// Set to stop cleanly after the current frame.
    pub stop: &'a AtomicBool,
    /// Stop after this many frames of the run (a checkpoint written there, as
    /// for `stop`), when fewer than the run's; None: run to the end.
    pub stop_at: Option<u32>,
    /// Called after every frame with its stats.
    pub on_frame: &'a mut dyn FnMut(&FrameStats),
    /// Messages for the user (stderr in the CLI).
    pub say: &'a mut dyn FnMut(&str),
    /// A farm's simulate task (`--only-checkpoints`): write stats.jsonl and
    /// the checkpoints (frame 0's and every `checkpoint_every`-th, all kept)
    /// and nothing else. The checkpoints record the options with
    /// `checkpoint_every` 0, so the `--resume DIR --frames A..B` runs that
    /// write the frames from them leave no checkpoints of their own.
    pub checkpoints_only: bool,
}

/// The scene as the options make it.
pub fn load(options: &RunOptions) -> Result<Scene> {
    let mut scene = Scene::load_with(&options.scene, &Override::parse_all(&options.set)?)?;
    if let Some(s) = options.seed {
        scene.seed = s;
    }
    if options.no_render {
        scene.render = None;
    }
    scene.frames = options.total_frames;
    Ok(scene)
}

/// The options recorded in the latest whole checkpoint of `dir` at or before
/// `frame`, and that checkpoint (a damaged one is passed over, and `say` told).
pub fn resume_options(
    dir: &Path,
    frame: Option<u32>,
    say: &mut dyn FnMut(&str),
) -> Result<(RunOptions, PathBuf, Meta)> {
    let (path, meta) = checkpoint::latest_usable(dir, frame, say)?;
    let opts: RunOptions = serde_json::from_value(meta.run.clone()).map_err(|e| WispError::Io {
        path: path.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, format!("its run options: {e}")),
    })?;
    Ok((opts, path, meta))
}

/// Refuse to continue from `checkpoint`, taken with the overrides
/// `recorded`, with other overrides `given` (what each sets in the end is
/// compared, so a repeated key counts once, its last value).
pub fn same_overrides(recorded: &[String], given: &[String], checkpoint: &Path) -> Result<()> {
    let (r, g) = (Override::parse_all(recorded)?, Override::parse_all(given)?);
    let (r, g) = (crate::scene::effective(&r), crate::scene::effective(&g));
    let mut differ = Vec::new();
    for (k, v) in &r {
        match g.iter().find(|(x, _)| x == k) {
            Some((_, w)) if w == v => {}
            Some((_, w)) => differ.push(format!("{k}: the checkpoint's {v}, here {w}")),
            None => differ.push(format!("{k}: the checkpoint's {v}, here not set")),
        }
    }
    for (k, w) in &g {
        if !r.iter().any(|(x, _)| x == k) {
            differ.push(format!("{k}: not set in the checkpoint's run, here {w}"));
        }
    }
    if differ.is_empty() {
        return Ok(());
    }
    let list = |s: &[String]| match s.is_empty() {
        true => "none".to_string(),
        false => s.iter().map(|a| format!("--set {a}")).collect::<Vec<_>>().join(" "),
    };
    Err(WispError::invalid(
        "--set",
        list(given),
        &format!(
            "the overrides {} was taken with ({}); they differ in {}; resume with the same --set options, or start the run again",
            checkpoint.display(),
            list(recorded),
            differ.join("; ")
        ),
    ))
}

fn io(p: &Path) -> impl Fn(std::io::Error) -> WispError + '_ {
    move |e| WispError::Io {
        path: p.to_path_buf(),
        source: e,
    }
}

/// Run `sim` (built for `load(&run.options)`) as `run` says.
pub fn run(sim: &mut Simulation, run: Run<'_>) -> Result<Outcome> {
    let opts = &run.options;
    let total = opts.total_frames;
    let range = run.range.unwrap_or(FrameRange { first: 0, end: total });
    if range.end > total {
        return Err(WispError::invalid(
            "--frames",
            format!("{}..{}", range.first, range.end),
            &format!("frames within the run's {total}"),
        ));
    }
    let partial = range.first > 0 || range.end < total;
    if partial && (run.images.contact_sheet || run.images.preview.is_some()) {
        return Err(WispError::invalid(
            "--contact-sheet/--preview",
            "a frame range",
            "a whole run (they gather frames from all of it)",
        ));
    }
    let dir = &run.out;
    match run.checkpoints_only {
        true => writable_dir(dir)?,
        false => prepare_out(dir, opts, sim.scene().render.is_some())?,
    }
    // One run per folder: held until this function returns.
    let _lock = OutputLock::take(dir, run.say)?;
    remove_temporaries(dir);
    // Stats lines of frames before this invocation's first (kept when
    // continuing the same run in the same directory).
    let mut lines: Vec<String> = Vec::new();
    if let Some(from) = &run.resume {
        // A range starts from the latest checkpoint at or before its first
        // frame; a plain resume from the latest of all.
        let before = run.range.map(|r| r.first);
        let path = match from.is_file() {
            true => from.clone(),
            false => checkpoint::latest_usable(from, before, run.say)?.0,
        };
        let recorded: RunOptions = serde_json::from_value(checkpoint::read_meta(&path)?.run).map_err(|e| WispError::Io {
            path: path.clone(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, format!("its run options: {e}")),
        })?;
        same_overrides(&recorded.set, &opts.set, &path)?;
        let meta = checkpoint::restore(&path, sim)?;
        if meta.backend != sim.backend().name() && !(same_results(&meta.backend) && same_results(sim.backend().name()))
        {
            return Err(WispError::invalid(
                "--backend",
                sim.backend().name(),
                &format!(
                    "{}: the backend that wrote the checkpoint (backends differ in the last bits of their floats, so a resumed run would not continue the same bytes)",
                    meta.backend
                ),
            ));
        }
        (run.say)(&format!("wisp: resumed from {} (frame {})", path.display(), meta.frame));
        // Line k of stats.jsonl is frame k: keep the recorded ones this
        // invocation writes.
        let (a, b) = (range.first as usize, range.end as usize);
        lines = meta.stats.into_iter().take(b).skip(a).collect();
    }
    let start = sim.frame();
    if run.range.is_some() && start > range.first {
        return Err(WispError::invalid(
            "--frames",
            range.first,
            &format!("frames from {start}, the checkpoint's frame, on"),
        ));
    }
    sim.set_timed(run.timed);
    let stats_path = dir.join("stats.jsonl");
    let write_stats = |lines: &[String]| -> Result<()> {
        let mut text = String::with_capacity(lines.iter().map(|l| l.len() + 1).sum());
        for l in lines {
            text.push_str(l);
            text.push('\n');
        }
        export::write_atomic(&stats_path, text.as_bytes())
    };
    let n = total;
    let sheet_frames = sheet_frames(n);
    let preview_every = preview_every(n);
    let (mut sheet, mut gif_frames) = (Vec::new(), Vec::new());
    let fingerprint = checkpoint::fingerprint(sim.scene());
    let set_json = match opts.set.is_empty() {
        true => None,
        false => Some(serde_json::to_string(&opts.set).map_err(|e| WispError::invalid("--set", e, "serialisable"))?),
    };
    let recorded = match run.checkpoints_only {
        true => RunOptions {
            checkpoint_every: 0,
            ..opts.clone()
        },
        false => opts.clone(),
    };
    let meta_run = serde_json::to_value(&recorded).map_err(|e| WispError::invalid("run options", e, "serialisable"))?;
    let checkpoint_at = |sim: &mut Simulation, lines: &[String]| -> Result<PathBuf> {
        let f = sim.frame();
        let path = checkpoint::path_for(dir, f);
        let meta = Meta {
            frame: f,
            scene_fingerprint: fingerprint,
            backend: sim.backend().name().to_string(),
            run: meta_run.clone(),
            stats: lines.to_vec(),
        };
        checkpoint::write(&path, sim, &meta)?;
        // Only now that the new one is whole may older ones go (a farm's
        // simulate task keeps all: each is a render task's start).
        if !run.checkpoints_only {
            checkpoint::prune(dir, opts.keep_checkpoints)?;
        }
        Ok(path)
    };
    let volumes = match opts.export.contains(&Export::Vdb) && !run.checkpoints_only {
        true => Some(crate::volume::VolumeExporter::new(sim)?),
        false => None,
    };
    let result = (|| -> Result<Outcome> {
        // The state before frame 0, so that the chunk from frame 0 resumes too.
        if run.checkpoints_only && start == 0 {
            checkpoint_at(sim, &lines)?;
        }
        for f in start..range.end {
            sim.step()?;
            let s = sim.stats()?;
            let writing = f >= range.first;
            if writing {
                let mut line =
                    serde_json::to_string(&s).map_err(|e| WispError::invalid("stats", e, "serialisable"))?;
                // The overrides, on every line (none: the line as without them).
                if let Some(set) = &set_json {
                    line.insert_str(line.len() - 1, &format!(",\"set\":{set}"));
                }
                lines.push(line);
            }
            if writing && !run.checkpoints_only {
                // The whole run's export frames, so a range writes the same files.
                let exported = f % opts.every == 0 || f + 1 == total;
                if let Some(v) = volumes.as_ref().filter(|_| exported) {
                    export::write_atomic(&dir.join(format!("volumes/{f:05}.vdb")), &v.frame_file(sim)?)?;
                }
                if opts.export.contains(&Export::Ply) && exported {
                    // Streamed from the device (or the CPU arrays) in chunks:
                    // host memory does not grow with the marker count.
                    let path = dir.join(format!("markers/{f:05}.ply"));
                    match sim.scene().colored() {
                        // With red, green, blue per vertex (uchar).
                        true => export::write_colored_markers_ply(&path, sim.live_markers() as u64, |chunk| {
                            sim.colored_markers_chunks(chunk)
                        })?,
                        false => export::write_markers_ply(&path, sim.live_markers() as u64, |chunk| {
                            sim.markers_chunks(chunk)
                        })?,
                    }
                    let (c, t, a) = sim.controls()?;
                    export::write_atomic(
                        &dir.join(format!("controls/{f:05}.ply")),
                        &export::controls_ply(&c, &t, &a),
                    )?;
                }
                if let Some(img) = sim.image()? {
                    export::write_atomic(&dir.join(format!("frames/{f:05}.png")), &img.png()?)?;
                    if run.images.contact_sheet && sheet_frames.contains(&f) {
                        sheet.push(img.shrink(2));
                    }
                    if run.images.preview.is_some() && (f % preview_every == 0 || f + 1 == n) {
                        gif_frames.push(img.shrink(2));
                    }
                }
            }
            crate::failpoint::frame_done(f);
            (run.on_frame)(&s);
            let done = f + 1;
            if opts.checkpoint_every > 0 && done % opts.checkpoint_every == 0 && done < total {
                checkpoint_at(sim, &lines)?;
                if writing {
                    write_stats(&lines)?;
                }
            }
            let asked = run.stop_at == Some(done);
            if (asked || run.stop.load(Ordering::Relaxed)) && done < range.end {
                let path = checkpoint_at(sim, &lines)?;
                return Ok(Outcome::Stopped {
                    frame: done,
                    checkpoint: path,
                });
            }
        }
        Ok(Outcome::Done {
            frames: range.end - range.first,
        })
    })();
    // Whatever happened, the stats of the frames that ran stay on disk, whole
    // (after a failure, best effort: the failure is the message, e.g. a
    // checkpoint that did not fit on a full disk).
    match &result {
        Ok(_) => write_stats(&lines)?,
        Err(_) if !lines.is_empty() => {
            let _ = write_stats(&lines);
        }
        Err(_) => {}
    }
    let outcome = result?;
    if let Outcome::Done { .. } = outcome {
        if let Some(sheet) = crate::image::contact_sheet(&sheet, 4) {
            export::write_atomic(&dir.join("contact-sheet.png"), &sheet.png()?)?;
        }
        if let Some(p) = &run.images.preview {
            export::write_atomic(p, &crate::image::gif(&gif_frames, 8)?)?;
        }
    }
    Ok(outcome)
}

/// The frames of an `n`-frame run on its contact sheet: 12 evenly spaced.
pub fn sheet_frames(n: u32) -> Vec<u32> {
    let count = 12.min(n);
    (0..count)
        .map(|k| if count > 1 { k * (n - 1) / (count - 1) } else { 0 })
        .collect()
}

/// Every how many frames the GIF preview takes one (up to 60 of them).
fn preview_every(n: u32) -> u32 {
    n.div_ceil(60).max(1)
}

/// The frames of an `n`-frame run in its GIF preview, in order.
pub fn preview_frames(n: u32) -> Vec<u32> {
    let every = preview_every(n);
    (0..n).filter(|f| f % every == 0 || f + 1 == n).collect()
}

/// The CPU backend and the twin compute the same bits.
fn same_results(backend: &str) -> bool {
    backend == BackendKind::Cpu.name() || backend == BackendKind::Twin.name()
}

/// A run's hold on its output folder: `DIR/.wisp.lock`, locked with flock(2)
/// for as long as the run lives, so a second run into the same folder is
/// refused while the first is alive. The kernel drops the lock of a killed
/// process, so a lock file left behind is taken over (and said); a run that
/// ends removes it.
pub struct OutputLock {
    path: PathBuf,
    #[allow(dead_code)] // held for its lock
    file: std::fs::File,
}

impl OutputLock {
    pub fn take(dir: &Path, say: &mut dyn FnMut(&str)) -> Result<Self> {
        use std::io::{Read, Seek, Write};
        let path = dir.join(".wisp.lock");
        loop {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io(&path))?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::MetadataExt;
                use std::os::unix::io::AsRawFd;
                // SAFETY: flock on a descriptor this function owns.
                if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                    let e = std::io::Error::last_os_error();
                    if e.kind() == std::io::ErrorKind::WouldBlock {
                        let mut holder = String::new();
                        let _ = file.read_to_string(&mut holder);
                        return Err(WispError::Busy {
                            path: dir.to_path_buf(),
                            holder: describe_holder(&holder),
                        });
                    }
                    return Err(io(&path)(e));
                }
                // A run that ended may have removed the file between our open
                // and our lock (and another run made a new one): the lock
                // counts only on the file the path names.
                match (file.metadata(), std::fs::metadata(&path)) {
                    (Ok(a), Ok(b)) if a.ino() == b.ino() && a.dev() == b.dev() => {}
                    _ => continue,
                }
            }
            let mut old = String::new();
            let _ = file.read_to_string(&mut old);
            if !old.trim().is_empty() {
                say(&format!(
                    "wisp: {}: taking over the lock left by {} (no longer running: killed or crashed)",
                    path.display(),
                    describe_holder(&old)
                ));
            }
            let me = format!(
                "pid {}\nhost {}\nstarted {}\n",
                std::process::id(),
                hostname(),
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs())
            );
            file.set_len(0).map_err(io(&path))?;
            file.rewind().map_err(io(&path))?;
            file.write_all(me.as_bytes()).map_err(io(&path))?;
            return Ok(OutputLock { path, file });
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked; the lock goes with the descriptor.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// "process 1234 on host, started 2026-...": from a lock file's lines.
fn describe_holder(text: &str) -> String {
    let field = |k: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()))
            .unwrap_or_else(|| "?".into())
    };
    format!("process {} on {}", field("pid "), field("host "))
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "this machine".into())
}

/// Temporary files (`.NAME.tmp-PID`) a killed run left in `dir` and its
/// output folders: never under a final name, and ours to remove while we
/// hold the folder's lock.
fn remove_temporaries(dir: &Path) {
    for sub in ["", "markers", "controls", "frames", "volumes", "checkpoint"] {
        let d = dir.join(sub);
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            let tmp = name.starts_with('.')
                && name
                    .rsplit_once(".tmp-")
                    .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()));
            if tmp {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// Create `dir` and prove it writable, before any work is done into it.
pub fn writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let probe = dir.join(".wisp-write-probe");
    std::fs::write(&probe, b"").map_err(io(dir))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Create the output directory and its subfolders and prove it writable before any work.
fn prepare_out(dir: &Path, opts: &RunOptions, render: bool) -> Result<()> {
    writable_dir(dir)?;
    let mut subs = Vec::new();
    if opts.export.contains(&Export::Ply) {
        subs.extend(["markers", "controls"]);
    }
    if opts.export.contains(&Export::Vdb) {
        subs.push("volumes");
    }
    if render {
        subs.push("frames");
    }
    for sub in subs {
        let p = dir.join(sub);
        std::fs::create_dir_all(&p).map_err(io(&p))?;
    }
    Ok(())
}
