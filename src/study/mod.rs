//! Jobs that tie inputs, simulation and outputs together.

pub mod train;
