//! The `wisp` command line. It lives in the library, beside the modules only
//! it uses (the runner, bench, accuracy and view), so they stay crate-private;
//! the binary is one call to [`main`].

use crate::sim::{self, BackendKind, Simulation};
use crate::{export, GpuContext, WispError};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "wisp",
    version,
    about = "Target-driven smoke on the GPU, every stage a WGSL kernel with a CPU twin"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendArg {
    /// A hardware GPU when there is one, else the parallel CPU path.
    Auto,
    /// Every stage a compute kernel on the wgpu adapter (lavapipe counts).
    Gpu,
    /// The parallel CPU path: every core, the twins' results bit for bit.
    Cpu,
    /// The single-threaded CPU twins (the reference).
    Twin,
}

impl BackendArg {
    fn preference(self) -> crate::backend::Preference {
        use crate::backend::Preference as P;
        match self {
            BackendArg::Auto => P::Auto,
            BackendArg::Gpu => P::Gpu,
            BackendArg::Cpu => P::Cpu,
            BackendArg::Twin => P::Twin,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BenchBackend {
    Gpu,
    Cpu,
    Twin,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum AccuracyBackend {
    /// Compute kernels on the wgpu adapter (lavapipe counts).
    Gpu,
    /// The parallel CPU path.
    Cpu,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ExportArg {
    /// DIR/markers/NNNNN.ply and DIR/controls/NNNNN.ply.
    Ply,
    /// DIR/volumes/NNNNN.vdb: OpenVDB grids `density` (and `vel` with `[export] vdb_velocity`).
    Vdb,
}

#[derive(Subcommand)]
enum Command {
    /// List the adapters wgpu finds, the one wisp would use, and the limits and
    /// features that matter to wisp.
    Info,
    /// Run a scene: stats.jsonl (one JSON object per frame), frames, optional
    /// PLY point clouds; checkpoints, resumption and frame ranges.
    Run {
        /// The scene file. With --resume it may be left out (the checkpoint
        /// names it); given, it says where the same scene is now (another
        /// node's mount of it, as a farm's path mapping gives).
        #[arg(required_unless_present = "resume")]
        scene: Option<PathBuf>,
        /// Override a scene key, KEY=VALUE: the key dotted as in the scene
        /// format (control.attraction, emitter[0].markers,
        /// target[1].keyframe[0].position, render.camera_fov), the value TOML
        /// (20, [0,1,0], '"box"'). Repeatable; the last of a key wins. The value
        /// meets every check a file's does; a key the file leaves out may be set.
        /// With --resume, give the overrides the run was started with: a
        /// checkpoint taken with other overrides (or none) is refused.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Frames: N (the first N, default the scene's `frames`), or a range
        /// A..B (frames A to B-1) or A..=B (A to B) of the run, written alone
        /// (started from the latest checkpoint at or before A with --resume,
        /// else simulated from frame 0); ..B (or ..=B) runs (with --resume,
        /// goes on from the latest checkpoint) to frame B and stops there with
        /// a checkpoint, as a signal would, so a later --resume goes on.
        #[arg(long)]
        frames: Option<String>,
        /// Where to run (default auto; with --resume, the backend that wrote
        /// the checkpoint, the only one that continues its bytes).
        #[arg(long, value_enum)]
        backend: Option<BackendArg>,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u32>,
        /// Output directory (default: out/<scene file stem>; with --resume, the resumed directory).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Export formats, comma separated: ply (DIR/markers/NNNNN.ply and
        /// DIR/controls/NNNNN.ply), vdb (DIR/volumes/NNNNN.vdb).
        #[arg(long, value_enum, value_delimiter = ',')]
        export: Vec<ExportArg>,
        /// Export every K-th frame (and the last).
        #[arg(long, default_value_t = 1, requires = "export", value_parser = clap::value_parser!(u32).range(1..))]
        every: u32,
        /// Write DIR/checkpoint/NNNNN.ckpt (the whole simulation state) every K frames.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        checkpoint_every: Option<u32>,
        /// Keep the newest N checkpoints (0: all), deleting older ones once a
        /// newer one is written whole. Default 2 (with --resume, the run's own).
        #[arg(long)]
        keep_checkpoints: Option<u32>,
        /// Continue the run in DIR from its latest checkpoint (the scene and
        /// options are the checkpoint's); the files from there on are those an
        /// uninterrupted run writes.
        #[arg(long, conflicts_with_all = ["seed", "export", "no_render"])]
        resume: Option<PathBuf>,
        /// Leave per-stage times out of stats.jsonl (on a software adapter,
        /// timing waits for the device around every stage).
        #[arg(long)]
        no_timing: bool,
        /// With [render]: also DIR/contact-sheet.png, a grid of evenly spaced frames.
        #[arg(long)]
        contact_sheet: bool,
        /// With [render]: also an animated GIF preview at this path.
        #[arg(long)]
        preview: Option<PathBuf>,
        /// Simulate only: ignore the scene's [render] table.
        #[arg(long, conflicts_with_all = ["contact_sheet", "preview"])]
        no_render: bool,
        /// Write only stats.jsonl and checkpoints (one at frame 0, then every
        /// --checkpoint-every frames, all kept): a farm's simulate task. The
        /// frames, PLY and VDB files come from `wisp run --resume DIR --frames
        /// A..B` runs started at those checkpoints (which write none of
        /// their own).
        #[arg(long, requires = "checkpoint_every", conflicts_with_all = ["resume", "contact_sheet", "preview"])]
        only_checkpoints: bool,
    },
    /// Write a farm job: DIR/job.yaml, an Open Job Description template
    /// (jobtemplate-2023-09) with steps simulate (a task per wedge), render
    /// (a task per wedge and chunk of frames) and assemble; and
    /// DIR/wedges.json, each wedge's overrides and folder. Run it with
    /// `openjd run DIR/job.yaml`, or submit it to a farm (docs/farm.md).
    Farm {
        scene: PathBuf,
        /// The job's output root: job.yaml, wedges.json, and every task's files.
        #[arg(long)]
        out: PathBuf,
        /// Frames per render task.
        #[arg(long, default_value_t = 10)]
        chunk: u32,
        /// A key and the values its wedges take, KEY=V1,V2,... (TOML values,
        /// split at the commas outside brackets and quotes). Repeatable: the
        /// wedges are the cross product of the lists.
        #[arg(long = "wedge", value_name = "KEY=V1,V2,...")]
        wedge: Vec<String>,
        /// Override a scene key in every wedge, KEY=VALUE, as `wisp run --set`
        /// (before the wedge's own).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Where the tasks run (default auto on each node: give one for a farm
        /// of mixed machines, as only the backend that wrote a checkpoint
        /// continues its bytes).
        #[arg(long, value_enum)]
        backend: Option<BackendArg>,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u32>,
        /// Frames of each run (default the scene's `frames`).
        #[arg(long)]
        frames: Option<u32>,
        /// Export formats, as `wisp run --export`.
        #[arg(long, value_enum, value_delimiter = ',')]
        export: Vec<ExportArg>,
        /// Export every K-th frame (and the last).
        #[arg(long, default_value_t = 1, requires = "export", value_parser = clap::value_parser!(u32).range(1..))]
        every: u32,
        /// Leave per-stage times out of stats.jsonl.
        #[arg(long)]
        no_timing: bool,
        /// Simulate only: ignore the scene's [render] table.
        #[arg(long)]
        no_render: bool,
    },
    /// A farm job's last step: gather its tasks' files (DIR/wedges.json:
    /// per wedge the chunks' files, stats.jsonl in frame order, the contact
    /// sheet, the GIF, then DIR/wedge-sheet.png; DIR/ladder.json: the
    /// accuracy report from every task's row).
    Assemble {
        /// The job's output root.
        dir: PathBuf,
    },
    /// Per-stage milliseconds for each backend and marker count, and the GPU/CPU ratio.
    Bench {
        scene: PathBuf,
        /// Override a scene key, KEY=VALUE: the key dotted as in the scene
        /// format (control.attraction, emitter[0].markers,
        /// target[1].keyframe[0].position, render.camera_fov), the value TOML
        /// (20, [0,1,0], '"box"'). Repeatable; the last of a key wins. The value
        /// meets every check a file's does; a key the file leaves out may be set.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Marker counts (the scene's emitters scaled to each, all emitted on frame 0).
        #[arg(long, value_delimiter = ',', default_value = "1e5,1e6,4e6")]
        markers: Vec<String>,
        /// Backends to time: gpu, cpu (parallel), twin (single-threaded reference).
        #[arg(long, value_delimiter = ',', default_value = "gpu,cpu")]
        backend: Vec<BenchBackend>,
        /// Frames run before timing (placement and sampling happen on frame 0).
        #[arg(long, default_value_t = 2)]
        warmup: u32,
        /// Frames timed (per-stage times are their mean).
        #[arg(long, default_value_t = 3)]
        frames: u32,
        /// Also write the figures as JSON: {"adapter", "scene", "warmup",
        /// "frames", "rows": [{"stage", "markers", "backend", "ms"}, ...]},
        /// a "frame" row per marker count and backend.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// What accuracy costs in time: each knob at a ladder of values around the
    /// scene's own, its error against an independent f64 reference and the time
    /// it costs; DIR/accuracy.json, DIR/accuracy.md and DIR/accuracy.png.
    Accuracy {
        scene: PathBuf,
        /// Override a scene key, KEY=VALUE: the key dotted as in the scene
        /// format (control.attraction, emitter[0].markers,
        /// target[1].keyframe[0].position, render.camera_fov), the value TOML
        /// (20, [0,1,0], '"box"'). Repeatable; the last of a key wins. The value
        /// meets every check a file's does; a key the file leaves out may be set.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Knobs to measure (default: every knob the scene uses); `name=v1:v2:v3`
        /// measures those values instead of the knob's ladder.
        #[arg(long, value_delimiter = ',')]
        knobs: Vec<String>,
        /// The scene at a small size and short ladders (a minute or two on lavapipe).
        #[arg(long)]
        quick: bool,
        #[arg(long, value_enum, default_value_t = AccuracyBackend::Gpu)]
        backend: AccuracyBackend,
        /// Output directory.
        #[arg(long, required_unless_present = "farm", conflicts_with = "farm")]
        out: Option<PathBuf>,
        /// Instead of measuring here, write the ladder as a farm job in DIR:
        /// DIR/job.yaml (Open Job Description: a measure task per knob value,
        /// then assemble, which writes the report into DIR) and DIR/ladder.json.
        #[arg(long, value_name = "DIR")]
        farm: Option<PathBuf>,
    },
    /// Without running: the stages the scene runs, each buffer and its size,
    /// bytes per marker, total device memory, and whether the adapter holds it.
    Plan {
        scene: PathBuf,
        /// Override a scene key, KEY=VALUE: the key dotted as in the scene
        /// format (control.attraction, emitter[0].markers,
        /// target[1].keyframe[0].position, render.camera_fov), the value TOML
        /// (20, [0,1,0], '"box"'). Repeatable; the last of a key wins. The value
        /// meets every check a file's does; a key the file leaves out may be set.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// The simulation live in a window, restarted when the scene file or its
    /// meshes are saved. Mouse: left drag orbits, right (or shift) drag pans,
    /// wheel zooms. Keys: space pause, . one frame, r restart, l loop at the
    /// last frame, s save the frame (out/<scene>/snapshots/), c the scene's
    /// camera, Esc quit.
    #[cfg(feature = "view")]
    View {
        scene: PathBuf,
        /// Override a scene key, KEY=VALUE: the key dotted as in the scene
        /// format (control.attraction, emitter[0].markers,
        /// target[1].keyframe[0].position, render.camera_fov), the value TOML
        /// (20, [0,1,0], '"box"'). Repeatable; the last of a key wins. The value
        /// meets every check a file's does; a key the file leaves out may be set.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// auto and gpu: the window's GPU device; cpu: the CPU twin, its frames uploaded.
        #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
        backend: BackendArg,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u32>,
        /// Run N frames, then quit (the scene's frame count becomes N, as with
        /// `wisp run --frames N`; a reload starts the count again).
        #[arg(long)]
        frames: Option<u32>,
        /// On quitting, write the last presented frame here as PNG (with
        /// --frames N: frame N-1, numbered as `wisp run` numbers its PNGs).
        #[arg(long)]
        screenshot: Option<PathBuf>,
    },
}

/// stdout that never panics: a closed pipe (`wisp plan | head -1`) ends the
/// program quietly, a full disk or other write error is reported.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let mut o = std::io::stdout().lock();
        writeln!(o, $($t)*).map_err(stdout_failure)?;
    }};
}

/// stderr that never panics (messages to a closed stderr are dropped).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr().lock(), $($t)*);
    }};
}

/// A failed write to stdout: quiet for a closed pipe (exit 141, as a tool
/// killed by SIGPIPE), an error for anything else.
fn stdout_failure(e: std::io::Error) -> Failure {
    match e.kind() {
        std::io::ErrorKind::BrokenPipe => Failure {
            code: 141,
            message: String::new(),
        },
        _ => Failure {
            code: 1,
            message: format!("writing to standard output: {e}"),
        },
    }
}

/// Which extra images `wisp run` writes for a scene with `[render]`.
struct Images {
    contact_sheet: bool,
    preview: Option<PathBuf>,
    no_render: bool,
}

/// A failure and the exit status it maps to: 2 for what the user can fix
/// (scene, arguments, output directory), 1 for the rest.
struct Failure {
    code: u8,
    message: String,
}

impl From<WispError> for Failure {
    fn from(e: WispError) -> Self {
        let code = match e {
            WispError::Scene { .. }
            | WispError::Override { .. }
            | WispError::Mesh { .. }
            | WispError::InvalidParameter { .. }
            | WispError::Io { .. }
            | WispError::NoAdapter { .. }
            | WispError::NoWindowSystem { .. }
            | WispError::Busy { .. }
            // Asking for more than the machine holds: fewer markers fix it.
            | WispError::TooLarge { .. }
            | WispError::HostMemory { .. }
            | WispError::OutOfMemory { .. } => 2,
            _ => 1,
        };
        Failure {
            code,
            message: e.to_string(),
        }
    }
}

/// Parse the process's arguments and run the `wisp` command they name; what
/// `src/main.rs` does. Errors are printed; the exit code says what kind
/// (see `wisp --help`).
pub fn main() -> ExitCode {
    // Before any thread or instance exists (it may set an environment variable).
    crate::gpu::private_runtime_dir();
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Info => (|| {
            out!("{}", crate::info::report().trim_end());
            Ok(())
        })(),
        Command::Run {
            scene,
            set,
            frames,
            backend,
            seed,
            out,
            export,
            every,
            checkpoint_every,
            keep_checkpoints,
            resume,
            no_timing,
            contact_sheet,
            preview,
            no_render,
            only_checkpoints,
        } => run(RunArgs {
            scene,
            set,
            frames,
            backend,
            seed,
            out,
            export,
            every,
            checkpoint_every,
            keep_checkpoints,
            resume,
            timed: !no_timing,
            images: Images {
                contact_sheet,
                preview,
                no_render,
            },
            only_checkpoints,
        }),
        Command::Farm {
            scene,
            out,
            chunk,
            wedge,
            set,
            backend,
            seed,
            frames,
            export,
            every,
            no_timing,
            no_render,
        } => {
            let mut run_args = Vec::new();
            if let Some(b) = backend {
                run_args.extend(["--backend".to_string(), value_word(b)]);
            }
            if let Some(s) = seed {
                run_args.extend(["--seed".to_string(), s.to_string()]);
            }
            if let Some(f) = frames {
                run_args.extend(["--frames".to_string(), f.to_string()]);
            }
            if !export.is_empty() {
                let e: Vec<String> = export.iter().map(|&e| value_word(e)).collect();
                run_args.extend(["--export".to_string(), e.join(",")]);
                if every != 1 {
                    run_args.extend(["--every".to_string(), every.to_string()]);
                }
            }
            if no_render {
                run_args.push("--no-render".into());
            }
            if no_timing {
                run_args.push("--no-timing".into());
            }
            farm(
                crate::farm::FarmRequest {
                    scene,
                    out,
                    chunk,
                    wedges: Vec::new(),
                    set,
                    run_args,
                    seed,
                    frames,
                    no_render,
                },
                &wedge,
            )
        }
        Command::Assemble { dir } => (|| {
            let mut tell = |m: &str| say!("{m}");
            let wrote = crate::farm::assemble(&dir, &mut tell)?;
            say!("wisp: assembled {} ({} files written)", dir.display(), wrote.len());
            Ok(())
        })(),
        Command::Plan { scene, set } => plan(&scene, &set),
        #[cfg(feature = "view")]
        Command::View {
            scene,
            set,
            backend,
            seed,
            frames,
            screenshot,
        } => view(scene, &set, backend, seed, frames, screenshot),
        Command::Bench {
            scene,
            set,
            markers,
            backend,
            warmup,
            frames,
            json,
        } => bench(&scene, &set, &markers, &backend, warmup, frames, json),
        Command::Accuracy {
            scene,
            set,
            knobs,
            quick,
            backend,
            out,
            farm,
        } => match farm {
            Some(dir) => accuracy_farm(&scene, &set, &knobs, quick, backend, &dir),
            None => accuracy(
                &scene,
                &set,
                &knobs,
                quick,
                backend,
                out.as_deref().unwrap_or(Path::new(".")),
            ),
        },
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            if !f.message.is_empty() {
                say!("wisp: {}", f.message);
            }
            ExitCode::from(f.code)
        }
    }
}

