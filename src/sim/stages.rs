//! CPU twins of the stage kernels, one function per `wgsl/<stage>.wgsl`, each
//! taking its buffers in the kernel's binding order (uniforms first), written
//! loop-for-loop like the shader.

use super::params::*;
use crate::grid::Grid;
use crate::mesh::LocatorGpu;
use crate::prims::sort::{float_to_key, key_to_float};
use crate::rng::{hash, mix, next, u01};
use glam::{IVec3, UVec3, Vec3, Vec4};

/// WGSL `wisp_below`: uniform integer in [0, n), n <= 65536.
pub fn below(h: u32, n: u32) -> u32 {
    ((h >> 16) * n) >> 16
}

/// WGSL `wisp_permute`: keyed bijection of [0, n) (Feistel + cycle walking).
pub fn permute(x_in: u32, n: u32, key: u32) -> u32 {
    let mut bits = 2u32;
    while (1u32 << bits) < n {
        bits += 2;
    }
    let half = bits / 2;
    let mask = (1u32 << half) - 1;
    let mut x = x_in;
    loop {
        let mut l = x >> half;
        let mut r = x & mask;
        for round in 0..4 {
            let f = mix(r ^ next(key, round)) & mask;
            let t = l ^ f;
            l = r;
            r = t;
        }
        x = (l << half) | r;
        if x < n {
            return x;
        }
    }
}

/// WGSL `quantize`.
pub fn quantize(g: &Grid, scale: f32, p: Vec3) -> IVec3 {
    let u = ((p - g.origin) * scale).floor();
    u.clamp(Vec3::ZERO, Vec3::splat((1u32 << QUANT_BITS) as f32)).as_ivec3()
}

/// WGSL `dist2_q`.
pub fn dist2_q(a: IVec3, b: IVec3) -> u32 {
    let d = (a - b).abs().as_uvec3();
    d.x * d.x + d.y * d.y + d.z * d.z
}

fn v3(v: Vec4) -> Vec3 {
    v.truncate()
}

/// Twin of `emit.wgsl` over one marker range.
pub fn emit(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    emitters: &[EmitterGpu],
    positions: &mut [Vec4],
    velocities: &mut [Vec4],
) {
    for t0 in 0..frame.emit_count() {
        let mut t = t0;
        let mut slot = 0;
        for e in 0..8 {
            let c = frame.emit[e][1];
            if t < c {
                slot = e;
                break;
            }
            t -= c;
        }
        let em = frame.emit[slot];
        let g = em[0] + t;
        if g < rp.first || g >= rp.first + rp.len {
            continue;
        }
        let src = emitters[em[2] as usize];
        let h = hash(sim.seed, 0, 1, g);
        let centre = Vec4::from_array(src.center_kind).truncate();
        let p = if src.center_kind[3] < 0.5 {
            let u = Vec3::new(u01(next(h, 0)), u01(next(h, 1)), u01(next(h, 2)));
            centre + (u * 2.0 - Vec3::ONE) * Vec4::from_array(src.half).truncate()
        } else {
            let mut q = Vec3::ZERO;
            for k in 0..16 {
                q = Vec3::new(u01(next(h, 3 * k)), u01(next(h, 3 * k + 1)), u01(next(h, 3 * k + 2))) * 2.0 - Vec3::ONE;
                if q.dot(q) <= 1.0 {
                    break;
                }
            }
            if q.dot(q) > 1.0 {
                q *= 0.5;
            }
            centre + q * src.half[0]
        };
        positions[(g - rp.first) as usize] = p.extend(0.0);
        velocities[(g - rp.first) as usize] = Vec4::ZERO;
    }
}

/// Twin of `place_potential.wgsl`.
pub fn place_potential(sim: &SimParams, density: &[f32], potential: &mut [i32]) {
    for i in 0..sim.grid.n_cells as usize {
        potential[i] = (density[i] * sim.potential_scale + 0.5)
            .floor()
            .clamp(0.0, 1_073_741_824.0) as i32;
    }
}

