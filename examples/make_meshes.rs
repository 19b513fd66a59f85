//! Generates the target meshes under `scenes/meshes/`:
//!
//! * `psi.obj`, `omega.obj`: the Greek capitals Ψ and Ω, 2-D outlines (arcs and straight strokes) triangulated by
//!   ear clipping and extruded along z;
//! * `creature.obj` (rest pose) and `creature_00.obj` … `creature_08.obj`: one walking cycle of a rigid-jointed
//!   creature (ellipsoid torso, sphere head, capsule arms and legs), every keyframe with the rest mesh's face list.
//!
//! Run from the crate root with `cargo run --release --example make_meshes`. The output is deterministic: positions
//! are written with six decimals. Before a file is written its text is parsed back and checked (closed, consistently
//! and outwardly wound parts, no degenerate triangles, bounding box, keyframe topology); any failure aborts the run
//! with a message and nothing further is written.

use glam::{DQuat, DVec2, DVec3};
use std::collections::HashMap;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Largest angle step on any arc of the letters: 40 segments on a half circle.
const ARC_STEP: f64 = PI / 40.0;
/// Letter depth along z: the outline is extruded from `-LETTER_HALF_DEPTH` to `+LETTER_HALF_DEPTH`.
const LETTER_HALF_DEPTH: f64 = 0.125;
/// Smallest triangle area accepted.
const MIN_AREA: f64 = 1e-8;
/// Slack on the stated bounding boxes (the files hold six decimals).
const BOX_TOL: f64 = 2e-6;
/// Keyframes of the walking cycle, the last equal to the first.
const KEYFRAMES: usize = 9;
/// Smallest gap allowed between any two limbs in any pose.
const MIN_LIMB_GAP: f64 = 0.015;

type Result<T> = std::result::Result<T, String>;

// ---------------------------------------------------------------------------------------------------------------
// Meshes made of closed parts
// ---------------------------------------------------------------------------------------------------------------

/// A named closed part: a run of vertices and a run of triangles that index only those vertices.
#[derive(Clone, Debug, PartialEq)]
struct Part {
    name: &'static str,
    vertices: std::ops::Range<usize>,
    triangles: std::ops::Range<usize>,
}

/// A triangle mesh made of closed, outward-wound parts (which may overlap one another).
#[derive(Clone, Debug, Default)]
struct Mesh {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    parts: Vec<Part>,
}

impl Mesh {
    /// Appends a part given with local (0-based) indices.
    fn add_part(&mut self, name: &'static str, positions: &[DVec3], triangles: &[[u32; 3]]) {
        let v0 = self.positions.len();
        let t0 = self.triangles.len();
        let base = v0 as u32;
        self.positions.extend_from_slice(positions);
        self.triangles.extend(triangles.iter().map(|t| t.map(|i| i + base)));
        self.parts.push(Part {
            name,
            vertices: v0..self.positions.len(),
            triangles: t0..self.triangles.len(),
        });
    }
}

/// A closed surface of revolution about the local y axis. `profile` runs from the top pole to the bottom pole as
/// (radius, height) pairs; the first and last radii must be zero. Triangles face outward.
fn revolve(profile: &[(f64, f64)], segments: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let (&(r_top, y_top), rest) = profile.split_first().expect("profile has poles");
    let (&(r_bottom, y_bottom), rings) = rest.split_last().expect("profile has poles");
    assert!(
        r_top == 0.0 && r_bottom == 0.0 && !rings.is_empty(),
        "profile must start and end on the axis"
    );
    let mut positions = vec![DVec3::new(0.0, y_top, 0.0)];
    for &(r, y) in rings {
        for i in 0..segments {
            let a = 2.0 * PI * i as f64 / segments as f64;
            positions.push(DVec3::new(r * a.cos(), y, r * a.sin()));
        }
    }
    let bottom = positions.len() as u32;
    positions.push(DVec3::new(0.0, y_bottom, 0.0));

    let s = segments as u32;
    let ring = |j: usize, i: u32| 1 + j as u32 * s + i % s;
    let mut triangles = Vec::new();
    for i in 0..s {
        triangles.push([0, ring(0, i + 1), ring(0, i)]);
    }
    for j in 0..rings.len() - 1 {
        for i in 0..s {
            let (a, b, c, d) = (ring(j, i), ring(j, i + 1), ring(j + 1, i), ring(j + 1, i + 1));
            triangles.push([a, b, c]);
            triangles.push([b, d, c]);
        }
    }
    let last = rings.len() - 1;
    for i in 0..s {
        triangles.push([bottom, ring(last, i), ring(last, i + 1)]);
    }
    (positions, triangles)
}

