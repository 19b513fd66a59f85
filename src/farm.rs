//! Past one machine: a scene's wedges and frame chunks as an Open Job
//! Description job (`jobtemplate-2023-09`) that a farm's own tools run
//! (`openjd run` locally, Deadline Cloud's `deadline bundle submit`), and the
//! step that gathers the tasks' files (`wisp assemble`).
//!
//! `wisp farm SCENE --out DIR` writes `DIR/job.yaml` and `DIR/wedges.json`.
//! The job's steps are plain wisp commands:
//! - `simulate`, a task per wedge: `wisp run --only-checkpoints` into
//!   `DIR/wedge-W/simulate` (stats.jsonl and a checkpoint at frame 0 and
//!   every chunk's first frame);
//! - `render`, a task per wedge and chunk: `wisp run --resume
//!   DIR/wedge-W/simulate --frames A..B` into `DIR/wedge-W/chunks/C`, the
//!   chunk's frames, PLY and VDB files and stats lines, the same bytes as
//!   those frames of a whole run (a resumed run continues the same bytes);
//! - `assemble`, one task: `wisp assemble DIR` links the chunks' files into
//!   `DIR/wedge-W/`, writes its stats.jsonl in frame order, its contact
//!   sheet and GIF, and `DIR/wedge-sheet.png`, the wedges' last frames side
//!   by side, each labelled with its overrides.
//!
//! No two tasks of one step write the same file: each writes inside its own
//! folder. Everything a task needs is a job parameter (the wisp binary, the
//! scene, the output root), so the template runs unchanged on any farm that
//! mounts them. The same module writes `wisp accuracy --farm` jobs (a task
//! per knob value; see [`write_accuracy_job`]).

use crate::error::{Result, WispError};
use crate::export;
use crate::image::Image;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The version of wedges.json (and ladder.json) this wisp writes and reads.
pub const MANIFEST_VERSION: u32 = 1;

/// One `--wedge KEY=V1,V2,...`: a scene key and the values it takes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Wedge {
    pub key: String,
    pub values: Vec<String>,
}

impl Wedge {
    /// `KEY=V1,V2,...`; the values are TOML, split at the commas outside
    /// brackets, braces and quotes (`position=[0,1,0],[0,2,0]` is two).
    pub fn parse(arg: &str) -> Result<Wedge> {
        let bad = |m: &str| WispError::invalid("--wedge", arg, m);
        let Some((key, list)) = arg.split_once('=') else {
            return Err(bad(
                "KEY=V1,V2,...: a dotted scene key (as --set takes) and its values, comma separated",
            ));
        };
        let key = key.trim();
        // The key's form is --set's.
        crate::scene::Override::parse(&format!("{key}=0")).map_err(|e| bad(&e.to_string()))?;
        let values = split_values(list).map_err(|m| bad(&m))?;
        if values.is_empty() {
            return Err(bad("at least one value after `=`"));
        }
        if let Some(v) = values.iter().find(|v| v.is_empty()) {
            let _ = v;
            return Err(bad("no empty values (two commas in a row, or one at an end)"));
        }
        if values.iter().any(|v| v.contains("{{")) {
            return Err(bad("values without `{{` (the job template's format strings use it)"));
        }
        Ok(Wedge {
            key: key.to_string(),
            values,
        })
    }
}

/// Split at commas of depth 0 (outside `[]`, `{}` and quotes).
fn split_values(list: &str) -> std::result::Result<Vec<String>, String> {
    let mut out = Vec::new();
    let (mut depth, mut quote, mut cur) = (0i32, None::<char>, String::new());
    let mut escaped = false;
    for c in list.chars() {
        match quote {
            Some(q) => {
                if q == '"' && c == '\\' && !escaped {
                    escaped = true;
                    cur.push(c);
                    continue;
                }
                if c == q && !escaped {
                    quote = None;
                }
                escaped = false;
                cur.push(c);
            }
            None => match c {
                '"' | '\'' => {
                    quote = Some(c);
                    cur.push(c);
                }
                '[' | '{' => {
                    depth += 1;
                    cur.push(c);
                }
                ']' | '}' => {
                    depth -= 1;
                    if depth < 0 {
                        return Err(format!("a `{c}` with no opening one"));
                    }
                    cur.push(c);
                }
                ',' if depth == 0 => out.push(std::mem::take(&mut cur).trim().to_string()),
                _ => cur.push(c),
            },
        }
    }
    if quote.is_some() || depth != 0 {
        return Err("an unclosed quote or bracket".into());
    }
    out.push(cur.trim().to_string());
    Ok(out)
}

