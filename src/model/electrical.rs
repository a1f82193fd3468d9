//! The electrical half of a network file (`"electrical"` in `networks/*.json`): the
//! traction power supply, placed on the tracks by (track, chainage).
//!
//! - Every track carries a contact line (overhead wire or third rail) and its running
//!   rails as two separate conductors, in ohm/km (defaults for all tracks, overrides per
//!   track). Where tracks meet at a node their conductors are joined.
//! - Substations feed the contact line through feeders (each with an id, so a study can
//!   open it) and take the return current from the rails at the same points. Kinds:
//!   diode rectifier, reversible (inverting) substation, and DC/DC converter fed from an
//!   MVDC grid node (domain.md section 3).
//! - Paralleling posts join the contact lines of two tracks, cross-bonds their rails.
//! - Section insulators split a track's contact line at a chainage (open points).
//! - The MVDC grid: nodes, cables in ohm/km, AC/DC stations with no-load voltage and
//!   internal resistance.
//!
//! Every switchable element (substation, feeder, tie, section insulator, MVDC cable and
//! station) has a unique id across the whole file; outages refer to these ids.

use std::collections::HashSet;

use super::network::{Network, Position, unique_ids};
use crate::input::Problems;
use crate::metrics::{DutyClass, validate_duty_classes};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Electrical {
    /// Informative: how trains collect current.
    #[serde(default)]
    pub contact_system: ContactSystem,
    /// Contact line resistance of each track (ohm/km), unless a track overrides it.
    pub contact_line_ohm_per_km: f64,
    /// Resistance of each track's running rails in parallel (ohm/km), unless overridden.
    pub rail_ohm_per_km: f64,
    /// Per-track conductor resistances that differ from the defaults.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub track_conductors: Vec<TrackConductors>,
    pub substations: Vec<SubstationSpec>,
    /// Paralleling posts (contact line to contact line) and cross-bonds (rail to rail).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ties: Vec<Tie>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub section_insulators: Vec<SectionInsulator>,
    /// The medium-voltage DC grid that feeds `mvdc_converter` substations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mvdc: Option<MvdcGrid>,
    /// Rectifier duty classes the substations may name, besides the built-in "VI"
    /// (IEC 60146-1-1 / EN 50328: 100 % continuous, 150 % for 2 h, 300 % for 1 min).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub duty_classes: Vec<DutyClass>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ContactSystem {
    #[default]
    Overhead,
    ThirdRail,
}

/// Conductor resistances of one track; a missing member keeps the default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackConductors {
    pub track: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_line_ohm_per_km: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rail_ohm_per_km: Option<f64>,
}

/// A traction substation: its supply, rating and feeders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SubstationSpec {
    pub id: String,
    #[serde(default)]
    pub name: String,
    pub supply: SupplySpec,
    /// Rated continuous DC power (kW), for the rating assessment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_power_kw: Option<f64>,
    /// Rated continuous DC current (kA), for the rating assessment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_current_ka: Option<f64>,
    /// Duty class of the rectifier: "VI" (IEC 60146-1-1 / EN 50328, the default) or
    /// the name of one of `duty_classes`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty_class: Option<String>,
    /// Feeding points on the contact lines; the return is taken from the rails there.
    pub feeders: Vec<Feeder>,
}

/// The source behind a substation's busbar, e.g. `{"diode": {"no_load_v": 1650,
/// "internal_resistance_ohm": 0.02}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SupplySpec {
    /// Diode rectifier: no-load voltage E behind Rs, current only out of the busbar.
    Diode {
        no_load_v: f64,
        internal_resistance_ohm: f64,
    },
    /// Rectifier plus inverter: takes current back above `inverter_start_v` (through
    /// the same Rs), returning up to `inverter_max_power_kw` to the AC grid at
    /// `inverter_efficiency`.
    Reversible {
        no_load_v: f64,
        internal_resistance_ohm: f64,
        inverter_start_v: f64,
        inverter_max_power_kw: f64,
        inverter_efficiency: f64,
    },
    /// DC/DC converter fed from MVDC node `mvdc_node`: output `set_point_v` less
    /// `droop_ohm` times the output current, bidirectional, limited to `max_power_kw`.
    MvdcConverter {
        mvdc_node: String,
        set_point_v: f64,
        droop_ohm: f64,
        max_power_kw: f64,
        efficiency: f64,
    },
}

