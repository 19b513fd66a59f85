//! Delaunay tetrahedralization of a mesh's vertices, and a flat-array point locator.
//!
//! Deforming mesh targets embed each rest-pose sample in a tetrahedron of the mesh's own
//! vertices (4 indices + barycentric coordinates), so the sample follows the animated
//! vertices. [`delaunay`] tetrahedralizes the vertex set (no Steiner points: a new point would
//! have no animated position) over its whole convex hull; [`TetLocator`] finds the tet of a
//! query point with flat arrays that the WGSL kernel `target_embed.wgsl` walks loop for loop.
//!
//! Construction: Bowyer–Watson insertion with exact predicates (`robust::orient3d` and
//! `robust::insphere` on the f32 input converted to f64; no tolerance anywhere). The hull is
//! handled with a symbolic vertex at infinity and "ghost" tets, one on each hull face, as in
//! CGAL and Shewchuk's codes, rather than a finite super tetrahedron: a super tet's vertices
//! are finite, so hull faces whose circumspheres reach them are never created (tets near the
//! hull go missing) unless it is made so large that the predicates' inputs lose meaning. With
//! ghosts nothing is approximate, and the union of the finite tets is always the convex hull
//! of the points inserted so far. A ghost on hull face f conflicts with point p when p is
//! strictly beyond f's plane, or on that plane and strictly inside f's circumcircle (tested
//! exactly as "strictly inside the circumsphere of the finite tet on f", the two being the
//! same for p in the plane). With the strict tests every face on the cavity's boundary sees p
//! strictly from inside (finite/finite pairs by the locally-Delaunay argument, finite/ghost
//! pairs by the rule above), so every new tet has positive exact volume even for lattice,
//! cospherical and coplanar inputs, where the result is one of the Delaunay triangulations.
//!
//! Points are inserted in Morton order of a cubic 21-bit grid over their bounding box; each is
//! located by a stochastic visibility walk from the last tet created (a capped walk falls back
//! to a linear scan, so degenerate cycles cannot hang it). Exact duplicates are found as a
//! vertex of the tet that contains them and skipped (the lowest index of a group is used).
//! Measured (release build, one thread, the 2-core development VM; `tests::timing`): 20 000
//! random points in a cube 0.12–0.16 s (133 790 tets), a 28³ lattice (21 952 points, cospherical
//! everywhere, so insphere takes its exact path) 0.34 s, a 19 881-vertex UV sphere 0.09 s; the
//! locator for the 20 000 points builds in about 45 ms and answers 100 000 queries in 0.12 s.
//!
//! The locator is a uniform grid of cubic cells whose CSR lists hold the tets whose bounding
//! box overlaps the cell (about 34 per cell for random points: a tet's box spans several
//! cells); cells outside every box get the list of the nearest listed cell (an exact
//! squared-distance transform over cell centres), so every query gets candidates.

use glam::{UVec3, Vec3};

/// The symbolic vertex at infinity of ghost tets.
const INF: u32 = u32::MAX;
/// Vertex marker of a free slot in the builder's tet array.
const DEAD: u32 = u32::MAX - 1;
/// No tet (walk bookkeeping).
const NO_TET: u32 = u32::MAX;

type P3 = [f64; 3];

#[inline]
fn coord(p: &P3) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// Exact sign of (b-a)·((c-a)×(d-a)) (positive for a positively oriented tet; robust's
/// `orient3d` has the opposite sign convention).
#[inline]
fn orient(a: &P3, b: &P3, c: &P3, d: &P3) -> f64 {
    -robust::orient3d(coord(a), coord(b), coord(c), coord(d))
}

/// Exact: positive when e is strictly inside the circumsphere of [a,b,c,d], for
/// `orient(a, b, c, d) > 0` (robust's sign is reversed for its own orientation convention).
#[inline]
fn insphere(a: &P3, b: &P3, c: &P3, d: &P3, e: &P3) -> f64 {
    -robust::insphere(coord(a), coord(b), coord(c), coord(d), coord(e))
}

/// Exact: a, b, c on one line (all three axis projections degenerate).
fn collinear(a: &P3, b: &P3, c: &P3) -> bool {
    let proj = |p: &P3, i: usize, j: usize| robust::Coord { x: p[i], y: p[j] };
    [(0, 1), (1, 2), (2, 0)]
        .iter()
        .all(|&(i, j)| robust::orient2d(proj(a, i, j), proj(b, i, j), proj(c, i, j)) == 0.0)
}