/// Twin of `place_darts.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn place_darts(
    sim: &SimParams,
    frame: &FrameParams,
    bp: &BatchParams,
    marker_density: &[f32],
    potential: &[i32],
    counters: &[u32],
    flags: &mut [u32],
    darts: &mut [Vec4],
) {
    let g = sim.grid();
    let per = UVec3::from_array(bp.per_axis);
    for k in 0..bp.count {
        let kc = UVec3::new(k % per.x, (k / per.x) % per.y, k / (per.x * per.y));
        let cc = kc * 2 + UVec3::from_array(bp.colour);
        let lo = cc * bp.size;
        let ext = (lo + UVec3::splat(bp.size)).min(g.dims) - lo;
        let h = hash(sim.seed, frame.frame, 2 + (bp.batch << 8), k);
        let f = lo
            + UVec3::new(
                below(next(h, 0), ext.x),
                below(next(h, 1), ext.y),
                below(next(h, 2), ext.z),
            );
        let c = g.index(f);
        let m = marker_density[c];
        let accept = counters[0] < sim.n_controls && m > 0.0 && (potential[c] as f32) < frame.place_threshold * m;
        flags[k as usize] = accept as u32;
        let u = Vec3::new(u01(next(h, 3)), u01(next(h, 4)), u01(next(h, 5)));
        darts[k as usize] = (g.origin + (f.as_vec3() + u) * g.cell).extend(f32::from_bits(c as u32));
    }
}

/// Twin of `place_commit.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn place_commit(
    sim: &SimParams,
    bp: &BatchParams,
    flags: &[u32],
    offsets: &[u32],
    darts: &[Vec4],
    counters: &[u32],
    ctrl_pos: &mut [Vec4],
    ctrl_vel: &mut [Vec4],
    potential: &mut [i32],
) {
    let g = sim.grid();
    let r = sim.control_radius_cells as i32;
    let r1 = (r + 1) as u32;
    let norm = r1.pow(6);
    let scale = sim.potential_scale as u32;
    for k in 0..bp.count as usize {
        if flags[k] == 0 {
            continue;
        }
        let slot = counters[0] + offsets[k];
        if slot >= sim.n_controls {
            continue;
        }
        let d = darts[k];
        ctrl_pos[slot as usize] = d.truncate().extend(0.0);
        ctrl_vel[slot as usize] = Vec4::ZERO;
        let c = g.coord(d.w.to_bits() as usize).as_ivec3();
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    let q = c + IVec3::new(dx, dy, dz);
                    if q.cmplt(IVec3::ZERO).any() || q.as_uvec3().cmpge(g.dims).any() {
                        continue;
                    }
                    let w = (r1 - dx.unsigned_abs()) * (r1 - dy.unsigned_abs()) * (r1 - dz.unsigned_abs());
                    let i = g.index(q.as_uvec3());
                    potential[i] = potential[i].wrapping_add((w * scale / norm) as i32);
                }
            }
        }
    }
}

/// Twin of `count_add.wgsl`.
pub fn count_add(cp: &CountParams, total: &[u32], counters: &mut [u32]) {
    let base = if cp.add != 0 { counters[cp.slot as usize] } else { 0 };
    counters[cp.slot as usize] = cp.cap.min(base + total[0]);
}

/// Count parameters for the control-particle count (slot 0).
pub fn control_count(sim: &SimParams) -> CountParams {
    CountParams {
        slot: 0,
        cap: sim.n_controls,
        add: 1,
        _pad: 0,
    }
}

/// Twin of `target_sdf.wgsl`.
pub fn target_sdf(
    sim: &SimParams,
    frame: &FrameParams,
    sdf: &mut [f32],
    keys: &mut [u32],
    cells: &mut [u32],
    inside: &mut [u32],
) {
    let g = sim.grid();
    for i in 0..g.n_cells() {
        let d = if frame.target.kind == TARGET_MESH {
            sdf[i]
        } else {
            let d = frame.target.sdf(g.cell_centre(g.coord(i)));
            sdf[i] = d;
            d
        };
        cells[i] = i as u32;
        if d < 0.0 {
            keys[i] = hash(sim.seed, frame.target.target_id, 3, i as u32) >> 1;
            inside[0] += 1;
        } else {
            keys[i] = u32::MAX;
        }
    }
}

