//! Study files (`studies/*.json`): which network, timetable and rolling stock to simulate,
//! over which time window, at which step, with which outputs. Paths are relative to the
//! study file. [`crate::traffic::graph::LoadedStudy`] loads them all with cross-file checks.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::timetable::TimeOfDay;
use crate::input::{Problems, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Network file, relative to this file.
    pub network: String,
    /// Timetable file, relative to this file.
    pub timetable: String,
    /// Rolling stock files by the ids the timetable uses, relative to this file.
    pub rolling_stock: BTreeMap<String, String>,
    /// Start of the simulated window (time of day).
    pub start: TimeOfDay,
    /// End of the simulated window (time of day, may be past "24:00:00").
    pub end: TimeOfDay,
    /// Simulation timestep (s).
    #[serde(default = "default_step_s")]
    pub step_s: f64,
    #[serde(default)]
    pub outputs: Outputs,
    /// How trains are kept apart (default: moving block with a 50 m margin).
    #[serde(default)]
    pub separation: SeparationRule,
    /// Extra dwell forced on given services, to study how delays propagate.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub delays: Vec<DelayInjection>,
    /// Solve the traction power supply every step when the network has electrical data
    /// (default); `false` runs the trains at nominal voltage.
    #[serde(default = "default_true")]
    pub power_flow: bool,
    /// Ids of electrical elements out of service (substations, feeders, ties, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<String>,
}

fn default_true() -> bool {
    true
}

/// A separation rule: `{"moving_block": {"margin_m": 50}}` or
/// `{"fixed_block": {"block_length_m": 800, "aspects": 3}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SeparationRule {
    /// The follower keeps its braking distance plus `margin_m` behind the train ahead.
    MovingBlock { margin_m: f64 },
    /// Signals every `block_length_m` along each track; `aspects` 2 or 3.
    FixedBlock { block_length_m: f64, aspects: u8 },
}

impl Default for SeparationRule {
    fn default() -> Self {
        SeparationRule::MovingBlock { margin_m: 50.0 }
    }
}

/// `extra_dwell_s` more dwell for service `service` (e.g. "UP-28") at `station`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DelayInjection {
    pub service: String,
    pub station: String,
    pub extra_dwell_s: f64,
}

fn default_step_s() -> f64 {
    1.0
}

/// What to write besides the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Outputs {
    /// Sample every train's position, speed and power at this interval (s); omit for none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory_interval_s: Option<f64>,
    /// Actual arrival and departure of every service at every stop.
    #[serde(default = "yes")]
    pub service_times: bool,
    /// Train set of every service, and the number of sets needed.
    #[serde(default = "yes")]
    pub train_sets: bool,
    /// Substation loading over time (`substation_timeseries.csv`): mean power and RMS
    /// current of every substation over consecutive intervals of this length (s).
    #[serde(default = "default_supply_interval_s")]
    pub supply_interval_s: f64,
    /// Services (ids such as `"UP-12"`) drawn in `pantograph_voltage.svg` and
    /// `train_power.svg`, every step; default: the service that saw the lowest voltage
    /// (its power plot needs `trajectory_interval_s`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plot_services: Vec<String>,
}

fn default_supply_interval_s() -> f64 {
    60.0
}

fn yes() -> bool {
    true
}

impl Default for Outputs {
    fn default() -> Self {
        Self {
            trajectory_interval_s: None,
            service_times: true,
            train_sets: true,
            supply_interval_s: default_supply_interval_s(),
            plot_services: Vec::new(),
        }
    }
}

/// Longest accepted timestep (s).
const MAX_STEP_S: f64 = 60.0;

impl Study {
    /// `relative` (a path in the study file) resolved against the study file's folder.
    pub fn resolve(study_file: &Path, relative: &str) -> PathBuf {
        study_file
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(relative)
    }

    /// Simulated duration (s).
    pub fn duration_s(&self) -> f64 {
        self.end.seconds() - self.start.seconds()
    }
}

