//! Sweep files (`studies/*sweep*.json`): one base study and the dimensions to vary over it
//! (headway grid, random disturbances, outage sets, substation types, rolling stock), the
//! Monte Carlo repetitions per point and one master seed. [`crate::study::sweep`] expands a
//! sweep into scenarios, runs them and aggregates the results.
//!
//! Checks that need the base study (station, pattern, substation and rolling stock ids)
//! are made by [`crate::study::sweep::SweepPlan::load`]; the checks here need nothing but
//! the file.

use std::collections::{BTreeMap, HashSet};

use super::timetable::TimeOfDay;
use crate::input::{Problems, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Trailing windows (s) the RMS current figure may use: those every study computes.
pub const SWEEP_RMS_WINDOWS_S: [f64; 8] =
    [1.0, 60.0, 300.0, 900.0, 1800.0, 3600.0, 7200.0, 10800.0];

/// Most scenarios one sweep may expand to.
pub const MAX_SCENARIOS: u64 = 100_000_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// The base study file, relative to this file.
    pub study: String,
    /// Start of the simulated window, instead of the base study's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<TimeOfDay>,
    /// End of the simulated window, instead of the base study's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<TimeOfDay>,
    /// Master seed of every scenario's random numbers.
    #[serde(default)]
    pub seed: u64,
    /// Monte Carlo repetitions of each sweep point (default 1).
    #[serde(default = "one")]
    pub repetitions: u32,
    /// When true, repetition r of every point draws the same random numbers (common random
    /// numbers: comparisons between points are not blurred by different draws); when false
    /// (default) every scenario has a stream of its own.
    #[serde(default)]
    pub common_random_numbers: bool,
    /// Trailing window (s) of the RMS current figure of each substation: 1, 60, 300, 900,
    /// 1800, 3600 (default), 7200 or 10800. A window longer than the run is the whole run.
    #[serde(default = "default_rms_window_s")]
    pub rms_window_s: f64,
    /// Headways to try; omit to keep the timetable's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub headway: Option<HeadwayGrid>,
    /// Random disturbance models to try (dwell scatter, departure jitter, primary delays);
    /// omit for an undisturbed timetable.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbances: Vec<Disturbance>,
    /// Outage cases to try; omit to keep the base study's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outages: Option<OutageCases>,
    /// Substation types to try; omit to keep the network's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub substation_types: Vec<SubstationType>,
    /// Rolling stock alternatives to try; omit to keep the base study's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rolling_stock: Vec<StockAlternative>,
}

fn one() -> u32 {
    1
}

fn default_rms_window_s() -> f64 {
    3600.0
}

/// Headways to try: each replaces the `headway_s` of every timetable period that overlaps
/// `from`-`to` (default: every period) in `patterns` (default: every pattern). Periods are
/// not split: one that overlaps the window gets the new headway over its whole length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HeadwayGrid {
    pub values_s: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<TimeOfDay>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<TimeOfDay>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub patterns: Vec<String>,
}

/// One random disturbance model. Draws are late-side only: a negative draw counts as 0 s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    pub label: String,
    /// Late departure of every service from its origin (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub departure_jitter_s: Option<Distribution>,
    /// Extra dwell at the intermediate stops of each station class.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dwell: Vec<DwellClass>,
    /// Random primary delays: an incident that holds a train at one stop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary_delays: Option<PrimaryDelays>,
}

/// Extra dwell (s) drawn for every stop of a service at one of `stations` (origin and
/// terminus excluded: the origin's extra is `departure_jitter_s`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DwellClass {
    #[serde(default)]
    pub label: String,
    pub stations: Vec<String>,
    pub extra_dwell_s: Distribution,
}

/// Each service is hit with `probability`; then one of its stops (among `stations`, default
/// any stop but the terminus, origin included) is drawn uniformly and held `delay_s` more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PrimaryDelays {
    pub probability: f64,
    pub delay_s: Distribution,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stations: Vec<String>,
}