/// Twin of `target_pick.wgsl`.
pub fn target_pick(sim: &SimParams, frame: &FrameParams, cells: &[u32], inside: &[u32], local_pos: &mut [Vec4]) {
    let g = sim.grid();
    let t = &frame.target;
    let n0 = inside[0];
    for j in 0..sim.n_controls {
        if n0 == 0 {
            local_pos[j as usize] = Vec4::ZERO;
            continue;
        }
        let h = hash(sim.seed, t.target_id, 4, j);
        let mut s = j;
        if j >= n0 {
            s = (below(next(h, 0), 65536) * 65536 + below(next(h, 1), 65536)) % n0;
        }
        let u = Vec3::new(u01(next(h, 2)), u01(next(h, 3)), u01(next(h, 4)));
        let p = g.origin + (g.coord(cells[s as usize] as usize).as_vec3() + u) * g.cell;
        local_pos[j as usize] = t.to_local(p).extend(0.0);
    }
}

/// Twin of `target_pose.wgsl`.
pub fn target_pose(sim: &SimParams, frame: &FrameParams, local_pos: &[Vec4], world_pos: &mut [Vec4]) {
    for j in 0..sim.n_controls as usize {
        world_pos[j] = frame.target.to_world(local_pos[j].truncate()).extend(0.0);
    }
}

/// Twin of `target_embed.wgsl`: each sample's tetrahedron (best of its
/// locator cell's list: the largest smallest barycentric coordinate, first on
/// ties) and barycentric coordinates, in the rest mesh's local frame.
#[allow(clippy::too_many_arguments)]
pub fn target_embed(
    sim: &SimParams,
    loc: &LocatorGpu,
    rest: &[Vec4],
    tets: &[[u32; 4]],
    offsets: &[u32],
    items: &[u32],
    local_pos: &[Vec4],
    embed_tet: &mut [u32],
    embed_bary: &mut [Vec4],
) {
    for j in 0..sim.n_controls as usize {
        let (t, l) = crate::mesh::tetra::locate_in(
            Vec3::from_array(loc.origin),
            loc.cell,
            UVec3::from_array(loc.dims),
            offsets,
            items,
            tets,
            |k| v3(rest[k as usize]),
            v3(local_pos[j]),
        );
        embed_tet[j] = t;
        embed_bary[j] = Vec4::from_array(l);
    }
}

/// Twin of `target_pose_mesh.wgsl`.
pub fn target_pose_mesh(
    sim: &SimParams,
    tets: &[[u32; 4]],
    embed_tet: &[u32],
    embed_bary: &[Vec4],
    posed: &[Vec4],
    world_pos: &mut [Vec4],
) {
    for j in 0..sim.n_controls as usize {
        let t = embed_tet[j];
        if t == u32::MAX {
            world_pos[j] = Vec4::ZERO;
            continue;
        }
        let v = tets[t as usize].map(|k| v3(posed[k as usize]));
        let l = embed_bary[j];
        let p = v[0] * l.x + v[1] * l.y + v[2] * l.z + v[3] * l.w;
        world_pos[j] = p.extend(0.0);
    }
}

/// WGSL `sdf_sample` (marker_stats.wgsl): trilinear in the SDF grid at p
/// clamped to the cell centres, plus the distance from p to the clamped point.
pub fn sdf_sample(g: &Grid, sdf: &[f32], p: Vec3) -> f32 {
    let lo = g.cell_centre(glam::UVec3::ZERO);
    let hi = g.cell_centre(g.dims - glam::UVec3::ONE);
    let q = p.clamp(lo, hi);
    let u = (q - g.origin) * g.inv_cell() - Vec3::splat(0.5);
    let top = (g.dims - glam::UVec3::ONE).as_vec3();
    let b = u.floor().min((top - Vec3::ONE).max(Vec3::ZERO));
    let f = (u - b).clamp(Vec3::ZERO, Vec3::ONE);
    let base = b.as_uvec3();
    let mut s = 0.0f32;
    for k in 0..8u32 {
        let o = glam::UVec3::new(k & 1, (k >> 1) & 1, (k >> 2) & 1);
        let c = (base + o).min(g.dims - glam::UVec3::ONE);
        let w = Vec3::select(o.cmpeq(glam::UVec3::ONE), f, Vec3::ONE - f);
        s += sdf[g.index(c)] * (w.x * w.y * w.z);
    }
    s + (p - q).length()
}

/// WGSL `spread3`: the low 10 bits of x to every third bit.
pub fn spread3(x: u32) -> u32 {
    let mut x = x & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    x = (x | (x << 2)) & 0x0924_9249;
    x
}