/// Spread the low 21 bits of v to every third bit.
fn spread3(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// Indices of `pts` in Morton order of a cubic grid over their bounding box (ties by index).
fn morton_order(pts: &[P3]) -> Vec<u32> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in pts {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f64, f64::max);
    let scale = if ext > 0.0 { 2_097_151.0 / ext } else { 0.0 };
    let mut keyed: Vec<(u64, u32)> = pts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = |k: usize| ((p[k] - lo[k]) * scale).clamp(0.0, 2_097_151.0) as u64;
            (spread3(q(0)) | (spread3(q(1)) << 1) | (spread3(q(2)) << 2), i as u32)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// A tet of the builder: vertices (INF for the ghost vertex, DEAD for a free slot) and the
/// neighbour opposite each vertex. Finite tets and ghosts are positively oriented: for a ghost
/// with INF at position k, replacing INF by a point strictly beyond its hull face gives a
/// positively oriented tet.
#[derive(Clone, Copy, Debug)]
struct Tet {
    v: [u32; 4],
    n: [u32; 4],
}

/// Where a point was found.
enum Found {
    /// A tet in conflict with it: a finite tet containing it or a ghost it lies beyond.
    Tet(u32),
    /// It equals a vertex already inserted.
    Duplicate,
}

/// A new tet waiting to be created: vertices, the face index holding the new point, the tet
/// outside the cavity across that face and the slot in that tet's neighbour list to update.
#[derive(Clone, Copy)]
struct Pending {
    v: [u32; 4],
    face: u8,
    outer: u32,
    outer_slot: u8,
}

struct Builder {
    pts: Vec<P3>,
    tets: Vec<Tet>,
    free: Vec<u32>,
    /// Per tet: `stamp` = in the current cavity, `stamp + 1` = tested, not in conflict.
    mark: Vec<u64>,
    stamp: u64,
    rng: u64,
    last: u32,
    stack: Vec<u32>,
    cavity: Vec<u32>,
    pending: Vec<Pending>,
    links: Vec<(u64, u32, u8)>,
}

fn internal(what: &str) -> String {
    format!("internal error in the Delaunay construction ({what}); please report the input")
}

impl Builder {
    #[inline]
    fn pt(&self, i: u32) -> &P3 {
        &self.pts[i as usize]
    }

    #[inline]
    fn ghost_slot(v: &[u32; 4]) -> Option<usize> {
        v.iter().position(|&x| x == INF)
    }

    /// orient of the (finite apart from position i) tet v with vertex i replaced by q.
    #[inline]
    fn orient_with(&self, v: &[u32; 4], i: usize, q: &P3) -> f64 {
        let g = |k: usize| if k == i { q } else { self.pt(v[k]) };
        orient(g(0), g(1), g(2), g(3))
    }

    #[inline]
    fn insphere_tet(&self, v: &[u32; 4], q: &P3) -> f64 {
        insphere(self.pt(v[0]), self.pt(v[1]), self.pt(v[2]), self.pt(v[3]), q)
    }

    /// Is q strictly inside tet t's circumsphere (for a ghost: strictly beyond its hull face, or
    /// on the face's plane and strictly inside its circumcircle)?
    fn conflict(&self, t: u32, q: &P3) -> bool {
        let tet = &self.tets[t as usize];
        match Self::ghost_slot(&tet.v) {
            None => self.insphere_tet(&tet.v, q) > 0.0,
            Some(k) => {
                let o = self.orient_with(&tet.v, k, q);
                if o != 0.0 {
                    o > 0.0
                } else {
                    let f = &self.tets[tet.n[k] as usize];
                    self.insphere_tet(&f.v, q) > 0.0
                }
            }
        }
    }

    fn next_rand(&mut self) -> u64 {
        // xorshift64*: deterministic, only breaks walk cycles.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        self.rng.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn alloc(&mut self, tet: Tet) -> Result<u32, String> {
        if let Some(t) = self.free.pop() {
            self.tets[t as usize] = tet;
            Ok(t)
        } else {
            if self.tets.len() >= DEAD as usize - 1 {
                return Err("too many tetrahedra for u32 indices".into());
            }
            self.tets.push(tet);
            self.mark.push(0);
            Ok(self.tets.len() as u32 - 1)
        }
    }

    /// Finite tet t contains q: is q one of its vertices?
    fn found_in(&self, t: u32, q: &P3) -> Found {
        if self.tets[t as usize].v.iter().any(|&x| self.pt(x) == q) {
            Found::Duplicate
        } else {
            Found::Tet(t)
        }
    }

    /// Stochastic visibility walk from the last tet created.
    fn walk(&mut self, q: &P3) -> Result<Found, String> {
        let mut t = self.last;
        if let Some(k) = Self::ghost_slot(&self.tets[t as usize].v) {
            t = self.tets[t as usize].n[k];
        }
        let mut prev = NO_TET;
        let limit = 4 * self.tets.len() + 64;
        'steps: for _ in 0..limit {
            let tet = self.tets[t as usize];
            let r = (self.next_rand() >> 40) as usize;
            for j in 0..4 {
                let i = (r + j) & 3;
                let nb = tet.n[i];
                if nb == prev {
                    continue; // q is strictly on this side of the face we came through
                }
                if self.orient_with(&tet.v, i, q) < 0.0 {
                    if Self::ghost_slot(&self.tets[nb as usize].v).is_some() {
                        return Ok(Found::Tet(nb)); // q is strictly beyond a hull face
                    }
                    prev = t;
                    t = nb;
                    continue 'steps;
                }
            }
            return Ok(self.found_in(t, q));
        }
        self.scan(q)
    }

    /// Linear-scan point location (only when a walk runs too long).
    fn scan(&self, q: &P3) -> Result<Found, String> {
        let alive = |tet: &&Tet| tet.v[0] != DEAD;
        for (t, tet) in self.tets.iter().enumerate().filter(|(_, tet)| alive(tet)) {
            if Self::ghost_slot(&tet.v).is_none() && (0..4).all(|i| self.orient_with(&tet.v, i, q) >= 0.0) {
                return Ok(self.found_in(t as u32, q));
            }
        }
        for (t, tet) in self.tets.iter().enumerate().filter(|(_, tet)| alive(tet)) {
            if let Some(k) = Self::ghost_slot(&tet.v) {
                if self.orient_with(&tet.v, k, q) > 0.0 {
                    return Ok(Found::Tet(t as u32));
                }
            }
        }
        Err(internal("point location failed"))
    }

    /// Bowyer–Watson insertion of point pi.
    fn insert(&mut self, pi: u32) -> Result<(), String> {
        let q = self.pts[pi as usize];
        let start = match self.walk(&q)? {
            Found::Duplicate => return Ok(()),
            Found::Tet(t) => t,
        };
        if !self.conflict(start, &q) {
            return Err(internal("located tet not in conflict"));
        }
        self.stamp += 2;
        let (inside, outside) = (self.stamp, self.stamp + 1);
        self.cavity.clear();
        self.stack.clear();
        self.pending.clear();
        self.mark[start as usize] = inside;
        self.cavity.push(start);
        self.stack.push(start);
        while let Some(t) = self.stack.pop() {
            let tet = self.tets[t as usize];
            for (i, &nb) in tet.n.iter().enumerate() {
                let m = self.mark[nb as usize];
                if m == inside {
                    continue;
                }
                if m != outside && self.conflict(nb, &q) {
                    self.mark[nb as usize] = inside;
                    self.cavity.push(nb);
                    self.stack.push(nb);
                } else {
                    self.mark[nb as usize] = outside;
                    let outer_slot = self.tets[nb as usize]
                        .n
                        .iter()
                        .position(|&x| x == t)
                        .ok_or_else(|| internal("asymmetric adjacency"))?;
                    let mut v = tet.v;
                    v[i] = pi;
                    self.pending.push(Pending {
                        v,
                        face: i as u8,
                        outer: nb,
                        outer_slot: outer_slot as u8,
                    });
                }
            }
        }
        for k in 0..self.cavity.len() {
            let t = self.cavity[k];
            self.tets[t as usize].v = [DEAD; 4];
            self.free.push(t);
        }
        self.links.clear();
        for k in 0..self.pending.len() {
            let pd = self.pending[k];
            let mut n = [NO_TET; 4];
            n[pd.face as usize] = pd.outer;
            let nt = self.alloc(Tet { v: pd.v, n })?;
            self.tets[pd.outer as usize].n[pd.outer_slot as usize] = nt;
            let i = pd.face as usize;
            for j in (0..4).filter(|&j| j != i) {
                // The face opposite j is {pi} ∪ edge (the two vertices other than i and j).
                let mut e = (0..4).filter(|&k| k != i && k != j).map(|k| pd.v[k]);
                let (a, b) = (e.next().unwrap_or(INF), e.next().unwrap_or(INF));
                let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                self.links.push((key, nt, j as u8));
            }
        }
        self.links.sort_unstable();
        if self.links.len() & 1 == 1 {
            return Err(internal("cavity boundary is not closed"));
        }
        for k in (0..self.links.len()).step_by(2) {
            let (ka, ta, ja) = self.links[k];
            let (kb, tb, jb) = self.links[k + 1];
            if ka != kb || self.links.get(k + 2).is_some_and(|l| l.0 == ka) {
                return Err(internal("cavity boundary is not a manifold"));
            }
            self.tets[ta as usize].n[ja as usize] = tb;
            self.tets[tb as usize].n[jb as usize] = ta;
        }
        self.last = self.links.first().map_or(self.last, |l| l.1);
        Ok(())
    }

    /// The first tet [a,b,c,d] (positively oriented) and its 4 ghosts.
    fn init(&mut self, mut v: [u32; 4]) {
        if orient(self.pt(v[0]), self.pt(v[1]), self.pt(v[2]), self.pt(v[3])) < 0.0 {
            v.swap(0, 1);
        }
        self.tets.push(Tet { v, n: [1, 2, 3, 4] });
        for i in 0..4 {
            // Ghost i on the face opposite v[i]: INF replaces v[i], and a swap of two other
            // vertices makes "INF := a point beyond the face" positive.
            let mut g = v;
            g[i] = INF;
            g.swap((i + 1) % 4, (i + 2) % 4);
            let mut n = [0u32; 4];
            for (j, &w) in g.iter().enumerate() {
                // Opposite the finite vertex w lies the ghost of the face that lacks w.
                n[j] = if w == INF {
                    0
                } else {
                    1 + v.iter().position(|&x| x == w).unwrap_or(0) as u32
                };
            }
            self.tets.push(Tet { v: g, n });
        }
        self.mark = vec![0; self.tets.len()];
        self.last = 0;
    }
}

