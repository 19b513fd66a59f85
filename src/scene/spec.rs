//! The key table: every scene key once, with its default, what is valid and
//! what it means. The serde defaults (`mod.rs`), the checks and their
//! messages (`check.rs`) and the key tables of `docs/scene-format.md` all come
//! from here; a test holds the docs to this table, row for row.

use super::Scene;
use crate::grid::Grid;
use glam::Vec3;

/// A number a range ends at.
#[derive(Clone, Copy, Debug)]
pub enum Bound {
    /// A fixed number.
    Num(f64),
    /// 2^k (the docs show both forms).
    Pow2(u32),
    /// k grid cells.
    Cells(f32),
    /// k whole cells: the value is used as round(v / cell), so it is accepted
    /// up to k + ½ cells.
    WholeCells(u32),
    /// k times the domain's longest extent.
    Extent(f32),
    /// Computed from other keys.
    Derived(&'static Derived),
}

/// A bound computed from other keys (checked before the key that uses it).
#[derive(Debug)]
pub struct Derived {
    /// How the docs write it.
    pub text: &'static str,
    /// The keys it comes from, in their table; an empty range is reported on the first.
    pub from: &'static [&'static str],
    /// Its value in a scene.
    pub eval: fn(&Ctx) -> f32,
}

/// The lower end of a range.
#[derive(Clone, Copy, Debug)]
pub enum Lo {
    /// No lower end.
    Free,
    /// At least the bound (inclusive).
    AtLeast(Bound),
    /// Greater than the bound (exclusive).
    Above(Bound),
}

/// Integer forms a range may also require.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// Any value in the range.
    Any,
    /// A power of two.
    PowerOfTwo,
    /// An odd number.
    Odd,
}

/// What a key's value may be.
#[derive(Clone, Copy, Debug)]
pub enum Valid {
    /// Described in words only (strings, booleans, choices, tables, rules
    /// checked by their own code with the text saying what they are).
    Text(&'static str),
    /// A finite number in a range; for a vector, every component.
    Range {
        /// The lower end.
        lo: Lo,
        /// The upper end (inclusive); `None`: none.
        hi: Option<Bound>,
        /// The integer form also required.
        form: Form,
    },
    /// A point: finite, within k × the longest extent of the domain's centre.
    Near(f32),
    /// A direction: finite, of length at least 10⁻⁶ and finite.
    Direction,
}

/// A key's default.
#[derive(Clone, Copy, Debug)]
pub enum Def {
    /// None: the key must be given.
    Required,
    /// An integer.
    Int(u64),
    /// A float.
    Float(f32),
    /// A float the docs write another way (`1/30`).
    FloatShown(f32, &'static str),
    /// A vector.
    Vec3([f32; 3]),
    /// A boolean.
    Bool(bool),
    /// A string or a choice's name.
    Word(&'static str),
    /// Said in words (tables, optional keys: "none", "all defaults").
    Text(&'static str),
}

/// One key of a scene file.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted, with `[]` for each array of tables: `target[].keyframe[].scale`.
    pub key: &'static str,
    /// The docs' type column.
    pub ty: &'static str,
    /// Its default, or [`Def::Required`].
    pub default: Def,
    /// When the key applies ("box: *required*; sphere: not allowed").
    pub when: &'static str,
    /// What its value may be (checked by [`Key::refuse`]).
    pub valid: Valid,
    /// Conditions beyond the range, each checked by its own code (docs text,
    /// with its leading separator).
    pub also: &'static str,
    /// Appended to the range ("pixels", "(seconds per frame)").
    pub unit: &'static str,
    /// For a vector: what a component is called in messages ("extent").
    pub part: &'static str,
    /// The docs' meaning column.
    pub doc: &'static str,
}

const K: Key = Key {
    key: "",
    ty: "",
    default: Def::Required,
    when: "",
    valid: Valid::Text(""),
    also: "",
    unit: "",
    part: "component",
    doc: "",
};

const fn range(lo: Lo, hi: Bound) -> Valid {
    Valid::Range {
        lo,
        hi: Some(hi),
        form: Form::Any,
    }
}
const fn from_to(lo: f64, hi: f64) -> Valid {
    range(Lo::AtLeast(Bound::Num(lo)), Bound::Num(hi))
}
const fn above_to(lo: f64, hi: f64) -> Valid {
    range(Lo::Above(Bound::Num(lo)), Bound::Num(hi))
}
const POSITIVE: Valid = Valid::Range {
    lo: Lo::Above(Bound::Num(0.0)),
    hi: None,
    form: Form::Any,
};
const FINITE: Valid = Valid::Range {
    lo: Lo::Free,
    hi: None,
    form: Form::Any,
};
const UNIT: Valid = from_to(0.0, 1.0);

impl Key {
    /// The default as an integer (panics, at compile time where used in a
    /// const, when it is not one).
    pub const fn int(&self) -> u64 {
        match self.default {
            Def::Int(v) => v,
            _ => panic!("not an integer default"),
        }
    }
    /// The integer default as a u32 (panics when it does not fit).
    pub const fn u32(&self) -> u32 {
        let v = self.int();
        assert!(v <= u32::MAX as u64);
        v as u32
    }
    /// The default as a float (panics when it is not one).
    pub const fn float(&self) -> f32 {
        match self.default {
            Def::Float(v) | Def::FloatShown(v, _) => v,
            _ => panic!("not a float default"),
        }
    }
    /// The default as a vector (panics when it is not one).
    pub const fn vec3(&self) -> [f32; 3] {
        match self.default {
            Def::Vec3(v) => v,
            _ => panic!("not a vector default"),
        }
    }
    /// The default as a boolean (panics when it is not one).
    pub const fn bool(&self) -> bool {
        match self.default {
            Def::Bool(v) => v,
            _ => panic!("not a boolean default"),
        }
    }

    /// The key with its array indices filled in, in order:
    /// `target[].keyframe[].scale` at `[2, 0]` is `target[2].keyframe[0].scale`.
    pub fn at(&self, idx: &[usize]) -> String {
        fill(self.key, idx)
    }

    /// The last part of the key, as it is written in its table.
    pub fn name(&self) -> &'static str {
        self.key.rsplit('.').next().unwrap_or(self.key)
    }
}

fn fill(key: &str, idx: &[usize]) -> String {
    let mut out = String::new();
    let mut it = idx.iter();
    let mut parts = key.split("[]").peekable();
    while let Some(p) = parts.next() {
        out.push_str(p);
        if parts.peek().is_some() {
            match it.next() {
                Some(i) => out.push_str(&format!("[{i}]")),
                None => out.push_str("[]"),
            }
        }
    }
    out
}

/// What bounds are measured against: the scene (for derived bounds) and its
/// grid (cells, extents; absent while the domain itself is being checked).
pub struct Ctx<'a> {
    /// The scene being checked.
    pub scene: &'a Scene,
    /// Its domain's grid, once the domain has passed its checks.
    pub grid: Option<Grid>,
}

impl Ctx<'_> {
    /// The grid's cell size (NaN without a grid).
    pub fn cell(&self) -> f32 {
        self.grid.map_or(f32::NAN, |g| g.cell)
    }
    /// The domain grid's longest extent.
    pub fn extent(&self) -> f32 {
        self.grid
            .map_or(f32::NAN, |g| (g.max_corner() - g.origin).max_element())
    }
    /// The domain grid's centre (NaN without a grid).
    pub fn centre(&self) -> Vec3 {
        self.grid.map_or(Vec3::NAN, |g| (g.origin + g.max_corner()) * 0.5)
    }
}

impl Bound {
    /// The bound as a float, computed in f32 as the checks always have been.
    pub fn value(&self, cx: &Ctx) -> f32 {
        match *self {
            Bound::Num(x) => x as f32,
            Bound::Pow2(k) => (1u64 << k) as f32,
            Bound::Cells(k) => cx.cell() * k,
            Bound::WholeCells(k) => cx.cell() * k as f32,
            Bound::Extent(k) => cx.extent() * k,
            Bound::Derived(d) => (d.eval)(cx),
        }
    }

    /// Integer keys' bounds are fixed numbers.
    fn int(&self) -> u64 {
        match *self {
            Bound::Num(x) => x as u64,
            Bound::Pow2(k) => 1u64 << k,
            _ => unreachable!("integer keys have fixed bounds"),
        }
    }

    fn measured(&self) -> bool {
        !matches!(self, Bound::Num(_) | Bound::Pow2(_) | Bound::WholeCells(_))
    }

    /// How the docs write it.
    fn doc(&self) -> String {
        match *self {
            Bound::Num(x) => num(x),
            Bound::Pow2(k) => format!("{} (2{})", 1u64 << k, superscript(k)),
            Bound::Cells(0.5) => "half a cell".into(),
            Bound::Cells(1.0) => "one cell".into(),
            Bound::Cells(k) => format!("{k} cells"),
            Bound::WholeCells(k) => format!("{k} cells after rounding to whole cells"),
            Bound::Extent(1.0) => "the longest extent".into(),
            Bound::Extent(0.5) => "half the longest extent".into(),
            Bound::Extent(k) => format!("{k} × the longest extent"),
            Bound::Derived(d) => d.text.into(),
        }
    }

    /// How a message writes it: the number in this scene.
    fn msg(&self, cx: &Ctx, int: bool) -> String {
        match *self {
            Bound::WholeCells(k) => format!("{k} cells ({} domain units)", self.value(cx)),
            _ if int => self.int().to_string(),
            _ => format!("{}", self.value(cx)),
        }
    }
}

/// A fixed bound as the docs write it: whole numbers without a point.
fn num(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{}", x as f32)
    }
}

fn superscript(k: u32) -> String {
    const D: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    k.to_string()
        .chars()
        .map(|c| D[c.to_digit(10).unwrap_or(0) as usize])
        .collect()
}

/// "lo to hi", "greater than lo, at most hi", ... from bounds already written.
fn range_words(lo: &Lo, hi: Option<&Bound>, form: Form, w: &dyn Fn(&Bound) -> String) -> String {
    let body = match (lo, hi) {
        (Lo::AtLeast(a), Some(b)) => format!("{} to {}", w(a), w(b)),
        (Lo::Above(Bound::Num(z)), None) if *z == 0.0 => "positive".into(),
        (Lo::Above(a), Some(b)) => format!("greater than {}, at most {}", w(a), w(b)),
        (Lo::Above(a), None) => format!("greater than {}", w(a)),
        (Lo::AtLeast(a), None) => format!("at least {}", w(a)),
        (Lo::Free, Some(b)) => format!("at most {}", w(b)),
        (Lo::Free, None) => "finite".into(),
    };
    match form {
        Form::Any => body,
        Form::PowerOfTwo => format!("a power of two from {}", body),
        Form::Odd => format!("an odd number from {}", body),
    }
}

/// A value to check: integers are compared exactly as integers, floats
/// exactly as the f32 they are.
#[derive(Clone, Copy, Debug)]
pub enum Value {
    /// An integer key's value.
    Int(u64),
    /// A float key's value.
    Float(f32),
    /// A vector key's value.
    Vec3([f32; 3]),
}

/// An empty range: the lower bound above the upper one.
pub struct Empty {
    /// The key that made it so (the first the bound is derived from).
    pub culprit: &'static str,
    /// What the range would have to be, naming the key it leaves empty.
    pub message: String,
}

/// Why [`Key::refuse`] refused a value.
pub enum Refusal {
    /// The value is out of its range: the message.
    Value(String),
    /// The range is empty because of another key.
    Empty(Empty),
}

