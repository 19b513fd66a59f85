//! The report's rows, `accuracy.json` and `accuracy.md`.

use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

/// A number as accuracy.json writes it: JSON has no NaN or infinity, so
/// serde_json writes them as null; null reads back as NaN.
fn num_or_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nums_or_null<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
    let m = BTreeMap::<String, Option<f64>>::deserialize(d)?;
    Ok(m.into_iter().map(|(k, v)| (k, v.unwrap_or(f64::NAN))).collect())
}

/// One knob at one value (read back by `wisp assemble` from an accuracy
/// job's tasks).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    pub knob: String,
    /// The scene key it sets.
    pub key: String,
    pub value: String,
    /// Whether this is the scene's own value.
    pub scene_value: bool,
    pub metric: String,
    #[serde(deserialize_with = "num_or_null")]
    pub error: f64,
    /// Further metrics (PSNR, ratios at chosen frames, the error elsewhere, ...).
    #[serde(deserialize_with = "nums_or_null")]
    pub extra: BTreeMap<String, f64>,
    /// The stages `stage_ms` is the time of (`frame` for the whole frame).
    pub stages: Vec<String>,
    #[serde(deserialize_with = "num_or_null")]
    pub stage_ms: f64,
    #[serde(deserialize_with = "num_or_null")]
    pub frame_ms: f64,
    pub adapter: String,
    pub backend: String,
    pub frames: u32,
    /// Which way theory says the error falls: true, with larger values.
    pub finer_is_larger: Option<bool>,
    pub note: String,
}

/// A whole `wisp accuracy` run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    pub scene: String,
    pub name: String,
    pub quick: bool,
    pub backend: String,
    pub adapter: String,
    /// How stage times were measured.
    pub clock: String,
    /// Markers and control particles of the scene measured (`--quick` shrinks it).
    pub markers: u64,
    pub controls: u32,
    pub rows: Vec<Row>,
    /// (knob, value, why) for knobs that do not apply and values the scene refuses.
    pub skipped: Vec<(String, String, String)>,
}

/// Numbers for tables: three significant figures, or scientific notation.
pub fn num(x: f64) -> String {
    if !x.is_finite() {
        return if x > 0.0 { "∞".into() } else { format!("{x}") };
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if (0.01..10_000.0).contains(&a) {
        let d = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{x:.d$}")
    } else {
        format!("{x:.2e}")
    }
}

impl Report {
    /// The knobs in row order.
    pub fn knobs(&self) -> Vec<&str> {
        let mut k: Vec<&str> = Vec::new();
        for r in &self.rows {
            if !k.contains(&r.knob.as_str()) {
                k.push(&r.knob);
            }
        }
        k
    }

    pub fn rows_of(&self, knob: &str) -> Vec<&Row> {
        self.rows.iter().filter(|r| r.knob == knob).collect()
    }

    pub fn json(&self) -> String {
        serde_json::to_string_pretty(self).expect("rows serialise")
    }

    /// The same rows as Markdown tables, one per knob.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# Accuracy: {}\n\nScene `{}`{}: {} markers, {} control particles. Backend `{}` on {}; stage times by {}.\n\n",
            if self.name.is_empty() { &self.scene } else { &self.name },
            self.scene,
            if self.quick { " (--quick: at a small size)" } else { "" },
            self.markers,
            self.controls,
            self.backend,
            self.adapter,
            self.clock
        );
        s += "Each knob's error is against an independent f64 reference (see docs/accuracy.md); ms are per frame; \
              **bold** is the scene's own value.\n";
        for k in self.knobs() {
            let rows = self.rows_of(k);
            let r0 = rows[0];
            let mut extras: Vec<&String> = Vec::new();
            for r in &rows {
                for e in r.extra.keys() {
                    if !extras.contains(&e) {
                        extras.push(e);
                    }
                }
            }
            s += &format!(
                "\n## `{k}` (`{}`)\n\nError: {}. Time: {} ms.\n\n",
                r0.key,
                r0.metric,
                r0.stages.join(" + ")
            );
            let notes_differ = rows.iter().any(|r| r.note != r0.note);
            s += "| value | error | stage ms | frame ms |";
            for e in &extras {
                s += &format!(" {e} |");
            }
            s += " frames |";
            if notes_differ {
                s += " note |";
            }
            s += "\n|---|---|---|---|";
            for _ in &extras {
                s += "---|";
            }
            s += if notes_differ { "---|---|\n" } else { "---|\n" };
            for r in &rows {
                let v = if r.scene_value {
                    format!("**{}**", r.value)
                } else {
                    r.value.clone()
                };
                s += &format!("| {v} | {} | {} | {} |", num(r.error), num(r.stage_ms), num(r.frame_ms));
                for e in &extras {
                    s += &format!(" {} |", r.extra.get(*e).map_or(String::new(), |x| num(*x)));
                }
                s += &format!(" {} |", r.frames);
                if notes_differ {
                    s += &format!(" {} |", r.note);
                }
                s += "\n";
            }
            if !notes_differ && !r0.note.is_empty() {
                s += &format!("\n{}.\n", r0.note);
            }
        }
        if !self.skipped.is_empty() {
            s += "\n## Not measured\n\n";
            for (k, v, why) in &self.skipped {
                let kv = if v.is_empty() { k.clone() } else { format!("{k} = {v}") };
                s += &format!("- `{kv}`: {why}\n");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_for_tables() {
        assert_eq!(num(0.123456), "0.123");
        assert_eq!(num(12.3456), "12.3");
        assert_eq!(num(1234.6), "1235");
        assert_eq!(num(0.000123), "1.23e-4");
        assert_eq!(num(f64::INFINITY), "∞");
    }
}
