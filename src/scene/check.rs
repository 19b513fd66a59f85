//! The scene check: every value against its key's range in `spec`, the
//! conditions between keys, and the meshes loaded. The first problem found is
//! reported, naming the key.

use super::pose::{inside, world_box};
use super::spec::{self, Ctx, Key, Refusal, Value};
use super::{ColliderKeyframe, EmitterShape, ForceKind, Keyframe, RegionShape, Scene, StrengthMapKind, TargetShape};
use crate::error::{Result, WispError};
use crate::grid::Grid;
use glam::Vec3;
use std::path::Path;

impl Scene {
    pub(super) fn check(&mut self) -> Result<()> {
        self.check_top()?;
        let grid = self.check_domain()?;
        self.check_emitters(&grid)?;
        self.check_control(&grid)?;
        self.check_turbulence(&grid)?;
        self.check_render(&grid)?;
        self.check_redistribute(&grid)?;
        self.check_targets(&grid)?;
        self.check_forces(&grid)?;
        self.check_colliders(&grid)?;
        self.check_export(&grid)
    }

    /// The `[render]` table alone (a renderer's look for this scene's domain).
    pub(crate) fn check_render_table(&mut self) -> Result<()> {
        let grid = self.check_domain()?;
        self.check_render(&grid)
    }

