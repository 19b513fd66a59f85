//! Reading scene TOML into the structs: tables only from TOML tables, vectors
//! only from exactly three numbers, and parse errors located by dotted key
//! (`target[1].keyframe[0].position`) with line and column.

use super::Scene;
use crate::error::WispError;
use serde::de::{self, Deserialize, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::collections::HashMap;
use std::fmt;
use std::path::Path;

/// Parse scene text (not yet checked).
pub(super) fn read(text: &str, path: &Path) -> Result<Scene, WispError> {
    bounded(text, path)?;
    toml::from_str(text).map_err(|e| {
        let at = e.span().map(|s| s.start);
        let (line, col) = at.map(|o| line_col(text, o)).unwrap_or((0, 0));
        WispError::Scene {
            file: path.to_path_buf(),
            key: error_key(e.message(), text, at),
            line: (line > 0).then_some((line, col)),
            message: e.message().trim().to_string(),
        }
    })
}

/// Dotted parts one key may have: scene keys have at most four
/// (`target.keyframe.position`); far past that is not a scene.
const MAX_KEY_PARTS: usize = 32;
/// Brackets and braces open at once (arrays of arrays, inline tables).
const MAX_NESTING: usize = 64;

/// One linear pass over the text before the TOML parser sees it: a key of
/// hundreds of thousands of dotted parts (or brackets nested as deep) costs
/// the parser time quadratic in its length, so it is refused here, by line
/// and column, in time linear in the file. Strings and comments are skipped
/// as TOML reads them.
fn bounded(text: &str, path: &Path) -> Result<(), WispError> {
    let b = text.as_bytes();
    let (mut line, mut line_start) = (1usize, 0usize);
    let mut stack: Vec<u8> = Vec::new();
    // In a key (a line's start, a header, an inline table's entry), not a value.
    let (mut key, mut parts) = (true, 1usize);
    let err = |at: usize, line: usize, line_start: usize, message: String| WispError::Scene {
        file: path.to_path_buf(),
        key: String::new(),
        line: Some((line, text.get(line_start..at).map_or(0, |t| t.chars().count()) + 1)),
        message,
    };
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'\n' => {
                line += 1;
                line_start = i + 1;
                // A new line starts a key unless it is inside an array.
                if !stack.contains(&b'[') {
                    key = true;
                    parts = 1;
                }
            }
            b'#' => {
                while i + 1 < b.len() && b[i + 1] != b'\n' {
                    i += 1;
                }
            }
            q @ (b'"' | b'\'') => {
                let triple = b[i..].starts_with(&[q, q, q]);
                i += if triple { 3 } else { 1 };
                while i < b.len() {
                    if q == b'"' && b[i] == b'\\' {
                        i += 2;
                        continue;
                    }
                    if b[i] == b'\n' {
                        if !triple {
                            i -= 1; // the newline ends the (broken) string; count it above
                            break;
                        }
                        line += 1;
                        line_start = i + 1;
                    }
                    if b[i] == q && (!triple || b[i..].starts_with(&[q, q, q])) {
                        i += if triple { 2 } else { 0 };
                        break;
                    }
                    i += 1;
                }
            }
            b'=' if key => key = false,
            b'.' if key => {
                parts += 1;
                if parts > MAX_KEY_PARTS {
                    return Err(err(
                        i,
                        line,
                        line_start,
                        format!("a key of more than {MAX_KEY_PARTS} dotted parts (scene keys have at most 4)"),
                    ));
                }
            }
            c @ (b'[' | b'{') => {
                stack.push(c);
                if stack.len() > MAX_NESTING {
                    return Err(err(
                        i,
                        line,
                        line_start,
                        format!("brackets nested more than {MAX_NESTING} deep"),
                    ));
                }
                if c == b'{' {
                    key = true;
                    parts = 1;
                }
            }
            b',' if stack.last() == Some(&b'{') => {
                key = true;
                parts = 1;
            }
            c @ (b']' | b'}') => {
                stack.pop();
                if c == b'}' {
                    key = false;
                }
            }
            _ => {}
        }
        i += 1;
    }
    Ok(())
}

// ---- tables must be tables ----

/// A struct only from a TOML table. serde's derived struct visitors also
/// take a sequence (fields by position), so `control = []` would silently be
/// "all defaults" and `keyframe = [[5]]` a keyframe at frame 5.
pub(super) fn table<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
    T::deserialize(TableOnly(d))
}

pub(super) fn opt_table<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    table(d).map(Some)
}

/// An array of tables, each only from a TOML table.
pub(super) fn tables<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Vec<T>, D::Error> {
    struct Each<T>(T);
    impl<'de, T: Deserialize<'de>> Deserialize<'de> for Each<T> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            table(d).map(Each)
        }
    }
    Vec::<Each<T>>::deserialize(d).map(|v| v.into_iter().map(|e| e.0).collect())
}

struct TableOnly<D>(D);

impl<'de, D: Deserializer<'de>> Deserializer<'de> for TableOnly<D> {
    type Error = D::Error;

    fn deserialize_any<V: Visitor<'de>>(self, v: V) -> Result<V::Value, D::Error> {
        self.0.deserialize_any(MapOnly(v))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        name: &'static str,
        fields: &'static [&'static str],
        v: V,
    ) -> Result<V::Value, D::Error> {
        self.0.deserialize_struct(name, fields, MapOnly(v))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map enum identifier ignored_any
    }
}

/// Passes a map on to the struct's own visitor; anything else is "not a table".
struct MapOnly<V>(V);