/// Build the triangulation (with ghosts), inserting in `order` (Morton order when None).
fn build(points: &[Vec3], order: Option<&[u32]>) -> Result<Builder, String> {
    if points.len() > (u32::MAX / 8) as usize {
        return Err(format!("too many points ({}) for u32 tet indices", points.len()));
    }
    if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(format!("point {i} has a non-finite coordinate ({p})"));
    }
    if points.len() < 4 {
        return Err(format!("at least 4 distinct points are needed, got {}", points.len()));
    }
    // `+ 0.0` turns -0.0 into 0.0 so equal points compare equal bit for bit as well.
    let pts: Vec<P3> = points
        .iter()
        .map(|p| [p.x as f64 + 0.0, p.y as f64 + 0.0, p.z as f64 + 0.0])
        .collect();
    let order = match order {
        Some(o) => o.to_vec(),
        None => morton_order(&pts),
    };
    let a = order[0];
    let pa = pts[a as usize];
    let find = |pred: &dyn Fn(&P3) -> bool| order.iter().copied().find(|&i| pred(&pts[i as usize]));
    let fewer = "all points are coplanar or there are fewer than 4 distinct points";
    let b = find(&|p| *p != pa).ok_or_else(|| format!("{fewer} (all {} points are equal)", points.len()))?;
    let pb = pts[b as usize];
    let c = find(&|p| !collinear(&pa, &pb, p)).ok_or_else(|| format!("{fewer} (all points are collinear)"))?;
    let pc = pts[c as usize];
    let d = find(&|p| orient(&pa, &pb, &pc, p) != 0.0).ok_or_else(|| fewer.to_string())?;
    let mut bld = Builder {
        pts,
        tets: Vec::with_capacity(points.len() * 7 + 16),
        free: Vec::new(),
        mark: Vec::new(),
        stamp: 0,
        rng: 0x9e37_79b9_7f4a_7c15,
        last: 0,
        stack: Vec::new(),
        cavity: Vec::new(),
        pending: Vec::new(),
        links: Vec::new(),
    };
    bld.init([a, b, c, d]);
    for &i in &order {
        if i != a && i != b && i != c && i != d {
            bld.insert(i)?;
        }
    }
    Ok(bld)
}

/// Delaunay tetrahedralization of `points` (Bowyer–Watson with exact predicates from `robust`).
/// Returns tetrahedra as indices into `points`, every one positively oriented:
/// (b-a)·((c-a)×(d-a)) > 0 for \[a,b,c,d\]. Exact duplicate points are used once (the others
/// appear in no tet). The union of the tets is the convex hull of the points.
/// Errors (as a String message) when fewer than 4 distinct points or all points are coplanar,
/// or when a coordinate is not finite.
pub fn delaunay(points: &[Vec3]) -> Result<Vec<[u32; 4]>, String> {
    let b = build(points, None)?;
    Ok(b.tets
        .iter()
        .filter(|t| t.v[0] != DEAD && !t.v.contains(&INF))
        .map(|t| t.v)
        .collect())
}

/// A uniform grid over the tets' bounding box; each cell lists (CSR) the tets whose
/// bounding box overlaps the cell, in increasing tet index. Cells that no tet's box overlaps
/// (outside the hull) list the tets of the nearest such cell instead, so every cell lists tets.
#[derive(Clone, Debug)]
pub struct TetLocator {
    /// Min corner of the grid.
    pub origin: Vec3,
    /// Edge of the cubic cells.
    pub cell: f32,
    /// Cells per axis, each 1..=128.
    pub dims: UVec3,
    /// len = cells + 1; cell index = x + dims.x*(y + dims.y*z).
    pub offsets: Vec<u32>,
    /// Tet indices.
    pub items: Vec<u32>,
}

/// For every cell, a non-empty cell nearest to it by centre distance (itself when non-empty):
/// an exact separable squared-distance transform (rows, then columns, then pillars; ties go to
/// the lower coordinate in each pass). Requires at least one non-empty cell.
fn nearest_nonempty(dims: UVec3, nonempty: &[bool]) -> Vec<u32> {
    let (nx, ny, nz) = (dims.x as usize, dims.y as usize, dims.z as usize);
    let idx = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    let mut dist = vec![u32::MAX; nonempty.len()];
    let mut site = vec![u32::MAX; nonempty.len()];
    for z in 0..nz {
        for y in 0..ny {
            let mut left: Option<usize> = None;
            for x in 0..nx {
                let c = idx(x, y, z);
                if nonempty[c] {
                    left = Some(x);
                }
                if let Some(l) = left {
                    dist[c] = ((x - l) * (x - l)) as u32;
                    site[c] = idx(l, y, z) as u32;
                }
            }
            let mut right: Option<usize> = None;
            for x in (0..nx).rev() {
                let c = idx(x, y, z);
                if nonempty[c] {
                    right = Some(x);
                }
                if let Some(r) = right {
                    let d = ((r - x) * (r - x)) as u32;
                    if d < dist[c] {
                        dist[c] = d;
                        site[c] = idx(r, y, z) as u32;
                    }
                }
            }
        }
    }
    // One pass along an axis: dist(u) = min over u' of dist(u') + (u - u')².
    let mut line_pass = |len: usize, lines: &mut dyn Iterator<Item = (usize, usize)>| {
        let mut d0 = vec![0u32; len];
        let mut s0 = vec![0u32; len];
        for (base, stride) in lines {
            for u in 0..len {
                d0[u] = dist[base + u * stride];
                s0[u] = site[base + u * stride];
            }
            for u in 0..len {
                let (mut bd, mut bs) = (u32::MAX, u32::MAX);
                for (w, (&dw, &sw)) in d0.iter().zip(&s0).enumerate() {
                    if dw != u32::MAX {
                        let d = dw + (u.abs_diff(w) * u.abs_diff(w)) as u32;
                        if d < bd {
                            bd = d;
                            bs = sw;
                        }
                    }
                }
                dist[base + u * stride] = bd;
                site[base + u * stride] = bs;
            }
        }
    };
    line_pass(ny, &mut (0..nz).flat_map(|z| (0..nx).map(move |x| (idx(x, 0, z), nx))));
    line_pass(
        nz,
        &mut (0..ny).flat_map(|y| (0..nx).map(move |x| (idx(x, y, 0), nx * ny))),
    );
    site
}

