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
    /// Run a scene: stats.jsonl (one JSON object per frame), optional PLY point clouds and VDB volumes.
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
        /// Export formats, comma separated: ply (DIR/markers/NNNNN.ply and
        /// DIR/controls/NNNNN.ply), vdb (DIR/volumes/NNNNN.vdb).
        #[arg(long, value_enum, value_delimiter = ',')]
        export: Vec<ExportArg>,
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
        } => bench(&scene, &markers, &backend, warmup, frames),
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
fn prepare_out(dir: &Path, export: &[ExportArg]) -> Result<(), Failure> {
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
    let mut subs = Vec::new();
    if export.contains(&ExportArg::Ply) {
        subs.extend(["markers", "controls"]);
    }
    if export.contains(&ExportArg::Vdb) {
        subs.push("volumes");
    }
    for sub in subs {
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| io(&dir.join(sub), e))?;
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
    export_fmt: Vec<ExportArg>,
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
    prepare_out(&dir, &export_fmt)?;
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
    let volumes = if export_fmt.contains(&ExportArg::Vdb) {
        Some(wisp::volume::VolumeExporter::new(&sim)?)
    } else {
        None
    };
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
            let exported = f % every == 0 || f + 1 == scene.frames;
            if let Some(v) = volumes.as_ref().filter(|_| exported) {
                export::write_atomic(&dir.join(format!("volumes/{f:05}.vdb")), &v.frame_file(&sim)?)?;
            }
            if export_fmt.contains(&ExportArg::Ply) && exported {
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
            if let Some(sheet) = wisp::render::contact_sheet(&sheet, 4) {
                export::write_atomic(&dir.join("contact-sheet.png"), &sheet.png()?)?;
            }
            if let Some(p) = &images.preview {
                export::write_atomic(p, &wisp::render::gif(&gif_frames, 8)?)?;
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
    println!("stages, in frame order:");
    for s in sim::schedule(&scene) {
        println!("  {:<17} {:<45} {}", s.name, s.kernels.join(", "), s.when);
    }
    let ctx = match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => {
            println!("no GPU adapter ({e}): the CPU twin would run it");
            return Ok(());
        }
    };
    let before = ctx.allocations().len();
    let built = Simulation::gpu(&scene, &ctx);
    let allocs = ctx.allocations()[before..].to_vec();
    let total: u64 = allocs.iter().map(|(_, b)| b).sum();
    println!("device buffers on {} ({:?}):", ctx.info.name, ctx.info.backend);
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
        println!("  {:<32} {:>12}{each}", l, human(b * *k as u64));
    }
    let per_marker: u64 = allocs
        .iter()
        .filter(|(l, _)| l.starts_with("markers."))
        .map(|(_, b)| b)
        .sum();
    let m = scene.total_markers().max(1);
    println!(
        "bytes per marker: {} (markers.pos + markers.prev_vel: position, previous velocity)",
        per_marker / m
    );
    println!("total device memory: {}", human(total));
    let limits = ctx.limits();
    let biggest = allocs.iter().map(|(_, b)| *b).max().unwrap_or(0);
    let fits = biggest <= limits.max_buffer_size;
    println!(
        "adapter limits: largest buffer {} of max {}; storage bindings {} (marker buffers are bound in ranges): {}",
        human(biggest),
        human(limits.max_buffer_size),
        human(limits.max_storage_buffer_binding_size),
        if fits && built.is_ok() { "fits" } else { "does NOT fit" }
    );
    if let Err(e) = built {
        println!("building on this adapter failed: {e}");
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

/// The scene with its emitters scaled to `total` markers, all emitted on frame 0.
fn scaled(scene: &wisp::scene::Scene, total: u64) -> wisp::scene::Scene {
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

fn bench(path: &Path, markers: &[String], backends: &[BenchBackend], warmup: u32, frames: u32) -> Result<(), Failure> {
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
    if let Some(c) = &ctx {
        let clock = if c.info.device_type == wgpu::DeviceType::Cpu || !c.has_timestamps() {
            "wall clock around a waited submit per stage (software adapter or no timestamps)"
        } else {
            "timestamp queries"
        };
        println!(
            "GPU: {} ({:?}, {:?}); {clock}",
            c.info.name, c.info.backend, c.info.device_type
        );
    }
    println!("CPU: the CPU twins, single-threaded; wall clock");
    println!(
        "scene {}: warm-up {warmup} frames, mean of {frames} timed frames",
        path.display()
    );
    // Per marker count: stage -> (GPU ms, CPU ms).
    // (GPU ms, CPU ms, ran only in warm-up)
    type Rows = std::collections::BTreeMap<String, (f64, f64, bool)>;
    let mut table: Vec<(u64, Rows)> = Vec::new();
    for &m in &counts {
        let sc = scaled(&scene, m);
        let mut rows = Rows::default();
        for b in backends {
            let mut sim = match (b, &ctx) {
                (BenchBackend::Gpu, Some(c)) => Simulation::gpu(&sc, c)?,
                _ => Simulation::cpu(&sc)?,
            };
            // Every frame is timed; a stage is reported as its mean over the
            // timed frames, or, for stages that ran only during warm-up
            // (emission, placement, target sampling on frame 0), over those.
            sim.set_timed(true);
            let mut warm: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
            let mut timed: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
            for f in 0..warmup + frames {
                sim.step()?;
                let s = sim.stats()?;
                let into = if f < warmup { &mut warm } else { &mut timed };
                for (k, v) in s.stage_ms {
                    into.entry(k).or_default().push(v);
                }
            }
            let mut warm_only = std::collections::BTreeSet::new();
            for (k, v) in warm {
                if let std::collections::btree_map::Entry::Vacant(e) = timed.entry(k.clone()) {
                    warm_only.insert(k);
                    e.insert(v);
                }
            }
            for (k, v) in timed {
                let w = warm_only.contains(&k);
                let e = rows.entry(k).or_insert((f64::NAN, f64::NAN, w));
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                if *b == BenchBackend::Gpu {
                    e.0 = mean;
                } else {
                    e.1 = mean;
                }
            }
            eprint!(".");
        }
        table.push((m, rows));
    }
    eprintln!();
    println!(
        "{:<26} {:>10} {:>12} {:>12} {:>9}",
        "stage", "markers", "GPU ms", "CPU ms", "CPU/GPU"
    );
    let order: Vec<&str> = sim::schedule(&scene).iter().map(|s| s.name).collect();
    let rank = |k: &str| order.iter().position(|o| *o == k).unwrap_or(usize::MAX);
    for (m, rows) in &table {
        let mut tg = 0.0;
        let mut tc = 0.0;
        let mut rows: Vec<_> = rows.iter().collect();
        rows.sort_by_key(|(k, _)| rank(k));
        for (stage, (g, c, warm_only)) in rows {
            let mark = if *warm_only { " (frame 0)" } else { "" };
            println!(
                "{:<26} {:>10} {:>12.3} {:>12.3} {:>9.2}",
                format!("{stage}{mark}"),
                m,
                g,
                c,
                c / g
            );
            if *warm_only {
                continue;
            }
            if g.is_finite() {
                tg += g;
            }
            if c.is_finite() {
                tc += c;
            }
        }
        println!(
            "{:<26} {:>10} {:>12.3} {:>12.3} {:>9.2}",
            "frame total",
            m,
            tg,
            tc,
            tc / tg
        );
        println!("  (stages marked frame 0 ran only in warm-up: their row is that frame, left out of the total)");
    }
    Ok(())
}
