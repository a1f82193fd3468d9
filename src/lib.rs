//! railflow: a simulator of DC electric railways.
//!
//! Data flows one way: inputs ([`model`]) -> single-train motion ([`dynamics`]) ->
//! traction power network ([`powerflow`]) -> outputs ([`report`]). The `railflow` binary is
//! a thin command-line layer over this library.

pub mod dynamics;
pub mod input;
pub mod model;
pub mod powerflow;
pub mod report;
