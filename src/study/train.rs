//! `railflow train`: one train over a track profile from one stop to the next, with its
//! time series, summary and the seed paper's plots (figures 2, 8, 9 and 10).

use crate::dynamics::{
    CoastPolicy, RunError, RunResult, RunSpec, TrackLookup, TrainParams, kmh_to_ms, ms_to_kmh,
};
use crate::input::InputError;
use crate::model::{RollingStock, TrackProfile};
use crate::report::{self, Chart, ReportError, Series};
use serde::Serialize;
use std::path::{Path, PathBuf};

const J_PER_KWH: f64 = 3.6e6;

/// How the driver uses spare time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Coasting {
    Never,
    /// Coast from this chainage (m).
    FromChainage(f64),
    /// Coast to arrive within this running time (s).
    RunningTime(f64),
    /// Coast to arrive within the flat-out running time plus this supplement (%).
    SupplementPercent(f64),
}

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainJob {
    pub stock_path: PathBuf,
    pub track_path: PathBuf,
    /// Departure station; the first station of the track when `None`.
    pub from: Option<String>,
    /// Arrival station; the last station of the track when `None`.
    pub to: Option<String>,
    pub dt_s: f64,
    pub coasting: Coasting,
    /// Re-apply traction below this speed while coasting (km/h).
    pub remotor_below_kmh: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainJobError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("{file}: no station {name:?} on track {track:?} (it has: {known})")]
    UnknownStation {
        file: String,
        track: String,
        name: String,
        known: String,
    },
    #[error("{file}: track {track:?} needs at least two stations for a run")]
    TooFewStations { file: String, track: String },
    #[error("station {to:?} is not ahead of {from:?} in chainage order")]
    NotAhead { from: String, to: String },
    #[error("the run cannot be simulated: {0}")]
    Run(#[from] RunError),
    #[error(transparent)]
    Report(#[from] ReportError),
}

/// Figures of one run, units in the names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainSummary {
    pub rolling_stock: String,
    pub track: String,
    pub from_station: String,
    pub to_station: String,
    pub timestep_s: f64,
    pub running_time_s: f64,
    /// Flat-out (no coasting) running time, when coasting was asked for.
    pub flat_out_running_time_s: Option<f64>,
    pub coast_from_m: Option<f64>,
    pub distance_m: f64,
    pub stop_error_m: f64,
    pub top_speed_kmh: f64,
    pub traction_energy_wheel_kwh: f64,
    pub electric_brake_energy_wheel_kwh: f64,
    pub friction_brake_energy_wheel_kwh: f64,
    pub running_resistance_energy_kwh: f64,
    pub curve_resistance_energy_kwh: f64,
    pub gradient_energy_kwh: f64,
    /// Drawn from the line: motoring plus auxiliaries.
    pub pantograph_drawn_energy_kwh: f64,
    /// Fed back to the line: regeneration net of auxiliaries.
    pub pantograph_regenerated_energy_kwh: f64,
    pub energy_per_train_km_kwh: f64,
}

/// The outcome of a [`TrainJob`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    pub summary: TrainSummary,
    pub run: RunResult,
    /// The flat-out run, when coasting was asked for (the reference for the supplement).
    pub flat_out: Option<RunResult>,
}