/// A chunk of frames, `first .. end` of the run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Chunk {
    pub index: u32,
    pub first: u32,
    pub end: u32,
    /// Its folder under a wedge's, `chunks/C`.
    pub dir: String,
}

/// One wedge: its overrides and where its files go.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WedgeEntry {
    pub index: u32,
    /// Its own overrides, `KEY=VALUE`, one per `--wedge` key, in their order.
    pub overrides: Vec<String>,
    /// Every `--set` its runs take, in order: the job's common ones, then
    /// its own. `wisp run SCENE --set ...` with these, in this order (and the
    /// job's run options), writes the same bytes as the wedge's folder.
    pub set: Vec<String>,
    /// Its folder, relative to the output root.
    pub out: String,
}

/// `DIR/wedges.json`: what `wisp assemble` needs, and the map from each
/// wedge to its overrides and folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub wisp_farm: u32,
    /// The scene as `wisp farm` was given it (the job's `Scene` parameter
    /// says where the farm finds it).
    pub scene: String,
    /// Frames of each wedge's run.
    pub frames: u32,
    /// Frames per render task.
    pub chunk: u32,
    /// Whether the runs write frames (the scene has `[render]`, and no --no-render).
    pub render: bool,
    /// The `--wedge` keys, in order.
    pub keys: Vec<String>,
    /// The common `--set` overrides.
    pub common: Vec<String>,
    /// `wisp run`'s options every run of the job takes (beside --set).
    pub run_args: Vec<String>,
    pub chunks: Vec<Chunk>,
    pub wedges: Vec<WedgeEntry>,
}

/// What `wisp farm` is asked for.
pub struct FarmRequest {
    /// The scene file as given.
    pub scene: PathBuf,
    pub out: PathBuf,
    pub chunk: u32,
    pub wedges: Vec<Wedge>,
    /// Common overrides, before each wedge's.
    pub set: Vec<String>,
    /// `wisp run` options: `--backend`, `--export`, `--every`, `--no-render`,
    /// `--no-timing`, `--seed`, `--frames N`, as words.
    pub run_args: Vec<String>,
    /// The seed and frame count the run options set (for the checks here).
    pub seed: Option<u32>,
    pub frames: Option<u32>,
    pub no_render: bool,
}

/// The wedge combinations: the cross product of the lists, the last key
/// varying fastest; each is one `KEY=VALUE` per key.
pub fn combinations(wedges: &[Wedge]) -> Vec<Vec<String>> {
    let mut out = vec![Vec::new()];
    for w in wedges {
        let mut next = Vec::with_capacity(out.len() * w.values.len());
        for c in &out {
            for v in &w.values {
                let mut c = c.clone();
                c.push(format!("{}={v}", w.key));
                next.push(c);
            }
        }
        out = next;
    }
    out
}

/// Most tasks one job may have (OpenJD's own limits are larger; this keeps
/// a mistyped wedge list from writing a job of millions).
pub const MAX_TASKS: usize = 10_000;

