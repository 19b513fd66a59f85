//! OpenVDB files, written by wisp's own code (no Rust crate writes VDB).
//!
//! What is written, and why each choice:
//! - **File format version 224** (`OPENVDB_FILE_VERSION` since OpenVDB 6; the one
//!   OpenVDB 10, 11 and 12 write and read), library version 10.0 in the header.
//! - Grids are `Tree_float_5_4_3` (`FloatGrid`) or `Tree_vec3s_5_4_3` (`Vec3SGrid`):
//!   the standard root → 32³ → 16³ → 8³-leaf tree that every reader (Blender,
//!   Houdini, OpenVDB's tools) knows. Only leaves holding an active voxel are
//!   written; no tiles (a smoke density is almost never constant over 8³ voxels).
//! - Background 0; inactive voxels are 0. Values are full 32-bit floats, so a
//!   reader gets back exactly the bits that were given; or, for a grid with
//!   [`SparseGrid::save_half`], 16-bit half floats (OpenVDB's "saved as half":
//!   the `_HalfFloat` type suffix, values rounded to nearest even, half the size).
//! - Per-grid compression flags: always "active values" (`COMPRESS_ACTIVE_MASK`:
//!   a node stores only its active values, since every inactive one is the
//!   background), plus zlib (`COMPRESS_ZIP`, through `flate2`) unless
//!   [`Compression::None`]. OpenVDB's own writer leaves zlib off for fog volumes
//!   but its reader decompresses any grid by the per-grid flag; the tests read
//!   zlib fog volumes back with OpenVDB 10's `vdb_print` and `pyopenvdb`.
//! - Each grid is placed in the world by a `UniformScaleTranslateMap`: index
//!   (i, j, k) maps to `origin + (i, j, k) · voxel_size`, the centre of that voxel.
//! - The output depends only on the input: the header's "UUID" is a hash of the
//!   rest of the file, so identical grids give identical bytes.
//!
//! [`write_density`] and [`write_density_sparse`] are the one-call library
//! functions; [`SparseGrid`] and [`encode`] build files of several grids.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::Path;

use crate::error::{Result, WispError};
use crate::grid::Grid;

/// `OPENVDB_FILE_VERSION` of the format written.
pub const FILE_VERSION: u32 = 224;
/// The OpenVDB library version recorded in the header.
pub const LIBRARY_VERSION: (u32, u32) = (10, 0);
const MAGIC: i64 = 0x5644_4220;
const COMPRESS_ZIP: u32 = 0x1;
const COMPRESS_ACTIVE_MASK: u32 = 0x2;
/// Node metadata byte: every inactive value is the background (`NO_MASK_OR_INACTIVE_VALS`).
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;

/// Voxels along one side of a leaf (8), a lower internal node (128) and an
/// upper internal node (4096) of the 5-4-3 tree.
const LEAF_DIM: i32 = 8;
const LOWER_DIM: i32 = 128;
const UPPER_DIM: i32 = 4096;
/// Voxels in a leaf.
pub const LEAF_VOXELS: usize = 512;

/// How node values are stored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    /// Active values only, raw.
    None,
    /// Active values only, each node's values one zlib stream.
    #[default]
    Zlib,
}

impl Compression {
    fn flags(self) -> u32 {
        match self {
            Compression::None => COMPRESS_ACTIVE_MASK,
            Compression::Zlib => COMPRESS_ACTIVE_MASK | COMPRESS_ZIP,
        }
    }

    /// OpenVDB's name for the flags (`compressionToString`), stored as `file_compression`.
    fn describe(self) -> &'static str {
        match self {
            Compression::None => "active values",
            Compression::Zlib => "zip + active values",
        }
    }
}

/// The grid class a reader sees (`class` metadata).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GridClass {
    Unknown,
    /// A density: zero outside, positive inside (Houdini and Blender's smoke).
    FogVolume,
}

impl GridClass {
    fn name(self) -> &'static str {
        match self {
            GridClass::Unknown => "unknown",
            GridClass::FogVolume => "fog volume",
        }
    }
}

/// A voxel value type wisp writes: `f32` (`FloatGrid`) or `[f32; 3]` (`Vec3SGrid`).
pub trait VoxelValue: Copy + PartialEq + std::fmt::Debug {
    /// The OpenVDB tree type name.
    const TREE_TYPE: &'static str;
    const ZERO: Self;
    const BYTES: usize;
    fn push_le(&self, out: &mut Vec<u8>);
    /// As 16-bit half floats (what a half-float grid stores).
    fn push_half_le(&self, out: &mut Vec<u8>);
    /// The value a reader gets back from a half-float grid.
    fn to_half(&self) -> Self;
    fn is_finite(&self) -> bool;
    /// True for the background value (±0 in every component).
    fn is_zero(&self) -> bool;
}

