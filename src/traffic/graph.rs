//! The network as a directed graph (petgraph): nodes are network nodes, edges are the
//! allowed ways through the tracks (a `both` track gives two edges). Routes are walks
//! through it; a [`RouteProfile`] turns one into a single [`TrackProfile`] in route
//! chainage for the train model, with its stops and a map back to (track, chainage).
//! Also: checks of a timetable against a network, and loading a whole study.

use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::path::{Path, PathBuf};

use petgraph::Direction as Side;
use petgraph::graph::{DiGraph, NodeIndex};

use crate::input::{InputError, Problems};
use crate::model::{
    CurveSection, GradientSection, Network, NodeKind, Pattern, RollingStock, SpeedLimitSection,
    Station, Study, Timetable, Track, TrackDirection, TrackProfile,
};

/// The way a train runs along a track's chainage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Travel {
    Increasing,
    Decreasing,
}

impl Travel {
    /// Whether a track with `direction` allows this travel.
    pub fn allowed_on(self, direction: TrackDirection) -> bool {
        matches!(
            (self, direction),
            (_, TrackDirection::Both)
                | (Travel::Increasing, TrackDirection::Increasing)
                | (Travel::Decreasing, TrackDirection::Decreasing)
        )
    }
}

/// One track of a route, run one way. `track` indexes [`Network::tracks`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RouteStep {
    pub track: usize,
    pub travel: Travel,
}

/// Edge weight: one allowed way through one track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Passage {
    pub step: RouteStep,
    pub length_m: f64,
}

/// Why a route could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    #[error("track {track:?} refers to node {node:?}, which does not exist")]
    UnknownNode { track: String, node: String },
    #[error("the route is empty")]
    EmptyRoute,
    #[error("route[{index}]: no track {id:?} in the network")]
    UnknownTrack { index: usize, id: String },
    #[error("route[{index}]: track {id:?} repeats the previous track")]
    RepeatedTrack { index: usize, id: String },
    #[error("route[{index}]: track {to:?} does not continue from track {from:?}: {detail}")]
    Disconnected {
        index: usize,
        from: String,
        to: String,
        detail: String,
    },
    #[error("stops[{index}]: no station {id:?} in the network")]
    UnknownStation { index: usize, id: String },
    #[error(
        "stops[{index}]: station {station:?} has no platform on the route after the previous stop"
    )]
    StopNotOnRoute { index: usize, station: String },
    #[error("no route through the stops {stations:?} in their order")]
    NoRoute { stations: Vec<String> },
}

impl RouteError {
    /// Records this error in `p`, at the JSON path of a pattern's member it is about.
    pub fn report(&self, p: &mut Problems) {
        let full = self.to_string();
        let (member, index) = match self {
            RouteError::UnknownTrack { index, .. }
            | RouteError::RepeatedTrack { index, .. }
            | RouteError::Disconnected { index, .. } => ("route", Some(*index)),
            RouteError::UnknownStation { index, .. } | RouteError::StopNotOnRoute { index, .. } => {
                ("stops", Some(*index))
            }
            RouteError::EmptyRoute => ("route", None),
            RouteError::NoRoute { .. } => ("stops", None),
            RouteError::UnknownNode { .. } => return p.message_here(full),
        };
        match index {
            None => p.message(member, full),
            Some(i) => {
                let prefix = format!("{member}[{i}]: ");
                let msg = full.strip_prefix(&prefix).unwrap_or(&full).to_owned();
                p.field(member, |p| {
                    p.index(i, |p| {
                        if member == "stops" {
                            p.message("station", msg)
                        } else {
                            p.message_here(msg)
                        }
                    })
                })
            }
        }
    }
}

/// A network's graph, borrowing the network.
#[derive(Debug, Clone)]
pub struct NetworkGraph<'a> {
    net: &'a Network,
    /// Node weights index [`Network::nodes`].
    graph: DiGraph<usize, Passage>,
    node_of: HashMap<&'a str, NodeIndex>,
    track_of: HashMap<&'a str, usize>,
    /// Platforms of each station: (track, chainage).
    platforms: HashMap<&'a str, Vec<(usize, f64)>>,
    /// Graph ends of each track: (node at start_m, node at end_m).
    ends: Vec<(NodeIndex, NodeIndex)>,
}

impl<'a> NetworkGraph<'a> {
    pub fn new(net: &'a Network) -> Result<Self, RouteError> {
        let mut graph = DiGraph::new();
        let mut node_of = HashMap::new();
        for (i, n) in net.nodes.iter().enumerate() {
            node_of
                .entry(n.id.as_str())
                .or_insert_with(|| graph.add_node(i));
        }
        let find = |t: &Track, id: &str| {
            node_of
                .get(id)
                .copied()
                .ok_or_else(|| RouteError::UnknownNode {
                    track: t.id.clone(),
                    node: id.to_owned(),
                })
        };
        let mut ends = Vec::with_capacity(net.tracks.len());
        let mut track_of = HashMap::new();
        let mut platforms: HashMap<&str, Vec<(usize, f64)>> = HashMap::new();
        for (ti, t) in net.tracks.iter().enumerate() {
            let (a, b) = (find(t, &t.from_node)?, find(t, &t.to_node)?);
            ends.push((a, b));
            track_of.entry(t.id.as_str()).or_insert(ti);
            for pl in &t.platforms {
                platforms
                    .entry(pl.station.as_str())
                    .or_default()
                    .push((ti, pl.chainage_m));
            }
            let length_m = t.length_m();
            for travel in [Travel::Increasing, Travel::Decreasing] {
                if travel.allowed_on(t.direction) {
                    let step = RouteStep { track: ti, travel };
                    let (from, to) = if travel == Travel::Increasing {
                        (a, b)
                    } else {
                        (b, a)
                    };
                    graph.add_edge(from, to, Passage { step, length_m });
                }
            }
        }
        Ok(Self {
            net,
            graph,
            node_of,
            track_of,
            platforms,
            ends,
        })
    }

