//! Input types of the traction power flow: an abstract resistive network with
//! substations, and the trains attached to it. SI units throughout.

use serde::{Deserialize, Serialize};

use super::PowerFlowError;
use crate::metrics::SupplyVoltageLimits;

/// A resistive conductor (contact line, feeder, rail, bond) between two nodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    pub from: usize,
    pub to: usize,
    pub resistance_ohm: f64,
}

/// Electrical behaviour of a traction substation (domain.md section 3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SubstationKind {
    /// Diode rectifier: a no-load voltage E behind Rs; current flows only out of the
    /// substation into the positive node, it blocks when the busbar exceeds E.
    Diode {
        no_load_v: f64,
        internal_resistance_ohm: f64,
    },
    /// Rectifier plus inverter. Below `no_load_v` it rectifies like the diode; between
    /// `no_load_v` and `inversion_threshold_v` it is idle; above the threshold it takes
    /// current back through the same internal resistance, as a source of
    /// `inversion_threshold_v` behind `internal_resistance_ohm`. The AC power returned,
    /// `inversion_efficiency` times the DC power behind the resistance, is limited to
    /// `max_inversion_power_w` (there the inverter is a constant-power sink).
    Reversible {
        no_load_v: f64,
        internal_resistance_ohm: f64,
        inversion_threshold_v: f64,
        max_inversion_power_w: f64,
        inversion_efficiency: f64,
    },
    /// A source E behind R without a diode, conducting in both directions:
    /// `I_out = (E - u) / R`, negative (power taken back) above E. Models an AC/DC
    /// station feeding an MVDC grid (e.g. a voltage-source converter).
    Bidirectional {
        no_load_v: f64,
        internal_resistance_ohm: f64,
    },
}

impl SubstationKind {
    /// No-load (rectifier) voltage E.
    pub fn no_load_v(&self) -> f64 {
        match *self {
            SubstationKind::Diode { no_load_v, .. }
            | SubstationKind::Reversible { no_load_v, .. }
            | SubstationKind::Bidirectional { no_load_v, .. } => no_load_v,
        }
    }

    /// Internal resistance Rs.
    pub fn internal_resistance_ohm(&self) -> f64 {
        match *self {
            SubstationKind::Diode {
                internal_resistance_ohm,
                ..
            }
            | SubstationKind::Reversible {
                internal_resistance_ohm,
                ..
            }
            | SubstationKind::Bidirectional {
                internal_resistance_ohm,
                ..
            } => internal_resistance_ohm,
        }
    }
}

/// A substation connected between a positive node (busbar) and a negative (return) node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Substation {
    pub id: String,
    pub pos_node: usize,
    pub neg_node: usize,
    pub kind: SubstationKind,
}

/// DC/DC converter fed from an MVDC grid: a two-port between an input (MVDC) side and
/// an output (traction) side, bidirectional.
///
/// Output side: a voltage source with droop, `u_out = set_point_v - droop_ohm * I_out`
/// (`I_out` into the output positive node, negative when taking regenerated power
/// back), with the terminal power `|u_out * I_out|` limited to `max_power_w` in both
/// directions; at the limit it is a constant-power source (feeding) or sink
/// (returning). The droop is a control law, not a loss.
/// Input side: a constant-power device drawing `P_out / efficiency` from the MVDC grid
/// while feeding and returning `-P_out * efficiency` while taking power back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Converter {
    pub id: String,
    /// MVDC side positive node.
    pub input_pos_node: usize,
    /// MVDC side negative node.
    pub input_neg_node: usize,
    /// Traction side positive node (busbar).
    pub output_pos_node: usize,
    /// Traction side negative (return) node.
    pub output_neg_node: usize,
    /// Output voltage at zero current.
    pub set_point_v: f64,
    /// Droop: output voltage drop per ampere (> 0).
    pub droop_ohm: f64,
    /// Limit on the output terminal power in both directions (may be infinite).
    pub max_power_w: f64,
    /// Conversion efficiency in (0, 1], the same in both directions.
    pub efficiency: f64,
}