impl Key {
    /// The range in this scene, for messages: "0.015625 to 1 (half a cell to
    /// half the longest extent)".
    pub fn range_msg(&self, cx: &Ctx) -> String {
        let Valid::Range { lo, hi, form } = &self.valid else {
            return self.valid_doc();
        };
        let int = self.ty.starts_with("integer") || self.ty.starts_with("array");
        let mut s = range_words(lo, hi.as_ref(), *form, &|b| b.msg(cx, int));
        if !self.unit.is_empty() {
            s.push(' ');
            s.push_str(self.unit);
        }
        let measured = match lo {
            Lo::AtLeast(b) | Lo::Above(b) => b.measured(),
            Lo::Free => false,
        } || hi.as_ref().is_some_and(Bound::measured);
        if measured {
            let doc = range_words(lo, hi.as_ref(), Form::Any, &|b| b.doc()).replace('`', "");
            s.push_str(&format!(" ({doc})"));
        }
        s
    }

    /// Check a value against the key's range (finiteness included). `key` is
    /// the key as reported (indices filled in).
    pub fn refuse(&self, v: Value, cx: &Ctx) -> Option<Refusal> {
        match self.valid {
            Valid::Text(_) => None,
            Valid::Near(k) => {
                let Value::Vec3(p) = v else {
                    unreachable!("a point is a vector")
                };
                let p = Vec3::from_array(p);
                let reach = cx.extent() * k;
                if !p.is_finite() {
                    return Some(Refusal::Value(format!("{p:?}: every component must be finite")));
                }
                let d = (p - cx.centre()).length();
                // p is finite, so d is a number (perhaps inf).
                (d > reach).then(|| {
                    Refusal::Value(format!(
                        "{p:?} is {d} from the domain's centre {}: at most {k} × the longest extent ({reach})",
                        cx.centre()
                    ))
                })
            }
            Valid::Direction => {
                let Value::Vec3(p) = v else {
                    unreachable!("a direction is a vector")
                };
                let l = Vec3::from_array(p).length();
                (!(l.is_finite() && l >= MIN_LENGTH)).then(|| {
                    Refusal::Value(format!(
                        "{p:?} must be a finite, non-zero direction (length {MIN_LENGTH:e} or more, and finite)"
                    ))
                })
            }
            Valid::Range { lo, hi, form } => {
                if let Some(e) = self.empty(&lo, hi.as_ref(), cx) {
                    return Some(Refusal::Empty(e));
                }
                let ok = match v {
                    Value::Int(x) => {
                        let lo_ok = match lo {
                            Lo::Free => true,
                            Lo::AtLeast(b) => x >= b.int(),
                            Lo::Above(b) => x > b.int(),
                        };
                        let form_ok = match form {
                            Form::Any => true,
                            Form::PowerOfTwo => x.is_power_of_two(),
                            Form::Odd => x % 2 == 1,
                        };
                        lo_ok && form_ok && hi.is_none_or(|b| x <= b.int())
                    }
                    Value::Float(x) => self.float_ok(x, &lo, hi.as_ref(), cx),
                    Value::Vec3(p) => p.iter().all(|&x| self.float_ok(x, &lo, hi.as_ref(), cx)),
                };
                (!ok).then(|| Refusal::Value(self.out_of_range(v, form, cx)))
            }
        }
    }

    fn float_ok(&self, x: f32, lo: &Lo, hi: Option<&Bound>, cx: &Ctx) -> bool {
        let lo_ok = match lo {
            Lo::Free => true,
            Lo::AtLeast(b) => x >= b.value(cx),
            Lo::Above(b) => x > b.value(cx),
        };
        let hi_ok = match hi {
            None => true,
            // round(x / cell) must be at most k.
            Some(Bound::WholeCells(k)) => x / cx.cell() <= *k as f32 + 0.5,
            Some(b) => x <= b.value(cx),
        };
        x.is_finite() && lo_ok && hi_ok
    }

    fn out_of_range(&self, v: Value, form: Form, cx: &Ctx) -> String {
        let range = self.range_msg(cx);
        let positive = range == "positive";
        match v {
            Value::Vec3(p) if !p.iter().all(|x| x.is_finite()) => {
                format!("{p:?}: every {} must be finite, and {range}", self.part)
            }
            Value::Vec3(p) if positive => format!("{p:?}: every {} must be positive", self.part),
            Value::Vec3(p) => format!("{p:?}: every {} must be {range}", self.part),
            Value::Float(x) if positive => format!("{x} must be positive"),
            Value::Float(x) => format!("{x} is out of range: {range}"),
            Value::Int(x) if form != Form::Any => format!("{x} is not allowed: {range}"),
            Value::Int(x) => format!("{x} is out of range: {range}"),
        }
    }

    /// A range that no value can meet, because of the keys it derives from.
    fn empty(&self, lo: &Lo, hi: Option<&Bound>, cx: &Ctx) -> Option<Empty> {
        let (Lo::AtLeast(a) | Lo::Above(a)) = lo else {
            return None;
        };
        let b = hi?;
        let culprit = [a, b].into_iter().find_map(|x| match x {
            Bound::Derived(d) => d.from.first().copied(),
            _ => None,
        })?;
        let (l, h) = (a.value(cx), b.value(cx));
        (l > h).then(|| Empty {
            culprit,
            message: format!(
                "leaves {} no valid value: it would have to be {}",
                self.key,
                self.range_msg(cx)
            ),
        })
    }

    /// The docs' default column.
    pub fn default_doc(&self) -> String {
        match self.default {
            Def::Required => "—".into(),
            Def::Int(v) => format!("`{v}`"),
            Def::Float(v) => format!("`{v:?}`"),
            Def::FloatShown(_, s) | Def::Text(s) => s.into(),
            Def::Vec3(v) => format!("`{v:?}`"),
            Def::Bool(v) => format!("`{v}`"),
            Def::Word(w) => format!("`\"{w}\"`"),
        }
    }

    /// The docs' valid column.
    pub fn valid_doc(&self) -> String {
        let mut parts: Vec<String> = Vec::new();
        if matches!(self.default, Def::Required) {
            parts.push("*required*".into());
        }
        if !self.when.is_empty() {
            parts.push(self.when.into());
        }
        let v = match self.valid {
            Valid::Text(t) => t.to_string(),
            Valid::Range { lo, hi, form } => {
                let mut s = range_words(&lo, hi.as_ref(), form, &|b| b.doc());
                if !self.unit.is_empty() {
                    s.push(' ');
                    s.push_str(self.unit);
                }
                if self.ty.starts_with('`') && s != "finite" {
                    s = format!("every {} {s}", self.part);
                }
                s
            }
            Valid::Near(k) => format!("finite, within {k} × the longest extent of the domain's centre"),
            Valid::Direction => "finite, non-zero".into(),
        };
        if !v.is_empty() {
            parts.push(v);
        }
        parts.join("; ") + self.also
    }

    /// The key's row in the docs' tables.
    pub fn doc_row(&self) -> String {
        let cells = [
            format!("`{}`", self.name()),
            self.ty.to_string(),
            self.default_doc(),
            self.valid_doc(),
            self.doc.to_string(),
        ];
        // An empty cell is written `| |`.
        format!("| {} |", cells.join(" | ")).replace("|  |", "| |")
    }
}

// ---- the limits the keys share ----

/// Most emitters a scene may have (they share one per-frame parameter block).
pub const MAX_EMITTERS: usize = 8;
/// Most targets a scene may have.
pub const MAX_TARGETS: usize = 16;
/// Most forces a scene may have (one uniform array of them).
pub const MAX_FORCES: usize = 16;
/// Most colliders a scene may have (one uniform array of them).
pub const MAX_COLLIDERS: usize = 16;
/// Largest target strength, keyframe strength or strength-map value.
pub const MAX_STRENGTH: f64 = 100.0;
/// Curl noise changes pattern `frames · dt · speed` times in a run: below
/// 2²⁴, so the pattern's index is exact in f32 on both backends.
pub const MAX_NOISE_SLICES: f64 = 16_777_216.0;
/// Markers per scene: bounded by device memory in practice; this keeps every
/// marker index and count inside 32 bits with room to spare.
pub const MAX_MARKERS: u64 = 1 << MARKER_BITS;
const MARKER_BITS: u32 = 28;
/// Most control particles (`control.count`), 2²⁰.
pub const MAX_CONTROLS: u32 = 1 << CONTROL_BITS;
/// Most attraction substeps a frame (see `Scene::attract_substeps`).
pub const MAX_ATTRACT_SUBSTEPS: u32 = 1024;
const CONTROL_BITS: u32 = 20;
/// Most vortex particles (`turbulence.capacity`), 2²⁰.
pub const MAX_VORTICES: u32 = 1 << CONTROL_BITS;
/// Largest vortex radius in cells: bounds the splat footprint and the
/// fixed-point range (see sim::stages::vortices).
pub const MAX_VORTEX_RADIUS_CELLS: f32 = 8.0;
/// Domain coordinates are at most this in magnitude: with them the squared
/// and cubed lengths the kernels form ((r_v²)³ Shepard weights, squared
/// distances, σ³) stay finite in f32.
pub const MAX_COORD: f64 = 1e5;
/// A cell must span at least this many steps of f32 at the domain's farthest
/// coordinate, so positions resolve 1/256 of a cell (the vortex splat's
/// fixed point) and cell indices computed from them cannot fall off the grid.
pub const CELL_STEPS: f32 = 256.0;
/// The smallest longest extent: keeps (r_v²)³ of the smallest radii a normal f32.
pub const MIN_EXTENT: f32 = 1e-3;
/// Largest scene file read (a scene with a keyframe per frame of a long run
/// is a few MiB).
pub const MAX_SCENE_BYTES: u64 = 64 << 20;
/// The shortest direction, and the closest a camera may look at a point.
pub const MIN_LENGTH: f32 = 1e-6;
/// How far from the domain's centre a camera may be, in longest extents.
pub const CAMERA_REACH: f32 = 1000.0;

// ---- top level ----