/// A positive feeder from the busbar to the contact line of `track` at `chainage_m`,
/// with the return cable from the rails at the same point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Feeder {
    pub id: String,
    pub track: String,
    pub chainage_m: f64,
    /// Positive feeder cable resistance (ohm).
    #[serde(default)]
    pub cable_ohm: f64,
    /// Return cable resistance (ohm).
    #[serde(default)]
    pub return_cable_ohm: f64,
}

/// Which conductors a tie joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TieKind {
    /// Joins the contact lines of two tracks.
    ParallelingPost,
    /// Joins the rails of two tracks.
    CrossBond,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Tie {
    pub id: String,
    pub kind: TieKind,
    /// The two points joined.
    pub between: [Position; 2],
    /// Resistance of the tie (ohm).
    #[serde(default)]
    pub resistance_ohm: f64,
}

/// An open point in the contact line of `track` at `chainage_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SectionInsulator {
    pub id: String,
    pub track: String,
    pub chainage_m: f64,
    /// True when a switch bridges the insulator (the contact line is then continuous).
    #[serde(default)]
    pub bridged: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MvdcGrid {
    /// Nominal pole-to-pole voltage of the grid (V), e.g. 20000.
    pub nominal_voltage_v: f64,
    pub nodes: Vec<MvdcNode>,
    pub cables: Vec<MvdcCable>,
    pub stations: Vec<MvdcStation>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MvdcNode {
    pub id: String,
}

/// A cable between two MVDC nodes; `ohm_per_km` is the loop (both poles) resistance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MvdcCable {
    pub id: String,
    pub from: String,
    pub to: String,
    pub length_km: f64,
    pub ohm_per_km: f64,
}

/// An AC/DC station feeding the MVDC grid at `node`: no-load voltage behind an internal
/// resistance, bidirectional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MvdcStation {
    pub id: String,
    pub node: String,
    pub no_load_v: f64,
    pub internal_resistance_ohm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_power_kw: Option<f64>,
}

impl SupplySpec {
    /// No-load (or set-point) voltage of the source (V).
    pub fn open_circuit_v(&self) -> f64 {
        match *self {
            SupplySpec::Diode { no_load_v, .. } | SupplySpec::Reversible { no_load_v, .. } => {
                no_load_v
            }
            SupplySpec::MvdcConverter { set_point_v, .. } => set_point_v,
        }
    }
}

impl Electrical {
    /// The duty class named `name` ("VI" built in, unless redefined here).
    pub fn duty_class(&self, name: &str) -> Option<DutyClass> {
        self.duty_classes
            .iter()
            .find(|c| c.name == name)
            .cloned()
            .or_else(|| (name == "VI").then(DutyClass::class_vi))
    }

    /// Contact line and rail resistance of `track` (ohm/km).
    pub fn conductors_of(&self, track: &str) -> (f64, f64) {
        let o = self.track_conductors.iter().find(|c| c.track == track);
        (
            o.and_then(|c| c.contact_line_ohm_per_km)
                .unwrap_or(self.contact_line_ohm_per_km),
            o.and_then(|c| c.rail_ohm_per_km)
                .unwrap_or(self.rail_ohm_per_km),
        )
    }

    /// Ids of every switchable element (substations, feeders, ties, insulators, MVDC
    /// cables and stations).
    pub fn element_ids(&self) -> impl Iterator<Item = &str> {
        let subs = self.substations.iter().flat_map(|s| {
            std::iter::once(s.id.as_str()).chain(s.feeders.iter().map(|f| f.id.as_str()))
        });
        let ties = self.ties.iter().map(|t| t.id.as_str());
        let ins = self.section_insulators.iter().map(|s| s.id.as_str());
        let mvdc = self.mvdc.iter().flat_map(|g| {
            g.cables
                .iter()
                .map(|c| c.id.as_str())
                .chain(g.stations.iter().map(|s| s.id.as_str()))
        });
        subs.chain(ties).chain(ins).chain(mvdc)
    }