/// Check every wedge's scene and write `DIR/job.yaml` and `DIR/wedges.json`
/// (both or neither). Returns the manifest.
pub fn write_job(req: &FarmRequest) -> Result<Manifest> {
    if req.chunk == 0 {
        return Err(WispError::invalid("--chunk", 0, "at least 1 frame per render task"));
    }
    let combos = combinations(&req.wedges);
    let mut keys = Vec::new();
    for w in &req.wedges {
        if keys.contains(&w.key) {
            return Err(WispError::invalid(
                "--wedge",
                &w.key,
                "each key in one --wedge only (list all its values there)",
            ));
        }
        keys.push(w.key.clone());
    }
    // Every combination's scene, checked here rather than on the farm.
    let mut frames = 0;
    let mut render = false;
    for (i, c) in combos.iter().enumerate() {
        let mut set = req.set.clone();
        set.extend(c.iter().cloned());
        let parsed = crate::scene::Override::parse_all(&set)?;
        let mut scene = crate::scene::Scene::load_with(&req.scene, &parsed).map_err(|e| match c.is_empty() {
            true => e,
            false => WispError::invalid(
                "--wedge",
                c.join(" "),
                &format!("wedge {i} fails the scene's checks: {e}"),
            ),
        })?;
        if let Some(s) = req.seed {
            scene.seed = s;
        }
        if let Some(f) = req.frames {
            scene.frames = f;
        }
        let f = scene.frames;
        let r = scene.render.is_some() && !req.no_render;
        if i > 0 && (f != frames || r != render) {
            return Err(WispError::invalid(
                "--wedge",
                c.join(" "),
                "values that keep the run's frame count and [render] the same in every wedge (one chunking and one set of files for all)",
            ));
        }
        frames = f;
        render = r;
    }
    if frames == 0 {
        return Err(WispError::invalid("frames", 0, "at least 1"));
    }
    let chunks: Vec<Chunk> = (0..frames.div_ceil(req.chunk))
        .map(|k| Chunk {
            index: k,
            first: k * req.chunk,
            end: ((k + 1) * req.chunk).min(frames),
            dir: format!("chunks/{k}"),
        })
        .collect();
    if combos.len() * (chunks.len() + 1) > MAX_TASKS {
        return Err(WispError::invalid(
            "--wedge/--chunk",
            format!("{} wedges × {} chunks", combos.len(), chunks.len()),
            &format!("at most {MAX_TASKS} tasks in one job"),
        ));
    }
    let wedges: Vec<WedgeEntry> = combos
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut set = req.set.clone();
            set.extend(c.iter().cloned());
            WedgeEntry {
                index: i as u32,
                overrides: c.clone(),
                set,
                out: format!("wedge-{i}"),
            }
        })
        .collect();
    let manifest = Manifest {
        wisp_farm: MANIFEST_VERSION,
        scene: req.scene.display().to_string(),
        frames,
        chunk: req.chunk,
        render,
        keys,
        common: req.set.clone(),
        run_args: req.run_args.clone(),
        chunks,
        wedges,
    };
    crate::runner::writable_dir(&req.out)?;
    let paths = JobPaths::new(&req.out, &req.scene)?;
    let yaml = template(&manifest, &scene_name(&req.scene));
    let json = serde_json::to_string_pretty(&manifest).map_err(|e| WispError::invalid("wedges.json", e, "serialisable"))?;
    write_files(
        &req.out,
        &[
            ("job.yaml", yaml.as_bytes()),
            ("wedges.json", json.as_bytes()),
            ("params.json", paths.json()?.as_bytes()),
        ],
    )?;
    Ok(manifest)
}

/// Write files whole into `dir`, all or none: each is staged beside its
/// place first, and renamed in only when every one is staged (a rename that
/// fails takes the ones before it back out).
fn write_files(dir: &Path, files: &[(&str, &[u8])]) -> Result<()> {
    let tmp = |n: &str| dir.join(format!(".{n}.tmp"));
    let clean = || {
        for (n, _) in files {
            let _ = std::fs::remove_file(tmp(n));
        }
    };
    for (n, bytes) in files {
        if let Err(e) = export::write_atomic(&tmp(n), bytes) {
            clean();
            return Err(e);
        }
    }
    for (k, (n, _)) in files.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp(n), dir.join(n)) {
            for (m, _) in &files[..k] {
                let _ = std::fs::remove_file(dir.join(m));
            }
            clean();
            return Err(WispError::Io {
                path: dir.join(n),
                source: e,
            });
        }
    }
    Ok(())
}

fn scene_name(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
}

/// The job's path parameters as this machine has them, for
/// `DIR/params.json` (OpenJD forbids a default outside the template's
/// folder, so the binary and the scene are given when the job is run or
/// submitted: `-p file://DIR/params.json`, or one `-p NAME=PATH` each).
#[derive(Serialize)]
struct JobPaths {
    #[serde(rename = "WispBinary")]
    wisp: String,
    #[serde(rename = "Scene")]
    scene: String,
    #[serde(rename = "OutputRoot")]
    out: String,
}

impl JobPaths {
    fn new(out: &Path, scene: &Path) -> Result<Self> {
        let canon = |p: &Path| {
            std::fs::canonicalize(p)
                .map(|p| p.to_string_lossy().into_owned())
                .map_err(|e| WispError::Io {
                    path: p.to_path_buf(),
                    source: e,
                })
        };
        let exe = std::env::current_exe().map_err(|e| WispError::Io {
            path: PathBuf::from("the wisp binary"),
            source: e,
        })?;
        Ok(JobPaths {
            wisp: canon(&exe)?,
            scene: canon(scene)?,
            out: canon(out)?,
        })
    }

