//! Metrics over simulation results: pure functions and accumulators over time series,
//! independent of the simulator (issue 5).
//!
//! - [`Series`]: a uniformly sampled series; whole-run statistics, trailing-window maxima
//!   of the mean and RMS (O(n) per window through compensated prefix sums), signed
//!   integrals and duration curves.
//! - [`PowerSummary`], [`CurrentSummary`], [`power_duration_curve`],
//!   [`current_duration_curve`]: substation / feeder loading in report units.
//! - [`DutyClass`] (class VI by default), [`SubstationRating`], [`assess_rating`]: the worst
//!   windows against the rating, level by level, with utilisation and verdict.
//! - [`SupplyVoltageLimits`], [`VoltageCompliance`]: EN 50163 limits and the time outside
//!   them for a pantograph or busbar voltage series.
//! - [`MeanUsefulVoltage`]: EN 50388 mean useful voltage per train and per zone.
//! - [`VoltageEnvelope`]: min / max voltage per chainage bin of each track.
//!
//! Conventions: SI inside (W, A, V, s); report types (those deriving `Serialize`) carry
//! engineer units in their field names (`energy_kwh`, `peak_power_kw`, `rms_current_a`).
//! Inputs are checked and bad ones give a [`MetricsError`], never a panic.

mod duty;
mod envelope;
mod series;
mod substation;
mod sum;
mod useful_voltage;
mod voltage;

pub use duty::{
    CurrentCheck, DutyClass, Governing, LevelAssessment, LoadLevel, PowerCheck, RatedQuantity,
    RatingAssessment, SubstationRating, assess_rating, validate_duty_classes, windows_for_classes,
};
pub use envelope::{EnvelopeRow, VoltageEnvelope};
pub use series::{
    DurationPoint, Extremes, MAX_MAGNITUDE, RunStats, Series, SignedIntegral, WindowMax,
};
pub use substation::{
    CurrentDurationPoint, CurrentSummary, CurrentWindow, J_PER_KWH, PowerDurationPoint,
    PowerSummary, PowerWindow, current_duration_curve, power_duration_curve,
};
pub use useful_voltage::{MeanUsefulVoltage, TrainUsefulVoltage, ZoneUsefulVoltage};
pub use voltage::{NON_PERMANENT_LIMIT_S, SupplyVoltageLimits, VoltageCompliance};

use crate::input::Problem;

/// Default trailing windows (s): 1 s, 1 min, 5 min, 15 min, 30 min, 1 h, 2 h (issue 5).
pub const DEFAULT_WINDOWS_S: [f64; 7] = [1.0, 60.0, 300.0, 900.0, 1800.0, 3600.0, 7200.0];

/// Errors of the metrics functions: inputs they cannot give a defined result for.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("time step must be finite and > 0 s (and the run shorter than 1e100 s), found {dt_s}")]
    InvalidTimeStep { dt_s: f64 },
    #[error("start time must be finite (magnitude <= 1e100 s), found {start_s}")]
    InvalidStart { start_s: f64 },
    #[error("series has no samples")]
    EmptySeries,
    #[error("sample {index} must be finite with magnitude <= 1e100, found {value}")]
    InvalidSample { index: usize, value: f64 },
    #[error("window {index} must be finite and > 0 s, found {duration_s}")]
    InvalidWindow { index: usize, duration_s: f64 },
    #[error("a duration curve needs at least 2 points, asked for {points}")]
    InvalidPointCount { points: usize },
    #[error("invalid {what}: {}", problems.join("; "))]
    InvalidInput {
        what: &'static str,
        problems: Vec<String>,
    },
    #[error("the rating has a {quantity} value but no {quantity} summary was given")]
    MissingSummary { quantity: &'static str },
    #[error("no trailing window of {duration_s} s was computed (see windows_for_classes)")]
    MissingWindow { duration_s: f64 },
    #[error("no trailing windows were computed, the continuous level cannot be assessed")]
    NoWindows,
    #[error("{what} must be finite (and in range), found {value}")]
    InvalidValue { what: &'static str, value: f64 },
}

impl MetricsError {
    /// [`MetricsError::InvalidInput`] from validation problems.
    pub(crate) fn invalid(what: &'static str, problems: &[Problem]) -> Self {
        MetricsError::InvalidInput {
            what,
            problems: problems
                .iter()
                .map(|p| format!("{}: {}", p.path, p.message))
                .collect(),
        }
    }
}