/// `name`: a label for the scene (output names, messages); default empty.
pub const NAME: Key = Key {
    key: "name",
    ty: "string",
    default: Def::Word(""),
    valid: Valid::Text("any"),
    doc: "A label for the scene (output names, messages).",
    ..K
};
/// `seed`: seed of the run's random numbers, 0 to 2³² − 1; default 1.
pub const SEED: Key = Key {
    key: "seed",
    ty: "integer (u32)",
    default: Def::Int(1),
    valid: from_to(0.0, u32::MAX as f64),
    doc: "Seed of the run's random numbers (darts, target sampling, swap batches, redistribution).",
    ..K
};
/// `frames`: frames to simulate, 1 to 10⁶; default 150.
pub const FRAMES: Key = Key {
    key: "frames",
    ty: "integer (u32)",
    default: Def::Int(150),
    valid: from_to(1.0, 1e6),
    doc: "Frames to simulate, numbered 0 to `frames − 1`.",
    ..K
};
/// `dt`: seconds per frame, greater than 0 and at most 1; default 1/30.
pub const DT: Key = Key {
    key: "dt",
    ty: "float",
    default: Def::FloatShown(1.0 / 30.0, "`1/30` (0.0333…)"),
    valid: above_to(0.0, 1.0),
    unit: "(seconds per frame)",
    doc: "Seconds per frame (the step used by attraction and advection).",
    ..K
};
/// `integrator`: how markers and vortices are advected, `"ab2"` (default),
/// `"euler"` or `"rk2"`.
pub const INTEGRATOR: Key = Key {
    key: "integrator",
    ty: "`\"ab2\"`, `\"euler\"` or `\"rk2\"`",
    default: Def::Word("ab2"),
    doc: "How markers and vortices move through the velocity grid each frame: `ab2` the paper's second-order Adams–Bashforth, x ← x + dt·(3/2·u(x) − 1/2·u_prev) (Euler on a particle's first step); `euler` forward Euler, x ← x + dt·u(x); `rk2` the midpoint rule, x ← x + dt·u(x + dt/2·u(x)) (two samples of the grid). See `docs/accuracy.md` for what each costs and buys.",
    ..K
};
/// `[domain]`: the simulated box and its grid; required.
pub const DOMAIN: Key = Key {
    key: "domain",
    ty: "table",
    doc: "See [`[domain]`](#domain).",
    ..K
};
/// `[[emitter]]`: the emitters, 1 to [`MAX_EMITTERS`]; required.
pub const EMITTER: Key = Key {
    key: "emitter",
    ty: "array of tables",
    valid: from_to(1.0, MAX_EMITTERS as f64),
    doc: "See [`[[emitter]]`](#emitter).",
    ..K
};
/// `[control]`: control particles and attraction; all defaults when absent.
pub const CONTROL: Key = Key {
    key: "control",
    ty: "table",
    default: Def::Text("all defaults"),
    doc: "See [`[control]`](#control).",
    ..K
};
/// `[redistribute]`: marker redistribution; all defaults when absent.
pub const REDISTRIBUTE: Key = Key {
    key: "redistribute",
    ty: "table",
    default: Def::Text("all defaults"),
    doc: "See [`[redistribute]`](#redistribute).",
    ..K
};
/// `[turbulence]`: the vortex layer, which runs only when the table is present.
pub const TURBULENCE: Key = Key {
    key: "turbulence",
    ty: "table",
    default: Def::Text("absent: no vortex layer"),
    doc: "See [`[turbulence]`](#turbulence). Present (even empty), the vortex layer runs with the table's defaults for the keys left out.",
    ..K
};
/// `[[target]]`: the targets, 1 to [`MAX_TARGETS`]; required.
pub const TARGET: Key = Key {
    key: "target",
    ty: "array of tables",
    valid: from_to(1.0, MAX_TARGETS as f64),
    doc: "See [`[[target]]`](#target).",
    ..K
};
/// `[[force]]`: wind, buoyancy and curl noise, 0 to [`MAX_FORCES`].
pub const FORCE: Key = Key {
    key: "force",
    ty: "array of tables",
    default: Def::Text("none"),
    valid: from_to(0.0, MAX_FORCES as f64),
    doc: "See [`[[force]]`](#force). Without any, no force stage runs and the scene's outputs are the paper's method alone.",
    ..K
};
/// `[[collider]]`: solids the smoke flows around, 0 to [`MAX_COLLIDERS`].
pub const COLLIDER: Key = Key {
    key: "collider",
    ty: "array of tables",
    default: Def::Text("none"),
    valid: from_to(0.0, MAX_COLLIDERS as f64),
    doc: "See [`[[collider]]`](#collider). Without any, no collider stage runs and the scene's outputs are as if colliders did not exist.",
    ..K
};
/// `[render]`: rendering every frame to a PNG, only when the table is present.
pub const RENDER: Key = Key {
    key: "render",
    ty: "table",
    default: Def::Text("absent: nothing is rendered"),
    doc: "See [`[render]`](#render). Present (even empty), every frame is rendered to a PNG with the table's defaults for the keys left out.",
    ..K
};
/// `[export]`: what `wisp run --export vdb` writes; all defaults when absent.
pub const EXPORT: Key = Key {
    key: "export",
    ty: "table",
    default: Def::Text("all defaults"),
    doc: "See [`[export]`](#export): what `wisp run --export vdb` writes.",
    ..K
};

// ---- [domain] ----

const COORD: Valid = from_to(-MAX_COORD, MAX_COORD);
/// `domain.min`: the lowest corner, every component −10⁵ to 10⁵; required.
pub const DOMAIN_MIN: Key = Key {
    key: "domain.min",
    ty: "`[f, f, f]`",
    valid: COORD,
    doc: "Lowest corner.",
    ..K
};
/// `domain.max`: the highest corner, every component −10⁵ to 10⁵ and above
/// `min`'s, the longest extent at least 0.001; required.
pub const DOMAIN_MAX: Key = Key {
    key: "domain.max",
    ty: "`[f, f, f]`",
    valid: COORD,
    also: "; `max[a] > min[a]` on every axis; the longest extent at least 0.001",
    doc: "Highest corner. An empty (`max == min`) or inverted (`max < min`) axis is an error naming the axis.",
    ..K
};
/// `domain.cells`: cells along the longest axis, 8 to 512, a cell at least
/// 1/32768 of the largest coordinate (on the GPU, within the 3-D texture
/// limit); default 64.
pub const DOMAIN_CELLS: Key = Key {
    key: "domain.cells",
    ty: "integer (u32)",
    default: Def::Int(64),
    valid: from_to(8.0, 512.0),
    unit: "cells along the longest axis",
    also: "; and a cell at least 1/32768 of the domain's largest coordinate (see below); on the GPU, at most the adapter's 3-D texture size limit (the velocity grid is sampled from a texture)",
    doc: "Cells along the **longest** axis.",
    ..K
};

// ---- [[emitter]] ----

/// `emitter[].shape`: the volume markers are placed in, `"box"`, `"sphere"`
/// or `"mesh"`; required.
pub const EMITTER_SHAPE: Key = Key {
    key: "emitter[].shape",
    ty: "`\"box\"`, `\"sphere\"` or `\"mesh\"`",
    doc: "The volume markers are placed in; a mesh emitter places them inside its `mesh` or on its faces (see [Mesh emitters](#mesh-emitters)).",
    ..K
};
/// `emitter[].center`: centre of the volume, finite; required for a box or
/// sphere, not allowed for a mesh.
pub const EMITTER_CENTER: Key = Key {
    key: "emitter[].center",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when:
        "box, sphere: *required*; mesh: not allowed (it sits at its OBJ's coordinates, moved by `[[emitter.keyframe]]`)",
    valid: FINITE,
    doc: "Centre of the volume.",
    ..K
};
/// `emitter[].size`: a box's full extents, each positive; required for a box,
/// not allowed for a sphere.
pub const EMITTER_SIZE: Key = Key {
    key: "emitter[].size",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "box: *required*; sphere: not allowed",
    valid: POSITIVE,
    part: "extent",
    doc: "**Full** extents of the box (not half extents).",
    ..K
};
/// `emitter[].radius`: a sphere's radius, positive; required for a sphere, not
/// allowed for a box.
pub const EMITTER_RADIUS: Key = Key {
    key: "emitter[].radius",
    ty: "float",
    default: Def::Text("none"),
    when: "sphere: *required*; box: not allowed",
    valid: POSITIVE,
    doc: "Radius of the sphere.",
    ..K
};
/// `emitter[].markers`: markers this emitter emits in all, 1 to 2²⁸ (the sum
/// over all emitters too); required.
pub const EMITTER_MARKERS: Key = Key {
    key: "emitter[].markers",
    ty: "integer (u64)",
    valid: range(Lo::AtLeast(Bound::Num(1.0)), Bound::Pow2(MARKER_BITS)),
    also: ", and so must be the sum over all emitters",
    doc: "Markers this emitter emits in all.",
    ..K
};
/// `emitter[].start_frame`: the first frame on which it emits, less than
/// `frames`; default 0.
pub const EMITTER_START_FRAME: Key = Key {
    key: "emitter[].start_frame",
    ty: "integer (u32)",
    default: Def::Int(0),
    valid: Valid::Text("less than `frames`"),
    doc: "The first frame on which it emits.",
    ..K
};
/// `emitter[].rate`: markers per frame from `start_frame` on, 0 (the default)
/// emitting all at once.
pub const EMITTER_RATE: Key = Key {
    key: "emitter[].rate",
    ty: "integer (u64)",
    default: Def::Int(0),
    valid: Valid::Text("any"),
    doc: "Markers per frame from `start_frame` on, until `markers` are out; the last frame emits the remainder. `0` emits all `markers` at once on `start_frame`.",
    ..K
};
/// `emitter[].color`: RGB its markers carry, each channel 0 to 1; default
/// `render.color`.
pub const EMITTER_COLOR: Key = Key {
    key: "emitter[].color",
    ty: "`[f, f, f]`",
    default: Def::Text("`render.color`"),
    valid: UNIT,
    part: "channel",
    doc: "RGB every marker of this emitter carries for the whole run (stored as 8 bits a channel). Any emitter with a `color` makes the scene coloured: frames draw each marker in its colour, the PLY gains `red`, `green`, `blue`, and `[export] vdb_color` may write a `color` grid (see [Colour](#colour)).",
    ..K
};

/// Largest emitter speed (`velocity`'s length, `normal_speed`), domain units per second.
pub const MAX_EMIT_SPEED: f64 = 1e4;

/// `emitter[].velocity`: initial velocity of the new smoke; default at rest.
pub const EMITTER_VELOCITY: Key = Key {
    key: "emitter[].velocity",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: from_to(-MAX_EMIT_SPEED, MAX_EMIT_SPEED),
    unit: "(domain units per second)",
    doc: "Initial velocity of this emitter's new smoke: its markers' and the control particles placed among them (see [How an emitter's velocity enters](#how-an-emitters-velocity-enters)).",
    ..K
};
/// `emitter[].normal_speed`: surface emitters' initial speed along the
/// outward normal, 0 to 10⁴; default 0.
pub const EMITTER_NORMAL_SPEED: Key = Key {
    key: "emitter[].normal_speed",
    ty: "float",
    default: Def::Float(0.0),
    when: "`from = \"surface\"` only",
    valid: from_to(0.0, MAX_EMIT_SPEED),
    unit: "(domain units per second)",
    doc: "Initial speed of the new smoke along the face's outward normal, added to `velocity`.",
    ..K
};
/// `emitter[].mesh`: the OBJ of a mesh emitter; required for a mesh.
pub const EMITTER_MESH: Key = Key {
    key: "emitter[].mesh",
    ty: "string (path)",
    default: Def::Text("none"),
    when: "mesh: *required*; box, sphere: not allowed",
    valid: Valid::Text("an OBJ file with at least one non-degenerate face, vertices finite and within ±10⁹; for `from = \"volume\"`, closed enough to have an inside"),
    doc: "The mesh, relative to the scene file's directory (or absolute). Its coordinates are the domain's unless `[[emitter.keyframe]]` moves it.",
    ..K
};
/// `emitter[].from`: `"volume"` (default) or `"surface"`; mesh emitters only.
pub const EMITTER_FROM: Key = Key {
    key: "emitter[].from",
    ty: "`\"volume\"` or `\"surface\"`",
    default: Def::Word("volume"),
    when: "`\"surface\"`: mesh only (a box or sphere has no faces)",
    doc: "`volume`: uniformly inside the mesh, by its generalized winding number; `surface`: on its faces, area-weighted.",
    ..K
};
/// `[[emitter.mesh_keyframe]]`: a mesh emitter's vertex positions over time.
pub const EMITTER_MESH_KEYFRAME: Key = Key {
    key: "emitter[].mesh_keyframe",
    ty: "array of tables",
    default: Def::Text("none"),
    when: "mesh only",
    valid: Valid::Text("see [below](#emittermesh_keyframe)"),
    doc: "Vertex positions over time: a deforming mesh, blended linearly between keyframes as a mesh target's.",
    ..K
};
/// `[[emitter.keyframe]]`: a mesh emitter's rigid pose over time.
pub const EMITTER_KEYFRAME: Key = Key {
    key: "emitter[].keyframe",
    ty: "array of tables",
    default: Def::Text("none: the OBJ's own coordinates"),
    when: "mesh only",
    valid: Valid::Text("see [below](#emitterkeyframe)"),
    doc: "The mesh's pose over time, interpolated as a target's.",
    ..K
};

// ---- [[emitter.mesh_keyframe]], [[emitter.keyframe]] ----