impl VoxelValue for f32 {
    const TREE_TYPE: &'static str = "Tree_float_5_4_3";
    const ZERO: Self = 0.0;
    const BYTES: usize = 4;
    fn push_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn push_half_le(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&half::f16::from_f32(*self).to_le_bytes());
    }
    fn to_half(&self) -> Self {
        half::f16::from_f32(*self).to_f32()
    }
    fn is_finite(&self) -> bool {
        f32::is_finite(*self)
    }
    fn is_zero(&self) -> bool {
        *self == 0.0
    }
}

impl VoxelValue for [f32; 3] {
    const TREE_TYPE: &'static str = "Tree_vec3s_5_4_3";
    const ZERO: Self = [0.0; 3];
    const BYTES: usize = 12;
    fn push_le(&self, out: &mut Vec<u8>) {
        for c in self {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    fn push_half_le(&self, out: &mut Vec<u8>) {
        for c in self {
            c.push_half_le(out);
        }
    }
    fn to_half(&self) -> Self {
        self.map(|c| c.to_half())
    }
    fn is_finite(&self) -> bool {
        self.iter().all(|c| c.is_finite())
    }
    fn is_zero(&self) -> bool {
        self.iter().all(|&c| c == 0.0)
    }
}

/// One 8³ leaf: which voxels are active and their values (offset
/// `(x & 7) << 6 | (y & 7) << 3 | (z & 7)`, z fastest, as OpenVDB stores them).
#[derive(Clone, Debug, PartialEq)]
struct Leaf<T> {
    mask: [u64; 8],
    values: [T; LEAF_VOXELS],
}

/// Offset of a voxel inside its leaf (OpenVDB's `LeafNode::coordToOffset`).
pub fn leaf_offset(ijk: [i32; 3]) -> usize {
    (((ijk[0] & 7) << 6) | ((ijk[1] & 7) << 3) | (ijk[2] & 7)) as usize
}

fn floor_to(v: [i32; 3], dim: i32) -> [i32; 3] {
    // Two's complement: clearing the low bits rounds towards −∞, as OpenVDB's keys do.
    v.map(|c| c & !(dim - 1))
}

/// A sparse grid: active voxels by integer index, and where the index grid
/// sits in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct SparseGrid<T: VoxelValue> {
    pub name: String,
    pub class: GridClass,
    /// Edge of a (cubic) voxel, world units.
    pub voxel_size: f64,
    /// World position of the centre of voxel (0, 0, 0).
    pub origin: [f64; 3],
    /// Extra metadata (overrides wisp's own entries of the same name).
    pub meta: Vec<(String, Meta)>,
    /// Store the values as 16-bit half floats (lossy: [`VoxelValue::to_half`]).
    pub save_half: bool,
    leaves: BTreeMap<[i32; 3], Box<Leaf<T>>>,
}

/// A metadata value (the OpenVDB types wisp uses).
#[derive(Clone, Debug, PartialEq)]
pub enum Meta {
    Str(String),
    Float(f32),
    Int64(i64),
    Bool(bool),
    Vec3i([i32; 3]),
}

impl Meta {
    fn type_name(&self) -> &'static str {
        match self {
            Meta::Str(_) => "string",
            Meta::Float(_) => "float",
            Meta::Int64(_) => "int64",
            Meta::Bool(_) => "bool",
            Meta::Vec3i(_) => "vec3i",
        }
    }

    fn value_bytes(&self) -> Vec<u8> {
        match self {
            Meta::Str(s) => s.as_bytes().to_vec(),
            Meta::Float(f) => f.to_le_bytes().to_vec(),
            Meta::Int64(i) => i.to_le_bytes().to_vec(),
            Meta::Bool(b) => vec![*b as u8],
            Meta::Vec3i(v) => v.iter().flat_map(|c| c.to_le_bytes()).collect(),
        }
    }
}

