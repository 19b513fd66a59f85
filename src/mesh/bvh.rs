//! The signed distance of a triangle mesh on the simulation grid: a bounding
//! volume hierarchy whose nodes carry the far-field (dipole) term of the
//! generalized winding number (Barill et al., "Fast winding numbers for soups
//! and clouds", 2018), so inside/outside holds for open meshes and holes, and
//! the unsigned distance comes from a branch-and-bound nearest-triangle search
//! on the same tree. O(log T) per cell instead of the brute force O(T).
//!
//! The tree's topology is built once on the CPU from the rest pose; its node
//! data (boxes, areas, dipoles) is refitted on the GPU whenever the mesh is
//! posed, so a deforming mesh keeps a correct tree without a rebuild.
//!
//! Here: the tree, the twin of `mesh_refit.wgsl` (the tree's refit, also
//! used by the CPU executor), and the twins of `wgsl/shared/mesh.wgsl`'s
//! queries (winding number, nearest triangle) written like the kernels;
//! `mesh_sdf_brute` is the exact reference. The stage that uses them, with the
//! `mesh_pose` and `mesh_sdf` twins and the GPU host, is
//! `sim::stages::mesh_targets`.

use crate::grid::Grid;
use glam::{Vec3, Vec4, Vec4Swizzles};

/// Triangles per leaf.
pub const LEAF: usize = 4;
/// A node is summarised by its dipole when the query is further than
/// BETA × its radius from its area centroid (Barill et al. use 2).
pub const BETA: f32 = 2.0;
/// Threads per workgroup of mesh_sdf.wgsl (each thread walks the tree twice).
pub const SDF_WORKGROUP: u32 = 64;
/// mesh_sdf's distance band in cells: far beyond any smoothing radius, and
/// enough that `inside_fraction` (one cell) and the sampling (the sign) are exact.
pub const BAND_CELLS: f32 = 16.0;
/// Traversal stack entries in the kernels: enough for a tree of depth 60.
pub const STACK: usize = 64;

/// Mirrors WGSL `struct MeshParams` (shared/mesh.wgsl). Aligned to 16 as WGSL
/// requires of a uniform's struct, so encase adds the WGSL struct's `_pad0`.
#[derive(Clone, Copy, Debug, Default, PartialEq, encase::ShaderType)]
pub struct MeshParams {
    #[align(16)]
    pub n_verts: u32,
    pub n_tris: u32,
    pub n_nodes: u32,
    /// 1: pose the rest vertices (slot 0); 0: the frame's keyframe blend.
    pub rest: u32,
    /// The node range one refit dispatch covers (one tree level).
    pub first: u32,
    pub count: u32,
    /// mesh_sdf: distances are exact up to this far from the surface and
    /// clamp there (the search prunes everything further: far cells are cheap).
    pub band: f32,
}

/// Mirrors WGSL `struct BvhNode`: 64 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BvhNode {
    /// Box minimum; w: total triangle area.
    pub lo: [f32; 4],
    /// Box maximum; w: radius (area centroid to the furthest box corner).
    pub hi: [f32; 4],
    /// Sum of the triangles' area vectors (½ (b−a)×(c−a)).
    pub dipole: [f32; 4],
    /// Area-weighted centroid.
    pub centre: [f32; 4],
}

/// The tree's topology (fixed for a mesh) in breadth-first order, so each
/// level is a contiguous node range and children follow their parents.
#[derive(Clone, Debug)]
pub struct Bvh {
    /// Triangles reordered so each leaf holds a contiguous run (a, b, c, 0).
    pub tris: Vec<[u32; 4]>,
    /// Per node: internal (left child, 0) — right is left + 1 — or leaf (first triangle, count).
    pub topo: Vec<[u32; 2]>,
    /// (first node, count) per level, root level first.
    pub levels: Vec<(u32, u32)>,
}

