//! No panic on any input (issue 16): every shipped scene, mutated — syntax
//! damage, every numeric leaf set to hostile values, wrong types, vectors of
//! the wrong length, tables given as arrays — and the mesh scenes with broken
//! OBJ files, through `Scene::parse` and, where accepted, one frame on the CPU
//! twin (markers and control particles scaled down). Every case must end as a
//! run with finite stats or as a scene error naming the file and the key (or
//! the line, for syntax); a panic, a hang or non-finite stats fail the test,
//! listing the cases. Deterministic: the mutations come from `wisp::rng`.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};
use wisp::rng::Stream;
use wisp::scene::{spec, Scene};
use wisp::sim::Simulation;
use wisp::WispError;

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes");

/// What every numeric leaf is set to, in turn.
const VALUES: [&str; 10] = [
    "0",
    "-1",
    "\"nan\"",
    "inf",
    "-inf",
    "1e30",
    "-1e30",
    "1e-30",
    "3.4e38",
    "9223372036854775807",
];

/// A case wider than this on one run is a hang.
const CASE_LIMIT: Duration = Duration::from_secs(20);

struct Case {
    what: String,
    /// The path the text is parsed as (its directory resolves mesh paths).
    path: PathBuf,
    text: String,
}

/// A shipped scene made cheap to run: a coarser grid (where the scene stays
/// valid) and at most one mesh keyframe. Mutations start from this text.
fn base(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let mut kept = 0;
    let mut skip = false;
    let mut lines = Vec::new();
    for l in text.lines() {
        if l.trim() == "[[target.mesh_keyframe]]" || l.trim() == "[[emitter.mesh_keyframe]]" {
            kept += 1;
            skip = kept > 1;
        } else if l.trim_start().starts_with('[') {
            skip = false;
        }
        if !skip {
            lines.push(l);
        }
    }
    let text = lines.join("\n") + "\n";
    for cells in [16, 24, 32] {
        let t = text
            .lines()
            .map(|l| {
                if l.starts_with("cells =") {
                    format!("cells = {cells}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
        if Scene::parse(&t, path).is_ok() {
            return t;
        }
    }
    panic!("{} does not parse at a coarser grid", path.display());
}

/// Byte spans of the numbers in a `key = value` line's value (not in strings).
fn numbers(line: &str) -> Vec<(usize, usize)> {
    let Some(eq) = line.find('=') else { return Vec::new() };
    if line.trim_start().starts_with('#') || line[eq..].contains('"') {
        return Vec::new();
    }
    let b = line.as_bytes();
    let mut out = Vec::new();
    let mut i = eq + 1;
    while i < b.len() {
        let start_ok = b[i].is_ascii_digit() || (b[i] == b'-' && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        if start_ok && (i == 0 || !b[i - 1].is_ascii_alphanumeric()) {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_digit() || matches!(b[i], b'.' | b'e' | b'E' | b'_' | b'+' | b'-')) {
                i += 1;
            }
            out.push((s, i));
        } else if b[i] == b'#' {
            break;
        } else {
            i += 1;
        }
    }
    out
}

fn with_line(text: &str, at: usize, new: Option<&str>) -> String {
    let mut out: Vec<&str> = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if i == at {
            if let Some(n) = new {
                out.push(n);
            }
        } else {
            out.push(l);
        }
    }
    out.join("\n") + "\n"
}

fn char_floor(s: &str, mut i: usize) -> usize {
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// The dotted key-table name of a header's table: `[[target.keyframe]]` is `target[].keyframe[]`.
fn table_of(header: &str) -> String {
    let h = header.trim();
    match h.strip_prefix("[[").and_then(|t| t.strip_suffix("]]")) {
        Some(t) => t.split('.').map(|p| format!("{p}[]")).collect::<Vec<_>>().join("."),
        None => h.trim_start_matches('[').trim_end_matches(']').to_string(),
    }
}

/// Both ends of a key's range in this scene, as TOML numbers.
fn range_ends(k: &spec::Key, cx: &spec::Ctx) -> Vec<String> {
    let spec::Valid::Range { lo, hi, .. } = k.valid else {
        return Vec::new();
    };
    let int = k.ty.starts_with("integer");
    let mut v = Vec::new();
    if let spec::Lo::AtLeast(b) | spec::Lo::Above(b) = lo {
        v.push(b.value(cx));
    }
    if let Some(b) = hi {
        v.push(b.value(cx));
    }
    v.into_iter()
        .map(|x| if int { format!("{}", x as u64) } else { format!("{x:?}") })
        .collect()
}

/// Mutations of one scene's text.
fn text_cases(name: &str, path: &Path, text: &str, rng: &mut Stream) -> Vec<Case> {
    let parsed = Scene::parse(text, path).unwrap();
    let cx = spec::Ctx {
        scene: &parsed,
        grid: Some(parsed.grid()),
    };
    let mut out = Vec::new();
    let mut add = |what: String, t: String| {
        out.push(Case {
            what: format!("{name}: {what}"),
            path: path.to_path_buf(),
            text: t,
        })
    };
    let lines: Vec<&str> = text.lines().collect();
    let n = lines.len() as u32;
    // Syntax damage.
    for _ in 0..30 {
        let at = char_floor(text, rng.below(text.len() as u32) as usize);
        add(format!("truncated at byte {at}"), text[..at].to_string());
    }
    for _ in 0..12 {
        let at = rng.below(n) as usize;
        add(format!("line {} deleted", at + 1), with_line(text, at, None));
        let at = rng.below(n) as usize;
        add(
            format!("line {} doubled", at + 1),
            with_line(text, at, Some(&format!("{0}\n{0}", lines[at]))),
        );
    }
    let brackets: Vec<usize> = text.match_indices(['[', ']']).map(|(i, _)| i).collect();
    for _ in 0..12 {
        let at = brackets[rng.below(brackets.len() as u32) as usize];
        let swapped = if &text[at..at + 1] == "[" { "]" } else { "[" };
        add(
            format!("bracket at byte {at} swapped"),
            format!("{}{swapped}{}", &text[..at], &text[at + 1..]),
        );
    }
    for _ in 0..8 {
        let at = char_floor(text, rng.below(text.len() as u32) as usize);
        let junk = ["=", "\"", "{", "\u{0}", "ä", "\n[x]\n", "[[", "#"][rng.below(8) as usize];
        add(
            format!("{junk:?} inserted at byte {at}"),
            format!("{}{junk}{}", &text[..at], &text[at..]),
        );
    }
    let mut table = String::new();
    for (li, l) in lines.iter().enumerate() {
        if l.trim_start().starts_with('[') {
            table = table_of(l);
        }
        let Some((key, value)) = l.split_once('=') else {
            continue;
        };
        let key = key.trim();
        let dotted = if table.is_empty() {
            key.to_string()
        } else {
            format!("{table}.{key}")
        };
        // Every numeric leaf set to each hostile value, and to each end of its key's range.
        let ends = spec::key(&dotted).map(|k| range_ends(k, &cx)).unwrap_or_default();
        for (s, e) in numbers(l) {
            for v in VALUES.iter().map(|v| v.to_string()).chain(ends.iter().cloned()) {
                let new = format!("{}{v}{}", &l[..s], &l[e..]);
                add(
                    format!("line {}: {key}: {} set to {v}", li + 1, &l[s..e]),
                    with_line(text, li, Some(&new)),
                );
            }
        }
        // Wrong types.
        for v in ["\"x\"", "true", "{ a = 1 }", "[]"] {
            add(
                format!("line {}: {key} = {v}", li + 1),
                with_line(text, li, Some(&format!("{key} = {v}"))),
            );
        }
        // Vectors of the wrong length, or with junk after them.
        let value = value.split('#').next().unwrap_or("").trim();
        if let Some(inner) = value.strip_prefix('[').and_then(|v| v.strip_suffix(']')) {
            let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
            let variants = [
                parts[..parts.len().saturating_sub(1)].join(", "),
                format!("{}, 1.0", parts.join(", ")),
                format!("{}, 1.0, \"junk\", true", parts.join(", ")),
                format!("{}, [1]", parts.join(", ")),
            ];
            for v in variants {
                add(
                    format!("line {}: {key} = [{v}]", li + 1),
                    with_line(text, li, Some(&format!("{key} = [{v}]"))),
                );
            }
        }
    }
    // Tables given as arrays or numbers: the table's sections removed, the key set at the top.
    let mut tables: Vec<String> = Vec::new();
    for l in &lines {
        let h = l.trim().trim_start_matches('[').trim_end_matches(']');
        if l.trim_start().starts_with('[') && !h.contains('.') && !tables.iter().any(|t| t == h) {
            tables.push(h.to_string());
        }
    }
    for t in &tables {
        let mut kept = Vec::new();
        let mut skip = false;
        for l in &lines {
            let tl = l.trim();
            if tl.starts_with('[') {
                let h = tl.trim_start_matches('[').trim_end_matches(']');
                skip = h == t || h.starts_with(&format!("{t}."));
            }
            if !skip {
                kept.push(*l);
            }
        }
        let rest = kept.join("\n");
        for v in ["[]", "3", "[1, 2]", "[[]]", "\"x\""] {
            add(format!("{t} = {v}"), format!("{t} = {v}\n{rest}\n"));
        }
    }
    out
}

/// The scene moved `dx` along x (domain, emitters, targets, camera), a
/// keyframe given to each target without one; with `stress`, the attraction
/// at the top of its range and no damping, so control particles overshoot
/// the domain's far faces on the first frame.
fn translated(text: &str, dx: f64, stress: bool) -> String {
    let moved = ["min", "max", "center", "position", "camera_position", "camera_look_at"];
    let mut out: Vec<String> = Vec::new();
    let mut in_target = false;
    let mut has_keyframe = false;
    let close_target = |out: &mut Vec<String>, in_target: bool, has: bool| {
        if in_target && !has {
            out.push(format!("[[target.keyframe]]\nframe = 0\nposition = [{dx:?}, 0.0, 0.0]"));
        }
    };
    for l in text.lines() {
        let t = l.trim();
        if t.starts_with('[') {
            if t != "[[target.keyframe]]" && t != "[[target.mesh_keyframe]]" {
                close_target(&mut out, in_target, has_keyframe);
                in_target = t == "[[target]]";
                has_keyframe = false;
            }
            has_keyframe |= t == "[[target.keyframe]]";
        }
        let mut line = l.to_string();
        if let Some((k, v)) = l.split_once('=') {
            let k = k.trim();
            let inner = v.split('#').next().unwrap_or("").trim();
            if moved.contains(&k) {
                if let Some(nums) = inner.strip_prefix('[').and_then(|v| v.strip_suffix(']')) {
                    let mut p: Vec<f64> = nums.split(',').filter_map(|x| x.trim().parse().ok()).collect();
                    if p.len() == 3 {
                        p[0] += dx;
                        line = format!("{k} = [{:?}, {:?}, {:?}]", p[0], p[1], p[2]);
                    }
                }
            }
            if stress && matches!(k, "attraction" | "damping") {
                continue;
            }
        }
        out.push(line);
        if stress && t == "[control]" {
            out.push("attraction = 10000.0\ndamping = 0.0".into());
        }
    }
    close_target(&mut out, in_target, has_keyframe);
    out.join("\n") + "\n"
}

/// Broken versions of an OBJ file's text (or bytes).
/// `obj` with every line that starts with `prefix` replaced by `line`.
fn every_line(obj: &str, prefix: &str, line: &str) -> Vec<u8> {
    obj.lines()
        .map(|l| if l.starts_with(prefix) { line } else { l })
        .collect::<Vec<_>>()
        .join("\n")
        .into_bytes()
}

fn obj_breakages(obj: &str, rng: &mut Stream) -> Vec<(String, Vec<u8>)> {
    let verts = obj.lines().filter(|l| l.starts_with("v ")).count();
    let first_face = obj.lines().position(|l| l.starts_with("f ")).unwrap_or(0);
    let first_vert = obj.lines().position(|l| l.starts_with("v ")).unwrap_or(0);
    let face = |f: &str| with_line(obj, first_face, Some(f));
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    for _ in 0..4 {
        let at = char_floor(obj, rng.below(obj.len() as u32) as usize);
        out.push((format!("truncated at byte {at}"), obj.as_bytes()[..at].to_vec()));
    }
    let v = |s: &str| with_line(obj, first_vert, Some(s)).into_bytes();
    out.push(("a NaN vertex".into(), v("v nan 0 0")));
    out.push(("an infinite vertex".into(), v("v inf 0 0")));
    out.push(("a vertex at 3.4e38".into(), v("v 3.4e38 3.4e38 -3.4e38")));
    out.push(("a vertex at 1e30".into(), v("v 1e30 0 0")));
    out.push(("a vertex of two numbers".into(), v("v 1 2")));
    out.push((
        "a face past the last vertex".into(),
        face(&format!("f 1 2 {}", verts + 5)).into_bytes(),
    ));
    out.push((
        "a face with a negative index past the start".into(),
        face(&format!("f 1 2 -{}", verts + 5)).into_bytes(),
    ));
    out.push(("a face with index 0".into(), face("f 0 1 2").into_bytes()));
    out.push((
        "a face with a huge index".into(),
        face("f 1 2 99999999999999999999").into_bytes(),
    ));
    out.push(("a face of one corner".into(), face("f 1").into_bytes()));
    out.push(("a face of junk".into(), face("f a b c").into_bytes()));
    out.push((
        "a face with texture and normal indices past the end".into(),
        face("f 1/99/99 2/99/99 3/99/99").into_bytes(),
    ));
    out.push((
        "a face of a thousand corners".into(),
        face(&format!(
            "f {}",
            (1..=1000)
                .map(|i| (i % verts.max(1) + 1).to_string())
                .collect::<Vec<_>>()
                .join(" ")
        ))
        .into_bytes(),
    ));
    out.push((
        "CRLF line ends and a BOM".into(),
        format!("\u{feff}{}", obj.replace('\n', "\r\n")).into_bytes(),
    ));
    out.push(("one vertex and one face".into(), b"v 0 0 0\nf 1 1 1\n".to_vec()));
    out.push(("one vertex".into(), b"v 0 0 0\n".to_vec()));
    out.push(("an empty file".into(), Vec::new()));
    out.push((
        "binary junk".into(),
        (0..4096u32).map(|i| (wisp::rng::mix(i) >> 24) as u8).collect(),
    ));
    out.push(("every face degenerate".into(), every_line(obj, "f ", "f 1 1 2")));
    out.push((
        "every vertex at one point".into(),
        every_line(obj, "v ", "v 0.1 0.1 0.1"),
    ));
    out.push((
        "an extra unused vertex".into(),
        format!("{obj}\nv 9 9 9\n").into_bytes(),
    ));
    out.push((
        "no faces".into(),
        obj.lines()
            .filter(|l| !l.starts_with("f "))
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
    ));
    out
}

/// Broken meshes for a mesh scene: each mesh file it names, broken each way.
fn mesh_cases(name: &str, path: &Path, text: &str, rng: &mut Stream, dir: &Path) -> Vec<Case> {
    let mut out = Vec::new();
    let files: Vec<String> = text
        .lines()
        .filter_map(|l| {
            let (k, v) = l.split_once('=')?;
            matches!(k.trim(), "mesh" | "file").then(|| v.trim().trim_matches('"').to_string())
        })
        .collect();
    for (fi, rel) in files.iter().enumerate() {
        let obj = std::fs::read_to_string(Path::new(SCENES).join(rel)).unwrap();
        for (bi, (what, bytes)) in obj_breakages(&obj, rng).into_iter().enumerate() {
            let p = dir.join(format!("{name}-{fi}-{bi}.obj"));
            std::fs::write(&p, bytes).unwrap();
            out.push(Case {
                what: format!("{name}: {rel}: {what}"),
                path: path.to_path_buf(),
                text: text.replace(&format!("\"{rel}\""), &format!("{:?}", p.display().to_string())),
            });
        }
    }
    out
}

/// A mesh scene with every OBJ it names scaled by `f` and every keyframe
/// scale by 1/f: the same scene in world space, with extreme local coordinates.
fn scaled_mesh_case(name: &str, path: &Path, text: &str, f: f64, dir: &Path) -> Case {
    let mut text = text.to_string();
    let files: Vec<String> = text
        .lines()
        .filter_map(|l| {
            let (k, v) = l.split_once('=')?;
            matches!(k.trim(), "mesh" | "file").then(|| v.trim().trim_matches('"').to_string())
        })
        .collect();
    for (fi, rel) in files.iter().enumerate() {
        let obj = std::fs::read_to_string(Path::new(SCENES).join(rel)).unwrap();
        let scaled: Vec<String> = obj
            .lines()
            .map(|l| match l.strip_prefix("v ") {
                Some(v) => {
                    let c: Vec<String> = v
                        .split_whitespace()
                        .map(|x| format!("{:e}", x.parse::<f64>().unwrap() * f))
                        .collect();
                    format!("v {}", c.join(" "))
                }
                None => l.to_string(),
            })
            .collect();
        let p = dir.join(format!("{name}-scaled-{f:e}-{fi}.obj"));
        std::fs::write(&p, scaled.join("\n")).unwrap();
        text = text.replace(&format!("\"{rel}\""), &format!("{:?}", p.display().to_string()));
    }
    let text = text
        .lines()
        .map(|l| match l.strip_prefix("scale = ") {
            Some(v) => format!("scale = {:e}", v.trim().parse::<f64>().unwrap() / f),
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    Case {
        what: format!("{name}: meshes scaled by {f:e}, keyframe scales by 1/{f:e}"),
        path: path.to_path_buf(),
        text,
    }
}

/// The accepted scene made cheap: few markers, control particles and vortices, small images.
/// (The sweep below runs every case shrunk; `top_of_range_values_really_run`
/// runs the keys this clamps at their real top values.)
fn shrink(s: &mut Scene) {
    shrink_except(s, "")
}

/// [`shrink`], leaving the key `keep` (dotted, as in the key table) as it is.
fn shrink_except(s: &mut Scene, keep: &str) {
    let k = |name: &str| name != keep;
    for e in &mut s.emitters {
        if k("emitter[].markers") {
            e.markers = e.markers.min(256);
        }
        if k("emitter[].rate") {
            e.rate = e.rate.min(e.markers);
        }
    }
    let total = s.total_markers();
    if k("control.count") {
        s.control.count = s.control.count.min(32).min(total as u32);
    }
    if k("control.darts") {
        s.control.darts = s.control.darts.min(2048);
    }
    if k("control.swaps") {
        s.control.swaps = s.control.swaps.min(256);
    }
    if k("redistribute.count") {
        s.redistribute.count = s.redistribute.count.min(256);
    }
    if let Some(t) = &mut s.turbulence {
        if k("turbulence.capacity") {
            t.capacity = t.capacity.min(64);
        }
        if k("turbulence.spawn_darts") {
            t.spawn_darts = t.spawn_darts.min(64);
        }
    }
    if let Some(r) = &mut s.render {
        if k("render.width") {
            r.width = r.width.min(32);
        }
        if k("render.height") {
            r.height = r.height.min(32);
        }
        if k("render.shadow_resolution") {
            r.shadow_resolution = r.shadow_resolution.min(64);
        }
    }
}

/// The shipped scene files, sorted.
fn shipped_scenes() -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(SCENES)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    paths
}

/// The keys [`shrink`] clamps.
const CLAMPED: [&str; 11] = [
    "emitter[].markers",
    "emitter[].rate",
    "control.count",
    "control.darts",
    "control.swaps",
    "redistribute.count",
    "turbulence.capacity",
    "turbulence.spawn_darts",
    "render.width",
    "render.height",
    "render.shadow_resolution",
];

/// Each key the sweep clamps, set to the top of its range in the first
/// shipped scene that has it, and run for one frame with that key as set
/// (the rest shrunk): it must run with finite stats, or be refused before
/// allocating by the memory check (a message naming what did not fit),
/// never panic or abort.
#[test]
fn top_of_range_values_really_run() {
    let paths = shipped_scenes();
    let mut ran = Vec::new();
    for key in CLAMPED {
        let k = spec::key(key).unwrap_or_else(|| panic!("{key} is not in the key table"));
        let found = paths.iter().find_map(|p| {
            let text = base(p);
            let parsed = Scene::parse(&text, p).unwrap();
            let cx = spec::Ctx {
                scene: &parsed,
                grid: Some(parsed.grid()),
            };
            // A key with no upper bound ("any") gets the largest TOML integer.
            let top = match k.valid {
                spec::Valid::Range { hi: Some(_), .. } => range_ends(k, &cx).pop()?,
                _ => "9223372036854775807".to_string(),
            };
            let mut table = String::new();
            for (li, l) in text.lines().enumerate() {
                if l.trim_start().starts_with('[') {
                    table = table_of(l);
                }
                let Some((name, _)) = l.split_once('=') else { continue };
                if format!("{table}.{}", name.trim()) == key {
                    let new = format!("{} = {top}", name.trim());
                    return Some((p.clone(), with_line(&text, li, Some(&new)), top));
                }
            }
            // Not set in this scene: add it under its table's first header.
            let (tab, leaf) = key.rsplit_once('.').unwrap();
            let at = text
                .lines()
                .position(|l| l.trim_start().starts_with('[') && table_of(l) == tab)?;
            let line = text.lines().nth(at).unwrap();
            Some((
                p.clone(),
                with_line(&text, at, Some(&format!("{line}\n{leaf} = {top}"))),
                top,
            ))
        });
        let (path, text, top) = found.unwrap_or_else(|| panic!("no shipped scene sets {key}"));
        let what = format!("{}: {key} = {top}", path.display());
        if key == "emitter[].markers" {
            // The memory check decides this one: run as `wisp run` under an
            // address-space limit, so an estimate too low ends in the child
            // (a refused allocation), not in this test process.
            let d = std::env::temp_dir().join(format!("wisp-top-{}", std::process::id()));
            std::fs::create_dir_all(&d).unwrap();
            let file = d.join("top.toml");
            // Mesh paths in the scene are relative to the shipped scene's folder.
            std::fs::write(&file, text.replace("\"meshes/", &format!("\"{SCENES}/meshes/"))).unwrap();
            let o = std::process::Command::new("sh")
                .arg("-c")
                .arg("ulimit -v 8000000; exec \"$0\" run \"$1\" --backend cpu --frames 1 --no-render --out \"$2\"")
                .arg(env!("CARGO_BIN_EXE_wisp"))
                .arg(&file)
                .arg(d.join("out"))
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&o.stderr).to_string();
            assert_eq!(o.status.code(), Some(2), "{what}: {err}");
            assert!(err.contains("memory") && !err.contains("panicked"), "{what}: {err}");
            ran.push(format!("{what}: refused before allocating ({})", err.trim()));
            let _ = std::fs::remove_dir_all(&d);
            continue;
        }
        let mut scene = match Scene::parse(&text, &path) {
            Ok(s) => s,
            // The top of a range can still fail a cross-key check (a rate
            // above the markers): then the refusal must name the key.
            Err(e) => {
                let m = e.to_string();
                assert!(
                    m.contains(key.split('.').next_back().unwrap()),
                    "{what}: refused without the key: {m}"
                );
                ran.push(format!("{what}: refused ({m})"));
                continue;
            }
        };
        shrink_except(&mut scene, key);
        let t0 = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| {
            Simulation::cpu(&scene).and_then(|mut sim| {
                sim.step()?;
                sim.stats()
            })
        }));
        match r {
            Err(_) => panic!("{what}: panicked"),
            Ok(Ok(st)) => {
                assert!(
                    st.energy.is_finite() && st.inside_fraction.is_finite() && st.nan_count == 0,
                    "{what}: {st:?}"
                );
                ran.push(format!("{what}: ran in {:.1} s", t0.elapsed().as_secs_f64()));
            }
            Ok(Err(e @ (WispError::HostMemory { .. } | WispError::TooLarge { .. }))) => {
                ran.push(format!("{what}: refused before allocating ({e})"));
            }
            Ok(Err(e)) => panic!("{what}: accepted, then failed: {e}"),
        }
    }
    eprintln!("{}", ran.join("\n"));
}

enum Outcome {
    Ran,
    /// The message.
    Refused(String),
    Bad(String),
}

fn run(case: &Case) -> Outcome {
    let scene = match Scene::parse(&case.text, &case.path) {
        Ok(s) => s,
        Err(e) => return refusal(case, e),
    };
    let mut scene = scene;
    shrink(&mut scene);
    let stats = Simulation::cpu(&scene).and_then(|mut sim| {
        sim.step()?;
        sim.stats()
    });
    match stats {
        Err(e) => Outcome::Bad(format!("accepted, then the run failed: {e}")),
        Ok(st) => {
            let mut fields = vec![st.energy, st.inside_fraction, st.mean_abs_sdf, st.mean_marker_speed];
            fields.extend(st.mean_vorticity);
            fields.extend(st.vortex_energy);
            if fields.iter().all(|x| x.is_finite()) && st.nan_count == 0 {
                Outcome::Ran
            } else {
                Outcome::Bad(format!("accepted, and one frame gave non-finite stats: {st:?}"))
            }
        }
    }
}

/// A refusal must be a scene error naming the scene file, and the key or the line.
fn refusal(case: &Case, e: WispError) -> Outcome {
    let m = e.to_string();
    match &e {
        WispError::Scene { file, key, line, .. }
            if file == &case.path
                && m.starts_with(&case.path.display().to_string())
                && (!key.is_empty() || line.is_some()) =>
        {
            Outcome::Refused(m)
        }
        _ => Outcome::Bad(format!("refused without naming the file and the key: {m}")),
    }
}

#[test]
fn hostile_scenes_and_meshes_never_panic() {
    let dir = std::env::temp_dir().join(format!("wisp-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let paths = shipped_scenes();
    assert!(paths.len() >= 9, "the shipped scenes");
    let mut rng = Stream::new(0x5eed_0016, 16);
    let mut cases = Vec::new();
    for p in &paths {
        let name = p.file_stem().unwrap().to_string_lossy().to_string();
        let text = base(p);
        let mut mutated = text_cases(&name, p, &text, &mut rng);
        if text.contains("shape = \"mesh\"") {
            // Loading meshes makes these cases slow; the keys they share with
            // the other scenes are covered there, so a seeded half is enough.
            mutated.retain(|_| rng.below(2) == 0);
        }
        cases.extend(mutated);
        for dx in [1e3, 3e3, 2e4, 99_990.0] {
            for stress in [false, true] {
                cases.push(Case {
                    what: format!(
                        "{name}: moved {dx} along x{}",
                        if stress { ", full attraction" } else { "" }
                    ),
                    path: p.clone(),
                    text: translated(&text, dx, stress),
                });
            }
        }
        if name == "sphere" {
            // Many keyframes over many frames: the check poses every frame.
            let mut t: String = text
                .lines()
                .map(|l| {
                    if l.starts_with("frames =") {
                        "frames = 1000000"
                    } else {
                        l
                    }
                })
                .collect::<Vec<_>>()
                .join("\n");
            for i in 1..=20_000 {
                t.push_str(&format!(
                    "\n[[target.keyframe]]\nframe = {}\nposition = [0.0, 0.1, 0.0]\n",
                    i * 50
                ));
            }
            cases.push(Case {
                what: format!("{name}: 20000 keyframes over 1000000 frames"),
                path: p.clone(),
                text: t,
            });
        }
        if text.contains("shape = \"mesh\"") {
            cases.extend(mesh_cases(&name, p, &text, &mut rng, &dir));
            for f in [1e-6, 1e6, 1e8, 1e15, 1e30] {
                cases.push(scaled_mesh_case(&name, p, &text, f, &dir));
            }
        }
    }
    assert!(cases.len() >= 1000, "{} cases", cases.len());

    // Cases run on worker threads, each under catch_unwind; the main thread
    // watches for a case that runs past the limit.
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 8);
    let running: Mutex<Vec<Option<(usize, Instant)>>> = Mutex::new(vec![None; workers]);
    let (tx, rx) = mpsc::channel::<(usize, Outcome, Duration)>();
    let mut outcomes: Vec<Option<Outcome>> = (0..cases.len()).map(|_| None).collect();
    let mut times = vec![Duration::ZERO; cases.len()];
    let hang = std::thread::scope(|sc| {
        for w in 0..workers {
            let (tx, next, running, cases) = (tx.clone(), &next, &running, &cases);
            sc.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= cases.len() {
                    running.lock().unwrap()[w] = None;
                    return;
                }
                let t0 = Instant::now();
                running.lock().unwrap()[w] = Some((i, t0));
                let o = catch_unwind(AssertUnwindSafe(|| run(&cases[i]))).unwrap_or_else(|p| {
                    let msg = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    Outcome::Bad(format!("panicked: {msg}"))
                });
                if tx.send((i, o, t0.elapsed())).is_err() {
                    return;
                }
            });
        }
        drop(tx);
        let mut done = 0;
        while done < cases.len() {
            match rx.recv_timeout(Duration::from_millis(500)) {
                Ok((i, o, t)) => {
                    outcomes[i] = Some(o);
                    times[i] = t;
                    done += 1;
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            let slow = running
                .lock()
                .unwrap()
                .iter()
                .flatten()
                .find(|(_, t)| t.elapsed() > CASE_LIMIT)
                .map(|(i, _)| *i);
            if let Some(i) = slow {
                // A hung thread cannot be stopped: report it and end the test.
                return Some(i);
            }
        }
        None
    });
    if let Some(i) = hang {
        panic!(
            "case {i} ran past {CASE_LIMIT:?} (a hang): {}\n{}",
            cases[i].what, cases[i].text
        );
    }
    let (mut ran, mut refused) = (0, 0);
    let mut bad = Vec::new();
    // WISP_HOSTILE_LIST=word lists the cases whose description contains it, and their outcomes.
    let list = std::env::var("WISP_HOSTILE_LIST").ok();
    for (c, o) in cases.iter().zip(&outcomes) {
        if list.as_ref().is_some_and(|w| c.what.contains(w.as_str())) {
            let o = match o {
                Some(Outcome::Ran) => "ran".to_string(),
                Some(Outcome::Refused(m) | Outcome::Bad(m)) => m.clone(),
                None => "-".into(),
            };
            eprintln!("{}: {o}", c.what);
        }
        match o {
            Some(Outcome::Ran) => ran += 1,
            Some(Outcome::Refused(_)) => refused += 1,
            Some(Outcome::Bad(why)) => bad.push(format!("{}: {why}", c.what)),
            None => bad.push(format!("{}: no outcome", c.what)),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    // Where the time goes, per scene.
    let mut per: Vec<(String, usize, Duration)> = Vec::new();
    for (c, t) in cases.iter().zip(&times) {
        let name = c.what.split(':').next().unwrap_or("").to_string();
        match per.iter_mut().find(|(n, _, _)| *n == name) {
            Some(e) => {
                e.1 += 1;
                e.2 += *t;
            }
            None => per.push((name, 1, *t)),
        }
    }
    for (n, k, t) in &per {
        eprintln!("  {n}: {k} cases, {:.1} s", t.as_secs_f64());
    }
    eprintln!(
        "{} hostile cases in {:.1} s on {workers} threads: {ran} ran one frame, {refused} refused, {} bad",
        cases.len(),
        started.elapsed().as_secs_f64(),
        bad.len()
    );
    assert!(
        ran > 100 && refused > 500,
        "{ran} ran, {refused} refused: the mutations should do both"
    );
    assert!(bad.is_empty(), "{} bad cases:\n{}", bad.len(), bad.join("\n"));
}

/// A scene read in a thread, with a limit: a parse that runs past it is a hang.
fn parse_within(text: String, limit: Duration) -> Result<Scene, WispError> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(Scene::parse(&text, Path::new("hostile.toml")));
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("parsing took more than {limit:?}"))
}

/// The last classes of the hostile round: loading is bounded on any input
/// (keys of half a million dotted parts, brackets nested as deep), paths are
/// taken as the OS gives them, and a message about one key made invalid by
/// another names both.
#[test]
fn deep_keys_deep_nesting_raw_paths_and_cross_key_messages() {
    let sphere = std::fs::read_to_string(Path::new(SCENES).join("sphere.toml")).unwrap();
    // Keys: a header, a dotted key, one in an inline table.
    let deep = vec!["a"; 500_000].join(".");
    for (what, text) in [
        ("a table header", format!("{sphere}\n[{deep}]\nx = 1\n")),
        ("an array-of-tables header", format!("{sphere}\n[[{deep}]]\nx = 1\n")),
        ("a dotted key", format!("{deep} = 1\n{sphere}")),
        ("a key in an inline table", format!("x = {{ {deep} = 1 }}\n{sphere}")),
        (
            "arrays nested 100000 deep",
            format!("x = {}1{}\n{sphere}", "[".repeat(100_000), "]".repeat(100_000)),
        ),
        (
            "inline tables nested 100000 deep",
            format!("x = {}{}\n{sphere}", "{ a = ".repeat(100_000), "}".repeat(100_000)),
        ),
    ] {
        let t0 = Instant::now();
        let e = parse_within(text, CASE_LIMIT).expect_err(what);
        let m = e.to_string();
        assert!(matches!(e, WispError::Scene { line: Some(_), .. }), "{what}: {m}");
        assert!(m.len() < 400, "{what}: a message of {} bytes", m.len());
        assert!(m.contains("dotted parts") || m.contains("nested"), "{what}: {m}");
        eprintln!("{what}: refused in {:?}: {m}", t0.elapsed());
    }
    // Long but legal: a thousand keyframes parse.
    let mut t = sphere.clone();
    for i in 1..=1000 {
        t.push_str(&format!(
            "\n[[target.keyframe]]\nframe = {}\nposition = [0.0, 0.1, 0.0]\n",
            i * 10
        ));
    }
    let t = t.replace("frames = 90", "frames = 20000");
    parse_within(t, CASE_LIMIT).expect("a thousand keyframes");

    // A cross-key refusal names the key the user changed and the one it broke.
    let moved = sphere.replace("min = [-1.0, -1.0, -1.0]", "min = [0.0, -1.0, -1.0]");
    let m = Scene::parse(&moved, Path::new("sphere.toml")).unwrap_err().to_string();
    assert!(m.contains("emitter[0].center") && m.contains("domain.min"), "{m}");
    let late = sphere.replace("markers = 200000", "markers = 200000\nstart_frame = 95");
    let m = Scene::parse(&late, Path::new("sphere.toml")).unwrap_err().to_string();
    assert!(m.contains("emitter[0].start_frame") && m.contains("frames = 90"), "{m}");
}

/// A scene path that is not UTF-8 (legal on Unix) runs, checkpoints and
/// resumes, named as the OS gave it.
#[cfg(unix)]
#[test]
fn a_scene_path_that_is_not_utf8_runs_and_resumes() {
    use std::os::unix::ffi::OsStrExt;
    let dir = std::env::temp_dir().join(format!("wisp-raw-path-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let name = std::ffi::OsStr::from_bytes(b"sc\xffene.toml");
    let scene = dir.join(name);
    let text = std::fs::read_to_string(Path::new(SCENES).join("sphere.toml"))
        .unwrap()
        .replace("markers = 200000", "markers = 5000")
        .replace("count = 8000", "count = 300");
    std::fs::write(&scene, text).unwrap();
    let out = dir.join("out");
    let wisp = || std::process::Command::new(env!("CARGO_BIN_EXE_wisp"));
    let o = wisp()
        .arg("run")
        .arg(&scene)
        .args([
            "--backend",
            "cpu",
            "--no-render",
            "--frames",
            "..3",
            "--no-timing",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let o = wisp()
        .args(["run", "--resume"])
        .arg(&out)
        .args(["--frames", "..6"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resumed from"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("stats.jsonl"))
            .unwrap()
            .lines()
            .count(),
        6
    );
    let _ = std::fs::remove_dir_all(&dir);
}