/// Voltage-dependent limits of a train's traction equipment.
///
/// Traction power falls linearly from full at `traction_full_v` to zero at
/// `traction_zero_v` (an undervoltage cut-off, EN 50163 Umin1-like). Setting both to 0
/// disables the derating: the train is then a pure constant-power load, and a load too
/// large for the network causes voltage collapse (domain.md section 3).
/// Regenerated power falls linearly from full at `regen_curtail_start_v` to zero at
/// `regen_curtail_end_v`; the curtailed rest is burned in the on-board resistors.
/// Setting both to `f64::INFINITY` disables curtailment. `max_traction_current_a`
/// limits the current drawn while motoring (`f64::INFINITY`: no limit); it does not
/// apply to regeneration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainElectricalLimits {
    pub traction_full_v: f64,
    pub traction_zero_v: f64,
    pub max_traction_current_a: f64,
    pub regen_curtail_start_v: f64,
    pub regen_curtail_end_v: f64,
}

impl TrainElectricalLimits {
    /// Defaults from the nominal line voltage, EN 50163 table (domain.md section 4).
    ///
    /// Choices (not from a standard; stated here so they can be changed in one place):
    /// - traction zero at Umin1 (the lowest non-permanent voltage; below it the train
    ///   must not draw traction power);
    /// - traction full from halfway between Umin1 and nominal upwards (1250 V at 1500 V);
    /// - regeneration curtailed linearly from Umax1 (highest permanent voltage) to zero at
    ///   Umax2 (highest non-permanent voltage);
    /// - no traction current limit (set `max_traction_current_a` per vehicle).
    ///
    /// For the tabled nominals (600, 750, 1500, 3000 V) the table values are used; any
    /// other nominal scales the 1500 V row.
    pub fn for_nominal(nominal_v: f64) -> Self {
        // EN 50163 / IEC 60850 Table 1, one table for the whole crate.
        let (umin1, umax1, umax2) = match SupplyVoltageLimits::for_nominal(nominal_v) {
            Some(l) => (l.umin1_v, l.umax1_v, l.umax2_v),
            None => {
                let l = SupplyVoltageLimits::for_nominal(1500.0).expect("1500 V is tabled");
                let k = nominal_v / 1500.0;
                (l.umin1_v * k, l.umax1_v * k, l.umax2_v * k)
            }
        };
        Self {
            traction_full_v: 0.5 * (umin1 + nominal_v),
            traction_zero_v: umin1,
            max_traction_current_a: f64::INFINITY,
            regen_curtail_start_v: umax1,
            regen_curtail_end_v: umax2,
        }
    }

    /// A pure constant-power train: no derating, no current limit, no curtailment.
    pub fn constant_power() -> Self {
        Self {
            traction_full_v: 0.0,
            traction_zero_v: 0.0,
            max_traction_current_a: f64::INFINITY,
            regen_curtail_start_v: f64::INFINITY,
            regen_curtail_end_v: f64::INFINITY,
        }
    }

    /// Same limits with a traction current limit.
    pub fn with_max_traction_current_a(mut self, max_a: f64) -> Self {
        self.max_traction_current_a = max_a;
        self
    }

    /// True when traction derating is active (`traction_full_v > 0`).
    pub fn has_traction_derating(&self) -> bool {
        self.traction_full_v > 0.0
    }

    /// True when regeneration is curtailed at high voltage.
    pub fn has_regen_curtailment(&self) -> bool {
        self.regen_curtail_start_v.is_finite()
    }
}

/// A train seen by the network: a voltage-dependent power load or source between two
/// nodes (pantograph and wheels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainInjection {
    pub pos_node: usize,
    pub neg_node: usize,
    /// Requested power at the pantograph: positive motoring, negative regenerating.
    pub requested_power_w: f64,
    pub limits: TrainElectricalLimits,
}

/// The electrical network: nodes `0..node_count`, one of which is the reference
/// (return / earth) node whose voltage is fixed at 0 V.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Network {
    pub node_count: usize,
    pub reference_node: usize,
    pub branches: Vec<Branch>,
    pub substations: Vec<Substation>,
    /// MVDC-fed DC/DC converters (their MVDC grid is part of this network: more nodes,
    /// cables as branches, AC/DC stations as `SubstationKind::Bidirectional`).
    #[serde(default)]
    pub converters: Vec<Converter>,
}