    fn json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| WispError::invalid("params.json", e, "serialisable"))
    }
}

/// A YAML scalar: JSON's string syntax is YAML's double-quoted one.
fn q(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into())
}

/// YAML lines for one step's `parameterSpace` from (name, type, values) and
/// the combination expression.
fn param_space(out: &mut String, params: &[(String, &str, Vec<String>)], combination: Option<String>) {
    out.push_str("    parameterSpace:\n      taskParameterDefinitions:\n");
    for (name, ty, values) in params {
        out.push_str(&format!("        - name: {}\n          type: {}\n          range:\n", q(name), ty));
        for v in values {
            out.push_str(&format!("            - {}\n", if *ty == "INT" { v.clone() } else { q(v) }));
        }
    }
    if let Some(c) = combination {
        out.push_str(&format!("      combination: {}\n", q(&c)));
    }
}

fn action(out: &mut String, args: &[String]) {
    out.push_str("    script:\n      actions:\n        onRun:\n          command: \"{{Param.WispBinary}}\"\n          args:\n");
    for a in args {
        out.push_str(&format!("            - {}\n", q(a)));
    }
}

fn job_header(out: &mut String, name: &str, description: &str) {
    out.push_str("# Written by `wisp`. Run it here: openjd run job.yaml -p file://params.json --step NAME\n# (simulate, render, assemble); on a farm, see wisp's docs/farm.md.\n");
    out.push_str("specificationVersion: \"jobtemplate-2023-09\"\n");
    out.push_str(&format!("name: {}\n", q(name)));
    out.push_str(&format!("description: {}\n", q(description)));
    out.push_str("parameterDefinitions:\n");
    let param = |out: &mut String, name: &str, object: &str, flow: &str, default: Option<&str>, what: &str| {
        out.push_str(&format!(
            "  - name: {}\n    type: PATH\n    objectType: {object}\n    dataFlow: {flow}\n",
            q(name)
        ));
        if let Some(d) = default {
            out.push_str(&format!("    default: {}\n", q(d)));
        }
        out.push_str(&format!("    description: {}\n", q(what)));
    };
    param(
        out,
        "WispBinary",
        "FILE",
        "NONE",
        None,
        "The wisp executable every task runs (one build on every node); params.json has this machine's.",
    );
    param(
        out,
        "Scene",
        "FILE",
        "IN",
        None,
        "The scene file (its meshes beside it, as it names them); params.json has this machine's.",
    );
    param(
        out,
        "OutputRoot",
        "DIRECTORY",
        "OUT",
        Some("."),
        "Where every task writes: by default this template's folder, where wedges.json is.",
    );
}