/// Unit sphere as a surface of revolution with `rings + 1` latitude steps from pole to pole.
fn sphere_profile(rings: usize) -> Vec<(f64, f64)> {
    (0..=rings)
        .map(|k| {
            let t = PI * k as f64 / rings as f64;
            let r = if k == 0 || k == rings { 0.0 } else { t.sin() };
            (r, t.cos())
        })
        .collect()
}

/// A limb hanging from its joint at the origin along -y: a hemisphere of radius `r0` centred on the joint, a
/// straight (possibly tapered) tube of length `len`, and a hemisphere of radius `r1` at the far end.
fn limb_profile(r0: f64, r1: f64, len: f64, cap_steps: usize, tube_steps: usize) -> Vec<(f64, f64)> {
    let mut profile = vec![(0.0, r0)];
    for k in 1..=cap_steps {
        let t = FRAC_PI_2 * k as f64 / cap_steps as f64;
        profile.push((r0 * t.sin(), r0 * t.cos()));
    }
    for k in 1..tube_steps {
        let f = k as f64 / tube_steps as f64;
        profile.push((r0 + (r1 - r0) * f, -len * f));
    }
    for k in 0..cap_steps {
        let t = FRAC_PI_2 * k as f64 / cap_steps as f64;
        profile.push((r1 * t.cos(), -len - r1 * t.sin()));
    }
    profile.push((0.0, -len - r1));
    profile
}

// ---------------------------------------------------------------------------------------------------------------
// Letters: outlines, ear clipping, extrusion
// ---------------------------------------------------------------------------------------------------------------

/// Points on a circular arc from angle `a0` to `a1` (either direction), both ends included.
fn arc(center: DVec2, radius: f64, a0: f64, a1: f64) -> Vec<DVec2> {
    let n = ((a1 - a0).abs() / ARC_STEP).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| {
            let a = a0 + (a1 - a0) * k as f64 / n as f64;
            center + radius * DVec2::new(a.cos(), a.sin())
        })
        .collect()
}

/// Angle of the point on the lower half of a circle (centre `c`, radius `r`) whose x is `x`.
fn lower_angle(c: DVec2, r: f64, x: f64) -> f64 {
    let dx = x - c.x;
    (-(r * r - dx * dx).sqrt()).atan2(dx)
}

/// Ω: a ring open at the bottom whose ends run straight down into two feet that reach outward.
fn omega_outline() -> Vec<DVec2> {
    let c = DVec2::new(0.0, 0.08); // ring centre: the outer circle touches y = 0.5
    let (r_out, r_in) = (0.42, 0.28); // ring stroke 0.14
    let (leg_out, leg_in) = (0.25, 0.11); // legs: |x| in [0.11, 0.25], stroke 0.14
    let (foot_out, foot_top, bottom) = (0.44, -0.37, -0.5); // feet: stroke 0.13, reach |x| = 0.44
    let a_out = lower_angle(c, r_out, leg_out);
    let a_in = lower_angle(c, r_in, leg_in);

    let mut p = vec![
        DVec2::new(foot_out, bottom),
        DVec2::new(foot_out, foot_top),
        DVec2::new(leg_out, foot_top),
    ];
    p.extend(arc(c, r_out, a_out, PI - a_out)); // outside of the ring, counter-clockwise over the top
    p.extend([
        DVec2::new(-leg_out, foot_top),
        DVec2::new(-foot_out, foot_top),
        DVec2::new(-foot_out, bottom),
        DVec2::new(-leg_in, bottom),
    ]);
    p.extend(arc(c, r_in, PI - a_in, a_in)); // inside of the ring, clockwise back over the top
    p.push(DVec2::new(leg_in, bottom));
    p
}

