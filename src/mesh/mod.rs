//! Triangle meshes as targets: OBJ loading (tobj), cleaning, a report of what
//! was found, and consistent orientation. Meshes from scans are rarely clean:
//! open boundaries, duplicated and degenerate faces and mixed winding are
//! repaired or reported, and only what cannot be a target is refused.

pub mod bvh;
pub mod target;
pub mod tetra;

use crate::error::{Result, WispError};
use glam::Vec3;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// What loading a mesh found (printed by `wisp run` and `wisp plan`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshReport {
    pub objects: usize,
    /// Vertices the faces use.
    pub vertices: usize,
    /// `v` lines in the file (used or not): keyframes must have as many.
    pub vertex_lines: usize,
    /// Faces in the file (triangles, quads, larger polygons).
    pub faces: usize,
    /// Faces with more than three corners (triangulated as fans).
    pub polygons: usize,
    /// Triangles kept.
    pub triangles: usize,
    /// Triangles dropped: repeated corners or zero area.
    pub degenerate: usize,
    /// Triangles dropped: the same three corners as an earlier one.
    pub duplicate: usize,
    /// Edges with one triangle (the rims of holes and open surfaces).
    pub boundary_edges: usize,
    /// Closed loops of boundary edges (holes).
    pub holes: usize,
    /// Edges shared by more than two triangles.
    pub nonmanifold_edges: usize,
    /// Triangles flipped to agree with their neighbours' winding.
    pub flipped: usize,
    /// Connected pieces.
    pub components: usize,
    pub min: Vec3,
    pub max: Vec3,
}

impl std::fmt::Display for MeshReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} object(s), {} vertices, {} faces ({} polygons triangulated), {} triangles kept; \
             {} degenerate and {} duplicate dropped, {} flipped to a consistent winding; \
             {} piece(s), {} boundary edges in {} hole(s), {} non-manifold edges; box {} .. {}",
            self.objects,
            self.vertices,
            self.faces,
            self.polygons,
            self.triangles,
            self.degenerate,
            self.duplicate,
            self.flipped,
            self.components,
            self.boundary_edges,
            self.holes,
            self.nonmanifold_edges,
            self.min,
            self.max
        )
    }
}

/// A cleaned triangle mesh. `positions` keeps the file's vertex order (so
/// keyframe files with the same topology line up); `triangles` index it.
#[derive(Clone, Debug)]
pub struct TriMesh {
    pub path: PathBuf,
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// The faces exactly as read (fan-triangulated), for topology comparison.
    pub raw_triangles: Vec<[u32; 3]>,
    pub report: MeshReport,
}

/// Mirrors WGSL `struct Locator` (shared/mesh.wgsl): a [`tetra::TetLocator`]'s grid.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct LocatorGpu {
    pub origin: Vec3,
    pub cell: f32,
    pub dims: glam::UVec3,
    pub n_tets: u32,
}

/// Largest OBJ file read (1 GiB: some 30 million triangles).
pub const MAX_OBJ_BYTES: u64 = 1 << 30;

/// Largest vertex coordinate: edges are then at most 2·10⁹ long, and the
/// squared length of a cross product of two, (4·10¹⁸)², a finite f32 (the
/// area test; larger meshes would all read as degenerate).
pub const MAX_VERTEX_COORD: f32 = 1e9;

fn mesh_err(path: &Path, message: impl Into<String>) -> WispError {
    WispError::Mesh {
        file: path.to_path_buf(),
        message: message.into(),
    }
}

/// Positions, fan-triangulated faces, and (objects, faces, polygons) of an OBJ file.
pub type ObjContents = (Vec<Vec3>, Vec<[u32; 3]>, (usize, usize, usize));

/// Read an OBJ file's vertices and faces (every object, in file order).
pub fn read_obj(path: &Path) -> Result<ObjContents> {
    read_obj_counted(path).map(|(c, _)| c)
}