impl Network {
    /// An empty network of `node_count` nodes.
    pub fn new(node_count: usize, reference_node: usize) -> Self {
        Self {
            node_count,
            reference_node,
            branches: Vec::new(),
            substations: Vec::new(),
            converters: Vec::new(),
        }
    }

    /// Adds a node (e.g. of an MVDC grid); returns its index.
    pub fn add_node(&mut self) -> usize {
        self.node_count += 1;
        self.node_count - 1
    }

    /// Adds a cable of `length_km` at `ohm_per_km` (an ordinary branch); returns its
    /// index.
    pub fn add_cable(&mut self, from: usize, to: usize, length_km: f64, ohm_per_km: f64) -> usize {
        self.add_branch(from, to, length_km * ohm_per_km)
    }

    /// Adds an AC/DC station feeding an MVDC grid: a bidirectional source of
    /// `no_load_v` behind `internal_resistance_ohm`; returns its substation index.
    pub fn add_mvdc_station(
        &mut self,
        id: impl Into<String>,
        pos_node: usize,
        neg_node: usize,
        no_load_v: f64,
        internal_resistance_ohm: f64,
    ) -> usize {
        self.add_substation(
            id,
            pos_node,
            neg_node,
            SubstationKind::Bidirectional {
                no_load_v,
                internal_resistance_ohm,
            },
        )
    }

    /// Adds an MVDC-fed DC/DC converter; returns its index.
    pub fn add_converter(&mut self, converter: Converter) -> usize {
        self.converters.push(converter);
        self.converters.len() - 1
    }

    /// Adds a conductor; returns its index.
    pub fn add_branch(&mut self, from: usize, to: usize, resistance_ohm: f64) -> usize {
        self.branches.push(Branch {
            from,
            to,
            resistance_ohm,
        });
        self.branches.len() - 1
    }

    /// Adds a substation; returns its index.
    pub fn add_substation(
        &mut self,
        id: impl Into<String>,
        pos_node: usize,
        neg_node: usize,
        kind: SubstationKind,
    ) -> usize {
        self.substations.push(Substation {
            id: id.into(),
            pos_node,
            neg_node,
            kind,
        });
        self.substations.len() - 1
    }