/// Ψ: a U-shaped cup (vertical arms curving into a round bowl) with a stem through its middle that rises above the
/// arms and runs below the bowl down to a base.
fn psi_outline() -> Vec<DVec2> {
    let c = DVec2::new(0.0, 0.12); // bowl centre; the arms are straight above it
    let (r_out, r_in) = (0.40, 0.26); // cup stroke 0.14
    let arm_top = 0.40;
    let stem = 0.075; // stem: |x| <= 0.075, stroke 0.15, from the base to y = 0.5
    let (base_half, base_top, bottom, top) = (0.22, -0.37, -0.5, 0.5); // base: stroke 0.13
    let a_out = lower_angle(c, r_out, stem);
    let a_in = lower_angle(c, r_in, stem);

    let mut p = vec![
        DVec2::new(base_half, bottom),
        DVec2::new(base_half, base_top),
        DVec2::new(stem, base_top),
    ];
    p.extend(arc(c, r_out, a_out, 0.0)); // outside of the bowl, right half
    p.extend([DVec2::new(r_out, arm_top), DVec2::new(r_in, arm_top)]);
    p.extend(arc(c, r_in, 0.0, a_in)); // inside of the bowl, right half, down to the stem
    p.extend([DVec2::new(stem, top), DVec2::new(-stem, top)]);
    p.extend(arc(c, r_in, PI - a_in, PI)); // inside of the bowl, left half, up to the left arm
    p.extend([DVec2::new(-r_in, arm_top), DVec2::new(-r_out, arm_top)]);
    p.extend(arc(c, r_out, PI, PI - a_out)); // outside of the bowl, left half, down to the stem
    p.extend([
        DVec2::new(-stem, base_top),
        DVec2::new(-base_half, base_top),
        DVec2::new(-base_half, bottom),
    ]);
    p
}

fn cross2(a: DVec2, b: DVec2) -> f64 {
    a.perp_dot(b)
}

fn signed_area(poly: &[DVec2]) -> f64 {
    let n = poly.len();
    (0..n).map(|i| cross2(poly[i], poly[(i + 1) % n])).sum::<f64>() / 2.0
}

/// Drops vertices that repeat their predecessor or lie on the line through their neighbours.
fn drop_collinear(poly: &[DVec2]) -> Vec<DVec2> {
    let mut p = poly.to_vec();
    loop {
        let n = p.len();
        let bad = (0..n).find(|&i| {
            let (a, b, c) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n]);
            (b - a).length() < 1e-9 || cross2(b - a, c - b).abs() < 1e-12
        });
        match bad {
            Some(i) => {
                p.remove(i);
            }
            None => return p,
        }
    }
}

/// Checks that an outline is a simple polygon wound counter-clockwise.
fn check_outline(name: &str, poly: &[DVec2]) -> Result<()> {
    let n = poly.len();
    if n < 3 || signed_area(poly) <= 0.0 {
        return Err(format!("{name}: outline is not counter-clockwise"));
    }
    let orient = |a: DVec2, b: DVec2, c: DVec2| cross2(b - a, c - a);
    for i in 0..n {
        for j in i + 1..n {
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue; // neighbouring edges share a vertex
            }
            let (a, b, c, d) = (poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]);
            let (o1, o2, o3, o4) = (orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b));
            // A point on the other segment's line and within its box touches it.
            let on =
                |o: f64, p: DVec2, q: DVec2, r: DVec2| o == 0.0 && r.cmpge(p.min(q)).all() && r.cmple(p.max(q)).all();
            let crossing = o1 * o2 < 0.0 && o3 * o4 < 0.0;
            if crossing || on(o1, a, b, c) || on(o2, a, b, d) || on(o3, c, d, a) || on(o4, c, d, b) {
                return Err(format!("{name}: outline edges {i} and {j} meet: {a} {b} / {c} {d}"));
            }
        }
    }
    Ok(())
}

