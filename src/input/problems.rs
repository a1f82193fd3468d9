//! Collecting semantic validation problems, each tagged with its JSON path.

use std::fmt::Display;

use super::path::{JsonPath, PathSeg};

/// One semantic problem: where (JSON path) and what (message).
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub path: JsonPath,
    pub message: String,
}

/// Semantic validation of an already deserialized input value.
///
/// Paths pushed with [`Problems::field`] / [`Problems::index`] must use the JSON
/// names (after any serde renames), so that the problems can be located in the file.
pub trait Validate {
    fn validate(&self, p: &mut Problems);
}

impl<T: Validate + ?Sized> Validate for Box<T> {
    fn validate(&self, p: &mut Problems) {
        (**self).validate(p);
    }
}

impl<T: Validate> Validate for Option<T> {
    fn validate(&self, p: &mut Problems) {
        if let Some(v) = self {
            v.validate(p);
        }
    }
}

impl<T: Validate> Validate for [T] {
    fn validate(&self, p: &mut Problems) {
        for (i, v) in self.iter().enumerate() {
            p.index(i, |p| v.validate(p));
        }
    }
}

impl<T: Validate> Validate for Vec<T> {
    fn validate(&self, p: &mut Problems) {
        self.as_slice().validate(p);
    }
}

/// Collects all problems found while validating; keeps a stack of the current
/// JSON path.
#[derive(Debug, Default)]
pub struct Problems {
    path: JsonPath,
    found: Vec<Problem>,
}

/// Unit implied by a field name's suffix (`tare_mass_t` -> `t`), used in messages.
/// Compound names (`a_kgf_per_t`) get none.
pub fn unit_of(name: &str) -> Option<&'static str> {
    const UNITS: &[(&str, &str)] = &[
        ("_m_s2", "m/s^2"),
        ("_m_s", "m/s"),
        ("_kmh", "km/h"),
        ("_km", "km"),
        ("_kn", "kN"),
        ("_kw", "kW"),
        ("_kv", "kV"),
        ("_kg", "kg"),
        ("_ohm_km", "ohm/km"),
        ("_ohm", "ohm"),
        ("_pct", "%"),
        ("_t", "t"),
        ("_s", "s"),
        ("_m", "m"),
        ("_n", "N"),
        ("_w", "W"),
        ("_v", "V"),
        ("_a", "A"),
    ];
    let lower = name.to_ascii_lowercase();
    if lower.contains("_per_") || lower.starts_with("per_") {
        return None;
    }
    UNITS
        .iter()
        .filter(|(suffix, _)| lower.ends_with(suffix))
        .max_by_key(|(suffix, _)| suffix.len())
        .map(|(_, unit)| *unit)
}

fn with_unit(value: impl Display, name: &str) -> String {
    match unit_of(name) {
        Some(u) => format!("{value} {u}"),
        None => value.to_string(),
    }
}

impl Problems {
    pub fn new() -> Self {
        Self::default()
    }

    /// Current path (where `error_here` would report).
    pub fn path(&self) -> &JsonPath {
        &self.path
    }

    pub fn is_empty(&self) -> bool {
        self.found.is_empty()
    }

    pub fn len(&self) -> usize {
        self.found.len()
    }

    pub fn problems(&self) -> &[Problem] {
        &self.found
    }

    pub fn into_vec(self) -> Vec<Problem> {
        self.found
    }

    /// Runs `f` with `seg` pushed on the path.
    pub fn at<R>(&mut self, seg: impl Into<PathSeg>, f: impl FnOnce(&mut Self) -> R) -> R {
        self.path.push(seg);
        let r = f(self);
        self.path.pop();
        r
    }

    /// Runs `f` inside object member `name`.
    pub fn field<R>(&mut self, name: &str, f: impl FnOnce(&mut Self) -> R) -> R {
        self.at(name, f)
    }

    /// Runs `f` inside array element `i`.
    pub fn index<R>(&mut self, i: usize, f: impl FnOnce(&mut Self) -> R) -> R {
        self.at(i, f)
    }

    /// Validates `value` as member `name`.
    pub fn validate_field<T: Validate + ?Sized>(&mut self, name: &str, value: &T) {
        self.field(name, |p| value.validate(p));
    }

    /// Records a problem at the current path with a free-form message.
    pub fn message_here(&mut self, message: impl Into<String>) {
        self.found.push(Problem {
            path: self.path.clone(),
            message: message.into(),
        });
    }

    /// Records a problem at member `name` with a free-form message.
    pub fn message(&mut self, name: &str, message: impl Into<String>) {
        self.field(name, |p| p.message_here(message));
    }

    /// Records "`expected`, found `found`" at member `name`.
    pub fn error(&mut self, name: &str, found: impl Display, expected: impl Display) {
        self.message(name, format!("{expected}, found {found}"));
    }

    /// Records "`expected`, found `found`" at the current path.
    pub fn error_here(&mut self, found: impl Display, expected: impl Display) {
        self.message_here(format!("{expected}, found {found}"));
    }