impl<T: VoxelValue> SparseGrid<T> {
    /// An empty grid. The name must be non-empty and printable; the voxel size
    /// positive and finite; the origin finite.
    pub fn new(name: &str, class: GridClass, voxel_size: f64, origin: [f64; 3]) -> Result<Self> {
        if name.is_empty() || name.chars().any(|c| c.is_control()) {
            return Err(WispError::invalid(
                "vdb grid name",
                format!("{name:?}"),
                "a non-empty name without control characters",
            ));
        }
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(WispError::invalid(
                "vdb voxel size",
                voxel_size,
                "a positive finite size",
            ));
        }
        if !origin.iter().all(|c| c.is_finite()) {
            return Err(WispError::invalid(
                "vdb origin",
                format!("{origin:?}"),
                "finite coordinates",
            ));
        }
        Ok(SparseGrid {
            name: name.to_string(),
            class,
            voxel_size,
            origin,
            meta: Vec::new(),
            save_half: false,
            leaves: BTreeMap::new(),
        })
    }

    /// A grid over `grid`'s cells from a dense array in wisp's layout (x fastest,
    /// then y, then z): cell (x, y, z) becomes voxel (x, y, z), centred where the
    /// cell is. Zero values are inactive (background); any other value is active.
    pub fn from_dense(name: &str, class: GridClass, grid: &Grid, values: &[T]) -> Result<Self> {
        if values.len() != grid.n_cells() {
            return Err(WispError::invalid(
                "vdb dense values",
                format!("{} values", values.len()),
                &format!("one per cell of the {} grid ({} cells)", grid.dims, grid.n_cells()),
            ));
        }
        let c = grid.cell_centre(glam::UVec3::ZERO);
        let mut g = SparseGrid::new(name, class, grid.cell as f64, [c.x as f64, c.y as f64, c.z as f64])?;
        for (i, v) in values.iter().enumerate() {
            if !v.is_zero() {
                let p = grid.coord(i);
                g.set([p.x as i32, p.y as i32, p.z as i32], *v)?;
            }
        }
        Ok(g)
    }

    /// Make voxel `ijk` active with `value` (finite; zero is allowed and stays active).
    pub fn set(&mut self, ijk: [i32; 3], value: T) -> Result<()> {
        if !value.is_finite() {
            return Err(WispError::invalid(
                "vdb voxel value",
                format!("{value:?} at {ijk:?}"),
                "finite values",
            ));
        }
        let leaf = self.leaves.entry(floor_to(ijk, LEAF_DIM)).or_insert_with(|| {
            Box::new(Leaf {
                mask: [0; 8],
                values: [T::ZERO; LEAF_VOXELS],
            })
        });
        let o = leaf_offset(ijk);
        leaf.mask[o >> 6] |= 1 << (o & 63);
        leaf.values[o] = value;
        Ok(())
    }

    /// Insert a whole leaf at `origin` (multiples of 8): `values` in leaf order
    /// ([`leaf_offset`]); zeros are inactive. A leaf with no active voxel is
    /// not stored. Fails if the leaf already holds voxels.
    pub fn insert_leaf(&mut self, origin: [i32; 3], values: &[T; LEAF_VOXELS]) -> Result<()> {
        if floor_to(origin, LEAF_DIM) != origin {
            return Err(WispError::invalid(
                "vdb leaf origin",
                format!("{origin:?}"),
                "multiples of 8",
            ));
        }
        if self.leaves.contains_key(&origin) {
            return Err(WispError::invalid(
                "vdb leaf origin",
                format!("{origin:?}"),
                "each leaf once",
            ));
        }
        let mut leaf = Box::new(Leaf {
            mask: [0; 8],
            values: [T::ZERO; LEAF_VOXELS],
        });
        for (o, v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(WispError::invalid(
                    "vdb voxel value",
                    format!("{v:?} in the leaf at {origin:?}"),
                    "finite values",
                ));
            }
            if !v.is_zero() {
                leaf.mask[o >> 6] |= 1 << (o & 63);
                leaf.values[o] = *v;
            }
        }
        if leaf.mask.iter().any(|&w| w != 0) {
            self.leaves.insert(origin, leaf);
        }
        Ok(())
    }

    /// The value of an active voxel, `None` for an inactive one.
    pub fn get(&self, ijk: [i32; 3]) -> Option<T> {
        let leaf = self.leaves.get(&floor_to(ijk, LEAF_DIM))?;
        let o = leaf_offset(ijk);
        (leaf.mask[o >> 6] >> (o & 63) & 1 == 1).then(|| leaf.values[o])
    }

    pub fn active_voxel_count(&self) -> u64 {
        self.leaves
            .values()
            .map(|l| l.mask.iter().map(|w| w.count_ones() as u64).sum::<u64>())
            .sum()
    }

    pub fn leaf_count(&self) -> usize {
        self.leaves.len()
    }

    /// Every active voxel and its value, leaf by leaf.
    pub fn active_voxels(&self) -> impl Iterator<Item = ([i32; 3], T)> + '_ {
        self.leaves.iter().flat_map(|(origin, leaf)| {
            (0..LEAF_VOXELS)
                .filter(|&o| leaf.mask[o >> 6] >> (o & 63) & 1 == 1)
                .map(move |o| {
                    let l = [(o >> 6) as i32, ((o >> 3) & 7) as i32, (o & 7) as i32];
                    ([origin[0] + l[0], origin[1] + l[1], origin[2] + l[2]], leaf.values[o])
                })
        })
    }

    /// Inclusive index bounds of the active voxels, `None` when there are none.
    pub fn active_bbox(&self) -> Option<([i32; 3], [i32; 3])> {
        let mut it = self.active_voxels().map(|(c, _)| c);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), c| {
            (
                [lo[0].min(c[0]), lo[1].min(c[1]), lo[2].min(c[2])],
                [hi[0].max(c[0]), hi[1].max(c[1]), hi[2].max(c[2])],
            )
        }))
    }
}

