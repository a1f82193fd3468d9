//! Network files (`networks/*.json`): the infrastructure as a graph. Tracks run between
//! nodes (ends, turnbacks, junctions, crossovers); each track has its own chainage from
//! `start_m` at `from_node` to `end_m` at `to_node`, and its gradient, curve and speed
//! limit sections in that chainage (the section types of [`TrackProfile`]). A position on
//! the network is (track, chainage).
//!
//! Double track is two tracks, one per direction, usually sharing the line chainage: the
//! "down" track then has `direction: "decreasing"` and the same gradients as the "up" track
//! (gradients are positive uphill towards increasing chainage, whichever way trains run).
//! The optional `electrical` member ([`Electrical`]) places the traction power supply on
//! such positions.

use std::collections::HashSet;

use super::electrical::Electrical;
use super::track::{CurveSection, GradientSection, SpeedLimitSection, TrackProfile};
use crate::input::{Problems, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    /// Free text: where the data come from, what is made up.
    #[serde(default)]
    pub description: String,
    /// Nominal line voltage (V), e.g. 750 or 1500; checked against the rolling stock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_voltage_v: Option<f64>,
    pub stations: Vec<NetworkStation>,
    pub nodes: Vec<Node>,
    pub tracks: Vec<Track>,
    /// The traction power supply; without it trains run at nominal voltage.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub electrical: Option<Electrical>,
}

/// A station: platforms on tracks refer to it by `id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NetworkStation {
    pub id: String,
    pub name: String,
}

/// A point where tracks meet or end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Node {
    pub id: String,
    pub kind: NodeKind,
}

/// What a node is; informative only, routing follows the tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// Buffer stop or line end without reversing.
    End,
    /// Terminal where trains reverse and return as another service.
    Turnback,
    /// Switches where a branch joins or leaves.
    Junction,
    /// End of a crossover between parallel tracks.
    Crossover,
    /// Plain joint between consecutive track sections.
    Link,
}

/// Which way trains may run on a track, relative to its chainage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum TrackDirection {
    /// From `from_node` (at `start_m`) to `to_node` (at `end_m`) only.
    Increasing,
    /// From `to_node` to `from_node` only.
    Decreasing,
    /// Either way (single track, crossovers, sidings).
    Both,
}

/// One track between two nodes, with its profile in its own chainage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Track {
    pub id: String,
    /// Node at `start_m`.
    pub from_node: String,
    /// Node at `end_m`.
    pub to_node: String,
    pub direction: TrackDirection,
    /// Chainage at `from_node` (m).
    #[serde(default)]
    pub start_m: f64,
    /// Chainage at `to_node` (m).
    pub end_m: f64,
    /// Line speed (km/h) wherever no `speed_limits` section applies.
    pub line_speed_kmh: f64,
    /// Gradient sections (per mille, positive uphill towards increasing chainage).
    #[serde(default)]
    pub gradients: Vec<GradientSection>,
    #[serde(default)]
    pub curves: Vec<CurveSection>,
    #[serde(default)]
    pub speed_limits: Vec<SpeedLimitSection>,
    /// Platforms on this track.
    #[serde(default)]
    pub platforms: Vec<Platform>,
}

/// A stopping point on a track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Platform {
    /// Station id.
    pub station: String,
    /// Where the train's front stops (m, track chainage), in either running direction.
    pub chainage_m: f64,
}

/// A point on the network: a track and a chainage on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Position {
    pub track: String,
    pub chainage_m: f64,
}

impl Track {
    pub fn length_m(&self) -> f64 {
        self.end_m - self.start_m
    }

    /// The track alone as a [`TrackProfile`] in its own chainage, without stations.
    pub fn profile(&self) -> TrackProfile {
        TrackProfile {
            schema: None,
            name: self.id.clone(),
            description: String::new(),
            start_m: self.start_m,
            end_m: self.end_m,
            line_speed_kmh: self.line_speed_kmh,
            gradients: self.gradients.clone(),
            curves: self.curves.clone(),
            speed_limits: self.speed_limits.clone(),
            stations: Vec::new(),
        }
    }

    /// The platform of `station` on this track.
    pub fn platform(&self, station: &str) -> Option<&Platform> {
        self.platforms.iter().find(|pl| pl.station == station)
    }
}

