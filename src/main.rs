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
    /// A GPU adapter when there is one, else the CPU twin.
    Auto,
    Gpu,
    Cpu,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BenchBackend {
    Gpu,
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
        #[arg(long, default_value_t = 1, requires = "export")]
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
        /// Backends to time.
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
    /// Without running: the stages the scene runs, each buffer and its size,
    /// bytes per marker, total device memory, and whether the adapter holds it.
    Plan { scene: PathBuf },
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
            | WispError::NoAdapter { .. }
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.command {
        Command::Info => {
            print!("{}", wisp::info::report());
            Ok(())
        }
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
            every.max(1),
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
        } => bench(&scene, &markers, &backend, warmup, frames, json.as_deref()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("wisp: {}", f.message);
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
            eprintln!("wisp: target[{i}] {}: {}{kf}", m.mesh.path.display(), m.mesh.report);
        }
    }
    Ok(scene)
}

/// A simulation on the requested backend; says which on stderr.
fn make_sim(scene: &wisp::scene::Scene, backend: BackendArg) -> Result<Simulation, Failure> {
    let gpu = match backend {
        BackendArg::Cpu => None,
        BackendArg::Gpu => Some(GpuContext::headless()?),
        BackendArg::Auto => match GpuContext::headless() {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("wisp: {e}; running on the CPU twin");
                None
            }
        },
    };
    match gpu {
        Some(ctx) => {
            eprintln!(
                "wisp: running on GPU adapter {} ({:?}, {:?})",
                ctx.info.name, ctx.info.backend, ctx.info.device_type
            );
            Ok(Simulation::gpu(scene, &ctx)?)
        }
        None => {
            eprintln!("wisp: running on the CPU twin");
            Ok(Simulation::cpu(scene)?)
        }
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
                // Streamed from the device (or the twin's arrays) in chunks:
                // host memory does not grow with the marker count.
                export::write_markers_ply(
                    &dir.join(format!("markers/{f:05}.ply")),
                    sim.live_markers() as u64,
                    |chunk| sim.markers_chunks(chunk),
                )?;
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
            let backend = match sim.backend() {
                BackendKind::Gpu => "GPU",
                BackendKind::Cpu => "CPU twin",
            };
            eprintln!(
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
    use wisp::sim::memory;
    let scene = load(path, None)?;
    let grid = scene.grid();
    println!(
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
    println!("stages, in frame order (module; kernels under wgsl/; when):");
    for s in sim::schedule(&scene) {
        println!("  {:<17} {}", s.name, s.module);
        println!("  {:<17}   kernels: {}", "", s.kernels.join(", "));
        println!("  {:<17}   when: {}", "", s.when);
    }
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter ({e}): the CPU twin would run it");
            return Ok(());
        }
    };
    let m = scene.total_markers();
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
        wisp::bench::scaled(&scene, probe_markers)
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
        true => println!("device buffers on {} ({:?}):", ctx.info.name, ctx.info.backend),
        false => println!(
            "device buffers on {} ({:?}), measured on a {probe_markers}-marker version of the scene \
             (marker-sized buffers, marked *, scale with the count):",
            ctx.info.name, ctx.info.backend
        ),
    }
    for (l, b, k) in &merged {
        let each = if *k > 1 {
            format!(" ({k} buffers)")
        } else {
            String::new()
        };
        let mark = if grows(l) { "*" } else { " " };
        println!("  {mark} {:<32} {:>12}{each}", l, human(*b));
    }
    let fixed: u64 = allocs.iter().filter(|(l, _)| !grows(l)).map(|(_, b)| b).sum();
    println!("bytes per marker: {per_marker:.2} (* above: every device buffer that grows with the marker count)");
    for b in &list {
        println!("  {:<26} {:>8.4}  {}", b.label, b.bytes, b.what);
    }
    let need = fixed + memory::bytes_for(&list, m);
    println!(
        "total device memory: {} ({} markers x {per_marker:.2} bytes + {} that does not grow)",
        human(need),
        m,
        human(fixed)
    );
    let room = memory::largest(budget, fixed, per_marker);
    let largest = room.min(wisp::scene::MAX_MARKERS);
    println!("device memory: {source}");
    println!(
        "largest marker count for this scene on this adapter: {largest}{}",
        match room > largest {
            true => format!(" (the scene format's maximum, 2^28; the memory would hold {room})"),
            false => String::new(),
        }
    );
    let limits = ctx.limits();
    let pieces = wisp::Layout::new(&ctx, m).ok().map(|l| {
        let g = l.geometry("markers.pos", 16);
        g.map(|g| (g.n_pieces(), g.n_buffers())).unwrap_or((0, 0))
    });
    let biggest = merged
        .iter()
        .filter(|(l, _, _)| !grows(l))
        .map(|(_, b, k)| b / *k as u64)
        .max();
    println!(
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
    println!("{} markers: {}", m, if fits { "fits" } else { "does NOT fit" });
    if let Err(e) = built {
        println!("building on this adapter failed: {e}");
    }
    Ok(())
}

