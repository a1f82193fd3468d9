//! `railflow run STUDY`: a timetable over a network with all its trains, and the
//! punctuality, conflict and train-graph outputs.

use crate::input::InputError;
use crate::model::{SeparationRule, Study};
use crate::report::{self, Chart, ReportError, Series};
use crate::sim::ElectricalSupply;
use crate::study::electrical::{ElectricalSummary, summarise_supply};
use crate::supply::{SupplyError, SupplySystem};
use crate::traffic::graph::{LoadedStudy, NetworkGraph, RouteError};
use crate::traffic::legs::LegPlanCache;
use crate::traffic::sim::PowerSupply;
use crate::traffic::sim::{
    InjectedDelay, Separation, TrafficError, TrafficResult, TrafficSettings, TrajectorySample,
    simulate_traffic_with_cache,
};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const J_PER_KWH: f64 = 3.6e6;
/// A service is punctual when it reaches its terminus less than this late (s).
pub const PUNCTUALITY_THRESHOLD_S: f64 = 60.0;

#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("network: {0}")]
    Network(#[from] RouteError),
    #[error(transparent)]
    Traffic(#[from] TrafficError),
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("power supply: {0}")]
    Supply(#[from] SupplyError),
    #[error("metrics: {0}")]
    Metrics(#[from] crate::metrics::MetricsError),
}

/// The headline figures of a study run; units in the names.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct StudySummary {
    pub study: String,
    pub window_start_s: f64,
    pub window_end_s: f64,
    pub step_s: f64,
    pub services_scheduled: usize,
    pub services_run: usize,
    pub services_completed: usize,
    pub train_sets_needed: usize,
    /// Share of completed services less than 60 s late at their terminus.
    pub punctual_share: f64,
    pub mean_terminal_delay_s: f64,
    pub max_terminal_delay_s: f64,
    pub conflicts: usize,
    pub total_held_time_s: f64,
    pub train_km: f64,
    pub traction_energy_wheel_kwh: f64,
    pub pantograph_drawn_energy_kwh: f64,
    pub pantograph_regenerated_energy_kwh: f64,
    /// Substations, voltages and energy flows, when the power supply was solved.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub electrical: Option<ElectricalSummary>,
}

pub struct StudyRun {
    pub study: LoadedStudy,
    pub result: TrafficResult,
    pub summary: StudySummary,
    pub timings: Timings,
    /// The power supply and everything it booked (when solved).
    pub supply: Option<ElectricalSupply>,
}

/// Wall-clock time of each phase of a run (s).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Timings {
    pub load_s: f64,
    /// Route preparation and the time loop of all trains (power flow included).
    pub traffic_s: f64,
    /// Of `traffic_s`: network assembly and power-flow solves.
    pub power_flow_s: f64,
    pub metrics_s: f64,
}

/// The JSON Schema of `summary.json` (an output, documented like the inputs).
pub fn summary_schema_json() -> String {
    let schema = schemars::schema_for!(StudySummary);
    let mut text = serde_json::to_string_pretty(&schema).expect("schemas serialize");
    text.push('\n');
    text
}

/// The simulation settings a study file asks for.
pub fn traffic_settings(study: &Study) -> TrafficSettings {
    TrafficSettings {
        start_s: study.start.seconds(),
        end_s: study.end.seconds(),
        step_s: study.step_s,
        separation: match study.separation {
            SeparationRule::MovingBlock { margin_m } => Separation::MovingBlock { margin_m },
            SeparationRule::FixedBlock {
                block_length_m,
                aspects,
            } => Separation::FixedBlock {
                block_length_m,
                aspects,
            },
        },
        trajectory_interval_s: study.outputs.trajectory_interval_s,
        delays: study
            .delays
            .iter()
            .map(|d| InjectedDelay {
                service: d.service.clone(),
                station: d.station.clone(),
                extra_dwell_s: d.extra_dwell_s,
            })
            .collect(),
        ..TrafficSettings::default()
    }
}