/// A distribution of durations (s), e.g. `{"lognormal": {"mean_s": 10, "std_s": 8}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Distribution {
    /// Always `value_s`.
    Fixed { value_s: f64 },
    /// Normal with mean and standard deviation.
    Normal { mean_s: f64, std_s: f64 },
    /// Log-normal with the given mean and standard deviation of the duration itself
    /// (sigma^2 = ln(1 + (std/mean)^2), mu = ln(mean) - sigma^2 / 2).
    Lognormal { mean_s: f64, std_s: f64 },
    /// Exponential with the given mean.
    Exponential { mean_s: f64 },
    /// Uniform on [min_s, max_s].
    Uniform { min_s: f64, max_s: f64 },
    /// One of the observed `values_s`, each equally likely.
    Empirical { values_s: Vec<f64> },
}

/// Outage cases: the base case (nothing more out) and every single substation out in turn
/// when `n_minus_1`, then each of `sets` (element ids out together; `[]` is the base case).
/// They add to the base study's `outages`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OutageCases {
    #[serde(default)]
    pub n_minus_1: bool,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<Vec<String>>,
}

/// A substation type to try on `substations` (default: all). With none of `diode`,
/// `reversible`, `mvdc_converter` the substations stay as in the network file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SubstationType {
    /// Name in the results (default: the kind, e.g. "reversible").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub substations: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diode: Option<DiodeChange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reversible: Option<ReversibleChange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mvdc_converter: Option<MvdcChange>,
}

/// Diode rectifier; an omitted value keeps the substation's own (for an MVDC converter:
/// its set point and droop).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DiodeChange {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_load_v: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub internal_resistance_ohm: Option<f64>,
}

/// Reversible substation: the rectifier as in the file (or as given) plus an inverter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReversibleChange {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_load_v: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub internal_resistance_ohm: Option<f64>,
    pub inverter_start_v: f64,
    pub inverter_max_power_kw: f64,
    pub inverter_efficiency: f64,
}

/// DC/DC converter fed from the network's MVDC grid at `mvdc_node` (omit to keep the
/// node of a substation that already is a converter).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MvdcChange {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mvdc_node: Option<String>,
    pub set_point_v: f64,
    pub droop_ohm: f64,
    pub max_power_kw: f64,
    pub efficiency: f64,
}

/// Rolling stock files replacing the base study's, by the study's stock ids (ids not
/// named keep the base study's file); paths relative to the sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StockAlternative {
    /// Name in the results (default: the file names).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    pub files: BTreeMap<String, String>,
}

impl Distribution {
    /// The kind's name as written in files.
    pub fn kind(&self) -> &'static str {
        match self {
            Distribution::Fixed { .. } => "fixed",
            Distribution::Normal { .. } => "normal",
            Distribution::Lognormal { .. } => "lognormal",
            Distribution::Exponential { .. } => "exponential",
            Distribution::Uniform { .. } => "uniform",
            Distribution::Empirical { .. } => "empirical",
        }
    }

    /// Whether draws vary (false for `fixed` and for a one-value or zero-spread law).
    pub fn is_random(&self) -> bool {
        match self {
            Distribution::Fixed { .. } => false,
            Distribution::Normal { std_s, .. } | Distribution::Lognormal { std_s, .. } => {
                *std_s > 0.0
            }
            Distribution::Exponential { .. } => true,
            Distribution::Uniform { min_s, max_s } => max_s > min_s,
            Distribution::Empirical { values_s } => {
                values_s.iter().any(|v| Some(v) != values_s.first())
            }
        }
    }
}

/// Largest magnitude accepted for a duration parameter (s): one day.
const MAX_DURATION_S: f64 = 86_400.0;