    /// Checks indices and parameter ranges of the network and the trains.
    pub fn validate(&self, trains: &[TrainInjection]) -> Result<(), PowerFlowError> {
        let n = self.node_count;
        // `what` names the element; built only on error (validation runs every step).
        let node = |what: &dyn Fn() -> String, idx: usize| -> Result<(), PowerFlowError> {
            if idx < n {
                Ok(())
            } else {
                Err(PowerFlowError::BadNodeIndex {
                    what: what(),
                    node: idx,
                    node_count: n,
                })
            }
        };
        let invalid = |what: String, reason: &str| PowerFlowError::InvalidParameter {
            what,
            reason: reason.to_string(),
        };
        node(&|| "reference node".into(), self.reference_node)?;
        // Fast paths (this runs every step): one branch-free pass over the branches and
        // one over the trains; the detailed checks below, which name the first
        // offending element, run only when something is wrong.
        let branches_ok = branches_ok(&self.branches, n);
        let trains_ok = trains_ok(trains, n);
        for (k, b) in self.branches.iter().enumerate().filter(|_| !branches_ok) {
            node(&|| format!("branch {k} from"), b.from)?;
            node(&|| format!("branch {k} to"), b.to)?;
            if !(b.resistance_ohm.is_finite() && b.resistance_ohm > 0.0) {
                return Err(invalid(
                    format!("branch {k}"),
                    "resistance must be finite and > 0",
                ));
            }
        }
        for s in &self.substations {
            let what = || format!("substation {}", s.id);
            node(&what, s.pos_node)?;
            node(&what, s.neg_node)?;
            if s.pos_node == s.neg_node {
                return Err(invalid(what(), "pos_node equals neg_node"));
            }
            let e = s.kind.no_load_v();
            let rs = s.kind.internal_resistance_ohm();
            if !(e.is_finite() && e > 0.0) {
                return Err(invalid(what(), "no_load_v must be finite and > 0"));
            }
            if !(rs.is_finite() && rs > 0.0) {
                return Err(invalid(
                    what(),
                    "internal_resistance_ohm must be finite and > 0",
                ));
            }
            if let SubstationKind::Reversible {
                inversion_threshold_v: uth,
                max_inversion_power_w: pmax,
                inversion_efficiency: eta,
                ..
            } = s.kind
            {
                if !(uth.is_finite() && uth >= e) {
                    return Err(invalid(
                        what(),
                        "inversion_threshold_v must be finite and >= no_load_v",
                    ));
                }
                if !(eta > 0.0 && eta <= 1.0) {
                    return Err(invalid(what(), "inversion_efficiency must be in (0, 1]"));
                }
                if !(pmax > 0.0) {
                    return Err(invalid(
                        what(),
                        "max_inversion_power_w must be > 0 (may be infinite)",
                    ));
                }
                // The constant-power branch needs a real root at the switch point:
                // Rs * P_dc < U_th^2 (see device.rs).
                if pmax.is_finite() && rs * (pmax / eta) >= uth * uth {
                    return Err(invalid(
                        what(),
                        "Rs * max_inversion_power_w / efficiency must be < threshold^2",
                    ));
                }
            }
        }
        for c in &self.converters {
            let what = || format!("converter {}", c.id);
            for idx in [
                c.input_pos_node,
                c.input_neg_node,
                c.output_pos_node,
                c.output_neg_node,
            ] {
                node(&what, idx)?;
            }
            if c.input_pos_node == c.input_neg_node || c.output_pos_node == c.output_neg_node {
                return Err(invalid(what(), "pos node equals neg node on a side"));
            }
            let (vs, rd, pmax, eta) = (c.set_point_v, c.droop_ohm, c.max_power_w, c.efficiency);
            if !(vs.is_finite() && vs > 0.0) {
                return Err(invalid(what(), "set_point_v must be finite and > 0"));
            }
            if !(rd.is_finite() && rd > 0.0) {
                return Err(invalid(what(), "droop_ohm must be finite and > 0"));
            }
            if !(eta > 0.0 && eta <= 1.0) {
                return Err(invalid(what(), "efficiency must be in (0, 1]"));
            }
            // The feeding limit must lie on the droop line: u (V_set - u) / R_d = P_max
            // needs a real root, 4 R_d P_max < V_set^2 (see device.rs).
            if !(pmax > 0.0) || (pmax.is_finite() && 4.0 * rd * pmax >= vs * vs) {
                return Err(invalid(
                    what(),
                    "need max_power_w > 0 and 4 droop_ohm max_power_w < set_point_v^2",
                ));
            }
        }
        for (k, t) in trains.iter().enumerate().filter(|_| !trains_ok) {
            let what = || format!("train {k}");
            node(&what, t.pos_node)?;
            node(&what, t.neg_node)?;
            if t.pos_node == t.neg_node && t.requested_power_w != 0.0 {
                return Err(invalid(what(), "pos_node equals neg_node"));
            }
            if !t.requested_power_w.is_finite() {
                return Err(invalid(what(), "requested_power_w must be finite"));
            }
            let l = &t.limits;
            let derating_ok = (l.traction_zero_v == 0.0 && l.traction_full_v == 0.0)
                || (l.traction_zero_v.is_finite()
                    && l.traction_zero_v >= 0.0
                    && l.traction_full_v.is_finite()
                    && l.traction_full_v > l.traction_zero_v);
            if !derating_ok {
                return Err(invalid(
                    what(),
                    "need 0 <= traction_zero_v < traction_full_v (or both 0: no derating)",
                ));
            }
            if !(l.max_traction_current_a > 0.0) {
                return Err(invalid(
                    what(),
                    "max_traction_current_a must be > 0 (may be infinite)",
                ));
            }
            let curtail_ok = (l.regen_curtail_start_v == f64::INFINITY
                && l.regen_curtail_end_v == f64::INFINITY)
                || (l.regen_curtail_start_v.is_finite()
                    && l.regen_curtail_start_v > 0.0
                    && l.regen_curtail_end_v.is_finite()
                    && l.regen_curtail_end_v > l.regen_curtail_start_v);
            if !curtail_ok {
                return Err(invalid(
                    what(),
                    "need 0 < regen_curtail_start_v < regen_curtail_end_v (or both infinite)",
                ));
            }
        }
        Ok(())
    }
}

