//! `--set KEY=VALUE`: a scene key overridden by its dotted path
//! (`control.attraction`, `emitter[0].markers`, `target[1].keyframe[0].position`),
//! its value TOML. Overrides are applied to the parsed document before it is
//! deserialised and checked, so a value given here meets every rule a file's
//! value meets (`de::read_with`).

use crate::error::{Result, WispError};
use std::path::Path;

/// Dotted parts a key may have (scene keys have at most three).
const MAX_PARTS: usize = 8;

/// One part of a dotted key: a table key, and an index into an array of
/// tables (`emitter[0]`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Part {
    pub name: String,
    pub index: Option<usize>,
}

/// One scene override, `KEY=VALUE`: the key a dotted path into the scene
/// (array-of-tables entries by index, `target[1].keyframe[0].position`), the
/// value TOML (`20`, `[0, 1, 0]`, `"box"`, `{ width = 64, height = 64 }`).
/// A key may name a table or value the file leaves out; the last override of
/// a key wins.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Override {
    arg: String,
    parts: Vec<Part>,
    value: String,
}

impl Override {
    /// Parse `KEY=VALUE` (the value is checked when the scene is read).
    pub fn parse(arg: &str) -> Result<Override> {
        let bad = |m: String| WispError::Override {
            arg: arg.to_string(),
            key: String::new(),
            file: Default::default(),
            message: m,
        };
        let Some((key, value)) = arg.split_once('=') else {
            return Err(bad(
                "expected KEY=VALUE, a dotted scene key and a TOML value (control.attraction=20)".into(),
            ));
        };
        let value = value.trim();
        if value.is_empty() {
            return Err(bad(
                "no value after `=`: give a TOML value (20, [0, 1, 0], \"box\")".into()
            ));
        }
        let parts = parse_key(key.trim()).map_err(bad)?;
        Ok(Override {
            arg: arg.to_string(),
            parts,
            value: value.to_string(),
        })
    }

    /// Parse every `KEY=VALUE` of a list, in order.
    pub fn parse_all<S: AsRef<str>>(args: &[S]) -> Result<Vec<Override>> {
        args.iter().map(|a| Override::parse(a.as_ref())).collect()
    }

    /// The override as given, `KEY=VALUE`.
    pub fn arg(&self) -> &str {
        &self.arg
    }

    /// The key in its plain spelling (`target[1].keyframe[0].position`).
    pub fn key(&self) -> String {
        key_string(&self.parts)
    }

    /// The value's TOML text, trimmed.
    pub fn value(&self) -> &str {
        &self.value
    }

    pub(super) fn parts(&self) -> &[Part] {
        &self.parts
    }

    /// The value as TOML text for the scene: a whole number written as a
    /// float (`2e6`, `1.5e5`) for an integer key (`emitter[0].markers`)
    /// becomes that integer, as a count is naturally written on a command
    /// line; everything else as given.
    pub(super) fn toml_value(&self) -> std::borrow::Cow<'_, str> {
        let pattern: Vec<String> = self
            .parts
            .iter()
            .map(|p| match p.index {
                Some(_) => format!("{}[]", p.name),
                None => p.name.clone(),
            })
            .collect();
        let integer = super::spec::ALL
            .iter()
            .any(|k| k.key == pattern.join(".") && k.ty.starts_with("integer"));
        let v = self.value.trim();
        if integer && v.parse::<i64>().is_err() {
            if let Ok(x) = v.replace('_', "").parse::<f64>() {
                // Exact in f64 and in every integer key's type's reach.
                if x.is_finite() && x.fract() == 0.0 && x.abs() <= 9.007_199_254_740_992e15 {
                    return format!("{}", x as i64).into();
                }
            }
        }
        self.value.as_str().into()
    }

    /// An error about this override.
    pub(super) fn error(&self, file: &Path, key: &str, message: impl Into<String>) -> WispError {
        WispError::Override {
            arg: self.arg.clone(),
            key: if key == self.key() {
                String::new()
            } else {
                key.to_string()
            },
            file: file.to_path_buf(),
            message: message.into(),
        }
    }

    /// Whether an error on the dotted key `k` is about this override: the
    /// key itself, a key inside its value, or the table it is in.
    pub(super) fn concerns(&self, k: &str) -> bool {
        let mine = self.key();
        let within = |outer: &str, inner: &str| {
            inner == outer
                || inner
                    .strip_prefix(outer)
                    .is_some_and(|rest| rest.starts_with('.') || rest.starts_with('['))
        };
        !k.is_empty() && (within(&mine, k) || within(k, &mine))
    }
}

/// What a list of overrides sets in the end: each key once, its last value,
/// in the order the keys first appear.
pub fn effective(set: &[Override]) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for o in set {
        let k = o.key();
        match out.iter_mut().find(|(x, _)| *x == k) {
            Some(e) => e.1 = o.value.clone(),
            None => out.push((k, o.value.clone())),
        }
    }
    out
}