/// Loads and runs the study at `path`; `progress(step, steps)` is called every step.
pub fn run_study(path: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<StudyRun, StudyError> {
    let clock = std::time::Instant::now();
    let study = LoadedStudy::load(path)?;
    let mut run = run_loaded_study(study, progress)?;
    run.timings.load_s =
        clock.elapsed().as_secs_f64() - run.timings.traffic_s - run.timings.metrics_s;
    Ok(run)
}

/// Runs a study already loaded (and possibly changed, e.g. by a sweep): traffic with
/// the power supply when the network has electrical data and the study asks for it.
pub fn run_loaded_study(
    study: LoadedStudy,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<StudyRun, StudyError> {
    run_loaded_study_with_cache(study, progress, None)
}

/// [`run_loaded_study`] sharing leg plans through `leg_plans` (see
/// [`simulate_traffic_with_cache`]).
pub fn run_loaded_study_with_cache(
    study: LoadedStudy,
    progress: &mut dyn FnMut(u64, u64),
    leg_plans: Option<&LegPlanCache>,
) -> Result<StudyRun, StudyError> {
    let clock = std::time::Instant::now();
    let graph = NetworkGraph::new(&study.network)?;
    let load_s = clock.elapsed().as_secs_f64();
    let stock = study.train_params();
    let settings = traffic_settings(&study.study);
    let mut supply = match (&study.network.electrical, study.study.power_flow) {
        (Some(_), true) => {
            let system = SupplySystem::new(&study.network, &study.study.outages)?;
            let services = study.timetable.services();
            let every = settings
                .trajectory_interval_s
                .map(|i| ((i / settings.step_s).round() as u64).max(1));
            let traced: Vec<usize> = services
                .iter()
                .enumerate()
                .filter(|(_, s)| study.study.outputs.plot_services.contains(&s.id))
                .map(|(k, _)| k)
                .collect();
            Some(
                ElectricalSupply::new(system, &stock, services.len())
                    .keep_train_samples(every)
                    .trace_services(&traced),
            )
        }
        _ => None,
    };
    let result = simulate_traffic_with_cache(
        &graph,
        &study.timetable,
        &stock,
        &settings,
        supply.as_mut().map(|s| s as &mut dyn PowerSupply),
        progress,
        leg_plans,
    )?;
    let traffic_s = clock.elapsed().as_secs_f64() - load_s;
    let mut summary = summarise(&study.study, &settings, &result);
    summary.electrical = supply
        .as_ref()
        .map(|s| summarise_supply(s, &study.network, &result))
        .transpose()?;
    let metrics_s = clock.elapsed().as_secs_f64() - load_s - traffic_s;
    Ok(StudyRun {
        study,
        result,
        summary,
        timings: Timings {
            load_s,
            traffic_s,
            power_flow_s: supply.as_ref().map_or(0.0, |s| s.solve_time_s),
            metrics_s,
        },
        supply,
    })
}

fn summarise(study: &Study, settings: &TrafficSettings, r: &TrafficResult) -> StudySummary {
    let run: Vec<_> = r
        .services
        .iter()
        .filter(|s| s.stops[0].departure_s.is_some())
        .collect();
    let completed: Vec<_> = run.iter().filter(|s| s.completed).collect();
    let delays: Vec<f64> = completed
        .iter()
        .filter_map(|s| s.final_delay_s())
        .map(|d| d.max(0.0))
        .collect();
    let n = delays.len().max(1) as f64;
    let energy = |f: fn(&crate::dynamics::EnergyTotals) -> f64| {
        r.services.iter().map(|s| f(&s.energy)).sum::<f64>() / J_PER_KWH
    };
    StudySummary {
        study: study.name.clone(),
        window_start_s: settings.start_s,
        window_end_s: settings.end_s,
        step_s: settings.step_s,
        services_scheduled: r.services.len(),
        services_run: run.len(),
        services_completed: completed.len(),
        train_sets_needed: r.train_sets_needed,
        punctual_share: delays
            .iter()
            .filter(|d| **d < PUNCTUALITY_THRESHOLD_S)
            .count() as f64
            / n,
        mean_terminal_delay_s: delays.iter().sum::<f64>() / n,
        max_terminal_delay_s: delays.iter().copied().fold(0.0, f64::max),
        conflicts: r.conflicts.len(),
        total_held_time_s: r.conflicts.iter().fold(0.0, |sum, c| sum + c.duration_s()),
        train_km: r.services.iter().map(|s| s.distance_m).sum::<f64>() / 1e3,
        traction_energy_wheel_kwh: energy(|e| e.traction_wheel_j),
        pantograph_drawn_energy_kwh: energy(|e| e.pantograph_drawn_j),
        pantograph_regenerated_energy_kwh: energy(|e| e.pantograph_returned_j),
        electrical: None,
    }
}

/// `HH:MM:SS` of seconds after midnight (hours may pass 24).
pub fn clock(t_s: f64) -> String {
    Clock(t_s).to_string()
}

/// [`clock`] as a value, written into a CSV cell without an allocation (`clock_field`).
#[derive(Debug, Clone, Copy)]
struct Clock(f64);

impl Clock {
    /// `HH:MM:SS` as [`Display`](std::fmt::Display) writes it, without the formatting
    /// machinery (a cell of every trajectory row), for times from 0 up to 100 h.
    fn hms(&self) -> Option<[u8; 8]> {
        let t = self.0.round() as i64;
        if !(0..100 * 3600).contains(&t) {
            return None;
        }
        let two = |x: i64| [b'0' + (x / 10) as u8, b'0' + (x % 10) as u8];
        let ([h1, h2], [m1, m2], [s1, s2]) = (two(t / 3600), two(t / 60 % 60), two(t % 60));
        Some([h1, h2, b':', m1, m2, b':', s1, s2])
    }
}

impl std::fmt::Display for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = self.0.round() as i64;
        write!(f, "{:02}:{:02}:{:02}", t / 3600, t / 60 % 60, t % 60)
    }
}