/// `emitter[].mesh_keyframe[].frame`: strictly increasing; required.
pub const EMITTER_MESH_KEYFRAME_FRAME: Key = Key {
    key: "emitter[].mesh_keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within an emitter"),
    doc: "The frame these positions are reached.",
    ..K
};
/// `emitter[].mesh_keyframe[].file`: the OBJ of the vertex positions at that frame.
pub const EMITTER_MESH_KEYFRAME_FILE: Key = Key {
    key: "emitter[].mesh_keyframe[].file",
    ty: "string (path)",
    valid: Valid::Text("an OBJ with the emitter mesh's vertices (as many `v` lines) and faces"),
    doc: "The vertex positions at that frame (relative to the scene file). Only positions may differ from `mesh`.",
    ..K
};
/// `emitter[].keyframe[].frame`: strictly increasing; required.
pub const EMITTER_KEYFRAME_FRAME: Key = Key {
    key: "emitter[].keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within an emitter"),
    doc: "The frame this pose is reached.",
    ..K
};
/// `emitter[].keyframe[].position`: where the mesh's origin goes; default the origin.
pub const EMITTER_KEYFRAME_POSITION: Key = Key {
    key: "emitter[].keyframe[].position",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: FINITE,
    doc: "Where the mesh's own origin goes.",
    ..K
};
/// `emitter[].keyframe[].rotation`: Euler angles in degrees; default unrotated.
pub const EMITTER_KEYFRAME_ROTATION: Key = Key {
    key: "emitter[].keyframe[].rotation",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: FINITE,
    doc: "Euler angles in **degrees**, applied about x first, then y, then z, as a target keyframe's.",
    ..K
};
/// `emitter[].keyframe[].scale`: uniform scale, above 0 and at most 100; default 1.
pub const EMITTER_KEYFRAME_SCALE: Key = Key {
    key: "emitter[].keyframe[].scale",
    ty: "float",
    default: Def::Float(1.0),
    valid: above_to(0.0, 100.0),
    doc: "Uniform scale of the mesh.",
    ..K
};

// ---- [control] ----

const RADIUS_CELLS: Valid = range(Lo::Above(Bound::Num(0.0)), Bound::WholeCells(16));
const HALF_CELL_TO_HALF_EXTENT: Valid = range(Lo::AtLeast(Bound::Cells(0.5)), Bound::Extent(0.5));

/// `control.count`: N, control particles and target samples per target, 1 to
/// 2²⁰ and at most the total markers; default 10 000.
pub const CONTROL_COUNT: Key = Key {
    key: "control.count",
    ty: "integer (u32)",
    default: Def::Int(10_000),
    valid: range(Lo::AtLeast(Bound::Num(1.0)), Bound::Pow2(CONTROL_BITS)),
    also: ", and at most the total `markers` of all emitters",
    doc: "**N**: the number of control particles, and of target particles sampled in each target.",
    ..K
};
/// `control.marker_radius`: r_m, radius of the marker density's tent blur,
/// greater than 0 and at most 16 cells after rounding; default 0.1.
pub const CONTROL_MARKER_RADIUS: Key = Key {
    key: "control.marker_radius",
    ty: "float",
    default: Def::Float(0.1),
    valid: RADIUS_CELLS,
    doc: "**r_m**: radius of the tent filter that blurs the marker density.",
    ..K
};
/// `control.control_radius`: r_c, radius of the control density's tent blur,
/// greater than 0 and at most 16 cells after rounding; default 0.1.
pub const CONTROL_CONTROL_RADIUS: Key = Key {
    key: "control.control_radius",
    ty: "float",
    default: Def::Float(0.1),
    valid: RADIUS_CELLS,
    doc: "**r_c**: radius of the tent filter that blurs the control density.",
    ..K
};
/// `control.placement`: when control particles are placed, `"once"` (default)
/// or `"every_frame"`.
pub const CONTROL_PLACEMENT: Key = Key {
    key: "control.placement",
    ty: "`\"once\"` or `\"every_frame\"`",
    default: Def::Word("once"),
    doc: "When control particles are placed by dart throwing: `once` places them on the frames where smoke is emitted; `every_frame` throws darts every frame until there are `count`.",
    ..K
};
/// `control.darts`: C_init, darts thrown per placement, 0 to 10⁸; default 200
/// 000.
pub const CONTROL_DARTS: Key = Key {
    key: "control.darts",
    ty: "integer (u32)",
    default: Def::Int(200_000),
    valid: from_to(0.0, 1e8),
    doc: "**C_init**: darts thrown per placement. A dart lands at a random point of the smoke and becomes a control particle when it passes the density ratio test.",
    ..K
};
/// `control.density_ratio`: the dart acceptance ratio, 0.001 to 1000; default
/// 1.
pub const CONTROL_DENSITY_RATIO: Key = Key {
    key: "control.density_ratio",
    ty: "float",
    default: Def::Float(1.0),
    valid: from_to(1e-3, 1e3),
    doc: "The density ratio test: a dart is accepted where marker density is positive and control density < `density_ratio` · (N / M) · marker density, so control particles spread in proportion to the smoke.",
    ..K
};
/// `control.swaps`: C_opt, correspondence swap proposals per frame, 0 to 10⁸;
/// default 50 000.
pub const CONTROL_SWAPS: Key = Key {
    key: "control.swaps",
    ty: "integer (u32)",
    default: Def::Int(50_000),
    valid: from_to(0.0, 1e8),
    doc: "**C_opt**: swap proposals per frame in the correspondence step. A pair of control particles swaps targets when that lowers their summed squared distance.",
    ..K
};
/// `control.swap_pairs`: where swap proposals are drawn, `"uniform"` (default)
/// or `"near"`.
pub const CONTROL_SWAP_PAIRS: Key = Key {
    key: "control.swap_pairs",
    ty: "`\"uniform\"` or `\"near\"`",
    default: Def::Word("uniform"),
    doc: "Where swap proposals are drawn. `uniform` (the paper's): each batch pairs control particles through a random bijection of all of them. `near`: three batches in four pair particles that are close along a Morton curve of their positions (ranks k and k + d in curve order, d from 1 to 63, drawn per batch), the rest stay uniform so assignments still mix across the shape. Both are exact between backends; `docs/accuracy.md` compares them with the optimal assignment.",
    ..K
};
/// `control.attraction`: S_a, the attraction strength, 0 to 10⁴; default 30.
pub const CONTROL_ATTRACTION: Key = Key {
    key: "control.attraction",
    ty: "float",
    default: Def::Float(30.0),
    valid: from_to(0.0, 1e4),
    doc: "**S_a**: global attraction strength. The force towards the target is F = (t − c)/d · w · S_a with d = \\|t − c\\|.",
    ..K
};
/// `control.attraction_offset`: A_φ, the distance under which there is no pull
/// (domain units), 0 to the longest extent; default 0.
pub const CONTROL_ATTRACTION_OFFSET: Key = Key {
    key: "control.attraction_offset",
    ty: "float",
    default: Def::Float(0.0),
    valid: range(Lo::AtLeast(Bound::Num(0.0)), Bound::Extent(1.0)),
    doc: "**A_φ** (domain units): distance under which there is no pull; w = saturate((d − A_φ) · A_ρ).",
    ..K
};
/// `control.attraction_ramp`: A_ρ, how fast the pull ramps up (per domain
/// unit), 0.001 to 10⁶ with dt · √(S_a · A_ρ) at most 1024; default 10.
pub const CONTROL_ATTRACTION_RAMP: Key = Key {
    key: "control.attraction_ramp",
    ty: "float",
    default: Def::Float(10.0),
    valid: from_to(1e-3, 1e6),
    also: "; and dt · √(attraction · attraction_ramp) at most 1024 (the attraction's spring, stiffness S_a·A_ρ, is integrated in that many substeps a frame)",
    doc: "**A_ρ** (per domain unit): how fast w ramps from 0 to 1 beyond A_φ. With the defaults, the pull is full from 0.1 units away.",
    ..K
};
/// `control.damping`: velocity damping per step, 0 to 1; default 0.3.
pub const CONTROL_DAMPING: Key = Key {
    key: "control.damping",
    ty: "float",
    default: Def::Float(0.3),
    valid: UNIT,
    doc: "Velocity damping per step: v ← (v + F·dt) · (1 − damping). 0 keeps all momentum, 1 keeps none.",
    ..K
};
/// `control.velocity_radius`: r_v, radius of the Shepard interpolation of
/// control velocities, half a cell to half the longest extent; default 0.12.
pub const CONTROL_VELOCITY_RADIUS: Key = Key {
    key: "control.velocity_radius",
    ty: "float",
    default: Def::Float(0.12),
    valid: HALF_CELL_TO_HALF_EXTENT,
    doc: "**r_v**: radius of the Shepard interpolation that spreads control velocities to the grid, weight (r_v² − r²)³ inside r_v.",
    ..K
};

// ---- [redistribute] ----

/// `redistribute.enabled`: whether the stage runs; default true.
pub const REDISTRIBUTE_ENABLED: Key = Key {
    key: "redistribute.enabled",
    ty: "bool",
    default: Def::Bool(true),
    doc: "Run the stage.",
    ..K
};
/// `redistribute.count`: C_redist, markers examined per frame (at most those
/// emitted are); default 400 000.
pub const REDISTRIBUTE_COUNT: Key = Key {
    key: "redistribute.count",
    ty: "integer (u32)",
    default: Def::Int(400_000),
    valid: Valid::Text("any (at most the markers emitted are examined)"),
    doc: "**C_redist**: markers examined per frame, chosen at random and distinct within a frame (so at most the markers emitted so far).",
    ..K
};
/// `redistribute.epsilon`: ε, the control density below which an examined
/// marker is moved, 0 to 1000; default 0.01.
pub const REDISTRIBUTE_EPSILON: Key = Key {
    key: "redistribute.epsilon",
    ty: "float",
    default: Def::Float(0.01),
    valid: from_to(0.0, 1e3),
    doc: "**ε**: control density (control particles per cell) below which an examined marker is moved, to a random point of the control particles' bounding box where control density is at least ε.",
    ..K
};
/// `redistribute.tries`: random points tried per moved marker, 1 to 256;
/// default 16.
pub const REDISTRIBUTE_TRIES: Key = Key {
    key: "redistribute.tries",
    ty: "integer (u32)",
    default: Def::Int(16),
    valid: from_to(1.0, 256.0),
    doc: "Random points tried per moved marker; when none has density ≥ ε the marker stays and counts as a miss.",
    ..K
};

// ---- [turbulence] ----

fn turb(cx: &Ctx) -> super::Turbulence {
    cx.scene.turbulence.clone().unwrap_or_default()
}

/// Upper bound of `turbulence.radius`: 8 cells / (1 + `radius_spread`).
pub static VORTEX_RADIUS_MAX: Derived = Derived {
    text: "8 cells / (1 + `radius_spread`)",
    from: &["turbulence.radius_spread"],
    eval: |cx| cx.cell() * MAX_VORTEX_RADIUS_CELLS / (1.0 + turb(cx).radius_spread.max(0.0)),
};
/// Lower bound of `turbulence.max_magnitude`: the largest |ω| spawned,
/// `magnitude` · (1 + `magnitude_spread`).
pub static SPAWN_MAGNITUDE_MAX: Derived = Derived {
    text: "`magnitude` · (1 + `magnitude_spread`)",
    from: &["turbulence.magnitude", "turbulence.magnitude_spread"],
    eval: |cx| {
        let t = turb(cx);
        t.magnitude * (1.0 + t.magnitude_spread)
    },
};
/// Upper bound of `turbulence.remove_magnitude`: `max_magnitude`.
pub static MAX_MAGNITUDE: Derived = Derived {
    text: "`max_magnitude`",
    from: &["turbulence.max_magnitude"],
    eval: |cx| turb(cx).max_magnitude,
};

