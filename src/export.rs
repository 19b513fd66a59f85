//! Output files that are written whole or not at all.
//!
//! [`write_atomic`] writes into a temporary file beside the destination, syncs it
//! and renames it over the destination, so a reader (or a crash) never sees half a
//! file. The PLY writers produce `binary_little_endian 1.0` files, which Blender,
//! Houdini and MeshLab open; their output depends only on their input (no
//! timestamps), so identical inputs give byte-identical files.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use glam::Vec4;

use crate::error::{Result, WispError};

/// Write `bytes` to `path` atomically: into `.{filename}.tmp-{pid}` in the same
/// directory, flushed and synced, then renamed over `path`. On any error the
/// temporary file is removed and [`WispError::Io`] names `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io_err = |source: io::Error| WispError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temp_path(path).map_err(io_err)?;
    match write_and_rename(&tmp, path, bytes) {
        Ok(()) => {
            sync_parent(path);
            Ok(())
        }
        Err(source) => {
            let _ = fs::remove_file(&tmp);
            Err(io_err(source))
        }
    }
}

/// [`write_atomic`] for content produced piece by piece: `fill` writes into a
/// buffered temporary file, which is then flushed, synced and renamed over
/// `path`. On any error (from `fill` or the file system) the temporary file
/// is removed and the destination is left as it was.
pub fn write_atomic_with(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let io_err = |source: io::Error| WispError::Io {
        path: path.to_path_buf(),
        source,
    };
    let tmp = temp_path(path).map_err(io_err)?;
    let result = (|| {
        let file = File::create(&tmp).map_err(io_err)?;
        let mut w = io::BufWriter::with_capacity(1 << 20, file);
        fill(&mut w)?;
        // What the buffer holds is not in the file yet: a kill here leaves a
        // temporary file cut short, and nothing under `path`.
        crate::failpoint::mid_write(path);
        let file = w.into_inner().map_err(|e| io_err(e.into_error()))?;
        file.sync_all().map_err(io_err)?;
        drop(file);
        fs::rename(&tmp, path).map_err(io_err)
    })();
    match result {
        Ok(()) => {
            sync_parent(path);
            Ok(())
        }
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// `.{filename}.tmp-{pid}` in the directory of `path`.
fn temp_path(path: &Path) -> io::Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "destination has no file name"))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    Ok(path.with_file_name(tmp_name))
}

fn write_and_rename(tmp: &Path, path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut file = File::create(tmp)?;
    let half = bytes.len() / 2;
    file.write_all(&bytes[..half])?;
    file.flush()?;
    crate::failpoint::mid_write(path);
    file.write_all(&bytes[half..])?;
    file.flush()?;
    file.sync_all()?;
    drop(file);
    fs::rename(tmp, path)
}

/// Best effort: make the rename itself durable by syncing the directory.
fn sync_parent(path: &Path) {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

/// Binary little-endian PLY of marker positions (xyz of each `Vec4`; every point
/// given is written).
pub fn markers_ply(positions: &[Vec4]) -> Vec<u8> {
    let header = markers_ply_header(positions.len() as u64);
    let mut out = Vec::with_capacity(header.len() + positions.len() * 12);
    out.extend_from_slice(header.as_bytes());
    for p in positions {
        push_xyz(&mut out, *p);
    }
    out
}

fn markers_ply_header(count: u64) -> String {
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment wisp markers\n\
         element vertex {count}\nproperty float x\nproperty float y\nproperty float z\n\
         end_header\n"
    )
}

/// The markers PLY of [`markers_ply`], written to `path` atomically (as
/// [`write_atomic`]) from positions handed over in chunks by `source`, so the
/// host holds one chunk, not the whole cloud. `count` points must come.
pub fn write_markers_ply(
    path: &Path,
    count: u64,
    source: impl FnOnce(&mut dyn FnMut(&[Vec4]) -> Result<()>) -> Result<()>,
) -> Result<()> {
    let io_err = |source: io::Error| WispError::Io {
        path: path.to_path_buf(),
        source,
    };
    write_atomic_with(path, |w| {
        w.write_all(markers_ply_header(count).as_bytes()).map_err(io_err)?;
        let mut written = 0u64;
        let mut bytes = Vec::new();
        source(&mut |chunk: &[Vec4]| {
            bytes.clear();
            for p in chunk {
                push_xyz(&mut bytes, *p);
            }
            written += chunk.len() as u64;
            w.write_all(&bytes).map_err(io_err)
        })?;
        if written != count {
            return Err(io_err(io::Error::other(format!("{written} points of {count}"))));
        }
        Ok(())
    })
}

