//! Checkpoints: the whole simulation state at a frame, in one file written
//! whole or not at all, from which a run continues to the same bytes it would
//! have written had it never stopped.
//!
//! A file is `MAGIC`, the format version, a JSON header ([`Meta`]: the frame,
//! the scene's fingerprint, the backend, the run's options, the stats lines so
//! far), then the state sections of `sim::state` (name, length, bytes), then
//! an FNV-1a checksum of everything before it. A file from another format
//! version, a damaged or truncated file, or one from another scene is refused
//! with a message saying which.

use crate::error::{Result, WispError};
use crate::scene::Scene;
use crate::sim::Simulation;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

pub const MAGIC: &[u8; 8] = b"WISPCKPT";
/// Raised whenever the file layout or the state sections change.
pub const VERSION: u32 = 1;

/// A checkpoint's header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// The next frame to run (frames 0 .. frame have run).
    pub frame: u32,
    /// [`fingerprint`] of the scene the state belongs to.
    pub scene_fingerprint: u64,
    /// "gpu", "cpu" or "twin".
    pub backend: String,
    /// The options of the run that wrote it (for `wisp run --resume`).
    pub run: serde_json::Value,
    /// stats.jsonl lines of frames 0 .. frame.
    pub stats: Vec<String>,
}

/// 64-bit FNV-1a.
#[derive(Clone, Copy)]
pub struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn value(&self) -> u64 {
        self.0
    }
}

/// What identifies a scene's simulation: every parsed value (the loaded
/// meshes' contents included) except the frame count, which only says where
/// a run stops, and the files' paths.
pub fn fingerprint(scene: &Scene) -> u64 {
    let mut s = scene.clone();
    s.frames = 0;
    s.path = PathBuf::new();
    // Mesh contents count; where the files were found from does not (a
    // resumed run loads the scene by its absolute path).
    for t in &mut s.targets {
        if let Some(m) = &t.loaded {
            let mut m = (**m).clone();
            m.mesh.path = PathBuf::new();
            t.loaded = Some(std::sync::Arc::new(m));
        }
    }
    for e in &mut s.emitters {
        if let Some(m) = &e.loaded {
            let mut m = (**m).clone();
            m.mesh.path = PathBuf::new();
            e.loaded = Some(std::sync::Arc::new(m));
        }
    }
    let mut h = Fnv::default();
    h.update(format!("{s:?}").as_bytes());
    h.value()
}

fn corrupt(path: &Path, what: impl std::fmt::Display) -> WispError {
    WispError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not a usable wisp checkpoint: {what}"),
        ),
    }
}

/// A writer that also checksums what passes through.
struct Summed<W> {
    w: W,
    h: Fnv,
}