impl Validate for Study {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.check(
            !self.network.trim().is_empty(),
            "network",
            "must not be empty",
        );
        p.check(
            !self.timetable.trim().is_empty(),
            "timetable",
            "must not be empty",
        );
        if p.check(
            !self.rolling_stock.is_empty(),
            "rolling_stock",
            "must name at least one rolling stock file",
        ) {
            p.field("rolling_stock", |p| {
                for (id, path) in &self.rolling_stock {
                    if id.trim().is_empty() || path.trim().is_empty() {
                        p.message(id, "id and path must not be empty");
                    }
                }
            });
        }
        if self.end <= self.start {
            p.error(
                "end",
                format!("{:?}", self.end.to_string()),
                format!("must be after start ({})", self.start),
            );
        }
        if p.positive("step_s", self.step_s) && self.step_s > MAX_STEP_S {
            p.error(
                "step_s",
                self.step_s,
                format!("must be at most {MAX_STEP_S} s"),
            );
        }
        p.field("separation", |p| match self.separation {
            SeparationRule::MovingBlock { margin_m } => {
                p.field("moving_block", |p| p.non_negative("margin_m", margin_m));
            }
            SeparationRule::FixedBlock {
                block_length_m,
                aspects,
            } => p.field("fixed_block", |p| {
                p.positive("block_length_m", block_length_m);
                p.check(
                    (2..=4).contains(&aspects),
                    "aspects",
                    format!("must be 2, 3 or 4 aspects, found {aspects}"),
                );
            }),
        });
        p.field("delays", |p| {
            for (i, d) in self.delays.iter().enumerate() {
                p.index(i, |p| p.non_negative("extra_dwell_s", d.extra_dwell_s));
            }
        });
        if let Some(dt) = self.outputs.trajectory_interval_s {
            p.field("outputs", |p| {
                if self.step_s > 0.0 && !(dt >= self.step_s && dt.is_finite()) {
                    p.error(
                        "trajectory_interval_s",
                        dt,
                        format!("must be at least step_s ({} s)", self.step_s),
                    );
                }
            });
        }
        let dt = self.outputs.supply_interval_s;
        if self.step_s > 0.0 && !(dt >= self.step_s && dt.is_finite()) {
            p.field("outputs", |p| {
                p.error(
                    "supply_interval_s",
                    dt,
                    format!("must be at least step_s ({} s)", self.step_s),
                )
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{deserialize_str, parse_str};

    #[test]
    fn study_parses_with_defaults() {
        let text = r#"{"name": "s", "network": "n.json", "timetable": "t.json",
                       "rolling_stock": {"emu": "../rolling_stock/e.json"},
                       "start": "05:00", "end": "25:00:00"}"#;
        let s: Study = parse_str("s.json", text).unwrap();
        assert_eq!(s.step_s, 1.0);
        assert_eq!(s.outputs, Outputs::default());
        assert_eq!(s.duration_s(), 20.0 * 3600.0);
        assert_eq!(
            Study::resolve(Path::new("studies/s.json"), "../networks/n.json"),
            Path::new("studies/../networks/n.json")
        );
    }

    #[test]
    fn reports_study_problems() {
        let text = r#"{"name": "s", "network": "", "timetable": "t.json",
                       "rolling_stock": {"emu": ""},
                       "start": "06:00", "end": "05:00", "step_s": 0,
                       "outputs": {"trajectory_interval_s": 0.5}}"#;
        let s: Study = deserialize_str("s.json", text).unwrap();
        let mut p = Problems::new();
        s.validate(&mut p);
        let got: Vec<String> = p
            .problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect();
        assert_eq!(
            got,
            [
                "network: must not be empty",
                "rolling_stock.emu: id and path must not be empty",
                "end: must be after start (06:00:00), found \"05:00:00\"",
                "step_s: must be > 0 s, found 0",
            ]
        );
    }
}