/// `read_obj`, and the number of `v` lines in the file.
pub fn read_obj_counted(path: &Path) -> Result<(ObjContents, usize)> {
    let bytes = crate::error::read_limited(path, MAX_OBJ_BYTES)?;
    let text = std::str::from_utf8(&bytes).map_err(|_| {
        mesh_err(
            path,
            "not an OBJ file: it is not text (OBJ is a text format of v and f lines)",
        )
    })?;
    let vertex_lines = text
        .lines()
        .filter(|l| l.split_whitespace().next() == Some("v"))
        .count();
    if vertex_lines == 0 {
        return Err(mesh_err(path, "not an OBJ file: it has no vertex lines (\"v x y z\")"));
    }
    colored_lines(path, text)?;
    let models = obj_models(path, text)?;
    let mut positions = Vec::new();
    let mut tris = Vec::new();
    let (mut faces, mut polygons) = (0usize, 0usize);
    let mut objects = 0;
    for m in &models {
        let mesh = &m.mesh;
        if mesh.indices.is_empty() {
            continue;
        }
        objects += 1;
        let base = positions.len() as u32;
        for p in mesh.positions.chunks_exact(3) {
            positions.push(Vec3::new(p[0], p[1], p[2]));
        }
        let arities: Vec<u32> = if mesh.face_arities.is_empty() {
            vec![3; mesh.indices.len() / 3]
        } else {
            mesh.face_arities.clone()
        };
        let mut at = 0usize;
        for &k in &arities {
            let k = k as usize;
            if at + k > mesh.indices.len() {
                return Err(mesh_err(path, "a face refers past the end of its object's indices"));
            }
            faces += 1;
            if k > 3 {
                polygons += 1;
            }
            let f = &mesh.indices[at..at + k];
            for j in 1..k.saturating_sub(1) {
                tris.push([base + f[0], base + f[j], base + f[j + 1]]);
            }
            at += k;
        }
    }
    if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
        return Err(mesh_err(
            path,
            format!("vertex {} has a coordinate that is not a finite number", bad + 1),
        ));
    }
    if let Some(bad) = positions.iter().position(|p| p.abs().max_element() > MAX_VERTEX_COORD) {
        return Err(mesh_err(
            path,
            format!(
                "vertex {} is at {}: coordinates must be at most {MAX_VERTEX_COORD:e} in magnitude (so areas and \
                 squared distances stay finite in 32-bit floats); scale the mesh down and the keyframe scale up",
                bad + 1,
                positions[bad]
            ),
        ));
    }
    if tris.is_empty() {
        return Err(mesh_err(
            path,
            "the OBJ has no faces (\"f\" lines with three or more corners): nothing to fill",
        ));
    }
    if let Some(t) = tris.iter().find(|t| t.iter().any(|&i| i as usize >= positions.len())) {
        return Err(mesh_err(
            path,
            format!(
                "a face uses vertex {} of {}",
                t.iter().max().unwrap() + 1,
                positions.len()
            ),
        ));
    }
    Ok(((positions, tris, (objects, faces, polygons)), vertex_lines))
}

/// The OBJ's objects as tobj reads them (faces untriangulated, points and lines skipped).
fn obj_models(path: &Path, text: &str) -> Result<Vec<tobj::Model>> {
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::BufReader::new(text.as_bytes());
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
        .map_err(|e| mesh_err(path, format!("not a readable OBJ file: {e}")))?;
    Ok(models)
}

/// Whether the `v` lines carry vertex colours (`v x y z r g b`): all of them
/// or none, else an error naming a line of each (tobj would pair colours with
/// the wrong vertices, or fail without saying where).
fn colored_lines(path: &Path, text: &str) -> Result<bool> {
    let (mut with, mut without) = (None, None);
    for (n, line) in text.lines().enumerate() {
        let mut w = line.split_whitespace();
        if w.next() != Some("v") {
            continue;
        }
        let slot = if w.count() >= 6 { &mut with } else { &mut without };
        slot.get_or_insert(n + 1);
    }
    match (with, without) {
        (Some(c), Some(b)) => Err(mesh_err(
            path,
            format!(
                "line {c} gives a vertex colour (v x y z r g b) but line {b} gives none: \
                 vertex colours must be on every v line or on none"
            ),
        )),
        (with, _) => Ok(with.is_some()),
    }
}

