//! Substation and feeder loading for reports: energy, peak and mean power, RMS current,
//! trailing-window maxima and load-duration curves, in engineer units (kW, kWh, A).

use serde::Serialize;

use super::{MetricsError, Series};

/// Joules per kilowatt-hour.
pub const J_PER_KWH: f64 = 3.6e6;

/// Loading by power, from a power series in W (positive = delivered to the line,
/// negative = returned, e.g. through an inverting substation).
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PowerSummary {
    /// Run duration (s).
    pub duration_s: f64,
    /// `integral max(P, 0) dt` (kWh).
    pub energy_delivered_kwh: f64,
    /// `integral max(-P, 0) dt` (kWh), a non-negative number.
    pub energy_returned_kwh: f64,
    /// Delivered minus returned (kWh).
    pub net_energy_kwh: f64,
    /// Largest power (kW) and the start of its step (s).
    pub peak_power_kw: f64,
    pub peak_power_at_s: f64,
    /// Smallest (most negative when returning) power (kW) and the start of its step (s).
    pub min_power_kw: f64,
    pub min_power_at_s: f64,
    /// Mean over the run (kW), signed.
    pub mean_power_kw: f64,
    /// Worst trailing mean power per window.
    pub windows: Vec<PowerWindow>,
}

/// The worst trailing window of mean power for one window duration.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PowerWindow {
    pub duration_s: f64,
    pub effective_duration_s: f64,
    pub window_longer_than_run: bool,
    pub max_mean_power_kw: f64,
    /// When that window ends (s).
    pub max_mean_power_end_s: f64,
}

/// Loading by current, from a current series in A.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct CurrentSummary {
    pub duration_s: f64,
    /// Largest current (A) and the start of its step (s).
    pub peak_current_a: f64,
    pub peak_current_at_s: f64,
    /// Smallest (most negative) current (A) and the start of its step (s).
    pub min_current_a: f64,
    pub min_current_at_s: f64,
    pub mean_current_a: f64,
    /// `sqrt((1/T) integral I^2 dt)` over the run (A).
    pub rms_current_a: f64,
    /// Worst trailing RMS (and mean) current per window.
    pub windows: Vec<CurrentWindow>,
}

/// The worst trailing windows of RMS and mean current for one window duration.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct CurrentWindow {
    pub duration_s: f64,
    pub effective_duration_s: f64,
    pub window_longer_than_run: bool,
    pub max_rms_current_a: f64,
    pub max_rms_current_end_s: f64,
    pub max_mean_current_a: f64,
    pub max_mean_current_end_s: f64,
}

/// One point of a power load-duration curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PowerDurationPoint {
    /// Fraction of the run (0..=1) for which the load is at least `power_kw`.
    pub time_fraction: f64,
    pub time_s: f64,
    pub power_kw: f64,
}

/// One point of a current load-duration curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurrentDurationPoint {
    pub time_fraction: f64,
    pub time_s: f64,
    pub current_a: f64,
}

impl PowerSummary {
    /// Summary of the power series `power_w` (W) with the worst trailing mean power for
    /// each duration in `windows_s` (see [`Series::window_maxima`]).
    pub fn from_series(power_w: &Series, windows_s: &[f64]) -> Result<Self, MetricsError> {
        let (st, windows) = power_w.stats_and_window_maxima(windows_s)?;
        let e = power_w.signed_integral();
        let windows = windows
            .into_iter()
            .map(|w| PowerWindow {
                duration_s: w.duration_s,
                effective_duration_s: w.effective_duration_s,
                window_longer_than_run: w.window_longer_than_run,
                max_mean_power_kw: w.max_mean / 1e3,
                max_mean_power_end_s: w.max_mean_end_s,
            })
            .collect();
        Ok(PowerSummary {
            duration_s: st.duration_s,
            energy_delivered_kwh: e.positive / J_PER_KWH,
            energy_returned_kwh: e.negative / J_PER_KWH,
            net_energy_kwh: (e.positive - e.negative) / J_PER_KWH,
            peak_power_kw: st.max / 1e3,
            peak_power_at_s: st.max_at_s,
            min_power_kw: st.min / 1e3,
            min_power_at_s: st.min_at_s,
            mean_power_kw: st.mean / 1e3,
            windows,
        })
    }

    /// The window of `duration_s` (matched to within 1e-9 relative), if computed.
    pub fn window(&self, duration_s: f64) -> Option<&PowerWindow> {
        self.windows
            .iter()
            .find(|w| same_duration(w.duration_s, duration_s))
    }
}

impl CurrentSummary {
    /// Summary of the current series `current_a` (A) with the worst trailing RMS and mean
    /// current for each duration in `windows_s` (see [`Series::window_maxima`]).
    pub fn from_series(current_a: &Series, windows_s: &[f64]) -> Result<Self, MetricsError> {
        let (st, windows) = current_a.stats_and_window_maxima(windows_s)?;
        let windows = windows
            .into_iter()
            .map(|w| CurrentWindow {
                duration_s: w.duration_s,
                effective_duration_s: w.effective_duration_s,
                window_longer_than_run: w.window_longer_than_run,
                max_rms_current_a: w.max_rms,
                max_rms_current_end_s: w.max_rms_end_s,
                max_mean_current_a: w.max_mean,
                max_mean_current_end_s: w.max_mean_end_s,
            })
            .collect();
        Ok(CurrentSummary {
            duration_s: st.duration_s,
            peak_current_a: st.max,
            peak_current_at_s: st.max_at_s,
            min_current_a: st.min,
            min_current_at_s: st.min_at_s,
            mean_current_a: st.mean,
            rms_current_a: st.rms,
            windows,
        })
    }

