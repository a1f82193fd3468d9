//! Jobs that tie inputs, simulation and outputs together.

pub mod compare;
pub mod electrical;
pub mod run;
pub mod sweep;
pub mod train;
