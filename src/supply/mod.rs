//! The traction power supply at the trains' positions: turns a network file's
//! `electrical` data ([`crate::model::Electrical`]) into a [`powerflow::Network`] once
//! ([`SupplySystem::new`]), then, every timestep, inserts the trains into the conductor
//! chains at their (track, chainage) and builds the network of that instant
//! ([`SupplySystem::assemble`]), reusing the caller's buffers.
//!
//! Modelling choices:
//! - each track's contact line and rails are separate chains of resistive segments
//!   between consecutive points (track ends, feeding points, tie points, section
//!   insulators, trains); tracks meeting at a node share that node's contact and rail
//!   nodes, so crossovers and junctions join the conductors;
//! - segments shorter than [`MIN_SEGMENT_M`] (a train right at a feeding point) count
//!   as that length, so no conductance is infinite;
//! - the reference (0 V) is the rail at the first node of the network file; a part of
//!   the network with no galvanic path to it (the MVDC grid, behind its converters) is
//!   tied to the reference by one branch, which carries no current (KCL on the isolated
//!   part) and only fixes its potential.

mod snapshot;
#[cfg(test)]
mod tests;

pub use snapshot::{
    SnapshotError, SnapshotFile, SnapshotReport, SnapshotSubstation, SnapshotTrain,
    SnapshotTrainResult, load_snapshot, run_snapshot, train_state,
};

use std::collections::HashMap;

use crate::model::{Electrical, LineLimits, Network, SupplySpec, TieKind};
use crate::powerflow::{self, Converter, SubstationKind, TrainElectricalLimits, TrainInjection};

/// Shortest conductor length modelled between two points (m).
pub const MIN_SEGMENT_M: f64 = 1.0;
/// Smallest resistance of a feeder, return cable or tie (ohm).
pub const MIN_LINK_OHM: f64 = 1e-5;
/// Resistance of the tie that fixes the potential of an isolated part (ohm).
const POTENTIAL_TIE_OHM: f64 = 1.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SupplyError {
    #[error("the network file has no `electrical` data")]
    NoElectricalData,
    #[error("network {network:?} has no nominal_voltage_v")]
    NoNominalVoltage { network: String },
    #[error("outage {id:?} is not the id of an electrical element of network {network:?}")]
    UnknownOutage { id: String, network: String },
    #[error("track {0:?} is not in the network")]
    UnknownTrack(String),
    #[error("MVDC node {0:?} is not in the grid")]
    UnknownMvdcNode(String),
}

/// Where a substation's behaviour lives in the assembled network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SourceRef {
    /// Index into `powerflow::Network::substations`.
    Substation(usize),
    /// Index into `powerflow::Network::converters`.
    Converter(usize),
}

/// A traction substation as placed in the assembled network.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedSubstation {
    pub id: String,
    pub name: String,
    pub source: SourceRef,
    pub busbar_node: usize,
    pub return_node: usize,
    pub rated_power_w: Option<f64>,
    pub rated_current_a: Option<f64>,
    pub duty_class: Option<String>,
    /// (feeder id, index of its positive cable in the base branches) of feeders in
    /// service.
    pub feeders: Vec<(String, usize)>,
    /// True when the substation is out of service (it is then not in the network).
    pub out_of_service: bool,
}

/// The network of one instant and its train injections (reused between steps).
#[derive(Debug, Clone)]
pub struct SupplyStep {
    pub net: powerflow::Network,
    pub injections: Vec<TrainInjection>,
}

/// A fixed point of a track's conductor chains.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ChainPoint {
    chainage_m: f64,
    /// Contact node on the side of lower chainage, and of higher chainage (they differ
    /// at an open section insulator).
    contact_low: usize,
    contact_high: usize,
    rail: usize,
}

#[derive(Debug, Clone, PartialEq)]
struct TrackChain {
    contact_ohm_per_m: f64,
    rail_ohm_per_m: f64,
    start_m: f64,
    end_m: f64,
    /// Sorted by chainage; the first and last are the track ends.
    points: Vec<ChainPoint>,
    /// The contact and rail branches between `points[i]` and `points[i + 1]` at
    /// `2 i` and `2 i + 1`, as [`add_chain`] builds them when no train is between:
    /// the same every step, so copied instead of recomputed.
    fixed_branches: Vec<powerflow::Branch>,
}