impl<W: Write> Write for Summed<W> {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let n = self.w.write(b)?;
        self.h.update(&b[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

/// Write the simulation's whole state at its current frame to `path`, whole
/// or not at all (a temporary file, synced, then renamed). Sections are read
/// back one at a time, so memory holds at most one of them.
pub fn write(path: &Path, sim: &mut Simulation, meta: &Meta) -> Result<()> {
    let header = serde_json::to_vec(meta).map_err(|e| WispError::invalid("checkpoint", e, "a serialisable header"))?;
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| WispError::Io {
            path: d.to_path_buf(),
            source: e,
        })?;
    }
    let sections = sim.state_sections();
    crate::export::write_atomic_with(path, |w| {
        let mut s = Summed { w, h: Fnv::default() };
        let io = |e: std::io::Error| WispError::Io {
            path: path.to_path_buf(),
            source: e,
        };
        s.write_all(MAGIC).map_err(io)?;
        s.write_all(&VERSION.to_le_bytes()).map_err(io)?;
        s.write_all(&(header.len() as u64).to_le_bytes()).map_err(io)?;
        s.write_all(&header).map_err(io)?;
        s.write_all(&(sections.len() as u32).to_le_bytes()).map_err(io)?;
        for sec in &sections {
            let bytes = sim.read_state(sec)?;
            s.write_all(&(sec.name.len() as u32).to_le_bytes()).map_err(io)?;
            s.write_all(sec.name.as_bytes()).map_err(io)?;
            s.write_all(&(bytes.len() as u64).to_le_bytes()).map_err(io)?;
            s.write_all(&bytes).map_err(io)?;
        }
        let sum = s.h.value();
        s.w.write_all(&sum.to_le_bytes()).map_err(io)?;
        Ok(())
    })
}

/// A reader that checksums what it reads.
struct Checked<R> {
    r: R,
    h: Fnv,
}

impl<R: Read> Checked<R> {
    fn exact(&mut self, n: usize, path: &Path, what: &str) -> Result<Vec<u8>> {
        let mut v = Vec::new();
        v.try_reserve_exact(n)
            .map_err(|_| corrupt(path, format!("{what} of {n} bytes does not fit in memory")))?;
        v.resize(n, 0);
        self.r
            .read_exact(&mut v)
            .map_err(|_| corrupt(path, format!("truncated in {what}")))?;
        self.h.update(&v);
        Ok(v)
    }
    fn u32(&mut self, path: &Path, what: &str) -> Result<u32> {
        let b = self.exact(4, path, what)?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }
    fn u64(&mut self, path: &Path, what: &str) -> Result<u64> {
        let b = self.exact(8, path, what)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }
}

type Opened = (Checked<std::io::BufReader<std::fs::File>>, Meta, u64);

fn open(path: &Path) -> Result<Opened> {
    open_classified(path).map_err(|(e, _)| e)
}

/// [`open`], its error marked `true` when the file is damage (cut short, a
/// header that does not parse) rather than unreadable, not a checkpoint, or
/// of another format version.
fn open_classified(path: &Path) -> std::result::Result<Opened, (WispError, bool)> {
    let other = |e| (e, false);
    let damaged = |e| (e, true);
    let f = std::fs::File::open(path)
        .map_err(|e| WispError::Io {
            path: path.to_path_buf(),
            source: e,
        })
        .map_err(other)?;
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let mut r = Checked {
        r: std::io::BufReader::new(f),
        h: Fnv::default(),
    };
    let magic = r.exact(8, path, "the file's magic").map_err(damaged)?;
    if magic != MAGIC {
        return Err(other(corrupt(path, "it does not start with WISPCKPT")));
    }
    let version = r.u32(path, "the version").map_err(damaged)?;
    if version != VERSION {
        return Err(other(corrupt(
            path,
            format!("it has format version {version}; this wisp reads version {VERSION} (start the run again)"),
        )));
    }
    let hl = r.u64(path, "the header length").map_err(damaged)?;
    if hl > len {
        return Err(damaged(corrupt(path, "header length past the end of the file")));
    }
    let header = r.exact(hl as usize, path, "the header").map_err(damaged)?;
    let meta: Meta = serde_json::from_slice(&header).map_err(|e| damaged(corrupt(path, format!("header: {e}"))))?;
    Ok((r, meta, len))
}

/// The header of a checkpoint (the state is not read).
pub fn read_meta(path: &Path) -> Result<Meta> {
    Ok(open(path)?.1)
}

/// Load a checkpoint into `sim`, which must simulate the same scene (by
/// fingerprint) with the same state layout; `sim`'s frame becomes the
/// checkpoint's. Every byte is checked against the file's checksum before
/// the state is used.
pub fn restore(path: &Path, sim: &mut Simulation) -> Result<Meta> {
    let (mut r, meta, len) = open(path)?;
    let want = fingerprint(sim.scene());
    if meta.scene_fingerprint != want {
        return Err(corrupt(
            path,
            "it was written for another scene (or another seed, render setting or --set override); resume with the scene and options that wrote it",
        ));
    }
    let expected = sim.state_sections();
    let n = r.u32(path, "the section count")? as usize;
    if n != expected.len() {
        return Err(corrupt(
            path,
            format!("{n} state sections; this simulation has {}", expected.len()),
        ));
    }
    // Read and check everything first, then write: a bad file changes nothing.
    let mut data = Vec::with_capacity(n);
    for sec in &expected {
        let nl = r.u32(path, "a section name")? as usize;
        if nl > 256 {
            return Err(corrupt(path, "a section name is too long"));
        }
        let name = String::from_utf8(r.exact(nl, path, "a section name")?)
            .map_err(|_| corrupt(path, "a section name is not UTF-8"))?;
        let bytes = r.u64(path, "a section length")?;
        if name != sec.name || bytes != sec.bytes || bytes > len {
            return Err(corrupt(
                path,
                format!(
                    "section {name} ({bytes} bytes) where this simulation has {} ({} bytes)",
                    sec.name, sec.bytes
                ),
            ));
        }
        data.push(r.exact(bytes as usize, path, &name)?);
    }
    let sum = r.h.value();
    let mut tail = [0u8; 8];
    r.r.read_exact(&mut tail)
        .map_err(|_| corrupt(path, "truncated before its checksum"))?;
    if u64::from_le_bytes(tail) != sum {
        return Err(corrupt(path, "its checksum does not match (the file is damaged)"));
    }
    for (sec, bytes) in expected.iter().zip(&data) {
        sim.write_state(sec, bytes)?;
    }
    sim.set_frame(meta.frame);
    Ok(meta)
}

/// Read all of `path` and check its layout and checksum without keeping the
/// state (sections are streamed through the checksum). `Ok` is the header of
/// a whole file; `Err((e, damaged))` says why not, `damaged` when the file is
/// cut short or its bytes do not match (what a kill or a crash during a write
/// leaves), rather than a file of another format version or not a checkpoint.
pub fn verify(path: &Path) -> std::result::Result<Meta, (WispError, bool)> {
    let (mut r, meta, len) = open_classified(path)?;
    let damaged = |e| (e, true);
    let n = r.u32(path, "the section count").map_err(damaged)?;
    let mut buf = vec![0u8; 1 << 20];
    for _ in 0..n {
        let nl = r.u32(path, "a section name").map_err(damaged)? as usize;
        if nl > 256 {
            return Err(damaged(corrupt(path, "a section name is too long")));
        }
        r.exact(nl, path, "a section name").map_err(damaged)?;
        let mut left = r.u64(path, "a section length").map_err(damaged)?;
        if left > len {
            return Err(damaged(corrupt(path, "truncated: a section longer than the file")));
        }
        while left > 0 {
            let k = left.min(buf.len() as u64) as usize;
            r.r.read_exact(&mut buf[..k])
                .map_err(|_| damaged(corrupt(path, "truncated in a state section")))?;
            r.h.update(&buf[..k]);
            left -= k as u64;
        }
    }
    let sum = r.h.value();
    let mut tail = [0u8; 8];
    r.r.read_exact(&mut tail)
        .map_err(|_| damaged(corrupt(path, "truncated before its checksum")))?;
    if u64::from_le_bytes(tail) != sum {
        return Err(damaged(corrupt(
            path,
            "its checksum does not match (the file is damaged)",
        )));
    }
    Ok(meta)
}

/// The latest whole checkpoint in `dir` at or before `frame` (any when
/// None). One cut short or damaged (a run killed while writing it, a crash)
/// is passed over for the one before it, and `say` is told so; a checkpoint
/// of another format version is an error, as is finding none.
pub fn latest_usable(dir: &Path, at_or_before: Option<u32>, say: &mut dyn FnMut(&str)) -> Result<(PathBuf, Meta)> {
    let mut last_damage = None;
    for (_, path) in list(dir)
        .into_iter()
        .rev()
        .filter(|(f, _)| at_or_before.is_none_or(|a| *f <= a))
    {
        match verify(&path) {
            Ok(meta) => return Ok((path, meta)),
            Err((e, true)) => {
                say(&format!("wisp: passing over {e}; trying the checkpoint before it"));
                last_damage = Some(e);
            }
            Err((e, false)) => return Err(e),
        }
    }
    Err(last_damage.unwrap_or_else(|| WispError::Io {
        path: dir.join("checkpoint"),
        source: std::io::Error::new(
            std::io::ErrorKind::NotFound,
            match at_or_before {
                Some(f) => format!("no checkpoint at or before frame {f} to resume from"),
                None => "no checkpoint to resume from".to_string(),
            },
        ),
    }))
}

/// Delete all but the newest `keep` checkpoints of `dir` (0 keeps all).
/// Called after a checkpoint is written whole, so the newest is never lost.
pub fn prune(dir: &Path, keep: u32) -> Result<()> {
    if keep == 0 {
        return Ok(());
    }
    let all = list(dir);
    let drop = all.len().saturating_sub(keep as usize);
    for (_, p) in &all[..drop] {
        std::fs::remove_file(p).map_err(|e| WispError::Io {
            path: p.clone(),
            source: e,
        })?;
    }
    Ok(())
}

/// `DIR/checkpoint/NNNNN.ckpt` for a run's output directory.
pub fn path_for(dir: &Path, frame: u32) -> PathBuf {
    dir.join("checkpoint").join(format!("{frame:05}.ckpt"))
}

/// The checkpoints in `dir/checkpoint/`, by frame, ascending.
pub fn list(dir: &Path) -> Vec<(u32, PathBuf)> {
    let mut v: Vec<(u32, PathBuf)> = std::fs::read_dir(dir.join("checkpoint"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            let frame = p.file_name()?.to_str()?.strip_suffix(".ckpt")?.parse().ok()?;
            Some((frame, p))
        })
        .collect();
    v.sort();
    v
}

/// The latest checkpoint in `dir` at or before `frame` (any when None).
pub fn latest(dir: &Path, at_or_before: Option<u32>) -> Option<(u32, PathBuf)> {
    list(dir)
        .into_iter()
        .rfind(|(f, _)| at_or_before.is_none_or(|a| *f <= a))
}