impl Network {
    pub fn track(&self, id: &str) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    pub fn node(&self, id: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.id == id)
    }

    pub fn station(&self, id: &str) -> Option<&NetworkStation> {
        self.stations.iter().find(|s| s.id == id)
    }

    /// Checks that `pos` names a track and lies on it; problems go to `name`.
    pub fn check_position(&self, p: &mut Problems, name: &str, pos: &Position) {
        p.field(name, |p| match self.track(&pos.track) {
            None => p.error(
                "track",
                format!("{:?}", pos.track),
                "must be the id of a track",
            ),
            Some(t) => {
                if !(pos.chainage_m >= t.start_m && pos.chainage_m <= t.end_m) {
                    p.error(
                        "chainage_m",
                        pos.chainage_m,
                        format!("must be on track {} [{}, {}] m", t.id, t.start_m, t.end_m),
                    );
                }
            }
        });
    }
}

/// Reports empty and repeated ids of the elements of array `array` at `array[i].id`.
pub(crate) fn unique_ids<'a>(
    p: &mut Problems,
    array: &str,
    ids: impl Iterator<Item = &'a str>,
) -> HashSet<&'a str> {
    let mut seen = HashSet::new();
    p.field(array, |p| {
        for (i, id) in ids.enumerate() {
            p.index(i, |p| {
                if id.trim().is_empty() {
                    p.message("id", "must not be empty");
                } else if !seen.insert(id) {
                    p.error("id", format!("{id:?}"), "must be unique");
                }
            });
        }
    });
    seen
}

impl Validate for Network {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        if let Some(v) = self.nominal_voltage_v {
            p.positive("nominal_voltage_v", v);
        }
        let stations = unique_ids(p, "stations", self.stations.iter().map(|s| s.id.as_str()));
        p.field("stations", |p| {
            for (i, s) in self.stations.iter().enumerate() {
                p.index(i, |p| {
                    p.check(!s.name.trim().is_empty(), "name", "must not be empty");
                    let served = self.tracks.iter().any(|t| t.platform(&s.id).is_some());
                    if !s.id.is_empty() && !served {
                        p.message("id", "station has no platform on any track");
                    }
                });
            }
        });
        let nodes = unique_ids(p, "nodes", self.nodes.iter().map(|n| n.id.as_str()));
        p.field("nodes", |p| {
            for (i, n) in self.nodes.iter().enumerate() {
                let used = self
                    .tracks
                    .iter()
                    .any(|t| t.from_node == n.id || t.to_node == n.id);
                if !n.id.is_empty() && !used {
                    p.index(i, |p| p.message("id", "node is not used by any track"));
                }
            }
        });
        p.non_empty("tracks", &self.tracks);
        unique_ids(p, "tracks", self.tracks.iter().map(|t| t.id.as_str()));
        p.field("tracks", |p| {
            for (i, t) in self.tracks.iter().enumerate() {
                p.index(i, |p| validate_track(t, &nodes, &stations, p));
            }
        });
        if let Some(e) = &self.electrical {
            p.field("electrical", |p| e.validate_in(self, p));
            if p.is_empty() {
                for section in crate::supply::unfed_sections(self) {
                    let pieces: Vec<String> = section
                        .iter()
                        .map(|(t, a, b)| format!("{t} {a}-{b} m"))
                        .collect();
                    p.message(
                        "electrical",
                        format!(
                            "contact line section {} has no source: no substation feeds it",
                            pieces.join(", ")
                        ),
                    );
                }
            }
        }
    }
}