/// The OpenJD template for a farm job.
fn template(m: &Manifest, name: &str) -> String {
    let mut y = String::new();
    job_header(
        &mut y,
        &format!("wisp {name}: {} wedges x {} chunks", m.wedges.len(), m.chunks.len()),
        &format!(
            "{} frames of {} in chunks of {}; wedges: {}",
            m.frames,
            m.scene,
            m.chunk,
            if m.keys.is_empty() { "none".into() } else { m.keys.join(", ") }
        ),
    );
    // Wedge index and each key's value, zipped: one task per combination.
    let mut wedge_params: Vec<(String, &str, Vec<String>)> =
        vec![("Wedge".into(), "INT", m.wedges.iter().map(|w| w.index.to_string()).collect())];
    for (k, key) in m.keys.iter().enumerate() {
        let values = m
            .wedges
            .iter()
            .map(|w| w.overrides[k].split_once('=').map_or(String::new(), |(_, v)| v.to_string()))
            .collect();
        let _ = key;
        wedge_params.push((format!("Set{k}"), "STRING", values));
    }
    // Parameters taken together, value k of each (OpenJD's association);
    // a lone one is just its name (an association needs two).
    let zip = |ps: &[(String, &str, Vec<String>)]| match ps.len() {
        1 => ps[0].0.clone(),
        _ => format!("({})", ps.iter().map(|p| p.0.clone()).collect::<Vec<_>>().join(", ")),
    };
    let sets = |args: &mut Vec<String>| {
        for s in &m.common {
            args.push("--set".into());
            args.push(s.clone());
        }
        for (k, key) in m.keys.iter().enumerate() {
            args.push("--set".into());
            args.push(format!("{key}={{{{Task.Param.Set{k}}}}}"));
        }
    };
    let wedge_dir = "{{Param.OutputRoot}}/wedge-{{Task.Param.Wedge}}";
    y.push_str("steps:\n");
    // simulate
    y.push_str("  - name: \"simulate\"\n    description: \"Each wedge's run, writing only stats.jsonl and a checkpoint at every chunk's first frame.\"\n");
    param_space(&mut y, &wedge_params, (wedge_params.len() > 1).then(|| zip(&wedge_params)));
    let mut args: Vec<String> = vec!["run".into(), "{{Param.Scene}}".into()];
    args.extend(m.run_args.iter().cloned());
    sets(&mut args);
    args.extend([
        "--out".into(),
        format!("{wedge_dir}/simulate"),
        "--only-checkpoints".into(),
        "--checkpoint-every".into(),
        m.chunk.to_string(),
    ]);
    action(&mut y, &args);
    // render
    y.push_str("  - name: \"render\"\n    description: \"One chunk of one wedge: resumed from its first frame's checkpoint, writing that chunk's frames, PLY and VDB files and stats lines.\"\n    dependencies:\n      - dependsOn: \"simulate\"\n");
    let mut ps = wedge_params.clone();
    ps.push(("Chunk".into(), "INT", m.chunks.iter().map(|c| c.index.to_string()).collect()));
    ps.push((
        "Frames".into(),
        "STRING",
        m.chunks.iter().map(|c| format!("{}..{}", c.first, c.end)).collect(),
    ));
    let comb = format!("{} * (Chunk, Frames)", zip(&wedge_params));
    param_space(&mut y, &ps, Some(comb));
    let mut args: Vec<String> = vec![
        "run".into(),
        "{{Param.Scene}}".into(),
        "--resume".into(),
        format!("{wedge_dir}/simulate"),
        "--frames".into(),
        "{{Task.Param.Frames}}".into(),
        "--out".into(),
        format!("{wedge_dir}/chunks/{{{{Task.Param.Chunk}}}}"),
    ];
    sets(&mut args);
    action(&mut y, &args);
    // assemble
    y.push_str("  - name: \"assemble\"\n    description: \"Per wedge: the chunks' files in its folder, stats.jsonl in frame order, the contact sheet and GIF; then the wedge sheet.\"\n    dependencies:\n      - dependsOn: \"render\"\n");
    action(&mut y, &["assemble".into(), "{{Param.OutputRoot}}".into()]);
    y
}

/// Put `from` at `to` (replacing what is there): a hard link where the file
/// system allows, else a copy; whole either way.
fn place(from: &Path, to: &Path) -> Result<()> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |e| WispError::Io { path: p, source: e }
    };
    let tmp = to.with_file_name(format!(
        ".{}.link",
        to.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    let _ = std::fs::remove_file(&tmp);
    if std::fs::hard_link(from, &tmp).is_err() {
        std::fs::copy(from, &tmp).map_err(io(from))?;
    }
    std::fs::rename(&tmp, to).map_err(io(to))
}

fn read_manifest<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| WispError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    serde_json::from_str(&text).map_err(|e| WispError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, format!("not a wisp job manifest: {e}")),
    })
}