impl TrackChain {
    /// The contact and rail branches from (`px`, `pc`, `pr`) to (`x`, `low`, `rail`).
    fn segment(
        &self,
        (px, pc, pr): (f64, usize, usize),
        x: f64,
        low: usize,
        rail: usize,
    ) -> [powerflow::Branch; 2] {
        let len_m = (x - px).max(MIN_SEGMENT_M);
        [
            powerflow::Branch {
                from: pc,
                to: low,
                resistance_ohm: self.contact_ohm_per_m * len_m,
            },
            powerflow::Branch {
                from: pr,
                to: rail,
                resistance_ohm: self.rail_ohm_per_m * len_m,
            },
        ]
    }
}

/// A train at one instant, as the supply sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainAt {
    /// Index of the track in the network file.
    pub track: usize,
    /// Pantograph chainage on that track (m).
    pub chainage_m: f64,
    /// Requested electrical power (W): positive drawn, negative fed back.
    pub requested_power_w: f64,
    pub limits: TrainElectricalLimits,
}

/// The supply of one network with its outages applied, ready to take trains.
#[derive(Debug, Clone)]
pub struct SupplySystem {
    pub nominal_voltage_v: f64,
    base: powerflow::Network,
    chains: Vec<TrackChain>,
    pub substations: Vec<PlacedSubstation>,
    /// Ids of the elements taken out of service.
    pub outages: Vec<String>,
    /// Scratch: trains sorted by (track, chainage).
    order: Vec<usize>,
    /// What each node without trains is, e.g. "UP1 3200 m contact line".
    pub node_labels: Vec<String>,
    /// Feeding zones (EN 50388 zones): names, e.g. "SS03..SS04", and per track the
    /// chainages of its feeding points with the zone after each.
    pub zone_names: Vec<String>,
    zones_by_track: Vec<TrackZones>,
}

/// Zones along one track: `zones[0]` before the first boundary, `zones[k]` after
/// `boundaries_m[k - 1]`.
#[derive(Debug, Clone, PartialEq)]
struct TrackZones {
    boundaries_m: Vec<f64>,
    zones: Vec<usize>,
}

impl SupplySystem {
    /// Builds the supply of `net` with the elements named in `outages` out of service
    /// (substations, feeders, ties, MVDC cables and stations removed; a section
    /// insulator named there is opened even if bridged).
    pub fn new(net: &Network, outages: &[String]) -> Result<Self, SupplyError> {
        let el = net
            .electrical
            .as_ref()
            .ok_or(SupplyError::NoElectricalData)?;
        let nominal_voltage_v =
            net.nominal_voltage_v
                .ok_or_else(|| SupplyError::NoNominalVoltage {
                    network: net.name.clone(),
                })?;
        let known: Vec<&str> = el.element_ids().collect();
        if let Some(bad) = outages.iter().find(|o| !known.contains(&o.as_str())) {
            return Err(SupplyError::UnknownOutage {
                id: bad.clone(),
                network: net.name.clone(),
            });
        }
        let out = |id: &str| outages.iter().any(|o| o == id);
        Builder::new(net, el, &out).build(nominal_voltage_v, outages.to_vec())
    }

    /// Number of nodes before any train is added.
    pub fn base_node_count(&self) -> usize {
        self.base.node_count
    }

    /// The network without trains.
    pub fn base(&self) -> &powerflow::Network {
        &self.base
    }

    /// A workspace for [`SupplySystem::assemble`]: the network without trains.
    pub fn workspace(&self) -> SupplyStep {
        SupplyStep {
            net: self.base.clone(),
            injections: Vec::new(),
        }
    }