/// Every branch joins nodes below `n` through a finite resistance > 0: two running
/// maxima, no conditional jumps. A positive finite f64 has its bits in
/// `1..=f64::MAX.to_bits()`, so `bits - 1` (wrapping: +0.0 becomes `u64::MAX`) is below
/// `f64::MAX.to_bits()` exactly for those; -0.0, negatives, infinities and NaNs land
/// above.
fn branches_ok(branches: &[Branch], n: usize) -> bool {
    let (max_node, max_r) = branches.iter().fold((0usize, 0u64), |(m, r), b| {
        (
            m.max(b.from).max(b.to),
            r.max(b.resistance_ohm.to_bits().wrapping_sub(1)),
        )
    });
    branches.is_empty() || (max_node < n && max_r < f64::MAX.to_bits())
}

/// The conditions of [`Network::validate`] on every train. The limits are checked once
/// per run of trains with bit-identical limits (in a simulation the trains of one stock
/// share theirs, 60 of the 84 instructions per train), the rest per train, without
/// branches.
fn trains_ok(trains: &[TrainInjection], n: usize) -> bool {
    // Limits equal to the last train's were checked with it (if they failed, so has
    // the fold).
    let mut last: Option<&TrainElectricalLimits> = None;
    trains.iter().fold(true, |ok, t| {
        let limits_ok = last.is_some_and(|l| same_bits(l, &t.limits)) || limits_ok(&t.limits);
        last = Some(&t.limits);
        ok & limits_ok & injection_ok(t, n)
    })
}

/// Bit-for-bit equality, without branches (an array `==` calls `memcmp`).
fn same_bits(a: &TrainElectricalLimits, b: &TrainElectricalLimits) -> bool {
    let x = |p: f64, q: f64| p.to_bits() ^ q.to_bits();
    (x(a.traction_full_v, b.traction_full_v)
        | x(a.traction_zero_v, b.traction_zero_v)
        | x(a.max_traction_current_a, b.max_traction_current_a)
        | x(a.regen_curtail_start_v, b.regen_curtail_start_v)
        | x(a.regen_curtail_end_v, b.regen_curtail_end_v))
        == 0
}

/// The nodes and demand of one train (see [`Network::validate`]).
fn injection_ok(t: &TrainInjection, n: usize) -> bool {
    (t.pos_node < n)
        & (t.neg_node < n)
        & ((t.pos_node != t.neg_node) | (t.requested_power_w == 0.0))
        & t.requested_power_w.is_finite()
}

/// The conditions of [`Network::validate`] on one train's limits, without branches.
fn limits_ok(l: &TrainElectricalLimits) -> bool {
    let derating_ok = ((l.traction_zero_v == 0.0) & (l.traction_full_v == 0.0))
        | (l.traction_zero_v.is_finite()
            & (l.traction_zero_v >= 0.0)
            & l.traction_full_v.is_finite()
            & (l.traction_full_v > l.traction_zero_v));
    let curtail_ok = ((l.regen_curtail_start_v == f64::INFINITY)
        & (l.regen_curtail_end_v == f64::INFINITY))
        | (l.regen_curtail_start_v.is_finite()
            & (l.regen_curtail_start_v > 0.0)
            & l.regen_curtail_end_v.is_finite()
            & (l.regen_curtail_end_v > l.regen_curtail_start_v));
    derating_ok & (l.max_traction_current_a > 0.0) & curtail_ok
}