    /// Semantic checks against the tracks of `net` (problems at paths under
    /// `electrical`).
    pub(crate) fn validate_in(&self, net: &Network, p: &mut Problems) {
        p.positive("contact_line_ohm_per_km", self.contact_line_ohm_per_km);
        p.positive("rail_ohm_per_km", self.rail_ohm_per_km);
        p.field("track_conductors", |p| {
            for (i, c) in self.track_conductors.iter().enumerate() {
                p.index(i, |p| {
                    if net.track(&c.track).is_none() {
                        p.error(
                            "track",
                            format!("{:?}", c.track),
                            "must be the id of a track",
                        );
                    }
                    if let Some(r) = c.contact_line_ohm_per_km {
                        p.positive("contact_line_ohm_per_km", r);
                    }
                    if let Some(r) = c.rail_ohm_per_km {
                        p.positive("rail_ohm_per_km", r);
                    }
                });
            }
        });
        self.check_unique_element_ids(p);
        let mvdc_nodes: HashSet<&str> = self
            .mvdc
            .iter()
            .flat_map(|g| g.nodes.iter().map(|n| n.id.as_str()))
            .collect();
        p.field("duty_classes", |p| {
            validate_duty_classes(&self.duty_classes, p)
        });
        p.non_empty("substations", &self.substations);
        p.field("substations", |p| {
            for (i, s) in self.substations.iter().enumerate() {
                p.index(i, |p| {
                    validate_substation(s, net, &mvdc_nodes, p);
                    if let Some(c) = &s.duty_class
                        && self.duty_class(c).is_none()
                    {
                        p.error(
                            "duty_class",
                            format!("{c:?}"),
                            "must be \"VI\" or the name of one of electrical.duty_classes",
                        );
                    }
                });
            }
        });
        p.field("ties", |p| {
            for (i, t) in self.ties.iter().enumerate() {
                p.index(i, |p| {
                    p.non_negative("resistance_ohm", t.resistance_ohm);
                    p.field("between", |p| {
                        for (k, pos) in t.between.iter().enumerate() {
                            p.index(k, |p| check_on_track(net, p, &pos.track, pos.chainage_m));
                        }
                    });
                    if t.between[0] == t.between[1] {
                        p.message("between", "must join two different points");
                    }
                });
            }
        });
        p.field("section_insulators", |p| {
            for (i, s) in self.section_insulators.iter().enumerate() {
                p.index(i, |p| {
                    check_on_track(net, p, &s.track, s.chainage_m);
                });
            }
        });
        if let Some(g) = &self.mvdc {
            p.field("mvdc", |p| validate_mvdc(g, p));
        }
    }

    fn check_unique_element_ids(&self, p: &mut Problems) {
        let mut seen = HashSet::new();
        let mut check = |p: &mut Problems, id: &str| {
            if id.trim().is_empty() {
                p.message("id", "must not be empty");
            } else if !seen.insert(id.to_owned()) {
                p.error(
                    "id",
                    format!("{id:?}"),
                    "must be unique among electrical ids",
                );
            }
        };
        p.field("substations", |p| {
            for (i, s) in self.substations.iter().enumerate() {
                p.index(i, |p| {
                    check(p, &s.id);
                    p.field("feeders", |p| {
                        for (k, f) in s.feeders.iter().enumerate() {
                            p.index(k, |p| check(p, &f.id));
                        }
                    });
                });
            }
        });
        for (name, ids) in [
            (
                "ties",
                self.ties.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(),
            ),
            (
                "section_insulators",
                self.section_insulators
                    .iter()
                    .map(|t| t.id.as_str())
                    .collect(),
            ),
        ] {
            p.field(name, |p| {
                for (i, id) in ids.iter().enumerate() {
                    p.index(i, |p| check(p, id));
                }
            });
        }
        if let Some(g) = &self.mvdc {
            p.field("mvdc", |p| {
                p.field("cables", |p| {
                    for (i, c) in g.cables.iter().enumerate() {
                        p.index(i, |p| check(p, &c.id));
                    }
                });
                p.field("stations", |p| {
                    for (i, s) in g.stations.iter().enumerate() {
                        p.index(i, |p| check(p, &s.id));
                    }
                });
            });
        }
    }
}

/// Reports `track` not naming a track or `chainage_m` off it.
pub(crate) fn check_on_track(net: &Network, p: &mut Problems, track: &str, chainage_m: f64) {
    match net.track(track) {
        None => p.error("track", format!("{track:?}"), "must be the id of a track"),
        Some(t) => {
            if !(chainage_m >= t.start_m && chainage_m <= t.end_m) {
                p.error(
                    "chainage_m",
                    chainage_m,
                    format!("must be on track {} [{}, {}] m", t.id, t.start_m, t.end_m),
                );
            }
        }
    }
}