/// `turbulence.capacity`: most vortex particles alive at once, 1 to 2²⁰;
/// default 2000.
pub const TURBULENCE_CAPACITY: Key = Key {
    key: "turbulence.capacity",
    ty: "integer (u32)",
    default: Def::Int(2000),
    valid: range(Lo::AtLeast(Bound::Num(1.0)), Bound::Pow2(CONTROL_BITS)),
    doc: "Most vortex particles alive at once; sizes the vortex buffers and sets the splat's fixed-point scale (see [Splat](#turbulence-splat)). No vortex spawns while there are `capacity`.",
    ..K
};
/// `turbulence.radius_spread`: relative spread of the vortex radius, 0 to 0.9;
/// default 0.3.
pub const TURBULENCE_RADIUS_SPREAD: Key = Key {
    key: "turbulence.radius_spread",
    ty: "float",
    default: Def::Float(0.3),
    valid: from_to(0.0, 0.9),
    doc: "Relative spread of σ: each vortex draws σ uniformly in `radius` · (1 ± `radius_spread`).",
    ..K
};
/// `turbulence.radius`: mean vortex radius σ (domain units), half a cell to 8
/// cells / (1 + `radius_spread`); default 0.1.
pub const TURBULENCE_RADIUS: Key = Key {
    key: "turbulence.radius",
    ty: "float",
    default: Def::Float(0.1),
    valid: range(
        Lo::AtLeast(Bound::Cells(0.5)),
        Bound::Derived(&VORTEX_RADIUS_MAX),
    ),
    doc: "Mean vortex radius σ (domain units). The upper bound keeps the largest radius drawn, `radius` · (1 + `radius_spread`), within 8 cells.",
    ..K
};
/// `turbulence.magnitude`: mean |ω| of a new vortex (per second), 0 to 1000;
/// default 4.
pub const TURBULENCE_MAGNITUDE: Key = Key {
    key: "turbulence.magnitude",
    ty: "float",
    default: Def::Float(4.0),
    valid: from_to(0.0, 1e3),
    doc: "Mean vorticity magnitude \\|ω\\| of a new vortex (per second).",
    ..K
};
/// `turbulence.magnitude_spread`: relative spread of |ω|, 0 to 1; default 0.3.
pub const TURBULENCE_MAGNITUDE_SPREAD: Key = Key {
    key: "turbulence.magnitude_spread",
    ty: "float",
    default: Def::Float(0.3),
    valid: UNIT,
    doc: "Relative spread of \\|ω\\|: drawn uniformly in `magnitude` · (1 ± `magnitude_spread`).",
    ..K
};
/// `turbulence.max_magnitude`: |ω| is clamped to this, `magnitude` · (1 +
/// `magnitude_spread`) to 256; default 16.
pub const TURBULENCE_MAX_MAGNITUDE: Key = Key {
    key: "turbulence.max_magnitude",
    ty: "float",
    default: Def::Float(16.0),
    valid: range(
        Lo::AtLeast(Bound::Derived(&SPAWN_MAGNITUDE_MAX)),
        Bound::Num(256.0),
    ),
    doc: "\\|ω\\| above this is clamped to it, counted in `vortex_clamped`. Also bounds the splat (see [Splat](#turbulence-splat)). The lower bound means no vortex is spawned above it.",
    ..K
};
/// `turbulence.spawn_darts`: darts thrown per frame to spawn vortices, 0 to
/// 10⁷; default 500.
pub const TURBULENCE_SPAWN_DARTS: Key = Key {
    key: "turbulence.spawn_darts",
    ty: "integer (u32)",
    default: Def::Int(500),
    valid: from_to(0.0, 1e7),
    doc: "Darts thrown per frame to spawn vortices (0: none ever spawn).",
    ..K
};
/// `turbulence.spawn_density`: a vortex spawns only where marker density is
/// above this, 0 to 10⁶; default 0.5.
pub const TURBULENCE_SPAWN_DENSITY: Key = Key {
    key: "turbulence.spawn_density",
    ty: "float",
    default: Def::Float(0.5),
    valid: from_to(0.0, 1e6),
    doc: "A dart becomes a vortex only where the marker density (markers per cell, the blurred grid of the control layer) is **above** this...",
    ..K
};
/// `turbulence.spawn_energy`: a vortex spawns only where the turbulent energy
/// ½|u_v|² is below this, 0 to 10⁶; default 0.02.
pub const TURBULENCE_SPAWN_ENERGY: Key = Key {
    key: "turbulence.spawn_energy",
    ty: "float",
    default: Def::Float(0.02),
    valid: from_to(0.0, 1e6),
    doc: "...and the turbulent energy ½\\|u_v\\|² of the vortex velocity in that cell ((domain units per second)²) is **below** this.",
    ..K
};
/// `turbulence.remove_density`: a vortex is removed where marker density falls
/// below this, 0 to 10⁶; default 0.05.
pub const TURBULENCE_REMOVE_DENSITY: Key = Key {
    key: "turbulence.remove_density",
    ty: "float",
    default: Def::Float(0.05),
    valid: from_to(0.0, 1e6),
    doc: "A vortex is removed where the marker density at its cell falls **below** this (it has left the smoke)...",
    ..K
};
/// `turbulence.remove_magnitude`: a vortex is also removed when its |ω| falls
/// below this, 0 to `max_magnitude`; default 0.05.
pub const TURBULENCE_REMOVE_MAGNITUDE: Key = Key {
    key: "turbulence.remove_magnitude",
    ty: "float",
    default: Def::Float(0.05),
    valid: range(Lo::AtLeast(Bound::Num(0.0)), Bound::Derived(&MAX_MAGNITUDE)),
    doc: "...or when its \\|ω\\| fades **below** this.",
    ..K
};
/// `turbulence.pse_strength`: υ, strength of the particle strength exchange, 0
/// (off) to 10; default 0.1.
pub const TURBULENCE_PSE_STRENGTH: Key = Key {
    key: "turbulence.pse_strength",
    ty: "float",
    default: Def::Float(0.1),
    valid: from_to(0.0, 10.0),
    doc: "**υ**: strength of the particle strength exchange (0 turns it off).",
    ..K
};
/// `turbulence.pse_distance`: d_max, how far the exchange reaches (domain
/// units), half a cell to half the longest extent; default 0.2.
pub const TURBULENCE_PSE_DISTANCE: Key = Key {
    key: "turbulence.pse_distance",
    ty: "float",
    default: Def::Float(0.2),
    valid: HALF_CELL_TO_HALF_EXTENT,
    doc: "**d_max** (domain units): how far the exchange reaches.",
    ..K
};
/// `turbulence.velocity_bits`: fixed-point bits of the splat's velocity grid, 0
/// to 35 and at most the largest safe value, which is the default.
pub const TURBULENCE_VELOCITY_BITS: Key = Key {
    key: "turbulence.velocity_bits",
    ty: "integer (u32)",
    default: Def::Text("the largest safe value"),
    valid: from_to(0.0, 35.0),
    also: ", and at most the largest safe value (see [Splat](#turbulence-splat))",
    doc: "Fixed-point bits of the splat's velocity grid: steps of 2^−bits cell per second. Left out, the largest value at which no cell can overflow (see [Splat](#turbulence-splat)); fewer bits make the velocity coarser at no saving in time (for the accuracy report).",
    ..K
};
/// `turbulence.spinning`: whether vortices turn with the flow (vortex
/// stretching); default true.
pub const TURBULENCE_SPINNING: Key = Key {
    key: "turbulence.spinning",
    ty: "bool",
    default: Def::Bool(true),
    doc: "Turn vortices with the flow (vortex stretching, see [Spinning](#turbulence-spinning)).",
    ..K
};

// ---- [[target]] ----

/// `target[].shape`: the solid, `"sphere"`, `"box"`, `"torus"`, `"capsule"` or
/// `"mesh"`; required.
pub const TARGET_SHAPE: Key = Key {
    key: "target[].shape",
    ty: "`\"sphere\"`, `\"box\"`, `\"torus\"`, `\"capsule\"` or `\"mesh\"`",
    doc: "The solid.",
    ..K
};
/// `target[].from_frame`: first frame the target is active, 0 for the first and
/// increasing after; default 0.
pub const TARGET_FROM_FRAME: Key = Key {
    key: "target[].from_frame",
    ty: "integer (u32)",
    default: Def::Int(0),
    valid: Valid::Text("the first target: exactly 0; each later one: greater than the one before"),
    doc: "First frame this target is active.",
    ..K
};
/// `target[].radius`: sphere or capsule radius, positive; required for those
/// shapes.
pub const TARGET_RADIUS: Key = Key {
    key: "target[].radius",
    ty: "float",
    default: Def::Text("none"),
    when: "sphere, capsule: *required*",
    valid: POSITIVE,
    doc: "Sphere radius; capsule radius.",
    ..K
};
/// `target[].size`: a box's full extents, each positive; required for a box.
pub const TARGET_SIZE: Key = Key {
    key: "target[].size",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "box: *required*",
    valid: POSITIVE,
    part: "extent",
    doc: "Box **full** extents (local x, y, z).",
    ..K
};
/// `target[].major_radius`: torus ring radius, positive; required for a torus.
pub const TARGET_MAJOR_RADIUS: Key = Key {
    key: "target[].major_radius",
    ty: "float",
    default: Def::Text("none"),
    when: "torus: *required*",
    valid: POSITIVE,
    doc: "Torus ring radius (centre of the tube).",
    ..K
};
/// `target[].minor_radius`: torus tube radius, positive and less than
/// `major_radius`; required for a torus.
pub const TARGET_MINOR_RADIUS: Key = Key {
    key: "target[].minor_radius",
    ty: "float",
    default: Def::Text("none"),
    when: "torus: *required*",
    valid: POSITIVE,
    also: ", less than `major_radius`",
    doc: "Torus tube radius.",
    ..K
};
/// `target[].half_length`: half the length of a capsule's segment, positive;
/// required for a capsule.
pub const TARGET_HALF_LENGTH: Key = Key {
    key: "target[].half_length",
    ty: "float",
    default: Def::Text("none"),
    when: "capsule: *required*",
    valid: POSITIVE,
    doc: "Half the length of the capsule's segment.",
    ..K
};
/// `target[].mesh`: the OBJ file of a mesh target's rest pose; required for a
/// mesh.
pub const TARGET_MESH: Key = Key {
    key: "target[].mesh",
    ty: "string (path)",
    default: Def::Text("none"),
    when: "mesh: *required*",
    valid: Valid::Text("an OBJ file with at least one non-degenerate face, vertices finite and within ±10⁹"),
    doc: "The rest pose of a mesh target, relative to the scene file's directory (or absolute). Its coordinates are the target's local coordinates.",
    ..K
};
/// `[[target.mesh_keyframe]]`: a mesh target's vertex positions over time (mesh
/// targets only).
pub const TARGET_MESH_KEYFRAME: Key = Key {
    key: "target[].mesh_keyframe",
    ty: "array of tables",
    default: Def::Text("none"),
    when: "mesh only",
    valid: Valid::Text("see [below](#targetmesh_keyframe)"),
    doc: "Vertex positions over time: a deforming mesh.",
    ..K
};
/// `[[target.keyframe]]`: the target's pose over time; default one rest
/// keyframe at frame 0.
pub const TARGET_KEYFRAME: Key = Key {
    key: "target[].keyframe",
    ty: "array of tables",
    default: Def::Text("one keyframe at frame 0, at the origin, unrotated, scale 1"),
    valid: Valid::Text("see below"),
    doc: "The target's pose over time.",
    ..K
};

/// `target[].strength`: multiplier of the attraction towards this target, 0
/// to 100; default 1.
pub const TARGET_STRENGTH: Key = Key {
    key: "target[].strength",
    ty: "float",
    default: Def::Float(1.0),
    valid: from_to(0.0, MAX_STRENGTH),
    doc: "Multiplier of the pull towards this target, times the keyframes' `strength` and the `strength_map`: 0 releases the smoke (nothing pulls it; forces and turbulence carry it), 1 is the paper's attraction. See [Strength](#strength).",
    ..K
};
/// `[target.strength_map]`: a per-particle strength multiplier; default none.
pub const TARGET_STRENGTH_MAP: Key = Key {
    key: "target[].strength_map",
    ty: "table",
    default: Def::Text("none: every particle alike"),
    valid: Valid::Text("see [below](#targetstrength_map)"),
    doc: "Each target particle's own multiplier, from where it was sampled in the target's local coordinates.",
    ..K
};