    pub fn network(&self) -> &'a Network {
        self.net
    }

    pub fn graph(&self) -> &DiGraph<usize, Passage> {
        &self.graph
    }

    pub fn node_index(&self, id: &str) -> Option<NodeIndex> {
        self.node_of.get(id).copied()
    }

    pub fn track_index(&self, id: &str) -> Option<usize> {
        self.track_of.get(id).copied()
    }

    pub fn track(&self, step: RouteStep) -> &'a Track {
        &self.net.tracks[step.track]
    }

    /// Node where `step` enters its track.
    pub fn entry(&self, step: RouteStep) -> NodeIndex {
        let (a, b) = self.ends[step.track];
        if step.travel == Travel::Increasing {
            a
        } else {
            b
        }
    }

    /// Node where `step` leaves its track.
    pub fn exit(&self, step: RouteStep) -> NodeIndex {
        let (a, b) = self.ends[step.track];
        if step.travel == Travel::Increasing {
            b
        } else {
            a
        }
    }

    /// Chainage where `step` enters its track.
    pub fn entry_m(&self, step: RouteStep) -> f64 {
        let t = self.track(step);
        if step.travel == Travel::Increasing {
            t.start_m
        } else {
            t.end_m
        }
    }

    /// Whether a route may run through node `n`: not at an `end` or `turnback`, where
    /// trains reverse (a reversal ends the service; see the timetable's `turnback`).
    pub fn passable(&self, n: NodeIndex) -> bool {
        !matches!(
            self.net.nodes[self.graph[n]].kind,
            NodeKind::End | NodeKind::Turnback
        )
    }

    /// Steps that may follow `step`: out of its exit node, if passable, onto any other
    /// track.
    pub fn next_steps(&self, step: RouteStep) -> impl Iterator<Item = RouteStep> + '_ {
        let exit = self.exit(step);
        let edges = self
            .passable(exit)
            .then(|| self.graph.edges_directed(exit, Side::Outgoing));
        edges
            .into_iter()
            .flatten()
            .map(|e| e.weight().step)
            .filter(move |s| s.track != step.track)
    }

    /// Platforms of `station` as (track index, chainage).
    pub fn platforms(&self, station: &str) -> &[(usize, f64)] {
        self.platforms.get(station).map_or(&[], Vec::as_slice)
    }

    fn node_id(&self, n: NodeIndex) -> &'a str {
        &self.net.nodes[self.graph[n]].id
    }

    /// Resolves a route given as track ids in running order, choosing each track's travel
    /// so that every track starts where the previous one ends (increasing preferred where
    /// both fit).
    pub fn resolve_route<S: AsRef<str>>(&self, ids: &[S]) -> Result<Vec<RouteStep>, RouteError> {
        if ids.is_empty() {
            return Err(RouteError::EmptyRoute);
        }
        let mut tracks = Vec::with_capacity(ids.len());
        for (index, id) in ids.iter().enumerate() {
            let id = id.as_ref();
            let t = self
                .track_index(id)
                .ok_or_else(|| RouteError::UnknownTrack {
                    index,
                    id: id.to_owned(),
                })?;
            if index > 0 && tracks[index - 1] == t {
                return Err(RouteError::RepeatedTrack {
                    index,
                    id: id.to_owned(),
                });
            }
            tracks.push(t);
        }
        let steps_of = |t: usize| {
            [Travel::Increasing, Travel::Decreasing]
                .into_iter()
                .filter(move |tr| tr.allowed_on(self.net.tracks[t].direction))
                .map(move |travel| RouteStep { track: t, travel })
        };
        // viable[i]: (step, index of its predecessor in viable[i - 1]).
        let mut viable: Vec<Vec<(RouteStep, usize)>> =
            vec![steps_of(tracks[0]).map(|s| (s, 0)).collect()];
        for i in 1..tracks.len() {
            let here: Vec<(RouteStep, usize)> = steps_of(tracks[i])
                .filter_map(|s| {
                    viable[i - 1]
                        .iter()
                        .position(|(prev, _)| {
                            self.exit(*prev) == self.entry(s) && self.passable(self.entry(s))
                        })
                        .map(|j| (s, j))
                })
                .collect();
            if here.is_empty() {
                let names = |nodes: Vec<NodeIndex>| {
                    let v: Vec<&str> = nodes.into_iter().map(|n| self.node_id(n)).collect();
                    v.join(" or ")
                };
                let exits: Vec<NodeIndex> =
                    viable[i - 1].iter().map(|(s, _)| self.exit(*s)).collect();
                let entries: Vec<NodeIndex> = steps_of(tracks[i]).map(|s| self.entry(s)).collect();
                let detail = match exits.iter().find(|n| entries.contains(n)) {
                    Some(&n) => format!(
                        "they meet at node {}, a{} where trains reverse: end the pattern there and continue with a turnback",
                        self.node_id(n),
                        if self.net.nodes[self.graph[n]].kind == NodeKind::End {
                            "n end"
                        } else {
                            " turnback"
                        }
                    ),
                    None => format!(
                        "the previous track ends at node {}, this one can be entered only at node {}",
                        names(exits),
                        names(entries)
                    ),
                };
                return Err(RouteError::Disconnected {
                    index: i,
                    from: ids[i - 1].as_ref().to_owned(),
                    to: ids[i].as_ref().to_owned(),
                    detail,
                });
            }
            viable.push(here);
        }
        let mut route = vec![viable.last().unwrap()[0].0; tracks.len()];
        let mut j = 0;
        for i in (0..tracks.len()).rev() {
            let (step, prev) = viable[i][j];
            route[i] = step;
            j = prev;
        }
        Ok(route)
    }

    /// The shortest route (by track length) that calls at `stations` in order, from the
    /// track of the first station's platform to that of the last one's. No reversing.
    pub fn find_route<S: AsRef<str>>(&self, stations: &[S]) -> Result<Vec<RouteStep>, RouteError> {
        let ids: Vec<&str> = stations.iter().map(AsRef::as_ref).collect();
        for (index, id) in ids.iter().enumerate() {
            if self.net.station(id).is_none() {
                return Err(RouteError::UnknownStation {
                    index,
                    id: (*id).to_owned(),
                });
            }
        }
        let Some((&first, _)) = ids.split_first() else {
            return Err(RouteError::NoRoute {
                stations: Vec::new(),
            });
        };
        // State (step, k): on `step` with stops before k served; costs are metres.
        type State = (RouteStep, usize);
        let mut best: HashMap<State, f64> = HashMap::new();
        let mut came_from: HashMap<State, State> = HashMap::new();
        let mut heap = BinaryHeap::new();
        let mut seq = 0u64;
        for &(track, c) in self.platforms(first) {
            for travel in [Travel::Increasing, Travel::Decreasing] {
                let step = RouteStep { track, travel };
                if !travel.allowed_on(self.net.tracks[track].direction) {
                    continue;
                }
                let k = self.serve(step, Some(c), 1, &ids);
                let state = (step, k);
                if best.get(&state).is_none_or(|&b| 0.0 < b) {
                    best.insert(state, 0.0);
                    heap.push(Queued(0.0, seq, state));
                    seq += 1;
                }
            }
        }
        while let Some(Queued(cost, _, state)) = heap.pop() {
            if best.get(&state).is_some_and(|&b| cost > b) {
                continue;
            }
            let (step, k) = state;
            if k == ids.len() {
                let mut route = vec![step];
                let mut at = state;
                while let Some(&prev) = came_from.get(&at) {
                    route.push(prev.0);
                    at = prev;
                }
                route.reverse();
                return Ok(route);
            }
            for next in self.next_steps(step) {
                let next_state = (next, self.serve(next, None, k, &ids));
                let next_cost = cost + self.track(next).length_m();
                if best.get(&next_state).is_none_or(|&b| next_cost < b) {
                    best.insert(next_state, next_cost);
                    came_from.insert(next_state, state);
                    heap.push(Queued(next_cost, seq, next_state));
                    seq += 1;
                }
            }
        }
        Err(RouteError::NoRoute {
            stations: ids.iter().map(|s| (*s).to_owned()).collect(),
        })
    }

    /// Stop index reached after serving, along `step` from `after` (a chainage, `None` for
    /// the track entry), every stop from `k` on whose platform lies ahead on this track.
    fn serve(&self, step: RouteStep, mut after: Option<f64>, mut k: usize, ids: &[&str]) -> usize {
        while k < ids.len() {
            match self.platform_ahead(step, after, ids[k]) {
                Some(c) => {
                    after = Some(c);
                    k += 1;
                }
                None => break,
            }
        }
        k
    }

    /// Chainage of `station`'s platform on `step`'s track, if it lies ahead of `after`
    /// (strictly) or anywhere on the track when `after` is `None`.
    fn platform_ahead(&self, step: RouteStep, after: Option<f64>, station: &str) -> Option<f64> {
        let c = self.track(step).platform(station)?.chainage_m;
        let ahead = match (after, step.travel) {
            (None, _) => true,
            (Some(a), Travel::Increasing) => c > a,
            (Some(a), Travel::Decreasing) => c < a,
        };
        ahead.then_some(c)
    }
}