/// Whether `p` lies inside or on the counter-clockwise triangle `abc`.
fn in_triangle(p: DVec2, a: DVec2, b: DVec2, c: DVec2) -> bool {
    const EPS: f64 = 1e-12;
    cross2(b - a, p - a) >= -EPS && cross2(c - b, p - b) >= -EPS && cross2(a - c, p - c) >= -EPS
}

/// Smallest interior angle of a triangle.
fn min_angle(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let angle = |p: DVec2, q: DVec2, r: DVec2| (q - p).angle_to(r - p).abs();
    angle(a, b, c).min(angle(b, c, a)).min(angle(c, a, b))
}

/// Ear clipping of a simple counter-clockwise polygon; of all ears, the one with the largest smallest angle is cut
/// first. Returns counter-clockwise triangles indexing `poly`.
fn ear_clip(name: &str, poly: &[DVec2]) -> Result<Vec<[u32; 3]>> {
    let mut left: Vec<usize> = (0..poly.len()).collect();
    let mut triangles = Vec::with_capacity(poly.len() - 2);
    while left.len() > 3 {
        let m = left.len();
        let mut best: Option<(usize, f64)> = None;
        for k in 0..m {
            let (ia, ib, ic) = (left[(k + m - 1) % m], left[k], left[(k + 1) % m]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross2(b - a, c - b) <= 1e-12 {
                continue; // reflex corner
            }
            if left
                .iter()
                .any(|&j| j != ia && j != ib && j != ic && in_triangle(poly[j], a, b, c))
            {
                continue; // another corner lies in the ear
            }
            let q = min_angle(a, b, c);
            if best.is_none_or(|(_, bq)| q > bq) {
                best = Some((k, q));
            }
        }
        let (k, _) = best.ok_or_else(|| format!("{name}: ear clipping found no ear"))?;
        triangles.push([left[(k + m - 1) % m], left[k], left[(k + 1) % m]].map(|i| i as u32));
        left.remove(k);
    }
    triangles.push([left[0], left[1], left[2]].map(|i| i as u32));

    let total: f64 = triangles
        .iter()
        .map(|t| {
            cross2(
                poly[t[1] as usize] - poly[t[0] as usize],
                poly[t[2] as usize] - poly[t[0] as usize],
            ) / 2.0
        })
        .sum();
    if (total - signed_area(poly)).abs() > 1e-9 {
        return Err(format!(
            "{name}: triangulation covers {total}, outline {}",
            signed_area(poly)
        ));
    }
    Ok(triangles)
}

/// Extrudes a counter-clockwise outline from z = `z0` to z = `z1`: front cap, back cap and side walls, sharing the
/// outline's vertices so the result is closed.
fn extrude(poly: &[DVec2], caps: &[[u32; 3]], z0: f64, z1: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let n = poly.len() as u32;
    let mut positions: Vec<DVec3> = poly.iter().map(|p| p.extend(z1)).collect(); // front, 0..n
    positions.extend(poly.iter().map(|p| p.extend(z0))); // back, n..2n
    let mut triangles: Vec<[u32; 3]> = caps.to_vec();
    triangles.extend(caps.iter().map(|&[a, b, c]| [n + a, n + c, n + b]));
    for i in 0..n {
        let j = (i + 1) % n;
        triangles.push([n + i, n + j, j]);
        triangles.push([n + i, j, i]);
    }
    (positions, triangles)
}

fn letter(name: &'static str, outline: &[DVec2]) -> Result<Mesh> {
    let poly = drop_collinear(outline);
    check_outline(name, &poly)?;
    let caps = ear_clip(name, &poly)?;
    let (positions, triangles) = extrude(&poly, &caps, -LETTER_HALF_DEPTH, LETTER_HALF_DEPTH);
    let mut mesh = Mesh::default();
    mesh.add_part(name, &positions, &triangles);
    Ok(mesh)
}

// ---------------------------------------------------------------------------------------------------------------
// Creature
// ---------------------------------------------------------------------------------------------------------------

// The creature faces and walks along +x with y up, so its right side is +z. All lengths in scene units.
const TORSO_CENTRE: DVec3 = DVec3::new(0.0, 0.07, 0.0);
const TORSO_RADII: DVec3 = DVec3::new(0.12, 0.23, 0.17);
const HEAD_CENTRE: DVec3 = DVec3::new(0.0, 0.38, 0.0);
const HEAD_RADIUS: f64 = 0.12;
const SHOULDER: DVec3 = DVec3::new(0.0, 0.20, 0.19); // right shoulder; the left one mirrors z
const ARM: (f64, f64, f64) = (0.065, 0.06, 0.30); // radius at shoulder, radius at hand, shoulder-to-hand centre
const ARM_SPREAD: f64 = 14.0 * PI / 180.0; // arms hang slightly away from the body
const HIP: DVec3 = DVec3::new(0.0, -0.06, 0.085); // right hip; the left one mirrors z
const LEG: (f64, f64, f64) = (0.07, 0.06, 0.38); // radius at hip, radius at foot, hip-to-foot centre
const LEG_SWING: f64 = 25.0 * PI / 180.0; // amplitude of the legs about the hips
const ARM_SWING: f64 = 20.0 * PI / 180.0; // amplitude of the arms about the shoulders

/// Joint angles of one pose; swings are rotations about +z (positive moves the limb's end forward, to +x).
#[derive(Clone, Copy, Debug)]
struct Pose {
    /// Vertical offset of the whole body.
    bob: f64,
    /// Swing of the right and left legs about the hips.
    legs: [f64; 2],
    /// Swing of the right and left arms about the shoulders.
    arms: [f64; 2],
}

impl Pose {
    const REST: Pose = Pose {
        bob: 0.0,
        legs: [0.0; 2],
        arms: [0.0; 2],
    };

    /// Keyframe `k` of `KEYFRAMES`: phase 2πk/(KEYFRAMES-1). Legs swing in opposition, each arm against the leg
    /// on its side, and the body drops just enough that the feet stay on y = -0.5.
    fn walk(k: usize) -> Pose {
        let phase = 2.0 * PI * (k % (KEYFRAMES - 1)) as f64 / (KEYFRAMES - 1) as f64;
        let s = phase.sin();
        let leg = LEG_SWING * s;
        Pose {
            bob: -LEG.2 * (1.0 - leg.cos()),
            legs: [leg, -leg],
            arms: [-ARM_SWING * s, ARM_SWING * s],
        }
    }
}

/// A posed limb: where its axis segment starts and ends, and its largest radius.
struct Capsule {
    name: &'static str,
    a: DVec3,
    b: DVec3,
    radius: f64,
}

/// Builds the creature in `pose`; also returns the limbs' capsules for the clearance check.
fn creature(pose: &Pose) -> (Mesh, Vec<Capsule>) {
    let lift = DVec3::new(0.0, pose.bob, 0.0);
    let mut mesh = Mesh::default();

    let (sphere, sphere_tris) = revolve(&sphere_profile(20), 32);
    let torso: Vec<DVec3> = sphere.iter().map(|&p| TORSO_CENTRE + lift + p * TORSO_RADII).collect();
    mesh.add_part("torso", &torso, &sphere_tris);
    let (sphere, sphere_tris) = revolve(&sphere_profile(16), 24);
    let head: Vec<DVec3> = sphere.iter().map(|&p| HEAD_CENTRE + lift + p * HEAD_RADIUS).collect();
    mesh.add_part("head", &head, &sphere_tris);

    let mut capsules = Vec::new();
    let mut limb = |mesh: &mut Mesh, name, joint: DVec3, (r0, r1, len): (f64, f64, f64), rot: DQuat| {
        let (local, tris) = revolve(&limb_profile(r0, r1, len, 6, 4), 16);
        let world: Vec<DVec3> = local.iter().map(|&p| joint + rot * p).collect();
        mesh.add_part(name, &world, &tris);
        capsules.push(Capsule {
            name,
            a: joint,
            b: joint + rot * DVec3::new(0.0, -len, 0.0),
            radius: r0.max(r1),
        });
    };
    // Right side (+z) first, then the left side mirrored in z; each arm is spread sideways (about x), then swung.
    let sides = [("right arm", "right leg", 0, 1.0), ("left arm", "left leg", 1, -1.0)];
    for (arm, leg, side, sign) in sides {
        let flip = DVec3::new(1.0, 1.0, sign);
        let arm_rot = DQuat::from_rotation_z(pose.arms[side]) * DQuat::from_rotation_x(-sign * ARM_SPREAD);
        limb(&mut mesh, arm, SHOULDER * flip + lift, ARM, arm_rot);
        limb(
            &mut mesh,
            leg,
            HIP * flip + lift,
            LEG,
            DQuat::from_rotation_z(pose.legs[side]),
        );
    }
    (mesh, capsules)
}

/// Distance between segments `p0 p1` and `q0 q1` (closest points as in Ericson, Real-Time Collision Detection).
fn segment_distance(p0: DVec3, p1: DVec3, q0: DVec3, q1: DVec3) -> f64 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    let c = d1.dot(r);
    let b = d1.dot(d2);
    let denom = a * e - b * b;
    let mut s = if denom > 1e-15 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    ((p0 + d1 * s) - (q0 + d2 * t)).length()
}