/// `wisp assemble DIR`: a farm job's (DIR/wedges.json) or an accuracy
/// job's (DIR/ladder.json) last step. Returns what it wrote, for messages.
pub fn assemble(root: &Path, say: &mut dyn FnMut(&str)) -> Result<Vec<PathBuf>> {
    let ladder = root.join("ladder.json");
    if ladder.is_file() {
        return assemble_accuracy(root, &read_manifest(&ladder)?);
    }
    let m: Manifest = read_manifest(&root.join("wedges.json"))?;
    if m.wisp_farm != MANIFEST_VERSION {
        return Err(WispError::invalid(
            "wedges.json",
            format!("version {}", m.wisp_farm),
            &format!("version {MANIFEST_VERSION}, as this wisp writes: write the job again with this wisp"),
        ));
    }
    let mut wrote = Vec::new();
    let mut last_frames = Vec::new();
    for w in &m.wedges {
        let wdir = root.join(&w.out);
        let mut lines = Vec::new();
        for c in &m.chunks {
            let cdir = wdir.join(&c.dir);
            let stats = cdir.join("stats.jsonl");
            let text = std::fs::read_to_string(&stats).map_err(|e| WispError::Io {
                path: stats.clone(),
                source: std::io::Error::new(
                    e.kind(),
                    format!(
                        "{e}: chunk {} of wedge {} (frames {}..{}) has not run whole; run its render task (again)",
                        c.index, w.index, c.first, c.end
                    ),
                ),
            })?;
            let got: Vec<&str> = text.lines().collect();
            if got.len() as u32 != c.end - c.first {
                return Err(WispError::Io {
                    path: stats,
                    source: std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        format!(
                            "{} stats lines where chunk {} of wedge {} has {} frames ({}..{}); run its render task again",
                            got.len(),
                            c.index,
                            w.index,
                            c.end - c.first,
                            c.first,
                            c.end
                        ),
                    ),
                });
            }
            lines.extend(got.into_iter().map(str::to_string));
            for sub in ["frames", "markers", "controls", "volumes"] {
                let from = cdir.join(sub);
                let Ok(rd) = std::fs::read_dir(&from) else { continue };
                let to = wdir.join(sub);
                std::fs::create_dir_all(&to).map_err(|e| WispError::Io {
                    path: to.clone(),
                    source: e,
                })?;
                let mut names: Vec<_> = rd.filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
                names.sort();
                for n in names {
                    // Temporaries of an interrupted write are not the chunk's.
                    if n.to_string_lossy().starts_with('.') {
                        continue;
                    }
                    place(&from.join(&n), &to.join(&n))?;
                }
            }
        }
        let mut text = String::new();
        for l in &lines {
            text.push_str(l);
            text.push('\n');
        }
        let stats = wdir.join("stats.jsonl");
        export::write_atomic(&stats, text.as_bytes())?;
        wrote.push(stats);
        if m.render {
            let frame = |f: u32| -> Result<Image> {
                let p = wdir.join(format!("frames/{f:05}.png"));
                let bytes = std::fs::read(&p).map_err(|e| WispError::Io {
                    path: p.clone(),
                    source: e,
                })?;
                Image::from_png(&bytes).map_err(|e| WispError::Io {
                    path: p.clone(),
                    source: std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()),
                })
            };
            // As `wisp run --contact-sheet --preview` makes them.
            let sheet: Vec<Image> = crate::runner::sheet_frames(m.frames)
                .into_iter()
                .map(|f| frame(f).map(|i| i.shrink(2)))
                .collect::<Result<_>>()?;
            if let Some(s) = crate::image::contact_sheet(&sheet, 4) {
                let p = wdir.join("contact-sheet.png");
                export::write_atomic(&p, &s.png()?)?;
                wrote.push(p);
            }
            let gif: Vec<Image> = crate::runner::preview_frames(m.frames)
                .into_iter()
                .map(|f| frame(f).map(|i| i.shrink(2)))
                .collect::<Result<_>>()?;
            let p = wdir.join("preview.gif");
            export::write_atomic(&p, &crate::image::gif(&gif, 8)?)?;
            wrote.push(p);
            last_frames.push((frame(m.frames - 1)?, w));
        }
    }
    if m.render {
        let labelled: Vec<(Image, Vec<String>)> = last_frames
            .into_iter()
            .map(|(img, w)| {
                let mut label = vec![format!("wedge {}", w.index)];
                match w.overrides.is_empty() {
                    true => label.push("(the scene as it is)".into()),
                    false => label.extend(w.overrides.iter().cloned()),
                }
                (img, label)
            })
            .collect();
        let p = root.join("wedge-sheet.png");
        export::write_atomic(&p, &wedge_sheet(&labelled)?.png()?)?;
        wrote.push(p);
    } else {
        say("wisp: the runs draw no frames (no [render], or --no-render): no contact sheets, GIFs or wedge sheet");
    }
    Ok(wrote)
}

/// Tiles at most this wide in the wedge sheet.
const TILE_WIDTH: u32 = 320;