/// `--set`'s arguments, each checked for its KEY=VALUE form (the values are
/// checked when the scene is read).
fn overrides(set: &[String]) -> Result<Vec<crate::scene::Override>, Failure> {
    Ok(crate::scene::Override::parse_all(set)?)
}

fn load(path: &Path, seed: Option<u32>, set: &[String]) -> Result<crate::scene::Scene, Failure> {
    let mut scene = crate::scene::Scene::load_with(path, &overrides(set)?)?;
    if let Some(s) = seed {
        scene.seed = s;
    }
    // What each mesh target's file held (holes, repairs), so a surprise shows.
    for (i, t) in scene.targets.iter().enumerate() {
        if let Some(m) = &t.loaded {
            let kf = match m.keyframes.len() {
                0 => String::new(),
                k => format!("; {k} vertex keyframes (deforming: tetrahedral embedding)"),
            };
            say!("wisp: target[{i}] {}: {}{kf}", m.mesh.path.display(), m.mesh.report);
        }
    }
    for (i, e) in scene.emitters.iter().enumerate() {
        if let Some(m) = &e.loaded {
            let kf = match m.keyframes.len() {
                0 => String::new(),
                k => format!("; {k} vertex keyframes"),
            };
            say!("wisp: emitter[{i}] {}: {}{kf}", m.mesh.path.display(), m.mesh.report);
        }
    }
    for (i, c) in scene.colliders.iter().enumerate() {
        if let Some(m) = &c.loaded {
            let kf = match m.mesh.keyframes.len() {
                0 => String::new(),
                k => format!("; {k} vertex keyframes"),
            };
            say!(
                "wisp: collider[{i}] {}: {}{kf}",
                m.mesh.mesh.path.display(),
                m.mesh.mesh.report
            );
        }
    }
    Ok(scene)
}