/// Dijkstra queue entry, ordered for a min-heap on cost then insertion order.
struct Queued<S>(f64, u64, S);

impl<S> PartialEq for Queued<S> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl<S> Eq for Queued<S> {}
impl<S> PartialOrd for Queued<S> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<S> Ord for Queued<S> {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// One track of a route placed in route chainage.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteSegment {
    pub step: RouteStep,
    /// Shared, so that every trajectory sample on the segment names it without a copy.
    pub track_id: std::sync::Arc<str>,
    /// Route chainage where the segment starts and ends (m).
    pub route_start_m: f64,
    pub route_end_m: f64,
    /// Track chainage at the segment start (`start_m` or `end_m` of the track).
    pub track_entry_m: f64,
}

impl RouteSegment {
    /// Track chainage at route chainage `route_m`.
    pub fn track_m(&self, route_m: f64) -> f64 {
        let d = route_m - self.route_start_m;
        match self.step.travel {
            Travel::Increasing => self.track_entry_m + d,
            Travel::Decreasing => self.track_entry_m - d,
        }
    }

    /// Route chainage of track chainage `track_m`.
    pub fn route_m(&self, track_m: f64) -> f64 {
        self.route_start_m
            + match self.step.travel {
                Travel::Increasing => track_m - self.track_entry_m,
                Travel::Decreasing => self.track_entry_m - track_m,
            }
    }
}

/// A stop a route profile is asked for.
#[derive(Debug, Clone, PartialEq)]
pub struct StopRequest {
    pub station: String,
    pub dwell_s: f64,
    pub run_time_s: Option<f64>,
}

/// A stop placed on a route.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteStop {
    pub station: String,
    /// Stopping point of the train's front in route chainage (m).
    pub route_m: f64,
    /// Index into [`RouteProfile::segments`].
    pub segment: usize,
    /// Stopping point in track chainage (m).
    pub track_m: f64,
    pub dwell_s: f64,
    /// Scheduled running time from the previous stop (s).
    pub run_time_s: Option<f64>,
}

/// A point on the network as a track index and a track chainage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub track: usize,
    pub chainage_m: f64,
}

/// A route as one track profile in route chainage (0 where the route's first track is
/// entered), its stops (also the profile's `stations`, named by station id) and the map
/// back to the tracks. Gradients are turned to the travel direction; each track's line
/// speed appears as speed limit sections where it differs from the profile's.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteProfile {
    pub profile: TrackProfile,
    pub segments: Vec<RouteSegment>,
    pub stops: Vec<RouteStop>,
}

/// Neighbouring sections closer than this are treated as touching (m).
const TOUCH_M: f64 = 1e-9;

