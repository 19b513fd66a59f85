//! The `wisp` command line: a thin user of the library.

use clap::{Parser, Subcommand, ValueEnum};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wisp::sim::{self, BackendKind, Simulation};
use wisp::{export, GpuContext, WispError};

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
    fn preference(self) -> wisp::backend::Preference {
        use wisp::backend::Preference as P;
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
    Ply,
}

#[derive(Subcommand)]
enum Command {
    /// List the adapters wgpu finds, the one wisp would use, and the limits and
    /// features that matter to wisp.
    Info,
    /// Run a scene: stats.jsonl (one JSON object per frame) and optional PLY point clouds.
    Run {
        scene: PathBuf,
        /// Frames to run (default: the scene's `frames`).
        #[arg(long)]
        frames: Option<u32>,
        #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
        backend: BackendArg,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u32>,
        /// Output directory (default: out/<scene file stem>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write DIR/markers/NNNNN.ply and DIR/controls/NNNNN.ply.
        #[arg(long, value_enum)]
        export: Option<ExportArg>,
        /// Export every K-th frame (and the last).
        #[arg(long, default_value_t = 1, requires = "export", value_parser = clap::value_parser!(u32).range(1..))]
        every: u32,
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
    },
    /// Per-stage milliseconds for each backend and marker count, and the GPU/CPU ratio.
    Bench {
        scene: PathBuf,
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
        /// Also write the figures as JSON: {"adapter", "rows": [{"stage", "markers", "backend", "ms"}]}.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// What accuracy costs in time: each knob at a ladder of values around the
    /// scene's own, its error against an independent f64 reference and the time
    /// it costs; DIR/accuracy.json, DIR/accuracy.md and DIR/accuracy.png.
    Accuracy {
        scene: PathBuf,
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
        #[arg(long)]
        out: PathBuf,
    },
    /// Without running: the stages the scene runs, each buffer and its size,
    /// bytes per marker, total device memory, and whether the adapter holds it.
    Plan { scene: PathBuf },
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
            | WispError::Mesh { .. }
            | WispError::InvalidParameter { .. }
            | WispError::Io { .. }
            | WispError::NoAdapter { .. } => 2,
            _ => 1,
        };
        Failure {
            code,
            message: e.to_string(),
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Info => (|| {
            out!("{}", wisp::info::report().trim_end());
            Ok(())
        })(),
        Command::Run {
            scene,
            frames,
            backend,
            seed,
            out,
            export,
            every,
            no_timing,
            contact_sheet,
            preview,
            no_render,
        } => run(
            &scene,
            frames,
            backend,
            seed,
            out,
            export,
            every,
            !no_timing,
            Images {
                contact_sheet,
                preview,
                no_render,
            },
        ),
        Command::Plan { scene } => plan(&scene),
        Command::Bench {
            scene,
            markers,
            backend,
            warmup,
            frames,
            json,
        } => bench(&scene, &markers, &backend, warmup, frames, json),
        Command::Accuracy {
            scene,
            knobs,
            quick,
            backend,
            out,
        } => accuracy(&scene, &knobs, quick, backend, &out),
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

fn load(path: &Path, seed: Option<u32>) -> Result<wisp::scene::Scene, Failure> {
    let mut scene = wisp::scene::Scene::load(path)?;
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
    Ok(scene)
}

/// A simulation on the requested backend; says which and why on stderr.
fn make_sim(scene: &wisp::scene::Scene, backend: BackendArg) -> Result<Simulation, Failure> {
    let c = wisp::backend::choose(backend.preference())?;
    let sim = match (&c.ctx, c.kind) {
        (Some(ctx), _) => Simulation::gpu(scene, ctx)?,
        (None, BackendKind::Twin) => Simulation::twin(scene)?,
        (None, _) => Simulation::cpu(scene)?,
    };
    say!("wisp: running on {}: {}", backend_words(c.kind), c.reason);
    Ok(sim)
}

fn backend_words(k: BackendKind) -> &'static str {
    match k {
        BackendKind::Gpu => "the GPU",
        BackendKind::Cpu => "the CPU (parallel)",
        BackendKind::Twin => "the CPU twin",
    }
}

/// Create the output directory and prove it writable before any work.
fn prepare_out(dir: &Path, export: bool) -> Result<(), Failure> {
    let io = |p: &Path, e: std::io::Error| {
        Failure::from(WispError::Io {
            path: p.to_path_buf(),
            source: e,
        })
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let probe = dir.join(".wisp-write-probe");
    std::fs::write(&probe, b"").map_err(|e| io(dir, e))?;
    let _ = std::fs::remove_file(&probe);
    if export {
        for sub in ["markers", "controls"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| io(&dir.join(sub), e))?;
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run(
    path: &Path,
    frames: Option<u32>,
    backend: BackendArg,
    seed: Option<u32>,
    out: Option<PathBuf>,
    export_fmt: Option<ExportArg>,
    every: u32,
    timed: bool,
    images: Images,
) -> Result<(), Failure> {
    let mut scene = load(path, seed)?;
    if images.no_render {
        scene.render = None;
    }
    if (images.contact_sheet || images.preview.is_some()) && scene.render.is_none() {
        return Err(WispError::invalid(
            "--contact-sheet/--preview",
            path.display(),
            "a scene with a [render] table",
        )
        .into());
    }
    if let Some(f) = frames {
        if f == 0 {
            return Err(WispError::invalid("--frames", f, "at least 1").into());
        }
        scene.frames = f;
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join(path.file_stem().unwrap_or_default()));
    prepare_out(&dir, export_fmt.is_some())?;
    if scene.render.is_some() {
        let f = dir.join("frames");
        std::fs::create_dir_all(&f).map_err(|e| {
            Failure::from(WispError::Io {
                path: f.clone(),
                source: e,
            })
        })?;
    }
    if let Some(p) = &images.preview {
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
    // Evenly spaced frames for the contact sheet (12), and up to 60 for the preview.
    let n = scene.frames;
    let count = 12.min(n);
    let sheet_frames: Vec<u32> = (0..count)
        .map(|k| if count > 1 { k * (n - 1) / (count - 1) } else { 0 })
        .collect();
    let preview_every = n.div_ceil(60).max(1);
    let mut sheet = Vec::new();
    let mut gif_frames = Vec::new();
    let mut sim = make_sim(&scene, backend)?;
    sim.set_timed(timed);
    let bar = indicatif::ProgressBar::new(scene.frames as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} frame {pos}/{len} [{bar:30}] {per_sec} eta {eta} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    // stats.jsonl grows in a temporary file and is renamed whole at the end.
    let stats_path = dir.join("stats.jsonl");
    let tmp_path = dir.join(".stats.jsonl.tmp");
    let io = |p: &Path, e: std::io::Error| {
        Failure::from(WispError::Io {
            path: p.to_path_buf(),
            source: e,
        })
    };
    let mut stats_file = std::io::BufWriter::new(std::fs::File::create(&tmp_path).map_err(|e| io(&tmp_path, e))?);
    let result = (|| -> Result<(), Failure> {
        for f in 0..scene.frames {
            sim.step()?;
            let s = sim.stats()?;
            let line = serde_json::to_string(&s).map_err(|e| Failure {
                code: 1,
                message: e.to_string(),
            })?;
            writeln!(stats_file, "{line}").map_err(|e| io(&tmp_path, e))?;
            if export_fmt.is_some() && (f % every == 0 || f + 1 == scene.frames) {
                let markers = sim.markers()?;
                export::write_atomic(&dir.join(format!("markers/{f:05}.ply")), &export::markers_ply(&markers))?;
                let (c, t, a) = sim.controls()?;
                export::write_atomic(
                    &dir.join(format!("controls/{f:05}.ply")),
                    &export::controls_ply(&c, &t, &a),
                )?;
            }
            if let Some(img) = sim.image()? {
                export::write_atomic(&dir.join(format!("frames/{f:05}.png")), &img.png()?)?;
                if images.contact_sheet && sheet_frames.contains(&f) {
                    sheet.push(img.shrink(2));
                }
                if images.preview.is_some() && (f % preview_every == 0 || f + 1 == n) {
                    gif_frames.push(img.shrink(2));
                }
            }
            bar.set_message(format!("inside {:.3} energy {:.3}", s.inside_fraction, s.energy));
            bar.inc(1);
        }
        Ok(())
    })();
    bar.finish_and_clear();
    match result {
        Ok(()) => {
            stats_file.flush().map_err(|e| io(&tmp_path, e))?;
            drop(stats_file);
            std::fs::rename(&tmp_path, &stats_path).map_err(|e| io(&stats_path, e))?;
            if let Some(sheet) = wisp::image::contact_sheet(&sheet, 4) {
                export::write_atomic(&dir.join("contact-sheet.png"), &sheet.png()?)?;
            }
            if let Some(p) = &images.preview {
                export::write_atomic(p, &wisp::image::gif(&gif_frames, 8)?)?;
            }
            let backend = backend_words(sim.backend());
            say!(
                "wisp: {} frames on the {backend}; stats in {}",
                scene.frames,
                stats_path.display()
            );
            Ok(())
        }
        Err(e) => {
            drop(stats_file);
            let _ = std::fs::remove_file(&tmp_path);
            Err(e)
        }
    }
}

fn plan(path: &Path) -> Result<(), Failure> {
    let scene = load(path, None)?;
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
    out!("stages, in frame order (module; kernels under wgsl/; when):");
    for s in sim::schedule(&scene) {
        out!("  {:<17} {}", s.name, s.module);
        out!("  {:<17}   kernels: {}", "", s.kernels.join(", "));
        out!("  {:<17}   when: {}", "", s.when);
    }
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            out!("no GPU adapter ({e}): the CPU twin would run it");
            return Ok(());
        }
    };
    let before = ctx.allocations().len();
    let built = Simulation::gpu(&scene, &ctx);
    let allocs = ctx.allocations()[before..].to_vec();
    let total: u64 = allocs.iter().map(|(_, b)| b).sum();
    out!("device buffers on {} ({:?}):", ctx.info.name, ctx.info.backend);
    let mut merged: Vec<(String, u64, u32)> = Vec::new();
    for (l, b) in &allocs {
        match merged.iter_mut().find(|(n, s, _)| n == l && *s == *b) {
            Some(e) => e.2 += 1,
            None => merged.push((l.clone(), *b, 1)),
        }
    }
    for (l, b, k) in &merged {
        let each = if *k > 1 {
            format!(" ({k} x {})", human(*b))
        } else {
            String::new()
        };
        out!("  {:<32} {:>12}{each}", l, human(b * *k as u64));
    }
    let per_marker: u64 = allocs
        .iter()
        .filter(|(l, _)| l.starts_with("markers."))
        .map(|(_, b)| b)
        .sum();
    let m = scene.total_markers().max(1);
    out!(
        "bytes per marker: {} (markers.pos + markers.prev_vel: position, previous velocity)",
        per_marker / m
    );
    out!("total device memory: {}", human(total));
    let limits = ctx.limits();
    let biggest = allocs.iter().map(|(_, b)| *b).max().unwrap_or(0);
    let fits = biggest <= limits.max_buffer_size;
    out!(
        "adapter limits: largest buffer {} of max {}; storage bindings {} (marker buffers are bound in ranges): {}",
        human(biggest),
        human(limits.max_buffer_size),
        human(limits.max_storage_buffer_binding_size),
        if fits && built.is_ok() { "fits" } else { "does NOT fit" }
    );
    if let Err(e) = built {
        out!("building on this adapter failed: {e}");
    }
    Ok(())
}

fn human(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.2} MiB", b as f64 / (1u64 << 20) as f64)
    } else if b >= 1 << 10 {
        format!("{:.1} KiB", b as f64 / 1024.0)
    } else {
        format!("{b} B")
    }
}

fn bench(
    path: &Path,
    markers: &[String],
    backends: &[BenchBackend],
    warmup: u32,
    frames: u32,
    json: Option<PathBuf>,
) -> Result<(), Failure> {
    let scene = load(path, None)?;
    let mut counts = Vec::new();
    for m in markers {
        let v: f64 = m
            .trim()
            .parse()
            .map_err(|_| Failure::from(WispError::invalid("--markers", m, "whole numbers like 1e5,1e6,4e6")))?;
        if !(v >= 1.0 && v <= wisp::scene::MAX_MARKERS as f64) {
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
    let report = wisp::bench::run(&scene, &counts, &kinds, ctx.as_ref(), warmup, frames, || {
        use std::io::Write as _;
        let _ = write!(std::io::stderr(), ".");
    })?;
    say!();
    if let Some(a) = &report.adapter {
        out!("adapter: {a}");
    }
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
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure {
            code: 1,
            message: e.to_string(),
        })?;
        export::write_atomic(&p, text.as_bytes())?;
        say!("wisp: figures in {}", p.display());
    }
    Ok(())
}

fn accuracy(path: &Path, knobs: &[String], quick: bool, backend: AccuracyBackend, out: &Path) -> Result<(), Failure> {
    use wisp::accuracy::{self, Backend, Options, Request};
    let scene = load(path, None)?;
    prepare_out(out, false)?;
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