impl Bvh {
    /// Median split on the longest axis of the triangle centroids.
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bvh {
        let centroid: Vec<Vec3> = triangles
            .iter()
            .map(|t| (positions[t[0] as usize] + positions[t[1] as usize] + positions[t[2] as usize]) / 3.0)
            .collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut topo: Vec<[u32; 2]> = vec![[0, 0]];
        let mut levels = Vec::new();
        // (node, first, end) of the current level.
        let mut level = vec![(0usize, 0usize, triangles.len())];
        while !level.is_empty() {
            levels.push((level[0].0 as u32, level.len() as u32));
            let mut next = Vec::new();
            for &(node, a, b) in &level {
                if b - a <= LEAF {
                    topo[node] = [a as u32, (b - a) as u32];
                    continue;
                }
                let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
                for &t in &order[a..b] {
                    lo = lo.min(centroid[t as usize]);
                    hi = hi.max(centroid[t as usize]);
                }
                let ext = hi - lo;
                let axis = if ext.x >= ext.y && ext.x >= ext.z {
                    0
                } else if ext.y >= ext.z {
                    1
                } else {
                    2
                };
                order[a..b].sort_by(|&i, &j| {
                    centroid[i as usize][axis]
                        .total_cmp(&centroid[j as usize][axis])
                        .then(i.cmp(&j))
                });
                let mid = a + (b - a) / 2;
                let left = topo.len();
                topo.push([0, 0]);
                topo.push([0, 0]);
                topo[node] = [left as u32, 0];
                next.push((left, a, mid));
                next.push((left + 1, mid, b));
            }
            level = next;
        }
        let tris = order
            .iter()
            .map(|&t| {
                let [a, b, c] = triangles[t as usize];
                [a, b, c, 0]
            })
            .collect();
        Bvh { tris, topo, levels }
    }

    pub fn depth(&self) -> usize {
        self.levels.len()
    }
}

fn finish(lo: Vec3, hi: Vec3, area: f32, dipole: Vec3, weighted: Vec3) -> BvhNode {
    let c = if area > 0.0 { weighted / area } else { (lo + hi) * 0.5 };
    let r = (c - lo).max(hi - c).length();
    BvhNode {
        lo: lo.extend(area).to_array(),
        hi: hi.extend(r).to_array(),
        dipole: dipole.extend(0.0).to_array(),
        centre: c.extend(0.0).to_array(),
    }
}

/// Twin of `mesh_refit.wgsl` for the nodes mp.first .. mp.first + mp.count
/// (one level; levels run deepest first so children are ready).
pub fn mesh_refit(mp: &MeshParams, posed: &[Vec4], tris: &[[u32; 4]], topo: &[[u32; 2]], nodes: &mut [BvhNode]) {
    for i in mp.first..mp.first + mp.count {
        let [first, count] = topo[i as usize];
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        let (mut area, mut dipole, mut weighted) = (0.0f32, Vec3::ZERO, Vec3::ZERO);
        if count == 0 {
            let (l, r) = (nodes[first as usize], nodes[first as usize + 1]);
            lo = Vec4::from(l.lo).xyz().min(Vec4::from(r.lo).xyz());
            hi = Vec4::from(l.hi).xyz().max(Vec4::from(r.hi).xyz());
            area = l.lo[3] + r.lo[3];
            dipole = Vec4::from(l.dipole).xyz() + Vec4::from(r.dipole).xyz();
            weighted = Vec4::from(l.centre).xyz() * l.lo[3] + Vec4::from(r.centre).xyz() * r.lo[3];
        } else {
            for t in first..first + count {
                let tri = tris[t as usize];
                let a = posed[tri[0] as usize].xyz();
                let b = posed[tri[1] as usize].xyz();
                let c = posed[tri[2] as usize].xyz();
                lo = lo.min(a.min(b.min(c)));
                hi = hi.max(a.max(b.max(c)));
                let av = (b - a).cross(c - a) * 0.5;
                let ar = av.length();
                area += ar;
                dipole += av;
                weighted += (a + b + c) * (ar / 3.0);
            }
        }
        nodes[i as usize] = finish(lo, hi, area, dipole, weighted);
    }
}