fn key_string(parts: &[Part]) -> String {
    let mut s = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i > 0 {
            s.push('.');
        }
        s.push_str(&p.name);
        if let Some(n) = p.index {
            s.push_str(&format!("[{n}]"));
        }
    }
    s
}

/// `name[N].name...`: bare TOML keys, each with at most one index.
pub(super) fn parse_key(key: &str) -> std::result::Result<Vec<Part>, String> {
    if key.is_empty() {
        return Err("no key before `=`: give a dotted scene key (control.attraction=20)".into());
    }
    let pieces: Vec<&str> = key.split('.').collect();
    if pieces.len() > MAX_PARTS {
        return Err(format!(
            "a key of {} dotted parts; scene keys have at most 3",
            pieces.len()
        ));
    }
    let mut parts = Vec::new();
    for piece in pieces {
        let piece = piece.trim();
        let (name, index) = match piece.split_once('[') {
            None => (piece, None),
            Some((name, rest)) => {
                let Some(n) = rest.strip_suffix(']') else {
                    return Err(format!(
                        "`{piece}`: an index is written name[N], N from 0 (emitter[0].markers)"
                    ));
                };
                let n = n.trim();
                match n.parse::<usize>() {
                    Ok(i) if n.bytes().all(|b| b.is_ascii_digit()) => (name.trim(), Some(i)),
                    _ => {
                        return Err(format!(
                            "`{piece}`: the index `{n}` is not a whole number from 0 (emitter[0].markers)"
                        ))
                    }
                }
            }
        };
        if name.is_empty() {
            return Err(format!(
                "`{key}`: an empty part; a key is dotted names (control.attraction, target[1].keyframe[0].position)"
            ));
        }
        if let Some(c) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(format!(
                "`{name}`: `{c}` is not allowed in a key (letters, digits, `_` and `-`, parts joined by `.`)"
            ));
        }
        parts.push(Part {
            name: name.to_string(),
            index,
        });
    }
    Ok(parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(name: &str, index: Option<usize>) -> Part {
        Part {
            name: name.into(),
            index,
        }
    }

    #[test]
    fn keys_parse_to_parts() {
        assert_eq!(parse_key("seed").unwrap(), vec![p("seed", None)]);
        assert_eq!(
            parse_key("control.attraction").unwrap(),
            vec![p("control", None), p("attraction", None)]
        );
        assert_eq!(
            parse_key("target[1].keyframe[0].position").unwrap(),
            vec![p("target", Some(1)), p("keyframe", Some(0)), p("position", None)]
        );
        assert_eq!(
            parse_key(" emitter [ 2 ] . markers ").unwrap(),
            vec![p("emitter", Some(2)), p("markers", None)]
        );
        assert_eq!(parse_key("render.camera_fov").unwrap()[1], p("camera_fov", None));
    }

    #[test]
    fn bad_keys_are_refused() {
        for k in [
            "",
            ".a",
            "a.",
            "a..b",
            "a[",
            "a[x]",
            "a[-1]",
            "a[1",
            "a[1]b",
            "[0]",
            "a b",
            "a\"b",
            "a.b.c.d.e.f.g.h.i",
            "a[+1]",
        ] {
            assert!(parse_key(k).is_err(), "{k:?} was accepted");
        }
    }

    #[test]
    fn overrides_split_at_the_first_equals() {
        let o = Override::parse("name=\"a=b\"").unwrap();
        assert_eq!((o.key().as_str(), o.value()), ("name", "\"a=b\""));
        let o = Override::parse(" emitter[0].markers = 2000 ").unwrap();
        assert_eq!(
            (o.key().as_str(), o.value(), o.arg()),
            ("emitter[0].markers", "2000", " emitter[0].markers = 2000 ")
        );
        for bad in [
            "control.attraction",
            "control.attraction=",
            "=3",
            "control.attr action=3",
        ] {
            let e = Override::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--set {bad}: ")), "{e}");
        }
    }

    #[test]
    fn the_last_override_of_a_key_wins() {
        let set =
            Override::parse_all(&["seed=1", "control.attraction=3", "seed = 2", "control . attraction=4"]).unwrap();
        assert_eq!(
            effective(&set),
            vec![("seed".into(), "2".into()), ("control.attraction".into(), "4".into())]
        );
    }

    #[test]
    fn an_override_concerns_its_key_its_value_and_its_table() {
        let o = Override::parse("target[1].keyframe[0].position=[0,1,0]").unwrap();
        assert!(o.concerns("target[1].keyframe[0].position"));
        assert!(o.concerns("target[1]"));
        assert!(o.concerns("target[1].keyframe[0]"));
        assert!(!o.concerns("target[1].keyframe[1].position"));
        assert!(!o.concerns("target[10]"));
        assert!(!o.concerns(""));
        let o = Override::parse("render={width=8}").unwrap();
        assert!(o.concerns("render.width"));
        assert!(!o.concerns("render_x"));
    }
}