/// A simulation on the requested backend; says which and why on stderr.
fn make_sim(scene: &crate::scene::Scene, backend: BackendArg) -> Result<Simulation, Failure> {
    let c = crate::backend::choose(backend.preference())?;
    let sim = match (&c.ctx, c.kind) {
        (Some(ctx), _) => Simulation::gpu(scene, ctx)?,
        (None, BackendKind::Twin) => Simulation::twin(scene)?,
        (None, _) => Simulation::cpu(scene)?,
    };
    say!("wisp: running on {}: {}", backend_words(c.kind), c.reason);
    Ok(sim)
}

/// A clap value as the command line spells it (`cpu`, `ply`).
fn value_word<V: ValueEnum>(v: V) -> String {
    v.to_possible_value()
        .map(|p| p.get_name().to_string())
        .unwrap_or_default()
}

/// `wisp farm`: every wedge's scene checked, then job.yaml and wedges.json.
fn farm(mut req: crate::farm::FarmRequest, wedges: &[String]) -> Result<(), Failure> {
    overrides(&req.set)?;
    req.wedges = wedges
        .iter()
        .map(|w| crate::farm::Wedge::parse(w))
        .collect::<crate::Result<_>>()?;
    let m = crate::farm::write_job(&req)?;
    let dir = shell_word(&req.out);
    say!(
        "wisp: {}/job.yaml: {} wedges x {} chunks of {} frames ({} tasks); wedges in {}/wedges.json",
        req.out.display(),
        m.wedges.len(),
        m.chunks.len(),
        m.chunk,
        m.wedges.len() * (m.chunks.len() + 1) + 1,
        req.out.display()
    );
    say!("wisp: run it here with `openjd run {dir}/job.yaml -p file://{dir}/params.json`, or see docs/farm.md for a farm");
    Ok(())
}