/// For the serde writer the tests compare `clock_field` with.
#[cfg(test)]
impl Serialize for Clock {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use std::io::Write;
        // Three `i64` fields and two colons: at most 3 * 20 + 2 bytes.
        let mut buf = [0u8; 64];
        let mut cursor = std::io::Cursor::new(&mut buf[..]);
        let len = write!(cursor, "{self}").map(|()| cursor.position() as usize);
        // Digits, signs and colons: always UTF-8, and always fits.
        match len.ok().and_then(|n| std::str::from_utf8(&buf[..n]).ok()) {
            Some(text) => serializer.serialize_str(text),
            None => serializer.collect_str(self),
        }
    }
}

/// A row of `services.csv`, written by [`report::write_records_atomic`] (the serde
/// derive only checks, in the tests, that both give the same bytes).
#[cfg_attr(test, derive(Serialize))]
struct ServiceStopRow<'a> {
    service: &'a str,
    pattern: &'a str,
    train_set: usize,
    station: &'a str,
    scheduled_arrival: Option<Clock>,
    arrival: Option<Clock>,
    arrival_delay_s: Option<f64>,
    scheduled_departure: Option<Clock>,
    departure: Option<Clock>,
    departure_delay_s: Option<f64>,
    stop_error_m: Option<f64>,
}

impl report::CsvRecord for ServiceStopRow<'_> {
    const HEADER: &'static [&'static str] = &[
        "service",
        "pattern",
        "train_set",
        "station",
        "scheduled_arrival",
        "arrival",
        "arrival_delay_s",
        "scheduled_departure",
        "departure",
        "departure_delay_s",
        "stop_error_m",
    ];

    fn write_fields(&self, f: &mut report::Fields<'_>) {
        f.str(self.service);
        f.str(self.pattern);
        f.u64(self.train_set as u64);
        f.str(self.station);
        clock_field(f, self.scheduled_arrival);
        clock_field(f, self.arrival);
        f.opt_f64(self.arrival_delay_s);
        clock_field(f, self.scheduled_departure);
        clock_field(f, self.departure);
        f.opt_f64(self.departure_delay_s);
        f.opt_f64(self.stop_error_m);
    }
}

/// A [`Clock`] cell (empty for `None`).
fn clock_field(f: &mut report::Fields<'_>, c: Option<Clock>) {
    let Some(c) = c else {
        return f.empty();
    };
    match c.hms() {
        Some(hms) => f.str(std::str::from_utf8(&hms).unwrap_or_default()),
        None => f.display(c),
    }
}

#[derive(Serialize)]
struct ConflictRow<'a> {
    service: &'a str,
    blocked_by: &'a str,
    start: String,
    end: String,
    duration_s: f64,
    track: &'a str,
    chainage_m: f64,
}