// ---- [[target.mesh_keyframe]] ----

/// `target[].mesh_keyframe[].frame`: the frame these positions are reached,
/// strictly increasing; required.
pub const MESH_KEYFRAME_FRAME: Key = Key {
    key: "target[].mesh_keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within a target"),
    doc: "The frame these positions are reached.",
    ..K
};
/// `target[].mesh_keyframe[].file`: the OBJ of the vertex positions at that
/// frame, the rest mesh's topology; required.
pub const MESH_KEYFRAME_FILE: Key = Key {
    key: "target[].mesh_keyframe[].file",
    ty: "string (path)",
    valid: Valid::Text("an OBJ with the rest mesh's vertices (as many `v` lines) and faces"),
    doc:
        "The vertex positions at that frame (relative to the scene file). Only positions may differ from the rest mesh.",
    ..K
};

// ---- [[target.keyframe]] ----

/// `target[].keyframe[].frame`: the frame this pose is reached, strictly
/// increasing; required.
pub const KEYFRAME_FRAME: Key = Key {
    key: "target[].keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within a target"),
    doc: "The frame this pose is reached.",
    ..K
};
/// `target[].keyframe[].position`: where the shape's local origin goes, finite;
/// default the origin.
pub const KEYFRAME_POSITION: Key = Key {
    key: "target[].keyframe[].position",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: FINITE,
    doc: "Where the shape's local origin goes.",
    ..K
};
/// `target[].keyframe[].rotation`: Euler angles in degrees, about x, then y,
/// then z, finite; default unrotated.
pub const KEYFRAME_ROTATION: Key = Key {
    key: "target[].keyframe[].rotation",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: FINITE,
    doc: "Euler angles in **degrees**, applied about the x axis first, then y, then z (the quaternion Rz·Ry·Rx).",
    ..K
};
/// `target[].keyframe[].scale`: uniform scale of the shape, greater than 0 and
/// at most 100; default 1.
pub const KEYFRAME_SCALE: Key = Key {
    key: "target[].keyframe[].scale",
    ty: "float",
    default: Def::Float(1.0),
    valid: above_to(0.0, 100.0),
    doc: "Uniform scale of the shape.",
    ..K
};

/// `target[].keyframe[].strength`: the target's strength multiplier at this
/// frame, 0 to 100; default 1.
pub const KEYFRAME_STRENGTH: Key = Key {
    key: "target[].keyframe[].strength",
    ty: "float",
    default: Def::Float(1.0),
    valid: from_to(0.0, MAX_STRENGTH),
    doc: "Multiplier of the target's `strength` at this frame: linear between keyframes, held before the first and after the last. A keyframe is a whole pose: one added to change the strength repeats the position, rotation and scale it should keep.",
    ..K
};

// ---- [target.strength_map] ----

/// `target[].strength_map.kind`: `"ramp"` or `"vertex_color"`; required.
pub const STRENGTH_MAP_KIND: Key = Key {
    key: "target[].strength_map.kind",
    ty: "`\"ramp\"` or `\"vertex_color\"`",
    doc: "`\"ramp\"`: linear along an axis of the target's local coordinates. `\"vertex_color\"` (mesh targets): the red of the OBJ's vertex colours at the nearest point of the surface.",
    ..K
};
/// `target[].strength_map.axis`: the ramp's direction in local coordinates; required.
pub const STRENGTH_MAP_AXIS: Key = Key {
    key: "target[].strength_map.axis",
    ty: "`[f, f, f]`",
    valid: Valid::Direction,
    doc: "The ramp's direction in the target's **local** coordinates (normalised: only its direction matters).",
    default: Def::Text("—"),
    when: "ramp: *required*; vertex_color: not allowed",
    ..K
};
/// `target[].strength_map.from`: where along the axis the ramp starts; required.
pub const STRENGTH_MAP_FROM: Key = Key {
    key: "target[].strength_map.from",
    ty: "float",
    valid: FINITE,
    doc: "Where the ramp starts: a local position's component along the unit axis (local units).",
    default: Def::Text("—"),
    when: "ramp: *required*; vertex_color: not allowed",
    ..K
};
/// `target[].strength_map.to`: where it ends, not equal to `from`; required.
pub const STRENGTH_MAP_TO: Key = Key {
    key: "target[].strength_map.to",
    ty: "float",
    valid: FINITE,
    also: "; not equal to `from`",
    doc: "Where the ramp ends (it may be below `from`: the ramp then runs the other way).",
    default: Def::Text("—"),
    when: "ramp: *required*; vertex_color: not allowed",
    ..K
};
/// `target[].strength_map.values`: the multiplier at `from` and at `to`; required.
pub const STRENGTH_MAP_VALUES: Key = Key {
    key: "target[].strength_map.values",
    ty: "`[f, f]`",
    default: Def::Text("vertex_color: `[0, 1]`"),
    when: "ramp: *required*",
    valid: Valid::Text("two numbers, each 0 to 100"),
    doc: "Ramp: the multiplier at `from` and at `to`: linear between, clamped beyond (so `[1, 0]` holds the `from` end and frees the `to` end). Vertex colour: the multiplier at red 0 and at red 1, linear between.",
    ..K
};

// ---- [[force]] ----

const VELOCITY_RANGE: Valid = from_to(-1e4, 1e4);

/// `force[].kind`: `"wind"`, `"buoyancy"` or `"curl_noise"`; required.
pub const FORCE_KIND: Key = Key {
    key: "force[].kind",
    ty: "`\"wind\"`, `\"buoyancy\"` or `\"curl_noise\"`",
    doc: "What the force is; it decides which keys below it takes.",
    ..K
};
/// `force[].velocity`: the wind's velocity; required for wind.
pub const FORCE_VELOCITY: Key = Key {
    key: "force[].velocity",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "wind: *required*",
    valid: VELOCITY_RANGE,
    doc: "The wind's velocity (domain units per second).",
    ..K
};
/// `force[].drag`: the rate the smoke's velocity relaxes to the wind's; default 1.
pub const FORCE_DRAG: Key = Key {
    key: "force[].drag",
    ty: "float",
    default: Def::Float(1.0),
    when: "wind only",
    valid: from_to(0.0, 1000.0),
    unit: "(per second)",
    doc: "**k**: the smoke's velocity relaxes to the wind's at this rate, v ← w + (v − w)·e^(−k·dt) (exact, so stable for any k): after 1/k seconds a released smoke has gone 63% of the way to the wind's speed.",
    ..K
};
/// `force[].acceleration`: buoyancy's acceleration; required for buoyancy.
pub const FORCE_ACCELERATION: Key = Key {
    key: "force[].acceleration",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "buoyancy: *required*",
    valid: VELOCITY_RANGE,
    doc: "The acceleration (domain units per second²), v ← v + a·dt; `[0, 2, 0]`: hot smoke rises.",
    ..K
};
/// `force[].amplitude`: curl noise's RMS speed; default 0.2.
pub const FORCE_AMPLITUDE: Key = Key {
    key: "force[].amplitude",
    ty: "float",
    default: Def::Float(0.2),
    when: "curl_noise only",
    valid: from_to(0.0, 1000.0),
    doc: "The flow's RMS speed (domain units per second), over space and at every moment.",
    ..K
};
/// `force[].scale`: curl noise's feature size; default 0.25.
pub const FORCE_SCALE: Key = Key {
    key: "force[].scale",
    ty: "float",
    default: Def::Float(0.25),
    when: "curl_noise only",
    valid: range(Lo::AtLeast(Bound::Cells(2.0)), Bound::Extent(10.0)),
    doc: "The feature size (domain units): the noise's lattice spacing, so eddies are about this wide. At least two cells, so the grid resolves it (`wisp accuracy` measures how well).",
    ..K
};
/// `force[].speed`: how often curl noise changes pattern; default 0.5.
pub const FORCE_SPEED: Key = Key {
    key: "force[].speed",
    ty: "float",
    default: Def::Float(0.5),
    when: "curl_noise only",
    valid: from_to(0.0, 1000.0),
    also: "; `frames` · `dt` · `speed` below 2²⁴",
    unit: "(per second)",
    doc: "How fast the pattern changes: one independent pattern per 1/speed seconds, blended smoothly between (0: a steady flow).",
    ..K
};
/// `[force.region]`: where the force acts; default everywhere.
pub const FORCE_REGION: Key = Key {
    key: "force[].region",
    ty: "table",
    default: Def::Text("none: everywhere"),
    valid: Valid::Text("see [below](#forceregion)"),
    doc: "Where the force acts: fully inside, fading to nothing over `falloff` outside.",
    ..K
};
/// `[[force.keyframe]]`: the force's strength over time; default 1 throughout.
pub const FORCE_KEYFRAME: Key = Key {
    key: "force[].keyframe",
    ty: "array of tables",
    default: Def::Text("none: strength 1 throughout"),
    valid: Valid::Text("see [below](#forcekeyframe)"),
    doc: "The force's strength multiplier over time.",
    ..K
};

// ---- [force.region] ----

/// `force[].region.shape`: `"box"` or `"sphere"`; required.
pub const REGION_SHAPE: Key = Key {
    key: "force[].region.shape",
    ty: "`\"box\"` or `\"sphere\"`",
    doc: "The region's solid (axis-aligned, in domain coordinates).",
    ..K
};
/// `force[].region.center`: the region's centre; required.
pub const REGION_CENTER: Key = Key {
    key: "force[].region.center",
    ty: "`[f, f, f]`",
    valid: Valid::Near(10.0),
    doc: "Its centre (domain units).",
    ..K
};
/// `force[].region.size`: a box region's full extents; required for a box.
pub const REGION_SIZE: Key = Key {
    key: "force[].region.size",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "box: *required*; sphere: not allowed",
    valid: POSITIVE,
    part: "extent",
    doc: "**Full** extents of the box.",
    ..K
};
/// `force[].region.radius`: a sphere region's radius; required for a sphere.
pub const REGION_RADIUS: Key = Key {
    key: "force[].region.radius",
    ty: "float",
    default: Def::Text("none"),
    when: "sphere: *required*; box: not allowed",
    valid: POSITIVE,
    doc: "Radius of the ball.",
    ..K
};
/// `force[].region.falloff`: how far outside the force fades; default 0.
pub const REGION_FALLOFF: Key = Key {
    key: "force[].region.falloff",
    ty: "float",
    default: Def::Float(0.0),
    valid: range(Lo::AtLeast(Bound::Num(0.0)), Bound::Extent(10.0)),
    doc: "Distance outside the region over which the force fades to 0, smoothly (weight 3s² − 2s³, s = 1 − distance/falloff); 0: a hard edge. Curl noise stays divergence-free across a falloff, not across a hard edge.",
    ..K
};

// ---- [[force.keyframe]] ----

/// `force[].keyframe[].frame`: the frame; required, strictly increasing.
pub const FORCE_KEYFRAME_FRAME: Key = Key {
    key: "force[].keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within a force"),
    doc: "The frame this strength is reached.",
    ..K
};
/// `force[].keyframe[].strength`: the force's multiplier there, 0 to 1000; default 1.
pub const FORCE_KEYFRAME_STRENGTH: Key = Key {
    key: "force[].keyframe[].strength",
    ty: "float",
    default: Def::Float(1.0),
    valid: from_to(0.0, 1000.0),
    doc: "Multiplier of the force: linear between keyframes, held before the first and after the last.",
    ..K
};

// ---- [[collider]] ----