/// The wedges' last frames in a grid, each with its label lines below it.
pub fn wedge_sheet(tiles: &[(Image, Vec<String>)]) -> Result<Image> {
    use plotters::prelude::*;
    let first = tiles
        .first()
        .ok_or_else(|| WispError::invalid("wedge sheet", "no wedges", "at least one"))?;
    let f = first.0.width.div_ceil(TILE_WIDTH).max(1);
    let small: Vec<Image> = tiles.iter().map(|(i, _)| i.shrink(f)).collect();
    let (fw, th) = (small[0].width, small[0].height);
    // Wide enough for the longest label line (DejaVu Sans at 13 px is about
    // 7.5 px a character), so labels never run into the next tile.
    let longest = tiles.iter().flat_map(|t| t.1.iter()).map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    let tw = fw.max((longest * 15).div_ceil(2) + 4).min(4 * TILE_WIDTH);
    let line_h = 16u32;
    let label_lines = tiles.iter().map(|t| t.1.len()).max().unwrap_or(1) as u32;
    let cell_h = th + label_lines * line_h + 8;
    let cols = (tiles.len() as f64).sqrt().ceil().max(1.0) as u32;
    let rows = (tiles.len() as u32).div_ceil(cols);
    let gap = 8u32;
    let (w, h) = (cols * (tw + gap) + gap, rows * (cell_h + gap) + gap);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    for px in buf.chunks_mut(3) {
        px.copy_from_slice(&[24, 24, 28]);
    }
    // The frames, alpha over the sheet's dark grey.
    for (k, im) in small.iter().enumerate() {
        let (cx, cy) = ((k as u32 % cols) * (tw + gap) + gap, (k as u32 / cols) * (cell_h + gap) + gap);
        // Centred in its cell.
        let cx = cx + (tw - fw.min(tw)) / 2;
        for y in 0..th.min(im.height) {
            for x in 0..fw.min(im.width).min(tw) {
                let s = ((y * im.width + x) * 4) as usize;
                let o = (((cy + y) * w + cx + x) * 3) as usize;
                let a = im.rgba[s + 3] as u32;
                for c in 0..3 {
                    buf[o + c] = ((im.rgba[s + c] as u32 * a + buf[o + c] as u32 * (255 - a)) / 255) as u8;
                }
            }
        }
    }
    crate::accuracy::plot::register();
    let err = |e: String| WispError::invalid("wedge sheet", e, "drawable");
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        for (k, (_, label)) in tiles.iter().enumerate() {
            let (cx, cy) = ((k as u32 % cols) * (tw + gap) + gap, (k as u32 / cols) * (cell_h + gap) + gap);
            for (j, line) in label.iter().enumerate() {
                root.draw(&Text::new(
                    line.clone(),
                    (cx as i32 + 2, (cy + th + 4 + j as u32 * line_h) as i32),
                    ("sans-serif", 13).into_font().color(&RGBColor(230, 230, 235)),
                ))
                .map_err(|e| err(e.to_string()))?;
            }
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for px in buf.chunks(3) {
        rgba.extend_from_slice(&[px[0], px[1], px[2], 255]);
    }
    Ok(Image { width: w, height: h, rgba })
}

/// `DIR/ladder.json`: an accuracy job's tasks (one per knob value) and how
/// to gather them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ladder {
    pub wisp_accuracy_farm: u32,
    pub scene: String,
    /// The `wisp accuracy` options every task takes (`--quick`, `--backend`, `--set`).
    pub args: Vec<String>,
    pub tasks: Vec<LadderTask>,
    /// Values the scene refuses (knob, value, why): in the report, not run.
    pub skipped: Vec<(String, String, String)>,
}

/// One knob value, measured by one task into `tasks/T`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LadderTask {
    pub index: u32,
    pub knob: String,
    /// The value exactly (parsing it gives the ladder's value).
    pub value: String,
    pub out: String,
}

