//! A mesh used as a target: the rest mesh, its keyframed vertex positions
//! (OBJ files with the same topology), and what the simulation derives from
//! them (the tree for the SDF, the tetrahedralization for deforming meshes).

use super::tetra::{self, TetLocator};
use super::TriMesh;
use crate::error::{Result, WispError};
use glam::{Vec3, Vec4};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug)]
pub struct TargetMesh {
    pub mesh: TriMesh,
    /// (frame, vertex positions in file order) per keyframe, frames increasing.
    pub keyframes: Vec<(u32, Vec<Vec3>)>,
    /// The rest mesh's vertex reds (`v x y z r g b`), one per vertex, read only
    /// for a `vertex_color` strength map.
    pub reds: Option<Vec<f32>>,
}

/// The rest mesh's tetrahedralization and its locator grid.
#[derive(Clone, Debug)]
pub struct Tets {
    pub tets: Vec<[u32; 4]>,
    pub locator: TetLocator,
}

impl TargetMesh {
    /// Load the rest mesh and its keyframes; a keyframe must have the rest
    /// mesh's vertex count and faces (only positions may change).
    pub fn load(rest: &Path, keys: &[(u32, PathBuf)]) -> Result<TargetMesh> {
        let mesh = TriMesh::load(rest)?;
        let mut keyframes = Vec::with_capacity(keys.len());
        for (frame, path) in keys {
            let ((pos, raw, _), lines) = super::read_obj_counted(path)?;
            if lines != mesh.report.vertex_lines {
                return Err(WispError::Mesh {
                    file: path.clone(),
                    message: format!(
                        "{lines} vertices (v lines), but the rest mesh {} has {}: a keyframe must keep the \
                         mesh's topology (only positions change)",
                        rest.display(),
                        mesh.report.vertex_lines
                    ),
                });
            }
            if pos.len() != mesh.positions.len() || raw != mesh.raw_triangles {
                return Err(WispError::Mesh {
                    file: path.clone(),
                    message: format!(
                        "{} vertices and {} triangles, but the rest mesh {} has {} and {}{}: \
                         a keyframe must keep the mesh's topology (only positions change)",
                        pos.len(),
                        raw.len(),
                        rest.display(),
                        mesh.positions.len(),
                        mesh.raw_triangles.len(),
                        if pos.len() == mesh.positions.len() && raw.len() == mesh.raw_triangles.len() {
                            " (same counts, different faces)"
                        } else {
                            ""
                        }
                    ),
                });
            }
            keyframes.push((*frame, pos));
        }
        Ok(TargetMesh {
            mesh,
            keyframes,
            reds: None,
        })
    }

    /// Whether the vertices move (keyframes given), so samples need the embedding.
    pub fn deforming(&self) -> bool {
        !self.keyframes.is_empty()
    }

    /// Vertex slots: 0 is the rest mesh, k + 1 keyframe k.
    pub fn slots(&self) -> Vec<Vec4> {
        let mut v: Vec<Vec4> = self.mesh.positions.iter().map(|p| p.extend(0.0)).collect();
        for (_, k) in &self.keyframes {
            v.extend(k.iter().map(|p| p.extend(0.0)));
        }
        v
    }

    /// The two slots and the blend weight at `frame` (linear between keyframes,
    /// held before the first and after the last).
    pub fn blend(&self, frame: u32) -> (u32, u32, f32) {
        let k = &self.keyframes;
        if k.is_empty() {
            return (0, 0, 0.0);
        }
        if frame <= k[0].0 {
            return (1, 1, 0.0);
        }
        for (i, w) in k.windows(2).enumerate() {
            if frame <= w[1].0 {
                let t = (frame - w[0].0) as f32 / (w[1].0 - w[0].0) as f32;
                return (i as u32 + 1, i as u32 + 2, t);
            }
        }
        let last = k.len() as u32;
        (last, last, 0.0)
    }

    /// Local bounding box over the rest mesh and every keyframe (the used vertices).
    pub fn local_bounds(&self) -> (Vec3, Vec3) {
        let (mut lo, mut hi) = self.mesh.bounds();
        let used = self.used();
        for (_, k) in &self.keyframes {
            for &i in &used {
                lo = lo.min(k[i]);
                hi = hi.max(k[i]);
            }
        }
        (lo, hi)
    }

    fn used(&self) -> Vec<usize> {
        let mut used = vec![false; self.mesh.positions.len()];
        for t in &self.mesh.triangles {
            for &i in t {
                used[i as usize] = true;
            }
        }
        (0..used.len()).filter(|&i| used[i]).collect()
    }

    /// Delaunay tetrahedralization of the rest mesh's vertices (those the
    /// triangles use), indices into the mesh's positions.
    pub fn tetrahedralize(&self) -> Result<Tets> {
        let used = self.used();
        let pts: Vec<Vec3> = used.iter().map(|&i| self.mesh.positions[i]).collect();
        let local = tetra::delaunay(&pts).map_err(|m| WispError::Mesh {
            file: self.mesh.path.clone(),
            message: format!("cannot tetrahedralize the rest mesh: {m}"),
        })?;
        let tets: Vec<[u32; 4]> = local.iter().map(|t| t.map(|k| used[k as usize] as u32)).collect();
        let locator = TetLocator::new(&self.mesh.positions, &tets);
        Ok(Tets { tets, locator })
    }
}