    /// Builds the network with `trains` into `step` (made by
    /// [`SupplySystem::workspace`] of this system; its buffers are reused). The
    /// injections come in the order of `trains`; train k owns nodes `base + 2k`
    /// (contact) and `base + 2k + 1` (rail), with `base` = [`Self::base_node_count`].
    pub fn assemble(
        &mut self,
        trains: &[TrainAt],
        step: &mut SupplyStep,
    ) -> Result<(), SupplyError> {
        if let Some(t) = trains.iter().find(|t| t.track >= self.chains.len()) {
            return Err(SupplyError::UnknownTrack(format!("index {}", t.track)));
        }
        let base_nodes = self.base.node_count;
        let net = &mut step.net;
        net.node_count = base_nodes + 2 * trains.len();
        net.branches.truncate(self.base.branches.len());
        // A total order (ties broken by index): the sorted permutation is unique, so any
        // sorting method gives the stable sort's result.
        let cmp = |&a: &usize, &b: &usize| {
            trains[a]
                .track
                .cmp(&trains[b].track)
                .then(trains[a].chainage_m.total_cmp(&trains[b].chainage_m))
                .then(a.cmp(&b))
        };
        // With as many trains as the previous step, its order (a permutation of 0..n) is
        // nearly sorted still, as trains move little in a step: an insertion sort from it
        // is about O(n). It gives up after a few shifts per train (the order changed a
        // lot, e.g. trains renumbered) and leaves the rest to the full sort.
        let reuse = self.order.len() == trains.len();
        if !reuse {
            self.order.clear();
            self.order.extend(0..trains.len());
        }
        if !(reuse && insertion_sort(&mut self.order, 4 * trains.len() + 8, cmp)) {
            self.order.sort_unstable_by(cmp);
        }
        let mut next = 0;
        for (ti, chain) in self.chains.iter().enumerate() {
            let first = next;
            while next < self.order.len() && trains[self.order[next]].track == ti {
                next += 1;
            }
            add_chain(chain, &self.order[first..next], trains, base_nodes, net);
        }
        step.injections.clear();
        step.injections
            .extend(trains.iter().enumerate().map(|(k, t)| TrainInjection {
                pos_node: base_nodes + 2 * k,
                neg_node: base_nodes + 2 * k + 1,
                requested_power_w: t.requested_power_w,
                limits: t.limits,
            }));
        Ok(())
    }

    /// The feeding zone (index into `zone_names`) at `chainage_m` on track `track`:
    /// between the nearest feeding substations on either side.
    pub fn zone_of(&self, track: usize, chainage_m: f64) -> usize {
        let z = &self.zones_by_track[track];
        z.zones[z.boundaries_m.partition_point(|&b| b <= chainage_m)]
    }

    pub fn substation(&self, id: &str) -> Option<&PlacedSubstation> {
        self.substations.iter().find(|s| s.id == id)
    }
}

/// Sorts `v` by `cmp` (a total order) with insertion sort, giving up (and
/// returning false, `v` then a permutation of its input) once more than `max_shifts`
/// elements have been moved.
fn insertion_sort(
    v: &mut [usize],
    max_shifts: usize,
    cmp: impl Fn(&usize, &usize) -> std::cmp::Ordering,
) -> bool {
    let mut shifts = 0;
    for i in 1..v.len() {
        let x = v[i];
        let mut j = i;
        while j > 0 && cmp(&x, &v[j - 1]).is_lt() {
            v[j] = v[j - 1];
            j -= 1;
            shifts += 1;
        }
        v[j] = x;
        if shifts > max_shifts {
            return false;
        }
    }
    true
}

/// Adds the contact and rail segments of one track, with the trains on it (indices
/// into `trains`, sorted by chainage) inserted between the fixed points.
fn add_chain(
    chain: &TrackChain,
    on_track: &[usize],
    trains: &[TrainAt],
    base_nodes: usize,
    net: &mut powerflow::Network,
) {
    // Merge fixed points and trains by chainage; a train at a fixed point's chainage
    // comes after it. Each point but the first is joined to the one before it.
    let points = &chain.points;
    let mut prev: Option<(f64, usize, usize)> = None; // (chainage, contact, rail)
    let mut next_fixed = 0;
    for &k in on_track {
        let x = trains[k].chainage_m.clamp(chain.start_m, chain.end_m);
        let first = next_fixed;
        while next_fixed < points.len() && points[next_fixed].chainage_m <= x {
            next_fixed += 1;
        }
        fixed_run(chain, first..next_fixed, &mut prev, &mut net.branches);
        let c = base_nodes + 2 * k;
        if let Some(q) = prev {
            net.branches.extend(chain.segment(q, x, c, c + 1));
        }
        prev = Some((x, c, c + 1));
    }
    fixed_run(
        chain,
        next_fixed..points.len(),
        &mut prev,
        &mut net.branches,
    );
}