/// A row of `trajectory.csv`, written by [`report::write_records_atomic`] (the serde
/// derive only checks, in the tests, that both give the same bytes).
#[cfg_attr(test, derive(Serialize))]
struct TrajectoryRow<'a> {
    time: Clock,
    time_s: f64,
    service: &'a str,
    track: &'a str,
    chainage_m: f64,
    speed_kmh: f64,
    mode: &'a str,
    electrical_power_kw: f64,
}

impl report::CsvRecord for TrajectoryRow<'_> {
    const HEADER: &'static [&'static str] = &[
        "time",
        "time_s",
        "service",
        "track",
        "chainage_m",
        "speed_kmh",
        "mode",
        "electrical_power_kw",
    ];

    fn write_fields(&self, f: &mut report::Fields<'_>) {
        clock_field(f, Some(self.time));
        f.f64(self.time_s);
        f.str(self.service);
        f.str(self.track);
        f.f64(self.chainage_m);
        f.f64(self.speed_kmh);
        f.str(self.mode);
        f.f64(self.electrical_power_kw);
    }
}

/// Writes `summary.json`, `services.csv`, `conflicts.csv`, `trajectory.csv` (when the
/// study asks for one) and `train_graph.svg` into `dir`; returns the paths.
pub fn write_study_outputs(run: &StudyRun, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    // The traffic and the electrical outputs go to different files: written on two
    // threads, listed (and a failure reported) in the same order as one after the other.
    let (traffic, electrical) = rayon::join(
        || write_traffic_outputs(run, dir),
        || match (&run.supply, &run.summary.electrical) {
            (Some(supply), Some(summary)) => crate::study::electrical::write_electrical_outputs(
                supply,
                summary,
                &run.result,
                &run.study.network,
                run.study.study.outputs.supply_interval_s,
                &run.study.study.outputs.plot_services,
                dir,
            ),
            _ => Ok(Vec::new()),
        },
    );
    let mut written = traffic?;
    written.extend(electrical?);
    Ok(written)
}

/// `summary.json` and the traffic outputs (services, conflicts, trajectory, train graph).
fn write_traffic_outputs(run: &StudyRun, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let r = &run.result;
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    report::write_json_atomic(&out("summary.json"), &run.summary)?;
    let rows = r.services.iter().flat_map(|s| {
        s.stops.iter().map(move |st| ServiceStopRow {
            service: &s.id,
            pattern: &s.pattern,
            train_set: s.train_set,
            station: &st.station,
            scheduled_arrival: st.scheduled_arrival_s.map(Clock),
            arrival: st.arrival_s.map(Clock),
            arrival_delay_s: st.arrival_delay_s(),
            scheduled_departure: st.scheduled_departure_s.map(Clock),
            departure: st.departure_s.map(Clock),
            departure_delay_s: st.departure_delay_s(),
            stop_error_m: st.stop_error_m,
        })
    });
    report::write_records_atomic(&out("services.csv"), rows)?;
    let conflicts = r.conflicts.iter().map(|c| ConflictRow {
        service: &c.service,
        blocked_by: &c.blocked_by,
        start: clock(c.start_s),
        end: clock(c.end_s),
        duration_s: c.duration_s(),
        track: &c.track,
        chainage_m: c.chainage_m,
    });
    report::write_csv_atomic(&out("conflicts.csv"), conflicts)?;
    if !r.trajectory.is_empty() {
        let rows = r.trajectory.iter().map(|t| TrajectoryRow {
            time: Clock(t.time_s),
            time_s: t.time_s,
            service: &t.service,
            track: &t.track,
            chainage_m: t.chainage_m,
            speed_kmh: t.speed_ms * 3.6,
            mode: t.mode,
            electrical_power_kw: t.electrical_power_w / 1e3,
        });
        report::write_records_atomic(&out("trajectory.csv"), rows)?;
        report::write_svg_atomic(&out("train_graph.svg"), &train_graph(run))?;
    }
    Ok(written)
}