fn validate_track(t: &Track, nodes: &HashSet<&str>, stations: &HashSet<&str>, p: &mut Problems) {
    for (name, node) in [("from_node", &t.from_node), ("to_node", &t.to_node)] {
        if !nodes.contains(node.as_str()) {
            p.error(name, format!("{node:?}"), "must be the id of a node");
        }
    }
    if t.from_node == t.to_node {
        p.error(
            "to_node",
            format!("{:?}", t.to_node),
            "must differ from from_node (split a loop into two tracks)",
        );
    }
    // Same member names as a track profile, so its checks report at the right paths.
    let mut profile = t.profile();
    if profile.name.trim().is_empty() {
        profile.name = "track".into();
    }
    profile.validate(p);
    p.field("platforms", |p| {
        for (i, pl) in t.platforms.iter().enumerate() {
            p.index(i, |p| {
                if !stations.contains(pl.station.as_str()) {
                    p.error(
                        "station",
                        format!("{:?}", pl.station),
                        "must be the id of a station",
                    );
                } else if t.platforms[..i].iter().any(|o| o.station == pl.station) {
                    p.error(
                        "station",
                        format!("{:?}", pl.station),
                        "must have one platform per track",
                    );
                }
                if !(pl.chainage_m >= t.start_m && pl.chainage_m <= t.end_m) {
                    p.error(
                        "chainage_m",
                        pl.chainage_m,
                        format!("must be within the track [{}, {}] m", t.start_m, t.end_m),
                    );
                }
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::parse_str;

    fn messages(text: &str) -> Vec<String> {
        let net: Network = crate::input::deserialize_str("n.json", text).unwrap();
        let mut p = Problems::new();
        net.validate(&mut p);
        p.problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect()
    }

    #[test]
    fn valid_network_parses() {
        let text = r#"{
          "name": "n", "nominal_voltage_v": 750,
          "stations": [{"id": "A", "name": "Alpha"}, {"id": "B", "name": "Beta"}],
          "nodes": [{"id": "W", "kind": "turnback"}, {"id": "E", "kind": "end"}],
          "tracks": [{"id": "T", "from_node": "W", "to_node": "E", "direction": "both",
                      "end_m": 1000, "line_speed_kmh": 60,
                      "gradients": [{"from_m": 0, "to_m": 500, "per_mille": 10}],
                      "platforms": [{"station": "A", "chainage_m": 100},
                                    {"station": "B", "chainage_m": 900}]}]
        }"#;
        let net: Network = parse_str("n.json", text).unwrap();
        assert_eq!(net.track("T").unwrap().length_m(), 1000.0);
        assert_eq!(
            net.track("T").unwrap().platform("B").unwrap().chainage_m,
            900.0
        );
    }

    #[test]
    fn reports_every_problem_with_json_paths() {
        let text = r#"{
          "name": "n",
          "stations": [{"id": "A", "name": "Alpha"}, {"id": "A", "name": ""}, {"id": "C", "name": "C"}],
          "nodes": [{"id": "W", "kind": "turnback"}, {"id": "X", "kind": "junction"}],
          "tracks": [{"id": "T", "from_node": "W", "to_node": "Q", "direction": "increasing",
                      "end_m": 1000, "line_speed_kmh": 60,
                      "speed_limits": [{"from_m": 900, "to_m": 1100, "speed_kmh": 40}],
                      "platforms": [{"station": "A", "chainage_m": 100},
                                    {"station": "Z", "chainage_m": 1200}]},
                     {"id": "T", "from_node": "W", "to_node": "W", "direction": "both",
                      "end_m": 10, "line_speed_kmh": 60}]
        }"#;
        assert_eq!(
            messages(text),
            [
                "stations[1].id: must be unique, found \"A\"",
                "stations[1].name: must not be empty",
                "stations[2].id: station has no platform on any track",
                "nodes[1].id: node is not used by any track",
                "tracks[1].id: must be unique, found \"T\"",
                "tracks[0].to_node: must be the id of a node, found \"Q\"",
                "tracks[0].speed_limits[0].to_m: must be above from_m (900) and at most end_m (1000), found 1100",
                "tracks[0].platforms[1].station: must be the id of a station, found \"Z\"",
                "tracks[0].platforms[1].chainage_m: must be within the track [0, 1000] m, found 1200",
                "tracks[1].to_node: must differ from from_node (split a loop into two tracks), found \"W\"",
            ]
        );
    }

    #[test]
    fn positions_are_checked() {
        let net = Network {
            schema: None,
            name: "n".into(),
            description: String::new(),
            nominal_voltage_v: None,
            stations: vec![],
            nodes: vec![],
            tracks: vec![Track {
                id: "T".into(),
                from_node: "a".into(),
                to_node: "b".into(),
                direction: TrackDirection::Both,
                start_m: 100.0,
                end_m: 200.0,
                line_speed_kmh: 50.0,
                gradients: vec![],
                curves: vec![],
                speed_limits: vec![],
                platforms: vec![],
            }],
            electrical: None,
        };
        let mut p = Problems::new();
        let pos = |track: &str, chainage_m| Position {
            track: track.into(),
            chainage_m,
        };
        net.check_position(&mut p, "at", &pos("T", 150.0));
        net.check_position(&mut p, "at", &pos("T", 250.0));
        net.check_position(&mut p, "at", &pos("U", 150.0));
        let got: Vec<_> = p.problems().iter().map(|x| x.path.to_string()).collect();
        assert_eq!(got, ["at.chainage_m", "at.track"]);
    }
}