impl Validate for Distribution {
    fn validate(&self, p: &mut Problems) {
        let finite = |p: &mut Problems, name: &str, v: f64| {
            if !(v.is_finite() && v.abs() <= MAX_DURATION_S) {
                p.error(
                    name,
                    v,
                    format!("must be a finite number within +-{MAX_DURATION_S} s"),
                );
                false
            } else {
                true
            }
        };
        p.field(self.kind(), |p| match self {
            Distribution::Fixed { value_s } => {
                finite(p, "value_s", *value_s);
            }
            Distribution::Normal { mean_s, std_s } => {
                finite(p, "mean_s", *mean_s);
                if p.non_negative("std_s", *std_s) {
                    finite(p, "std_s", *std_s);
                }
            }
            Distribution::Lognormal { mean_s, std_s } => {
                if p.positive("mean_s", *mean_s) {
                    finite(p, "mean_s", *mean_s);
                }
                if p.non_negative("std_s", *std_s) {
                    finite(p, "std_s", *std_s);
                }
            }
            Distribution::Exponential { mean_s } => {
                if p.positive("mean_s", *mean_s) {
                    finite(p, "mean_s", *mean_s);
                }
            }
            Distribution::Uniform { min_s, max_s } => {
                let ok = finite(p, "min_s", *min_s) & finite(p, "max_s", *max_s);
                if ok && max_s < min_s {
                    p.error("max_s", max_s, format!("must be >= min_s ({min_s} s)"));
                }
            }
            Distribution::Empirical { values_s } => {
                if p.non_empty("values_s", values_s) {
                    p.field("values_s", |p| {
                        for (i, v) in values_s.iter().enumerate() {
                            p.index(i, |p| {
                                if !(v.is_finite() && v.abs() <= MAX_DURATION_S) {
                                    p.error_here(
                                        v,
                                        format!(
                                            "must be a finite number within +-{MAX_DURATION_S} s"
                                        ),
                                    );
                                }
                            });
                        }
                    });
                }
            }
        });
    }
}

/// Reports empty and repeated labels of one dimension at `name[i].label`.
fn unique_labels<'a>(p: &mut Problems, name: &str, labels: impl Iterator<Item = Option<&'a str>>) {
    let mut seen = HashSet::new();
    p.field(name, |p| {
        for (i, label) in labels.enumerate() {
            let Some(label) = label else { continue };
            p.index(i, |p| {
                if label.trim().is_empty() {
                    p.message("label", "must not be empty");
                } else if !seen.insert(label.to_owned()) {
                    p.error(
                        "label",
                        format!("{label:?}"),
                        format!("must be unique among the {name}"),
                    );
                }
            });
        }
    });
}

fn non_empty_ids(p: &mut Problems, name: &str, ids: &[String]) {
    p.field(name, |p| {
        for (i, id) in ids.iter().enumerate() {
            if id.trim().is_empty() {
                p.index(i, |p| p.message_here("must not be empty"));
            }
        }
    });
}

impl Validate for Sweep {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.check(!self.study.trim().is_empty(), "study", "must not be empty");
        if let (Some(start), Some(end)) = (self.start, self.end)
            && end <= start
        {
            p.error(
                "end",
                format!("{:?}", end.to_string()),
                format!("must be after start ({start})"),
            );
        }
        p.check(self.repetitions >= 1, "repetitions", "must be at least 1");
        if !SWEEP_RMS_WINDOWS_S.contains(&self.rms_window_s) {
            p.error(
                "rms_window_s",
                self.rms_window_s,
                format!("must be one of {SWEEP_RMS_WINDOWS_S:?} s"),
            );
        }
        if let Some(h) = &self.headway {
            p.field("headway", |p| {
                if p.non_empty("values_s", &h.values_s) {
                    p.field("values_s", |p| {
                        let mut seen: Vec<f64> = Vec::new();
                        for (i, &v) in h.values_s.iter().enumerate() {
                            p.index(i, |p| {
                                if !(v.is_finite() && v > 0.0 && v <= MAX_DURATION_S) {
                                    p.error_here(
                                        v,
                                        format!(
                                            "a headway must be > 0 s and at most {MAX_DURATION_S} s"
                                        ),
                                    );
                                } else if seen.contains(&v) {
                                    p.error_here(v, "must not repeat an earlier headway");
                                }
                                seen.push(v);
                            });
                        }
                    });
                }
                if let (Some(from), Some(to)) = (h.from, h.to)
                    && to <= from
                {
                    p.error(
                        "to",
                        format!("{:?}", to.to_string()),
                        format!("must be after from ({from})"),
                    );
                }
                non_empty_ids(p, "patterns", &h.patterns);
            });
        }
        unique_labels(
            p,
            "disturbances",
            self.disturbances.iter().map(|d| Some(d.label.as_str())),
        );
        p.field("disturbances", |p| {
            for (i, d) in self.disturbances.iter().enumerate() {
                p.index(i, |p| d.validate(p));
            }
        });
        if let Some(o) = &self.outages {
            p.field("outages", |p| {
                if !o.n_minus_1 && o.sets.is_empty() {
                    p.message_here("give \"n_minus_1\": true or at least one of \"sets\"");
                }
                p.field("sets", |p| {
                    for (i, set) in o.sets.iter().enumerate() {
                        p.index(i, |p| {
                            let mut seen = HashSet::new();
                            for (k, id) in set.iter().enumerate() {
                                p.index(k, |p| {
                                    if id.trim().is_empty() {
                                        p.message_here("must not be empty");
                                    } else if !seen.insert(id.as_str()) {
                                        p.error_here(
                                            format!("{id:?}"),
                                            "must not repeat an id of this set",
                                        );
                                    }
                                });
                            }
                        });
                    }
                });
            });
        }
        unique_labels(
            p,
            "substation_types",
            self.substation_types.iter().map(|t| t.label.as_deref()),
        );
        p.field("substation_types", |p| {
            for (i, t) in self.substation_types.iter().enumerate() {
                p.index(i, |p| t.validate(p));
            }
        });
        unique_labels(
            p,
            "rolling_stock",
            self.rolling_stock.iter().map(|s| s.label.as_deref()),
        );
        p.field("rolling_stock", |p| {
            for (i, s) in self.rolling_stock.iter().enumerate() {
                p.index(i, |p| {
                    if p.check(
                        !s.files.is_empty(),
                        "files",
                        "must name at least one rolling stock file",
                    ) {
                        p.field("files", |p| {
                            for (id, path) in &s.files {
                                if path.trim().is_empty() {
                                    p.message(id, "must not be empty");
                                }
                            }
                        });
                    }
                });
            }
        });
    }
}