impl<'de, V: Visitor<'de>> Visitor<'de> for MapOnly<V> {
    type Value = V::Value;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a table")
    }

    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<V::Value, A::Error> {
        self.0.visit_map(map)
    }
}

// ---- vectors are three numbers ----

/// `[x, y, z]`: exactly three numbers (integers are taken as floats, as serde
/// takes them for an f32). serde's array impl reads three elements and ignores
/// the rest, so `[1, 1, 1, 1]` and `[1, 1, 1, "x"]` would pass.
pub(super) fn vec3<'de, D: Deserializer<'de>>(d: D) -> Result<[f32; 3], D::Error> {
    d.deserialize_seq(Vec3Visitor)
}

pub(super) fn opt_vec3<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f32; 3]>, D::Error> {
    vec3(d).map(Some)
}

struct Vec3Visitor;

impl<'de> Visitor<'de> for Vec3Visitor {
    type Value = [f32; 3];

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("3 numbers [x, y, z]")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f32; 3], A::Error> {
        let mut v = [0f32; 3];
        let mut n = 0usize;
        let mut other: Option<&'static str> = None;
        while let Some(e) = seq.next_element::<Elem>()? {
            match e {
                Elem::Num(x) if n < 3 => v[n] = x,
                Elem::Num(_) => {}
                Elem::Other(what) => other = other.or(Some(what)),
            }
            n += 1;
        }
        match other {
            Some(what) => Err(de::Error::custom(format!(
                "expected 3 numbers [x, y, z], found {what} among {n} elements"
            ))),
            None if n != 3 => Err(de::Error::custom(format!("expected 3 numbers [x, y, z], found {n}"))),
            None => Ok(v),
        }
    }
}

/// One element of a vector: a number, or what it is instead.
enum Elem {
    Num(f32),
    Other(&'static str),
}

impl<'de> Deserialize<'de> for Elem {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(ElemVisitor)
    }
}

struct ElemVisitor;

impl<'de> Visitor<'de> for ElemVisitor {
    type Value = Elem;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number")
    }
    // The casts are serde's own for f32.
    fn visit_i64<E>(self, v: i64) -> Result<Elem, E> {
        Ok(Elem::Num(v as f32))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Elem, E> {
        Ok(Elem::Num(v as f32))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Elem, E> {
        Ok(Elem::Num(v as f32))
    }
    fn visit_bool<E>(self, _: bool) -> Result<Elem, E> {
        Ok(Elem::Other("a boolean"))
    }
    fn visit_str<E>(self, _: &str) -> Result<Elem, E> {
        Ok(Elem::Other("a string"))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Elem, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(Elem::Other("an array"))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Elem, A::Error> {
        while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
        Ok(Elem::Other("a table or date"))
    }
}

// ---- where a parse error is ----

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..floor_char(text, offset)];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|i| before.len() - i).unwrap_or(before.len() + 1);
    (line, col)
}

/// The largest char boundary at or before `offset` (spans may point anywhere).
fn floor_char(text: &str, offset: usize) -> usize {
    let mut o = offset.min(text.len());
    while !text.is_char_boundary(o) {
        o -= 1;
    }
    o
}

/// The dotted key a parse error is about: the table the error's line is in
/// (from the headers before it, arrays of tables counted) and the field serde
/// names ("unknown field `x`", "missing field `x`") or, for a bad value, the
/// key on that line.
fn error_key(msg: &str, text: &str, offset: Option<usize>) -> String {
    let m = msg.trim_start();
    let named = (m.starts_with("unknown field") || m.starts_with("missing field"))
        .then(|| msg.split('`').nth(1).map(str::to_string))
        .flatten();
    let Some(off) = offset else {
        return named.unwrap_or_default();
    };
    let off = floor_char(text, off);
    let start = text[..off].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let end = text[off..].find('\n').map(|i| off + i).unwrap_or(text.len());
    let table = table_at(&text[..end]);
    let line = &text[start..end];
    let leaf = named.or_else(|| match line.split_once('=') {
        Some((k, _)) if !k.trim().is_empty() && !k.trim_start().starts_with('[') => {
            Some(k.trim().trim_matches('"').to_string())
        }
        _ => None,
    });
    match (table.is_empty(), leaf) {
        (_, None) => table,
        (true, Some(k)) => k,
        (false, Some(k)) => format!("{table}.{k}"),
    }
}

/// The table the end of `text` is in, as a dotted key with array indices.
fn table_at(text: &str) -> String {
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut table = String::new();
    for line in text.lines() {
        let l = line.split('#').next().unwrap_or("").trim();
        let (array, inner) = if let Some(h) = l.strip_prefix("[[").and_then(|r| r.strip_suffix("]]")) {
            (true, h)
        } else if let Some(h) = l.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
            (false, h)
        } else {
            continue;
        };
        let parts: Vec<String> = inner
            .split('.')
            .map(|p| p.trim().trim_matches('"').to_string())
            .collect();
        // A header holds keys, not numbers or array values.
        if parts
            .iter()
            .any(|p| p.is_empty() || !p.chars().all(|c| c.is_alphanumeric() || c == '_' || c == '-'))
        {
            continue;
        }
        let path = parts.join(".");
        if array {
            *counts.entry(path.clone()).or_default() += 1;
            let nested = format!("{path}.");
            counts.retain(|k, _| !k.starts_with(&nested));
        }
        let mut out = Vec::new();
        for i in 0..parts.len() {
            let prefix = parts[..=i].join(".");
            match counts.get(&prefix) {
                Some(&n) => out.push(format!("{}[{}]", parts[i], n.saturating_sub(1))),
                None => out.push(parts[i].clone()),
            }
        }
        table = out.join(".");
    }
    table
}