/// The red channel of an OBJ's vertex colours (`v x y z r g b`), one per
/// vertex in [`read_obj`]'s order, or `None` when no `v` line has a colour.
/// A file where only some `v` lines have colours, or where a red is outside
/// 0 to 1, is refused (tobj would pair colours with the wrong vertices).
pub fn read_obj_reds(path: &Path) -> Result<Option<Vec<f32>>> {
    let bytes = crate::error::read_limited(path, MAX_OBJ_BYTES)?;
    let text = std::str::from_utf8(&bytes).map_err(|_| mesh_err(path, "not an OBJ file: it is not text"))?;
    if !colored_lines(path, text)? {
        return Ok(None);
    }
    let mut reds = Vec::new();
    for m in obj_models(path, text)? {
        if m.mesh.indices.is_empty() {
            continue;
        }
        reds.extend(m.mesh.vertex_color.chunks_exact(3).map(|c| c[0]));
    }
    if let Some(bad) = reds.iter().position(|r| !(0.0..=1.0).contains(r)) {
        return Err(mesh_err(
            path,
            format!(
                "vertex {} has a red of {}: vertex colours must be 0 to 1 (rescale 0–255 colours by 1/255)",
                bad + 1,
                reds[bad]
            ),
        ));
    }
    Ok(Some(reds))
}

impl TriMesh {
    /// Load, clean and orient an OBJ mesh.
    pub fn load(path: &Path) -> Result<TriMesh> {
        let ((positions, raw, (objects, faces, polygons)), lines) = read_obj_counted(path)?;
        let mut m = TriMesh::from_parts(path, positions, raw, objects, faces, polygons)?;
        m.report.vertex_lines = lines;
        Ok(m)
    }