impl Validate for Disturbance {
    fn validate(&self, p: &mut Problems) {
        if let Some(d) = &self.departure_jitter_s {
            p.validate_field("departure_jitter_s", d);
        }
        p.field("dwell", |p| {
            for (i, c) in self.dwell.iter().enumerate() {
                p.index(i, |p| {
                    p.non_empty("stations", &c.stations);
                    non_empty_ids(p, "stations", &c.stations);
                    p.validate_field("extra_dwell_s", &c.extra_dwell_s);
                });
            }
        });
        if let Some(d) = &self.primary_delays {
            p.field("primary_delays", |p| {
                if !(d.probability >= 0.0 && d.probability <= 1.0) {
                    p.error(
                        "probability",
                        d.probability,
                        "must be a probability between 0 and 1",
                    );
                }
                p.validate_field("delay_s", &d.delay_s);
                non_empty_ids(p, "stations", &d.stations);
            });
        }
    }
}

impl Validate for SubstationType {
    fn validate(&self, p: &mut Problems) {
        let kinds = [
            self.diode.is_some(),
            self.reversible.is_some(),
            self.mvdc_converter.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() > 1 {
            p.message_here("give at most one of \"diode\", \"reversible\", \"mvdc_converter\"");
        }
        non_empty_ids(p, "substations", &self.substations);
        let opt_positive = |p: &mut Problems, name: &str, v: Option<f64>| {
            if let Some(v) = v {
                p.positive(name, v);
            }
        };
        let efficiency = |p: &mut Problems, name: &str, v: f64| {
            if !(v > 0.0 && v <= 1.0) {
                p.error(name, v, "must be in (0, 1]");
            }
        };
        if let Some(d) = &self.diode {
            p.field("diode", |p| {
                opt_positive(p, "no_load_v", d.no_load_v);
                opt_positive(p, "internal_resistance_ohm", d.internal_resistance_ohm);
            });
        }
        if let Some(r) = &self.reversible {
            p.field("reversible", |p| {
                opt_positive(p, "no_load_v", r.no_load_v);
                opt_positive(p, "internal_resistance_ohm", r.internal_resistance_ohm);
                if p.positive("inverter_start_v", r.inverter_start_v)
                    && let Some(e) = r.no_load_v
                    && r.inverter_start_v < e
                {
                    p.error(
                        "inverter_start_v",
                        r.inverter_start_v,
                        format!("must be at least no_load_v ({e} V)"),
                    );
                }
                p.positive("inverter_max_power_kw", r.inverter_max_power_kw);
                efficiency(p, "inverter_efficiency", r.inverter_efficiency);
            });
        }
        if let Some(m) = &self.mvdc_converter {
            p.field("mvdc_converter", |p| {
                p.positive("set_point_v", m.set_point_v);
                p.positive("droop_ohm", m.droop_ohm);
                p.positive("max_power_kw", m.max_power_kw);
                efficiency(p, "efficiency", m.efficiency);
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{deserialize_str, parse_str};

    fn problems(text: &str) -> Vec<String> {
        let s: Sweep = deserialize_str("s.json", text).unwrap();
        let mut p = Problems::new();
        s.validate(&mut p);
        p.problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect()
    }

    #[test]
    fn a_minimal_sweep_parses_with_defaults() {
        let s: Sweep = parse_str("s.json", r#"{"name": "s", "study": "metro_day.json"}"#).unwrap();
        assert_eq!(s.repetitions, 1);
        assert_eq!(s.seed, 0);
        assert_eq!(s.rms_window_s, 3600.0);
        assert!(!s.common_random_numbers);
    }

    #[test]
    fn reports_bad_grids_and_distribution_parameters() {
        let got = problems(
            r#"{"name": "s", "study": "b.json", "repetitions": 0, "rms_window_s": 42,
                "headway": {"values_s": [120, -5, 120], "from": "09:00", "to": "08:00"},
                "disturbances": [
                  {"label": "a", "departure_jitter_s": {"normal": {"mean_s": 0, "std_s": -1}},
                   "dwell": [{"stations": [], "extra_dwell_s": {"lognormal": {"mean_s": 0, "std_s": 3}}}],
                   "primary_delays": {"probability": 1.5, "delay_s": {"uniform": {"min_s": 9, "max_s": 3}}}},
                  {"label": "a", "departure_jitter_s": {"exponential": {"mean_s": 0}}},
                  {"label": "b", "departure_jitter_s": {"empirical": {"values_s": []}}}
                ],
                "outages": {},
                "substation_types": [{"diode": {}, "reversible": {"inverter_start_v": 1, "inverter_max_power_kw": 0, "inverter_efficiency": 2, "no_load_v": 1650}}]}"#,
        );
        assert_eq!(
            got,
            [
                "repetitions: must be at least 1",
                "rms_window_s: must be one of [1.0, 60.0, 300.0, 900.0, 1800.0, 3600.0, 7200.0, 10800.0] s, found 42",
                "headway.values_s[1]: a headway must be > 0 s and at most 86400 s, found -5",
                "headway.values_s[2]: must not repeat an earlier headway, found 120",
                "headway.to: must be after from (09:00:00), found \"08:00:00\"",
                "disturbances[1].label: must be unique among the disturbances, found \"a\"",
                "disturbances[0].departure_jitter_s.normal.std_s: must be >= 0 s, found -1",
                "disturbances[0].dwell[0].stations: must not be empty",
                "disturbances[0].dwell[0].extra_dwell_s.lognormal.mean_s: must be > 0 s, found 0",
                "disturbances[0].primary_delays.probability: must be a probability between 0 and 1, found 1.5",
                "disturbances[0].primary_delays.delay_s.uniform.max_s: must be >= min_s (9 s), found 3",
                "disturbances[1].departure_jitter_s.exponential.mean_s: must be > 0 s, found 0",
                "disturbances[2].departure_jitter_s.empirical.values_s: must not be empty",
                "outages: give \"n_minus_1\": true or at least one of \"sets\"",
                "substation_types[0]: give at most one of \"diode\", \"reversible\", \"mvdc_converter\"",
                "substation_types[0].reversible.inverter_start_v: must be at least no_load_v (1650 V), found 1",
                "substation_types[0].reversible.inverter_max_power_kw: must be > 0 kW, found 0",
                "substation_types[0].reversible.inverter_efficiency: must be in (0, 1], found 2",
            ]
        );
    }

    #[test]
    fn randomness_of_distributions() {
        assert!(!Distribution::Fixed { value_s: 3.0 }.is_random());
        assert!(
            !Distribution::Normal {
                mean_s: 3.0,
                std_s: 0.0
            }
            .is_random()
        );
        assert!(Distribution::Exponential { mean_s: 3.0 }.is_random());
        assert!(
            !Distribution::Empirical {
                values_s: vec![2.0, 2.0]
            }
            .is_random()
        );
        assert!(
            Distribution::Empirical {
                values_s: vec![2.0, 5.0]
            }
            .is_random()
        );
    }
}