/// A grid of either value type, for [`encode`].
#[derive(Clone, Debug, PartialEq)]
pub enum AnyGrid {
    Float(SparseGrid<f32>),
    Vec3(SparseGrid<[f32; 3]>),
}

impl From<SparseGrid<f32>> for AnyGrid {
    fn from(g: SparseGrid<f32>) -> Self {
        AnyGrid::Float(g)
    }
}

impl From<SparseGrid<[f32; 3]>> for AnyGrid {
    fn from(g: SparseGrid<[f32; 3]>) -> Self {
        AnyGrid::Vec3(g)
    }
}

impl AnyGrid {
    pub fn name(&self) -> &str {
        match self {
            AnyGrid::Float(g) => &g.name,
            AnyGrid::Vec3(g) => &g.name,
        }
    }
}

/// The bytes of a `.vdb` file holding `grids` (names must differ).
pub fn encode(grids: &[AnyGrid], compression: Compression) -> Result<Vec<u8>> {
    for (i, g) in grids.iter().enumerate() {
        if grids[..i].iter().any(|h| h.name() == g.name()) {
            return Err(WispError::invalid(
                "vdb grid name",
                g.name(),
                "a different name for each grid",
            ));
        }
    }
    let mut out = Vec::new();
    // Header: magic, file format version, library version, "has grid offsets",
    // then a 36-character UUID filled in last.
    out.extend_from_slice(&MAGIC.to_le_bytes());
    out.extend_from_slice(&FILE_VERSION.to_le_bytes());
    out.extend_from_slice(&LIBRARY_VERSION.0.to_le_bytes());
    out.extend_from_slice(&LIBRARY_VERSION.1.to_le_bytes());
    out.push(1);
    let uuid_at = out.len();
    out.extend_from_slice(&[b'0'; 36]);
    let body_at = out.len();
    // File-level metadata.
    write_meta(&mut out, &[("creator".to_string(), Meta::Str(creator()))]);
    out.extend_from_slice(&(grids.len() as i32).to_le_bytes());
    for g in grids {
        match g {
            AnyGrid::Float(g) => write_grid(&mut out, g, compression)?,
            AnyGrid::Vec3(g) => write_grid(&mut out, g, compression)?,
        }
    }
    let uuid = uuid_of(&out[body_at..]);
    out[uuid_at..uuid_at + 36].copy_from_slice(uuid.as_bytes());
    Ok(out)
}

fn creator() -> String {
    format!("wisp {}", env!("CARGO_PKG_VERSION"))
}

/// A UUID-shaped tag from a 128-bit FNV-1a hash of `bytes` (OpenVDB only
/// compares it to tell files apart).
fn uuid_of(bytes: &[u8]) -> String {
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    for &b in bytes {
        h ^= b as u128;
        h = h.wrapping_mul(0x0000000001000000000000000000013B);
    }
    let s = format!("{h:032X}");
    format!(
        "{}-{}-{}-{}-{}",
        &s[0..8],
        &s[8..12],
        &s[12..16],
        &s[16..20],
        &s[20..32]
    )
}

fn write_string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// A `MetaMap`: count, then (name, type name, byte count, value) per entry.
fn write_meta(out: &mut Vec<u8>, entries: &[(String, Meta)]) {
    out.extend_from_slice(&(entries.len() as u32).to_le_bytes());
    for (name, m) in entries {
        write_string(out, name);
        write_string(out, m.type_name());
        let v = m.value_bytes();
        out.extend_from_slice(&(v.len() as u32).to_le_bytes());
        out.extend_from_slice(&v);
    }
}

/// A node's values as `writeCompressedValues` stores them with the active-mask
/// flag: the metadata byte, then only the active values, raw or as one zlib
/// chunk (i64 size, negative for stored-uncompressed, then the bytes). Half
/// floats: OpenVDB's `HalfWriter` writes nothing at all for no values.
fn write_values<T: VoxelValue>(out: &mut Vec<u8>, active: &[T], compression: Compression, half: bool) -> Result<()> {
    out.push(NO_MASK_OR_INACTIVE_VALS);
    if half && active.is_empty() {
        return Ok(());
    }
    let mut raw = Vec::with_capacity(active.len() * T::BYTES);
    for v in active {
        if half {
            v.push_half_le(&mut raw);
        } else {
            v.push_le(&mut raw);
        }
    }
    match compression {
        Compression::None => out.extend_from_slice(&raw),
        Compression::Zlib => {
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            let zipped = z
                .write_all(&raw)
                .and_then(|_| z.finish())
                .map_err(|e| WispError::invalid("vdb zlib", e, "compressible data"))?;
            // Like OpenVDB: keep the compressed form only when it is smaller.
            if zipped.len() < raw.len() {
                out.extend_from_slice(&(zipped.len() as i64).to_le_bytes());
                out.extend_from_slice(&zipped);
            } else {
                out.extend_from_slice(&(-(raw.len() as i64)).to_le_bytes());
                out.extend_from_slice(&raw);
            }
        }
    }
    Ok(())
}