impl TetLocator {
    /// Cell count chosen so cells hold a handful of tets on average (about one cell per tet,
    /// at most 128 per axis), cubic cells covering the bounding box of all tet vertices.
    pub fn new(points: &[Vec3], tets: &[[u32; 4]]) -> TetLocator {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for &i in tets.iter().flatten() {
            lo = lo.min(points[i as usize]);
            hi = hi.max(points[i as usize]);
        }
        let ext = hi - lo;
        let emax = ext.max_element();
        let mut loc = TetLocator {
            origin: if lo.is_finite() { lo } else { Vec3::ZERO },
            cell: 1.0,
            dims: UVec3::ONE,
            offsets: Vec::new(),
            items: Vec::new(),
        };
        if emax > 0.0 && emax.is_finite() && lo.is_finite() {
            let e = ext.max(Vec3::splat(emax / 128.0));
            let c0 = ((e.x as f64 * e.y as f64 * e.z as f64 / tets.len() as f64).cbrt() as f32).max(emax / 128.0);
            loc.dims = (e / c0).ceil().clamp(Vec3::ONE, Vec3::splat(128.0)).as_uvec3();
            loc.cell = (ext / loc.dims.as_vec3()).max_element() * (1.0 + 1e-6);
        }
        let cells = (loc.dims.x * loc.dims.y * loc.dims.z) as usize;
        let range = |t: &[u32; 4]| {
            let p = t.map(|i| points[i as usize]);
            let bl = p[0].min(p[1]).min(p[2].min(p[3]));
            let bh = p[0].max(p[1]).max(p[2].max(p[3]));
            (loc.cell_of(bl), loc.cell_of(bh))
        };
        let for_cells = |(a, b): (UVec3, UVec3), f: &mut dyn FnMut(usize)| {
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        f((x + loc.dims.x * (y + loc.dims.y * z)) as usize);
                    }
                }
            }
        };
        let mut count = vec![0usize; cells + 1];
        for t in tets {
            for_cells(range(t), &mut |c| count[c + 1] += 1);
        }
        for c in 0..cells {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[cells]];
        for (k, t) in tets.iter().enumerate() {
            for_cells(range(t), &mut |c| {
                items[fill[c]] = k as u32;
                fill[c] += 1;
            });
        }
        let to_u32 = |n: usize| u32::try_from(n).expect("TetLocator: more than u32::MAX cell entries");
        let nonempty: Vec<bool> = (0..cells).map(|c| count[c + 1] > count[c]).collect();
        if tets.is_empty() || nonempty.iter().all(|&x| x) {
            loc.offsets = count.into_iter().map(to_u32).collect();
            loc.items = items;
            return loc;
        }
        let site = nearest_nonempty(loc.dims, &nonempty);
        loc.offsets.reserve(cells + 1);
        loc.offsets.push(0);
        for &s in &site {
            let s = s as usize;
            loc.items.extend_from_slice(&items[count[s]..count[s + 1]]);
            loc.offsets.push(to_u32(loc.items.len()));
        }
        loc
    }

    /// The grid cell of p, clamped into the grid (as `target_embed.wgsl` computes it).
    fn cell_of(&self, p: Vec3) -> UVec3 {
        clamped_cell(self.origin, self.cell, self.dims, p)
    }

    /// The tet for point p and its barycentric coordinates (l0, l1, l2, l3), sum 1.
    /// p's cell is clamped into the grid (so points outside still get the nearest candidates).
    /// Among the cell's tets (in list order) the one whose smallest barycentric coordinate is
    /// largest wins (the first one on ties, i.e. only a strictly larger value replaces the best).
    /// A point inside a tet therefore gets it (min >= 0); a point outside all gets an extrapolation.
    /// If the cell lists no tet (only when there are no tets), or no candidate's minimum beats
    /// -3e38 (p not finite), return (u32::MAX, [0.0; 4]).
    /// Mirrors `target_embed.wgsl` step for step (best starts at -3e38, min(min(l0,l1),min(l2,l3))).
    pub fn locate(&self, points: &[Vec3], tets: &[[u32; 4]], p: Vec3) -> (u32, [f32; 4]) {
        locate_in(
            self.origin,
            self.cell,
            self.dims,
            &self.offsets,
            &self.items,
            tets,
            |k| points[k as usize],
            p,
        )
    }
}

fn clamped_cell(origin: Vec3, cell: f32, dims: UVec3, p: Vec3) -> UVec3 {
    let u = ((p - origin) / cell).floor();
    u.max(Vec3::ZERO).min((dims - UVec3::ONE).as_vec3()).as_uvec3()
}

/// [`TetLocator::locate`] on the locator's flat arrays, with the tet corners
/// given by `corner` (the `target_embed` twin reads them from its vec4 buffer).
#[allow(clippy::too_many_arguments)]
pub fn locate_in(
    origin: Vec3,
    cell: f32,
    dims: UVec3,
    offsets: &[u32],
    items: &[u32],
    tets: &[[u32; 4]],
    corner: impl Fn(u32) -> Vec3,
    p: Vec3,
) -> (u32, [f32; 4]) {
    let c = clamped_cell(origin, cell, dims, p);
    let ci = (c.x + dims.x * (c.y + dims.y * c.z)) as usize;
    let mut best = u32::MAX;
    let mut best_min = -3.0e38f32;
    let mut best_l = [0.0f32; 4];
    for &t in &items[offsets[ci] as usize..offsets[ci + 1] as usize] {
        let v = tets[t as usize];
        let l = barycentric(corner(v[0]), corner(v[1]), corner(v[2]), corner(v[3]), p);
        let m = l[0].min(l[1]).min(l[2].min(l[3]));
        if m > best_min {
            best_min = m;
            best = t;
            best_l = l;
        }
    }
    (best, best_l)
}