/// Adds the segments up to and between the fixed points `run` of `chain` (no train
/// between them), after `prev` (a train, or none): the one from `prev` is computed,
/// those between two fixed points are the precomputed ones.
fn fixed_run(
    chain: &TrackChain,
    run: std::ops::Range<usize>,
    prev: &mut Option<(f64, usize, usize)>,
    branches: &mut Vec<powerflow::Branch>,
) {
    if run.is_empty() {
        return;
    }
    let last = run.end - 1;
    let p = &chain.points[run.start];
    if let Some(q) = *prev {
        branches.extend(chain.segment(q, p.chainage_m, p.contact_low, p.rail));
    }
    branches.extend_from_slice(&chain.fixed_branches[2 * run.start..2 * last]);
    let l = &chain.points[last];
    *prev = Some((l.chainage_m, l.contact_high, l.rail));
}

/// Zones between consecutive feeding substations along each track (feeders on the
/// tracks joined to its ends included), shared by tracks that lie between the same pair
/// (both tracks of a double-track line).
fn feeding_zones(
    net: &Network,
    placed: &[PlacedSubstation],
    el: &Electrical,
) -> (Vec<String>, Vec<TrackZones>) {
    let mut names: Vec<String> = Vec::new();
    let mut zone = |name: String| match names.iter().position(|n| *n == name) {
        Some(i) => i,
        None => {
            names.push(name);
            names.len() - 1
        }
    };
    let mut out = Vec::new();
    for t in &net.tracks {
        // This track and those joined to its ends (whose chainage continues it on a
        // line with one chainage), so a zone runs on past a track joint.
        let near = |id: &str| {
            id == t.id
                || net.track(id).is_some_and(|u| {
                    [&u.from_node, &u.to_node]
                        .iter()
                        .any(|n| **n == t.from_node || **n == t.to_node)
                })
        };
        let mut feeds: Vec<(f64, &str)> = placed
            .iter()
            .zip(&el.substations)
            .filter(|(p, _)| !p.out_of_service)
            .flat_map(|(p, spec)| {
                spec.feeders
                    .iter()
                    .filter(|f| near(&f.track) && p.feeders.iter().any(|(id, _)| *id == f.id))
                    .map(move |f| (f.chainage_m, p.id.as_str()))
            })
            .collect();
        feeds.sort_by(|a, b| a.0.total_cmp(&b.0));
        feeds.dedup_by(|b, a| a.1 == b.1);
        if feeds.is_empty() {
            out.push(TrackZones {
                boundaries_m: Vec::new(),
                zones: vec![zone(format!("track {}", t.id))],
            });
            continue;
        }
        let mut zones = vec![zone(format!("{}..{}", t.from_node, feeds[0].1))];
        for w in feeds.windows(2) {
            let (a, b) = if w[0].1 < w[1].1 {
                (w[0].1, w[1].1)
            } else {
                (w[1].1, w[0].1)
            };
            zones.push(zone(format!("{a}..{b}")));
        }
        let last = feeds[feeds.len() - 1].1;
        zones.push(zone(format!("{last}..{}", t.to_node)));
        out.push(TrackZones {
            boundaries_m: feeds.iter().map(|f| f.0).collect(),
            zones,
        });
    }
    (names, out)
}

/// A train's line-voltage limits: the members given in `l`, EN 50163 defaults for
/// `nominal_v` for the rest ([`TrainElectricalLimits::for_nominal`]).
pub fn train_limits(l: &LineLimits, nominal_v: f64) -> TrainElectricalLimits {
    let d = TrainElectricalLimits::for_nominal(nominal_v);
    TrainElectricalLimits {
        traction_full_v: l.traction_full_v.unwrap_or(d.traction_full_v),
        traction_zero_v: l.traction_zero_v.unwrap_or(d.traction_zero_v),
        max_traction_current_a: l.max_line_current_a.unwrap_or(d.max_traction_current_a),
        regen_curtail_start_v: l.regen_curtail_start_v.unwrap_or(d.regen_curtail_start_v),
        regen_curtail_end_v: l.regen_curtail_end_v.unwrap_or(d.regen_curtail_end_v),
    }
}

/// Union-find over node indices (for the static connectivity).
struct Components(Vec<usize>);

impl Components {
    fn find(&mut self, mut a: usize) -> usize {
        while self.0[a] != a {
            self.0[a] = self.0[self.0[a]];
            a = self.0[a];
        }
        a
    }
    fn join(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            self.0[ra.max(rb)] = ra.min(rb);
        }
    }
}

