//! Jobs that tie inputs, simulation and outputs together.

pub mod electrical;
pub mod run;
pub mod sweep;
pub mod train;