/// `wisp accuracy --farm DIR`: the ladder as a job, a task per knob value.
fn accuracy_farm(
    path: &Path,
    set: &[String],
    knobs: &[String],
    quick: bool,
    backend: AccuracyBackend,
    dir: &Path,
) -> Result<(), Failure> {
    use crate::accuracy::{Options, Request};
    let scene = load(path, None, set)?;
    let opts = Options {
        knobs: knobs
            .iter()
            .filter(|k| !k.trim().is_empty())
            .map(|k| Request::parse(k))
            .collect(),
        quick,
    };
    let (values, skipped) = crate::accuracy::ladder(&scene, &opts)?;
    if values.is_empty() {
        return Err(WispError::invalid("--knobs", knobs.join(","), "at least one knob value the scene takes").into());
    }
    let mut args = vec!["--backend".to_string(), value_word(backend)];
    if quick {
        args.push("--quick".into());
    }
    for s in set {
        args.extend(["--set".to_string(), s.clone()]);
    }
    let ladder = crate::farm::Ladder {
        wisp_accuracy_farm: crate::farm::MANIFEST_VERSION,
        scene: path.display().to_string(),
        args,
        tasks: values
            .into_iter()
            .enumerate()
            .map(|(i, (knob, value))| crate::farm::LadderTask {
                index: i as u32,
                knob,
                value,
                out: format!("tasks/{i}"),
            })
            .collect(),
        skipped,
    };
    crate::farm::write_accuracy_job(dir, path, &ladder)?;
    say!(
        "wisp: {}/job.yaml: {} measure tasks, then assemble (the report in {}); run it with `openjd run {d}/job.yaml -p file://{d}/params.json`",
        dir.display(),
        ladder.tasks.len(),
        dir.display(),
        d = shell_word(dir)
    );
    Ok(())
}