fn human(b: u64) -> String {
    wisp::host::human(b)
}

fn bench(
    path: &Path,
    markers: &[String],
    backends: &[BenchBackend],
    warmup: u32,
    frames: u32,
    json: Option<&Path>,
) -> Result<(), Failure> {
    use wisp::bench::Backend;
    let scene = load(path, None)?;
    let mut counts = Vec::new();
    for m in markers {
        let v: f64 = m
            .trim()
            .parse()
            .map_err(|_| Failure::from(WispError::invalid("--markers", m, "numbers like 1e5,1e6,4e6")))?;
        if !(v >= 1.0 && v <= wisp::scene::MAX_MARKERS as f64) {
            return Err(WispError::invalid("--markers", m, "1 to 2^28 markers").into());
        }
        counts.push(v as u64);
    }
    if frames == 0 {
        return Err(WispError::invalid("--frames", 0, "at least 1").into());
    }
    let ctx = if backends.contains(&BenchBackend::Gpu) {
        Some(GpuContext::headless()?)
    } else {
        None
    };
    let adapter = match &ctx {
        Some(c) => {
            let clock = if c.info.device_type == wgpu::DeviceType::Cpu || !c.has_timestamps() {
                "wall clock around a waited submit per stage (software adapter or no timestamps)"
            } else {
                "timestamp queries"
            };
            println!(
                "GPU: {} ({:?}, {:?}); {clock}",
                c.info.name, c.info.backend, c.info.device_type
            );
            format!("{} ({:?}, {:?})", c.info.name, c.info.backend, c.info.device_type)
        }
        None => "none (CPU twin only)".to_string(),
    };
    println!("CPU: the CPU twins, single-threaded; wall clock");
    println!(
        "scene {}: warm-up {warmup} frames, mean of {frames} timed frames",
        path.display()
    );
    let bs: Vec<Backend> = backends
        .iter()
        .map(|b| match b {
            BenchBackend::Gpu => Backend::Gpu,
            BenchBackend::Cpu => Backend::Cpu,
        })
        .collect();
    let rows = wisp::bench::run(&scene, &counts, &bs, ctx.as_ref(), warmup, frames, |_, _| eprint!("."))?;
    eprintln!();
    println!(
        "{:<26} {:>10} {:>11} {:>11} {:>8} {:>10} {:>10}",
        "stage", "markers", "GPU ms", "CPU ms", "CPU/GPU", "GPU ns/m", "CPU ns/m"
    );
    let get = |stage: &str, m: u64, b: &str| {
        rows.iter()
            .find(|r| r.stage == stage && r.markers == m && r.backend == b)
            .map(|r| (r.ms, r.warmup_only))
    };
    for &m in &counts {
        let mut stages: Vec<&str> = Vec::new();
        for r in rows.iter().filter(|r| r.markers == m) {
            if !stages.contains(&r.stage.as_str()) {
                stages.push(&r.stage);
            }
        }
        // The frame row last.
        stages.retain(|s| *s != "frame");
        stages.push("frame");
        for stage in stages {
            let g = get(stage, m, "gpu");
            let c = get(stage, m, "cpu");
            let warm = g.or(c).is_some_and(|x| x.1);
            let (g, c) = (g.map_or(f64::NAN, |x| x.0), c.map_or(f64::NAN, |x| x.0));
            let per = |ms: f64| ms * 1e6 / m as f64;
            let name = match (stage, warm) {
                ("frame", _) => "frame total".to_string(),
                (s, true) => format!("{s} (frame 0)"),
                (s, false) => s.to_string(),
            };
            println!(
                "{:<26} {:>10} {:>11.3} {:>11.3} {:>8.2} {:>10.2} {:>10.2}",
                name,
                m,
                g,
                c,
                c / g,
                per(g),
                per(c)
            );
        }
        println!("  (stages marked frame 0 ran only in warm-up: their row is that frame, left out of the total)");
    }
    if let Some(p) = json {
        let report = wisp::bench::Report {
            adapter,
            scene: path.display().to_string(),
            warmup,
            frames,
            rows,
        };
        let text = serde_json::to_string_pretty(&report).map_err(|e| Failure {
            code: 1,
            message: e.to_string(),
        })?;
        export::write_atomic(p, text.as_bytes())?;
    }
    Ok(())
}
