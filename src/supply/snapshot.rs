//! `railflow snapshot NETWORK TRAINS.json`: one power flow with trains at given
//! positions and requested powers, for worst-case studies and for testing the solver
//! from outside.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{SourceRef, SupplyError, SupplySystem, TrainAt, train_limits};
use crate::input::{Problems, Validate};
use crate::model::{LineLimits, Network};
use crate::powerflow::{
    ConverterState, PowerFlowError, PowerFlowSolution, PowerFlowSolver, SolverParameters,
    SubstationState, TrainState,
};

/// A snapshot file: trains at positions with requested powers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SnapshotFile {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Ids of electrical elements out of service (substations, feeders, ties, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outages: Vec<String>,
    /// Line-voltage limits of every train; missing members take EN 50163 defaults for
    /// the network's nominal voltage.
    #[serde(default, skip_serializing_if = "LineLimits::is_default")]
    pub line_limits: LineLimits,
    pub trains: Vec<SnapshotTrain>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SnapshotTrain {
    pub id: String,
    pub track: String,
    /// Pantograph chainage on the track (m).
    pub chainage_m: f64,
    /// Requested electrical power (kW): positive motoring, negative regenerating.
    pub power_kw: f64,
}

impl Validate for SnapshotFile {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.validate_field("line_limits", &self.line_limits);
        crate::model::unique_ids(p, "trains", self.trains.iter().map(|t| t.id.as_str()));
        p.field("trains", |p| {
            for (i, t) in self.trains.iter().enumerate() {
                p.index(i, |p| {
                    p.finite("chainage_m", t.chainage_m);
                    p.finite("power_kw", t.power_kw);
                });
            }
        });
    }
}

impl SnapshotFile {
    /// Checks the trains' tracks, chainages and the outages against `net`.
    pub fn validate_against(&self, net: &Network, p: &mut Problems) {
        match &net.electrical {
            None => p.message("trains", "the network file has no electrical data"),
            Some(el) => {
                let ids: Vec<&str> = el.element_ids().collect();
                p.field("outages", |p| {
                    p.unknown_ids(
                        &self.outages,
                        &ids,
                        "must be the id of an electrical element of the network",
                    )
                });
            }
        }
        p.field("trains", |p| {
            for (i, t) in self.trains.iter().enumerate() {
                p.index(i, |p| {
                    crate::model::check_on_track(net, p, &t.track, t.chainage_m)
                });
            }
        });
    }
}