impl RouteProfile {
    /// Builds the profile of `route` with `stops` in order (each found on the route past
    /// the previous one).
    pub fn new(
        graph: &NetworkGraph,
        name: &str,
        route: &[RouteStep],
        stops: &[StopRequest],
    ) -> Result<Self, RouteError> {
        if route.is_empty() {
            return Err(RouteError::EmptyRoute);
        }
        let mut segments = Vec::with_capacity(route.len());
        let mut at = 0.0;
        for &step in route {
            let t = graph.track(step);
            let end = at + t.length_m();
            segments.push(RouteSegment {
                step,
                track_id: t.id.as_str().into(),
                route_start_m: at,
                route_end_m: end,
                track_entry_m: graph.entry_m(step),
            });
            at = end;
        }
        let line_speed_kmh = graph.track(route[0]).line_speed_kmh;
        let mut gradients = Vec::new();
        let mut curves = Vec::new();
        let mut limits = Vec::new();
        for seg in &segments {
            let t = graph.track(seg.step);
            let place = |from: f64, to: f64| {
                let (a, b) = (seg.route_m(from), seg.route_m(to));
                (a.min(b), a.max(b))
            };
            let ordered = |n: usize| -> Box<dyn Iterator<Item = usize>> {
                match seg.step.travel {
                    Travel::Increasing => Box::new(0..n),
                    Travel::Decreasing => Box::new((0..n).rev()),
                }
            };
            let sign = match seg.step.travel {
                Travel::Increasing => 1.0,
                Travel::Decreasing => -1.0,
            };
            for i in ordered(t.gradients.len()) {
                let g = &t.gradients[i];
                let (from_m, to_m) = place(g.from_m, g.to_m);
                push_merged(&mut gradients, from_m, to_m, sign * g.per_mille);
            }
            for i in ordered(t.curves.len()) {
                let c = &t.curves[i];
                let (from_m, to_m) = place(c.from_m, c.to_m);
                push_merged(&mut curves, from_m, to_m, c.radius_m);
            }
            let mut cursor = seg.route_start_m;
            let fill = t.line_speed_kmh;
            for i in ordered(t.speed_limits.len()) {
                let l = &t.speed_limits[i];
                let (from_m, to_m) = place(l.from_m, l.to_m);
                if fill != line_speed_kmh && from_m > cursor {
                    push_merged(&mut limits, cursor, from_m, fill);
                }
                push_merged(&mut limits, from_m, to_m, l.speed_kmh);
                cursor = to_m;
            }
            if fill != line_speed_kmh && seg.route_end_m > cursor {
                push_merged(&mut limits, cursor, seg.route_end_m, fill);
            }
        }
        // Stops, each on the route past the previous one.
        let mut placed = Vec::with_capacity(stops.len());
        let (mut si, mut after) = (0usize, None::<f64>);
        for (index, stop) in stops.iter().enumerate() {
            let found = (si..segments.len()).find_map(|s| {
                let from = if s == si { after } else { None };
                graph
                    .platform_ahead(segments[s].step, from, &stop.station)
                    .map(|c| (s, c))
            });
            let Some((s, track_m)) = found else {
                return Err(RouteError::StopNotOnRoute {
                    index,
                    station: stop.station.clone(),
                });
            };
            (si, after) = (s, Some(track_m));
            placed.push(RouteStop {
                station: stop.station.clone(),
                route_m: segments[s].route_m(track_m),
                segment: s,
                track_m,
                dwell_s: stop.dwell_s,
                run_time_s: stop.run_time_s,
            });
        }
        let profile = TrackProfile {
            schema: None,
            name: name.to_owned(),
            description: String::new(),
            start_m: 0.0,
            end_m: at,
            line_speed_kmh,
            gradients: gradients
                .into_iter()
                .map(|(from_m, to_m, per_mille)| GradientSection {
                    from_m,
                    to_m,
                    per_mille,
                })
                .collect(),
            curves: curves
                .into_iter()
                .map(|(from_m, to_m, radius_m)| CurveSection {
                    from_m,
                    to_m,
                    radius_m,
                })
                .collect(),
            speed_limits: limits
                .into_iter()
                .map(|(from_m, to_m, speed_kmh)| SpeedLimitSection {
                    from_m,
                    to_m,
                    speed_kmh,
                })
                .collect(),
            stations: placed
                .iter()
                .map(|s| Station {
                    name: s.station.clone(),
                    chainage_m: s.route_m,
                    dwell_s: s.dwell_s,
                })
                .collect(),
        };
        Ok(Self {
            profile,
            segments,
            stops: placed,
        })
    }

    /// The route of `pattern` (its `route`, or the shortest one through its stops) with
    /// its stops, dwells and running times.
    pub fn for_pattern(
        graph: &NetworkGraph,
        timetable: &Timetable,
        pattern: &Pattern,
    ) -> Result<Self, RouteError> {
        let route = match &pattern.route {
            Some(ids) => graph.resolve_route(ids)?,
            None => {
                let names: Vec<&str> = pattern.stops.iter().map(|s| s.station.as_str()).collect();
                graph.find_route(&names)?
            }
        };
        let stops: Vec<StopRequest> = pattern
            .stops
            .iter()
            .enumerate()
            .map(|(i, s)| StopRequest {
                station: s.station.clone(),
                dwell_s: timetable.dwell_s(pattern, i),
                run_time_s: s.run_time_s,
            })
            .collect();
        Self::new(graph, &pattern.id, &route, &stops)
    }

    /// Route length (m).
    pub fn length_m(&self) -> f64 {
        self.profile.end_m
    }

    /// Segment at route chainage `route_m` (clamped to the route; a boundary belongs to
    /// the segment it starts).
    pub fn segment_at(&self, route_m: f64) -> usize {
        let i = self
            .segments
            .partition_point(|s| s.route_start_m <= route_m);
        i.saturating_sub(1).min(self.segments.len() - 1)
    }

    /// (track, track chainage) at route chainage `route_m`; outside the route, the
    /// chainage continues beyond the first or last track's end.
    pub fn locate(&self, route_m: f64) -> TrackPoint {
        let seg = &self.segments[self.segment_at(route_m)];
        TrackPoint {
            track: seg.step.track,
            chainage_m: seg.track_m(route_m),
        }
    }

    /// Route chainage of a point on track `track` (its first pass), if the route runs
    /// over it.
    pub fn route_m(&self, track: usize, chainage_m: f64) -> Option<f64> {
        self.segments.iter().find_map(|s| {
            let lo = s.track_entry_m.min(s.track_m(s.route_end_m));
            let hi = s.track_entry_m.max(s.track_m(s.route_end_m));
            (s.step.track == track && chainage_m >= lo && chainage_m <= hi)
                .then(|| s.route_m(chainage_m))
        })
    }
}

/// Appends a section, merging it into the previous one when they touch and agree.
fn push_merged(v: &mut Vec<(f64, f64, f64)>, from: f64, to: f64, value: f64) {
    if to <= from {
        return;
    }
    if let Some(last) = v.last_mut()
        && (from - last.1).abs() <= TOUCH_M
        && last.2 == value
    {
        last.1 = to;
        return;
    }
    v.push((from, to, value));
}