    /// The window of `duration_s` (matched to within 1e-9 relative), if computed.
    pub fn window(&self, duration_s: f64) -> Option<&CurrentWindow> {
        self.windows
            .iter()
            .find(|w| same_duration(w.duration_s, duration_s))
    }
}

/// Window durations equal to within 1e-9 relative.
pub(crate) fn same_duration(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Load-duration curve of a power series (W) at `points` fractions of the run, in kW
/// (see [`Series::duration_curve`]).
pub fn power_duration_curve(
    power_w: &Series,
    points: usize,
) -> Result<Vec<PowerDurationPoint>, MetricsError> {
    Ok(power_w
        .duration_curve(points)?
        .into_iter()
        .map(|p| PowerDurationPoint {
            time_fraction: p.time_fraction,
            time_s: p.time_s,
            power_kw: p.value / 1e3,
        })
        .collect())
}

/// Load-duration curve of a current series (A) at `points` fractions of the run.
pub fn current_duration_curve(
    current_a: &Series,
    points: usize,
) -> Result<Vec<CurrentDurationPoint>, MetricsError> {
    Ok(current_a
        .duration_curve(points)?
        .into_iter()
        .map(|p| CurrentDurationPoint {
            time_fraction: p.time_fraction,
            time_s: p.time_s,
            current_a: p.value,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 s steps: 2 MW, 4 MW, -1 MW, 0 -> delivered (2 + 4) MW x 10 s = 60 MJ
    /// = 16.667 kWh, returned 10 MJ = 2.778 kWh, mean 1.25 MW; worst 20 s mean 3 MW
    /// ending at 20 s; a 1 h window is the whole run.
    #[test]
    fn power_summary_by_hand() {
        let p = [2e6, 4e6, -1e6, 0.0];
        let s = Series::new(0.0, 10.0, &p).unwrap();
        let sum = PowerSummary::from_series(&s, &[20.0, 3600.0]).unwrap();
        assert!((sum.energy_delivered_kwh - 60e6 / 3.6e6).abs() < 1e-12);
        assert!((sum.energy_returned_kwh - 10e6 / 3.6e6).abs() < 1e-12);
        assert!((sum.net_energy_kwh - 50e6 / 3.6e6).abs() < 1e-12);
        assert_eq!((sum.peak_power_kw, sum.peak_power_at_s), (4000.0, 10.0));
        assert_eq!((sum.min_power_kw, sum.min_power_at_s), (-1000.0, 20.0));
        assert_eq!(sum.mean_power_kw, 1250.0);
        assert_eq!(sum.duration_s, 40.0);
        let w = sum.window(20.0).unwrap();
        assert_eq!(
            (w.max_mean_power_kw, w.max_mean_power_end_s),
            (3000.0, 20.0)
        );
        let w = sum.window(3600.0).unwrap();
        assert!(w.window_longer_than_run);
        assert_eq!(w.max_mean_power_kw, 1250.0);
        assert!(sum.window(60.0).is_none());
    }

    /// Current 0, 300, 400, 0 A at 1 s: RMS sqrt((9e4 + 16e4) / 4) = 250 A;
    /// 2 s window RMS sqrt((9e4 + 16e4) / 2) = 353.55 A ending at 3 s.
    #[test]
    fn current_summary_by_hand() {
        let s = Series::new(0.0, 1.0, &[0.0, 300.0, 400.0, 0.0]).unwrap();
        let c = CurrentSummary::from_series(&s, &[2.0]).unwrap();
        assert_eq!(c.rms_current_a, 250.0);
        assert_eq!(c.mean_current_a, 175.0);
        assert_eq!((c.peak_current_a, c.peak_current_at_s), (400.0, 2.0));
        let w = c.window(2.0).unwrap();
        assert!((w.max_rms_current_a - 125_000f64.sqrt()).abs() < 1e-12);
        assert_eq!(w.max_rms_current_end_s, 3.0);
        assert_eq!(
            (w.max_mean_current_a, w.max_mean_current_end_s),
            (350.0, 3.0)
        );
    }

    #[test]
    fn duration_curves_in_report_units() {
        let s = Series::new(0.0, 1.0, &[1e6, 3e6]).unwrap();
        let c = power_duration_curve(&s, 3).unwrap();
        let kw: Vec<f64> = c.iter().map(|p| p.power_kw).collect();
        assert_eq!(kw, [3000.0, 1000.0, 1000.0]);
        assert_eq!(c[1].time_s, 1.0);
        let c = current_duration_curve(&s, 2).unwrap();
        assert_eq!((c[0].current_a, c[1].current_a), (3e6, 1e6));
        assert!(power_duration_curve(&s, 0).is_err());
    }

    #[test]
    fn serialized_names_carry_units() {
        let s = Series::new(0.0, 1.0, &[1e6]).unwrap();
        let sum = PowerSummary::from_series(&s, &[1.0]).unwrap();
        let v = serde_json::to_value(&sum).unwrap();
        assert_eq!(v["energy_delivered_kwh"], serde_json::json!(1e6 / 3.6e6));
        assert_eq!(
            v["windows"][0]["max_mean_power_kw"],
            serde_json::json!(1000.0)
        );
        let c = CurrentSummary::from_series(&s, &[1.0]).unwrap();
        let v = serde_json::to_value(&c).unwrap();
        assert_eq!(v["rms_current_a"], serde_json::json!(1e6));
    }
}