    /// Clean and orient triangles over `positions`.
    pub fn from_parts(
        path: &Path,
        positions: Vec<Vec3>,
        raw: Vec<[u32; 3]>,
        objects: usize,
        faces: usize,
        polygons: usize,
    ) -> Result<TriMesh> {
        // Weld exact duplicate positions for topology (scans often repeat vertices).
        let mut weld: HashMap<[u32; 3], u32> = HashMap::new();
        let canon: Vec<u32> = positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                *weld
                    .entry(p.to_array().map(|x| (x + 0.0).to_bits()))
                    .or_insert(i as u32)
            })
            .collect();
        let mut report = MeshReport {
            objects,
            vertices: positions.len(),
            faces,
            polygons,
            ..Default::default()
        };
        let mut seen: HashMap<[u32; 3], ()> = HashMap::new();
        let mut tris = Vec::with_capacity(raw.len());
        for t in &raw {
            let c = t.map(|i| canon[i as usize]);
            let [a, b, d] = c.map(|i| positions[i as usize]);
            let area2 = (b - a).cross(d - a).length();
            if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] || area2 <= 0.0 || !area2.is_finite() {
                report.degenerate += 1;
                continue;
            }
            let mut k = c;
            k.sort_unstable();
            if seen.insert(k, ()).is_some() {
                report.duplicate += 1;
                continue;
            }
            tris.push(c);
        }
        if tris.is_empty() {
            return Err(mesh_err(
                path,
                format!(
                    "all {} triangles are degenerate (zero area): nothing to fill",
                    raw.len()
                ),
            ));
        }
        report.flipped = orient(&positions, &mut tris, &mut report);
        report.triangles = tris.len();
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for t in &tris {
            for &i in t {
                lo = lo.min(positions[i as usize]);
                hi = hi.max(positions[i as usize]);
            }
        }
        report.min = lo;
        report.max = hi;
        Ok(TriMesh {
            path: path.to_path_buf(),
            positions,
            triangles: tris,
            raw_triangles: raw,
            report,
        })
    }

    /// Bounding box of the triangles' corners.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.report.min, self.report.max)
    }
}

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Make neighbouring triangles agree in winding (a shared edge traversed in
/// opposite directions), piece by piece, then turn each closed-ish piece so
/// its signed volume is positive (outward). A generalized winding number
/// tolerates holes but not mixed winding, so this is what makes scans usable.
/// Fills the edge counts of `report`; returns the number of triangles flipped.
fn orient(positions: &[Vec3], tris: &mut [[u32; 3]], report: &mut MeshReport) -> usize {
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            edges
                .entry(edge_key(tri[k], tri[(k + 1) % 3]))
                .or_default()
                .push(t as u32);
        }
    }
    // Boundary loops: count connected groups of boundary edges.
    let mut boundary: Vec<(u32, u32)> = edges.iter().filter(|(_, v)| v.len() == 1).map(|(k, _)| *k).collect();
    boundary.sort_unstable();
    report.boundary_edges = boundary.len();
    report.nonmanifold_edges = edges.values().filter(|v| v.len() > 2).count();
    {
        let mut parent: HashMap<u32, u32> = HashMap::new();
        fn find(p: &mut HashMap<u32, u32>, x: u32) -> u32 {
            let mut r = x;
            while let Some(&q) = p.get(&r) {
                if q == r {
                    break;
                }
                r = q;
            }
            p.insert(x, r);
            r
        }
        for &(a, b) in &boundary {
            parent.entry(a).or_insert(a);
            parent.entry(b).or_insert(b);
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent.insert(ra.max(rb), ra.min(rb));
            }
        }
        let keys: Vec<u32> = parent.keys().copied().collect();
        let mut roots: Vec<u32> = keys.iter().map(|&k| find(&mut parent, k)).collect();
        roots.sort_unstable();
        roots.dedup();
        report.holes = roots.len();
    }
    // Breadth-first over manifold edges, in triangle order (deterministic).
    let n = tris.len();
    let mut flip = vec![false; n];
    let mut comp = vec![u32::MAX; n];
    let mut components = 0u32;
    let mut queue = std::collections::VecDeque::new();
    let directed = |t: &[u32; 3], f: bool, a: u32, b: u32| -> bool {
        // Whether triangle t (flipped if f) traverses a -> b.
        let fwd = (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b);
        fwd != f
    };
    for start in 0..n {
        if comp[start] != u32::MAX {
            continue;
        }
        comp[start] = components;
        queue.push_back(start);
        while let Some(t) = queue.pop_front() {
            let tri = tris[t];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let users = &edges[&edge_key(a, b)];
                if users.len() != 2 {
                    continue;
                }
                let o = if users[0] as usize == t { users[1] } else { users[0] } as usize;
                if comp[o] != u32::MAX {
                    continue;
                }
                // t traverses a->b (after its own flip); o must traverse b->a.
                let t_ab = directed(&tri, flip[t], a, b);
                let o_ab = directed(&tris[o], false, a, b);
                flip[o] = o_ab == t_ab;
                comp[o] = components;
                queue.push_back(o);
            }
        }
        components += 1;
    }
    report.components = components as usize;
    // Signed volume per piece: outward pieces have positive volume. Measured
    // from the middle of the mesh's box: for a closed piece the reference does
    // not matter, for an open one (a scan with holes) it makes "outward" mean
    // away from the middle of the shape rather than away from the file's origin.
    let (mut lo, mut hi) = (glam::DVec3::splat(f64::INFINITY), glam::DVec3::splat(f64::NEG_INFINITY));
    for t in tris.iter() {
        for &i in t {
            lo = lo.min(positions[i as usize].as_dvec3());
            hi = hi.max(positions[i as usize].as_dvec3());
        }
    }
    let mid = (lo + hi) * 0.5;
    let mut vol = vec![0f64; components as usize];
    for t in 0..n {
        let [a, b, c] = tris[t].map(|i| positions[i as usize].as_dvec3() - mid);
        let v = a.dot(b.cross(c)) / 6.0;
        vol[comp[t] as usize] += if flip[t] { -v } else { v };
    }
    let mut flipped = 0;
    for t in 0..n {
        let f = flip[t] != (vol[comp[t] as usize] < 0.0);
        if f {
            tris[t].swap(1, 2);
            flipped += 1;
        }
    }
    flipped
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("wisp-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const CUBE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

    fn volume(m: &TriMesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.positions[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn quads_are_triangulated_and_outward() {
        let m = TriMesh::load(&write("cube.obj", CUBE)).unwrap();
        assert_eq!(m.report.faces, 6);
        assert_eq!(m.report.polygons, 6);
        assert_eq!(m.report.triangles, 12);
        assert_eq!(m.report.boundary_edges, 0);
        assert_eq!(m.report.holes, 0);
        assert_eq!(m.report.flipped, 0);
        assert!((volume(&m) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn mixed_winding_inside_out_and_duplicates_are_repaired() {
        // Every face reversed, one face in the original order, one duplicated,
        // one degenerate, and a second object.
        let text = "o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
            f 2 3 4 1\nf 8 7 6 5\nf 5 6 2 1\nf 6 7 3 2\nf 7 8 4 3\nf 4 1 5 8\nf 8 7 6 5\nf 1 1 2\n\
            o b\nv 3 0 0\nv 4 0 0\nv 3 1 0\nv 3 0 1\nf 9 11 10\nf 9 10 12\nf 10 11 12\nf 9 12 11\n";
        let m = TriMesh::load(&write("mixed.obj", text)).unwrap();
        assert_eq!(m.report.objects, 2);
        // The repeated quad is two repeated triangles.
        assert_eq!(m.report.duplicate, 2);
        assert_eq!(m.report.degenerate, 1);
        assert_eq!(m.report.components, 2);
        assert!(m.report.flipped > 0);
        assert!((volume(&m) - (1.0 + 1.0 / 6.0)).abs() < 1e-6, "{}", volume(&m));
    }

    #[test]
    fn an_open_piece_far_from_the_origin_is_turned_outward() {
        // The cube moved to (20, 20, 20), its top removed, every face wound inward.
        let mut text = String::new();
        for l in CUBE.lines() {
            if let Some(v) = l.strip_prefix("v ") {
                let p: Vec<f32> = v.split(' ').map(|x| x.parse::<f32>().unwrap() + 20.0).collect();
                text.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
            } else if let Some(f) = l.strip_prefix("f ") {
                if f != "5 6 7 8" {
                    let mut idx: Vec<&str> = f.split(' ').collect();
                    idx.reverse();
                    text.push_str(&format!("f {}\n", idx.join(" ")));
                }
            }
        }
        let m = TriMesh::load(&write("open-far.obj", &text)).unwrap();
        assert_eq!(m.report.flipped, m.report.triangles, "{}", m.report);
        // Outward: every face's normal points away from the cube's centre.
        let c = Vec3::splat(20.5);
        for t in &m.triangles {
            let [a, b, d] = t.map(|i| m.positions[i as usize]);
            assert!((b - a).cross(d - a).dot((a + b + d) / 3.0 - c) > 0.0);
        }
    }

    #[test]
    fn holes_are_counted() {
        // The cube without its top: one hole of four edges.
        let text = CUBE.replace("f 5 6 7 8\n", "");
        let m = TriMesh::load(&write("open.obj", &text)).unwrap();
        assert_eq!(m.report.boundary_edges, 4);
        assert_eq!(m.report.holes, 1);
    }

    #[test]
    fn what_cannot_be_a_target_is_refused() {
        let e = TriMesh::load(Path::new("/nonexistent/x.obj")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/x.obj"), "{e}");
        let e = TriMesh::load(&write("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("no faces"), "{e}");
        let e = TriMesh::load(&write("toml.obj", "[domain]\nmin = [0, 0, 0]\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not an OBJ"), "{e}");
        let p = write("bin.obj", "");
        std::fs::write(&p, [0u8, 159, 146, 150, 255]).unwrap();
        let e = TriMesh::load(&p).unwrap_err().to_string();
        assert!(e.contains("not an OBJ"), "{e}");
        let e = TriMesh::load(&write("flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("degenerate"), "{e}");
        let e = TriMesh::load(&write("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("finite"), "{e}");
        // Finite, but its triangles' areas would overflow (and all read as degenerate).
        let e = TriMesh::load(&write("huge.obj", "v 0 0 0\nv 1e10 0 0\nv 0 1e10 0\nf 1 2 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("vertex 2") && e.contains("at most 1e9"), "{e}");
        assert!(TriMesh::load(&write("big.obj", "v 0 0 0\nv 1e9 0 0\nv 0 1e9 0\nf 1 2 3\n")).is_ok());
    }
}