/// One substation in a snapshot report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotSubstation {
    pub id: String,
    pub kind: &'static str,
    /// conducting, blocked, inverting, at_limit or out_of_service.
    pub state: &'static str,
    pub voltage_v: f64,
    /// Current out of the busbar into the feeders (negative when taking power back).
    pub current_a: f64,
    /// Power delivered at the busbar (negative when taking power back).
    pub power_kw: f64,
    pub loss_kw: f64,
    /// Power returned to the AC grid (reversible) or the MVDC grid (converter).
    pub returned_kw: f64,
    pub feeder_currents_a: Vec<(String, f64)>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotTrainResult {
    pub id: String,
    pub track: String,
    pub chainage_m: f64,
    pub state: &'static str,
    pub voltage_v: f64,
    pub current_a: f64,
    pub requested_kw: f64,
    pub delivered_kw: f64,
    /// Regenerated power burned on board.
    pub curtailed_kw: f64,
    /// Traction power requested but not delivered.
    pub unserved_kw: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotNode {
    pub node: usize,
    pub what: String,
    pub voltage_v: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotLosses {
    pub conductor_kw: f64,
    pub substation_internal_kw: f64,
    pub inversion_kw: f64,
    pub converter_kw: f64,
    pub leakage_kw: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnapshotReport {
    pub network: String,
    pub snapshot: String,
    pub outages: Vec<String>,
    pub voltage_collapse: bool,
    pub served_fraction: f64,
    pub iterations: usize,
    pub max_kcl_residual_a: f64,
    pub balance_relative_error: f64,
    pub substations: Vec<SnapshotSubstation>,
    pub mvdc_stations: Vec<SnapshotSubstation>,
    pub trains: Vec<SnapshotTrainResult>,
    pub losses: SnapshotLosses,
    pub nodes: Vec<SnapshotNode>,
}

#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    #[error(transparent)]
    Supply(#[from] SupplyError),
    #[error("power flow: {0}")]
    PowerFlow(#[from] PowerFlowError),
}

fn substation_state(s: SubstationState) -> &'static str {
    match s {
        SubstationState::Conducting => "conducting",
        SubstationState::Blocked => "blocked",
        SubstationState::Inverting => "inverting",
        SubstationState::AtLimit => "at_limit",
    }
}

fn converter_state(s: ConverterState) -> &'static str {
    match s {
        ConverterState::Conducting => "conducting",
        ConverterState::Inverting => "inverting",
        ConverterState::AtLimit => "at_limit",
    }
}

/// snake_case name of a train state.
pub fn train_state(s: TrainState) -> &'static str {
    match s {
        TrainState::Idle => "idle",
        TrainState::Motoring => "motoring",
        TrainState::Derated => "derated",
        TrainState::CutOff => "cut_off",
        TrainState::CurrentLimited => "current_limited",
        TrainState::Regenerating => "regenerating",
        TrainState::Curtailed => "curtailed",
        TrainState::FullyCurtailed => "fully_curtailed",
    }
}

/// Loads a network and a snapshot file, checking the snapshot against the network.
pub fn load_snapshot(
    network: &std::path::Path,
    snapshot: &std::path::Path,
) -> Result<(Network, SnapshotFile), crate::input::InputError> {
    let net: Network = crate::input::load_file(network)?;
    let snap = crate::input::load_file_checked(snapshot, |s: &SnapshotFile, p| {
        s.validate_against(&net, p)
    })?;
    Ok((net, snap))
}

/// Solves one snapshot of `net` (validated, with electrical data).
pub fn run_snapshot(net: &Network, snap: &SnapshotFile) -> Result<SnapshotReport, SnapshotError> {
    let mut sys = SupplySystem::new(net, &snap.outages)?;
    let limits = train_limits(&snap.line_limits, sys.nominal_voltage_v);
    let trains: Vec<TrainAt> = snap
        .trains
        .iter()
        .map(|t| {
            let track = net
                .tracks
                .iter()
                .position(|x| x.id == t.track)
                .ok_or_else(|| SupplyError::UnknownTrack(t.track.clone()))?;
            Ok(TrainAt {
                track,
                chainage_m: t.chainage_m,
                requested_power_w: t.power_kw * 1e3,
                limits,
            })
        })
        .collect::<Result<_, SupplyError>>()?;
    let mut step = sys.workspace();
    sys.assemble(&trains, &mut step)?;
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let sol = solver.solve(&step.net, &step.injections, None)?;
    Ok(report(net, snap, &sys, &sol))
}

fn report(
    net: &Network,
    snap: &SnapshotFile,
    sys: &SupplySystem,
    sol: &PowerFlowSolution,
) -> SnapshotReport {
    let kw = |w: f64| w / 1e3;
    let el = net.electrical.as_ref().expect("a supply system has data");
    let substations = sys
        .substations
        .iter()
        .zip(&el.substations)
        .map(|(s, spec)| {
            let kind = match spec.supply {
                crate::model::SupplySpec::Diode { .. } => "diode",
                crate::model::SupplySpec::Reversible { .. } => "reversible",
                crate::model::SupplySpec::MvdcConverter { .. } => "mvdc_converter",
            };
            let feeder_currents_a = s
                .feeders
                .iter()
                .map(|(id, b)| (id.clone(), sol.branch_currents_a[*b]))
                .collect();
            let v = sol.node_voltages_v[s.busbar_node] - sol.node_voltages_v[s.return_node];
            let mut out = SnapshotSubstation {
                id: s.id.clone(),
                kind,
                state: "out_of_service",
                voltage_v: v,
                current_a: 0.0,
                power_kw: 0.0,
                loss_kw: 0.0,
                returned_kw: 0.0,
                feeder_currents_a,
            };
            if s.out_of_service {
                return out;
            }
            match s.source {
                SourceRef::Substation(i) => {
                    let r = &sol.substations[i];
                    out.state = substation_state(r.state);
                    out.voltage_v = r.voltage_v;
                    out.current_a = r.current_a;
                    out.power_kw = kw(r.power_w);
                    out.loss_kw = kw(r.internal_loss_w + r.inversion_loss_w);
                    out.returned_kw = kw(r.returned_power_w);
                }
                SourceRef::Converter(i) => {
                    let r = &sol.converters[i];
                    out.state = converter_state(r.state);
                    out.voltage_v = r.output_voltage_v;
                    out.current_a = r.output_current_a;
                    out.power_kw = kw(r.output_power_w);
                    out.loss_kw = kw(r.loss_w);
                    out.returned_kw = kw((-r.input_power_w).max(0.0));
                }
            }
            out
        })
        .collect();
    let traction: Vec<usize> = sys
        .substations
        .iter()
        .filter_map(|s| match s.source {
            SourceRef::Substation(i) if !s.out_of_service => Some(i),
            _ => None,
        })
        .collect();
    let mvdc_stations = sol
        .substations
        .iter()
        .enumerate()
        .filter(|(i, _)| !traction.contains(i))
        .map(|(_, r)| SnapshotSubstation {
            id: r.id.clone(),
            kind: "mvdc_station",
            state: substation_state(r.state),
            voltage_v: r.voltage_v,
            current_a: r.current_a,
            power_kw: kw(r.power_w),
            loss_kw: kw(r.internal_loss_w),
            returned_kw: kw(r.returned_power_w),
            feeder_currents_a: Vec::new(),
        })
        .collect();
    let trains = snap
        .trains
        .iter()
        .zip(&sol.trains)
        .map(|(t, r)| SnapshotTrainResult {
            id: t.id.clone(),
            track: t.track.clone(),
            chainage_m: t.chainage_m,
            state: train_state(r.state),
            voltage_v: r.voltage_v,
            current_a: r.current_a,
            requested_kw: kw(r.requested_power_w),
            delivered_kw: kw(r.delivered_power_w),
            curtailed_kw: kw(r.curtailed_power_w),
            unserved_kw: kw(r.unserved_power_w),
        })
        .collect();
    let nodes = sys
        .node_labels
        .iter()
        .enumerate()
        .map(|(i, what)| SnapshotNode {
            node: i,
            what: what.clone(),
            voltage_v: sol.node_voltages_v[i],
        })
        .chain(snap.trains.iter().enumerate().flat_map(|(k, t)| {
            let base = sys.base_node_count() + 2 * k;
            [
                SnapshotNode {
                    node: base,
                    what: format!("train {} pantograph", t.id),
                    voltage_v: sol.node_voltages_v[base],
                },
                SnapshotNode {
                    node: base + 1,
                    what: format!("train {} wheels (rail)", t.id),
                    voltage_v: sol.node_voltages_v[base + 1],
                },
            ]
        }))
        .collect();
    SnapshotReport {
        network: net.name.clone(),
        snapshot: snap.name.clone(),
        outages: snap.outages.clone(),
        voltage_collapse: sol.voltage_collapse,
        served_fraction: sol.served_fraction,
        iterations: sol.iterations,
        max_kcl_residual_a: sol.max_kcl_residual_a,
        balance_relative_error: sol.balance.relative_error,
        substations,
        mvdc_stations,
        trains,
        losses: SnapshotLosses {
            conductor_kw: kw(sol.conductor_loss_w),
            substation_internal_kw: kw(sol.substation_internal_loss_w),
            inversion_kw: kw(sol.inversion_loss_w),
            converter_kw: kw(sol.converter_loss_w),
            leakage_kw: kw(sol.leakage_loss_w),
        },
        nodes,
    }
}

impl SnapshotReport {
    /// A plain-text table for the terminal.
    pub fn table(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "snapshot {:?} on {:?}", self.snapshot, self.network);
        if !self.outages.is_empty() {
            let _ = writeln!(s, "out of service: {}", self.outages.join(", "));
        }
        if self.voltage_collapse {
            let _ = writeln!(
                s,
                "VOLTAGE COLLAPSE: only {:.1} % of the traction demand can be served",
                100.0 * self.served_fraction
            );
        }
        let _ = writeln!(
            s,
            "\n{:<12} {:<15} {:<15} {:>9} {:>9} {:>10}",
            "substation", "kind", "state", "U (V)", "I (A)", "P (kW)"
        );
        for x in self.substations.iter().chain(&self.mvdc_stations) {
            let _ = writeln!(
                s,
                "{:<12} {:<15} {:<15} {:>9.1} {:>9.1} {:>10.1}",
                x.id, x.kind, x.state, x.voltage_v, x.current_a, x.power_kw
            );
        }
        let _ = writeln!(
            s,
            "\n{:<10} {:<8} {:>10} {:<16} {:>8} {:>8} {:>10} {:>10} {:>10}",
            "train", "track", "km", "state", "U (V)", "I (A)", "req (kW)", "got (kW)", "burnt (kW)"
        );
        for t in &self.trains {
            let _ = writeln!(
                s,
                "{:<10} {:<8} {:>10.3} {:<16} {:>8.1} {:>8.1} {:>10.1} {:>10.1} {:>10.1}",
                t.id,
                t.track,
                t.chainage_m / 1e3,
                t.state,
                t.voltage_v,
                t.current_a,
                t.requested_kw,
                t.delivered_kw,
                t.curtailed_kw
            );
        }
        let l = &self.losses;
        let _ = writeln!(
            s,
            "\nlosses: conductors {:.1} kW, substations {:.1} kW, inverters {:.1} kW, converters {:.1} kW",
            l.conductor_kw, l.substation_internal_kw, l.inversion_kw, l.converter_kw
        );
        let _ = writeln!(
            s,
            "solver: {} iterations, max KCL residual {:.2e} A, balance error {:.1e}",
            self.iterations, self.max_kcl_residual_a, self.balance_relative_error
        );
        s
    }
}