/// WGSL `morton` (switch_keys.wgsl): 30-bit Morton key of a fixed-point position.
pub fn morton(sim: &SimParams, p: Vec3) -> u32 {
    let q = quantize(&sim.grid(), sim.quant_scale, p).as_uvec3() >> (QUANT_BITS - 10);
    let c = q.min(UVec3::splat(1023));
    spread3(c.x) | (spread3(c.y) << 1) | (spread3(c.z) << 2)
}

/// Twin of `switch_keys.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn switch_keys(
    sim: &SimParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    ckeys: &mut [u32],
    cvals: &mut [u32],
    tkeys: &mut [u32],
    tvals: &mut [u32],
) {
    let live = counters[0].min(sim.n_controls) as usize;
    for i in 0..sim.n_controls as usize {
        ckeys[i] = if i < live {
            morton(sim, v3(ctrl_pos[i]))
        } else {
            u32::MAX
        };
        cvals[i] = i as u32;
        tkeys[i] = morton(sim, v3(targets[i]));
        tvals[i] = i as u32;
    }
}

/// WGSL `mul_div` (switch_assign.wgsl): floor(a b / n) and the remainder,
/// in 32-bit steps exactly as the kernel does them (a, b, n < 2^20).
pub fn mul_div(a: u32, b: u32, n: u32) -> (u32, u32) {
    let x = a * (b >> 10);
    let (qa, ra) = (x / n, x % n);
    let y = (ra << 10) + a * (b & 1023);
    ((qa << 10) + y / n, y % n)
}

/// Twin of `switch_assign.wgsl`.
pub fn switch_assign(sim: &SimParams, counters: &[u32], cvals: &[u32], tvals: &[u32], assign: &mut [u32]) {
    let n = sim.n_controls;
    let live = counters[0].min(n);
    for r in 0..n {
        let mut c = r;
        if live > 0 {
            let (q, rem) = mul_div(r, live, n);
            let k = q + (rem != 0) as u32;
            c = if k < live && mul_div(k, n, live).0 == r {
                k
            } else {
                live + (r - k)
            };
        }
        assign[cvals[c as usize] as usize] = tvals[r as usize];
    }
}

/// Twin of `swap.wgsl`.
#[allow(clippy::too_many_arguments)]
pub fn swap(
    sim: &SimParams,
    frame: &FrameParams,
    sp: &SwapParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    assign: &mut [u32],
) {
    let n = sim.n_controls;
    let key = hash(sim.seed, frame.frame, 4, sp.batch);
    let g = sim.grid();
    let s = sim.quant_scale;
    for m in 0..sp.pairs {
        let i = permute(2 * m, n, key) as usize;
        let j = permute(2 * m + 1, n, key) as usize;
        let count = counters[0] as usize;
        if i >= count || j >= count {
            continue;
        }
        let a = quantize(&g, s, v3(ctrl_pos[i]));
        let b = quantize(&g, s, v3(ctrl_pos[j]));
        let (pa, pb) = (assign[i], assign[j]);
        let ta = quantize(&g, s, v3(targets[pa as usize]));
        let tb = quantize(&g, s, v3(targets[pb as usize]));
        let d_old = dist2_q(a, ta) + dist2_q(b, tb);
        let d_new = dist2_q(a, tb) + dist2_q(b, ta);
        if d_new < d_old {
            assign[i] = pb;
            assign[j] = pa;
        }
    }
}

/// Twin of `attract.wgsl`.
pub fn attract(
    sim: &SimParams,
    counters: &[u32],
    targets: &[Vec4],
    assign: &[u32],
    ctrl_pos: &mut [Vec4],
    ctrl_vel: &mut [Vec4],
) {
    for i in 0..counters[0] as usize {
        let c = v3(ctrl_pos[i]);
        let t = v3(targets[assign[i] as usize]);
        let delta = t - c;
        let d = delta.length();
        let mut f = Vec3::ZERO;
        if d > 0.0 {
            let w = ((d - sim.attraction_offset) * sim.attraction_ramp).clamp(0.0, 1.0);
            f = delta / d * (w * sim.attraction);
        }
        let v = (v3(ctrl_vel[i]) + f * sim.dt) * (1.0 - sim.damping);
        ctrl_vel[i] = v.extend(0.0);
        ctrl_pos[i] = (c + v * sim.dt).extend(0.0);
    }
}