/// `p` as one shell word: as it is when that is safe, else in single quotes.
fn shell_word(p: &Path) -> String {
    let s = p.to_string_lossy();
    let plain = !s.is_empty()
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,@%".contains(&b));
    match plain {
        true => s.into_owned(),
        false => format!("'{}'", s.replace('\'', "'\\''")),
    }
}

fn backend_words(k: BackendKind) -> &'static str {
    match k {
        BackendKind::Gpu => "the GPU",
        BackendKind::Cpu => "the CPU (parallel)",
        BackendKind::Twin => "the CPU twin",
    }
}

/// `wisp run`'s arguments.
struct RunArgs {
    scene: Option<PathBuf>,
    set: Vec<String>,
    frames: Option<String>,
    backend: Option<BackendArg>,
    seed: Option<u32>,
    out: Option<PathBuf>,
    export: Vec<ExportArg>,
    every: u32,
    checkpoint_every: Option<u32>,
    keep_checkpoints: Option<u32>,
    resume: Option<PathBuf>,
    timed: bool,
    images: Images,
    only_checkpoints: bool,
}

/// SIGINT and SIGTERM ask the run to stop after the current frame (a second
/// one stops at once); the signal's number is kept for the exit status.
fn install_stop() -> std::sync::Arc<std::sync::atomic::AtomicUsize> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let caught = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM] {
        let _ = signal_hook::flag::register_usize(sig, caught.clone(), sig as usize);
        let term = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let _ = signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, term.clone());
        let _ = signal_hook::flag::register(sig, term);
    }
    caught
}

