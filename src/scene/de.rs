//! Reading scene TOML into the structs: tables only from TOML tables, vectors
//! only from exactly three numbers, and parse errors located by dotted key
//! (`target[1].keyframe[0].position`) with line and column.

use super::set::{Override, Part};
use super::Scene;
use crate::error::WispError;
use serde::de::{self, Deserialize, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// Parse scene text (not yet checked).
pub(super) fn read(text: &str, path: &Path) -> Result<Scene, WispError> {
    bounded(text, path)?;
    toml::from_str(text).map_err(|e| located(&e, text, path))
}

/// A TOML error in the file's text, by line and dotted key.
fn located(e: &toml::de::Error, text: &str, path: &Path) -> WispError {
    let at = e.span().map(|s| s.start);
    let (line, col) = at.map(|o| line_col(text, o)).unwrap_or((0, 0));
    WispError::Scene {
        file: path.to_path_buf(),
        key: error_key(e.message(), text, at),
        line: (line > 0).then_some((line, col)),
        message: e.message().trim().to_string(),
    }
}

/// Parse scene text with overrides applied to its document (not yet
/// checked). Each override's key and value are parsed as if they followed
/// the file's text, so their spans lie past its end: an error there is the
/// override's, one within the file is located in the file as [`read`] does.
pub(super) fn read_with(text: &str, path: &Path, set: &[Override]) -> Result<Scene, WispError> {
    if set.is_empty() {
        return read(text, path);
    }
    bounded(text, path)?;
    let mut full = String::with_capacity(text.len() + set.iter().map(|o| o.arg().len() + 2).sum::<usize>());
    full.push_str(text);
    // Per override: where its key and its value are in `full`.
    let mut at = Vec::with_capacity(set.len());
    for o in set {
        full.push('\n');
        let k0 = full.len();
        full.push_str(&o.key());
        let k1 = full.len();
        full.push('=');
        let v0 = full.len();
        full.push_str(&o.toml_value());
        at.push((k0..k1, v0..full.len()));
    }
    for (o, (_, v)) in set.iter().zip(&at) {
        // The same bound on nesting as a file's (the value is one TOML value).
        bounded(&format!("x = {}", &full[v.clone()]), path).map_err(|e| o.error(path, "", strip(e)))?;
    }
    let root = DeTable::parse(&full[..text.len()]).map_err(|e| located(&e, text, path))?;
    let (span, mut root) = (root.span(), root.into_inner());
    for (o, (k, v)) in set.iter().zip(&at) {
        let value = DeValue::parse(&full[v.clone()]).map_err(|e| {
            o.error(
                path,
                "",
                format!("not a TOML value ({}): {}", value_hint(o.value()), e.message().trim()),
            )
        })?;
        let value = shift(value, v.start);
        place(&mut root, o.parts(), k.clone(), value).map_err(|m| o.error(path, "", m))?;
    }
    let de = toml::de::Deserializer::from(Spanned::new(span.start..full.len(), root));
    Scene::deserialize(de).map_err(|e| {
        let at_byte = e.span().map(|s| s.start);
        match at_byte.and_then(|b| at.iter().rposition(|(k, v)| b >= k.start && b <= v.end)) {
            Some(i) => set[i].error(path, "", e.message().trim()),
            None => located(&e, text, path),
        }
    })
}

/// A hint for a value that is not TOML: most often an unquoted string.
fn value_hint(v: &str) -> &'static str {
    match v.chars().next() {
        Some(c) if c.is_ascii_alphabetic() && !matches!(v, "true" | "false" | "inf" | "nan") => {
            "strings are quoted, e.g. '\"box\"' in the shell"
        }
        _ => "a number, true or false, a quoted string, [x, y, z] or { key = value }",
    }
}

/// The message of a pre-scan error (its line and column are of a made-up line).
fn strip(e: WispError) -> String {
    match e {
        WispError::Scene { message, .. } => message,
        other => other.to_string(),
    }
}

/// A value parsed alone, its spans moved to where it lies in the whole text.
fn shift(v: Spanned<DeValue<'_>>, by: usize) -> Spanned<DeValue<'_>> {
    let s = v.span();
    let inner = match v.into_inner() {
        DeValue::Array(a) => DeValue::Array(a.into_iter().map(|e| shift(e, by)).collect()),
        DeValue::Table(t) => DeValue::Table(
            t.into_iter()
                .map(|(k, e)| {
                    let ks = k.span();
                    (Spanned::new(ks.start + by..ks.end + by, k.into_inner()), shift(e, by))
                })
                .collect(),
        ),
        other => other,
    };
    Spanned::new(s.start + by..s.end + by, inner)
}

/// Put `value` at `parts` in the document: tables on the way made where the
/// file has none, array-of-tables entries only where the file has them.
fn place<'i>(
    root: &mut DeTable<'i>,
    parts: &[Part],
    key_span: std::ops::Range<usize>,
    value: Spanned<DeValue<'i>>,
) -> Result<(), String> {
    let mut table = root;
    let mut shown = String::new();
    let mut header = String::new();
    let key = |name: &str| Spanned::new(key_span.clone(), std::borrow::Cow::Owned(name.to_string()));
    for (n, part) in parts.iter().enumerate() {
        let last = n + 1 == parts.len();
        if !shown.is_empty() {
            shown.push('.');
        }
        shown.push_str(&part.name);
        if !header.is_empty() {
            header.push('.');
        }
        header.push_str(&part.name);
        let slot = match part.index {
            None if last => {
                table.insert(key(&part.name), value);
                return Ok(());
            }
            None => table
                .entry(key(&part.name))
                .or_insert_with(|| Spanned::new(key_span.clone(), DeValue::Table(DeTable::new()))),
            Some(i) => {
                let Some(entry) = table.get_mut(part.name.as_str()) else {
                    return Err(format!(
                        "{shown}[{i}]: the scene has no [[{header}]] table there; an index addresses one the file has"
                    ));
                };
                let what = entry.get_ref().type_str();
                let DeValue::Array(a) = entry.get_mut() else {
                    return Err(format!("{shown}[{i}]: {shown} is {what}, not an array of tables"));
                };
                let len = a.len();
                if i >= len {
                    return Err(format!(
                        "{shown}[{i}]: index out of range: the scene has {len} {shown} entr{} ({shown}[0]{})",
                        if len == 1 { "y" } else { "ies" },
                        if len > 1 {
                            format!(" to {shown}[{}]", len - 1)
                        } else {
                            String::new()
                        }
                    ));
                }
                if last {
                    a.as_mut()[i] = value;
                    return Ok(());
                }
                &mut a.as_mut()[i]
            }
        };
        if let Some(i) = part.index {
            shown.push_str(&format!("[{i}]"));
        }
        table = match slot.get_mut() {
            DeValue::Table(t) => t,
            DeValue::Array(a) if a.iter().all(|e| e.get_ref().is_table()) && !a.is_empty() => {
                return Err(format!(
                    "{shown} is an array of {} tables: give an index, {shown}[0]{}",
                    a.len(),
                    if a.len() > 1 {
                        format!(" to {shown}[{}]", a.len() - 1)
                    } else {
                        String::new()
                    }
                ))
            }
            other => return Err(format!("{shown} is {}, not a table", other.type_str())),
        };
    }
    Ok(())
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