/// Time-distance graph: one series per pattern, each service a line of its own (NaN
/// points separate services).
fn train_graph(run: &StudyRun) -> Chart {
    let mut chart = Chart::new(
        format!("Train graph: {}", run.summary.study),
        "time (h)",
        "line chainage (km)",
    );
    let patterns = run.study.timetable.patterns.iter().map(|p| p.id.as_str());
    for (id, points) in train_graph_lines(&run.result.trajectory, patterns) {
        chart = chart.with_series(Series::line(id.to_string(), points));
    }
    chart
}

/// Per pattern, the (h, km) points of its services: each service's samples in the
/// trajectory's (time) order, the services in name order, a NaN point between two
/// services. A service belongs to the pattern its id names before the last `-`. One
/// pass over the samples and a sort of the services, not of the samples.
fn train_graph_lines<'a>(
    trajectory: &'a [TrajectorySample],
    patterns: impl Iterator<Item = &'a str>,
) -> Vec<(&'a str, Vec<(f64, f64)>)> {
    let mut by_service: HashMap<&str, Vec<(f64, f64)>> = HashMap::new();
    for t in trajectory {
        by_service
            .entry(&t.service)
            .or_default()
            .push((t.time_s / 3600.0, t.chainage_m / 1e3));
    }
    let mut services: Vec<(&str, Vec<(f64, f64)>)> = by_service.into_iter().collect();
    services.sort_unstable_by(|a, b| a.0.cmp(b.0));
    patterns
        .map(|pattern| {
            let mut points = Vec::new();
            let of_pattern = services
                .iter()
                .filter(|(id, _)| id.rsplit_once('-').is_some_and(|(p, _)| p == pattern));
            for (_, service_points) in of_pattern {
                if !points.is_empty() {
                    points.push((f64::NAN, f64::NAN));
                }
                points.extend_from_slice(service_points);
            }
            (pattern, points)
        })
        .collect()
}