    /// Records "`expected`, found \"id\"" at element `[i]` of the current path for every
    /// `given[i]` that is not one of `known`.
    pub fn unknown_ids(&mut self, given: &[String], known: &[&str], expected: impl Display) {
        for (i, id) in given.iter().enumerate() {
            if !known.contains(&id.as_str()) {
                self.index(i, |p| p.error_here(format!("{id:?}"), &expected));
            }
        }
    }

    /// Records `message` at member `name` unless `ok`. Returns `ok`.
    pub fn check(&mut self, ok: bool, name: &str, message: impl Into<String>) -> bool {
        if !ok {
            self.message(name, message);
        }
        ok
    }

    /// Value must be a finite number. Returns whether it was.
    pub fn finite(&mut self, name: &str, value: f64) -> bool {
        let ok = value.is_finite();
        if !ok {
            self.error(name, value, "must be a finite number");
        }
        ok
    }

    /// Value must be finite and > 0.
    pub fn positive(&mut self, name: &str, value: f64) -> bool {
        let ok = value.is_finite() && value > 0.0;
        if !ok {
            self.error(name, value, format!("must be > {}", with_unit(0, name)));
        }
        ok
    }

    /// Value must be finite and >= 0.
    pub fn non_negative(&mut self, name: &str, value: f64) -> bool {
        let ok = value.is_finite() && value >= 0.0;
        if !ok {
            self.error(name, value, format!("must be >= {}", with_unit(0, name)));
        }
        ok
    }

    /// Value must be finite and within `lo..=hi`.
    pub fn in_range(&mut self, name: &str, value: f64, lo: f64, hi: f64) -> bool {
        let ok = value.is_finite() && value >= lo && value <= hi;
        if !ok {
            let expected = format!("must be between {lo} and {}", with_unit(hi, name));
            self.error(name, value, expected);
        }
        ok
    }

    /// Slice must have at least one element.
    pub fn non_empty<T>(&mut self, name: &str, values: &[T]) -> bool {
        self.check(!values.is_empty(), name, "must not be empty")
    }

    /// Every element must be finite and greater than the previous one; each
    /// offending element is reported at `name[i]`. Returns whether all were.
    pub fn strictly_increasing(&mut self, name: &str, values: &[f64]) -> bool {
        self.monotonic(name, values, true)
    }

    /// Like [`Problems::strictly_increasing`] but equal neighbours are allowed.
    pub fn non_decreasing(&mut self, name: &str, values: &[f64]) -> bool {
        self.monotonic(name, values, false)
    }

    fn monotonic(&mut self, name: &str, values: &[f64], strict: bool) -> bool {
        let before = self.found.len();
        self.field(name, |p| {
            for (i, &v) in values.iter().enumerate() {
                if !v.is_finite() {
                    p.index(i, |p| p.error_here(v, "must be a finite number"));
                    continue;
                }
                let Some(&prev) = i.checked_sub(1).and_then(|j| values.get(j)) else {
                    continue;
                };
                if !prev.is_finite() {
                    continue;
                }
                let bad = if strict { v <= prev } else { v < prev };
                if bad {
                    let rel = if strict { ">" } else { ">=" };
                    let expected = format!("must be {rel} the previous value {prev}");
                    p.index(i, |p| p.error_here(v, expected));
                }
            }
        });
        self.found.len() == before
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_and_helpers() {
        let mut p = Problems::new();
        p.field("services", |p| {
            p.index(3, |p| {
                p.field("stops", |p| p.index(2, |p| p.non_negative("dwell_s", -1.0)))
            })
        });
        assert!(p.positive("tare_mass_t", 2.0));
        assert!(!p.positive("tare_mass_t", f64::NAN));
        assert!(!p.in_range("gradient_pct", 12.0, -4.0, 4.0));
        assert!(!p.strictly_increasing("x_m", &[0.0, 5.0, 5.0, 4.0, f64::INFINITY]));
        assert!(p.non_decreasing("y", &[0.0, 0.0, 1.0]));
        assert!(!p.non_empty::<u8>("cars", &[]));
        let got: Vec<String> = p
            .problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect();
        assert_eq!(
            got,
            [
                "services[3].stops[2].dwell_s: must be >= 0 s, found -1",
                "tare_mass_t: must be > 0 t, found NaN",
                "gradient_pct: must be between -4 and 4 %, found 12",
                "x_m[2]: must be > the previous value 5, found 5",
                "x_m[3]: must be > the previous value 5, found 4",
                "x_m[4]: must be a finite number, found inf",
                "cars: must not be empty",
            ]
        );
        assert!(p.path().is_root());
    }

    #[test]
    fn units_from_suffix() {
        assert_eq!(unit_of("tare_mass_t"), Some("t"));
        assert_eq!(unit_of("max_speed_kmh"), Some("km/h"));
        assert_eq!(unit_of("accel_m_s2"), Some("m/s^2"));
        assert_eq!(unit_of("r_ohm_km"), Some("ohm/km"));
        assert_eq!(unit_of("name"), None);
        assert_eq!(unit_of("a_kgf_per_t"), None);
        assert_eq!(unit_of("per_mille"), None);
    }
}