/// Twin of `shepard.wgsl`.
pub fn shepard(
    sim: &SimParams,
    ranges: &[u32],
    order: &[u32],
    ctrl_pos: &[Vec4],
    ctrl_vel: &[Vec4],
    velocity: &mut [Vec4],
) {
    let g = sim.grid();
    let b = sim.bins();
    let r2 = sim.velocity_radius * sim.velocity_radius;
    let bmax = (b.dims - UVec3::ONE).as_vec3();
    for (i, out) in velocity.iter_mut().enumerate().take(g.n_cells()) {
        let x = g.cell_centre(g.coord(i));
        let bc = ((x - b.origin) * b.inv_cell())
            .floor()
            .clamp(Vec3::ZERO, bmax)
            .as_ivec3();
        let mut sum_w = 0.0f32;
        let mut sum_v = Vec3::ZERO;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let q = bc + IVec3::new(dx, dy, dz);
                    if q.cmplt(IVec3::ZERO).any() || q.as_uvec3().cmpge(b.dims).any() {
                        continue;
                    }
                    let bi = b.index(q.as_uvec3());
                    for s in ranges[2 * bi]..ranges[2 * bi + 1] {
                        let p = order[s as usize] as usize;
                        let e = x - v3(ctrl_pos[p]);
                        let d2 = e.dot(e);
                        if d2 < r2 {
                            let a = r2 - d2;
                            let w = a * a * a;
                            sum_w += w;
                            sum_v += w * v3(ctrl_vel[p]);
                        }
                    }
                }
            }
        }
        let u = if sum_w > 0.0 { sum_v / sum_w } else { Vec3::ZERO };
        *out = u.extend(0.0);
    }
}

/// Trilinear sample of a vec4 grid's xyz (WGSL loop in advect.wgsl).
pub fn sample_vec(g: &Grid, values: &[Vec4], p: Vec3) -> Vec3 {
    let u = (p - g.origin) * g.inv_cell() - Vec3::splat(0.5);
    if !(p.is_finite() && u.cmpgt(Vec3::splat(-1.0)).all() && u.cmplt(g.dims.as_vec3()).all()) {
        return Vec3::ZERO;
    }
    let fl = u.floor();
    let base = fl.as_ivec3();
    let f = u - fl;
    let mut acc = Vec3::ZERO;
    for k in 0..8u32 {
        let o = IVec3::new((k & 1) as i32, ((k >> 1) & 1) as i32, ((k >> 2) & 1) as i32);
        let c = base + o;
        if c.cmplt(IVec3::ZERO).any() || c.as_uvec3().cmpge(g.dims).any() {
            continue;
        }
        let w = Vec3::select(o.cmpeq(IVec3::ONE), f, Vec3::ONE - f);
        let w = w.x * w.y * w.z;
        if w != 0.0 {
            acc += w * v3(values[g.index(c.as_uvec3())]);
        }
    }
    acc
}

/// Twin of `advect.wgsl` over one range.
pub fn advect(sim: &SimParams, rp: &RangeParams, velocity: &[Vec4], positions: &mut [Vec4], prev_vel: &mut [Vec4]) {
    let g = sim.grid();
    for i in 0..rp.len as usize {
        let p = positions[i];
        if !p.truncate().is_finite() {
            continue;
        }
        let u = sample_vec(&g, velocity, p.truncate());
        let step = if p.w != 0.0 { 1.5 * u - 0.5 * v3(prev_vel[i]) } else { u };
        positions[i] = (p.truncate() + sim.dt * step).extend(1.0);
        prev_vel[i] = u.extend(0.0);
    }
}

/// Twin of `control_bounds.wgsl`: `bounds` = [~min keys; max keys].
pub fn control_bounds(_sim: &SimParams, counters: &[u32], ctrl_pos: &[Vec4], bounds: &mut [u32]) {
    for p in &ctrl_pos[..counters[0] as usize] {
        let p = p.truncate();
        if !p.is_finite() {
            continue;
        }
        for a in 0..3 {
            let k = float_to_key(p[a]);
            bounds[a] = bounds[a].max(!k);
            bounds[3 + a] = bounds[3 + a].max(k);
        }
    }
}

