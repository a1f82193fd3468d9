//! Traction power flow: an abstract DC network of resistive branches, substations
//! (diode or reversible) and trains (voltage-dependent constant-power loads and
//! sources), solved by Newton-Raphson on the nodal current equations. An MVDC grid
//! (cables, bidirectional AC/DC stations) is part of the same network, coupled to the
//! traction sections by DC/DC converters ([`Converter`]).
//!
//! Physics: domain.md section 3; solver safeguards: section 3b; voltage limits:
//! section 4 (EN 50163). Entry points: [`PowerFlowSolver::solve_into`] (reusable
//! workspaces and output, warm start: no allocation per step in a simulation loop),
//! [`PowerFlowSolver::solve`] (returns a new solution) and [`solve`] (one shot).
//!
//! Linear algebra: by default a structure-exploiting sparse LU
//! ([`LinearSolverKind::Structured`], `structured.rs`) whose elimination order is
//! computed in O(nodes) from the chains and junctions of the network and whose
//! factorisation costs O(nodes); the dense and faer sparse LUs with partial pivoting
//! (`linear.rs`) stay selectable and are its fallback. Benchmarks:
//! `benches/powerflow.rs`, results in `results/bench/`.

mod device;
mod linear;
mod network;
mod solution;
mod solver;
mod structured;

#[cfg(test)]
mod tests;

pub use linear::LinearSolverKind;
pub use network::{
    Branch, Converter, Network, Substation, SubstationKind, TrainElectricalLimits, TrainInjection,
};
pub use solution::{
    ConverterResult, ConverterState, PowerBalance, PowerFlowSolution, SubstationResult,
    SubstationState, TrainResult, TrainState,
};
pub use solver::{PowerFlowSolver, SolverParameters, StructuredShape, solve};

/// Errors of the power-flow solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PowerFlowError {
    #[error("{what}: node {node} out of range (network has {node_count} nodes)")]
    BadNodeIndex {
        what: String,
        node: usize,
        node_count: usize,
    },
    #[error("{what}: {reason}")]
    InvalidParameter { what: String, reason: String },
    #[error("warm start has {got} voltages, the network has {expected} nodes")]
    WarmStartLength { expected: usize, got: usize },
    #[error("singular network equations")]
    SingularSystem,
    #[error(
        "no convergence after {iterations} iterations (max KCL residual {max_kcl_residual_a} A), also with zero traction demand"
    )]
    NoConvergence {
        iterations: usize,
        max_kcl_residual_a: f64,
    },
    #[error(
        "power balance does not close: supply {supply_w} W, demand {demand_w} W (relative error {relative_error})"
    )]
    BalanceMismatch {
        supply_w: f64,
        demand_w: f64,
        relative_error: f64,
    },
}