fn write_mask(out: &mut Vec<u8>, words: &[u64]) {
    for w in words {
        out.extend_from_slice(&w.to_le_bytes());
    }
}

fn set_bit(words: &mut [u64], n: usize) {
    words[n >> 6] |= 1 << (n & 63);
}

/// Offset of a child in an internal node of `dim` voxels whose children span `child` voxels.
fn child_offset(ijk: [i32; 3], dim: i32, child: i32) -> usize {
    let log = (dim / child).trailing_zeros();
    let l = ijk.map(|c| ((c & (dim - 1)) / child) as usize);
    (l[0] << (2 * log)) | (l[1] << log) | l[2]
}

/// The tree's leaves grouped by upper node, then lower node, each level in
/// OpenVDB's order (child offset order = lexicographic origin order).
type Nodes = BTreeMap<[i32; 3], BTreeMap<[i32; 3], Vec<[i32; 3]>>>;

fn nodes_of<T: VoxelValue>(g: &SparseGrid<T>) -> Nodes {
    let mut upper: Nodes = BTreeMap::new();
    for &o in g.leaves.keys() {
        upper
            .entry(floor_to(o, UPPER_DIM))
            .or_default()
            .entry(floor_to(o, LOWER_DIM))
            .or_default()
            .push(o);
    }
    upper
}

fn write_grid<T: VoxelValue>(out: &mut Vec<u8>, g: &SparseGrid<T>, compression: Compression) -> Result<()> {
    // Grid descriptor: unique name, type, instance parent, then the absolute
    // positions of the grid, its buffers and its end (patched below).
    write_string(out, &g.name);
    let suffix = if g.save_half { "_HalfFloat" } else { "" };
    write_string(out, &format!("{}{suffix}", T::TREE_TYPE));
    write_string(out, "");
    let offsets_at = out.len();
    out.extend_from_slice(&[0u8; 24]);
    let grid_pos = out.len();

    out.extend_from_slice(&compression.flags().to_le_bytes());
    let count = g.active_voxel_count();
    let (lo, hi) = g.active_bbox().unwrap_or(([i32::MAX; 3], [i32::MIN; 3]));
    let mut meta = vec![
        ("class".to_string(), Meta::Str(g.class.name().to_string())),
        ("creator".to_string(), Meta::Str(creator())),
        ("file_bbox_max".to_string(), Meta::Vec3i(hi)),
        ("file_bbox_min".to_string(), Meta::Vec3i(lo)),
        (
            "file_compression".to_string(),
            Meta::Str(compression.describe().to_string()),
        ),
        ("file_voxel_count".to_string(), Meta::Int64(count as i64)),
        ("is_local_space".to_string(), Meta::Bool(false)),
        ("is_saved_as_half_float".to_string(), Meta::Bool(g.save_half)),
        ("name".to_string(), Meta::Str(g.name.clone())),
    ];
    if T::BYTES == 12 {
        // World-space vectors: no transform applies to them.
        meta.push(("vector_type".to_string(), Meta::Str("invariant".to_string())));
    }
    for (k, v) in &g.meta {
        match meta.iter_mut().find(|(n, _)| n == k) {
            Some(e) => e.1 = v.clone(),
            None => meta.push((k.clone(), v.clone())),
        }
    }
    write_meta(out, &meta);
    if g.save_half {
        if let Some((ijk, v)) = g.active_voxels().find(|(_, v)| !v.to_half().is_finite()) {
            return Err(WispError::invalid(
                "vdb half-float value",
                format!("{v:?} at {ijk:?} in grid {}", g.name),
                "magnitudes up to 65504 (the half-float range), or full floats",
            ));
        }
    }

    // Transform: UniformScaleTranslateMap stores translation, scale, voxel
    // size, 1/scale, 1/scale² and 1/(2·scale), each three doubles.
    write_string(out, "UniformScaleTranslateMap");
    let s = g.voxel_size;
    let inv = 1.0 / s;
    for v in [g.origin, [s; 3], [s.abs(); 3], [inv; 3], [inv * inv; 3], [inv / 2.0; 3]] {
        for c in v {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }

    // Topology: buffer count, root (background, tiles, children), then each
    // internal node's child and value masks and (inactive) tile values, and
    // each leaf's value mask.
    let nodes = nodes_of(g);
    out.extend_from_slice(&1i32.to_le_bytes());
    T::ZERO.push_le(out);
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&(nodes.len() as u32).to_le_bytes());
    for (uo, lowers) in &nodes {
        for c in uo {
            out.extend_from_slice(&c.to_le_bytes());
        }
        let mut child = vec![0u64; 512];
        for lo in lowers.keys() {
            set_bit(&mut child, child_offset(*lo, UPPER_DIM, LOWER_DIM));
        }
        write_mask(out, &child);
        write_mask(out, &[0u64; 512]);
        write_values::<T>(out, &[], compression, g.save_half)?;
        for leaves in lowers.values() {
            let mut child = vec![0u64; 64];
            for lf in leaves {
                set_bit(&mut child, child_offset(*lf, LOWER_DIM, LEAF_DIM));
            }
            write_mask(out, &child);
            write_mask(out, &[0u64; 64]);
            write_values::<T>(out, &[], compression, g.save_half)?;
            for lf in leaves {
                write_mask(out, &g.leaves[lf].mask);
            }
        }
    }

    // Buffers: per leaf, in the same order, its value mask again and its active values.
    let block_pos = out.len();
    let mut active = Vec::with_capacity(LEAF_VOXELS);
    for lowers in nodes.values() {
        for leaves in lowers.values() {
            for lf in leaves {
                let leaf = &g.leaves[lf];
                write_mask(out, &leaf.mask);
                active.clear();
                active.extend(
                    (0..LEAF_VOXELS)
                        .filter(|&o| leaf.mask[o >> 6] >> (o & 63) & 1 == 1)
                        .map(|o| leaf.values[o]),
                );
                write_values(out, &active, compression, g.save_half)?;
            }
        }
    }
    let end_pos = out.len();
    for (k, p) in [grid_pos, block_pos, end_pos].into_iter().enumerate() {
        out[offsets_at + 8 * k..offsets_at + 8 * k + 8].copy_from_slice(&(p as i64).to_le_bytes());
    }
    Ok(())
}

