//! `railflow compare A B`: the differences between two results, figure by figure.
//!
//! Both sides are `summary.json` files (or folders holding one). Every number, text and
//! flag is flattened to a path such as `electrical.substations[SS03].power.peak_power_kw`
//! (array elements that carry an `id`, `zone` or `service` member are named by it, so
//! that the same substation is compared with itself whatever the order), and the paths
//! whose values differ are listed with both values, the difference and the relative
//! change.

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a railflow summary.json: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// One leaf of a flattened summary.
#[derive(Debug, Clone, PartialEq)]
pub enum Leaf {
    Number(f64),
    Text(String),
}

impl std::fmt::Display for Leaf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Leaf::Number(x) => write!(f, "{}", short(round_sig(*x, 6))),
            Leaf::Text(s) => write!(f, "{s}"),
        }
    }
}

/// One figure that differs.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    pub path: String,
    pub a: Option<Leaf>,
    pub b: Option<Leaf>,
}

impl Difference {
    /// `b - a` and `(b - a) / |a|` for numbers on both sides.
    pub fn change(&self) -> Option<(f64, Option<f64>)> {
        match (&self.a, &self.b) {
            (Some(Leaf::Number(a)), Some(Leaf::Number(b))) => {
                Some((b - a, (*a != 0.0).then(|| (b - a) / a.abs())))
            }
            _ => None,
        }
    }
}

/// Plain notation for ordinary magnitudes, exponent notation for tiny or huge ones;
/// no "-0".
pub fn short(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-4..1e15).contains(&a) || !a.is_finite() {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// `x` rounded to `digits` significant digits (for display and golden files).
pub fn round_sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * scale).round() / scale
}

/// Flattens a JSON value into `path -> leaf`, in document order of keys (sorted).
pub fn flatten(value: &Value) -> BTreeMap<String, Leaf> {
    let mut out = BTreeMap::new();
    walk(value, String::new(), &mut out);
    out
}

fn walk(value: &Value, path: String, out: &mut BTreeMap<String, Leaf>) {
    let join = |key: &str| {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    };
    match value {
        Value::Null => {}
        Value::Bool(b) => {
            out.insert(path, Leaf::Text(b.to_string()));
        }
        Value::Number(n) => {
            out.insert(path, Leaf::Number(n.as_f64().unwrap_or(f64::NAN)));
        }
        Value::String(s) => {
            out.insert(path, Leaf::Text(s.clone()));
        }
        Value::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let name = ["id", "zone", "service"]
                    .iter()
                    .find_map(|k| item.get(k).and_then(Value::as_str))
                    .map_or_else(|| i.to_string(), str::to_string);
                walk(item, format!("{path}[{name}]"), out);
            }
        }
        Value::Object(map) => {
            for (k, v) in map {
                walk(v, join(k), out);
            }
        }
    }
}

/// The figures of `a` and `b` that differ by more than `rel_tol` (relative, numbers) or
/// at all (texts), and those present on one side only.
pub fn differences(a: &Value, b: &Value, rel_tol: f64) -> Vec<Difference> {
    let (fa, fb) = (flatten(a), flatten(b));
    let mut out = Vec::new();
    for (path, va) in &fa {
        match fb.get(path) {
            None => out.push(Difference {
                path: path.clone(),
                a: Some(va.clone()),
                b: None,
            }),
            Some(vb) => {
                let differ = match (va, vb) {
                    (Leaf::Number(x), Leaf::Number(y)) => {
                        (x - y).abs() > rel_tol * x.abs().max(y.abs())
                    }
                    _ => va != vb,
                };
                if differ {
                    out.push(Difference {
                        path: path.clone(),
                        a: Some(va.clone()),
                        b: Some(vb.clone()),
                    });
                }
            }
        }
    }
    for (path, vb) in &fb {
        if !fa.contains_key(path) {
            out.push(Difference {
                path: path.clone(),
                a: None,
                b: Some(vb.clone()),
            });
        }
    }
    out.sort_by(|x, y| x.path.cmp(&y.path));
    out
}

/// Reads `summary.json` at `path`, or in the folder `path`.
pub fn read_summary(path: &Path) -> Result<Value, CompareError> {
    let file = if path.is_dir() {
        path.join("summary.json")
    } else {
        path.to_owned()
    };
    let text = std::fs::read_to_string(&file).map_err(|source| CompareError::Io {
        path: file.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| CompareError::Json { path: file, source })
}

/// The differences as a table for the terminal.
pub fn format_differences(a_name: &str, b_name: &str, diffs: &[Difference]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    if diffs.is_empty() {
        let _ = writeln!(s, "no differences between {a_name} and {b_name}");
        return s;
    }
    let width = diffs
        .iter()
        .map(|d| d.path.len())
        .max()
        .unwrap_or(10)
        .min(72);
    let _ = writeln!(
        s,
        "{:<width$}  {:>14}  {:>14}  {:>12}  {:>9}",
        "figure", "A", "B", "B - A", "change"
    );
    let show = |v: &Option<Leaf>| v.as_ref().map_or("-".to_string(), Leaf::to_string);
    for d in diffs {
        let (delta, rel) = match d.change() {
            Some((delta, rel)) => (
                short(round_sig(delta, 4)),
                rel.map_or(String::new(), |r| format!("{:+.1} %", 100.0 * r)),
            ),
            None => (String::new(), String::new()),
        };
        let _ = writeln!(
            s,
            "{:<width$}  {:>14}  {:>14}  {:>12}  {:>9}",
            d.path,
            show(&d.a),
            show(&d.b),
            delta,
            rel
        );
    }
    let _ = writeln!(
        s,
        "{} figures differ (A = {a_name}, B = {b_name})",
        diffs.len()
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn arrays_are_matched_by_id_and_changes_measured() {
        let a = json!({"electrical": {"substations": [
            {"id": "SS01", "peak_power_kw": 1000.0, "pass": true},
            {"id": "SS02", "peak_power_kw": 2000.0, "pass": true}]}});
        let b = json!({"electrical": {"substations": [
            {"id": "SS02", "peak_power_kw": 2500.0, "pass": false},
            {"id": "SS01", "peak_power_kw": 1000.0, "pass": true}]}, "extra": 1});
        let d = differences(&a, &b, 1e-9);
        let paths: Vec<&str> = d.iter().map(|x| x.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "electrical.substations[SS02].pass",
                "electrical.substations[SS02].peak_power_kw",
                "extra"
            ]
        );
        assert_eq!(d[1].change(), Some((500.0, Some(0.25))));
        assert_eq!(d[2].a, None);
        let text = format_differences("a", "b", &d);
        assert!(
            text.contains("+25.0 %") && text.contains("3 figures differ"),
            "{text}"
        );
    }

    #[test]
    fn tolerance_hides_rounding() {
        let a = json!({"x": 1.0, "y": 0.0});
        let b = json!({"x": 1.0 + 1e-12, "y": 0.0});
        assert!(differences(&a, &b, 1e-9).is_empty());
        assert_eq!(differences(&a, &b, 0.0).len(), 1);
    }

    #[test]
    fn significant_digits() {
        assert_eq!(round_sig(1234.5678, 3), 1230.0);
        assert_eq!(round_sig(-0.00123456, 2), -0.0012);
        assert_eq!(round_sig(0.0, 3), 0.0);
    }
}
