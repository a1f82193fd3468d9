//! Metrics over simulation results: pure functions and accumulators over time series,
//! independent of the simulator (issue 5).
//!
//! - [`Series`]: a uniformly sampled series; whole-run statistics, trailing-window maxima
//!   of the mean and RMS (O(n) per window through compensated prefix sums), signed
//!   integrals and duration curves.
//!
//! Conventions: SI inside (W, A, V, s); report types (those deriving `Serialize`) carry
//! engineer units in their field names (`energy_kwh`, `peak_power_kw`, `rms_current_a`).
//! Inputs are checked and bad ones give a [`MetricsError`], never a panic.

mod series;
mod sum;

pub use series::{DurationPoint, MAX_MAGNITUDE, RunStats, Series, SignedIntegral, WindowMax};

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
}