fn validate_substation(
    s: &SubstationSpec,
    net: &Network,
    mvdc_nodes: &HashSet<&str>,
    p: &mut Problems,
) {
    if let Some(v) = s.rated_power_kw {
        p.positive("rated_power_kw", v);
    }
    if let Some(v) = s.rated_current_ka {
        p.positive("rated_current_ka", v);
    }
    p.field("supply", |p| match &s.supply {
        SupplySpec::Diode {
            no_load_v,
            internal_resistance_ohm,
        } => p.field("diode", |p| {
            p.positive("no_load_v", *no_load_v);
            p.positive("internal_resistance_ohm", *internal_resistance_ohm);
        }),
        SupplySpec::Reversible {
            no_load_v,
            internal_resistance_ohm,
            inverter_start_v,
            inverter_max_power_kw,
            inverter_efficiency,
        } => p.field("reversible", |p| {
            p.positive("no_load_v", *no_load_v);
            p.positive("internal_resistance_ohm", *internal_resistance_ohm);
            if !(*inverter_start_v >= *no_load_v) {
                p.error(
                    "inverter_start_v",
                    inverter_start_v,
                    format!("must be at least no_load_v ({no_load_v} V)"),
                );
            }
            p.positive("inverter_max_power_kw", *inverter_max_power_kw);
            if !(*inverter_efficiency > 0.0 && *inverter_efficiency <= 1.0) {
                p.error(
                    "inverter_efficiency",
                    inverter_efficiency,
                    "must be in (0, 1]",
                );
            }
        }),
        SupplySpec::MvdcConverter {
            mvdc_node,
            set_point_v,
            droop_ohm,
            max_power_kw,
            efficiency,
        } => p.field("mvdc_converter", |p| {
            if !mvdc_nodes.contains(mvdc_node.as_str()) {
                p.error(
                    "mvdc_node",
                    format!("{mvdc_node:?}"),
                    "must be the id of a node of electrical.mvdc",
                );
            }
            p.positive("set_point_v", *set_point_v);
            p.positive("droop_ohm", *droop_ohm);
            p.positive("max_power_kw", *max_power_kw);
            if !(*efficiency > 0.0 && *efficiency <= 1.0) {
                p.error("efficiency", efficiency, "must be in (0, 1]");
            }
        }),
    });
    if p.non_empty("feeders", &s.feeders) {
        p.field("feeders", |p| {
            for (i, f) in s.feeders.iter().enumerate() {
                p.index(i, |p| {
                    check_on_track(net, p, &f.track, f.chainage_m);
                    p.non_negative("cable_ohm", f.cable_ohm);
                    p.non_negative("return_cable_ohm", f.return_cable_ohm);
                });
            }
        });
    }
}

fn validate_mvdc(g: &MvdcGrid, p: &mut Problems) {
    p.positive("nominal_voltage_v", g.nominal_voltage_v);
    let nodes = unique_ids(p, "nodes", g.nodes.iter().map(|n| n.id.as_str()));
    p.non_empty("nodes", &g.nodes);
    p.non_empty("stations", &g.stations);
    let node_ref = |p: &mut Problems, name: &str, id: &str| {
        if !nodes.contains(id) {
            p.error(name, format!("{id:?}"), "must be the id of an MVDC node");
        }
    };
    p.field("cables", |p| {
        for (i, c) in g.cables.iter().enumerate() {
            p.index(i, |p| {
                node_ref(p, "from", &c.from);
                node_ref(p, "to", &c.to);
                if c.from == c.to {
                    p.message("to", "must differ from from");
                }
                p.positive("length_km", c.length_km);
                p.positive("ohm_per_km", c.ohm_per_km);
            });
        }
    });
    p.field("stations", |p| {
        for (i, s) in g.stations.iter().enumerate() {
            p.index(i, |p| {
                node_ref(p, "node", &s.node);
                p.positive("no_load_v", s.no_load_v);
                p.positive("internal_resistance_ohm", s.internal_resistance_ohm);
                if let Some(v) = s.rated_power_kw {
                    p.positive("rated_power_kw", v);
                }
            });
        }
    });
}