struct Builder<'a> {
    net: &'a Network,
    el: &'a Electrical,
    out: &'a dyn Fn(&str) -> bool,
    pf: powerflow::Network,
    /// (contact, rail) node of each network-file node.
    node_ids: HashMap<&'a str, (usize, usize)>,
    labels: Vec<String>,
    chains: Vec<TrackChain>,
}

impl<'a> Builder<'a> {
    fn new(net: &'a Network, el: &'a Electrical, out: &'a dyn Fn(&str) -> bool) -> Self {
        let mut b = Self {
            net,
            el,
            out,
            pf: powerflow::Network::new(0, 0),
            node_ids: HashMap::new(),
            labels: Vec::new(),
            chains: Vec::new(),
        };
        for n in &net.nodes {
            let contact = b.node(format!("node {} contact line", n.id));
            let rail = b.node(format!("node {} rail", n.id));
            b.node_ids.insert(n.id.as_str(), (contact, rail));
        }
        b
    }

    fn node(&mut self, label: String) -> usize {
        self.labels.push(label);
        self.pf.add_node()
    }

    fn track_index(&self, id: &str) -> Result<usize, SupplyError> {
        self.net
            .tracks
            .iter()
            .position(|t| t.id == id)
            .ok_or_else(|| SupplyError::UnknownTrack(id.to_owned()))
    }

    /// Adds a fixed point on `track` at `chainage_m` and returns it. An unsplit point
    /// at the chainage of an unsplit point already there (a track end, a feeder, a tie,
    /// a bridged insulator) is that point: a paralleling post and a cross-bond at one
    /// chainage tie the same cross-section, not two cross-sections a
    /// [`MIN_SEGMENT_M`] apart.
    fn point(&mut self, track: usize, chainage_m: f64, split: bool) -> ChainPoint {
        let unsplit = |p: &&ChainPoint| p.contact_low == p.contact_high;
        if !split
            && let Some(&p) = self.chains[track]
                .points
                .iter()
                .filter(unsplit)
                .find(|p| p.chainage_m == chainage_m)
        {
            return p;
        }
        let at = format!("{} {chainage_m} m", self.net.tracks[track].id);
        let contact_low = if split {
            self.node(format!("{at} contact line, low side of insulator"))
        } else {
            self.node(format!("{at} contact line"))
        };
        let contact_high = if split {
            self.node(format!("{at} contact line, high side of insulator"))
        } else {
            contact_low
        };
        let rail = self.node(format!("{at} rail"));
        let p = ChainPoint {
            chainage_m,
            contact_low,
            contact_high,
            rail,
        };
        self.chains[track].points.push(p);
        p
    }