/// Header of the coloured markers PLY: `x y z` float, then `red green blue`
/// as `uchar` (0 to 255), the vertex colours Blender's PLY importer, Houdini's
/// and MeshLab read (Houdini maps them to `Cd`), and `plyfile` reads as
/// `u1`. 8 bits a channel is what the markers carry, so nothing is lost.
fn colored_ply_header(count: u64) -> String {
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment wisp markers\n\
         element vertex {count}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         end_header\n"
    )
}

/// Binary little-endian PLY of marker positions with their colours
/// (`positions[i]`'s xyz, then the RGB bytes of `colors[i]`, RGBA8 packed
/// red in the low byte; see `sim::stages::color`). Pairs past the shorter
/// slice are not written.
pub fn colored_markers_ply(positions: &[Vec4], colors: &[u32]) -> Vec<u8> {
    let n = positions.len().min(colors.len());
    let header = colored_ply_header(n as u64);
    let mut out = Vec::with_capacity(header.len() + n * 15);
    out.extend_from_slice(header.as_bytes());
    for (p, c) in positions.iter().zip(colors) {
        push_xyz(&mut out, *p);
        out.extend_from_slice(&c.to_le_bytes()[..3]);
    }
    out
}

/// [`colored_markers_ply`] written to `path` atomically from chunks of
/// (positions, colours) of equal length handed over by `source`; `count`
/// points must come.
pub fn write_colored_markers_ply(
    path: &Path,
    count: u64,
    source: impl FnOnce(&mut dyn FnMut(&[Vec4], &[u32]) -> Result<()>) -> Result<()>,
) -> Result<()> {
    let io_err = |source: io::Error| WispError::Io {
        path: path.to_path_buf(),
        source,
    };
    write_atomic_with(path, |w| {
        w.write_all(colored_ply_header(count).as_bytes()).map_err(io_err)?;
        let mut written = 0u64;
        let mut bytes = Vec::new();
        source(&mut |pos: &[Vec4], col: &[u32]| {
            if pos.len() != col.len() {
                return Err(io_err(io::Error::other(format!(
                    "{} positions with {} colours",
                    pos.len(),
                    col.len()
                ))));
            }
            bytes.clear();
            for (p, c) in pos.iter().zip(col) {
                push_xyz(&mut bytes, *p);
                bytes.extend_from_slice(&c.to_le_bytes()[..3]);
            }
            written += pos.len() as u64;
            w.write_all(&bytes).map_err(io_err)
        })?;
        if written != count {
            return Err(io_err(io::Error::other(format!("{written} points of {count}"))));
        }
        Ok(())
    })
}

/// Binary little-endian PLY of control particles (`kind` 0) followed by target
/// particles (`kind` 1), with an edge from control `i` to target `assignment[i]`
/// (vertex `controls.len() + assignment[i]`). Edges whose assignment is out of
/// range (`>= targets.len()`), and assignments beyond `controls.len()`, are skipped.
pub fn controls_ply(controls: &[Vec4], targets: &[Vec4], assignment: &[u32]) -> Vec<u8> {
    let n_controls = controls.len();
    let edges: Vec<(i32, i32)> = assignment
        .iter()
        .take(n_controls)
        .enumerate()
        .filter(|&(_, &a)| (a as usize) < targets.len())
        .filter_map(|(i, &a)| {
            let v1 = i32::try_from(i).ok()?;
            let v2 = i32::try_from(n_controls + a as usize).ok()?;
            Some((v1, v2))
        })
        .collect();
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment wisp controls and targets\n\
         comment kind 0 = control, 1 = target; edge = control -> assigned target\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar kind\nelement edge {}\nproperty int vertex1\nproperty int vertex2\n\
         end_header\n",
        n_controls + targets.len(),
        edges.len()
    );
    let mut out = Vec::with_capacity(header.len() + (n_controls + targets.len()) * 13 + edges.len() * 8);
    out.extend_from_slice(header.as_bytes());
    for (points, kind) in [(controls, 0u8), (targets, 1u8)] {
        for p in points {
            push_xyz(&mut out, *p);
            out.push(kind);
        }
    }
    for (v1, v2) in edges {
        out.extend_from_slice(&v1.to_le_bytes());
        out.extend_from_slice(&v2.to_le_bytes());
    }
    out
}

