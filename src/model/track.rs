//! Track profile files: one track along chainage with its gradients, curves, speed limits
//! and stations. Chainage is in metres; sections are half-open `[from_m, to_m)`.

use crate::input::{Problems, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackProfile {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    /// Free text: where the data come from, what is made up.
    #[serde(default)]
    pub description: String,
    /// Chainage of the track's start (m).
    #[serde(default)]
    pub start_m: f64,
    /// Chainage of the track's end (m).
    pub end_m: f64,
    /// Line speed (km/h) wherever no `speed_limits` section applies.
    pub line_speed_kmh: f64,
    /// Gradient sections; chainage not covered is level.
    #[serde(default)]
    pub gradients: Vec<GradientSection>,
    /// Curve sections; chainage not covered is straight.
    #[serde(default)]
    pub curves: Vec<CurveSection>,
    /// Speed limit sections, lower or higher than the line speed.
    #[serde(default)]
    pub speed_limits: Vec<SpeedLimitSection>,
    /// Stations in chainage order.
    #[serde(default)]
    pub stations: Vec<Station>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GradientSection {
    pub from_m: f64,
    pub to_m: f64,
    /// Gradient in per mille, positive uphill in the direction of increasing chainage.
    pub per_mille: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CurveSection {
    pub from_m: f64,
    pub to_m: f64,
    /// Curve radius (m), left or right alike.
    pub radius_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SpeedLimitSection {
    pub from_m: f64,
    pub to_m: f64,
    pub speed_kmh: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Station {
    pub name: String,
    /// Stopping point of the train's front at the platform (m).
    pub chainage_m: f64,
    /// Scheduled dwell (s).
    #[serde(default = "default_dwell_s")]
    pub dwell_s: f64,
}

fn default_dwell_s() -> f64 {
    30.0
}

/// Sections `(from_m, to_m)` of a profile list must lie inside the track, be non-empty,
/// and come in chainage order without overlapping.
fn sections_ok(p: &mut Problems, name: &str, start_m: f64, end_m: f64, sections: &[(f64, f64)]) {
    p.field(name, |p| {
        let mut previous_end = f64::NEG_INFINITY;
        for (i, &(from, to)) in sections.iter().enumerate() {
            p.index(i, |p| {
                if !(from.is_finite() && from >= start_m && from < end_m) {
                    p.error("from_m", from, format!("must be within the track [{start_m}, {end_m}) m"));
                } else if from < previous_end {
                    p.error(
                        "from_m",
                        from,
                        format!("sections must be in chainage order without overlap: must be >= the previous to_m {previous_end}"),
                    );
                }
                if !(to.is_finite() && to > from && to <= end_m) {
                    p.error("to_m", to, format!("must be above from_m ({from}) and at most end_m ({end_m})"));
                }
            });
            previous_end = previous_end.max(to);
        }
    });
}

impl Validate for TrackProfile {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.finite("start_m", self.start_m);
        if !(self.end_m.is_finite() && self.end_m > self.start_m) {
            p.error(
                "end_m",
                self.end_m,
                format!("must be above start_m ({} m)", self.start_m),
            );
        }
        p.positive("line_speed_kmh", self.line_speed_kmh);
        let (start, end) = (self.start_m, self.end_m);
        let spans = |v: &mut dyn Iterator<Item = (f64, f64)>| v.collect::<Vec<_>>();
        sections_ok(
            p,
            "gradients",
            start,
            end,
            &spans(&mut self.gradients.iter().map(|g| (g.from_m, g.to_m))),
        );
        sections_ok(
            p,
            "curves",
            start,
            end,
            &spans(&mut self.curves.iter().map(|c| (c.from_m, c.to_m))),
        );
        sections_ok(
            p,
            "speed_limits",
            start,
            end,
            &spans(&mut self.speed_limits.iter().map(|l| (l.from_m, l.to_m))),
        );
        p.field("gradients", |p| {
            for (i, g) in self.gradients.iter().enumerate() {
                p.index(i, |p| p.in_range("per_mille", g.per_mille, -100.0, 100.0));
            }
        });
        p.field("curves", |p| {
            for (i, c) in self.curves.iter().enumerate() {
                p.index(i, |p| p.in_range("radius_m", c.radius_m, 20.0, 1e6));
            }
        });
        p.field("speed_limits", |p| {
            for (i, l) in self.speed_limits.iter().enumerate() {
                p.index(i, |p| p.positive("speed_kmh", l.speed_kmh));
            }
        });
        p.field("stations", |p| {
            let mut previous = f64::NEG_INFINITY;
            for (i, s) in self.stations.iter().enumerate() {
                p.index(i, |p| {
                    p.check(!s.name.trim().is_empty(), "name", "must not be empty");
                    if self.stations[..i].iter().any(|o| o.name == s.name) {
                        p.error("name", format!("{:?}", s.name), "must be unique on the track");
                    }
                    if !(s.chainage_m >= start && s.chainage_m <= end) {
                        p.error("chainage_m", s.chainage_m, format!("must be within the track [{start}, {end}] m"));
                    } else if s.chainage_m <= previous {
                        p.error("chainage_m", s.chainage_m, format!("stations must be in chainage order: must be above the previous {previous}"));
                    }
                    p.non_negative("dwell_s", s.dwell_s);
                });
                previous = previous.max(s.chainage_m);
            }
        });
    }
}

impl TrackProfile {
    /// The station called `name`.
    pub fn station(&self, name: &str) -> Option<&Station> {
        self.stations.iter().find(|s| s.name == name)
    }
}