/// Write `DIR/job.yaml` and `DIR/ladder.json` for `wisp accuracy --farm`.
pub fn write_accuracy_job(dir: &Path, scene_path: &Path, ladder: &Ladder) -> Result<()> {
    crate::runner::writable_dir(dir)?;
    let paths = JobPaths::new(dir, scene_path)?;
    let mut y = String::new();
    job_header(
        &mut y,
        &format!("wisp accuracy {}: {} knob values", scene_name(scene_path), ladder.tasks.len()),
        &format!("The accuracy ladder of {}, one task per knob value", ladder.scene),
    );
    y.push_str("steps:\n  - name: \"measure\"\n    description: \"One knob value: its error against the reference and its time.\"\n");
    let ps: Vec<(String, &str, Vec<String>)> = vec![
        ("Task".into(), "INT", ladder.tasks.iter().map(|t| t.index.to_string()).collect()),
        ("Knob".into(), "STRING", ladder.tasks.iter().map(|t| format!("{}={}", t.knob, t.value)).collect()),
    ];
    param_space(&mut y, &ps, Some("(Task, Knob)".into()));
    let mut args: Vec<String> = vec!["accuracy".into(), "{{Param.Scene}}".into()];
    args.extend(ladder.args.iter().cloned());
    args.extend([
        "--knobs".into(),
        "{{Task.Param.Knob}}".into(),
        "--out".into(),
        "{{Param.OutputRoot}}/tasks/{{Task.Param.Task}}".into(),
    ]);
    action(&mut y, &args);
    y.push_str("  - name: \"assemble\"\n    description: \"accuracy.json, accuracy.md and accuracy.png from every task's row, as `wisp accuracy` writes them.\"\n    dependencies:\n      - dependsOn: \"measure\"\n");
    action(&mut y, &["assemble".into(), "{{Param.OutputRoot}}".into()]);
    let json = serde_json::to_string_pretty(ladder).map_err(|e| WispError::invalid("ladder.json", e, "serialisable"))?;
    write_files(
        dir,
        &[
            ("job.yaml", y.as_bytes()),
            ("ladder.json", json.as_bytes()),
            ("params.json", paths.json()?.as_bytes()),
        ],
    )
}

fn assemble_accuracy(root: &Path, l: &Ladder) -> Result<Vec<PathBuf>> {
    use crate::accuracy::report::Report;
    let mut merged: Option<Report> = None;
    for t in &l.tasks {
        let p = root.join(&t.out).join("accuracy.json");
        let r: Report = read_manifest(&p).map_err(|e| match e {
            WispError::Io { path, source } => WispError::Io {
                path,
                source: std::io::Error::new(
                    source.kind(),
                    format!("{source}: task {} ({}={}) has not run whole; run it (again)", t.index, t.knob, t.value),
                ),
            },
            e => e,
        })?;
        match &mut merged {
            None => merged = Some(r),
            Some(m) => m.rows.extend(r.rows),
        }
    }
    let mut report = merged.ok_or_else(|| WispError::invalid("ladder.json", "no tasks", "at least one knob value"))?;
    report.skipped = l.skipped.clone();
    // The scene as `wisp accuracy --farm` was given it (the tasks had the job's path).
    report.scene = l.scene.clone();
    let mut wrote = Vec::new();
    for (name, bytes) in [
        ("accuracy.json", report.json().into_bytes()),
        ("accuracy.md", report.markdown().into_bytes()),
        ("accuracy.png", crate::accuracy::plot::draw(&report)?.png()?),
    ] {
        let p = root.join(name);
        export::write_atomic(&p, &bytes)?;
        wrote.push(p);
    }
    Ok(wrote)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wedge_values_split_outside_brackets_and_quotes() {
        let w = Wedge::parse("target[0].keyframe[0].position=[0,1,0], [0,2,0]").unwrap();
        assert_eq!(w.key, "target[0].keyframe[0].position");
        assert_eq!(w.values, vec!["[0,1,0]", "[0,2,0]"]);
        let w = Wedge::parse(r#"name="a,b","c\"d,e",'f,g'"#).unwrap();
        assert_eq!(w.values, vec![r#""a,b""#, r#""c\"d,e""#, "'f,g'"]);
        for bad in ["x", "seed=", "seed=1,,2", "seed=[1,2", "seed=1]", "seed={{x}}", "=1,2", "a..b=1"] {
            assert!(Wedge::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn combinations_are_the_cross_product_last_key_fastest() {
        let ws = [Wedge::parse("a=1,2").unwrap(), Wedge::parse("b=x,y,z").unwrap()];
        let c = combinations(&ws);
        assert_eq!(c.len(), 6);
        assert_eq!(c[0], vec!["a=1", "b=x"]);
        assert_eq!(c[1], vec!["a=1", "b=y"]);
        assert_eq!(c[5], vec!["a=2", "b=z"]);
        assert_eq!(combinations(&[]), vec![Vec::<String>::new()]);
    }
}