/// Smallest gap between two limbs, and which two.
fn limb_clearance(capsules: &[Capsule]) -> (f64, String) {
    let mut worst = (f64::INFINITY, String::new());
    for (i, u) in capsules.iter().enumerate() {
        for v in &capsules[i + 1..] {
            let gap = segment_distance(u.a, u.b, v.a, v.b) - u.radius - v.radius;
            if gap < worst.0 {
                worst = (gap, format!("{} / {}", u.name, v.name));
            }
        }
    }
    worst
}

// ---------------------------------------------------------------------------------------------------------------
// OBJ text, reading it back, checks
// ---------------------------------------------------------------------------------------------------------------

fn number(x: f64) -> String {
    let s = format!("{x:.6}");
    if s == "-0.000000" {
        "0.000000".to_string()
    } else {
        s
    }
}

fn obj_text(file: &str, what: &str, mesh: &Mesh) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# {file}: {what}. Made by examples/make_meshes.rs (cargo run --release --example make_meshes)."
    );
    let _ = writeln!(
        s,
        "# {} vertices, {} triangles, counter-clockwise seen from outside.",
        mesh.positions.len(),
        mesh.triangles.len()
    );
    let _ = writeln!(s, "# {} closed part(s), overlapping where they meet:", mesh.parts.len());
    for p in &mesh.parts {
        let _ = writeln!(
            s,
            "#   {}: vertices {}-{}, faces {}-{}",
            p.name,
            p.vertices.start + 1,
            p.vertices.end,
            p.triangles.start + 1,
            p.triangles.end
        );
    }
    for v in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", number(v.x), number(v.y), number(v.z));
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