/// Checks `timetable` against `network`: stop stations exist, routes exist and are
/// connected, every stop is on its route in order. Problems use the timetable's paths.
pub fn validate_against(timetable: &Timetable, network: &Network, p: &mut Problems) {
    let Ok(graph) = NetworkGraph::new(network) else {
        return; // an invalid network is reported on its own
    };
    p.field("patterns", |p| {
        for (i, pattern) in timetable.patterns.iter().enumerate() {
            p.index(i, |p| {
                let before = p.len();
                p.field("stops", |p| {
                    for (k, s) in pattern.stops.iter().enumerate() {
                        if network.station(&s.station).is_none() {
                            p.index(k, |p| {
                                p.error(
                                    "station",
                                    format!("{:?}", s.station),
                                    "must be the id of a station in the network",
                                )
                            });
                        }
                    }
                });
                if p.len() == before
                    && let Err(e) = RouteProfile::for_pattern(&graph, timetable, pattern)
                {
                    e.report(p);
                }
            });
        }
    });
}

/// A study with every file it names, loaded and checked together.
#[derive(Debug, Clone)]
pub struct LoadedStudy {
    pub path: PathBuf,
    pub study: Study,
    pub network: Network,
    pub timetable: Timetable,
    /// By the ids of the study's `rolling_stock`.
    pub rolling_stock: BTreeMap<String, RollingStock>,
}

impl LoadedStudy {
    /// The motion parameters of the study's rolling stock, by id (what the traffic
    /// simulation takes).
    pub fn train_params(&self) -> Vec<(String, crate::dynamics::TrainParams)> {
        self.rolling_stock
            .iter()
            .map(|(id, s)| (id.clone(), crate::dynamics::TrainParams::from_stock(s)))
            .collect()
    }