    fn build(
        mut self,
        nominal_voltage_v: f64,
        outages: Vec<String>,
    ) -> Result<SupplySystem, SupplyError> {
        let (net, el, out) = (self.net, self.el, self.out);
        for t in &net.tracks {
            let (contact, rail) = el.conductors_of(&t.id);
            let from = self.node_ids[t.from_node.as_str()];
            let to = self.node_ids[t.to_node.as_str()];
            let end = |chainage_m, (c, r): (usize, usize)| ChainPoint {
                chainage_m,
                contact_low: c,
                contact_high: c,
                rail: r,
            };
            self.chains.push(TrackChain {
                contact_ohm_per_m: contact / 1000.0,
                rail_ohm_per_m: rail / 1000.0,
                start_m: t.start_m,
                end_m: t.end_m,
                points: vec![end(t.start_m, from), end(t.end_m, to)],
                fixed_branches: Vec::new(),
            });
        }
        // Section insulators: open unless bridged and in service.
        for s in &el.section_insulators {
            let open = !s.bridged || out(&s.id);
            let ti = self.track_index(&s.track)?;
            self.point(ti, s.chainage_m, open);
        }
        // MVDC grid: one node per grid node, one common return (pole-to-pole model).
        let mut mvdc_nodes: HashMap<&str, usize> = HashMap::new();
        let mut mvdc_return = None;
        if let Some(g) = &el.mvdc {
            let ret = self.node("MVDC return pole".into());
            mvdc_return = Some(ret);
            for n in &g.nodes {
                let node = self.node(format!("MVDC node {}", n.id));
                mvdc_nodes.insert(n.id.as_str(), node);
            }
            for c in g.cables.iter().filter(|c| !out(&c.id)) {
                let (a, b) = (mvdc_nodes[c.from.as_str()], mvdc_nodes[c.to.as_str()]);
                self.pf.add_cable(a, b, c.length_km, c.ohm_per_km);
            }
            for s in g.stations.iter().filter(|s| !out(&s.id)) {
                let node = mvdc_nodes[s.node.as_str()];
                self.pf
                    .add_mvdc_station(&s.id, node, ret, s.no_load_v, s.internal_resistance_ohm);
            }
        }
        // Substations and their feeders.
        let mut placed = Vec::new();
        for s in &el.substations {
            let busbar = self.node(format!("substation {} busbar", s.id));
            let ret = self.node(format!("substation {} return", s.id));
            let out_of_service = out(&s.id);
            let source = if out_of_service {
                SourceRef::Substation(usize::MAX)
            } else {
                match &s.supply {
                    SupplySpec::Diode {
                        no_load_v,
                        internal_resistance_ohm,
                    } => SourceRef::Substation(self.pf.add_substation(
                        &s.id,
                        busbar,
                        ret,
                        SubstationKind::Diode {
                            no_load_v: *no_load_v,
                            internal_resistance_ohm: *internal_resistance_ohm,
                        },
                    )),
                    SupplySpec::Reversible {
                        no_load_v,
                        internal_resistance_ohm,
                        inverter_start_v,
                        inverter_max_power_kw,
                        inverter_efficiency,
                    } => SourceRef::Substation(self.pf.add_substation(
                        &s.id,
                        busbar,
                        ret,
                        SubstationKind::Reversible {
                            no_load_v: *no_load_v,
                            internal_resistance_ohm: *internal_resistance_ohm,
                            inversion_threshold_v: *inverter_start_v,
                            max_inversion_power_w: inverter_max_power_kw * 1e3,
                            inversion_efficiency: *inverter_efficiency,
                        },
                    )),
                    SupplySpec::MvdcConverter {
                        mvdc_node,
                        set_point_v,
                        droop_ohm,
                        max_power_kw,
                        efficiency,
                    } => {
                        let input = *mvdc_nodes
                            .get(mvdc_node.as_str())
                            .ok_or_else(|| SupplyError::UnknownMvdcNode(mvdc_node.clone()))?;
                        SourceRef::Converter(self.pf.add_converter(Converter {
                            id: s.id.clone(),
                            input_pos_node: input,
                            input_neg_node: mvdc_return.expect("grid exists with a node"),
                            output_pos_node: busbar,
                            output_neg_node: ret,
                            set_point_v: *set_point_v,
                            droop_ohm: *droop_ohm,
                            max_power_w: max_power_kw * 1e3,
                            efficiency: *efficiency,
                        }))
                    }
                }
            };
            let mut feeders = Vec::new();
            for f in &s.feeders {
                if out_of_service || out(&f.id) {
                    continue;
                }
                let ti = self.track_index(&f.track)?;
                let p = self.point(ti, f.chainage_m, false);
                let b = self
                    .pf
                    .add_branch(busbar, p.contact_low, f.cable_ohm.max(MIN_LINK_OHM));
                self.pf
                    .add_branch(p.rail, ret, f.return_cable_ohm.max(MIN_LINK_OHM));
                feeders.push((f.id.clone(), b));
            }
            placed.push(PlacedSubstation {
                id: s.id.clone(),
                name: s.name.clone(),
                source,
                busbar_node: busbar,
                return_node: ret,
                rated_power_w: s.rated_power_kw.map(|k| k * 1e3),
                rated_current_a: s.rated_current_ka.map(|k| k * 1e3),
                duty_class: s.duty_class.clone(),
                feeders,
                out_of_service,
            });
        }
        // Paralleling posts and cross-bonds.
        for t in el.ties.iter().filter(|t| !out(&t.id)) {
            let mut ends = [0usize; 2];
            for (k, pos) in t.between.iter().enumerate() {
                let ti = self.track_index(&pos.track)?;
                let p = self.point(ti, pos.chainage_m, false);
                ends[k] = match t.kind {
                    TieKind::ParallelingPost => p.contact_low,
                    TieKind::CrossBond => p.rail,
                };
            }
            self.pf
                .add_branch(ends[0], ends[1], t.resistance_ohm.max(MIN_LINK_OHM));
        }
        for c in &mut self.chains {
            // Stable: the track ends stay first and last, coincident points keep their
            // input order.
            let (first, last) = (c.points[0], c.points[1]);
            let mut inner: Vec<ChainPoint> = c.points[2..].to_vec();
            inner.sort_by(|a, b| a.chainage_m.total_cmp(&b.chainage_m));
            c.points.clear();
            c.points.push(first);
            c.points.extend(inner);
            c.points.push(last);
            let fixed: Vec<powerflow::Branch> = c
                .points
                .windows(2)
                .flat_map(|w| {
                    c.segment(
                        (w[0].chainage_m, w[0].contact_high, w[0].rail),
                        w[1].chainage_m,
                        w[1].contact_low,
                        w[1].rail,
                    )
                })
                .collect();
            c.fixed_branches = fixed;
        }
        let reference = self.node_ids[net.nodes[0].id.as_str()].1;
        self.pf.reference_node = reference;
        self.tie_isolated_parts(reference);
        let (zone_names, zones_by_track) = feeding_zones(net, &placed, el);
        Ok(SupplySystem {
            nominal_voltage_v,
            base: self.pf,
            chains: self.chains,
            substations: placed,
            outages,
            order: Vec::new(),
            node_labels: self.labels,
            zone_names,
            zones_by_track,
        })
    }