/// Positions and triangles as read back from OBJ text.
fn parse_obj(file: &str, text: &str) -> Result<(Vec<DVec3>, Vec<[u32; 3]>)> {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let bad = || format!("{file}:{}: cannot read `{line}`", n + 1);
        match words.next() {
            Some("v") => {
                let xyz: Vec<f64> = words
                    .map(|w| w.parse::<f64>().map_err(|_| bad()))
                    .collect::<Result<_>>()?;
                let [x, y, z] = xyz[..] else { return Err(bad()) };
                positions.push(DVec3::new(x, y, z));
            }
            Some("f") => {
                let idx: Vec<u32> = words
                    .map(|w| w.parse::<u32>().map_err(|_| bad()))
                    .collect::<Result<_>>()?;
                let [a, b, c] = idx[..] else { return Err(bad()) };
                if a == 0 || b == 0 || c == 0 {
                    return Err(bad());
                }
                triangles.push([a - 1, b - 1, c - 1]);
            }
            Some(w) if w.starts_with('#') => {}
            None => {}
            Some(_) => return Err(bad()),
        }
    }
    Ok((positions, triangles))
}

/// Checks each part as read back: closed and consistently wound (every directed edge once, its reverse once),
/// outward (positive signed volume), no triangle smaller than `MIN_AREA`.
fn check_parts(file: &str, parts: &[Part], positions: &[DVec3], triangles: &[[u32; 3]]) -> Result<()> {
    let last = parts.last().ok_or_else(|| format!("{file}: no parts"))?;
    if last.vertices.end != positions.len() || last.triangles.end != triangles.len() {
        return Err(format!("{file}: parts do not cover the file's vertices and faces"));
    }
    for part in parts {
        let name = format!("{file} ({})", part.name);
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        let mut used = vec![false; part.vertices.len()];
        let mut volume = 0.0;
        for t in &triangles[part.triangles.clone()] {
            for &i in t {
                if !part.vertices.contains(&(i as usize)) {
                    return Err(format!("{name}: a face uses vertex {} outside the part", i + 1));
                }
                used[i as usize - part.vertices.start] = true;
            }
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let area = (b - a).cross(c - a).length() / 2.0;
            if area < MIN_AREA {
                return Err(format!("{name}: face {:?} has area {area:e}", t.map(|i| i + 1)));
            }
            volume += a.dot(b.cross(c)) / 6.0;
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        if let Some(i) = used.iter().position(|u| !u) {
            return Err(format!(
                "{name}: vertex {} is used by no face",
                part.vertices.start + i + 1
            ));
        }
        for (&(a, b), &count) in &edges {
            if count != 1 || edges.get(&(b, a)) != Some(&1) {
                return Err(format!(
                    "{name}: edge {}-{} is not shared by exactly two faces in opposite directions",
                    a + 1,
                    b + 1
                ));
            }
        }
        if volume <= 0.0 {
            return Err(format!("{name}: signed volume {volume} is not positive"));
        }
    }
    Ok(())
}

/// Axis-aligned bounding box.
fn bounds(positions: &[DVec3]) -> (DVec3, DVec3) {
    positions
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

/// What the bounding box of a file must satisfy.
#[derive(Clone, Copy)]
enum BoxRule {
    /// y from -0.5 to 0.5, z from -0.125 to 0.125, width at most 0.9, centred on x = 0.
    Letter,
    /// y from -0.5 to 0.5, centred on x = z = 0, inside the cube of side 1.
    Rest,
    /// Inside the cube of side 1 centred on the origin, the feet on y = -0.5.
    Keyframe,
}

fn check_box(file: &str, rule: BoxRule, lo: DVec3, hi: DVec3) -> Result<()> {
    let near = |a: f64, b: f64| (a - b).abs() <= BOX_TOL;
    let in_cube = lo.cmpge(DVec3::splat(-0.5 - BOX_TOL)).all() && hi.cmple(DVec3::splat(0.5 + BOX_TOL)).all();
    let ok = match rule {
        BoxRule::Letter => {
            near(lo.y, -0.5)
                && near(hi.y, 0.5)
                && near(lo.z, -LETTER_HALF_DEPTH)
                && near(hi.z, LETTER_HALF_DEPTH)
                && hi.x - lo.x <= 0.9 + BOX_TOL
                && (lo.x + hi.x).abs() <= 0.02
        }
        BoxRule::Rest => {
            in_cube && near(lo.y, -0.5) && near(hi.y, 0.5) && near(lo.x + hi.x, 0.0) && near(lo.z + hi.z, 0.0)
        }
        BoxRule::Keyframe => in_cube && (lo.y + 0.5).abs() <= 0.005,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{file}: bounding box {} .. {} breaks its rule",
            show(lo),
            show(hi)
        ))
    }
}