/// `collider[].shape`: the solid, as a target's; required.
pub const COLLIDER_SHAPE: Key = Key {
    key: "collider[].shape",
    ty: "`\"sphere\"`, `\"box\"`, `\"torus\"`, `\"capsule\"` or `\"mesh\"`",
    doc: "The solid, in the collider's local coordinates (as a target's; a mesh's are its OBJ's).",
    ..K
};
/// `collider[].radius`: sphere or capsule radius.
pub const COLLIDER_RADIUS: Key = Key {
    key: "collider[].radius",
    ty: "float",
    default: Def::Text("none"),
    when: "sphere, capsule: *required*",
    valid: POSITIVE,
    doc: "Sphere radius; capsule radius.",
    ..K
};
/// `collider[].size`: a box's full extents.
pub const COLLIDER_SIZE: Key = Key {
    key: "collider[].size",
    ty: "`[f, f, f]`",
    default: Def::Text("none"),
    when: "box: *required*",
    valid: POSITIVE,
    part: "extent",
    doc: "Box **full** extents (local x, y, z). A wall thinner than a cell still holds the smoke back.",
    ..K
};
/// `collider[].major_radius`: torus ring radius.
pub const COLLIDER_MAJOR_RADIUS: Key = Key {
    key: "collider[].major_radius",
    ty: "float",
    default: Def::Text("none"),
    when: "torus: *required*",
    valid: POSITIVE,
    doc: "Torus ring radius (centre of the tube).",
    ..K
};
/// `collider[].minor_radius`: torus tube radius, less than `major_radius`.
pub const COLLIDER_MINOR_RADIUS: Key = Key {
    key: "collider[].minor_radius",
    ty: "float",
    default: Def::Text("none"),
    when: "torus: *required*",
    valid: POSITIVE,
    also: ", less than `major_radius`",
    doc: "Torus tube radius.",
    ..K
};
/// `collider[].half_length`: half a capsule's segment.
pub const COLLIDER_HALF_LENGTH: Key = Key {
    key: "collider[].half_length",
    ty: "float",
    default: Def::Text("none"),
    when: "capsule: *required*",
    valid: POSITIVE,
    doc: "Half the length of the capsule's segment (along local y).",
    ..K
};
/// `collider[].mesh`: a mesh collider's OBJ.
pub const COLLIDER_MESH: Key = Key {
    key: "collider[].mesh",
    ty: "string (path)",
    default: Def::Text("none"),
    when: "mesh: *required*; other shapes: not allowed",
    valid: Valid::Text("an OBJ file with at least one non-degenerate face, vertices finite and within ±10⁹, closed enough to have an inside"),
    doc: "The mesh, relative to the scene file's directory (or absolute), read and repaired as a mesh target's. See [Mesh colliders](#mesh-colliders).",
    ..K
};
/// `[[collider.mesh_keyframe]]`: a deforming mesh collider.
pub const COLLIDER_MESH_KEYFRAME: Key = Key {
    key: "collider[].mesh_keyframe",
    ty: "array of tables",
    default: Def::Text("none"),
    when: "mesh only",
    valid: Valid::Text("see [below](#collidermesh_keyframe)"),
    doc: "Vertex positions over time: a deforming mesh, blended linearly between keyframes as a mesh target's; the smoke moves with its surface.",
    ..K
};
/// `collider[].sdf_cells`: the mesh's signed-distance lattice resolution.
pub const COLLIDER_SDF_CELLS: Key = Key {
    key: "collider[].sdf_cells",
    ty: "integer (u32)",
    default: Def::Int(64),
    when: "mesh only",
    valid: from_to(8.0, 192.0),
    unit: "lattice cells along the mesh box's longest side",
    also: "; every mesh collider's lattice together at most 128 MiB (16 bytes a node; a lattice has `sdf_cells` + 1 + 2 × 3 to 8 nodes along the box's longest side)",
    doc: "How finely the mesh's signed distance is sampled: the kernels interpolate it trilinearly, so particles can end up to about the interpolation error inside the exact surface. `wisp accuracy` measures it (knob `collider_sdf`).",
    ..K
};
/// `[[collider.keyframe]]`: the collider's pose over time.
pub const COLLIDER_KEYFRAME: Key = Key {
    key: "collider[].keyframe",
    ty: "array of tables",
    default: Def::Text("one keyframe at frame 0, at the origin, unrotated, scale 1"),
    valid: Valid::Text("see [below](#colliderkeyframe)"),
    doc: "The collider's pose over time (rigid motion and uniform scale); its velocity comes from the pose's change between frames.",
    ..K
};
/// `collider[].slip`: `"free"` (default) or `"stick"`.
pub const COLLIDER_SLIP: Key = Key {
    key: "collider[].slip",
    ty: "`\"free\"` or `\"stick\"`",
    default: Def::Word("free"),
    doc: "At the surface, relative to the collider's own velocity: `free` removes the velocity into the surface (the smoke slides along it), `stick` all of it (the smoke moves with the collider). See [How a collider enters the step](#how-a-collider-enters-the-step).",
    ..K
};

// ---- [[collider.mesh_keyframe]] ----

/// `collider[].mesh_keyframe[].frame`: strictly increasing; required.
pub const COLLIDER_MESH_KEYFRAME_FRAME: Key = Key {
    key: "collider[].mesh_keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within a collider"),
    doc: "The frame these positions are reached.",
    ..K
};
/// `collider[].mesh_keyframe[].file`: the OBJ of the vertex positions at that frame.
pub const COLLIDER_MESH_KEYFRAME_FILE: Key = Key {
    key: "collider[].mesh_keyframe[].file",
    ty: "string (path)",
    valid: Valid::Text("an OBJ with the collider mesh's vertices (as many `v` lines) and faces"),
    doc: "The vertex positions at that frame (relative to the scene file). Only positions may differ from `mesh`.",
    ..K
};

// ---- [[collider.keyframe]] ----

/// `collider[].keyframe[].frame`: strictly increasing; required.
pub const COLLIDER_KEYFRAME_FRAME: Key = Key {
    key: "collider[].keyframe[].frame",
    ty: "integer (u32)",
    valid: Valid::Text("strictly increasing within a collider"),
    doc: "The frame this pose is reached.",
    ..K
};
/// `collider[].keyframe[].position`: where the local origin goes.
pub const COLLIDER_KEYFRAME_POSITION: Key = Key {
    key: "collider[].keyframe[].position",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: Valid::Near(10.0),
    doc: "Where the shape's local origin goes.",
    ..K
};
/// `collider[].keyframe[].rotation`: Euler angles in degrees.
pub const COLLIDER_KEYFRAME_ROTATION: Key = Key {
    key: "collider[].keyframe[].rotation",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0; 3]),
    valid: FINITE,
    doc: "Euler angles in **degrees**, about x first, then y, then z (as a target's).",
    ..K
};
/// `collider[].keyframe[].scale`: uniform scale.
pub const COLLIDER_KEYFRAME_SCALE: Key = Key {
    key: "collider[].keyframe[].scale",
    ty: "float",
    default: Def::Float(1.0),
    valid: above_to(0.0, 100.0),
    doc: "Uniform scale of the shape.",
    ..K
};

// ---- [render] ----

const TEXTURE_LIMIT: &str = ", and at most the adapter's texture size limit";

/// `render.width`: image width in pixels, 16 to 8192 (and the adapter's texture
/// limit); default 640.
pub const RENDER_WIDTH: Key = Key {
    key: "render.width",
    ty: "integer (u32)",
    default: Def::Int(640),
    valid: from_to(16.0, 8192.0),
    unit: "pixels",
    also: TEXTURE_LIMIT,
    doc: "Image width in pixels.",
    ..K
};
/// `render.height`: image height in pixels, 16 to 8192 (and the adapter's
/// texture limit); default 480.
pub const RENDER_HEIGHT: Key = Key {
    key: "render.height",
    ty: "integer (u32)",
    default: Def::Int(480),
    valid: from_to(16.0, 8192.0),
    unit: "pixels",
    also: TEXTURE_LIMIT,
    doc: "Image height in pixels.",
    ..K
};
/// `render.camera_position`: where the camera is, within 1000 longest extents
/// of the domain's centre; default (0, 0.4, 3.4).
pub const RENDER_CAMERA_POSITION: Key = Key {
    key: "render.camera_position",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0, 0.4, 3.4]),
    valid: Valid::Near(CAMERA_REACH),
    doc: "Where the camera is (domain units).",
    ..K
};
/// `render.camera_look_at`: the point the camera looks at, within 1000 longest
/// extents of the centre and not the camera's position; default the origin.
pub const RENDER_CAMERA_LOOK_AT: Key = Key {
    key: "render.camera_look_at",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.0, 0.0, 0.0]),
    valid: Valid::Near(CAMERA_REACH),
    also: "; not equal to `camera_position`",
    doc: "The point the camera looks at. Equal to `camera_position` (closer than 10⁻⁶), the camera \"looks nowhere\" and the scene is rejected.",
    ..K
};
/// `render.camera_fov`: vertical field of view, 1 to 170 degrees; default 40.
pub const RENDER_CAMERA_FOV: Key = Key {
    key: "render.camera_fov",
    ty: "float",
    default: Def::Float(40.0),
    valid: from_to(1.0, 170.0),
    unit: "degrees",
    doc: "**Vertical** field of view, degrees (the horizontal one follows from `width` / `height`).",
    ..K
};
/// `render.light_direction`: the direction light travels, finite and non-zero;
/// default (−0.5, −1, −0.4).
pub const RENDER_LIGHT_DIRECTION: Key = Key {
    key: "render.light_direction",
    ty: "`[f, f, f]`",
    default: Def::Vec3([-0.5, -1.0, -0.4]),
    valid: Valid::Direction,
    doc: "The direction light **travels** (from the light into the scene, so the default comes from above); only its direction matters. The light is directional (parallel rays).",
    ..K
};
/// `render.shadow_resolution`: shadow-map texels per side, a power of two from
/// 64 to 4096; default 1024.
pub const RENDER_SHADOW_RESOLUTION: Key = Key {
    key: "render.shadow_resolution",
    ty: "integer (u32)",
    default: Def::Int(1024),
    valid: Valid::Range {
        lo: Lo::AtLeast(Bound::Num(64.0)),
        hi: Some(Bound::Num(4096.0)),
        form: Form::PowerOfTwo,
    },
    also: TEXTURE_LIMIT,
    doc: "Shadow-map texels per side.",
    ..K
};
/// `render.shadow_kernel`: K of the K × K occlusion neighbourhood, odd, 1 to
/// 15; default 7.
pub const RENDER_SHADOW_KERNEL: Key = Key {
    key: "render.shadow_kernel",
    ty: "integer (u32)",
    default: Def::Int(7),
    valid: Valid::Range {
        lo: Lo::AtLeast(Bound::Num(1.0)),
        hi: Some(Bound::Num(15.0)),
        form: Form::Odd,
    },
    doc: "**K**: each marker counts occluders in the K × K texels around its own.",
    ..K
};
/// `render.depth_bits`: bits of the depth keys the back-to-front sort compares,
/// 8 to 32; default 32.
pub const RENDER_DEPTH_BITS: Key = Key {
    key: "render.depth_bits",
    ty: "integer (u32)",
    default: Def::Int(32),
    valid: from_to(8.0, 32.0),
    doc: "Bits of the camera depth keys the back-to-front sort compares (one radix pass per 8 bits, so 8 bits sort in one pass, 32 in four). Below 32 the key is the depth in steps of R · 2^(4 − bits) (R the grid's half-diagonal): markers closer in depth than that keep their index order.",
    ..K
};
/// `render.shadow_smoothing`: temporal smoothing of each marker's shadow, 0 to
/// 0.99; default 0.6.
pub const RENDER_SHADOW_SMOOTHING: Key = Key {
    key: "render.shadow_smoothing",
    ty: "float",
    default: Def::Float(0.6),
    valid: from_to(0.0, 0.99),
    doc: "**a**: temporal smoothing of each marker's shadow, s ← a · s + (1 − a) · new. 0 keeps no history (the shadow flickers with the jitter); near 1 it averages over many frames and lags behind motion.",
    ..K
};
/// `render.shadow_strength`: how dark a fully shadowed marker is, 0 (no
/// shadows) to 1 (black); default 0.85.
pub const RENDER_SHADOW_STRENGTH: Key = Key {
    key: "render.shadow_strength",
    ty: "float",
    default: Def::Float(0.85),
    valid: UNIT,
    doc: "How dark a fully shadowed marker is: 0 no shadows, 1 black.",
    ..K
};
/// `render.particle_size`: particle radius in domain units, 0.00001 to 0.1 ×
/// the longest extent; default 0.008.
pub const RENDER_PARTICLE_SIZE: Key = Key {
    key: "render.particle_size",
    ty: "float",
    default: Def::Float(0.008),
    valid: range(Lo::AtLeast(Bound::Num(1e-5)), Bound::Extent(0.1)),
    doc: "Particle radius in domain units; its size on screen follows perspective. Also sets the shadow bias (two radii).",
    ..K
};
/// `render.opacity`: each sprite's peak opacity, 0.001 to 1; default 0.25.
pub const RENDER_OPACITY: Key = Key {
    key: "render.opacity",
    ty: "float",
    default: Def::Float(0.25),
    valid: from_to(1e-3, 1.0),
    doc: "Each sprite's peak opacity (at its centre).",
    ..K
};
/// `render.color`: RGB of a fully lit particle, each channel 0 to 1; default
/// (0.92, 0.92, 0.95).
pub const RENDER_COLOR: Key = Key {
    key: "render.color",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.92, 0.92, 0.95]),
    valid: UNIT,
    part: "channel",
    doc: "RGB of a fully lit particle; in a coloured scene (an `[[emitter]]` with a `color`), the colour of the markers of emitters without one.",
    ..K
};
/// `render.background`: RGB the image is cleared to, each channel 0 to 1;
/// default (0.04, 0.05, 0.07).
pub const RENDER_BACKGROUND: Key = Key {
    key: "render.background",
    ty: "`[f, f, f]`",
    default: Def::Vec3([0.04, 0.05, 0.07]),
    valid: UNIT,
    part: "channel",
    doc: "RGB the image is cleared to.",
    ..K
};