fn run(a: RunArgs) -> Result<(), Failure> {
    use crate::runner::{self, FrameRange, RunOptions};
    // Malformed overrides are refused before anything else happens.
    overrides(&a.set)?;
    // `..B` (or `..=B`): run (with --resume, go on) to frame B, then stop
    // with a checkpoint as a signal would, so that a later --resume goes on.
    let open_start = a.frames.as_deref().is_some_and(|f| f.trim_start().starts_with(".."));
    let stop_at = match a.frames.as_deref() {
        Some(f) if open_start => Some(FrameRange::parse(&format!("0{}", f.trim_start()))?.end),
        _ => None,
    };
    let range_arg = match open_start {
        true => None,
        false => a.frames.as_deref().map(FrameRange::parse).transpose()?,
    };
    let mut resume_file = None;
    let mut resume_backend: Option<String> = None;
    let mut backend = a.backend;
    // The options: the checkpoint's when resuming, else the command line's.
    let (mut options, out_default) = match &a.resume {
        Some(dir) => {
            let first = range_arg.map(|r| r.first);
            let mut tell = |m: &str| say!("{m}");
            let (opts, path, meta) = runner::resume_options(dir, first, &mut tell)?;
            runner::same_overrides(&opts.set, &a.set, &path)?;
            say!(
                "wisp: {} holds frame {} of {}",
                path.display(),
                meta.frame,
                opts.scene.display()
            );
            if let Some(b) = stop_at.filter(|&b| b <= meta.frame) {
                return Err(WispError::invalid(
                    "--frames",
                    format!("..{b}"),
                    &format!("an end after frame {}, where the checkpoint is", meta.frame),
                )
                .into());
            }
            // The backend that wrote it, unless told: only it continues the same bytes.
            if backend.is_none() {
                backend = Some(match meta.backend.as_str() {
                    "gpu" => BackendArg::Gpu,
                    "twin" => BackendArg::Twin,
                    _ => BackendArg::Cpu,
                });
                resume_backend = Some(meta.backend.clone());
            }
            resume_file = Some(path);
            let mut opts = opts;
            // The same scene where it is now (the checkpoint's fingerprint
            // still has to match it).
            if let Some(p) = &a.scene {
                opts.scene = std::fs::canonicalize(p).unwrap_or(p.clone());
            }
            (opts, dir.clone())
        }
        None => {
            let path = a.scene.clone().expect("clap requires a scene without --resume");
            let abs = std::fs::canonicalize(&path).unwrap_or(path.clone());
            let opts = RunOptions {
                scene: abs,
                set: a.set.clone(),
                seed: a.seed,
                no_render: a.images.no_render,
                export: a
                    .export
                    .iter()
                    .map(|e| match e {
                        ExportArg::Ply => runner::Export::Ply,
                        ExportArg::Vdb => runner::Export::Vdb,
                    })
                    .collect(),
                every: a.every,
                checkpoint_every: 0,
                total_frames: 0,
                keep_checkpoints: runner::DEFAULT_KEEP_CHECKPOINTS,
                no_timing: !a.timed,
            };
            let out = PathBuf::from("out").join(path.file_stem().unwrap_or_default());
            (opts, out)
        }
    };
    if let Some(k) = a.checkpoint_every {
        options.checkpoint_every = k;
    }
    if let Some(k) = a.keep_checkpoints {
        options.keep_checkpoints = k;
    }
    if !a.timed {
        options.no_timing = true;
    }
    // Messages name the scene as the user spelled it; checkpoints record it absolute.
    let shown = a.scene.clone().unwrap_or_else(|| options.scene.clone());
    let mut scene = load(&shown, options.seed, &options.set)?;
    if options.no_render {
        scene.render = None;
    }
    if options.total_frames == 0 {
        options.total_frames = scene.frames;
    }
    // A plain count N shortens (or lengthens) the run; a range picks frames of it.
    let range = match range_arg {
        Some(r) if r.first == 0 && a.frames.as_deref().is_some_and(|f| !f.contains("..")) => {
            options.total_frames = r.end;
            None
        }
        other => other,
    };
    scene.frames = options.total_frames;
    let path = options.scene.clone();
    if (a.images.contact_sheet || a.images.preview.is_some()) && scene.render.is_none() {
        return Err(WispError::invalid(
            "--contact-sheet/--preview",
            path.display(),
            "a scene with a [render] table",
        )
        .into());
    }
    if let Some(p) = &a.images.preview {
        let parent = p
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| {
            Failure::from(WispError::Io {
                path: parent.to_path_buf(),
                source: e,
            })
        })?;
    }
    let dir = a.out.clone().unwrap_or(out_default);
    let mut sim = match (make_sim(&scene, backend.unwrap_or(BackendArg::Auto)), &resume_backend) {
        (Err(f), Some(b)) => {
            return Err(Failure {
                code: f.code,
                message: format!(
                    "{}: the checkpoint was written by the {b} backend, and only it continues the run's bytes ({}); to start over elsewhere, run the scene again with --backend cpu",
                    resume_file.as_deref().unwrap_or(Path::new("?")).display(),
                    f.message
                ),
            })
        }
        (r, _) => r?,
    };
    let caught = install_stop();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let planned = range.map_or(options.total_frames, |r| r.end - r.first);
    let bar = indicatif::ProgressBar::new(planned as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} frame {pos}/{len} [{bar:30}] {per_sec} eta {eta} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let first_written = range.map_or(0, |r| r.first);
    let mut on_frame = |s: &crate::sim::FrameStats| {
        if s.frame >= first_written {
            bar.set_message(format!("inside {:.3} energy {:.3}", s.inside_fraction, s.energy));
            bar.inc(1);
        }
        if caught.load(std::sync::atomic::Ordering::Relaxed) != 0 {
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    };
    let mut tell = |m: &str| say!("{m}");
    let timed = !options.no_timing;
    let result = runner::run(
        &mut sim,
        runner::Run {
            options,
            range,
            out: dir.clone(),
            resume: resume_file.clone(),
            timed,
            images: runner::Images {
                contact_sheet: a.images.contact_sheet,
                preview: a.images.preview.clone(),
            },
            stop: &stop,
            stop_at,
            on_frame: &mut on_frame,
            say: &mut tell,
            checkpoints_only: a.only_checkpoints,
        },
    );
    bar.finish_and_clear();
    let stats_path = dir.join("stats.jsonl");
    match result? {
        runner::Outcome::Done { frames } => {
            say!(
                "wisp: {frames} frames on {}; stats in {}",
                backend_words(sim.backend()),
                stats_path.display()
            );
            Ok(())
        }
        runner::Outcome::Stopped { frame, checkpoint } if caught.load(std::sync::atomic::Ordering::Relaxed) == 0 => {
            say!(
                "wisp: stopped after frame {} as asked (--frames ..{frame}); {} holds the state: go on with `wisp run --resume {}`",
                frame.saturating_sub(1),
                checkpoint.display(),
                shell_word(&dir)
            );
            Ok(())
        }
        runner::Outcome::Stopped { frame, checkpoint } => {
            let sig = caught.load(std::sync::atomic::Ordering::Relaxed);
            Err(Failure {
                code: (128 + sig.clamp(1, 64)) as u8,
                message: format!(
                    "stopped by signal {sig} after frame {}; the files of frames so far are whole, and {} holds the state: continue with `wisp run --resume {}`",
                    frame.saturating_sub(1),
                    checkpoint.display(),
                    shell_word(&dir)
                ),
            })
        }
    }
}

#[cfg(feature = "view")]
fn view(
    path: PathBuf,
    set: &[String],
    backend: BackendArg,
    seed: Option<u32>,
    frames: Option<u32>,
    screenshot: Option<PathBuf>,
) -> Result<(), Failure> {
    let opts = crate::view::ViewOptions {
        snapshot_dir: PathBuf::from("out")
            .join(path.file_stem().unwrap_or_default())
            .join("snapshots"),
        scene_path: path,
        set: overrides(set)?,
        // The CPU backend and the twin compute the same bits; the window shows either.
        cpu: matches!(backend, BackendArg::Cpu | BackendArg::Twin),
        auto: backend == BackendArg::Auto,
        seed,
        frames,
        screenshot,
    };
    let scene = opts.prepare(load(&opts.scene_path, seed, set)?)?;
    Ok(crate::view::run(opts, scene)?)
}