/// Twin of `redistribute.wgsl` over one range.
#[allow(clippy::too_many_arguments)]
pub fn redistribute(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    counters: &[u32],
    density: &[f32],
    bounds: &[u32],
    positions: &mut [Vec4],
    prev_vel: &mut [Vec4],
    misses: &mut [u32],
) {
    if counters[0] == 0 {
        return;
    }
    let g = sim.grid();
    let n_cells = g.n_cells() as u32;
    let key = hash(sim.seed, frame.frame, 5, u32::MAX);
    let lo = Vec3::new(
        key_to_float(!bounds[0]),
        key_to_float(!bounds[1]),
        key_to_float(!bounds[2]),
    );
    let hi = Vec3::new(
        key_to_float(bounds[3]),
        key_to_float(bounds[4]),
        key_to_float(bounds[5]),
    );
    // The box's corner cells, clamped per axis in cell space: a position
    // clamped into the grid can still round onto its far face where f32
    // steps are coarse (a domain far from the origin), and fall off it.
    let top = (g.dims - UVec3::ONE).as_vec3();
    let cell_at = |p: Vec3| {
        ((p - g.origin) * g.inv_cell())
            .floor()
            .clamp(Vec3::ZERO, top)
            .as_uvec3()
    };
    let (clo, chi) = (cell_at(lo), cell_at(hi));
    let ext = chi - clo + UVec3::ONE;
    'picks: for k in 0..frame.redistribute_count {
        let m = permute(k, frame.n_emitted, key);
        if m < rp.first || m >= rp.first + rp.len {
            continue;
        }
        let i = (m - rp.first) as usize;
        let c = g.cell_of(positions[i].truncate());
        if c < n_cells && density[c as usize] >= sim.epsilon {
            continue;
        }
        for t in 0..sim.tries {
            let h = hash(sim.seed, frame.frame, 5, k * sim.tries + t);
            let q = clo
                + UVec3::new(
                    below(next(h, 0), ext.x),
                    below(next(h, 1), ext.y),
                    below(next(h, 2), ext.z),
                );
            if density[g.index(q)] >= sim.epsilon {
                let u = Vec3::new(u01(next(h, 3)), u01(next(h, 4)), u01(next(h, 5)));
                positions[i] = (g.origin + (q.as_vec3() + u) * g.cell).extend(0.0);
                prev_vel[i] = Vec4::ZERO;
                continue 'picks;
            }
        }
        misses[0] += 1;
    }
}

/// Twin of `marker_stats.wgsl` over one range: one partial per 256 markers.
#[allow(clippy::too_many_arguments)]
pub fn marker_stats(
    sim: &SimParams,
    frame: &FrameParams,
    rp: &RangeParams,
    positions: &[Vec4],
    prev_vel: &[Vec4],
    partials: &mut [Vec4],
    sdf: &[f32],
) {
    let groups = rp.len.div_ceil(256);
    for wg in 0..groups {
        let mut acc = Vec4::ZERO;
        for lid in 0..256 {
            let i = wg * 256 + lid;
            if i < rp.len && rp.first + i < frame.n_emitted {
                let p = positions[i as usize].truncate();
                acc += if p.is_finite() {
                    let d = if frame.target.kind == TARGET_MESH {
                        sdf_sample(&sim.grid(), sdf, p)
                    } else {
                        frame.target.sdf(p)
                    };
                    Vec4::new(
                        if d < sim.grid.cell { 1.0 } else { 0.0 },
                        0.0,
                        d.abs(),
                        prev_vel[i as usize].truncate().length(),
                    )
                } else {
                    Vec4::new(0.0, 1.0, 0.0, 0.0)
                };
            }
        }
        partials[(rp.group_base + wg) as usize] = acc;
    }
}

/// Twin of `control_stats.wgsl`.
pub fn control_stats(
    sim: &SimParams,
    counters: &[u32],
    ctrl_pos: &[Vec4],
    targets: &[Vec4],
    assign: &[u32],
    partials: &mut [Vec4],
) {
    let groups = sim.n_controls.div_ceil(256);
    for wg in 0..groups {
        let mut acc = Vec4::ZERO;
        for lid in 0..256 {
            let i = wg * 256 + lid;
            if i < counters[0] {
                let d = v3(ctrl_pos[i as usize]) - v3(targets[assign[i as usize] as usize]);
                acc += Vec4::new(d.dot(d), 1.0, v3(ctrl_pos[i as usize]).length(), 0.0);
            }
        }
        partials[wg as usize] = acc;
    }
}
