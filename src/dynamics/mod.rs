//! One train's motion: resistance and effort laws (seed paper §2), the driver's strategy,
//! and the event-driven integrator.

mod motion;
mod params;
mod run;
mod track;

pub use motion::{DrivingPlan, EnergyTotals, Forces, Mode, TrainMotion, braking_distance_m};
pub use params::*;
pub use run::*;
pub use track::TrackLookup;