    /// Ties every part without a galvanic path to `reference` to it (one branch each).
    fn tie_isolated_parts(&mut self, reference: usize) {
        let mut comp = Components((0..self.pf.node_count).collect());
        for b in &self.pf.branches {
            comp.join(b.from, b.to);
        }
        for s in &self.pf.substations {
            comp.join(s.pos_node, s.neg_node);
        }
        for c in &self.chains {
            for w in c.points.windows(2) {
                comp.join(w[0].rail, w[1].rail);
                comp.join(w[0].contact_high, w[1].contact_low);
            }
            for p in &c.points {
                // Trains join contact and rail anywhere on the track.
                comp.join(p.contact_low, p.rail);
                comp.join(p.contact_high, p.rail);
            }
        }
        let root = comp.find(reference);
        let mut tied = Vec::new();
        for n in 0..self.pf.node_count {
            let r = comp.find(n);
            if r != root && !tied.contains(&r) {
                tied.push(r);
                self.pf.add_branch(n, reference, POTENTIAL_TIE_OHM);
            }
        }
    }
}

/// Pieces of contact line as (track id, from chainage, to chainage) (m).
pub type SectionPieces = Vec<(String, f64, f64)>;

/// Contact-line sections (contact nodes joined by conductors, feeders and paralleling
/// posts) that no substation feeds, as (track id, from chainage, to chainage) of their
/// contact line pieces. Used by `railflow check`.
pub fn unfed_sections(net: &Network) -> Vec<SectionPieces> {
    let Ok(sys) = SupplySystem::new(net, &[]) else {
        return Vec::new();
    };
    let n = sys.base.node_count;
    let mut comp = Components((0..n).collect());
    let mut rail = vec![false; n];
    for c in &sys.chains {
        for p in &c.points {
            rail[p.rail] = true;
        }
    }
    for b in &sys.base.branches {
        if !rail[b.from] && !rail[b.to] {
            comp.join(b.from, b.to);
        }
    }
    for c in &sys.chains {
        for w in c.points.windows(2) {
            comp.join(w[0].contact_high, w[1].contact_low);
        }
    }
    let fed: Vec<usize> = sys
        .substations
        .iter()
        .filter(|s| !s.feeders.is_empty())
        .map(|s| comp.find(s.busbar_node))
        .collect();
    let mut sections: Vec<(usize, SectionPieces)> = Vec::new();
    for (ti, c) in sys.chains.iter().enumerate() {
        for w in c.points.windows(2) {
            let r = comp.find(w[0].contact_high);
            if fed.contains(&r) {
                continue;
            }
            let piece = (net.tracks[ti].id.clone(), w[0].chainage_m, w[1].chainage_m);
            match sections.iter_mut().find(|(root, _)| *root == r) {
                Some((_, v)) => v.push(piece),
                None => sections.push((r, vec![piece])),
            }
        }
    }
    sections.into_iter().map(|(_, v)| v).collect()
}