impl Tets {
    pub fn gpu_locator(&self) -> super::LocatorGpu {
        let l = &self.locator;
        super::LocatorGpu {
            origin: l.origin,
            cell: l.cell,
            dims: l.dims,
            n_tets: self.tets.len() as u32,
        }
    }
}

/// A mesh used as a solid (a mesh collider): the loaded mesh, its tree,
/// and the rest shape posed once (a rigid collider never poses again).
#[derive(Clone, Debug)]
pub struct SolidMesh {
    pub mesh: TargetMesh,
    /// The tree; its triangles' w are 0 (the refit and winding read them).
    pub bvh: super::bvh::Bvh,
    pub rest: PosedSolid,
}

/// A solid mesh at one vertex blend: its vertices (w 0), the tree's nodes
/// over them, and its triangles with each face buried inside the solid
/// itself marked in w ([`super::bvh::buried`]: a limb modelled into a body),
/// so distances are to the solid's outer surface only (a push out of the
/// solid then never stops at a face buried in it).
#[derive(Clone, Debug)]
pub struct PosedSolid {
    pub posed: Vec<Vec4>,
    pub nodes: Vec<super::bvh::BvhNode>,
    pub tris: Vec<[u32; 4]>,
}

impl SolidMesh {
    pub fn new(mesh: TargetMesh) -> SolidMesh {
        let bvh = super::bvh::Bvh::build(&mesh.mesh.positions, &mesh.mesh.triangles);
        let rest: Vec<Vec4> = mesh.mesh.positions.iter().map(|p| p.extend(0.0)).collect();
        let mut s = SolidMesh {
            mesh,
            bvh,
            rest: PosedSolid {
                posed: Vec::new(),
                nodes: Vec::new(),
                tris: Vec::new(),
            },
        };
        s.rest = s.pose(rest);
        s
    }

    /// How far from a face its sides are tested for being buried: a
    /// ten-thousandth of the rest mesh's box, and at least 16 units in the
    /// last place of its largest coordinate (a small mesh far from the
    /// origin: the step must still move the point).
    pub fn bury_step(&self) -> f32 {
        let (lo, hi) = self.mesh.local_bounds();
        let far = lo.abs().max(hi.abs()).max_element();
        ((hi - lo).max_element() * 1e-4).max(16.0 * f32::EPSILON * far)
    }

    /// The solid at vertices `posed`: its tree refitted, its buried faces marked.
    pub fn pose(&self, posed: Vec<Vec4>) -> PosedSolid {
        use super::bvh::{buried, refit_all};
        let nodes = refit_all(&self.bvh, &posed);
        let step = self.bury_step();
        let (tris, topo) = (&self.bvh.tris, &self.bvh.topo);
        let flagged = tris
            .iter()
            .map(|&t| {
                let b = buried(t, step, &posed, tris, topo, &nodes);
                [t[0], t[1], t[2], b as u32]
            })
            .collect();
        PosedSolid {
            posed,
            nodes,
            tris: flagged,
        }
    }

    /// The solid at `frame`'s vertex blend (the rest one kept for a rigid mesh).
    pub fn at(&self, frame: u32) -> std::borrow::Cow<'_, PosedSolid> {
        match self.mesh.deforming() {
            false => std::borrow::Cow::Borrowed(&self.rest),
            true => std::borrow::Cow::Owned(self.pose(self.posed(frame))),
        }
    }

    /// The local vertices at `frame`: the rest shape, or the blend of two
    /// vertex keyframes ([`TargetMesh::blend`]), as the kernels blend them.
    pub fn posed(&self, frame: u32) -> Vec<Vec4> {
        let (a, b, w) = self.mesh.blend(frame);
        let n = self.mesh.mesh.positions.len();
        let slot = |s: u32| -> &[Vec3] {
            match s {
                0 => &self.mesh.mesh.positions,
                k => &self.mesh.keyframes[k as usize - 1].1,
            }
        };
        let (pa, pb) = (slot(a), slot(b));
        (0..n).map(|v| (pa[v] * (1.0 - w) + pb[v] * w).extend(0.0)).collect()
    }

    /// The exact signed distance at local point `p` at `frame` (negative
    /// where the generalized winding number exceeds ½; the distance to the
    /// outer surface), by the tree; a deforming mesh is posed for the call
    /// (pose it once with [`SolidMesh::at`] for many points).
    pub fn sdf(&self, frame: u32, p: Vec3) -> f32 {
        self.at(frame).sdf(&self.bvh, p)
    }
}

impl PosedSolid {
    /// The exact signed distance at local point `p` (see [`SolidMesh::sdf`]).
    pub fn sdf(&self, bvh: &super::bvh::Bvh, p: Vec3) -> f32 {
        use super::bvh::{nearest2, signed, winding};
        let w = winding(p, &self.posed, &bvh.tris, &bvh.topo, &self.nodes);
        signed(w, nearest2(p, f32::INFINITY, &self.posed, &self.tris, &bvh.topo, &self.nodes))
    }
}