fn plan(path: &Path, set: &[String]) -> Result<(), Failure> {
    use crate::sim::memory;
    let scene = load(path, None, set)?;
    let grid = scene.grid();
    out!(
        "scene {} ({}): {} frames, {} markers, {} control particles, grid {}x{}x{} cells of {:.4}",
        path.display(),
        if scene.name.is_empty() { "unnamed" } else { &scene.name },
        scene.frames,
        scene.total_markers(),
        scene.control.count,
        grid.dims.x,
        grid.dims.y,
        grid.dims.z,
        grid.cell
    );
    if !set.is_empty() {
        let shown: Vec<String> = set
            .iter()
            .map(|a| format!("--set {}", shell_word(Path::new(a))))
            .collect();
        out!("overrides (in order, the last of a key winning): {}", shown.join(" "));
    }
    for (k, f) in scene.collider_cover() {
        if f > 0.25 {
            out!(
                "warning: colliders cover {:.0}% of target[{k}] at its first frame: the smoke cannot fill that part of the shape while they are there",
                f * 100.0
            );
        }
    }
    out!("stages, in frame order (module; kernels under wgsl/; when):");
    for s in sim::schedule(&scene) {
        out!("  {:<17} {}", s.name, s.module);
        out!("  {:<17}   kernels: {}", "", s.kernels.join(", "));
        out!("  {:<17}   when: {}", "", s.when);
    }
    let m = scene.total_markers();
    // The CPU paths: what each holds per marker, checked before it allocates.
    let budget = crate::host::budget();
    for (name, parallel) in [("cpu (parallel)", true), ("twin", false)] {
        let list = memory::host(&scene, parallel);
        let per = memory::per_marker(&list);
        let fits = match &budget {
            Some(b) => format!(
                "; host memory: {}; largest marker count: {}",
                b.source,
                memory::largest(b.bytes, 0, per).min(crate::scene::MAX_MARKERS)
            ),
            None => String::new(),
        };
        out!(
            "host memory on --backend {name}: {} ({m} markers x {per:.2} bytes){fits}",
            human(memory::bytes_for(&list, m))
        );
    }
    let state: u64 = sim::state::sections(&scene).iter().map(|s| s.bytes).sum();
    out!(
        "a checkpoint: {} of state, plus the stats lines so far (about 1 KiB a frame); --keep-checkpoints (default {}) bounds how many stay on disk",
        human(state),
        crate::runner::DEFAULT_KEEP_CHECKPOINTS
    );
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            out!("no GPU adapter ({e}): --backend auto runs the parallel CPU path");
            return Ok(());
        }
    };
    let list = memory::device(&scene);
    let per_marker = memory::per_marker(&list);
    let (budget, source, _) = memory::device_budget(&ctx);
    // Build the scene itself when its marker buffers fit the budget; else a
    // small version of it, which allocates the same buffers that do not grow
    // with the marker count.
    let probe_markers = if memory::bytes_for(&list, m) <= budget {
        m
    } else {
        m.min(1 << 16)
    };
    let probe = if probe_markers == m {
        scene.clone()
    } else {
        crate::bench::scaled(&scene, probe_markers)
    };
    let before = ctx.allocations().len();
    let built = Simulation::gpu(&probe, &ctx);
    let allocs = ctx.allocations()[before..].to_vec();
    let grows = |l: &str| list.iter().any(|b| b.label == l);
    let mut merged: Vec<(String, u64, u32)> = Vec::new();
    for (l, b) in &allocs {
        match merged.iter_mut().find(|(n, _, _)| n == l) {
            Some(e) => {
                e.1 += b;
                e.2 += 1;
            }
            None => merged.push((l.clone(), *b, 1)),
        }
    }
    match probe_markers == m {
        true => out!("device buffers on {} ({:?}):", ctx.info.name, ctx.info.backend),
        false => out!(
            "device buffers on {} ({:?}), measured on a {probe_markers}-marker version of the scene \
             (marker-sized buffers, marked *, scale with the count):",
            ctx.info.name,
            ctx.info.backend
        ),
    }
    for (l, b, k) in &merged {
        let each = if *k > 1 {
            format!(" ({k} buffers)")
        } else {
            String::new()
        };
        let mark = if grows(l) { "*" } else { " " };
        out!("  {mark} {:<32} {:>12}{each}", l, human(*b));
    }
    let fixed: u64 = allocs.iter().filter(|(l, _)| !grows(l)).map(|(_, b)| b).sum();
    out!("bytes per marker: {per_marker:.2} (* above: every device buffer that grows with the marker count)");
    for b in &list {
        out!("  {:<26} {:>8.4}  {}", b.label, b.bytes, b.what);
    }
    let need = fixed + memory::bytes_for(&list, m);
    out!(
        "total device memory: {} ({} markers x {per_marker:.2} bytes + {} that does not grow)",
        human(need),
        m,
        human(fixed)
    );
    let room = memory::largest(budget, fixed, per_marker);
    let largest = room.min(crate::scene::MAX_MARKERS);
    out!("device memory: {source}");
    out!(
        "largest marker count for this scene on this adapter: {largest}{}",
        match room > largest {
            true => format!(" (the scene format's maximum, 2^28; the memory would hold {room})"),
            false => String::new(),
        }
    );
    let limits = ctx.limits();
    let pieces = crate::Layout::new(&ctx, m).ok().map(|l| {
        let g = l.geometry("markers.pos", 16);
        g.map(|g| (g.n_pieces(), g.n_buffers())).unwrap_or((0, 0))
    });
    let biggest = merged
        .iter()
        .filter(|(l, _, _)| !grows(l))
        .map(|(_, b, k)| b / *k as u64)
        .max();
    out!(
        "adapter limits: buffers of at most {}, storage bindings of at most {}; marker-sized buffers are \
         cut into pieces of one binding at most{}",
        human(limits.max_buffer_size),
        human(limits.max_storage_buffer_binding_size),
        match pieces {
            Some((p, b)) => format!(" (markers.pos: {p} piece(s) in {b} buffer(s))"),
            None => String::new(),
        }
    );
    let fits = built.is_ok() && m <= largest && biggest.unwrap_or(0) <= limits.max_buffer_size;
    out!("{} markers: {}", m, if fits { "fits" } else { "does NOT fit" });
    if let Err(e) = built {
        out!("building on this adapter failed: {e}");
    }
    Ok(())
}

fn human(b: u64) -> String {
    crate::host::human(b)
}