/// The summary as a compact table for the terminal.
pub fn format_study_summary(s: &StudySummary) -> String {
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("  {k:<28} {v}\n"));
    line("study", s.study.clone());
    line(
        "window",
        format!(
            "{} - {} at {} s steps",
            clock(s.window_start_s),
            clock(s.window_end_s),
            s.step_s
        ),
    );
    line(
        "services",
        format!(
            "{} scheduled, {} run, {} completed",
            s.services_scheduled, s.services_run, s.services_completed
        ),
    );
    line("train sets needed", s.train_sets_needed.to_string());
    line(
        "punctuality",
        format!(
            "{:.1} % under 60 s late; mean delay {:.1} s, max {:.1} s",
            s.punctual_share * 100.0,
            s.mean_terminal_delay_s,
            s.max_terminal_delay_s
        ),
    );
    line(
        "conflicts",
        format!(
            "{} holds, {:.0} s held in all",
            s.conflicts, s.total_held_time_s
        ),
    );
    line("train-km", format!("{:.1}", s.train_km));
    line(
        "energy",
        format!(
            "{:.0} kWh drawn, {:.0} kWh regenerated at the pantographs",
            s.pantograph_drawn_energy_kwh, s.pantograph_regenerated_energy_kwh
        ),
    );
    if let Some(e) = &s.electrical {
        out.push_str(&crate::study::electrical::format_electrical_summary(e));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The train graph groups samples by service (name order, time order within), with
    /// a NaN point between services, by the pattern before the id's last `-`.
    #[test]
    fn train_graph_lines_group_services_in_name_order() {
        let sample = |time_s: f64, service: &str, chainage_m: f64| TrajectorySample {
            time_s,
            service: service.into(),
            track: "UP1".into(),
            chainage_m,
            rear_track: "UP1".into(),
            rear_chainage_m: chainage_m,
            route_m: chainage_m,
            speed_ms: 0.0,
            mode: "coast",
            electrical_power_w: 0.0,
            authority_route_m: None,
            braking_for_authority: false,
            stopping_distance_m: 0.0,
        };
        let trajectory = [
            sample(3600.0, "UP-2", 1000.0),
            sample(3600.0, "UP-X-1", 500.0),
            sample(3600.0, "UP-10", 3000.0),
            sample(7200.0, "UP-2", 2000.0),
            sample(7200.0, "UP-10", 4000.0),
            sample(7200.0, "DN-1", 9000.0),
        ];
        let lines = train_graph_lines(&trajectory, ["UP", "DN", "UP-X", "EMPTY"].into_iter());
        let text: Vec<(&str, String)> = lines
            .iter()
            .map(|(id, points)| (*id, format!("{points:?}")))
            .collect();
        assert_eq!(
            text,
            [
                (
                    "UP",
                    "[(1.0, 3.0), (2.0, 4.0), (NaN, NaN), (1.0, 1.0), (2.0, 2.0)]".into()
                ),
                ("DN", "[(2.0, 9.0)]".into()),
                ("UP-X", "[(1.0, 0.5)]".into()),
                ("EMPTY", "[]".into()),
            ]
        );
    }

    /// A `Clock` cell holds `clock`'s text, for times past midnight, negative ones and
    /// the extremes of the rounding.
    #[test]
    fn clock_cells_are_clock_text() {
        #[derive(Serialize)]
        struct Row {
            time: Clock,
        }
        for t in [
            0.0,
            59.5,
            3599.4,
            86_400.0,
            90_061.0,
            -61.0,
            1e15,
            -1e18,
            f64::MAX,
        ] {
            let csv = report::rows_to_csv([Row { time: Clock(t) }]).unwrap();
            assert_eq!(
                String::from_utf8(csv).unwrap(),
                format!("time\n{}\n", clock(t)),
                "t = {t}"
            );
        }
        assert_eq!(clock(90_061.0), "25:01:01");
    }

    /// `Clock::hms` writes `Display`'s text wherever it answers, and answers for every
    /// time of a day and beyond (to 100 h).
    #[test]
    fn clock_hms_is_display() {
        let times = (0..400_000).map(|t| f64::from(t) * 0.9);
        for t in times.chain([-0.4, -0.6, 359_999.4, 359_999.5, 1e15, f64::NAN]) {
            let c = Clock(t);
            match c.hms() {
                Some(hms) => assert_eq!(std::str::from_utf8(&hms).unwrap(), c.to_string()),
                None => assert!(!(-0.5..359_999.5).contains(&t), "t = {t}"),
            }
        }
    }

    /// `services.csv` is written without serde (`report::write_records_atomic`): the
    /// same bytes as the csv crate's serializer, for stops with and without times.
    #[test]
    fn service_stop_records_are_the_serde_bytes() {
        let row = |arr: Option<f64>, dep: Option<f64>, err: Option<f64>| ServiceStopRow {
            service: "UP-1",
            pattern: "all stops",
            train_set: 7,
            station: "Old \"Town\"",
            scheduled_arrival: arr.map(|t| Clock(t - 30.0)),
            arrival: arr.map(Clock),
            arrival_delay_s: arr.map(|_| 30.0),
            scheduled_departure: dep.map(Clock),
            departure: dep.map(|t| Clock(t + 0.4)),
            departure_delay_s: dep.map(|_| 0.4),
            stop_error_m: err,
        };
        let rows = [
            row(None, Some(19_800.0), None),
            row(Some(20_000.0), Some(20_030.0), Some(-0.25)),
            row(Some(400_000.0), None, Some(0.0)),
            row(Some(-5.0), None, None),
        ];
        let (fast, serde) = report::records_and_serde_text(&rows);
        assert_eq!(fast, serde);
    }

    /// `trajectory.csv` is written without serde (`report::write_records_atomic`): the
    /// same bytes as the csv crate's serializer, header included, for times inside and
    /// outside `Clock::hms`'s range, integral and other numbers, and every mode.
    #[test]
    fn trajectory_records_are_the_serde_bytes() {
        let rows: Vec<TrajectoryRow> = [
            (19_800.0, 0.0, 0.0, "dwell", 150.0),
            (19_801.4, 530.25, 12.5, "motoring", 1234.5678),
            (-3.0, -0.0, -1e-7, "coasting", -0.0),
            (400_000.0, 1e21, f64::NAN, "braking", f64::NEG_INFINITY),
        ]
        .into_iter()
        .map(|(t, x, v, mode, p)| TrajectoryRow {
            time: Clock(t),
            time_s: t,
            service: "UP-1",
            track: "UP,1",
            chainage_m: x,
            speed_kmh: v,
            mode,
            electrical_power_kw: p,
        })
        .collect();
        let (fast, serde) = report::records_and_serde_text(&rows);
        assert_eq!(fast, serde);
    }
}