/// Winding number of triangle (a, b, c) seen from the origin: its solid
/// angle / 4π (Van Oosterom & Strackee).
pub fn tri_winding(a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    det.atan2(den) * (1.0 / (2.0 * std::f32::consts::PI))
}

/// Squared distance from p to triangle (a, b, c) (Ericson's closest point by regions).
pub fn tri_dist2(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (ap - ab * v).length_squared();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (ap - ac * w).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (bp - (c - b) * w).length_squared();
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (ap - ab * v - ac * w).length_squared()
}

fn v3(a: [f32; 4]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// Generalized winding number at q through the tree (WGSL `winding` in
/// shared/mesh_tree.wgsl).
pub fn winding(q: Vec3, posed: &[Vec4], tris: &[[u32; 4]], topo: &[[u32; 2]], nodes: &[BvhNode]) -> f32 {
    winding_by(q, tris, topo, |n| nodes[n as usize], |v| posed[v as usize].xyz())
}

/// [`winding`] with the tree's nodes and vertices read through `node` and
/// `vertex` (a mesh emitter's twin blends two keyframes' on the fly).
pub fn winding_by(
    q: Vec3,
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    node: impl Fn(u32) -> BvhNode,
    vertex: impl Fn(u32) -> Vec3,
) -> f32 {
    let mut stack = [0u32; STACK];
    let mut top = 1usize;
    let mut w = 0.0f32;
    while top > 0 {
        top -= 1;
        let n = stack[top];
        let nd = node(n);
        let d = v3(nd.centre) - q;
        let dist = d.length();
        if dist > BETA * nd.hi[3] {
            w += v3(nd.dipole).dot(d) / (4.0 * std::f32::consts::PI * dist * dist * dist);
            continue;
        }
        let [first, count] = topo[n as usize];
        if count == 0 {
            if top + 2 <= STACK {
                stack[top] = first + 1;
                stack[top + 1] = first;
                top += 2;
            }
        } else {
            for t in first..first + count {
                let tri = tris[t as usize];
                w += tri_winding(vertex(tri[0]) - q, vertex(tri[1]) - q, vertex(tri[2]) - q);
            }
        }
    }
    w
}

fn box_dist2(q: Vec3, node: &BvhNode) -> f32 {
    let e = (v3(node.lo) - q).max(q - v3(node.hi)).max(Vec3::ZERO);
    e.length_squared()
}

/// Squared distance from q to the nearest triangle, or `limit2` when none is
/// nearer (WGSL `nearest2`).
pub fn nearest2(q: Vec3, limit2: f32, posed: &[Vec4], tris: &[[u32; 4]], topo: &[[u32; 2]], nodes: &[BvhNode]) -> f32 {
    nearest(q, limit2, posed, tris, topo, nodes).0
}

/// The nearest triangle to q: (squared distance, index into `tris`), or
/// (`limit2`, `u32::MAX`) when none is nearer (WGSL `mesh_nearest`).
/// Triangles whose w is not 0 are passed over (a mesh collider's faces
/// inside its own solid; a mesh target's w are all 0).
pub fn nearest(
    q: Vec3,
    limit2: f32,
    posed: &[Vec4],
    tris: &[[u32; 4]],
    topo: &[[u32; 2]],
    nodes: &[BvhNode],
) -> (f32, u32) {
    let mut stack = [0u32; STACK];
    let mut top = 1usize;
    let mut best = (limit2, u32::MAX);
    while top > 0 {
        top -= 1;
        let n = stack[top] as usize;
        if box_dist2(q, &nodes[n]) >= best.0 {
            continue;
        }
        let [first, count] = topo[n];
        if count == 0 {
            // Nearer child last, so it is searched first.
            let dl = box_dist2(q, &nodes[first as usize]);
            let dr = box_dist2(q, &nodes[first as usize + 1]);
            if top + 2 <= STACK {
                let (near, far) = if dr < dl {
                    (first + 1, first)
                } else {
                    (first, first + 1)
                };
                stack[top] = far;
                stack[top + 1] = near;
                top += 2;
            }
        } else {
            for t in first..first + count {
                let tri = tris[t as usize];
                if tri[3] != 0 {
                    continue;
                }
                let d = tri_dist2(
                    q,
                    posed[tri[0] as usize].xyz(),
                    posed[tri[1] as usize].xyz(),
                    posed[tri[2] as usize].xyz(),
                );
                if d < best.0 {
                    best = (d, t);
                }
            }
        }
    }
    best
}

/// Whether triangle `t` lies buried inside the solid (WGSL
/// `collider_mesh_faces`): the winding number above ½ at `step` off its
/// centroid on both sides (a degenerate face counts as not buried).
pub fn buried(t: [u32; 4], step: f32, posed: &[Vec4], tris: &[[u32; 4]], topo: &[[u32; 2]], nodes: &[BvhNode]) -> bool {
    let [a, b, c] = [0, 1, 2].map(|k| posed[t[k] as usize].xyz());
    let cr = (b - a).cross(c - a);
    let l = cr.length();
    if l <= 0.0 {
        return false;
    }
    let (n, m) = (cr / l, (a + b + c) / 3.0);
    let w = |q: Vec3| winding(q, posed, tris, topo, nodes);
    w(m + n * step) > 0.5 && w(m - n * step) > 0.5
}

/// Barycentric weights of the point of triangle (a, b, c) nearest p, by the
/// regions of [`tri_dist2`] (WGSL `tri_bary`).
pub fn tri_bary(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return Vec3::X;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return Vec3::Y;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return Vec3::new(1.0 - v, v, 0.0);
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return Vec3::Z;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return Vec3::new(1.0 - w, 0.0, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return Vec3::new(0.0, 1.0 - w, w);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    Vec3::new(1.0 - v - w, v, w)
}

/// The signed distance from a winding number and a squared distance.
pub fn signed(w: f32, d2: f32) -> f32 {
    let d = d2.sqrt();
    if w > 0.5 {
        -d
    } else {
        d
    }
}

/// The exact reference: every triangle for every cell (winding number, squared distance).
pub fn mesh_sdf_brute(g: &Grid, positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<(f32, f32)> {
    use rayon::prelude::*;
    (0..g.n_cells())
        .into_par_iter()
        .map(|i| {
            let q = g.cell_centre(g.coord(i));
            let (mut w, mut d2) = (0.0f64, f32::INFINITY);
            for t in triangles {
                let [a, b, c] = t.map(|k| positions[k as usize]);
                w += tri_winding(a - q, b - q, c - q) as f64;
                d2 = d2.min(tri_dist2(q, a, b, c));
            }
            (w as f32, d2)
        })
        .collect()
}

/// mesh_refit over every level, deepest first (as the GPU records it).
pub fn refit(bvh: &Bvh, posed: &[Vec4], nodes: &mut [BvhNode]) {
    for &(first, count) in bvh.levels.iter().rev() {
        let mp = MeshParams {
            first,
            count,
            ..Default::default()
        };
        mesh_refit(&mp, posed, &bvh.tris, &bvh.topo, nodes);
    }
}

/// The refitted node data of `bvh` for a set of posed vertices.
pub fn refit_all(bvh: &Bvh, posed: &[Vec4]) -> Vec<BvhNode> {
    let mut nodes = vec![BvhNode::default(); bvh.topo.len()];
    refit(bvh, posed, &mut nodes);
    nodes
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An icosphere-ish UV sphere of radius r.
    pub fn sphere(r: f32, n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = vec![Vec3::new(0.0, r, 0.0)];
        for i in 1..n {
            let th = std::f32::consts::PI * i as f32 / n as f32;
            for j in 0..2 * n {
                let ph = std::f32::consts::PI * j as f32 / n as f32;
                p.push(Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin()) * r);
            }
        }
        p.push(Vec3::new(0.0, -r, 0.0));
        let ring = |i: u32, j: u32| 1 + (i - 1) * 2 * n + (j % (2 * n));
        let mut t = Vec::new();
        for j in 0..2 * n {
            t.push([0, ring(1, j + 1), ring(1, j)]);
        }
        for i in 1..n - 1 {
            for j in 0..2 * n {
                t.push([ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)]);
                t.push([ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)]);
            }
        }
        let last = p.len() as u32 - 1;
        for j in 0..2 * n {
            t.push([last, ring(n - 1, j), ring(n - 1, j + 1)]);
        }
        (p, t)
    }

    #[test]
    fn tree_matches_brute_force() {
        let (p, t) = sphere(0.6, 24);
        let g = Grid {
            origin: Vec3::splat(-1.0),
            cell: 2.0 / 24.0,
            dims: glam::UVec3::splat(24),
        };
        let bvh = Bvh::build(&p, &t);
        let posed: Vec<Vec4> = p.iter().map(|v| v.extend(0.0)).collect();
        let nodes = refit_all(&bvh, &posed);
        let brute = mesh_sdf_brute(&g, &p, &t);
        let mut wrong = 0;
        for (i, &(w, d2)) in brute.iter().enumerate() {
            let q = g.cell_centre(g.coord(i));
            let wt = winding(q, &posed, &bvh.tris, &bvh.topo, &nodes);
            let dt = nearest2(q, f32::INFINITY, &posed, &bvh.tris, &bvh.topo, &nodes);
            assert!((dt - d2).abs() <= 1e-6 * d2.max(1e-3), "cell {i}: {dt} vs {d2}");
            // Inside a closed sphere w = 1, outside 0.
            let expect = if q.length() < 0.6 { 1.0 } else { 0.0 };
            assert!(
                (w - expect).abs() < 0.02 || (q.length() - 0.6).abs() < 0.02,
                "{w} at {q}"
            );
            if (wt > 0.5) != (w > 0.5) && (q.length() - 0.6).abs() > 0.5 * g.cell {
                wrong += 1;
            }
            // First-order far field: about a percent of a node's share.
            assert!((wt - w).abs() < 0.05, "cell {i}: tree {wt} exact {w}");
        }
        assert_eq!(wrong, 0);
    }

    #[test]
    fn open_mesh_still_has_an_inside() {
        // The sphere with a band of triangles removed (a hole the size of a cap).
        let (p, mut t) = sphere(0.6, 16);
        t.drain(0..40);
        let g = Grid {
            origin: Vec3::splat(-1.0),
            cell: 2.0 / 20.0,
            dims: glam::UVec3::splat(20),
        };
        let brute = mesh_sdf_brute(&g, &p, &t);
        let mut inside_ok = 0;
        let mut inside_total = 0;
        for (i, &(w, _)) in brute.iter().enumerate() {
            let q = g.cell_centre(g.coord(i));
            if q.length() < 0.45 {
                inside_total += 1;
                inside_ok += (w > 0.5) as u32;
            }
            if q.length() > 0.75 {
                assert!(w < 0.5, "outside point {q} has winding {w}");
            }
        }
        assert_eq!(inside_ok, inside_total);
    }

    #[test]
    fn tri_distance_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        assert!((tri_dist2(Vec3::new(0.2, 0.2, 1.0), a, b, c) - 1.0).abs() < 1e-6);
        assert!((tri_dist2(Vec3::new(-1.0, -1.0, 0.0), a, b, c) - 2.0).abs() < 1e-6);
        assert!((tri_dist2(Vec3::new(0.5, -2.0, 0.0), a, b, c) - 4.0).abs() < 1e-6);
        assert!((tri_dist2(Vec3::new(1.0, 1.0, 0.0), a, b, c) - 0.5).abs() < 1e-6);
        assert!((tri_dist2(Vec3::new(3.0, 0.0, 0.0), a, b, c) - 4.0).abs() < 1e-6);
    }
}