/// Barycentric coordinates of p in tet \[a,b,c,d\], in f32, exactly this formula
/// (a GPU kernel repeats it; keep the operation order):
///   vb = b - a; vc = c - a; vd = d - a; vp = p - a;
///   det = vb.dot(vc.cross(vd));
///   l1 = vp.dot(vc.cross(vd)) / det; l2 = vb.dot(vp.cross(vd)) / det; l3 = vb.dot(vc.cross(vp)) / det;
///   l0 = 1.0 - l1 - l2 - l3;
pub fn barycentric(a: Vec3, b: Vec3, c: Vec3, d: Vec3, p: Vec3) -> [f32; 4] {
    let vb = b - a;
    let vc = c - a;
    let vd = d - a;
    let vp = p - a;
    let det = vb.dot(vc.cross(vd));
    let l1 = vp.dot(vc.cross(vd)) / det;
    let l2 = vb.dot(vp.cross(vd)) / det;
    let l3 = vb.dot(vc.cross(vp)) / det;
    [1.0 - l1 - l2 - l3, l1, l2, l3]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{HashMap, HashSet};
    use std::time::Instant;

    /// splitmix64 PRNG.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
        fn f32(&mut self) -> f32 {
            (self.next() >> 40) as f32 / (1u64 << 24) as f32
        }
        fn vec3(&mut self) -> Vec3 {
            Vec3::new(self.f32(), self.f32(), self.f32())
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    fn p64(p: Vec3) -> P3 {
        [p.x as f64, p.y as f64, p.z as f64]
    }

    fn volume(points: &[Vec3], t: &[u32; 4]) -> f64 {
        let [a, b, c, d] = t.map(|i| p64(points[i as usize]));
        let s = |u: P3, v: P3| [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
        let (vb, vc, vd) = (s(b, a), s(c, a), s(d, a));
        let cr = [
            vc[1] * vd[2] - vc[2] * vd[1],
            vc[2] * vd[0] - vc[0] * vd[2],
            vc[0] * vd[1] - vc[1] * vd[0],
        ];
        (vb[0] * cr[0] + vb[1] * cr[1] + vb[2] * cr[2]) / 6.0
    }

    fn cube_corners(lo: f32, hi: f32) -> Vec<Vec3> {
        (0..8)
            .map(|i| {
                let c = |b: u32| if i & b != 0 { hi } else { lo };
                Vec3::new(c(1), c(2), c(4))
            })
            .collect()
    }

    fn key(p: Vec3) -> [u64; 3] {
        p64(p).map(|x| (x + 0.0).to_bits())
    }

    /// The lowest index of each group of equal points.
    fn distinct(points: &[Vec3]) -> HashSet<u32> {
        let mut seen = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            seen.entry(key(*p)).or_insert(i as u32);
        }
        seen.into_values().collect()
    }

    /// Checks the tetrahedralization independently of the builder: positive tets (exact), each
    /// face in one or two tets (two: on opposite sides), every one-tet face on a supporting
    /// plane of the point set, exactly the distinct points used. Returns the f64 volume sum.
    fn check(points: &[Vec3], tets: &[[u32; 4]]) -> f64 {
        let n = points.len() as u32;
        let pts: Vec<P3> = points.iter().map(|&p| p64(p)).collect();
        let mut faces: HashMap<[u32; 3], Vec<(u32, f64)>> = HashMap::new();
        let mut vol = 0.0;
        for (k, t) in tets.iter().enumerate() {
            assert!(t.iter().all(|&i| i < n), "tet {k} {t:?}: index out of range");
            let [a, b, c, d] = t.map(|i| &pts[i as usize]);
            assert!(orient(a, b, c, d) > 0.0, "tet {k} {t:?} is not positively oriented");
            let v = volume(points, t);
            assert!(v > 0.0, "tet {k} {t:?}: f64 volume {v}");
            vol += v;
            for i in 0..4 {
                let mut f = [t[(i + 1) % 4], t[(i + 2) % 4], t[(i + 3) % 4]];
                f.sort_unstable();
                let [x, y, z] = f.map(|j| &pts[j as usize]);
                let side = orient(x, y, z, &pts[t[i] as usize]);
                assert!(side != 0.0);
                faces.entry(f).or_default().push((t[i], side));
            }
        }
        for (f, list) in &faces {
            match list.len() {
                2 => assert!(list[0].1 * list[1].1 < 0.0, "face {f:?}: both tets on one side"),
                1 => {
                    let [x, y, z] = f.map(|j| &pts[j as usize]);
                    let s = list[0].1;
                    for (m, p) in pts.iter().enumerate() {
                        let o = orient(x, y, z, p);
                        assert!(
                            o * s >= 0.0,
                            "boundary face {f:?} is not on the hull: point {m} beyond it"
                        );
                    }
                }
                k => panic!("face {f:?} in {k} tets"),
            }
        }
        // Exactly one index of each group of equal points is used.
        let used: HashSet<u32> = tets.iter().flatten().copied().collect();
        let mut groups: HashMap<[u64; 3], usize> = HashMap::new();
        for &i in &used {
            *groups.entry(key(points[i as usize])).or_default() += 1;
        }
        assert_eq!(groups.len(), distinct(points).len(), "some distinct point is unused");
        assert!(groups.values().all(|&k| k == 1), "a duplicate point is used twice");
        vol
    }

    /// Morton-order insertion (`delaunay`) uses the lowest index of each group of equal points.
    fn check_lowest_used(points: &[Vec3], tets: &[[u32; 4]]) {
        let used: HashSet<u32> = tets.iter().flatten().copied().collect();
        assert_eq!(
            used,
            distinct(points),
            "used vertices differ from the lowest-index distinct points"
        );
    }

    /// No point strictly inside any tet's circumsphere (brute force).
    fn check_empty_spheres(points: &[Vec3], tets: &[[u32; 4]]) {
        let pts: Vec<P3> = points.iter().map(|&p| p64(p)).collect();
        for t in tets {
            let [a, b, c, d] = t.map(|i| &pts[i as usize]);
            for (m, p) in pts.iter().enumerate() {
                assert!(
                    insphere(a, b, c, d, p) <= 0.0,
                    "point {m} inside the circumsphere of {t:?}"
                );
            }
        }
    }

    /// Internal consistency of the builder: symmetric adjacency over matching faces, one
    /// ghost per hull face, ghosts facing out with every point on or inside their face.
    fn check_builder(b: &Builder) {
        for (t, tet) in b.tets.iter().enumerate().filter(|(_, t)| t.v[0] != DEAD) {
            for i in 0..4 {
                let nb = &b.tets[tet.n[i] as usize];
                assert!(nb.v[0] != DEAD, "tet {t} has a dead neighbour");
                let j = nb.n.iter().position(|&x| x == t as u32).expect("asymmetric adjacency");
                let mut f1: Vec<u32> = (0..4).filter(|&k| k != i).map(|k| tet.v[k]).collect();
                let mut f2: Vec<u32> = (0..4).filter(|&k| k != j).map(|k| nb.v[k]).collect();
                f1.sort_unstable();
                f2.sort_unstable();
                assert_eq!(f1, f2, "neighbours {t} and {} do not share the face", tet.n[i]);
            }
            if let Some(k) = Builder::ghost_slot(&tet.v) {
                for p in &b.pts {
                    assert!(b.orient_with(&tet.v, k, p) <= 0.0, "point beyond ghost {t}");
                }
            }
        }
    }

    fn random_cube(n: usize, seed: u64) -> Vec<Vec3> {
        let mut rng = Rng(seed);
        let mut pts = cube_corners(0.0, 1.0);
        while pts.len() < n {
            pts.push(rng.vec3());
        }
        pts
    }

    fn assert_rel(a: f64, b: f64, what: &str) {
        assert!((a - b).abs() <= 1e-9 * b.abs(), "{what}: {a} vs {b}");
    }

    #[test]
    fn predicate_conventions() {
        let o = [0.0; 3];
        let (x, y, z) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        assert!(orient(&o, &x, &y, &z) > 0.0);
        assert!(orient(&o, &y, &x, &z) < 0.0);
        assert!(insphere(&o, &x, &y, &z, &[0.3, 0.3, 0.3]) > 0.0);
        assert!(insphere(&o, &x, &y, &z, &[2.0, 2.0, 2.0]) < 0.0);
        assert_eq!(insphere(&o, &x, &y, &z, &[1.0, 1.0, 1.0]), 0.0);
        assert!(collinear(&o, &x, &[3.0, 0.0, 0.0]) && !collinear(&o, &x, &y));
    }

    #[test]
    fn barycentric_formula() {
        let (a, b, c, d) = (Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z);
        assert_eq!(barycentric(a, b, c, d, Vec3::new(0.25, 0.25, 0.25)), [0.25; 4]);
        assert_eq!(
            barycentric(a, b, c, d, Vec3::new(0.5, 0.0, 0.25)),
            [0.25, 0.5, 0.0, 0.25]
        );
        assert_eq!(
            barycentric(a, b, c, d, Vec3::new(-1.0, 0.0, 0.0)),
            [2.0, -1.0, 0.0, 0.0]
        );
    }

    #[test]
    fn random_points_in_a_cube() {
        let mut pts = random_cube(1990, 1);
        let mut rng = Rng(99);
        for _ in 0..10 {
            let p = pts[8 + rng.below(1900)];
            pts.push(p); // exact duplicates
        }
        let tets = delaunay(&pts).unwrap();
        assert_rel(check(&pts, &tets), 1.0, "volume");
        check_lowest_used(&pts, &tets);
        let b = build(&pts, None).unwrap();
        check_builder(&b);
        // Duplicates: the lowest index of each group is the one used.
        let used: HashSet<u32> = tets.iter().flatten().copied().collect();
        assert!((1990..2000).all(|i| !used.contains(&i)));
        // The walk's fallback scan finds a conflicting tet inside and outside the hull.
        for k in 0..200 {
            let q = p64((rng.vec3() - 0.25) * 1.5);
            match b.scan(&q).unwrap() {
                Found::Tet(t) => assert!(b.conflict(t, &q), "scan {k}: tet {t} not in conflict"),
                Found::Duplicate => panic!("scan {k}: not a vertex"),
            }
        }
        assert!(matches!(b.scan(&p64(pts[100])), Ok(Found::Duplicate)));
        // (No "same twice" check: delaunay is a pure function of its input,
        // with no hashing or threads, so a second call could not differ.)
    }

    #[test]
    fn empty_circumspheres() {
        let pts = random_cube(300, 2);
        let tets = delaunay(&pts).unwrap();
        assert_rel(check(&pts, &tets), 1.0, "volume");
        check_empty_spheres(&pts, &tets);
        // Scaled and shifted far from the origin: still exact.
        let far: Vec<Vec3> = pts.iter().map(|&p| p * 1.0e6 + Vec3::splat(3.0e7)).collect();
        let tets = delaunay(&far).unwrap();
        check(&far, &tets);
        check_empty_spheres(&far, &tets);
    }

    fn lattice(n: usize, h: f32) -> Vec<Vec3> {
        let mut pts = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    pts.push(Vec3::new(x as f32, y as f32, z as f32) * h);
                }
            }
        }
        pts
    }

    #[test]
    fn regular_lattice() {
        let pts = lattice(6, 1.0);
        let tets = delaunay(&pts).unwrap();
        assert_rel(check(&pts, &tets), 125.0, "volume");
        check_empty_spheres(&pts, &tets);
        check_builder(&build(&pts, None).unwrap());
        // Other insertion orders (one with every lattice line inserted point by point).
        let n = pts.len() as u32;
        let mut rng = Rng(5);
        let mut shuffled: Vec<u32> = (0..n).collect();
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, rng.below(i + 1));
        }
        for order in [(0..n).collect::<Vec<u32>>(), (0..n).rev().collect(), shuffled] {
            let b = build(&pts, Some(&order)).unwrap();
            check_builder(&b);
            let t: Vec<[u32; 4]> = b
                .tets
                .iter()
                .filter(|t| t.v[0] != DEAD && !t.v.contains(&INF))
                .map(|t| t.v)
                .collect();
            assert_rel(check(&pts, &t), 125.0, "volume");
            check_empty_spheres(&pts, &t);
        }
        // A larger lattice with an exact f32 spacing.
        let pts = lattice(12, 0.25);
        let tets = delaunay(&pts).unwrap();
        assert_rel(check(&pts, &tets), 2.75f64.powi(3), "volume");
    }

    /// Convex hull volume by brute force: every supporting plane through 3 points, the 2D hull
    /// of the points on it, a pyramid to the centroid.
    fn hull_volume_brute(points: &[Vec3]) -> f64 {
        let mut pts: Vec<P3> = points.iter().map(|&p| p64(p)).collect();
        pts.sort_by(|a, b| a.partial_cmp(b).unwrap());
        pts.dedup();
        let n = pts.len();
        let cen = pts
            .iter()
            .fold([0.0; 3], |s, p| [s[0] + p[0], s[1] + p[1], s[2] + p[2]]);
        let cen = cen.map(|x| x / n as f64);
        let sub = |u: &P3, v: &P3| [u[0] - v[0], u[1] - v[1], u[2] - v[2]];
        let dot = |u: &P3, v: &P3| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        let cross = |u: &P3, v: &P3| {
            [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ]
        };
        let unit = |u: P3| {
            let l = dot(&u, &u).sqrt();
            u.map(|x| x / l)
        };
        let mut seen = HashSet::new();
        let mut vol = 0.0;
        for i in 0..n {
            for j in i + 1..n {
                for k in j + 1..n {
                    let (a, b, c) = (&pts[i], &pts[j], &pts[k]);
                    if collinear(a, b, c) {
                        continue;
                    }
                    let (mut pos, mut neg, mut on) = (false, false, Vec::new());
                    for (m, p) in pts.iter().enumerate() {
                        let o = orient(a, b, c, p);
                        pos |= o > 0.0;
                        neg |= o < 0.0;
                        if o == 0.0 {
                            on.push(m);
                        }
                        if pos && neg {
                            break;
                        }
                    }
                    if (pos && neg) || !seen.insert(on.clone()) {
                        continue;
                    }
                    let nrm = unit(cross(&sub(b, a), &sub(c, a)));
                    let u = unit(sub(b, a));
                    let w = cross(&nrm, &u);
                    let mut q: Vec<(f64, f64)> = on
                        .iter()
                        .map(|&m| (dot(&sub(&pts[m], a), &u), dot(&sub(&pts[m], a), &w)))
                        .collect();
                    q.sort_by(|x, y| x.partial_cmp(y).unwrap());
                    // Andrew's monotone chain.
                    let turn = |o: (f64, f64), p: (f64, f64), r: (f64, f64)| {
                        (p.0 - o.0) * (r.1 - o.1) - (p.1 - o.1) * (r.0 - o.0)
                    };
                    let mut hull: Vec<(f64, f64)> = Vec::new();
                    for pass in 0..2 {
                        let start = hull.len();
                        let it: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
                            Box::new(q.iter())
                        } else {
                            Box::new(q.iter().rev())
                        };
                        for &p in it {
                            while hull.len() >= start + 2 && turn(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
                            {
                                hull.pop();
                            }
                            hull.push(p);
                        }
                        hull.pop();
                    }
                    let mut area = 0.0;
                    for (m, p) in hull.iter().enumerate() {
                        let r = hull[(m + 1) % hull.len()];
                        area += p.0 * r.1 - p.1 * r.0;
                    }
                    vol += (area.abs() / 2.0) * dot(&sub(&cen, a), &nrm).abs() / 3.0;
                }
            }
        }
        vol
    }

    /// Vertices of a UV sphere as a mesh has them: a seam column duplicated, pole rings
    /// collapsed to exact duplicates.
    fn uv_sphere(rings: usize, segs: usize, r: f32) -> Vec<Vec3> {
        let mut pts = Vec::new();
        for i in 0..=rings {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..=segs {
                let ph = std::f32::consts::TAU * (j % segs) as f32 / segs as f32;
                let s = if i == 0 || i == rings { 0.0 } else { th.sin() };
                let z = if i == 0 {
                    1.0
                } else if i == rings {
                    -1.0
                } else {
                    th.cos()
                };
                pts.push(Vec3::new(s * ph.cos(), s * ph.sin(), z) * r);
            }
        }
        pts
    }

    /// Cylinder mesh vertices: rings (seam duplicated), cap centres.
    fn cylinder(rings: usize, segs: usize, r: f32, h: f32) -> Vec<Vec3> {
        let mut pts = vec![Vec3::ZERO, Vec3::new(0.0, 0.0, h)];
        for i in 0..=rings {
            for j in 0..=segs {
                let ph = std::f32::consts::TAU * (j % segs) as f32 / segs as f32;
                pts.push(Vec3::new(r * ph.cos(), r * ph.sin(), h * i as f32 / rings as f32));
            }
        }
        pts
    }

    /// All integer points on the sphere x²+y²+z² = r2 (exactly cospherical).
    fn integer_sphere(r2: i32) -> Vec<Vec3> {
        let r = (r2 as f64).sqrt() as i32 + 1;
        let mut pts = Vec::new();
        for x in -r..=r {
            for y in -r..=r {
                for z in -r..=r {
                    if x * x + y * y + z * z == r2 {
                        pts.push(Vec3::new(x as f32, y as f32, z as f32));
                    }
                }
            }
        }
        pts
    }

    /// Box surface grid (coplanar faces), with the shared edges duplicated per face.
    fn box_surface(n: usize, size: Vec3) -> Vec<Vec3> {
        let mut pts = Vec::new();
        for axis in 0..3 {
            for side in [0.0, 1.0] {
                for i in 0..=n {
                    for j in 0..=n {
                        let mut c = [0.0f32; 3];
                        c[axis] = side;
                        c[(axis + 1) % 3] = i as f32 / n as f32;
                        c[(axis + 2) % 3] = j as f32 / n as f32;
                        pts.push(Vec3::from(c) * size);
                    }
                }
            }
        }
        pts
    }

    fn volume_other_orders(pts: &[Vec3], seed: u64) -> Vec<f64> {
        let n = pts.len() as u32;
        let mut rng = Rng(seed);
        let mut shuffled: Vec<u32> = (0..n).collect();
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, rng.below(i + 1));
        }
        [(0..n).rev().collect::<Vec<u32>>(), shuffled]
            .iter()
            .map(|order| {
                let b = build(pts, Some(order)).unwrap();
                check_builder(&b);
                let t: Vec<[u32; 4]> = b
                    .tets
                    .iter()
                    .filter(|t| t.v[0] != DEAD && !t.v.contains(&INF))
                    .map(|t| t.v)
                    .collect();
                check(pts, &t)
            })
            .collect()
    }

    #[test]
    fn mesh_like_surfaces() {
        let mut rng = Rng(7);
        let sets: Vec<(&str, Vec<Vec3>, bool)> = vec![
            ("uv sphere 8x10", uv_sphere(8, 10, 1.0), true),
            ("uv sphere 40x64", uv_sphere(40, 64, 2.5), false),
            ("cylinder 3x16", cylinder(3, 16, 1.0, 2.0), true),
            ("cylinder 30x48", cylinder(30, 48, 0.5, 3.0), false),
            ("integer sphere 50", integer_sphere(50), true),
            ("integer sphere 425", integer_sphere(425), false),
            ("box surface 4", box_surface(4, Vec3::new(1.0, 2.0, 3.0)), true),
            ("box surface 20", box_surface(20, Vec3::new(1.0, 2.0, 0.5)), false),
        ];
        for (name, mut pts, brute) in sets {
            // Exact duplicates mixed in.
            for _ in 0..pts.len() / 10 {
                let p = pts[rng.below(pts.len())];
                pts.push(p);
            }
            let tets = delaunay(&pts).unwrap_or_else(|e| panic!("{name}: {e}"));
            let vol = check(&pts, &tets);
            check_lowest_used(&pts, &tets);
            check_builder(&build(&pts, None).unwrap());
            for v in volume_other_orders(&pts, rng.next()) {
                assert_rel(v, vol, name);
            }
            if brute {
                assert_rel(vol, hull_volume_brute(&pts), name);
            }
            if name.starts_with("box") {
                let s = if name.ends_with("4") { 6.0 } else { 1.0 };
                assert_rel(vol, s, name);
            }
            if pts.len() < 700 {
                check_empty_spheres(&pts, &tets);
            }
        }
    }

    #[test]
    fn degenerate_clouds() {
        let mut rng = Rng(11);
        // Random points snapped to a coarse grid: many duplicates, lattice degeneracies.
        let pts: Vec<Vec3> = (0..3000).map(|_| (rng.vec3() * 7.0).floor() / 7.0).collect();
        let tets = delaunay(&pts).unwrap();
        let v = check(&pts, &tets);
        check_lowest_used(&pts, &tets);
        assert_rel(v, ((6.0f32 / 7.0) as f64).powi(3), "snapped volume");
        for w in volume_other_orders(&pts, 3) {
            assert_rel(w, v, "snapped volume, other order");
        }
        // Points on a few parallel planes and on lines through the origin.
        let mut pts = Vec::new();
        for k in 0..4 {
            for _ in 0..200 {
                pts.push(Vec3::new(rng.f32(), rng.f32(), k as f32 * 0.25));
            }
        }
        for _ in 0..100 {
            let t = rng.f32();
            pts.push(Vec3::new(t, t, t * 0.75));
        }
        let tets = delaunay(&pts).unwrap();
        let v = check(&pts, &tets);
        for w in volume_other_orders(&pts, 4) {
            assert_rel(w, v, "planes volume, other order");
        }
        // A nearly flat slab and a point set with extreme coordinates.
        let slab: Vec<Vec3> = (0..500).map(|_| rng.vec3() * Vec3::new(1.0, 1.0, 1e-6)).collect();
        check(&slab, &delaunay(&slab).unwrap());
        let big: Vec<Vec3> = (0..200).map(|_| (rng.vec3() - 0.5) * 6.0e37).collect();
        check(&big, &delaunay(&big).unwrap());
        let tiny: Vec<Vec3> = (0..200).map(|_| (rng.vec3() - 0.5) * 1.0e-30).collect();
        check(&tiny, &delaunay(&tiny).unwrap());
    }

    #[test]
    fn errors() {
        let three = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let e = delaunay(&three).unwrap_err();
        assert!(e.contains("at least 4 distinct"), "{e}");
        let mut rng = Rng(3);
        let flat: Vec<Vec3> = (0..100).map(|_| Vec3::new(rng.f32(), rng.f32(), 0.5)).collect();
        assert!(delaunay(&flat).unwrap_err().contains("coplanar"));
        // Exactly coplanar in a tilted plane: x + y + z = 10 with integer x, y.
        let tilted: Vec<Vec3> = (0..100)
            .map(|i| {
                let (x, y) = ((i % 10) as f32, (i / 10) as f32 * 0.5);
                Vec3::new(x, y, 10.0 - x - y)
            })
            .collect();
        assert!(delaunay(&tilted).unwrap_err().contains("coplanar"));
        let line: Vec<Vec3> = (0..50).map(|i| Vec3::splat(i as f32)).collect();
        assert!(delaunay(&line).unwrap_err().contains("collinear"));
        assert!(delaunay(&[Vec3::ONE; 10]).unwrap_err().contains("equal"));
        let mut dup = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        dup.extend([Vec3::X; 5]);
        assert!(delaunay(&dup).is_err());
        let mut nan = random_cube(20, 4);
        nan[7].y = f32::NAN;
        let e = delaunay(&nan).unwrap_err();
        assert!(e.contains("non-finite") && e.contains("point 7"), "{e}");
        let mut inf = random_cube(20, 4);
        inf[3].z = f32::INFINITY;
        assert!(delaunay(&inf).unwrap_err().contains("non-finite"));
        assert!(delaunay(&[]).is_err());
    }

    fn check_locator_arrays(loc: &TetLocator, n_tets: usize) {
        let cells = (loc.dims.x * loc.dims.y * loc.dims.z) as usize;
        assert!(loc.dims.to_array().iter().all(|&d| (1..=128).contains(&d)));
        assert_eq!(loc.offsets.len(), cells + 1);
        assert_eq!(loc.offsets[0], 0);
        assert_eq!(*loc.offsets.last().unwrap() as usize, loc.items.len());
        for c in 0..cells {
            let list = &loc.items[loc.offsets[c] as usize..loc.offsets[c + 1] as usize];
            assert!(!list.is_empty(), "cell {c} is empty");
            assert!(list.windows(2).all(|w| w[0] < w[1]), "cell {c} not increasing");
            assert!(list.iter().all(|&t| (t as usize) < n_tets));
        }
    }

    #[test]
    fn locator() {
        let pts = random_cube(1990, 1);
        let tets = delaunay(&pts).unwrap();
        let loc = TetLocator::new(&pts, &tets);
        check_locator_arrays(&loc, tets.len());
        let cells = (loc.dims.x * loc.dims.y * loc.dims.z) as f64;
        assert!(
            cells > 0.3 * tets.len() as f64 && cells < 3.0 * tets.len() as f64,
            "{cells} cells"
        );
        assert!(loc.origin == Vec3::ZERO && (loc.dims.as_vec3() * loc.cell).cmpge(Vec3::ONE).all());
        let mut rng = Rng(21);
        let bary_of = |t: u32, p: Vec3| {
            let v = tets[t as usize].map(|i| pts[i as usize]);
            barycentric(v[0], v[1], v[2], v[3], p)
        };
        let min4 = |l: [f32; 4]| l[0].min(l[1]).min(l[2].min(l[3]));
        for _ in 0..10_000 {
            let p = rng.vec3();
            let (t, l) = loc.locate(&pts, &tets, p);
            assert!(t != u32::MAX);
            assert_eq!(l, bary_of(t, p));
            assert!(min4(l) >= -1e-5, "{p}: tet {t} bary {l:?}");
            assert!((l.iter().sum::<f32>() - 1.0).abs() <= 1e-5);
            let v = tets[t as usize].map(|i| pts[i as usize]);
            let q = v[0] * l[0] + v[1] * l[1] + v[2] * l[2] + v[3] * l[3];
            assert!(q.distance(p) <= 1e-5, "{p} reconstructed as {q}");
            // Brute force over every tet.
            let (_, bm) = (0..tets.len() as u32)
                .map(|k| (k, min4(bary_of(k, p))))
                .fold((u32::MAX, f32::NEG_INFINITY), |b, x| if x.1 > b.1 { x } else { b });
            // The best tet of all holds p, as the located one does (above).
            // (`t == bt || min4(l) >= -1e-5` was asserted here once: its
            // second half was the assertion above, so it could not fail.)
            assert!(bm >= 0.0, "{p} in no tet");
        }
        // Outside the hull: still a tet, finite coordinates summing to 1.
        for _ in 0..2000 {
            let p = (rng.vec3() - 0.5) * 6.0;
            let (t, l) = loc.locate(&pts, &tets, p);
            assert!((t as usize) < tets.len(), "{p}");
            assert!(l.iter().all(|x| x.is_finite()) && (l.iter().sum::<f32>() - 1.0).abs() < 1e-3);
        }
        // A hull much smaller than its box (a sphere): the far corners have copied lists.
        let sph = uv_sphere(20, 32, 1.0);
        let st = delaunay(&sph).unwrap();
        let sl = TetLocator::new(&sph, &st);
        check_locator_arrays(&sl, st.len());
        for _ in 0..2000 {
            let p = (rng.vec3() - 0.5) * 1.9;
            let (t, l) = sl.locate(&sph, &st, p);
            if p.length() < 0.9 {
                assert!(min4(l) >= -1e-5, "{p}: tet {t} bary {l:?}");
            }
        }
        // No tets: an empty grid, locate says u32::MAX.
        let e = TetLocator::new(&pts, &[]);
        assert_eq!(e.locate(&pts, &[], Vec3::ONE), (u32::MAX, [0.0; 4]));
    }

    #[test]
    fn nearest_nonempty_matches_brute_force() {
        let mut rng = Rng(17);
        for dims in [UVec3::new(7, 5, 9), UVec3::new(1, 12, 3), UVec3::new(16, 16, 16)] {
            let n = (dims.x * dims.y * dims.z) as usize;
            let nonempty: Vec<bool> = (0..n).map(|_| rng.below(40) == 0).collect();
            let mut nonempty = nonempty;
            nonempty[n / 2] = true;
            let site = nearest_nonempty(dims, &nonempty);
            let at = |c: usize| {
                let c = c as u32;
                UVec3::new(c % dims.x, (c / dims.x) % dims.y, c / (dims.x * dims.y)).as_ivec3()
            };
            for c in 0..n {
                let best = (0..n)
                    .filter(|&s| nonempty[s])
                    .map(|s| (at(s) - at(c)).length_squared())
                    .min()
                    .unwrap();
                assert!(nonempty[site[c] as usize]);
                assert_eq!((at(site[c] as usize) - at(c)).length_squared(), best, "cell {c}");
            }
        }
    }

    /// `cargo test --release -- --ignored --nocapture timing`
    #[test]
    #[ignore]
    fn timing() {
        let pts = random_cube(20_000, 9);
        let t0 = Instant::now();
        let tets = delaunay(&pts).unwrap();
        let t1 = Instant::now();
        let loc = TetLocator::new(&pts, &tets);
        let t2 = Instant::now();
        let mut rng = Rng(1);
        let mut s = 0u64;
        for _ in 0..100_000 {
            s += loc.locate(&pts, &tets, rng.vec3()).0 as u64;
        }
        let t3 = Instant::now();
        println!(
            "20000 random points: delaunay {:?} ({} tets), locator {:?} ({:?} cells, {} items), 100k locates {:?} ({s})",
            t1 - t0,
            tets.len(),
            t2 - t1,
            loc.dims,
            loc.items.len(),
            t3 - t2
        );
        let lat = lattice(28, 1.0);
        let t0 = Instant::now();
        let tets = delaunay(&lat).unwrap();
        println!("28^3 lattice: delaunay {:?} ({} tets)", t0.elapsed(), tets.len());
        let sph = uv_sphere(140, 140, 1.0);
        let t0 = Instant::now();
        let tets = delaunay(&sph).unwrap();
        println!(
            "uv sphere {} points: delaunay {:?} ({} tets)",
            sph.len(),
            t0.elapsed(),
            tets.len()
        );
    }
}