fn push_xyz(out: &mut Vec<u8>, p: Vec4) {
    for c in [p.x, p.y, p.z] {
        out.extend_from_slice(&c.to_le_bytes());
    }
}

fn malformed(value: impl ToString, allowed: &str) -> WispError {
    WispError::InvalidParameter {
        name: "ply".to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

/// Size in bytes of a PLY scalar type, `None` if unknown.
fn scalar_size(ty: &str) -> Option<usize> {
    Some(match ty {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

struct Element {
    name: String,
    count: usize,
    /// (property name, type name)
    props: Vec<(String, String)>,
}

/// Read the vertex positions of a binary little-endian PLY as written by
/// [`markers_ply`] or [`controls_ply`] (other fixed-size vertex properties, such
/// as `kind`, are skipped). Malformed input gives [`WispError::InvalidParameter`].
pub fn read_ply_vertices(bytes: &[u8]) -> Result<Vec<[f32; 3]>> {
    const END: &[u8] = b"end_header\n";
    let header_len = bytes
        .windows(END.len())
        .position(|w| w == END)
        .map(|i| i + END.len())
        .ok_or_else(|| malformed("no end_header", "a PLY header ending in end_header"))?;
    let header =
        std::str::from_utf8(&bytes[..header_len]).map_err(|_| malformed("non-UTF-8 header", "an ASCII PLY header"))?;

    let mut lines = header.lines();
    if lines.next() != Some("ply") {
        return Err(malformed("missing magic", "a file starting with 'ply'"));
    }
    let mut format_ok = false;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] | ["end_header"] => {}
            ["format", "binary_little_endian", "1.0"] => format_ok = true,
            ["format", ..] => {
                return Err(malformed(line, "format binary_little_endian 1.0"));
            }
            ["element", name, count] => {
                let count = count
                    .parse::<usize>()
                    .map_err(|_| malformed(line, "element <name> <count>"))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", ..] => {
                return Err(malformed(line, "fixed-size (non-list) properties"));
            }
            ["property", ty, name] => {
                if scalar_size(ty).is_none() {
                    return Err(malformed(line, "a known PLY scalar type"));
                }
                let el = elements
                    .last_mut()
                    .ok_or_else(|| malformed(line, "property after an element line"))?;
                el.props.push((name.to_string(), ty.to_string()));
            }
            _ => return Err(malformed(line, "a PLY header line")),
        }
    }
    if !format_ok {
        return Err(malformed("no format line", "format binary_little_endian 1.0"));
    }

    // Skip the elements that come before `vertex`.
    let mut offset = header_len;
    let mut vertex = None;
    for el in &elements {
        let stride: usize = el.props.iter().filter_map(|(_, t)| scalar_size(t)).sum();
        if el.name == "vertex" {
            vertex = Some((el, stride));
            break;
        }
        offset = el
            .count
            .checked_mul(stride)
            .and_then(|n| n.checked_add(offset))
            .ok_or_else(|| malformed(&el.name, "element sizes that fit in memory"))?;
    }
    let (el, stride) = vertex.ok_or_else(|| malformed("no vertex element", "element vertex"))?;

    let mut xyz = [None; 3];
    let mut at = 0;
    for (name, ty) in &el.props {
        let slot = match name.as_str() {
            "x" => Some(0),
            "y" => Some(1),
            "z" => Some(2),
            _ => None,
        };
        if let Some(s) = slot {
            if ty != "float" && ty != "float32" {
                return Err(malformed(format!("{name}: {ty}"), "float x, y, z"));
            }
            xyz[s] = Some(at);
        }
        at += scalar_size(ty).unwrap_or(0);
    }
    let [Some(ox), Some(oy), Some(oz)] = xyz else {
        return Err(malformed("vertex without x, y, z", "property float x, y and z"));
    };

    let body_len = el
        .count
        .checked_mul(stride)
        .ok_or_else(|| malformed(el.count, "a vertex count that fits in memory"))?;
    let body = offset
        .checked_add(body_len)
        .and_then(|end| bytes.get(offset..end))
        .ok_or_else(|| {
            malformed(
                format!("{} bytes of vertex data", bytes.len().saturating_sub(offset)),
                &format!("{body_len} bytes for {} vertices", el.count),
            )
        })?;

    let f = |rec: &[u8], o: usize| f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]);
    Ok(body
        .chunks_exact(stride)
        .map(|rec| [f(rec, ox), f(rec, oy), f(rec, oz)])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header_of(bytes: &[u8]) -> &str {
        let end = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .expect("end_header")
            + 11;
        std::str::from_utf8(&bytes[..end]).expect("ascii header")
    }

    fn sample_points(n: usize) -> Vec<Vec4> {
        (0..n)
            .map(|i| {
                let t = i as f32;
                Vec4::new(t * 0.5 - 3.0, (t * 0.37).sin(), -t * 1.25e-3, 99.0)
            })
            .collect()
    }

    /// A fresh, empty directory under the system temp dir.
    fn scratch_dir(tag: &str) -> PathBuf {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "wisp-export-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn markers_round_trip() {
        let pts = sample_points(257);
        let bytes = markers_ply(&pts);
        let back = read_ply_vertices(&bytes).unwrap();
        assert_eq!(back.len(), pts.len());
        for (p, q) in pts.iter().zip(&back) {
            assert_eq!([p.x, p.y, p.z], *q);
        }
        assert_eq!(bytes.len(), header_of(&bytes).len() + 12 * pts.len());
    }

    #[test]
    fn markers_empty_round_trip() {
        let bytes = markers_ply(&[]);
        assert!(header_of(&bytes).contains("element vertex 0\n"));
        assert!(read_ply_vertices(&bytes).unwrap().is_empty());
    }

    #[test]
    fn markers_header() {
        let bytes = markers_ply(&sample_points(5));
        let h = header_of(&bytes);
        assert!(h.starts_with("ply\nformat binary_little_endian 1.0\n"));
        assert!(h.contains("comment wisp markers\n"));
        assert!(h.contains("element vertex 5\nproperty float x\nproperty float y\nproperty float z\nend_header\n"));
        assert!(!h.contains("element edge"));
    }

    #[test]
    fn controls_header_and_edges() {
        let controls = sample_points(4);
        let targets: Vec<Vec4> = sample_points(3).iter().map(|p| *p + Vec4::ONE).collect();
        // Control 2 points past the targets: its edge is skipped.
        let assignment = [2u32, 0, 3, 1];
        let bytes = controls_ply(&controls, &targets, &assignment);
        let h = header_of(&bytes);
        assert!(h.starts_with("ply\nformat binary_little_endian 1.0\n"));
        assert!(h.contains(
            "element vertex 7\nproperty float x\nproperty float y\nproperty float z\n\
             property uchar kind\nelement edge 3\nproperty int vertex1\nproperty int vertex2\n\
             end_header\n"
        ));

        // Body: 7 vertices of 13 bytes, then 3 edges of 8 bytes.
        let body = &bytes[h.len()..];
        assert_eq!(body.len(), 7 * 13 + 3 * 8);
        let kinds: Vec<u8> = (0..7).map(|i| body[i * 13 + 12]).collect();
        assert_eq!(kinds, [0, 0, 0, 0, 1, 1, 1]);
        let edges: Vec<(i32, i32)> = body[7 * 13..]
            .chunks_exact(8)
            .map(|e| {
                (
                    i32::from_le_bytes(e[0..4].try_into().unwrap()),
                    i32::from_le_bytes(e[4..8].try_into().unwrap()),
                )
            })
            .collect();
        assert_eq!(edges, [(0, 6), (1, 4), (3, 5)]);

        // The reader skips `kind` and returns controls then targets.
        let back = read_ply_vertices(&bytes).unwrap();
        let want: Vec<[f32; 3]> = controls.iter().chain(&targets).map(|p| [p.x, p.y, p.z]).collect();
        assert_eq!(back, want);
    }

    #[test]
    fn controls_short_assignment() {
        // Fewer assignments than controls: only those given become edges.
        let bytes = controls_ply(&sample_points(3), &sample_points(2), &[1]);
        assert!(header_of(&bytes).contains("element edge 1\n"));
        assert_eq!(read_ply_vertices(&bytes).unwrap().len(), 5);
    }

    /// The bytes, written out by hand from the PLY format: the header, then
    /// little-endian records.
    #[test]
    fn output_is_the_ply_format_byte_for_byte() {
        let pts = [Vec4::new(1.0, -2.0, 0.5, 9.0), Vec4::new(0.25, 3.0, -1.5, 0.0)];
        let mut want = b"ply\nformat binary_little_endian 1.0\ncomment wisp markers\n\
element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
            .to_vec();
        for words in [
            [0x3f80_0000u32, 0xc000_0000, 0x3f00_0000],
            [0x3e80_0000, 0x4040_0000, 0xbfc0_0000],
        ] {
            for w in words {
                want.extend_from_slice(&w.to_le_bytes());
            }
        }
        assert_eq!(markers_ply(&pts), want);
        // One control, two targets, the control assigned target 1 (vertex 2);
        // an out-of-range assignment past the controls is ignored.
        let c = [Vec4::new(1.0, 0.0, 0.0, 0.0)];
        let t = [Vec4::new(0.0, 1.0, 0.0, 0.0), Vec4::new(0.0, 0.0, 1.0, 0.0)];
        let mut want = b"ply\nformat binary_little_endian 1.0\ncomment wisp controls and targets\n\
comment kind 0 = control, 1 = target; edge = control -> assigned target\n\
element vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar kind\n\
element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n"
            .to_vec();
        for (xyz, kind) in [
            ([0x3f80_0000u32, 0, 0], 0u8),
            ([0, 0x3f80_0000, 0], 1),
            ([0, 0, 0x3f80_0000], 1),
        ] {
            for w in xyz {
                want.extend_from_slice(&w.to_le_bytes());
            }
            want.push(kind);
        }
        want.extend_from_slice(&[0, 0, 0, 0, 2, 0, 0, 0]);
        assert_eq!(controls_ply(&c, &t, &[1, 7]), want);
    }

    #[test]
    fn streamed_markers_equal_the_whole_file() {
        let pts = sample_points(1000);
        let dir = scratch_dir("stream");
        let path = dir.join("m.ply");
        write_markers_ply(&path, 1000, |f| pts.chunks(333).try_for_each(f)).unwrap();
        assert_eq!(fs::read(&path).unwrap(), markers_ply(&pts));
        // Too few points: an error, and nothing left behind.
        let short = dir.join("short.ply");
        assert!(write_markers_ply(&short, 1001, |f| f(&pts)).is_err());
        assert!(!short.exists());
        assert_eq!(entries(&dir), vec!["m.ply".to_string()]);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn reader_rejects_malformed_input() {
        let good = markers_ply(&sample_points(4));
        let h = header_of(&good).len();
        let cases: Vec<Vec<u8>> = vec![
            Vec::new(),
            b"not a ply".to_vec(),
            good[..h - 1].to_vec(),          // header cut short
            good[..good.len() - 1].to_vec(), // body cut short
            String::from_utf8_lossy(&good[..h])
                .replace("binary_little_endian", "ascii")
                .into_bytes(),
            String::from_utf8_lossy(&good[..h])
                .replace("vertex 4", "vertex lots")
                .into_bytes(),
            String::from_utf8_lossy(&good[..h])
                .replace("vertex 4", "vertex 99999999999999999999")
                .into_bytes(),
            String::from_utf8_lossy(&good[..h])
                .replace("float z", "double z")
                .into_bytes(),
            String::from_utf8_lossy(&good[..h])
                .replace("property float y\n", "")
                .into_bytes(),
            b"ply\nformat binary_little_endian 1.0\nelement face 1\n\
              property list uchar int vertex_indices\nend_header\n"
                .to_vec(),
            b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\n\
              property float x\nproperty float y\nproperty float z\nend_header\n"
                .to_vec(),
        ];
        for (i, bytes) in cases.iter().enumerate() {
            match read_ply_vertices(bytes) {
                Err(WispError::InvalidParameter { .. }) => {}
                other => panic!("case {i}: expected InvalidParameter, got {other:?}"),
            }
        }
    }

    #[test]
    fn write_atomic_writes_whole_file() {
        let dir = scratch_dir("whole");
        let path = dir.join("markers.ply");
        let bytes = markers_ply(&sample_points(1000));
        write_atomic(&path, &bytes).unwrap();
        assert_eq!(fs::read(&path).unwrap(), bytes);
        assert_eq!(entries(&dir), ["markers.ply"]);

        // Overwriting replaces the old contents entirely.
        let shorter = markers_ply(&sample_points(3));
        write_atomic(&path, &shorter).unwrap();
        assert_eq!(fs::read(&path).unwrap(), shorter);
        assert_eq!(entries(&dir), ["markers.ply"]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_atomic_missing_dir_is_io_error() {
        let dir = scratch_dir("missing");
        let path = dir.join("no-such-dir").join("out.ply");
        match write_atomic(&path, b"data") {
            Err(WispError::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected Io error, got {other:?}"),
        }
        assert!(entries(&dir).is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_atomic_rename_failure_removes_temp() {
        // The destination is a non-empty directory, so the rename fails after the
        // temporary file was written: it must be cleaned up.
        let dir = scratch_dir("rename");
        let path = dir.join("out.ply");
        fs::create_dir(&path).unwrap();
        fs::write(path.join("keep"), b"x").unwrap();
        match write_atomic(&path, b"data") {
            Err(WispError::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected Io error, got {other:?}"),
        }
        assert_eq!(entries(&dir), ["out.ply"]);
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A directory nothing can be written into: mode 0555 for a user, and for
    /// root (whom mode bits do not stop, as in CI) a read-only tmpfs mounted
    /// over it. Undone on drop.
    #[cfg(unix)]
    struct ReadOnlyDir {
        dir: PathBuf,
        mounted: bool,
    }

    #[cfg(unix)]
    impl ReadOnlyDir {
        fn new(name: &str) -> Self {
            use std::os::unix::fs::PermissionsExt;
            let dir = scratch_dir(name);
            // SAFETY: geteuid has no preconditions.
            let root = unsafe { libc::geteuid() } == 0;
            if root {
                let ok = std::process::Command::new("mount")
                    .args(["-t", "tmpfs", "-o", "ro,size=64k", "tmpfs"])
                    .arg(&dir)
                    .status()
                    .is_ok_and(|s| s.success());
                assert!(
                    ok,
                    "as root this test needs `mount` (a read-only tmpfs); run it as a user instead"
                );
            } else {
                fs::set_permissions(&dir, fs::Permissions::from_mode(0o555)).unwrap();
            }
            let probe = dir.join("probe");
            assert!(File::create(&probe).is_err(), "{} is writable after all", dir.display());
            ReadOnlyDir { dir, mounted: root }
        }
    }

    #[cfg(unix)]
    impl Drop for ReadOnlyDir {
        fn drop(&mut self) {
            use std::os::unix::fs::PermissionsExt;
            if self.mounted {
                let _ = std::process::Command::new("umount").arg(&self.dir).status();
            } else {
                let _ = fs::set_permissions(&self.dir, fs::Permissions::from_mode(0o755));
            }
            let _ = fs::remove_dir_all(&self.dir);
        }
    }

    #[cfg(unix)]
    #[test]
    fn write_atomic_read_only_dir_is_io_error() {
        let ro = ReadOnlyDir::new("readonly");
        let path = ro.dir.join("out.ply");
        let res = write_atomic(&path, b"data");
        match res {
            Err(WispError::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected Io error, got {other:?}"),
        }
        let listing = entries(&ro.dir);
        assert!(listing.is_empty(), "left behind: {listing:?}");
        // The streamed writer too.
        assert!(matches!(
            write_markers_ply(&path, 0, |_| Ok(())),
            Err(WispError::Io { .. })
        ));
    }

    #[test]
    fn write_atomic_path_without_file_name_is_io_error() {
        assert!(matches!(write_atomic(Path::new("/"), b"x"), Err(WispError::Io { .. })));
    }
}