    /// Loads the study at `path` and the files it names, validating each and checking
    /// them against each other: the timetable against the network, its rolling stock ids
    /// against the study, the stock's voltage against the network's.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let study: Study = crate::input::load_file(path)?;
        let network: Network = crate::input::load_file(&Study::resolve(path, &study.network))?;
        let mut rolling_stock = BTreeMap::new();
        for (id, file) in &study.rolling_stock {
            let stock: RollingStock = crate::input::load_file(&Study::resolve(path, file))?;
            rolling_stock.insert(id.clone(), stock);
        }
        let timetable: Timetable =
            crate::input::load_file_checked(&Study::resolve(path, &study.timetable), |tt, p| {
                validate_against(tt, &network, p);
                p.field("patterns", |p| {
                    for (i, pat) in tt.patterns.iter().enumerate() {
                        if !study.rolling_stock.contains_key(&pat.rolling_stock) {
                            let known: Vec<&str> =
                                study.rolling_stock.keys().map(String::as_str).collect();
                            p.index(i, |p| {
                                p.error(
                                    "rolling_stock",
                                    format!("{:?}", pat.rolling_stock),
                                    format!(
                                        "must be a rolling stock id of the study {} ({})",
                                        path.display(),
                                        known.join(", ")
                                    ),
                                )
                            });
                        }
                    }
                });
            })?;
        let _: Study = crate::input::load_file_checked(path, |s: &Study, p: &mut Problems| {
            let ids: Vec<&str> = network
                .electrical
                .iter()
                .flat_map(|e| e.element_ids())
                .collect();
            p.field("outages", |p| {
                p.unknown_ids(
                    &s.outages,
                    &ids,
                    format!(
                        "must be the id of an electrical element of {}",
                        network.name
                    ),
                )
            });
            let services = timetable.services();
            let (start_s, end_s) = (s.start.seconds(), s.end.seconds());
            p.field("outputs", |p| {
                p.field("plot_services", |p| {
                    for (i, id) in s.outputs.plot_services.iter().enumerate() {
                        let Some(service) = services.iter().find(|sv| sv.id == *id) else {
                            let first: Vec<&str> =
                                services.iter().take(3).map(|sv| sv.id.as_str()).collect();
                            p.index(i, |p| {
                                p.error_here(
                                    format!("{id:?}"),
                                    format!(
                                        "a service id of the timetable {} (pattern id, '-', number from 1: {}, ...)",
                                        study.timetable,
                                        first.join(", ")
                                    ),
                                )
                            });
                            continue;
                        };
                        let departs = service.departure_s;
                        if !(departs >= start_s && departs < end_s) {
                            p.index(i, |p| {
                                p.message_here(format!(
                                    "service {id} departs at {}, outside the study's window {}-{}",
                                    crate::model::TimeOfDay(departs.max(0.0).round() as u32),
                                    s.start,
                                    s.end
                                ))
                            });
                        }
                    }
                });
            });
            let Some(v) = network.nominal_voltage_v else {
                return;
            };
            p.field("rolling_stock", |p| {
                for id in s.rolling_stock.keys() {
                    let stock_v = rolling_stock[id].nominal_voltage_v;
                    if stock_v != v {
                        p.message(
                            id,
                            format!("rolling stock is built for {stock_v} V, the network is {v} V"),
                        );
                    }
                }
            });
        })?;
        Ok(Self {
            path: path.to_owned(),
            study,
            network,
            timetable,
            rolling_stock,
        })
    }

    /// A file named in the study, resolved against the study's folder.
    pub fn resolve(&self, relative: &str) -> PathBuf {
        Study::resolve(&self.path, relative)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::TrackLookup;
    use crate::input::Validate;
    use crate::input::{deserialize_str, parse_str};

    /// Trunk C-J, main line J-N and branch J-H, double track on a common chainage.
    const NET: &str = r#"{
      "name": "test", "nominal_voltage_v": 750,
      "stations": [{"id": "A", "name": "A"}, {"id": "B", "name": "B"},
                   {"id": "N", "name": "North"}, {"id": "H", "name": "Harbour"}],
      "nodes": [{"id": "C", "kind": "turnback"}, {"id": "J_UP", "kind": "junction"},
                {"id": "J_DN", "kind": "junction"}, {"id": "NE", "kind": "turnback"},
                {"id": "HE", "kind": "end"}],
      "tracks": [
        {"id": "T_UP", "from_node": "C", "to_node": "J_UP", "direction": "increasing",
         "end_m": 1000, "line_speed_kmh": 60,
         "gradients": [{"from_m": 200, "to_m": 600, "per_mille": 20},
                       {"from_m": 600, "to_m": 1000, "per_mille": 5}],
         "curves": [{"from_m": 700, "to_m": 900, "radius_m": 300}],
         "speed_limits": [{"from_m": 800, "to_m": 1000, "speed_kmh": 40}],
         "platforms": [{"station": "A", "chainage_m": 100}, {"station": "B", "chainage_m": 900}]},
        {"id": "T_DN", "from_node": "C", "to_node": "J_DN", "direction": "decreasing",
         "end_m": 1000, "line_speed_kmh": 60,
         "gradients": [{"from_m": 200, "to_m": 600, "per_mille": 20},
                       {"from_m": 600, "to_m": 1000, "per_mille": 5}],
         "speed_limits": [{"from_m": 800, "to_m": 1000, "speed_kmh": 40}],
         "platforms": [{"station": "A", "chainage_m": 50}, {"station": "B", "chainage_m": 850}]},
        {"id": "M_UP", "from_node": "J_UP", "to_node": "NE", "direction": "increasing",
         "start_m": 1000, "end_m": 2000, "line_speed_kmh": 80,
         "gradients": [{"from_m": 1000, "to_m": 1500, "per_mille": 5}],
         "platforms": [{"station": "N", "chainage_m": 1900}]},
        {"id": "M_DN", "from_node": "J_DN", "to_node": "NE", "direction": "decreasing",
         "start_m": 1000, "end_m": 2000, "line_speed_kmh": 80,
         "platforms": [{"station": "N", "chainage_m": 1950}]},
        {"id": "B_UP", "from_node": "J_UP", "to_node": "HE", "direction": "increasing",
         "start_m": 1000, "end_m": 1500, "line_speed_kmh": 60,
         "platforms": [{"station": "H", "chainage_m": 1450}]},
        {"id": "B_DN", "from_node": "J_DN", "to_node": "HE", "direction": "decreasing",
         "start_m": 1000, "end_m": 1500, "line_speed_kmh": 60,
         "platforms": [{"station": "H", "chainage_m": 1400}]}
      ]
    }"#;

    fn net() -> Network {
        parse_str("net.json", NET).unwrap()
    }

    fn stops(names: &[&str]) -> Vec<StopRequest> {
        names
            .iter()
            .map(|s| StopRequest {
                station: (*s).into(),
                dwell_s: 30.0,
                run_time_s: None,
            })
            .collect()
    }

    fn ids(g: &NetworkGraph, route: &[RouteStep]) -> Vec<String> {
        route.iter().map(|s| g.track(*s).id.clone()).collect()
    }

    fn sections(v: &[(f64, f64, f64)]) -> Vec<(f64, f64, f64)> {
        v.to_vec()
    }

    #[test]
    fn forward_route_concatenates_with_offsets() {
        let net = net();
        let g = NetworkGraph::new(&net).unwrap();
        let route = g.resolve_route(&["T_UP", "M_UP"]).unwrap();
        assert!(route.iter().all(|s| s.travel == Travel::Increasing));
        let rp = RouteProfile::new(&g, "up", &route, &stops(&["A", "B", "N"])).unwrap();
        let p = &rp.profile;
        assert_eq!((p.start_m, p.end_m, p.line_speed_kmh), (0.0, 2000.0, 60.0));
        let grads: Vec<_> = p
            .gradients
            .iter()
            .map(|g| (g.from_m, g.to_m, g.per_mille))
            .collect();
        // 5 per mille runs on across the track joint and merges.
        assert_eq!(
            grads,
            sections(&[(200.0, 600.0, 20.0), (600.0, 1500.0, 5.0)])
        );
        let limits: Vec<_> = p
            .speed_limits
            .iter()
            .map(|l| (l.from_m, l.to_m, l.speed_kmh))
            .collect();
        assert_eq!(
            limits,
            sections(&[(800.0, 1000.0, 40.0), (1000.0, 2000.0, 80.0)])
        );
        let st: Vec<_> = p
            .stations
            .iter()
            .map(|s| (s.name.as_str(), s.chainage_m))
            .collect();
        assert_eq!(st, [("A", 100.0), ("B", 900.0), ("N", 1900.0)]);
        assert_eq!(rp.stops[2].segment, 1);
        assert_eq!(rp.stops[2].track_m, 1900.0);
        let mut problems = Problems::new();
        p.validate(&mut problems);
        assert!(problems.is_empty(), "{:?}", problems.problems());
        let at = rp.locate(1500.0);
        assert_eq!(
            (net.tracks[at.track].id.as_str(), at.chainage_m),
            ("M_UP", 1500.0)
        );
        assert_eq!(rp.locate(1000.0).track, g.track_index("M_UP").unwrap());
        assert_eq!(rp.locate(999.0).track, g.track_index("T_UP").unwrap());
    }

    #[test]
    fn reverse_route_mirrors_sections_and_negates_gradients() {
        let net = net();
        let g = NetworkGraph::new(&net).unwrap();
        let route = g.resolve_route(&["M_DN", "T_DN"]).unwrap();
        assert!(route.iter().all(|s| s.travel == Travel::Decreasing));
        let rp = RouteProfile::new(&g, "dn", &route, &stops(&["N", "B", "A"])).unwrap();
        let p = &rp.profile;
        assert_eq!((p.end_m, p.line_speed_kmh), (2000.0, 80.0));
        let grads: Vec<_> = p
            .gradients
            .iter()
            .map(|g| (g.from_m, g.to_m, g.per_mille))
            .collect();
        assert_eq!(
            grads,
            sections(&[(1000.0, 1400.0, -5.0), (1400.0, 1800.0, -20.0)])
        );
        let limits: Vec<_> = p
            .speed_limits
            .iter()
            .map(|l| (l.from_m, l.to_m, l.speed_kmh))
            .collect();
        // T_DN's 60 km/h line speed fills around its 40 km/h restriction.
        assert_eq!(
            limits,
            sections(&[(1000.0, 1200.0, 40.0), (1200.0, 2000.0, 60.0)])
        );
        let st: Vec<_> = p
            .stations
            .iter()
            .map(|s| (s.name.as_str(), s.chainage_m))
            .collect();
        assert_eq!(st, [("N", 50.0), ("B", 1150.0), ("A", 1950.0)]);
        let at = rp.locate(1150.0);
        assert_eq!(
            (net.tracks[at.track].id.as_str(), at.chainage_m),
            ("T_DN", 850.0)
        );
        assert_eq!(
            rp.route_m(g.track_index("T_DN").unwrap(), 850.0),
            Some(1150.0)
        );
        assert_eq!(rp.route_m(g.track_index("T_UP").unwrap(), 850.0), None);
        // The train model climbs 5 m over the route's last 1000 m... downhill here.
        let lookup = TrackLookup::new(p);
        assert_eq!(lookup.gradient_per_mille(1500.0), -20.0);
        assert!((lookup.elevation_m(2000.0) - (-2.0 - 8.0)).abs() < 1e-9);
        assert_eq!(lookup.speed_limit_ms(100.0), 80.0 / 3.6);
        assert_eq!(lookup.speed_limit_ms(1100.0), 40.0 / 3.6);
    }

    #[test]
    fn route_connectivity_errors() {
        let net = net();
        let g = NetworkGraph::new(&net).unwrap();
        let err = |r: &[&str]| g.resolve_route(r).unwrap_err().to_string();
        assert_eq!(
            err(&["T_UP", "M_DN"]),
            "route[1]: track \"M_DN\" does not continue from track \"T_UP\": the previous track ends at node J_UP, this one can be entered only at node NE"
        );
        assert_eq!(
            err(&["M_UP", "M_DN"]),
            "route[1]: track \"M_DN\" does not continue from track \"M_UP\": they meet at node NE, a turnback where trains reverse: end the pattern there and continue with a turnback"
        );
        assert_eq!(
            err(&["T_UP", "B_UP", "M_UP"]),
            "route[2]: track \"M_UP\" does not continue from track \"B_UP\": the previous track ends at node HE, this one can be entered only at node J_UP"
        );
        assert_eq!(
            err(&["T_UP", "T_UP"]),
            "route[1]: track \"T_UP\" repeats the previous track"
        );
        assert_eq!(
            err(&["T_UP", "XX"]),
            "route[1]: no track \"XX\" in the network"
        );
        assert_eq!(err(&[]), "the route is empty");
        let route = g.resolve_route(&["T_UP", "B_UP"]).unwrap();
        let e = RouteProfile::new(&g, "x", &route, &stops(&["B", "A"])).unwrap_err();
        assert_eq!(
            e.to_string(),
            "stops[1]: station \"A\" has no platform on the route after the previous stop"
        );
    }

    #[test]
    fn both_way_tracks_take_the_connecting_direction() {
        let text = NET.replace(
            r#""id": "B_DN", "from_node": "J_DN", "to_node": "HE", "direction": "decreasing""#,
            r#""id": "B_DN", "from_node": "HE", "to_node": "J_DN", "direction": "both""#,
        );
        let net: Network = parse_str("net.json", &text).unwrap();
        let g = NetworkGraph::new(&net).unwrap();
        let route = g.resolve_route(&["B_DN", "T_DN"]).unwrap();
        assert_eq!(route[0].travel, Travel::Increasing);
        let route = g.find_route(&["H", "A"]).unwrap();
        assert_eq!(ids(&g, &route), ["B_DN", "T_DN"]);
    }

    #[test]
    fn routes_are_found_through_stations() {
        let net = net();
        let g = NetworkGraph::new(&net).unwrap();
        let find = |s: &[&str]| g.find_route(s).map(|r| ids(&g, &r));
        assert_eq!(find(&["A", "H"]).unwrap(), ["T_UP", "B_UP"]);
        assert_eq!(find(&["A", "B"]).unwrap(), ["T_UP"]);
        assert_eq!(find(&["N", "B", "A"]).unwrap(), ["M_DN", "T_DN"]);
        assert_eq!(find(&["B", "A"]).unwrap(), ["T_DN"]);
        // No reversing at the turnbacks on the way.
        assert_eq!(
            find(&["H", "N"]).unwrap_err(),
            RouteError::NoRoute {
                stations: vec!["H".into(), "N".into()]
            }
        );
        assert!(matches!(
            find(&["A", "Q"]).unwrap_err(),
            RouteError::UnknownStation { index: 1, .. }
        ));
    }

    fn cross_problems(tt: &str) -> Vec<String> {
        let tt: Timetable = deserialize_str("tt.json", tt).unwrap();
        let mut p = Problems::new();
        tt.validate(&mut p);
        validate_against(&tt, &net(), &mut p);
        p.problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect()
    }

    #[test]
    fn timetable_is_checked_against_the_network() {
        let tt = r#"{"name": "t", "patterns": [
          {"id": "UP", "rolling_stock": "lm", "route": ["T_UP", "M_DN"],
           "stops": [{"station": "A"}, {"station": "N"}], "departures": ["06:00"]},
          {"id": "H", "rolling_stock": "lm",
           "stops": [{"station": "A"}, {"station": "H"}], "departures": ["06:00"]},
          {"id": "X", "rolling_stock": "lm", "route": ["T_UP"],
           "stops": [{"station": "B"}, {"station": "A"}, {"station": "Z"}], "departures": ["06:00"]},
          {"id": "Y", "rolling_stock": "lm", "route": ["T_UP"],
           "stops": [{"station": "B"}, {"station": "A"}], "departures": ["06:00"]},
          {"id": "W", "rolling_stock": "lm",
           "stops": [{"station": "H"}, {"station": "N"}], "departures": ["06:00"]}
        ]}"#;
        assert_eq!(
            cross_problems(tt),
            [
                "patterns[0].route[1]: track \"M_DN\" does not continue from track \"T_UP\": the previous track ends at node J_UP, this one can be entered only at node NE",
                "patterns[2].stops[2].station: must be the id of a station in the network, found \"Z\"",
                "patterns[3].stops[1].station: station \"A\" has no platform on the route after the previous stop",
                "patterns[4].stops: no route through the stops [\"H\", \"N\"] in their order",
            ]
        );
    }

    #[test]
    fn pattern_profile_carries_dwell_and_running_times() {
        let tt = r#"{"name": "t", "default_dwell_s": 20, "patterns": [
          {"id": "H", "rolling_stock": "lm",
           "stops": [{"station": "A"}, {"station": "B", "dwell_s": 45, "run_time_s": 90},
                     {"station": "H", "run_time_s": 60}], "departures": ["06:00"]}]}"#;
        let tt: Timetable = parse_str("tt.json", tt).unwrap();
        let net = net();
        let g = NetworkGraph::new(&net).unwrap();
        let rp = RouteProfile::for_pattern(&g, &tt, &tt.patterns[0]).unwrap();
        let got: Vec<_> = rp
            .stops
            .iter()
            .map(|s| (s.station.as_str(), s.route_m, s.dwell_s, s.run_time_s))
            .collect();
        assert_eq!(
            got,
            [
                ("A", 100.0, 20.0, None),
                ("B", 900.0, 45.0, Some(90.0)),
                ("H", 1450.0, 20.0, Some(60.0))
            ]
        );
        assert_eq!(rp.profile.name, "H");
    }

    fn repo(rel: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }

    fn json_files(dir: &str) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(repo(dir))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn shipped_networks_timetables_and_studies_load() {
        let mut networks = 0;
        for path in json_files("networks") {
            let text = std::fs::read_to_string(&path).unwrap();
            if text.contains("network.schema.json") {
                let net = Network::load(&path).unwrap_or_else(|e| panic!("{e}"));
                NetworkGraph::new(&net).unwrap();
                networks += 1;
            }
        }
        assert!(networks >= 2);
        for path in json_files("timetables") {
            Timetable::load(&path).unwrap_or_else(|e| panic!("{e}"));
        }
        // Sweep files (`studies/*sweep*.json`) live beside the studies they vary.
        let studies: Vec<PathBuf> = json_files("studies")
            .into_iter()
            .filter(|p| {
                let text = std::fs::read_to_string(p).unwrap();
                !text.contains("sweep.schema.json")
            })
            .collect();
        assert!(studies.len() >= 2);
        for path in studies {
            let s = LoadedStudy::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let g = NetworkGraph::new(&s.network).unwrap();
            let mut arrivals = Vec::new();
            let services = s.timetable.services();
            for pattern in &s.timetable.patterns {
                let rp = RouteProfile::for_pattern(&g, &s.timetable, pattern).unwrap();
                assert_eq!(rp.stops.len(), pattern.stops.len());
                let mut p = Problems::new();
                rp.profile.validate(&mut p);
                assert!(p.is_empty(), "{}: {:?}", pattern.id, p.problems());
                let lookup = TrackLookup::new(&rp.profile);
                assert!(lookup.speed_limit_ms(rp.stops[0].route_m) > 0.0);
                assert!(s.rolling_stock.contains_key(&pattern.rolling_stock));
            }
            for sv in &services {
                let pattern = &s.timetable.patterns[sv.pattern];
                arrivals.push(
                    s.timetable
                        .scheduled_arrival_s(pattern, sv.departure_s)
                        .unwrap(),
                );
            }
            let sets = s.timetable.assign_train_sets(&services, &arrivals);
            // Day timetables reuse sets (the single-train seed study has one).
            assert!(
                services.len() < 20 || (sets.count > 5 && sets.count < services.len() / 4),
                "{}",
                sets.count
            );
        }
    }

    #[test]
    fn metro_example_is_realistic() {
        let s = LoadedStudy::load(&repo("studies/metro_day.json")).unwrap();
        let (net, tt) = (&s.network, &s.timetable);
        assert_eq!(net.nominal_voltage_v, Some(1500.0));
        assert_eq!(net.stations.len(), 20);
        let g = NetworkGraph::new(net).unwrap();
        for pattern in &tt.patterns {
            let rp = RouteProfile::for_pattern(&g, tt, pattern).unwrap();
            let span = rp.stops.last().unwrap().route_m - rp.stops[0].route_m;
            assert!((20e3..30e3).contains(&span), "{span}");
            for w in rp.stops.windows(2) {
                let d = w[1].route_m - w[0].route_m;
                assert!((800.0..=1600.0).contains(&d), "{} {d}", w[1].station);
            }
            let steepest = rp.profile.gradients.iter().map(|x| x.per_mille.abs());
            assert_eq!(steepest.fold(0.0, f64::max), 35.0);
            let lookup = TrackLookup::new(&rp.profile);
            // Same line, both ways: the ends are at the same height.
            let rise = lookup.elevation_m(rp.stops.last().unwrap().route_m)
                - lookup.elevation_m(rp.stops[0].route_m);
            assert!((rise.abs() - 6.0).abs() < 0.5, "{rise}");
        }
        let up = tt.pattern("UP").unwrap();
        let headways: Vec<f64> = up
            .departure_times_s()
            .windows(2)
            .map(|w| w[1] - w[0])
            .collect();
        assert_eq!(headways.iter().copied().fold(f64::MAX, f64::min), 150.0);
        assert_eq!(headways.iter().copied().fold(0.0, f64::max), 360.0);
        let services = tt.services();
        let last = services.last().unwrap().departure_s;
        assert_eq!(last, 24.0 * 3600.0);
        assert!(s.study.end.seconds() > tt.scheduled_arrival_s(up, last).unwrap());
    }

    #[test]
    fn study_cross_file_problems_point_into_the_right_file() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| std::fs::write(dir.path().join(name), text).unwrap();
        write("net.json", NET);
        let stock =
            std::fs::read_to_string(repo("rolling_stock/krri_emu_8car_1500v.json")).unwrap();
        write("stock.json", &stock);
        write(
            "tt.json",
            r#"{"name": "t", "patterns": [
  {"id": "UP", "rolling_stock": "emu",
   "route": ["T_UP", "M_DN"],
   "stops": [{"station": "A"}, {"station": "N"}], "departures": ["06:00"]}
]}"#,
        );
        let study = r#"{"name": "s", "network": "net.json", "timetable": "tt.json",
  "rolling_stock": {"emu8": "stock.json"}, "start": "06:00", "end": "07:00"}"#;
        write("study.json", study);
        let err = LoadedStudy::load(&dir.path().join("study.json")).unwrap_err();
        let shown = err.to_string();
        assert!(
            shown.contains("tt.json:3:22: patterns[0].route[1]: track \"M_DN\""),
            "{shown}"
        );
        assert!(
            shown.contains("tt.json:2:33: patterns[0].rolling_stock: must be a rolling stock id"),
            "{shown}"
        );
        // With the timetable fixed, the stock's 1500 V clashes with the network's 750 V.
        write(
            "tt.json",
            r#"{"name": "t", "patterns": [{"id": "UP", "rolling_stock": "emu8",
   "stops": [{"station": "A"}, {"station": "N"}], "departures": ["06:00"]}]}"#,
        );
        let shown = LoadedStudy::load(&dir.path().join("study.json"))
            .unwrap_err()
            .to_string();
        assert!(
            shown.contains("study.json:2:29: rolling_stock.emu8: rolling stock is built for 1500 V, the network is 750 V"),
            "{shown}"
        );
    }
}