fn station_chainage(
    profile: &TrackProfile,
    file: &Path,
    name: &Option<String>,
    fallback: usize,
) -> Result<(String, f64), TrainJobError> {
    let station = match name {
        Some(name) => profile
            .station(name)
            .ok_or_else(|| TrainJobError::UnknownStation {
                file: file.display().to_string(),
                track: profile.name.clone(),
                name: name.clone(),
                known: profile
                    .stations
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?,
        None => &profile.stations[fallback],
    };
    Ok((station.name.clone(), station.chainage_m))
}

/// Loads the files, runs the train and returns its results (writes nothing).
pub fn run_train(job: &TrainJob) -> Result<TrainReport, TrainJobError> {
    let stock = RollingStock::load(&job.stock_path)?;
    let profile = TrackProfile::load(&job.track_path)?;
    if profile.stations.len() < 2 {
        return Err(TrainJobError::TooFewStations {
            file: job.track_path.display().to_string(),
            track: profile.name.clone(),
        });
    }
    let (from, start_m) = station_chainage(&profile, &job.track_path, &job.from, 0)?;
    let last = profile.stations.len() - 1;
    let (to, stop_m) = station_chainage(&profile, &job.track_path, &job.to, last)?;
    if stop_m <= start_m {
        return Err(TrainJobError::NotAhead { from, to });
    }
    let params = TrainParams::from_stock(&stock);
    let track = TrackLookup::new(&profile);
    let mut spec = RunSpec::new(start_m, stop_m);
    spec.dt_s = job.dt_s;
    spec.remotor_below_ms = kmh_to_ms(job.remotor_below_kmh);
    let flat_out = match job.coasting {
        Coasting::Never => None,
        _ => Some(crate::dynamics::simulate_run(&params, &track, &spec)?),
    };
    spec.coast = match job.coasting {
        Coasting::Never => CoastPolicy::Never,
        Coasting::FromChainage(c) => CoastPolicy::FromChainage(c),
        Coasting::RunningTime(t) => CoastPolicy::MeetRunningTime(t),
        Coasting::SupplementPercent(pct) => {
            let flat = flat_out.as_ref().map_or(0.0, |r| r.running_time_s);
            CoastPolicy::MeetRunningTime(flat * (1.0 + pct / 100.0))
        }
    };
    let run = crate::dynamics::simulate_run(&params, &track, &spec)?;
    let e = &run.energy;
    let kwh = |j: f64| j / J_PER_KWH;
    let summary = TrainSummary {
        rolling_stock: stock.name.clone(),
        track: profile.name.clone(),
        from_station: from,
        to_station: to,
        timestep_s: job.dt_s,
        running_time_s: run.running_time_s,
        flat_out_running_time_s: flat_out.as_ref().map(|r| r.running_time_s),
        coast_from_m: run.coast_from_m,
        distance_m: run.distance_m,
        stop_error_m: run.stop_error_m,
        top_speed_kmh: ms_to_kmh(run.top_speed_ms),
        traction_energy_wheel_kwh: kwh(e.traction_wheel_j),
        electric_brake_energy_wheel_kwh: kwh(e.electric_brake_wheel_j),
        friction_brake_energy_wheel_kwh: kwh(e.friction_brake_wheel_j),
        running_resistance_energy_kwh: kwh(e.running_resistance_j),
        curve_resistance_energy_kwh: kwh(e.curve_resistance_j),
        gradient_energy_kwh: kwh(e.gradient_resistance_j),
        pantograph_drawn_energy_kwh: kwh(e.pantograph_drawn_j),
        pantograph_regenerated_energy_kwh: kwh(e.pantograph_returned_j),
        energy_per_train_km_kwh: kwh(e.pantograph_drawn_j - e.pantograph_returned_j)
            / (run.distance_m / 1e3),
    };
    Ok(TrainReport {
        summary,
        run,
        flat_out,
    })
}

/// One row of `trajectory.csv`.
#[derive(Debug, Serialize)]
struct TrajectoryRow {
    time_s: f64,
    chainage_m: f64,
    speed_kmh: f64,
    acceleration_m_s2: f64,
    mode: &'static str,
    tractive_force_kn: f64,
    electric_brake_force_kn: f64,
    friction_brake_force_kn: f64,
    running_resistance_kn: f64,
    curve_resistance_kn: f64,
    gradient_resistance_kn: f64,
    mechanical_power_kw: f64,
    electrical_power_kw: f64,
}

fn series(run: &RunResult, name: &str, y: impl Fn(&crate::dynamics::Sample) -> f64) -> Series {
    Series::line(name, run.samples.iter().map(|s| (s.time_s, y(s))).collect())
}

/// Writes `trajectory.csv`, `summary.json` and the plots into `dir`; returns the paths.
pub fn write_train_outputs(report: &TrainReport, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let run = &report.run;
    let kn = |n: f64| n / 1e3;
    let rows = run.samples.iter().map(|s| TrajectoryRow {
        time_s: s.time_s,
        chainage_m: s.pos_m,
        speed_kmh: ms_to_kmh(s.speed_ms),
        acceleration_m_s2: s.acceleration_ms2,
        mode: s.mode.as_str(),
        tractive_force_kn: kn(s.forces.traction_n),
        electric_brake_force_kn: kn(s.forces.electric_brake_n),
        friction_brake_force_kn: kn(s.forces.friction_brake_n),
        running_resistance_kn: kn(s.forces.running_resistance_n),
        curve_resistance_kn: kn(s.forces.curve_resistance_n),
        gradient_resistance_kn: kn(s.forces.gradient_resistance_n),
        mechanical_power_kw: s.mechanical_power_w / 1e3,
        electrical_power_kw: s.electrical_power_w / 1e3,
    });
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    report::write_csv_atomic(&out("trajectory.csv"), rows)?;
    report::write_json_atomic(&out("summary.json"), &report.summary)?;

    let title = |what: &str| format!("{what}: {}", report.summary.rolling_stock);
    let speed = |s: &crate::dynamics::Sample| ms_to_kmh(s.speed_ms);
    let mut speed_chart = Chart::new(title("Speed over time"), "time (s)", "speed (km/h)");
    if let Some(flat) = &report.flat_out {
        speed_chart = speed_chart.with_series(series(flat, "flat out", speed));
    }
    speed_chart = speed_chart.with_series(series(run, "as driven", speed));
    report::write_svg_atomic(&out("speed_time.svg"), &speed_chart)?;

    let traction = Chart::new(title("Tractive force"), "time (s)", "force (kN)")
        .with_series(series(run, "traction", |s| kn(s.forces.traction_n)));
    report::write_svg_atomic(&out("traction_force.svg"), &traction)?;

    let braking = Chart::new(title("Braking force"), "time (s)", "force (kN)")
        .with_series(series(run, "electric", |s| kn(s.forces.electric_brake_n)))
        .with_series(series(run, "friction", |s| kn(s.forces.friction_brake_n)));
    report::write_svg_atomic(&out("braking_force.svg"), &braking)?;

    let power = Chart::new(title("Power"), "time (s)", "power (kW)")
        .with_series(series(run, "at the pantograph", |s| {
            s.electrical_power_w / 1e3
        }))
        .with_series(series(run, "at the wheel", |s| s.mechanical_power_w / 1e3))
        .with_reference_line("0", 0.0);
    report::write_svg_atomic(&out("power.svg"), &power)?;
    Ok(written)
}

/// The summary as a compact text table for the terminal.
pub fn format_summary(s: &TrainSummary) -> String {
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("  {k:<28} {v}\n"));
    line("rolling stock", s.rolling_stock.clone());
    line(
        "run",
        format!("{} -> {} on {}", s.from_station, s.to_station, s.track),
    );
    let time = match s.flat_out_running_time_s {
        Some(flat) => format!(
            "{:.1} s (flat out {:.1} s, +{:.1} %)",
            s.running_time_s,
            flat,
            (s.running_time_s / flat - 1.0) * 100.0
        ),
        None => format!("{:.1} s", s.running_time_s),
    };
    line("running time", time);
    if let Some(c) = s.coast_from_m {
        line("coasting from", format!("{c:.1} m"));
    }
    line("distance", format!("{:.1} m", s.distance_m));
    // Below the printed precision the sign of a stop error means nothing.
    let stop_error_m = if s.stop_error_m.abs() < 5e-4 {
        0.0
    } else {
        s.stop_error_m
    };
    line("stop error", format!("{stop_error_m:.3} m"));
    line("top speed", format!("{:.1} km/h", s.top_speed_kmh));
    line(
        "traction energy",
        format!(
            "{:.2} kWh at the wheel, {:.2} kWh drawn at the pantograph",
            s.traction_energy_wheel_kwh, s.pantograph_drawn_energy_kwh
        ),
    );
    line(
        "braking energy (wheel)",
        format!(
            "{:.2} kWh electric, {:.2} kWh friction",
            s.electric_brake_energy_wheel_kwh, s.friction_brake_energy_wheel_kwh
        ),
    );
    line(
        "regenerated",
        format!(
            "{:.2} kWh fed back to the line",
            s.pantograph_regenerated_energy_kwh
        ),
    );
    line(
        "net energy per train-km",
        format!("{:.2} kWh/km", s.energy_per_train_km_kwh),
    );
    out
}
