//! Results of a power-flow solve.

use serde::Serialize;

use super::linear::LinearSolverKind;

/// Operating state of a substation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum SubstationState {
    /// Rectifying: current flows out of the substation.
    Conducting,
    /// Busbar at or above the no-load voltage (and below the inversion threshold).
    Blocked,
    /// Inverting below the power limit.
    Inverting,
    /// Inverting at `max_inversion_power_w`.
    AtLimit,
}

/// Operating state of an MVDC-fed DC/DC converter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ConverterState {
    /// Feeding the traction side on the droop line (output at or below the set point).
    Conducting,
    /// Taking power back from the traction side into the MVDC grid, on the droop line.
    Inverting,
    /// At `max_power_w`, in the direction given by the sign of `output_power_w`.
    AtLimit,
}

/// Result for one converter (same order as `Network::converters`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConverterResult {
    pub id: String,
    /// MVDC side voltage `V_in_pos - V_in_neg`.
    pub input_voltage_v: f64,
    /// Current drawn from the MVDC positive node (negative when returning power).
    pub input_current_a: f64,
    /// Power drawn from the MVDC grid, `input_voltage_v * input_current_a` (negative
    /// when returning power).
    pub input_power_w: f64,
    /// Traction side voltage `V_out_pos - V_out_neg`.
    pub output_voltage_v: f64,
    /// Current into the traction positive node (negative when taking power back).
    pub output_current_a: f64,
    /// Power delivered to the traction side (negative when taking power back).
    pub output_power_w: f64,
    /// Conversion loss `input_power_w - output_power_w` (>= 0).
    pub loss_w: f64,
    pub state: ConverterState,
}

/// Operating state of a train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum TrainState {
    /// Zero requested power.
    Idle,
    /// Motoring at the requested (possibly collapse-scaled) power.
    Motoring,
    /// Motoring with power reduced by undervoltage derating.
    Derated,
    /// Motoring request, but the voltage is at or below `traction_zero_v`.
    CutOff,
    /// Motoring at `max_traction_current_a`.
    CurrentLimited,
    /// Regenerating, all power fed into the line.
    Regenerating,
    /// Regenerating, part of the power burned on board.
    Curtailed,
    /// Regenerating, all power burned on board.
    FullyCurtailed,
}

/// Result for one substation (same order as `Network::substations`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubstationResult {
    pub id: String,
    /// Busbar voltage `V_pos - V_neg`.
    pub voltage_v: f64,
    /// Current out of the substation into the positive node (negative when inverting).
    pub current_a: f64,
    /// Power delivered into the network at the terminals, `voltage_v * current_a`.
    pub power_w: f64,
    /// Power drawn from the supply while rectifying, `E * I`.
    pub source_power_w: f64,
    /// `I^2 Rs`.
    pub internal_loss_w: f64,
    /// AC power returned to the supply while inverting.
    pub returned_power_w: f64,
    /// Inverter conversion loss, `(1 - efficiency)` times the DC power behind Rs.
    pub inversion_loss_w: f64,
    pub state: SubstationState,
}

/// Result for one train (same order as the input trains).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainResult {
    /// Pantograph voltage `V_pos - V_neg`.
    pub voltage_v: f64,
    /// Current drawn from the positive node (negative when feeding regenerated power in).
    pub current_a: f64,
    /// The request as given (not scaled).
    pub requested_power_w: f64,
    /// Power exchanged with the line, `voltage_v * current_a`: positive consumed,
    /// negative fed in.
    pub delivered_power_w: f64,
    /// Regenerated power not taken by the line, burned on board (>= 0).
    pub curtailed_power_w: f64,
    /// Traction power requested but not delivered: derating, current limit, collapse
    /// scaling (>= 0).
    pub unserved_power_w: f64,
    pub state: TrainState,
}

/// Power balance check: `supply_w` = rectifier source power (MVDC stations included) +
/// regenerated power fed in; `demand_w` = traction consumption + conductor, substation
/// internal, inversion, converter and leakage losses + power returned by inverters and
/// MVDC stations.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PowerBalance {
    pub supply_w: f64,
    pub demand_w: f64,
    /// Power of the remaining KCL residuals f, `sum_i V_i f_i` (at most the KCL
    /// tolerance times `sum_i |V_i|`). By Tellegen's theorem `demand - supply` equals it
    /// exactly when every term is booked and f is evaluated directly; with f from the
    /// step (`SolverParameters::implicit_residual`) the two differ by the solve's
    /// rounding (about 1e-10 of the step's power on the reference study).
    pub residual_power_w: f64,
    /// `|supply - demand + residual| / (max(supply, demand) + curtailed power)`, at
    /// least 1 W in the denominator (curtailed power counts so that a floating network,
    /// where nearly all regenerated power is burned on board, is measured against the
    /// gross power).
    pub relative_error: f64,
}

/// An accepted operating point of the network. `Default` is an empty solution, to be
/// filled by [`PowerFlowSolver::solve_into`](super::PowerFlowSolver::solve_into).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PowerFlowSolution {
    /// Voltage of every node against the reference node (reference = 0).
    pub node_voltages_v: Vec<f64>,
    /// Current of every branch, from `from` to `to`.
    pub branch_currents_a: Vec<f64>,
    pub substations: Vec<SubstationResult>,
    pub trains: Vec<TrainResult>,
    pub converters: Vec<ConverterResult>,
    pub conductor_loss_w: f64,
    /// Conversion losses of all converters.
    pub converter_loss_w: f64,
    pub substation_internal_loss_w: f64,
    pub inversion_loss_w: f64,
    pub returned_power_w: f64,
    /// Loss in the regularising leakage conductances (normally negligible).
    pub leakage_loss_w: f64,
    pub rectifier_source_power_w: f64,
    pub regen_delivered_w: f64,
    pub traction_consumed_w: f64,
    pub curtailed_power_w: f64,
    pub unserved_power_w: f64,
    /// Fraction of the motoring demands that was applied: 1 normally, less than 1 after
    /// a voltage collapse (the largest fraction found feasible by bisection).
    pub served_fraction: f64,
    /// True when the full demand had no operating point (or the solver found none) and
    /// the demands were scaled down.
    pub voltage_collapse: bool,
    /// Newton iterations of the accepted solve.
    pub iterations: usize,
    /// Newton iterations of all attempts (retries and bisection included).
    pub total_iterations: usize,
    /// Largest |KCL residual| over all nodes, reference included, as the iteration
    /// evaluated it (from the step after a factorisation in the same solve, see
    /// `SolverParameters::implicit_residual`: within about 2e-8 A of a direct
    /// evaluation on the reference study).
    pub max_kcl_residual_a: f64,
    pub balance: PowerBalance,
    /// Linear solver actually used.
    pub linear_solver: LinearSolverKind,
}