fn bench(
    path: &Path,
    set: &[String],
    markers: &[String],
    backends: &[BenchBackend],
    warmup: u32,
    frames: u32,
    json: Option<PathBuf>,
) -> Result<(), Failure> {
    let scene = load(path, None, set)?;
    let mut counts = Vec::new();
    for m in markers {
        let v: f64 = m
            .trim()
            .parse()
            .map_err(|_| Failure::from(WispError::invalid("--markers", m, "whole numbers like 1e5,1e6,4e6")))?;
        if !(v >= 1.0 && v <= crate::scene::MAX_MARKERS as f64) {
            return Err(WispError::invalid("--markers", m, "1 to 2^28 markers").into());
        }
        if v.fract() != 0.0 {
            return Err(WispError::invalid("--markers", m, "a whole number of markers (like 1e5 or 250000)").into());
        }
        counts.push(v as u64);
    }
    if frames == 0 {
        return Err(WispError::invalid("--frames", 0, "at least 1").into());
    }
    let kinds: Vec<BackendKind> = backends
        .iter()
        .map(|b| match b {
            BenchBackend::Gpu => BackendKind::Gpu,
            BenchBackend::Cpu => BackendKind::Cpu,
            BenchBackend::Twin => BackendKind::Twin,
        })
        .collect();
    let ctx = if kinds.contains(&BackendKind::Gpu) {
        Some(GpuContext::headless()?)
    } else {
        None
    };
    let report = crate::bench::run(&scene, &counts, &kinds, ctx.as_ref(), warmup, frames, || {
        use std::io::Write as _;
        let _ = write!(std::io::stderr(), ".");
    })?;
    say!();
    out!("adapter: {}", report.adapter);
    for (b, clock) in &report.clocks {
        out!("{b}: {clock}");
    }
    out!(
        "scene {}: warm-up {warmup} frames, mean of {frames} timed frames",
        path.display()
    );
    let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
    let mut head = format!("{:<26} {:>10}", "stage", "markers");
    for n in &names {
        head += &format!(" {:>11}", format!("{n} ms"));
    }
    for n in names.iter().skip(1) {
        head += &format!(" {:>10}", format!("{n}/{}", names[0]));
    }
    head += &format!(" {:>11}", "ns/marker");
    out!("{head}");
    for &m in &counts {
        let mut stages: Vec<&str> = Vec::new();
        for r in report.rows.iter().filter(|r| r.markers == m) {
            if !stages.contains(&r.stage.as_str()) {
                stages.push(&r.stage);
            }
        }
        // "frame" last.
        stages.sort_by_key(|s| *s == "frame");
        for st in stages {
            let get = |n: &str| {
                report
                    .rows
                    .iter()
                    .find(|r| r.markers == m && r.stage == st && r.backend == n)
            };
            let warm_only = names.iter().filter_map(|n| get(n)).any(|r| r.warm_only);
            let ms: Vec<f64> = names.iter().map(|n| get(n).map_or(f64::NAN, |r| r.ms)).collect();
            let label = match (st, warm_only) {
                ("frame", _) => "frame (per-frame stages)".to_string(),
                (s, true) => format!("{s} (frame 0)"),
                (s, false) => s.to_string(),
            };
            let mut line = format!("{label:<26} {m:>10}");
            for v in &ms {
                line += &format!(" {v:>11.3}");
            }
            for v in ms.iter().skip(1) {
                line += &format!(" {:>10.2}", v / ms[0]);
            }
            line += &format!(" {:>11.1}", ms[0] * 1e6 / m as f64);
            out!("{line}");
        }
    }
    out!("  (stages marked frame 0 ran only in warm-up: their figure is that frame, left out of the frame total; ns/marker: the first backend's)");
    if let Some(p) = json {
        // The scene as the user named it.
        let report = crate::bench::Report {
            scene: path.display().to_string(),
            ..report
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure {
            code: 1,
            message: e.to_string(),
        })?;
        export::write_atomic(&p, text.as_bytes())?;
        say!("wisp: figures in {}", p.display());
    }
    Ok(())
}

fn accuracy(
    path: &Path,
    set: &[String],
    knobs: &[String],
    quick: bool,
    backend: AccuracyBackend,
    out: &Path,
) -> Result<(), Failure> {
    use crate::accuracy::{self, Backend, Options, Request};
    let scene = load(path, None, set)?;
    crate::runner::writable_dir(out)?;
    let opts = Options {
        knobs: knobs
            .iter()
            .filter(|k| !k.trim().is_empty())
            .map(|k| Request::parse(k))
            .collect(),
        quick,
    };
    let be = match backend {
        AccuracyBackend::Gpu => Backend::Gpu(GpuContext::headless()?),
        AccuracyBackend::Cpu => Backend::Cpu,
    };
    say!("wisp: accuracy of {} on {}", path.display(), be.adapter());
    let bar = indicatif::ProgressBar::new(0).with_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {elapsed_precise} {msg}")
            .expect("a valid template"),
    );
    let report = accuracy::run(&scene, &opts, &be, &bar)?;
    bar.finish_and_clear();
    let write = |name: &str, bytes: &[u8]| -> Result<(), Failure> {
        export::write_atomic(&out.join(name), bytes)?;
        Ok(())
    };
    write("accuracy.json", report.json().as_bytes())?;
    write("accuracy.md", report.markdown().as_bytes())?;
    write("accuracy.png", &accuracy::plot::draw(&report)?.png()?)?;
    for k in report.knobs() {
        let rows = report.rows_of(k);
        let line: Vec<String> = rows
            .iter()
            .map(|r| {
                let v = if r.scene_value {
                    format!("[{}]", r.value)
                } else {
                    r.value.clone()
                };
                format!(
                    "{v}: {} ({} ms)",
                    accuracy::report::num(r.error),
                    accuracy::report::num(r.stage_ms)
                )
            })
            .collect();
        out!("{k:<18} {}", line.join(", "));
    }
    say!("wisp: accuracy.json, accuracy.md and accuracy.png in {}", out.display());
    Ok(())
}
