//! railflow: a simulator of DC electric railways.
//!
//! Data flows one way: inputs ([`model`]) -> single-train motion ([`dynamics`]) ->
//! traction power network ([`powerflow`]) -> outputs ([`report`]). The `railflow` binary is
//! a thin command-line layer over this library.

// `!(x > y)` is how validation rejects NaN along with out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod dynamics;
pub mod input;
pub mod metrics;
pub mod model;
pub mod powerflow;
pub mod report;
pub mod sim;
pub mod study;
pub mod supply;
pub mod traffic;

#[cfg(test)]
mod test_rng;