fn show(v: DVec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z)
}

/// Renders, reads back and checks one file; returns its text and the face list read back.
fn prepare(file: &str, what: &str, mesh: &Mesh, rule: BoxRule) -> Result<(String, Vec<[u32; 3]>)> {
    let text = obj_text(file, what, mesh);
    let (positions, triangles) = parse_obj(file, &text)?;
    if positions.len() != mesh.positions.len() || triangles != mesh.triangles {
        return Err(format!("{file}: the text does not read back as the mesh"));
    }
    check_parts(file, &mesh.parts, &positions, &triangles)?;
    let (lo, hi) = bounds(&positions);
    check_box(file, rule, lo, hi)?;
    println!(
        "{file:>16}: {:5} vertices, {:5} triangles, {} parts, box {} .. {}",
        positions.len(),
        triangles.len(),
        mesh.parts.len(),
        show(lo),
        show(hi)
    );
    Ok((text, triangles))
}

fn run(dir: &Path) -> Result<()> {
    let mut files: Vec<(PathBuf, String)> = Vec::new();

    let omega = letter("omega", &omega_outline())?;
    let what = "Greek capital Omega, outline extruded along z (height 1, depth 0.25)";
    files.push((
        dir.join("omega.obj"),
        prepare("omega.obj", what, &omega, BoxRule::Letter)?.0,
    ));
    let psi = letter("psi", &psi_outline())?;
    let what = "Greek capital Psi, outline extruded along z (height 1, depth 0.25)";
    files.push((dir.join("psi.obj"), prepare("psi.obj", what, &psi, BoxRule::Letter)?.0));

    let (rest, capsules) = creature(&Pose::REST);
    let (gap, pair) = limb_clearance(&capsules);
    if gap < MIN_LIMB_GAP {
        return Err(format!("creature.obj: limbs {pair} only {gap:.4} apart"));
    }
    let what = "walking creature, rest pose (faces +x, y up, right side +z)";
    let (text, rest_faces) = prepare("creature.obj", what, &rest, BoxRule::Rest)?;
    files.push((dir.join("creature.obj"), text));
    println!("{:>16}  smallest gap between limbs {gap:.4} ({pair})", "");

    let mut keys: Vec<String> = Vec::new();
    for k in 0..KEYFRAMES {
        let file = format!("creature_{k:02}.obj");
        let (mesh, capsules) = creature(&Pose::walk(k));
        let (gap, pair) = limb_clearance(&capsules);
        if gap < MIN_LIMB_GAP {
            return Err(format!("{file}: limbs {pair} only {gap:.4} apart"));
        }
        if mesh.parts != rest.parts {
            return Err(format!("{file}: parts differ from the rest pose"));
        }
        let what = format!("walking creature, keyframe {k} of {KEYFRAMES} (the last repeats the first)");
        let (text, faces) = prepare(&file, &what, &mesh, BoxRule::Keyframe)?;
        if faces != rest_faces || mesh.positions.len() != rest.positions.len() {
            return Err(format!("{file}: topology differs from creature.obj"));
        }
        println!("{:>16}  smallest gap between limbs {gap:.4} ({pair})", "");
        keys.push(text.lines().skip(1).map(|l| format!("{l}\n")).collect());
        files.push((dir.join(file), text));
    }
    if keys.first() != keys.last() {
        return Err("the last keyframe does not repeat the first".to_string());
    }

    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    for (path, text) in &files {
        std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    println!("wrote {} files to {}", files.len(), dir.display());
    Ok(())
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join("meshes");
    if let Err(message) = run(&dir) {
        eprintln!("make_meshes: {message}");
        std::process::exit(1);
    }
}