    fn ctx(&self, grid: Option<&Grid>) -> Ctx<'_> {
        Ctx {
            scene: self,
            grid: grid.copied(),
        }
    }

    /// `v` against `k`'s range; `at` fills the key's array indices.
    fn value(&self, k: &Key, at: &[usize], v: Value, grid: Option<&Grid>) -> Result<()> {
        match k.refuse(v, &self.ctx(grid)) {
            None => Ok(()),
            Some(Refusal::Value(m)) => Err(self.err(k.at(at), m)),
            // Reported on the key that emptied the range (same table, same indices).
            Some(Refusal::Empty(e)) => Err(self.err(spec::Key { key: e.culprit, ..*k }.at(at), e.message)),
        }
    }
    fn float(&self, k: &Key, at: &[usize], v: f32, grid: Option<&Grid>) -> Result<()> {
        self.value(k, at, Value::Float(v), grid)
    }
    fn int(&self, k: &Key, at: &[usize], v: u64, grid: Option<&Grid>) -> Result<()> {
        self.value(k, at, Value::Int(v), grid)
    }
    fn vec3(&self, k: &Key, at: &[usize], v: [f32; 3], grid: Option<&Grid>) -> Result<()> {
        self.value(k, at, Value::Vec3(v), grid)
    }

    fn check_top(&self) -> Result<()> {
        self.int(&spec::FRAMES, &[], self.frames as u64, None)?;
        self.float(&spec::DT, &[], self.dt, None)
    }

    /// The domain and its grid: finite corners of bounded size, a non-empty
    /// box, and cells that f32 positions can resolve.
    fn check_domain(&self) -> Result<Grid> {
        let d = &self.domain;
        self.vec3(&spec::DOMAIN_MIN, &[], d.min, None)?;
        self.vec3(&spec::DOMAIN_MAX, &[], d.max, None)?;
        for a in 0..3 {
            if d.max[a] <= d.min[a] {
                return Err(self.err(
                    "domain",
                    format!(
                        "empty or inverted: max[{a}] = {} must be greater than min[{a}] = {}",
                        d.max[a], d.min[a]
                    ),
                ));
            }
        }
        self.int(&spec::DOMAIN_CELLS, &[], d.cells as u64, None)?;
        let grid = self.grid();
        let (lo, hi) = (grid.origin, grid.max_corner());
        let extent = (hi - lo).max_element();
        if extent < spec::MIN_EXTENT {
            return Err(self.err(
                "domain.max",
                format!(
                    "the longest extent is {extent}: at least {} (the domain's units are the scene's lengths; scale them up)",
                    spec::MIN_EXTENT
                ),
            ));
        }
        // Positions far from the origin have coarse f32 steps: a cell must
        // span CELL_STEPS of them at the farthest coordinate of the grid.
        let far = lo.abs().max(hi.abs()).max_element();
        let step = f32::EPSILON * far;
        // Finite by now: the corners are bounded.
        if grid.cell < spec::CELL_STEPS * step {
            let most = (extent / (spec::CELL_STEPS * step)).floor();
            let fix = if most >= 8.0 {
                format!("use at most {most} cells, or move the domain nearer the origin")
            } else {
                "move the domain nearer the origin (or make it larger)".to_string()
            };
            return Err(self.err(
                "domain.cells",
                format!(
                    "{} cells make cells of {} units, too fine for coordinates as large as {far}: a cell must be at \
                     least 1/{} of the largest coordinate ({} times f32's relative precision, so positions resolve \
                     1/{} of a cell); {fix}",
                    d.cells,
                    grid.cell,
                    (1.0 / (spec::CELL_STEPS * f32::EPSILON)).round(),
                    spec::CELL_STEPS,
                    spec::CELL_STEPS,
                ),
            ));
        }
        Ok(grid)
    }

    fn check_emitters(&mut self, grid: &Grid) -> Result<()> {
        let g = Some(grid);
        let room = (grid.origin, grid.max_corner());
        let n = self.emitters.len();
        if self.int(&spec::EMITTER, &[], n as u64, g).is_err() {
            return Err(self.err(
                "emitter",
                format!(
                    "{n} emitters: a scene needs {} [[emitter]] tables",
                    spec::EMITTER.range_msg(&self.ctx(g))
                ),
            ));
        }
        for i in 0..n {
            self.check_emitter(i, grid, room)?;
        }
        let total = self.total_markers();
        if self.int(&spec::EMITTER_MARKERS, &[0], total, g).is_err() {
            return Err(self.err(
                "emitter",
                format!("{total} markers in all: at most {}", spec::MAX_MARKERS),
            ));
        }
        Ok(())
    }

    /// Emitter `i`: its shape's keys, its velocities, a mesh emitter's mesh
    /// and keyframes, and that it lies in the domain.
    fn check_emitter(&mut self, i: usize, grid: &Grid, room: (Vec3, Vec3)) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let e = &self.emitters[i];
        let key = |k: &Key| k.at(&[i]);
        self.int(&EMITTER_MARKERS, &[i], e.markers, g)?;
        if let Some(c) = e.color {
            self.vec3(&EMITTER_COLOR, &[i], c, g)?;
        }
        if let Some(v) = e.velocity {
            self.vec3(&EMITTER_VELOCITY, &[i], v, g)?;
        }
        let from = e.from_or_default();
        if let Some(s) = e.normal_speed {
            self.float(&EMITTER_NORMAL_SPEED, &[i], s, g)?;
            if from != super::EmitFrom::Surface {
                return Err(self.err(
                    key(&EMITTER_NORMAL_SPEED),
                    "only a surface emitter (shape = \"mesh\", from = \"surface\") has a normal to move along",
                ));
            }
        }
        let shape = e.shape.name();
        // Keys of the mesh shape are a mistake on a box or sphere, and the reverse.
        let mesh_keys: [(&Key, bool); 4] = [
            (&EMITTER_MESH, e.mesh.is_some()),
            (&EMITTER_MESH_KEYFRAME, !e.mesh_keyframes.is_empty()),
            (&EMITTER_KEYFRAME, !e.keyframes.is_empty()),
            (&EMITTER_FROM, e.from == Some(super::EmitFrom::Surface)),
        ];
        if e.shape != EmitterShape::Mesh {
            if let Some((k, _)) = mesh_keys.iter().find(|(_, given)| *given) {
                let why = if k.key == EMITTER_FROM.key {
                    format!("\"surface\", but a {shape} emitter has no faces to emit from: surface emission is for mesh emitters (shape = \"mesh\"); a {shape} emits from its volume")
                } else {
                    format!(
                        "a {shape} emitter has no {}: that key is for mesh emitters (shape = \"mesh\")",
                        k.name()
                    )
                };
                return Err(self.err(key(k), why));
            }
        }
        let half = match e.shape {
            EmitterShape::Box => {
                let s = e
                    .size
                    .ok_or_else(|| self.err(key(&EMITTER_SIZE), "a box emitter needs size = [x, y, z]"))?;
                self.vec3(&EMITTER_SIZE, &[i], s, g)?;
                if e.radius.is_some() {
                    return Err(self.err(key(&EMITTER_RADIUS), "a box emitter takes size, not radius"));
                }
                Some(Vec3::from_array(s) * 0.5)
            }
            EmitterShape::Sphere => {
                let r = e
                    .radius
                    .ok_or_else(|| self.err(key(&EMITTER_RADIUS), "a sphere emitter needs radius"))?;
                self.float(&EMITTER_RADIUS, &[i], r, g)?;
                if e.size.is_some() {
                    return Err(self.err(key(&EMITTER_SIZE), "a sphere emitter takes radius, not size"));
                }
                Some(Vec3::splat(r))
            }
            EmitterShape::Mesh => {
                for (k, given) in [(&EMITTER_SIZE, e.size.is_some()), (&EMITTER_RADIUS, e.radius.is_some())] {
                    if given {
                        return Err(self.err(
                            key(k),
                            format!("a mesh emitter has no {}: its mesh's own size is used (scale it with [[emitter.keyframe]] scale)", k.name()),
                        ));
                    }
                }
                if e.center.is_some() {
                    return Err(self.err(
                        key(&EMITTER_CENTER),
                        "a mesh emitter has no center: it sits at its OBJ's own coordinates; move it with [[emitter.keyframe]] position",
                    ));
                }
                None
            }
        };
        if let Some(half) = half {
            let c = e.center.ok_or_else(|| {
                self.err(
                    key(&EMITTER_CENTER),
                    format!("a {shape} emitter needs center = [x, y, z]"),
                )
            })?;
            self.vec3(&EMITTER_CENTER, &[i], c, g)?;
            let c = Vec3::from_array(c);
            if !inside((c - half, c + half), room) {
                return Err(self.err(
                    key(&EMITTER_CENTER),
                    format!(
                        "the emitter reaches outside the domain (domain.min .. domain.max: {} .. {})",
                        room.0, room.1
                    ),
                ));
            }
        }
        if e.start_frame >= self.frames {
            return Err(self.err(
                key(&EMITTER_START_FRAME),
                format!(
                    "{} is not before the last frame (frames = {})",
                    e.start_frame, self.frames
                ),
            ));
        }
        if e.shape == EmitterShape::Mesh {
            self.check_mesh_emitter(i, grid, room)?;
        }
        Ok(())
    }

    /// Mesh emitter `i`: its keyframes, its mesh loaded (an inside for volume
    /// emission), and its posed box inside the domain on every frame it emits.
    fn check_mesh_emitter(&mut self, i: usize, grid: &Grid, room: (Vec3, Vec3)) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let e = &self.emitters[i];
        for (j, kf) in e.keyframes.iter().enumerate() {
            if j > 0 && kf.frame <= e.keyframes[j - 1].frame {
                return Err(self.err(
                    EMITTER_KEYFRAME_FRAME.at(&[i, j]),
                    "keyframes must be in increasing frame order",
                ));
            }
            self.vec3(&EMITTER_KEYFRAME_POSITION, &[i, j], kf.position, g)?;
            self.vec3(&EMITTER_KEYFRAME_ROTATION, &[i, j], kf.rotation, g)?;
            self.float(&EMITTER_KEYFRAME_SCALE, &[i, j], kf.scale, g)?;
        }
        let Some(rel) = &e.mesh else {
            return Err(self.err(
                EMITTER_MESH.at(&[i]),
                "a mesh emitter needs mesh = \"file.obj\" (relative to the scene file)",
            ));
        };
        let loaded = self.load_keyed(
            rel,
            &e.mesh_keyframes,
            [&EMITTER_MESH, &EMITTER_MESH_KEYFRAME_FRAME, &EMITTER_MESH_KEYFRAME_FILE],
            i,
        )?;
        if e.from_or_default() == super::EmitFrom::Volume {
            if let Some(why) = self.no_inside(&loaded, &e.mesh_keyframes) {
                return Err(self.err(
                    EMITTER_FROM.at(&[i]),
                    format!(
                        "\"volume\" (the default), but {why}; close it, or emit from its faces with from = \"surface\""
                    ),
                ));
            }
        }
        // The posed box of every keyframe's vertices (a blend stays within
        // both ends' boxes) on every frame it emits.
        let local = loaded.local_bounds();
        let last = self.frames;
        for f in e.start_frame..last {
            if f > e.start_frame && self.emission(i, f).1 == 0 {
                break;
            }
            let (wlo, whi) = super::pose::world_box(local, &e.pose(f));
            if !inside((wlo, whi), room) {
                let k = if e.keyframes.is_empty() {
                    EMITTER_MESH.at(&[i])
                } else {
                    EMITTER_KEYFRAME.at(&[i])
                };
                return Err(self.err(
                    k,
                    format!(
                        "at frame {f} the emitter's mesh reaches outside the domain (domain.min .. domain.max: {} .. {}; its box is {wlo} .. {whi})",
                        room.0, room.1
                    ),
                ));
            }
        }
        self.emitters[i].loaded = Some(std::sync::Arc::new(loaded));
        Ok(())
    }

    fn check_control(&self, grid: &Grid) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let c = &self.control;
        self.int(&CONTROL_COUNT, &[], c.count as u64, g)?;
        let total = self.total_markers();
        if c.count as u64 > total {
            return Err(self.err(
                CONTROL_COUNT.key,
                format!(
                    "{} is more than the {total} markers emitted (the emitters' markers)",
                    c.count
                ),
            ));
        }
        self.float(&CONTROL_MARKER_RADIUS, &[], c.marker_radius, g)?;
        self.float(&CONTROL_CONTROL_RADIUS, &[], c.control_radius, g)?;
        self.float(&CONTROL_DENSITY_RATIO, &[], c.density_ratio, g)?;
        self.float(&CONTROL_ATTRACTION, &[], c.attraction, g)?;
        self.float(&CONTROL_ATTRACTION_OFFSET, &[], c.attraction_offset, g)?;
        self.float(&CONTROL_ATTRACTION_RAMP, &[], c.attraction_ramp, g)?;
        let w_dt = self.attraction_omega_dt();
        if w_dt > MAX_ATTRACT_SUBSTEPS as f64 {
            return Err(self.err(
                CONTROL_ATTRACTION_RAMP.key,
                format!(
                    "{} with control.attraction {} and dt {}{}: dt · √(attraction · attraction_ramp{}) = {w_dt:.0}, at most {MAX_ATTRACT_SUBSTEPS} (the attraction is integrated in that many substeps a frame; lower attraction_ramp, attraction or dt)",
                    c.attraction_ramp,
                    c.attraction,
                    self.dt,
                    match self.uses_strength() {
                        true => format!(" and the targets' largest strength {}", self.max_strength()),
                        false => String::new(),
                    },
                    if self.uses_strength() { " · strength" } else { "" },
                ),
            ));
        }
        self.float(&CONTROL_DAMPING, &[], c.damping, g)?;
        self.float(&CONTROL_VELOCITY_RADIUS, &[], c.velocity_radius, g)?;
        self.int(&CONTROL_DARTS, &[], c.darts as u64, g)?;
        self.int(&CONTROL_SWAPS, &[], c.swaps as u64, g)
    }

    /// In an order where every key comes after the keys its range derives from.
    fn check_turbulence(&self, grid: &Grid) -> Result<()> {
        use spec::*;
        let Some(t) = &self.turbulence else { return Ok(()) };
        let g = Some(grid);
        self.int(&TURBULENCE_CAPACITY, &[], t.capacity as u64, g)?;
        self.float(&TURBULENCE_RADIUS_SPREAD, &[], t.radius_spread, g)?;
        self.float(&TURBULENCE_RADIUS, &[], t.radius, g)?;
        self.float(&TURBULENCE_MAGNITUDE, &[], t.magnitude, g)?;
        self.float(&TURBULENCE_MAGNITUDE_SPREAD, &[], t.magnitude_spread, g)?;
        self.float(&TURBULENCE_MAX_MAGNITUDE, &[], t.max_magnitude, g)?;
        self.float(&TURBULENCE_SPAWN_DENSITY, &[], t.spawn_density, g)?;
        self.float(&TURBULENCE_SPAWN_ENERGY, &[], t.spawn_energy, g)?;
        self.float(&TURBULENCE_REMOVE_DENSITY, &[], t.remove_density, g)?;
        self.float(&TURBULENCE_REMOVE_MAGNITUDE, &[], t.remove_magnitude, g)?;
        self.float(&TURBULENCE_PSE_STRENGTH, &[], t.pse_strength, g)?;
        self.float(&TURBULENCE_PSE_DISTANCE, &[], t.pse_distance, g)?;
        self.int(&TURBULENCE_SPAWN_DARTS, &[], t.spawn_darts as u64, g)?;
        if let Some(b) = t.velocity_bits {
            self.int(&TURBULENCE_VELOCITY_BITS, &[], b as u64, g)?;
            // More bits than this could overflow a cell's i32 sum.
            let safe = crate::sim::stages::vortices::safe_vel_bits(grid, t);
            if b > safe {
                return Err(self.err(
                    TURBULENCE_VELOCITY_BITS.key,
                    format!(
                        "{b} is more than the largest safe value, {safe}, for this capacity, max_magnitude and radius"
                    ),
                ));
            }
        }
        Ok(())
    }

    fn check_render(&self, grid: &Grid) -> Result<()> {
        use spec::*;
        let Some(r) = &self.render else { return Ok(()) };
        let g = Some(grid);
        self.int(&RENDER_WIDTH, &[], r.width as u64, g)?;
        self.int(&RENDER_HEIGHT, &[], r.height as u64, g)?;
        self.vec3(&RENDER_CAMERA_POSITION, &[], r.camera_position, g)?;
        self.vec3(&RENDER_CAMERA_LOOK_AT, &[], r.camera_look_at, g)?;
        let view = Vec3::from_array(r.camera_look_at) - Vec3::from_array(r.camera_position);
        if view.length() < spec::MIN_LENGTH {
            return Err(self.err(
                RENDER_CAMERA_LOOK_AT.key,
                "equals camera_position: the camera looks nowhere (zero-length view direction)",
            ));
        }
        self.float(&RENDER_CAMERA_FOV, &[], r.camera_fov, g)?;
        self.vec3(&RENDER_LIGHT_DIRECTION, &[], r.light_direction, g)?;
        self.int(&RENDER_SHADOW_RESOLUTION, &[], r.shadow_resolution as u64, g)?;
        self.int(&RENDER_SHADOW_KERNEL, &[], r.shadow_kernel as u64, g)?;
        self.int(&RENDER_DEPTH_BITS, &[], r.depth_bits as u64, g)?;
        self.float(&RENDER_SHADOW_SMOOTHING, &[], r.shadow_smoothing, g)?;
        self.float(&RENDER_SHADOW_STRENGTH, &[], r.shadow_strength, g)?;
        self.float(&RENDER_OPACITY, &[], r.opacity, g)?;
        self.float(&RENDER_PARTICLE_SIZE, &[], r.particle_size, g)?;
        self.vec3(&RENDER_COLOR, &[], r.color, g)?;
        self.vec3(&RENDER_BACKGROUND, &[], r.background, g)
    }

    fn check_redistribute(&self, grid: &Grid) -> Result<()> {
        let r = &self.redistribute;
        self.float(&spec::REDISTRIBUTE_EPSILON, &[], r.epsilon, Some(grid))?;
        self.int(&spec::REDISTRIBUTE_TRIES, &[], r.tries as u64, Some(grid))
    }

    fn check_export(&self, grid: &Grid) -> Result<()> {
        let e = &self.export;
        if let Some(n) = e.vdb_cells {
            self.int(&spec::EXPORT_VDB_CELLS, &[], n as u64, Some(grid))?;
            let voxels = crate::volume::padded_voxels(&crate::volume::export_grid(self));
            if voxels > crate::volume::MAX_EXPORT_VOXELS {
                return Err(self.err(
                    spec::EXPORT_VDB_CELLS.key,
                    format!("{n}: {voxels} voxels in all for this domain, at most 2^25 voxels (whole 8³ blocks)"),
                ));
            }
        }
        self.float(&spec::EXPORT_VDB_DENSITY_SCALE, &[], e.vdb_density_scale, Some(grid))?;
        if e.vdb_color && !self.colored() {
            // A constant grid nobody asked a colour for: refused rather than
            // guessed, so an uncoloured scene never builds colour buffers.
            return Err(self.err(
                spec::EXPORT_VDB_COLOR.key,
                "true, but no [[emitter]] has a color: give an emitter color = [r, g, b] (each 0 to 1), or drop vdb_color",
            ));
        }
        Ok(())
    }

    fn check_targets(&mut self, grid: &Grid) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let room = (grid.origin, grid.max_corner());
        let n = self.targets.len();
        if self.int(&TARGET, &[], n as u64, g).is_err() {
            return Err(self.err(
                "target",
                format!(
                    "{n} targets: a scene needs {} [[target]] tables",
                    TARGET.range_msg(&self.ctx(g))
                ),
            ));
        }
        if self.targets[0].from_frame != 0 {
            return Err(self.err(TARGET_FROM_FRAME.at(&[0]), "the first target must start at frame 0"));
        }
        for i in 0..n {
            let t = self.targets[i].clone();
            let key = |k: &Key| k.at(&[i]);
            if i > 0 && t.from_frame <= self.targets[i - 1].from_frame {
                return Err(self.err(
                    key(&TARGET_FROM_FRAME),
                    "targets must be listed in increasing from_frame",
                ));
            }
            let shape = format!("{:?}", t.shape).to_lowercase();
            let needed = |k: &Key, v: Option<f32>| -> Result<()> {
                match v {
                    None => Err(self.err(key(k), format!("a {shape} target needs {}", k.name()))),
                    Some(x) => self.float(k, &[i], x, g),
                }
            };
            match t.shape {
                TargetShape::Sphere => needed(&TARGET_RADIUS, t.radius)?,
                TargetShape::Box => {
                    let s = t
                        .size
                        .ok_or_else(|| self.err(key(&TARGET_SIZE), "a box target needs size = [x, y, z]"))?;
                    self.vec3(&TARGET_SIZE, &[i], s, g)?;
                }
                TargetShape::Torus => {
                    needed(&TARGET_MAJOR_RADIUS, t.major_radius)?;
                    needed(&TARGET_MINOR_RADIUS, t.minor_radius)?;
                    if t.minor_radius >= t.major_radius {
                        return Err(self.err(key(&TARGET_MINOR_RADIUS), "must be smaller than major_radius"));
                    }
                }
                TargetShape::Capsule => {
                    needed(&TARGET_RADIUS, t.radius)?;
                    needed(&TARGET_HALF_LENGTH, t.half_length)?;
                }
                TargetShape::Mesh => {}
            }
            // A key of another shape is a mistake (a sphere has no size).
            let own: &[&Key] = match t.shape {
                TargetShape::Sphere => &[&TARGET_RADIUS],
                TargetShape::Box => &[&TARGET_SIZE],
                TargetShape::Torus => &[&TARGET_MAJOR_RADIUS, &TARGET_MINOR_RADIUS],
                TargetShape::Capsule => &[&TARGET_RADIUS, &TARGET_HALF_LENGTH],
                TargetShape::Mesh => &[&TARGET_MESH, &TARGET_MESH_KEYFRAME],
            };
            let given: [(&Key, bool); 7] = [
                (&TARGET_RADIUS, t.radius.is_some()),
                (&TARGET_SIZE, t.size.is_some()),
                (&TARGET_MAJOR_RADIUS, t.major_radius.is_some()),
                (&TARGET_MINOR_RADIUS, t.minor_radius.is_some()),
                (&TARGET_HALF_LENGTH, t.half_length.is_some()),
                (&TARGET_MESH, t.mesh.is_some()),
                (&TARGET_MESH_KEYFRAME, !t.mesh_keyframes.is_empty()),
            ];
            if let Some((k, _)) = given.iter().find(|(k, g)| *g && !own.iter().any(|o| o.key == k.key)) {
                let names: Vec<&str> = own.iter().map(|o| o.name()).collect();
                return Err(self.err(
                    key(k),
                    format!(
                        "a {shape} target has no {}; its keys are {}",
                        k.name(),
                        names.join(", ")
                    ),
                ));
            }
            if t.shape == TargetShape::Mesh {
                let mut loaded = self.load_mesh(i)?;
                if t.strength_map
                    .as_ref()
                    .is_some_and(|m| m.kind == StrengthMapKind::VertexColor)
                {
                    loaded.reds = Some(self.load_reds(i, &loaded)?);
                }
                self.targets[i].loaded = Some(std::sync::Arc::new(loaded));
            }
            if t.keyframes.is_empty() {
                self.targets[i].keyframes.push(Keyframe::rest());
            }
            self.check_keyframes(i, grid, room)?;
            self.check_strength(i, grid)?;
        }
        Ok(())
    }

    /// Target `i`'s strength, its keyframes' strengths and its strength map.
    fn check_strength(&self, i: usize, grid: &Grid) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let t = &self.targets[i];
        self.float(&TARGET_STRENGTH, &[i], t.strength, g)?;
        for (j, kf) in t.keyframes.iter().enumerate() {
            self.float(&KEYFRAME_STRENGTH, &[i, j], kf.strength, g)?;
        }
        let Some(m) = &t.strength_map else { return Ok(()) };
        let key = |k: &Key| k.at(&[i]);
        let two_values = |values: &Vec<f32>, what: &str| -> Result<()> {
            if values.len() != 2 {
                return Err(self.err(key(&STRENGTH_MAP_VALUES), format!("{} numbers: {what}", values.len())));
            }
            if let Some(v) = values.iter().find(|v| !(0.0..=MAX_STRENGTH as f32).contains(*v)) {
                return Err(self.err(
                    key(&STRENGTH_MAP_VALUES),
                    format!("{v} is out of range: each value 0 to {MAX_STRENGTH}"),
                ));
            }
            Ok(())
        };
        match m.kind {
            StrengthMapKind::VertexColor => {
                if t.shape != TargetShape::Mesh {
                    return Err(self.err(
                        key(&STRENGTH_MAP_KIND),
                        format!(
                            "a {} target has no vertex colours: kind = \"vertex_color\" needs a mesh target \
                             whose OBJ has v x y z r g b lines (use kind = \"ramp\" here)",
                            format!("{:?}", t.shape).to_lowercase()
                        ),
                    ));
                }
                let ramp = [
                    (&STRENGTH_MAP_AXIS, m.axis.is_some()),
                    (&STRENGTH_MAP_FROM, m.from.is_some()),
                    (&STRENGTH_MAP_TO, m.to.is_some()),
                ];
                if let Some((k, _)) = ramp.iter().find(|(_, given)| *given) {
                    return Err(self.err(
                        key(k),
                        format!(
                            "a vertex_color strength map has no {}: its keys are kind and values (the ramp's keys are axis, from, to)",
                            k.name()
                        ),
                    ));
                }
                if let Some(values) = &m.values {
                    two_values(values, "a vertex_color map takes two, [value at red 0, value at red 1]")?;
                }
            }
            StrengthMapKind::Ramp => {
                let need = |k: &Key| self.err(key(k), format!("a ramp strength map needs {}", k.name()));
                let axis = m.axis.ok_or_else(|| need(&STRENGTH_MAP_AXIS))?;
                self.vec3(&STRENGTH_MAP_AXIS, &[i], axis, g)?;
                let from = m.from.ok_or_else(|| need(&STRENGTH_MAP_FROM))?;
                self.float(&STRENGTH_MAP_FROM, &[i], from, g)?;
                let to = m.to.ok_or_else(|| need(&STRENGTH_MAP_TO))?;
                self.float(&STRENGTH_MAP_TO, &[i], to, g)?;
                // 1 / (to − from) must be a finite number.
                let inv = 1.0 / (to - from);
                if !inv.is_finite() || inv == 0.0 {
                    return Err(self.err(
                        key(&STRENGTH_MAP_TO),
                        format!("{to} equals from ({from}) or is too close to it: the ramp needs a length (to − from non-zero, and finite)"),
                    ));
                }
                let values = m.values.as_ref().ok_or_else(|| need(&STRENGTH_MAP_VALUES))?;
                two_values(values, "a ramp takes two, [value at from, value at to]")?;
            }
        }
        Ok(())
    }

    /// The `[[force]]` tables: the keys of each kind, its region, its keyframes.
    fn check_forces(&self, grid: &Grid) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let n = self.forces.len();
        if n > MAX_FORCES {
            return Err(self.err(
                "force",
                format!("{n} forces: a scene takes 0 to {MAX_FORCES} [[force]] tables"),
            ));
        }
        for (i, f) in self.forces.iter().enumerate() {
            let key = |k: &Key| k.at(&[i]);
            let kind = f.kind.name();
            let need = |k: &Key| self.err(key(k), format!("a {kind} force needs {}", k.name()));
            match f.kind {
                ForceKind::Wind => {
                    let v = f.velocity.ok_or_else(|| need(&FORCE_VELOCITY))?;
                    self.vec3(&FORCE_VELOCITY, &[i], v, g)?;
                    if let Some(d) = f.drag {
                        self.float(&FORCE_DRAG, &[i], d, g)?;
                    }
                }
                ForceKind::Buoyancy => {
                    let a = f.acceleration.ok_or_else(|| need(&FORCE_ACCELERATION))?;
                    self.vec3(&FORCE_ACCELERATION, &[i], a, g)?;
                }
                ForceKind::CurlNoise => {
                    // The defaults too: `scale`'s lower bound is in cells of this grid.
                    self.float(&FORCE_AMPLITUDE, &[i], f.amplitude_or_default(), g)?;
                    self.float(&FORCE_SCALE, &[i], f.scale_or_default(), g)?;
                    self.float(&FORCE_SPEED, &[i], f.speed_or_default(), g)?;
                    let slices = self.frames as f64 * self.dt as f64 * f.speed_or_default() as f64;
                    if slices >= MAX_NOISE_SLICES {
                        return Err(self.err(
                            key(&FORCE_SPEED),
                            format!("{}: frames · dt · speed = {slices}, below 2^24 (the noise's pattern index is exact in f32 only that far)", f.speed_or_default()),
                        ));
                    }
                }
            }
            // A key of another kind is a mistake (wind has no amplitude).
            let own: &[&Key] = match f.kind {
                ForceKind::Wind => &[&FORCE_VELOCITY, &FORCE_DRAG],
                ForceKind::Buoyancy => &[&FORCE_ACCELERATION],
                ForceKind::CurlNoise => &[&FORCE_AMPLITUDE, &FORCE_SCALE, &FORCE_SPEED],
            };
            let given: [(&Key, bool); 6] = [
                (&FORCE_VELOCITY, f.velocity.is_some()),
                (&FORCE_DRAG, f.drag.is_some()),
                (&FORCE_ACCELERATION, f.acceleration.is_some()),
                (&FORCE_AMPLITUDE, f.amplitude.is_some()),
                (&FORCE_SCALE, f.scale.is_some()),
                (&FORCE_SPEED, f.speed.is_some()),
            ];
            if let Some((k, _)) = given.iter().find(|(k, g)| *g && !own.iter().any(|o| o.key == k.key)) {
                let names: Vec<&str> = own.iter().map(|o| o.name()).collect();
                return Err(self.err(
                    key(k),
                    format!("a {kind} force has no {}; its keys are {}", k.name(), names.join(", ")),
                ));
            }
            if let Some(r) = &f.region {
                self.vec3(&REGION_CENTER, &[i], r.center, g)?;
                match r.shape {
                    RegionShape::Box => {
                        let s = r
                            .size
                            .ok_or_else(|| self.err(key(&REGION_SIZE), "a box region needs size = [x, y, z]"))?;
                        self.vec3(&REGION_SIZE, &[i], s, g)?;
                        if r.radius.is_some() {
                            return Err(self.err(key(&REGION_RADIUS), "a box region takes size, not radius"));
                        }
                    }
                    RegionShape::Sphere => {
                        let rad = r
                            .radius
                            .ok_or_else(|| self.err(key(&REGION_RADIUS), "a sphere region needs radius"))?;
                        self.float(&REGION_RADIUS, &[i], rad, g)?;
                        if r.size.is_some() {
                            return Err(self.err(key(&REGION_SIZE), "a sphere region takes radius, not size"));
                        }
                    }
                }
                self.float(&REGION_FALLOFF, &[i], r.falloff, g)?;
            }
            for (j, kf) in f.keyframes.iter().enumerate() {
                if j > 0 && kf.frame <= f.keyframes[j - 1].frame {
                    return Err(self.err(
                        FORCE_KEYFRAME_FRAME.at(&[i, j]),
                        "keyframes must be in increasing frame order",
                    ));
                }
                self.float(&FORCE_KEYFRAME_STRENGTH, &[i, j], kf.strength, g)?;
            }
        }
        Ok(())
    }

    /// The `[[collider]]` tables: shape keys as a target's, keyframes, slip;
    /// then what a collider may not do: fill an emitter, cover a whole
    /// target or the whole domain.
    fn check_colliders(&mut self, grid: &Grid) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let n = self.colliders.len();
        if n > MAX_COLLIDERS {
            return Err(self.err(
                "collider",
                format!("{n} colliders: a scene takes 0 to {MAX_COLLIDERS} [[collider]] tables"),
            ));
        }
        for i in 0..n {
            let c = self.colliders[i].clone();
            let key = |k: &Key| k.at(&[i]);
            let shape = format!("{:?}", c.shape).to_lowercase();
            let needed = |k: &Key, v: Option<f32>| -> Result<()> {
                match v {
                    None => Err(self.err(key(k), format!("a {shape} collider needs {}", k.name()))),
                    Some(x) => self.float(k, &[i], x, g),
                }
            };
            match c.shape {
                TargetShape::Sphere => needed(&COLLIDER_RADIUS, c.radius)?,
                TargetShape::Box => {
                    let s = c
                        .size
                        .ok_or_else(|| self.err(key(&COLLIDER_SIZE), "a box collider needs size = [x, y, z]"))?;
                    self.vec3(&COLLIDER_SIZE, &[i], s, g)?;
                }
                TargetShape::Torus => {
                    needed(&COLLIDER_MAJOR_RADIUS, c.major_radius)?;
                    needed(&COLLIDER_MINOR_RADIUS, c.minor_radius)?;
                    if c.minor_radius >= c.major_radius {
                        return Err(self.err(key(&COLLIDER_MINOR_RADIUS), "must be smaller than major_radius"));
                    }
                }
                TargetShape::Capsule => {
                    needed(&COLLIDER_RADIUS, c.radius)?;
                    needed(&COLLIDER_HALF_LENGTH, c.half_length)?;
                }
                TargetShape::Mesh => self.check_mesh_collider(i)?,
            }
            let own: &[&Key] = match c.shape {
                TargetShape::Sphere => &[&COLLIDER_RADIUS],
                TargetShape::Box => &[&COLLIDER_SIZE],
                TargetShape::Torus => &[&COLLIDER_MAJOR_RADIUS, &COLLIDER_MINOR_RADIUS],
                TargetShape::Capsule => &[&COLLIDER_RADIUS, &COLLIDER_HALF_LENGTH],
                TargetShape::Mesh => &[&COLLIDER_MESH, &COLLIDER_MESH_KEYFRAME, &COLLIDER_SDF_CELLS],
            };
            let given: [(&Key, bool); 8] = [
                (&COLLIDER_RADIUS, c.radius.is_some()),
                (&COLLIDER_SIZE, c.size.is_some()),
                (&COLLIDER_MAJOR_RADIUS, c.major_radius.is_some()),
                (&COLLIDER_MINOR_RADIUS, c.minor_radius.is_some()),
                (&COLLIDER_HALF_LENGTH, c.half_length.is_some()),
                (&COLLIDER_MESH, c.mesh.is_some()),
                (&COLLIDER_MESH_KEYFRAME, !c.mesh_keyframes.is_empty()),
                (&COLLIDER_SDF_CELLS, c.sdf_cells.is_some()),
            ];
            if let Some((k, _)) = given.iter().find(|(k, g)| *g && !own.iter().any(|o| o.key == k.key)) {
                let names: Vec<&str> = own.iter().map(|o| o.name()).collect();
                return Err(self.err(
                    key(k),
                    format!(
                        "a {shape} collider has no {}; its keys are {}",
                        k.name(),
                        names.join(", ")
                    ),
                ));
            }
            if c.keyframes.is_empty() {
                self.colliders[i].keyframes.push(ColliderKeyframe::rest());
            }
            for (j, kf) in self.colliders[i].keyframes.iter().enumerate() {
                if j > 0 && kf.frame <= self.colliders[i].keyframes[j - 1].frame {
                    return Err(self.err(
                        COLLIDER_KEYFRAME_FRAME.at(&[i, j]),
                        "keyframes must be in increasing frame order",
                    ));
                }
                self.vec3(&COLLIDER_KEYFRAME_POSITION, &[i, j], kf.position, g)?;
                self.vec3(&COLLIDER_KEYFRAME_ROTATION, &[i, j], kf.rotation, g)?;
                self.float(&COLLIDER_KEYFRAME_SCALE, &[i, j], kf.scale, g)?;
            }
        }
        self.check_lattices(grid.cell)?;
        if n > 0 {
            self.check_collider_coverage(grid)?;
        }
        Ok(())
    }

    /// Mesh collider `i`: its mesh and vertex keyframes loaded, an inside,
    /// its lattice resolution.
    fn check_mesh_collider(&mut self, i: usize) -> Result<()> {
        use spec::*;
        let c = &self.colliders[i];
        let Some(rel) = &c.mesh else {
            return Err(self.err(
                COLLIDER_MESH.at(&[i]),
                "a mesh collider needs mesh = \"file.obj\" (relative to the scene file)",
            ));
        };
        let loaded = self.load_keyed(
            rel,
            &c.mesh_keyframes,
            [
                &COLLIDER_MESH,
                &COLLIDER_MESH_KEYFRAME_FRAME,
                &COLLIDER_MESH_KEYFRAME_FILE,
            ],
            i,
        )?;
        if let Some(why) = self.no_inside(&loaded, &c.mesh_keyframes) {
            let key = match c.mesh_keyframes.is_empty() {
                true => COLLIDER_MESH.at(&[i]),
                false => COLLIDER_MESH_KEYFRAME.at(&[i]),
            };
            return Err(self.err(
                key,
                format!("{why}; a collider needs an inside to keep the smoke out: close it"),
            ));
        }
        self.int(&COLLIDER_SDF_CELLS, &[i], c.sdf_cells_or_default() as u64, None)?;
        self.colliders[i].loaded = Some(std::sync::Arc::new(crate::mesh::target::SolidMesh::new(loaded)));
        Ok(())
    }

    /// Every mesh collider's lattice together fits one storage binding of
    /// the portable size (the kernels read them from one buffer).
    fn check_lattices(&self, cell: f32) -> Result<()> {
        let mut total = 0u64;
        for (i, c) in self.colliders.iter().enumerate() {
            let Some(l) = crate::sim::stages::colliders::Lattice::of(c, cell) else {
                continue;
            };
            total += l.nodes() as u64 * 16;
            if total > crate::sim::stages::colliders::MAX_LATTICE_BYTES {
                return Err(self.err(
                    spec::COLLIDER_SDF_CELLS.at(&[i]),
                    format!(
                        "the mesh colliders' signed-distance lattices up to collider[{i}] take {} MiB ({} x {} x {} nodes here, 16 bytes each); together they may take at most {} MiB: lower sdf_cells",
                        total >> 20,
                        l.dims.x,
                        l.dims.y,
                        l.dims.z,
                        crate::sim::stages::colliders::MAX_LATTICE_BYTES >> 20
                    ),
                ));
            }
        }
        Ok(())
    }

    /// A collider may not fill the whole domain, an emitter (at its first
    /// frame) or a target (at its first frame): each is sampled on a
    /// 12 × 12 × 12 lattice of points, and all of them inside the colliders
    /// is an error naming the first collider that covers any.
    fn check_collider_coverage(&self, grid: &Grid) -> Result<()> {
        const N: usize = 12;
        let lattice = |lo: Vec3, hi: Vec3| {
            (0..N * N * N).map(move |k| {
                let (x, y, z) = (k % N, (k / N) % N, k / (N * N));
                let t = (Vec3::new(x as f32, y as f32, z as f32) + 0.5) / N as f32;
                lo + (hi - lo) * t
            })
        };
        // Every point inside some collider: the first one that holds any.
        let covered = |frame: u32, pts: &[Vec3]| -> Option<usize> {
            if pts.is_empty() {
                return None;
            }
            let fields: Vec<_> = self.colliders.iter().map(|c| c.field(frame)).collect();
            let mut first = usize::MAX;
            for &p in pts {
                first = first.min(fields.iter().position(|f| f.sdf(p) < 0.0)?);
            }
            Some(first)
        };
        let dom: Vec<Vec3> = lattice(grid.origin, grid.max_corner()).collect();
        for f in [0, self.frames - 1] {
            if let Some(c) = covered(f, &dom) {
                return Err(self.err(
                    format!("collider[{c}]"),
                    format!("at frame {f} the colliders fill the whole domain: there is nowhere for the smoke to be"),
                ));
            }
        }
        for (k, e) in self.emitters.iter().enumerate() {
            let c = Vec3::from_array(e.center.unwrap_or([0.0; 3]));
            let pts: Vec<Vec3> = if let Some(m) = e.loaded.as_ref() {
                // A mesh emitter: its vertices where it starts (up to 4096 of them).
                let pose = e.pose(e.start_frame);
                let step = m.mesh.positions.len().div_ceil(4096).max(1);
                m.mesh
                    .positions
                    .iter()
                    .step_by(step)
                    .map(|&p| pose.to_world(p))
                    .collect()
            } else if e.shape == EmitterShape::Box {
                let h = Vec3::from_array(e.size.unwrap_or([1.0; 3])) * 0.5;
                lattice(c - h, c + h).collect()
            } else if e.shape == EmitterShape::Sphere {
                let r = e.radius.unwrap_or(1.0);
                lattice(c - r, c + r).filter(|p| (*p - c).length() < r).collect()
            } else {
                Vec::new()
            };
            if let Some(ci) = covered(e.start_frame, &pts) {
                return Err(self.err(
                    format!("collider[{ci}]"),
                    format!(
                        "fills emitter[{k}] at its start_frame {}: its markers would all be emitted inside a collider",
                        e.start_frame
                    ),
                ));
            }
        }
        for (k, t) in self.targets.iter().enumerate() {
            if t.shape == TargetShape::Mesh {
                continue;
            }
            let pose = t.pose(t.from_frame);
            let (lo, hi) = world_box(t.local_box(), &pose);
            let shape = t.shape();
            let pts: Vec<Vec3> = lattice(lo, hi).filter(|p| shape.sdf(pose.to_local(*p)) < 0.0).collect();
            if let Some(ci) = covered(t.from_frame, &pts) {
                return Err(self.err(
                    format!("collider[{ci}]"),
                    format!(
                        "covers the whole of target[{k}] at frame {}: no target particle could be sampled",
                        t.from_frame
                    ),
                ));
            }
        }
        Ok(())
    }

    /// How much of each analytic target a collider covers at the target's
    /// first frame (the fraction of lattice points inside the target that
    /// are inside a collider): `wisp plan` warns above a quarter.
    pub fn collider_cover(&self) -> Vec<(usize, f32)> {
        const N: usize = 12;
        let mut out = Vec::new();
        if self.colliders.is_empty() {
            return out;
        }
        for (k, t) in self.targets.iter().enumerate() {
            if t.shape == TargetShape::Mesh {
                continue;
            }
            let pose = t.pose(t.from_frame);
            let (lo, hi) = world_box(t.local_box(), &pose);
            let shape = t.shape();
            let (mut all, mut hit) = (0usize, 0usize);
            let fields: Vec<_> = self.colliders.iter().map(|c| c.field(t.from_frame)).collect();
            for i in 0..N * N * N {
                let (x, y, z) = (i % N, (i / N) % N, i / (N * N));
                let p = lo + (hi - lo) * ((Vec3::new(x as f32, y as f32, z as f32) + 0.5) / N as f32);
                if shape.sdf(pose.to_local(p)) < 0.0 {
                    all += 1;
                    hit += fields.iter().any(|f| f.sdf(p) < 0.0) as usize;
                }
            }
            if all > 0 {
                out.push((k, hit as f32 / all as f32));
            }
        }
        out
    }

    /// Target `i`'s keyframes, and its posed box at every frame it is active.
    fn check_keyframes(&self, i: usize, grid: &Grid, room: (Vec3, Vec3)) -> Result<()> {
        use spec::*;
        let g = Some(grid);
        let t = &self.targets[i];
        let local = t.local_box();
        for (j, kf) in t.keyframes.iter().enumerate() {
            let kk = |k: &Key| k.at(&[i, j]);
            if j > 0 && kf.frame <= t.keyframes[j - 1].frame {
                return Err(self.err(kk(&KEYFRAME_FRAME), "keyframes must be in increasing frame order"));
            }
            self.vec3(&KEYFRAME_POSITION, &[i, j], kf.position, g)?;
            self.vec3(&KEYFRAME_ROTATION, &[i, j], kf.rotation, g)?;
            self.float(&KEYFRAME_SCALE, &[i, j], kf.scale, g)?;
            // The posed shape's bounding box must lie in the domain.
            let (wlo, whi) = world_box(local, &kf.pose());
            if !inside((wlo, whi), room) {
                return Err(self.err(
                    kk(&KEYFRAME_POSITION),
                    format!(
                        "the target reaches outside the domain (domain.min .. domain.max: {} .. {}; its box is {wlo} .. {whi})",
                        room.0, room.1
                    ),
                ));
            }
            let h = (local.1 - local.0) * 0.5 * kf.scale;
            if h.min_element() * 2.0 < grid.cell {
                let k = if kf.scale < 1.0 {
                    kk(&KEYFRAME_SCALE)
                } else {
                    match t.shape {
                        TargetShape::Box => TARGET_SIZE.at(&[i]),
                        TargetShape::Sphere | TargetShape::Capsule => TARGET_RADIUS.at(&[i]),
                        TargetShape::Torus => TARGET_MINOR_RADIUS.at(&[i]),
                        TargetShape::Mesh => TARGET_MESH.at(&[i]),
                    }
                };
                return Err(self.err(
                    k,
                    format!(
                        "the target is thinner than one grid cell ({} units): it has no inside to sample",
                        grid.cell
                    ),
                ));
            }
        }
        // Between keyframes a turning shape can reach further than at either
        // end: check every frame the target is active.
        let end = self
            .targets
            .get(i + 1)
            .map(|n| n.from_frame)
            .unwrap_or(self.frames)
            .min(self.frames);
        for f in t.from_frame..end {
            let (wlo, whi) = world_box(local, &t.pose(f));
            if !inside((wlo, whi), room) {
                return Err(self.err(
                    TARGET_KEYFRAME.at(&[i]),
                    format!(
                        "at frame {f}, between keyframes, the target reaches outside the domain (domain.min .. domain.max: {} .. {}; its box is {wlo} .. {whi}); leave room or add a keyframe",
                        room.0, room.1
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The vertex reds of target `i`'s rest mesh for its `vertex_color` map;
    /// errors name the map's kind (a mesh without colours) or the mesh key.
    fn load_reds(&self, i: usize, loaded: &crate::mesh::target::TargetMesh) -> Result<Vec<f32>> {
        use spec::*;
        let path = &loaded.mesh.path;
        match crate::mesh::read_obj_reds(path) {
            Ok(Some(reds)) => Ok(reds),
            Ok(None) => Err(self.err(
                STRENGTH_MAP_KIND.at(&[i]),
                format!(
                    "{} has no vertex colours: kind = \"vertex_color\" reads the red of v x y z r g b lines",
                    path.display()
                ),
            )),
            Err(e) => Err(self.err(TARGET_MESH.at(&[i]), e.to_string())),
        }
    }

    /// Load target `i`'s mesh and keyframes; errors name the key and the file.
    fn load_mesh(&self, i: usize) -> Result<crate::mesh::target::TargetMesh> {
        use spec::*;
        let t = &self.targets[i];
        let Some(rel) = &t.mesh else {
            return Err(self.err(
                TARGET_MESH.at(&[i]),
                "a mesh target needs mesh = \"file.obj\" (relative to the scene file)",
            ));
        };
        self.load_keyed(
            rel,
            &t.mesh_keyframes,
            [&TARGET_MESH, &MESH_KEYFRAME_FRAME, &MESH_KEYFRAME_FILE],
            i,
        )
    }

    /// Why a mesh (or one of its vertex keyframes `kfs`) has no inside, if
    /// it has none: its generalized winding number is below ½ everywhere in its box.
    pub(super) fn no_inside(&self, m: &crate::mesh::target::TargetMesh, kfs: &[super::MeshKeyframe]) -> Option<String> {
        let slot = crate::sim::stages::emit::without_inside(m)?;
        let r = &m.mesh.report;
        let which = match slot {
            0 => "the mesh".to_string(),
            k => format!("mesh keyframe {} ({})", k - 1, self.resolve(&kfs[k - 1].file).display()),
        };
        Some(format!(
            "{which} is not closed enough to have an inside: its generalized winding number is below 1/2 \
             everywhere in its box ({} boundary edges in {} hole(s))",
            r.boundary_edges, r.holes
        ))
    }

    /// A mesh and its vertex keyframes (a target's, an emitter's or a
    /// collider's: `keys` are its mesh, keyframe frame and keyframe file keys),
    /// an error naming the keyframe whose file failed, else the mesh key.
    pub(super) fn load_keyed(
        &self,
        rel: &Path,
        kfs: &[super::MeshKeyframe],
        [mesh_key, frame_key, file_key]: [&Key; 3],
        i: usize,
    ) -> Result<crate::mesh::target::TargetMesh> {
        let mut keys = Vec::new();
        for (j, k) in kfs.iter().enumerate() {
            if j > 0 && k.frame <= kfs[j - 1].frame {
                return Err(self.err(
                    frame_key.at(&[i, j]),
                    "mesh keyframes must be in increasing frame order",
                ));
            }
            keys.push((k.frame, self.resolve(&k.file)));
        }
        let as_scene = |k: String, e: WispError| match e {
            WispError::Io { path, source } => self.err(k, format!("cannot read {}: {source}", path.display())),
            other => self.err(k, other.to_string()),
        };
        let path = self.resolve(rel);
        crate::mesh::target::TargetMesh::load(&path, &keys).map_err(|e| {
            let bad = match &e {
                WispError::Io { path: p, .. } | WispError::Mesh { file: p, .. } => {
                    keys.iter().position(|(_, k)| k == p)
                }
                _ => None,
            };
            match bad {
                Some(j) => as_scene(file_key.at(&[i, j]), e),
                None => as_scene(mesh_key.at(&[i]), e),
            }
        })
    }
}