// ---- [export] ----

/// `export.vdb_cells`: voxels of the exported density along the longest axis, 8
/// to 1024 (at most 2²⁵ voxels); default the domain's `cells`.
pub const EXPORT_VDB_CELLS: Key = Key {
    key: "export.vdb_cells",
    ty: "integer (u32)",
    default: Def::Text("the domain's `cells`"),
    valid: from_to(8.0, 1024.0),
    also: "; at most 2²⁵ voxels in all (whole 8³ blocks)",
    unit: "voxels along the longest axis",
    doc: "Resolution of the exported `density` grid: voxels along the domain's longest axis (cubic voxels). Finer than the simulation grid works; the markers are splatted again at this resolution.",
    ..K
};
/// `export.vdb_velocity`: also export the markers' velocity as a vec3 grid
/// `vel`; default false.
pub const EXPORT_VDB_VELOCITY: Key = Key {
    key: "export.vdb_velocity",
    ty: "bool",
    default: Def::Bool(false),
    doc: "Also write the velocity the markers move with as a vec3 grid `vel` (at the simulation grid's resolution).",
    ..K
};
/// `export.vdb_density_scale`: multiplies the exported density, greater than 0
/// and at most 10⁶; default 1.
pub const EXPORT_VDB_DENSITY_SCALE: Key = Key {
    key: "export.vdb_density_scale",
    ty: "float",
    default: Def::Float(1.0),
    valid: Valid::Range {
        lo: Lo::Above(Bound::Num(0.0)),
        hi: Some(Bound::Num(1e6)),
        form: Form::Any,
    },
    doc: "Multiplies the exported density. At 1, density 1 is all the scene's markers spread evenly through one eighth of the domain (see `docs/volumes.md`).",
    ..K
};
/// `export.vdb_compression`: how leaf values are stored, `"zlib"` (default) or
/// `"none"`.
pub const EXPORT_VDB_COMPRESSION: Key = Key {
    key: "export.vdb_compression",
    ty: "string",
    default: Def::Word("zlib"),
    valid: Valid::Text("`\"zlib\"` or `\"none\"`"),
    doc: "How leaf values are stored: zlib-compressed (OpenVDB's reader accepts it) or raw.",
    ..K
};
/// `export.vdb_half`: store values as 16-bit half floats; default false.
pub const EXPORT_VDB_HALF: Key = Key {
    key: "export.vdb_half",
    ty: "bool",
    default: Def::Bool(false),
    doc: "Store values as 16-bit half floats (about half the size; values beyond ±65504 are refused).",
    ..K
};
/// `export.vdb_color`: also export the markers' colour as a vec3 grid
/// `color`; default false; needs an emitter with a `color`.
pub const EXPORT_VDB_COLOR: Key = Key {
    key: "export.vdb_color",
    ty: "bool",
    default: Def::Bool(false),
    valid: Valid::Text("needs an `[[emitter]]` with a `color`"),
    doc: "Also write the markers' colour as a vec3 grid `color` (the mean colour of the markers near each voxel, 0 to 1, where `density` is active): the name Blender's smoke simulations give their colour grid, which its Principled Volume takes as *Color Attribute*; Houdini's name for colour is `Cd` (see `docs/volumes.md`).",
    ..K
};

/// Every key, table by table in the docs' order.
pub static ALL: &[&Key] = &[
    &NAME,
    &SEED,
    &FRAMES,
    &DT,
    &INTEGRATOR,
    &DOMAIN,
    &EMITTER,
    &CONTROL,
    &REDISTRIBUTE,
    &TURBULENCE,
    &TARGET,
    &FORCE,
    &COLLIDER,
    &RENDER,
    &EXPORT,
    &DOMAIN_MIN,
    &DOMAIN_MAX,
    &DOMAIN_CELLS,
    &EMITTER_SHAPE,
    &EMITTER_CENTER,
    &EMITTER_SIZE,
    &EMITTER_RADIUS,
    &EMITTER_MARKERS,
    &EMITTER_START_FRAME,
    &EMITTER_RATE,
    &EMITTER_COLOR,
    &EMITTER_VELOCITY,
    &EMITTER_NORMAL_SPEED,
    &EMITTER_MESH,
    &EMITTER_FROM,
    &EMITTER_MESH_KEYFRAME,
    &EMITTER_KEYFRAME,
    &EMITTER_MESH_KEYFRAME_FRAME,
    &EMITTER_MESH_KEYFRAME_FILE,
    &EMITTER_KEYFRAME_FRAME,
    &EMITTER_KEYFRAME_POSITION,
    &EMITTER_KEYFRAME_ROTATION,
    &EMITTER_KEYFRAME_SCALE,
    &CONTROL_COUNT,
    &CONTROL_MARKER_RADIUS,
    &CONTROL_CONTROL_RADIUS,
    &CONTROL_PLACEMENT,
    &CONTROL_DARTS,
    &CONTROL_DENSITY_RATIO,
    &CONTROL_SWAPS,
    &CONTROL_SWAP_PAIRS,
    &CONTROL_ATTRACTION,
    &CONTROL_ATTRACTION_OFFSET,
    &CONTROL_ATTRACTION_RAMP,
    &CONTROL_DAMPING,
    &CONTROL_VELOCITY_RADIUS,
    &REDISTRIBUTE_ENABLED,
    &REDISTRIBUTE_COUNT,
    &REDISTRIBUTE_EPSILON,
    &REDISTRIBUTE_TRIES,
    &TURBULENCE_CAPACITY,
    &TURBULENCE_RADIUS,
    &TURBULENCE_RADIUS_SPREAD,
    &TURBULENCE_MAGNITUDE,
    &TURBULENCE_MAGNITUDE_SPREAD,
    &TURBULENCE_MAX_MAGNITUDE,
    &TURBULENCE_SPAWN_DARTS,
    &TURBULENCE_SPAWN_DENSITY,
    &TURBULENCE_SPAWN_ENERGY,
    &TURBULENCE_REMOVE_DENSITY,
    &TURBULENCE_REMOVE_MAGNITUDE,
    &TURBULENCE_PSE_STRENGTH,
    &TURBULENCE_PSE_DISTANCE,
    &TURBULENCE_SPINNING,
    &TURBULENCE_VELOCITY_BITS,
    &TARGET_SHAPE,
    &TARGET_FROM_FRAME,
    &TARGET_RADIUS,
    &TARGET_SIZE,
    &TARGET_MAJOR_RADIUS,
    &TARGET_MINOR_RADIUS,
    &TARGET_HALF_LENGTH,
    &TARGET_MESH,
    &TARGET_MESH_KEYFRAME,
    &TARGET_KEYFRAME,
    &TARGET_STRENGTH,
    &TARGET_STRENGTH_MAP,
    &MESH_KEYFRAME_FRAME,
    &MESH_KEYFRAME_FILE,
    &KEYFRAME_FRAME,
    &KEYFRAME_POSITION,
    &KEYFRAME_ROTATION,
    &KEYFRAME_SCALE,
    &KEYFRAME_STRENGTH,
    &STRENGTH_MAP_KIND,
    &STRENGTH_MAP_AXIS,
    &STRENGTH_MAP_FROM,
    &STRENGTH_MAP_TO,
    &STRENGTH_MAP_VALUES,
    &FORCE_KIND,
    &FORCE_VELOCITY,
    &FORCE_DRAG,
    &FORCE_ACCELERATION,
    &FORCE_AMPLITUDE,
    &FORCE_SCALE,
    &FORCE_SPEED,
    &FORCE_REGION,
    &FORCE_KEYFRAME,
    &REGION_SHAPE,
    &REGION_CENTER,
    &REGION_SIZE,
    &REGION_RADIUS,
    &REGION_FALLOFF,
    &FORCE_KEYFRAME_FRAME,
    &FORCE_KEYFRAME_STRENGTH,
    &COLLIDER_SHAPE,
    &COLLIDER_RADIUS,
    &COLLIDER_SIZE,
    &COLLIDER_MAJOR_RADIUS,
    &COLLIDER_MINOR_RADIUS,
    &COLLIDER_HALF_LENGTH,
    &COLLIDER_MESH,
    &COLLIDER_MESH_KEYFRAME,
    &COLLIDER_SDF_CELLS,
    &COLLIDER_KEYFRAME,
    &COLLIDER_SLIP,
    &COLLIDER_MESH_KEYFRAME_FRAME,
    &COLLIDER_MESH_KEYFRAME_FILE,
    &COLLIDER_KEYFRAME_FRAME,
    &COLLIDER_KEYFRAME_POSITION,
    &COLLIDER_KEYFRAME_ROTATION,
    &COLLIDER_KEYFRAME_SCALE,
    &RENDER_WIDTH,
    &RENDER_HEIGHT,
    &RENDER_CAMERA_POSITION,
    &RENDER_CAMERA_LOOK_AT,
    &RENDER_CAMERA_FOV,
    &RENDER_LIGHT_DIRECTION,
    &RENDER_SHADOW_RESOLUTION,
    &RENDER_SHADOW_KERNEL,
    &RENDER_DEPTH_BITS,
    &RENDER_SHADOW_SMOOTHING,
    &RENDER_SHADOW_STRENGTH,
    &RENDER_PARTICLE_SIZE,
    &RENDER_OPACITY,
    &RENDER_COLOR,
    &RENDER_BACKGROUND,
    &EXPORT_VDB_CELLS,
    &EXPORT_VDB_VELOCITY,
    &EXPORT_VDB_DENSITY_SCALE,
    &EXPORT_VDB_COMPRESSION,
    &EXPORT_VDB_HALF,
    &EXPORT_VDB_COLOR,
];

/// The key of that dotted name (`[]` for array indices).
pub fn key(name: &str) -> Option<&'static Key> {
    ALL.iter().copied().find(|k| k.key == name)
}