/// Write `grids` to `path` whole (temporary name, then rename).
pub fn write_file(path: &Path, grids: &[AnyGrid], compression: Compression) -> Result<()> {
    crate::export::write_atomic(path, &encode(grids, compression)?)
}

/// Write a VDB file holding one float grid named `density` (a fog volume)
/// from a dense array over `grid`'s cells (wisp's layout, x fastest): cell
/// (x, y, z) is voxel (x, y, z), centred where the cell is; zeros are
/// inactive. Values must be finite.
pub fn write_density(path: &Path, grid: &Grid, density: &[f32], compression: Compression) -> Result<()> {
    let g = SparseGrid::from_dense("density", GridClass::FogVolume, grid, density)?;
    write_file(path, &[g.into()], compression)
}

/// Write a VDB file holding one float grid named `density` (a fog volume)
/// from sparse voxels: each `(index, value)` is an active voxel (even a zero
/// value), voxel (i, j, k) centred at `origin + (i, j, k) · voxel_size`.
/// A voxel given twice, or a non-finite value, is an error.
pub fn write_density_sparse(
    path: &Path,
    voxel_size: f64,
    origin: [f64; 3],
    voxels: impl IntoIterator<Item = ([i32; 3], f32)>,
    compression: Compression,
) -> Result<()> {
    let mut g = SparseGrid::new("density", GridClass::FogVolume, voxel_size, origin)?;
    for (ijk, v) in voxels {
        if g.get(ijk).is_some() {
            return Err(WispError::invalid("vdb voxel", format!("{ijk:?}"), "each voxel once"));
        }
        g.set(ijk, v)?;
    }
    write_file(path, &[g.into()], compression)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{UVec3, Vec3};

    fn grid_of(points: &[([i32; 3], f32)]) -> SparseGrid<f32> {
        let mut g = SparseGrid::new("density", GridClass::FogVolume, 0.5, [0.0; 3]).unwrap();
        for &(c, v) in points {
            g.set(c, v).unwrap();
        }
        g
    }

    #[test]
    fn leaf_offsets_put_z_fastest() {
        assert_eq!(leaf_offset([0, 0, 1]), 1);
        assert_eq!(leaf_offset([0, 1, 0]), 8);
        assert_eq!(leaf_offset([1, 0, 0]), 64);
        assert_eq!(leaf_offset([-1, -1, -1]), 511);
        assert_eq!(leaf_offset([9, 10, 11]), (1 << 6) | (2 << 3) | 3);
    }

    #[test]
    fn keys_round_towards_minus_infinity() {
        assert_eq!(floor_to([-1, 7, 8], 8), [-8, 0, 8]);
        assert_eq!(floor_to([-4097, 4095, 4096], 4096), [-8192, 0, 4096]);
        assert_eq!(child_offset([8, 0, 0], 128, 8), 1 << 8);
        assert_eq!(child_offset([0, 8, 0], 128, 8), 1 << 4);
        assert_eq!(child_offset([0, 0, 8], 128, 8), 1);
        assert_eq!(child_offset([-8, -8, -8], 128, 8), 4095);
        assert_eq!(child_offset([128, 0, 256], 4096, 128), (1 << 10) | 2);
    }

    #[test]
    fn set_get_and_counts() {
        let g = grid_of(&[([0, 0, 0], 1.0), ([7, 7, 7], 2.0), ([8, 0, 0], 3.0), ([-1, 0, 0], 0.0)]);
        assert_eq!(g.active_voxel_count(), 4);
        assert_eq!(g.leaf_count(), 3);
        assert_eq!(g.get([7, 7, 7]), Some(2.0));
        assert_eq!(g.get([-1, 0, 0]), Some(0.0), "a zero set explicitly stays active");
        assert_eq!(g.get([1, 0, 0]), None);
        assert_eq!(g.active_bbox(), Some(([-1, 0, 0], [8, 7, 7])));
        let mut all: Vec<_> = g.active_voxels().collect();
        all.sort_by_key(|a| a.0);
        assert_eq!(
            all,
            vec![([-1, 0, 0], 0.0), ([0, 0, 0], 1.0), ([7, 7, 7], 2.0), ([8, 0, 0], 3.0)]
        );
    }

    #[test]
    fn dense_layout_and_zeros() {
        let grid = Grid::new(Vec3::new(-1.0, 0.0, 2.0), 0.25, UVec3::new(3, 4, 5)).unwrap();
        let vals: Vec<f32> = (0..grid.n_cells())
            .map(|i| if i % 3 == 0 { 0.0 } else { i as f32 })
            .collect();
        let g = SparseGrid::from_dense("density", GridClass::FogVolume, &grid, &vals).unwrap();
        assert_eq!(g.origin, [-0.875, 0.125, 2.125]);
        assert_eq!(g.voxel_size, 0.25);
        for (i, &v) in vals.iter().enumerate() {
            let c = grid.coord(i);
            let got = g.get([c.x as i32, c.y as i32, c.z as i32]);
            assert_eq!(got, (v != 0.0).then_some(v), "cell {c}");
        }
        assert!(SparseGrid::from_dense("density", GridClass::FogVolume, &grid, &vals[1..]).is_err());
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut g = grid_of(&[]);
        assert!(g.set([0, 0, 0], f32::NAN).is_err());
        assert!(g.set([0, 0, 0], f32::INFINITY).is_err());
        assert!(SparseGrid::<f32>::new("", GridClass::FogVolume, 1.0, [0.0; 3]).is_err());
        assert!(SparseGrid::<f32>::new("a\u{1e}b", GridClass::FogVolume, 1.0, [0.0; 3]).is_err());
        assert!(SparseGrid::<f32>::new("d", GridClass::FogVolume, 0.0, [0.0; 3]).is_err());
        assert!(SparseGrid::<f32>::new("d", GridClass::FogVolume, f64::NAN, [0.0; 3]).is_err());
        assert!(SparseGrid::<f32>::new("d", GridClass::FogVolume, 1.0, [f64::INFINITY, 0.0, 0.0]).is_err());
        assert!(g.insert_leaf([1, 0, 0], &[0.0; LEAF_VOXELS]).is_err());
        let mut vals = [0.0f32; LEAF_VOXELS];
        vals[3] = 1.0;
        g.insert_leaf([8, 0, 0], &vals).unwrap();
        assert!(g.insert_leaf([8, 0, 0], &vals).is_err(), "leaf twice");
        vals[4] = f32::NAN;
        assert!(g.insert_leaf([16, 0, 0], &vals).is_err());
        let twice = [g.clone().into(), g.into()];
        assert!(encode(&twice, Compression::None).is_err(), "two grids of one name");
        let dir = std::env::temp_dir();
        let dup = write_density_sparse(
            &dir.join("wisp-vdb-never-written.vdb"),
            1.0,
            [0.0; 3],
            [([1, 2, 3], 1.0), ([1, 2, 3], 2.0)],
            Compression::None,
        );
        assert!(dup.is_err());
        assert!(!dir.join("wisp-vdb-never-written.vdb").exists());
    }

    #[test]
    fn insert_leaf_matches_set() {
        let mut vals = [0.0f32; LEAF_VOXELS];
        for (o, v) in vals.iter_mut().enumerate() {
            if o % 5 != 0 {
                *v = o as f32 * 0.25;
            }
        }
        let mut a = grid_of(&[]);
        a.insert_leaf([-8, 16, 24], &vals).unwrap();
        a.insert_leaf([0, 0, 0], &[0.0; LEAF_VOXELS]).unwrap();
        assert_eq!(a.leaf_count(), 1, "an empty leaf is not stored");
        let mut b = grid_of(&[]);
        for x in 0..8 {
            for y in 0..8 {
                for z in 0..8 {
                    let v = vals[leaf_offset([x, y, z])];
                    if v != 0.0 {
                        b.set([-8 + x, 16 + y, 24 + z], v).unwrap();
                    }
                }
            }
        }
        assert_eq!(a, b);
    }

    /// Structural checks of the bytes (OpenVDB's own reader is the real test:
    /// tests/vdb_openvdb.rs).
    #[test]
    fn header_descriptor_offsets_and_determinism() {
        let pts = [
            ([0, 0, 0], 1.0),
            ([200, -5000, 3], 2.5),
            ([7, 7, 7], 0.5),
            ([-900, 40, 12], 3.0),
        ];
        let g = grid_of(&pts);
        // The same voxels set in the opposite order: the tree, not the
        // order of the calls, decides the bytes.
        let mut rev = pts;
        rev.reverse();
        let h = grid_of(&rev);
        for c in [Compression::None, Compression::Zlib] {
            let bytes = encode(&[g.clone().into()], c).unwrap();
            assert_eq!(
                bytes,
                encode(&[h.clone().into()], c).unwrap(),
                "independent of insertion order"
            );
            assert_eq!(&bytes[0..8], &MAGIC.to_le_bytes());
            assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 224);
            assert_eq!(bytes[20], 1, "has grid offsets");
            let uuid = std::str::from_utf8(&bytes[21..57]).unwrap();
            assert_eq!(uuid.len(), 36);
            assert_eq!(uuid.matches('-').count(), 4);
            // The descriptor's end offset is the end of the file (one grid).
            let name_at = bytes.windows(16).position(|w| w == b"Tree_float_5_4_3").unwrap();
            let offs = name_at + 16 + 4;
            let end = i64::from_le_bytes(bytes[offs + 16..offs + 24].try_into().unwrap());
            assert_eq!(end as usize, bytes.len());
            let grid_pos = i64::from_le_bytes(bytes[offs..offs + 8].try_into().unwrap());
            assert_eq!(grid_pos as usize, offs + 24);
            assert_eq!(
                u32::from_le_bytes(bytes[offs + 24..offs + 28].try_into().unwrap()),
                c.flags()
            );
        }
        // Different data, different tag.
        let h = grid_of(&[([0, 0, 0], 1.5)]);
        let a = encode(&[g.into()], Compression::None).unwrap();
        let b = encode(&[h.into()], Compression::None).unwrap();
        assert_ne!(a[21..57], b[21..57]);
    }

    #[test]
    fn half_floats_round_and_refuse_what_they_cannot_hold() {
        let mut g = grid_of(&[([0, 0, 0], 1.0 / 3.0), ([1, 0, 0], 7e-8)]);
        assert_eq!(g.get([0, 0, 0]).unwrap().to_half(), 0.33325195);
        let size = |g: &SparseGrid<f32>, half: bool, c: Compression| {
            let mut g = g.clone();
            g.save_half = half;
            encode(&[g.into()], c).unwrap().len() as i64
        };
        // Half minus full: the "_HalfFloat" type suffix (+10), two values of 2
        // bytes instead of 4 (−4); with zlib also no 8-byte chunk size for the
        // two internal nodes' (empty) values (−16), as OpenVDB's HalfWriter.
        assert_eq!(
            size(&g, true, Compression::None) - size(&g, false, Compression::None),
            6
        );
        assert_eq!(
            size(&g, true, Compression::Zlib) - size(&g, false, Compression::Zlib),
            -10
        );
        g.set([2, 0, 0], 7e4).unwrap();
        g.save_half = true;
        assert!(encode(&[g.clone().into()], Compression::Zlib).is_err());
        g.save_half = false;
        assert!(encode(&[g.into()], Compression::Zlib).is_ok());
    }

    #[test]
    fn zlib_shrinks_smooth_data() {
        let grid = Grid::cube(0.0, 1.0, 64).unwrap();
        let vals: Vec<f32> = (0..grid.n_cells())
            .map(|i| {
                let c = grid.cell_centre(grid.coord(i));
                (1.0 - (c - Vec3::splat(0.5)).length() * 2.5).max(0.0)
            })
            .collect();
        let g = SparseGrid::from_dense("density", GridClass::FogVolume, &grid, &vals).unwrap();
        let raw = encode(&[g.clone().into()], Compression::None).unwrap();
        let zip = encode(&[g.into()], Compression::Zlib).unwrap();
        assert!(zip.len() < raw.len(), "{} vs {}", zip.len(), raw.len());
    }
}
