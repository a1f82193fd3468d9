//! The electrical results of a study run: substation loading, pantograph voltages and
//! where the energy went, as summary figures, CSV tables and SVG plots.

use crate::metrics::{
    CurrentSummary, DutyClass, MetricsError, PowerSummary, RatingAssessment, Series,
    SubstationRating, SupplyVoltageLimits, VoltageCompliance, ZoneUsefulVoltage, assess_rating,
    windows_for_classes,
};
use crate::model::{Electrical, Network, SubstationSpec, SupplySpec};
use crate::report::{self, Chart, ReportError};
use crate::sim::{ElectricalSupply, SupplyRecord};
use crate::supply::{PlacedSubstation, SupplySystem};
use crate::traffic::sim::TrafficResult;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

const J_PER_KWH: f64 = 3.6e6;

/// Trailing windows of the loading figures (s): issue 5's list plus 3 h, so that the
/// continuous rating is tested over a longer window than class VI's 2-h overload.
pub const RATING_WINDOWS_S: [f64; 8] = [1.0, 60.0, 300.0, 900.0, 1800.0, 3600.0, 7200.0, 10800.0];

#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct FeederSummary {
    pub id: String,
    /// Busbar voltage times feeder current, integrated: into the line and back.
    pub energy_delivered_kwh: f64,
    pub energy_returned_kwh: f64,
    pub current: CurrentSummary,
}

#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct SubstationSummary {
    pub id: String,
    pub name: String,
    pub kind: &'static str,
    pub in_service: bool,
    pub duty_class: String,
    /// Busbar power: energy delivered and taken back, peak, mean, trailing windows.
    pub power: PowerSummary,
    /// Busbar current: peak, RMS, trailing RMS windows.
    pub current: CurrentSummary,
    /// The worst windows against the rating and duty class (when a rating is given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rating: Option<RatingAssessment>,
    pub feeders: Vec<FeederSummary>,
}

/// EN 50163 compliance and EN 50388 mean useful voltage of the run.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct VoltageSummary {
    /// EN 50163 limits for the nominal voltage (absent for a non-standard nominal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limits: Option<SupplyVoltageLimits>,
    pub min_pantograph_voltage_v: f64,
    /// The service that saw the minimum.
    pub min_voltage_service: String,
    pub max_pantograph_voltage_v: f64,
    /// Train-seconds below Umin1 and above Umax1 / Umax2, over all services.
    pub train_time_below_umin1_s: f64,
    pub train_time_above_umax1_s: f64,
    pub train_time_above_umax2_s: f64,
    /// Services that went below Umin1 at some step.
    pub services_below_umin1: usize,
    /// Longest continuous stay of one train above Umax1 (s) and whether it is within
    /// the 5 min of EN 50163 (unverified).
    pub longest_above_umax1_s: f64,
    pub longest_above_umax1_within_limit: bool,
    /// EN 50388 mean useful voltage: the lowest of any train, and per feeding zone.
    pub min_train_mean_useful_voltage_v: Option<f64>,
    pub min_train_mean_useful_voltage_service: String,
    pub zones: Vec<ZoneUsefulVoltage<String>>,
}

/// Where the energy went (kWh). Regenerated energy splits exactly into
/// `regen_reused_kwh + regen_returned_kwh + regen_burned_kwh`.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct EnergySummary {
    /// Drawn from the AC grid by rectifiers and MVDC AC/DC stations.
    pub substation_source_kwh: f64,
    /// Consumed by the trains from the line (traction and auxiliaries).
    pub train_drawn_kwh: f64,
    /// Requested by the trains while drawing; `train_drawn + unserved` = requested.
    pub train_requested_kwh: f64,
    pub unserved_kwh: f64,
    /// Regenerated at the pantographs (fed into the line or burned on board).
    pub regen_offered_kwh: f64,
    pub regen_fed_kwh: f64,
    /// Fed into the line and not returned to the AC grid: used by other trains (the
    /// conductor losses on the way included).
    pub regen_reused_kwh: f64,
    /// Returned to the AC grid by reversible substations and MVDC stations.
    pub regen_returned_kwh: f64,
    /// Burned in on-board resistors (curtailed).
    pub regen_burned_kwh: f64,
    pub conductor_loss_kwh: f64,
    /// Internal resistance and inverter losses of substations.
    pub substation_loss_kwh: f64,
    pub converter_loss_kwh: f64,
    /// Substation source energy per train-km.
    pub source_per_train_km_kwh: f64,
    /// `source + regen_fed - train_drawn - losses - returned`.
    pub balance_residual_kwh: f64,
    /// The residual over the energy delivered (`source + regen_fed`).
    pub balance_residual_relative: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ElectricalSummary {
    pub nominal_voltage_v: f64,
    pub outages: Vec<String>,
    pub substations: Vec<SubstationSummary>,
    pub voltage: VoltageSummary,
    pub energy: EnergySummary,
    pub steps_solved: usize,
    pub steps_in_voltage_collapse: u64,
    pub max_kcl_residual_a: f64,
    pub max_balance_relative_error: f64,
    pub mean_newton_iterations: f64,
    /// Steps solved with a general LU because the structured one did not apply.
    pub linear_fallback_steps: u64,
}

fn kind_name(s: &SupplySpec) -> &'static str {
    match s {
        SupplySpec::Diode { .. } => "diode",
        SupplySpec::Reversible { .. } => "reversible",
        SupplySpec::MvdcConverter { .. } => "mvdc_converter",
    }
}

/// The summary of what `supply` booked over the run `traffic` of `network`.
pub fn summarise_supply(
    supply: &ElectricalSupply,
    network: &Network,
    traffic: &TrafficResult,
) -> Result<ElectricalSummary, MetricsError> {
    let rec = &supply.record;
    let sys = supply.system();
    let el = network.electrical.as_ref().expect("supply has data");
    let n = rec.times_s.len().max(1) as f64;
    let start_s = rec.times_s.first().copied().unwrap_or(0.0);
    // Substations (windowed ratings over the whole run) and voltages are independent:
    // computed in parallel, collected in order (the first error in that order wins).
    let (substations, voltage) = rayon::join(
        || {
            let pairs: Vec<_> = sys.substations.iter().zip(&el.substations).collect();
            pairs
                .par_iter()
                .enumerate()
                .map(|(k, (s, spec))| substation_summary(rec, k, s, spec, el, start_s))
                .collect::<Vec<Result<_, MetricsError>>>()
        },
        || voltage_summary(rec, sys, traffic),
    );
    let substations = substations
        .into_iter()
        .collect::<Result<Vec<_>, MetricsError>>()?;
    let voltage = voltage?;
    let e = &rec.energy;
    let kwh = |j: f64| j / J_PER_KWH;
    let requested: f64 = rec.trains.iter().map(|t| t.requested_j).sum();
    let residual = e.residual_j() + e.kcl_residual_j;
    let delivered = e.source_j + e.regen_fed_j;
    let train_km = traffic.services.iter().map(|s| s.distance_m).sum::<f64>() / 1e3;
    Ok(ElectricalSummary {
        nominal_voltage_v: sys.nominal_voltage_v,
        outages: sys.outages.clone(),
        substations,
        voltage,
        energy: EnergySummary {
            substation_source_kwh: kwh(e.source_j),
            train_drawn_kwh: kwh(e.traction_j),
            train_requested_kwh: kwh(requested),
            unserved_kwh: kwh(e.unserved_j),
            regen_offered_kwh: kwh(e.regen_offered_j()),
            regen_fed_kwh: kwh(e.regen_fed_j),
            regen_reused_kwh: kwh(e.regen_offered_j() - e.returned_j - e.burned_j),
            regen_returned_kwh: kwh(e.returned_j),
            regen_burned_kwh: kwh(e.burned_j),
            conductor_loss_kwh: kwh(e.conductor_loss_j),
            substation_loss_kwh: kwh(e.substation_internal_loss_j + e.inversion_loss_j),
            converter_loss_kwh: kwh(e.converter_loss_j),
            source_per_train_km_kwh: if train_km > 0.0 {
                kwh(e.source_j) / train_km
            } else {
                0.0
            },
            balance_residual_kwh: kwh(residual),
            balance_residual_relative: if delivered > 0.0 {
                residual / delivered
            } else {
                0.0
            },
        },
        steps_solved: rec.times_s.len(),
        steps_in_voltage_collapse: rec.steps_in_collapse,
        max_kcl_residual_a: rec.max_kcl_residual_a,
        max_balance_relative_error: rec.max_balance_error,
        mean_newton_iterations: rec.newton_iterations as f64 / n,
        linear_fallback_steps: rec.linear_fallback_steps,
    })
}

fn substation_summary(
    rec: &SupplyRecord,
    k: usize,
    s: &PlacedSubstation,
    spec: &SubstationSpec,
    el: &Electrical,
    start_s: f64,
) -> Result<SubstationSummary, MetricsError> {
    let dt = rec.step_s;
    let duty_class = spec.duty_class.clone().unwrap_or_else(|| "VI".into());
    let class = el
        .duty_class(&duty_class)
        .unwrap_or_else(DutyClass::class_vi);
    let windows = windows_for_classes(&RATING_WINDOWS_S, std::slice::from_ref(&class));
    let power = PowerSummary::from_series(
        &Series::new(start_s, dt, &rec.substation_power_w[k])?,
        &windows,
    )?;
    let current = CurrentSummary::from_series(
        &Series::new(start_s, dt, &rec.substation_current_a[k])?,
        &windows,
    )?;
    let rating = SubstationRating {
        power_kw: spec.rated_power_kw,
        current_ka: spec.rated_current_ka,
    };
    let rating = if rating.power_kw.is_some() || rating.current_ka.is_some() {
        Some(assess_rating(
            &class,
            &rating,
            Some(&power),
            Some(&current),
        )?)
    } else {
        None
    };
    let feeders = s
        .feeders
        .iter()
        .zip(&rec.feeder_current_a[k])
        .zip(&rec.feeder_energy_j[k])
        .map(|(((id, _), i), (delivered_j, returned_j))| {
            Ok(FeederSummary {
                id: id.clone(),
                energy_delivered_kwh: delivered_j / J_PER_KWH,
                energy_returned_kwh: returned_j / J_PER_KWH,
                current: CurrentSummary::from_series(&Series::new(start_s, dt, i)?, &windows)?,
            })
        })
        .collect::<Result<_, MetricsError>>()?;
    Ok(SubstationSummary {
        id: s.id.clone(),
        name: s.name.clone(),
        kind: kind_name(&spec.supply),
        in_service: !s.out_of_service,
        duty_class,
        power,
        current,
        rating,
        feeders,
    })
}

fn voltage_summary(
    rec: &SupplyRecord,
    sys: &SupplySystem,
    traffic: &TrafficResult,
) -> Result<VoltageSummary, MetricsError> {
    let limits = SupplyVoltageLimits::for_nominal(sys.nominal_voltage_v);
    let mut v = VoltageSummary {
        limits: limits.clone(),
        min_pantograph_voltage_v: f64::INFINITY,
        min_voltage_service: String::new(),
        max_pantograph_voltage_v: f64::NEG_INFINITY,
        train_time_below_umin1_s: 0.0,
        train_time_above_umax1_s: 0.0,
        train_time_above_umax2_s: 0.0,
        services_below_umin1: 0,
        longest_above_umax1_s: 0.0,
        longest_above_umax1_within_limit: true,
        min_train_mean_useful_voltage_v: None,
        min_train_mean_useful_voltage_service: String::new(),
        zones: Vec::new(),
    };
    let mut samples: Vec<f64> = Vec::new();
    for (t, svc) in rec.trains.iter().zip(&traffic.services) {
        if t.steps == 0 {
            continue;
        }
        if t.min_voltage_v < v.min_pantograph_voltage_v {
            v.min_pantograph_voltage_v = t.min_voltage_v;
            v.min_voltage_service = svc.id.clone();
        }
        v.max_pantograph_voltage_v = v.max_pantograph_voltage_v.max(t.max_voltage_v);
        if let Some(limits) = &limits {
            samples.clear();
            samples.extend(t.voltage_v.iter().map(|&x| f64::from(x)));
            let c = VoltageCompliance::from_series(
                &Series::new(t.first_time_s, rec.step_s, &samples)?,
                limits,
            )?;
            v.train_time_below_umin1_s += c.time_below_umin1_s;
            v.train_time_above_umax1_s += c.time_above_umax1_s;
            v.train_time_above_umax2_s += c.time_above_umax2_s;
            v.services_below_umin1 += usize::from(c.time_below_umin1_s > 0.0);
            v.longest_above_umax1_s = v.longest_above_umax1_s.max(c.longest_above_umax1_s);
            v.longest_above_umax1_within_limit &= c.longest_above_umax1_within_limit;
        }
    }
    for t in rec.useful_voltage.per_train() {
        if let Some(u) = t.mean_useful_voltage_v
            && v.min_train_mean_useful_voltage_v.is_none_or(|m| u < m)
        {
            v.min_train_mean_useful_voltage_v = Some(u);
            v.min_train_mean_useful_voltage_service = traffic.services[t.train].id.clone();
        }
    }
    v.zones = rec
        .useful_voltage
        .per_zone()
        .into_iter()
        .map(|z| ZoneUsefulVoltage {
            zone: sys.zone_names[z.zone].clone(),
            mean_useful_voltage_v: z.mean_useful_voltage_v,
            trains: z.trains,
            traction_time_s: z.traction_time_s,
        })
        .collect();
    Ok(v)
}

#[derive(Serialize)]
struct TrainRow<'a> {
    service: &'a str,
    steps_on_line: u64,
    requested_kwh: f64,
    drawn_kwh: f64,
    unserved_kwh: f64,
    regen_offered_kwh: f64,
    regen_fed_kwh: f64,
    regen_burned_kwh: f64,
    min_voltage_v: Option<f64>,
    max_voltage_v: Option<f64>,
    mean_useful_voltage_v: Option<f64>,
}

/// A row of `train_supply.csv`, written by [`report::write_records_atomic`] (the serde
/// derive only checks, in the tests, that both give the same bytes).
#[cfg_attr(test, derive(Serialize))]
struct TrainSupplyRow<'a> {
    time_s: f64,
    service: &'a str,
    track: &'a str,
    chainage_m: f64,
    voltage_v: f64,
    current_a: f64,
    requested_kw: f64,
    delivered_kw: f64,
}

impl report::CsvRecord for TrainSupplyRow<'_> {
    const HEADER: &'static [&'static str] = &[
        "time_s",
        "service",
        "track",
        "chainage_m",
        "voltage_v",
        "current_a",
        "requested_kw",
        "delivered_kw",
    ];

    fn write_fields(&self, f: &mut report::Fields<'_>) {
        f.f64(self.time_s);
        f.str(self.service);
        f.str(self.track);
        f.f64(self.chainage_m);
        f.f64(self.voltage_v);
        f.f64(self.current_a);
        f.f64(self.requested_kw);
        f.f64(self.delivered_kw);
    }
}

/// Mean power (kW) and RMS current (A) of every substation over consecutive intervals
/// of `interval_s`, one row per interval (the last may be shorter).
fn write_substation_timeseries(
    path: &Path,
    rec: &SupplyRecord,
    summary: &ElectricalSummary,
    interval_s: f64,
) -> Result<(), ReportError> {
    let per = ((interval_s / rec.step_s).round() as usize).max(1);
    let starts: Vec<f64> = rec.times_s.iter().step_by(per).copied().collect();
    let mut names = vec!["interval_start_s".to_string()];
    let mut values: Vec<Vec<f64>> = vec![starts];
    for (k, s) in summary.substations.iter().enumerate() {
        names.push(format!("{}_mean_power_kw", s.id));
        values.push(
            rec.substation_power_w[k]
                .chunks(per)
                .map(|c| c.iter().sum::<f64>() / c.len() as f64 / 1e3)
                .collect(),
        );
        names.push(format!("{}_rms_current_a", s.id));
        values.push(
            rec.substation_current_a[k]
                .chunks(per)
                .map(|c| (c.iter().map(|i| i * i).sum::<f64>() / c.len() as f64).sqrt())
                .collect(),
        );
    }
    let columns: Vec<report::Column> = names
        .iter()
        .zip(&values)
        .map(|(n, v)| report::Column::new(n, v))
        .collect();
    report::write_columns_atomic(path, &columns)
}

#[derive(Serialize)]
struct EnvelopeCsvRow<'a> {
    track: &'a str,
    chainage_start_m: f64,
    chainage_end_m: f64,
    min_voltage_v: f64,
    max_voltage_v: f64,
    samples: u64,
}

/// Seconds as a short label: "1 s", "5 min", "2 h".
fn window_label(s: f64) -> String {
    if s >= 3600.0 && s % 3600.0 == 0.0 {
        format!("{} h", s / 3600.0)
    } else if s >= 60.0 && s % 60.0 == 0.0 {
        format!("{} min", s / 60.0)
    } else {
        format!("{s} s")
    }
}

/// `substations.csv`: one row per substation, then one per feeder, with the trailing
/// window maxima as columns.
fn substation_rows(summary: &ElectricalSummary) -> Vec<Vec<String>> {
    let windows: Vec<f64> = summary
        .substations
        .first()
        .map(|s| s.current.windows.iter().map(|w| w.duration_s).collect())
        .unwrap_or_default();
    let mut header: Vec<String> = [
        "element",
        "substation",
        "kind",
        "in_service",
        "energy_delivered_kwh",
        "energy_returned_kwh",
        "peak_power_kw",
        "mean_power_kw",
        "peak_current_a",
        "rms_current_a",
    ]
    .map(String::from)
    .to_vec();
    for w in &windows {
        header.push(format!(
            "max_rms_current_{}_a",
            window_label(*w).replace(' ', "")
        ));
    }
    for w in &windows {
        header.push(format!(
            "max_mean_power_{}_kw",
            window_label(*w).replace(' ', "")
        ));
    }
    header.extend(
        [
            "rated_power_kw",
            "rated_current_a",
            "duty_class",
            "utilisation",
            "governing_level",
            "verdict",
        ]
        .map(String::from),
    );
    let f = |x: f64| format!("{x:.3}");
    let mut rows = vec![header];
    for s in &summary.substations {
        let mut row = vec![
            s.id.clone(),
            s.id.clone(),
            s.kind.to_string(),
            s.in_service.to_string(),
            f(s.power.energy_delivered_kwh),
            f(s.power.energy_returned_kwh),
            f(s.power.peak_power_kw),
            f(s.power.mean_power_kw),
            f(s.current.peak_current_a),
            f(s.current.rms_current_a),
        ];
        row.extend(s.current.windows.iter().map(|w| f(w.max_rms_current_a)));
        row.extend(s.power.windows.iter().map(|w| f(w.max_mean_power_kw)));
        let r = s.rating.as_ref();
        row.extend([
            r.and_then(|r| r.rated_power_kw).map_or(String::new(), f),
            r.and_then(|r| r.rated_current_a).map_or(String::new(), f),
            s.duty_class.clone(),
            r.map_or(String::new(), |r| f(r.governing.utilisation)),
            r.map_or(String::new(), governing_label),
            r.map_or(String::new(), |r| verdict(r.pass).to_string()),
        ]);
        rows.push(row);
        for fd in &s.feeders {
            let c = &fd.current;
            let mut row = vec![
                fd.id.clone(),
                s.id.clone(),
                "feeder".into(),
                s.in_service.to_string(),
                f(fd.energy_delivered_kwh),
                f(fd.energy_returned_kwh),
                String::new(),
                String::new(),
                f(c.peak_current_a),
                f(c.rms_current_a),
            ];
            row.extend(c.windows.iter().map(|w| f(w.max_rms_current_a)));
            row.extend(windows.iter().map(|_| String::new()));
            row.extend((0..6).map(|_| String::new()));
            rows.push(row);
        }
    }
    rows
}

fn verdict(pass: bool) -> &'static str {
    if pass { "pass" } else { "FAIL" }
}

fn governing_label(r: &RatingAssessment) -> String {
    let g = &r.governing;
    let what = match g.quantity {
        crate::metrics::RatedQuantity::MeanPower => "mean power",
        crate::metrics::RatedQuantity::RmsCurrent => "RMS current",
    };
    match g.duration_s {
        Some(d) => format!("{} % for {} ({what})", g.load_pct, window_label(d)),
        None => format!("continuous over {} ({what})", window_label(g.window_s)),
    }
}

/// Writes `substations.csv`, `trains.csv`, `voltage_envelope.csv`, `zones.csv`,
/// `substation_timeseries.csv` (per `interval_s`), `train_supply.csv` (every train at the
/// trajectory interval, when sampled) and the
/// plots `substation_power.svg`, `load_duration.svg`, `voltage_envelope.svg`,
/// `pantograph_voltage.svg` and `train_power.svg` (the last two for `plot_services`, or
/// the service with the lowest voltage) into `dir`; returns the paths.
pub fn write_electrical_outputs(
    supply: &ElectricalSupply,
    summary: &ElectricalSummary,
    traffic: &TrafficResult,
    network: &Network,
    interval_s: f64,
    plot_services: &[String],
    dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let rec = &supply.record;
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    report::write_csv_atomic(&out("substations.csv"), substation_rows(summary))?;
    let kwh = |j: f64| j / J_PER_KWH;
    let useful: std::collections::HashMap<usize, Option<f64>> = rec
        .useful_voltage
        .per_train()
        .into_iter()
        .map(|t| (t.train, t.mean_useful_voltage_v))
        .collect();
    let rows = rec
        .trains
        .iter()
        .zip(&traffic.services)
        .enumerate()
        .map(|(k, (t, s))| TrainRow {
            service: &s.id,
            steps_on_line: t.steps,
            requested_kwh: kwh(t.requested_j),
            drawn_kwh: kwh(t.delivered_j),
            unserved_kwh: kwh(t.unserved_j),
            regen_offered_kwh: kwh(t.regen_offered_j),
            regen_fed_kwh: kwh(t.regen_fed_j),
            regen_burned_kwh: kwh(t.burned_j),
            min_voltage_v: (t.steps > 0).then_some(t.min_voltage_v),
            max_voltage_v: (t.steps > 0).then_some(t.max_voltage_v),
            mean_useful_voltage_v: useful.get(&k).copied().flatten(),
        });
    report::write_csv_atomic(&out("trains.csv"), rows)?;
    let envelope = rec.envelope.rows();
    let rows = envelope.iter().map(|r| EnvelopeCsvRow {
        track: &network.tracks[r.track].id,
        chainage_start_m: r.chainage_start_m,
        chainage_end_m: r.chainage_end_m,
        min_voltage_v: r.min_voltage_v,
        max_voltage_v: r.max_voltage_v,
        samples: r.samples,
    });
    report::write_csv_atomic(&out("voltage_envelope.csv"), rows)?;
    report::write_csv_atomic(&out("zones.csv"), summary.voltage.zones.iter())?;
    write_substation_timeseries(&out("substation_timeseries.csv"), rec, summary, interval_s)?;
    if !rec.train_samples.is_empty() {
        let rows = rec.train_samples.iter().map(|t| TrainSupplyRow {
            time_s: t.time_s,
            service: &traffic.services[t.service].id,
            track: &network.tracks[t.track].id,
            chainage_m: t.chainage_m,
            voltage_v: t.voltage_v,
            current_a: t.current_a,
            requested_kw: t.requested_power_w / 1e3,
            delivered_kw: t.delivered_power_w / 1e3,
        });
        report::write_records_atomic(&out("train_supply.csv"), rows)?;
    }
    report::write_svg_atomic(
        &out("substation_power.svg"),
        &substation_power_chart(rec, summary),
    )?;
    report::write_svg_atomic(
        &out("load_duration.svg"),
        &load_duration_chart(rec, summary),
    )?;
    report::write_svg_atomic(
        &out("voltage_envelope.svg"),
        &envelope_chart(&envelope, network, summary),
    )?;
    let plotted = PlottedServices::new(rec, summary, traffic, plot_services);
    if plotted.services.iter().any(|&s| rec.trains[s].steps > 0) {
        report::write_svg_atomic(
            &out("pantograph_voltage.svg"),
            &voltage_chart(rec, summary, traffic, &plotted),
        )?;
    }
    if let Some(chart) = train_power_chart(rec, traffic, &plotted) {
        report::write_svg_atomic(&out("train_power.svg"), &chart)?;
    }
    Ok(written)
}

/// Mean power of each substation over 60-s bins (the plotted curve stays readable
/// over a day).
fn substation_power_chart(rec: &SupplyRecord, summary: &ElectricalSummary) -> Chart {
    let per_bin = ((60.0 / rec.step_s).round() as usize).max(1);
    let mut chart = Chart::new("Substation power (60 s means)", "time (h)", "power (MW)");
    for (k, s) in summary.substations.iter().enumerate() {
        let points = rec.substation_power_w[k]
            .chunks(per_bin)
            .enumerate()
            .map(|(b, c)| {
                let t = rec.times_s[b * per_bin];
                (t / 3600.0, c.iter().sum::<f64>() / c.len() as f64 / 1e6)
            })
            .collect();
        chart = chart.with_series(report::Series::line(s.id.clone(), points));
    }
    chart
}

/// Load-duration curve of each substation's power.
fn load_duration_chart(rec: &SupplyRecord, summary: &ElectricalSummary) -> Chart {
    let mut chart = Chart::new(
        "Substation load-duration curves",
        "share of time (%)",
        "power (MW)",
    );
    let start_s = rec.times_s.first().copied().unwrap_or(0.0);
    for (k, s) in summary.substations.iter().enumerate() {
        let Ok(series) = Series::new(start_s, rec.step_s, &rec.substation_power_w[k]) else {
            continue;
        };
        let Ok(curve) = crate::metrics::power_duration_curve(&series, 200) else {
            continue;
        };
        let points = curve
            .iter()
            .map(|p| (100.0 * p.time_fraction, p.power_kw / 1e3))
            .collect();
        chart = chart.with_series(report::Series::line(s.id.clone(), points));
    }
    chart
}

/// Lowest and highest pantograph voltage along each track with trains on it.
fn envelope_chart(
    rows: &[crate::metrics::EnvelopeRow<usize>],
    network: &Network,
    summary: &ElectricalSummary,
) -> Chart {
    let mut chart = Chart::new(
        "Pantograph voltage envelope along the line",
        "chainage (km)",
        "voltage (V)",
    );
    let mut tracks: Vec<usize> = rows.iter().map(|r| r.track).collect();
    tracks.dedup();
    for t in tracks {
        let mine: Vec<_> = rows.iter().filter(|r| r.track == t).collect();
        let mid = |r: &&crate::metrics::EnvelopeRow<usize>| {
            0.5 * (r.chainage_start_m + r.chainage_end_m) / 1e3
        };
        let id = &network.tracks[t].id;
        chart = chart
            .with_series(report::Series::line(
                format!("{id} min"),
                mine.iter().map(|r| (mid(r), r.min_voltage_v)).collect(),
            ))
            .with_series(report::Series::line(
                format!("{id} max"),
                mine.iter().map(|r| (mid(r), r.max_voltage_v)).collect(),
            ));
    }
    chart = chart.with_reference_line(
        format!("nominal {} V", summary.nominal_voltage_v),
        summary.nominal_voltage_v,
    );
    if let Some(l) = &summary.voltage.limits {
        chart = chart
            .with_reference_line(format!("Umin1 {} V", l.umin1_v), l.umin1_v)
            .with_reference_line(format!("Umax1 {} V", l.umax1_v), l.umax1_v);
    }
    chart
}

/// Time axis of the train plots: hours for long runs, seconds from the first sample for
/// runs under an hour. Returns (label, origin s, seconds per unit).
fn time_axis(rec: &SupplyRecord) -> (String, f64, f64) {
    let (t0, t1) = (
        rec.times_s.first().copied().unwrap_or(0.0),
        rec.times_s.last().copied().unwrap_or(0.0),
    );
    if t1 - t0 < 3600.0 {
        let start = crate::model::TimeOfDay(t0.max(0.0).round() as u32);
        (format!("time (s after {start})"), t0, 1.0)
    } else {
        ("time (h)".to_owned(), 0.0, 3600.0)
    }
}

/// The services drawn in the train plots: those the study names in
/// `outputs.plot_services` (their samples at every step), or else the service whose
/// pantograph voltage went lowest (with the samples kept at the trajectory interval).
struct PlottedServices<'a> {
    services: Vec<usize>,
    samples: &'a [crate::sim::TrainSample],
    title: String,
}

impl<'a> PlottedServices<'a> {
    fn new(
        rec: &'a SupplyRecord,
        summary: &ElectricalSummary,
        traffic: &TrafficResult,
        selected: &[String],
    ) -> Self {
        let index = |id: &str| traffic.services.iter().position(|s| s.id == id);
        let services: Vec<usize> = selected.iter().filter_map(|id| index(id)).collect();
        if services.is_empty() {
            let who = &summary.voltage.min_voltage_service;
            Self {
                services: vec![index(who).unwrap_or(0)],
                samples: &rec.train_samples,
                title: format!("{who} (lowest minimum)"),
            }
        } else {
            Self {
                title: selected.join(", "),
                services,
                samples: &rec.traced_samples,
            }
        }
    }
}

/// Pantograph voltage over time of the plotted services, at every step (seed paper
/// figure 12 for the single-train study).
fn voltage_chart(
    rec: &SupplyRecord,
    summary: &ElectricalSummary,
    traffic: &TrafficResult,
    plotted: &PlottedServices,
) -> Chart {
    let (label, t0, unit) = time_axis(rec);
    let mut chart = Chart::new(
        format!("Pantograph voltage of {}", plotted.title),
        label,
        "voltage (V)",
    );
    for &service in &plotted.services {
        let t = &rec.trains[service];
        let points = t
            .voltage_v
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let time_s = t.first_time_s + k as f64 * rec.step_s;
                ((time_s - t0) / unit, f64::from(v))
            })
            .collect();
        chart = chart.with_series(report::Series::line(
            traffic.services[service].id.clone(),
            points,
        ));
    }
    chart.with_reference_line(
        format!("nominal {} V", summary.nominal_voltage_v),
        summary.nominal_voltage_v,
    )
}

/// Requested and delivered power at the pantograph of the plotted services (seed paper
/// figure 11: traction positive, regeneration negative); `None` without samples.
fn train_power_chart(
    rec: &SupplyRecord,
    traffic: &TrafficResult,
    plotted: &PlottedServices,
) -> Option<Chart> {
    let (label, t0, unit) = time_axis(rec);
    let mut chart = Chart::new(
        format!("Power at the pantograph of {}", plotted.title),
        label,
        "power (kW)",
    );
    let mut any = false;
    for &service in &plotted.services {
        let mine: Vec<_> = plotted
            .samples
            .iter()
            .filter(|s| s.service == service)
            .collect();
        any |= !mine.is_empty();
        let prefix = if plotted.services.len() > 1 {
            format!("{} ", traffic.services[service].id)
        } else {
            String::new()
        };
        let series = |name: &str, f: fn(&crate::sim::TrainSample) -> f64| {
            report::Series::line(
                format!("{prefix}{name}"),
                mine.iter()
                    .map(|s| ((s.time_s - t0) / unit, f(s) / 1e3))
                    .collect(),
            )
        };
        chart = chart
            .with_series(series("requested", |s| s.requested_power_w))
            .with_series(series("delivered / fed", |s| s.delivered_power_w));
    }
    any.then(|| chart.with_reference_line("0", 0.0))
}

/// The electrical summary as a compact table for the terminal: per substation energy,
/// peak, worst RMS window against its rating and the verdict; then voltages and
/// where the energy went.
pub fn format_electrical_summary(e: &ElectricalSummary) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "\n  {:<8} {:>10} {:>9} {:>9} {:>10} {:>7}  {:<34} {}\n",
        "substation", "kWh", "peak kW", "Irms A", "rated A", "use", "governing", "verdict"
    ));
    for x in &e.substations {
        if !x.in_service {
            s.push_str(&format!("  {:<10} out of service\n", x.id));
            continue;
        }
        let (rated, util, gov, ver) = match &x.rating {
            Some(r) => (
                r.rated_current_a.map_or("-".into(), |a| format!("{a:.0}")),
                format!("{:.0} %", 100.0 * r.governing.utilisation),
                governing_label(r),
                verdict(r.pass),
            ),
            None => ("-".into(), "-".into(), "no rating given".into(), "-"),
        };
        s.push_str(&format!(
            "  {:<10} {:>10.0} {:>9.0} {:>9.0} {:>10} {:>7}  {:<34} {}\n",
            x.id,
            x.power.energy_delivered_kwh,
            x.power.peak_power_kw,
            x.current.rms_current_a,
            rated,
            util,
            gov,
            ver
        ));
    }
    let en = &e.energy;
    let v = &e.voltage;
    let mut line = |k: &str, val: String| s.push_str(&format!("  {k:<28} {val}\n"));
    line(
        "pantograph voltage",
        format!(
            "min {:.0} V ({}), max {:.0} V; {:.0} train-s below Umin1, {:.0} train-s above Umax1",
            v.min_pantograph_voltage_v,
            v.min_voltage_service,
            v.max_pantograph_voltage_v,
            v.train_time_below_umin1_s,
            v.train_time_above_umax1_s
        ),
    );
    if let Some(u) = v.min_train_mean_useful_voltage_v {
        let zone = v
            .zones
            .iter()
            .filter_map(|z| Some((z.mean_useful_voltage_v?, &z.zone)))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        line(
            "mean useful voltage",
            format!(
                "lowest train {u:.0} V ({}){}",
                v.min_train_mean_useful_voltage_service,
                zone.map_or(String::new(), |(z, id)| format!(
                    ", lowest zone {z:.0} V ({id})"
                ))
            ),
        );
    }
    line(
        "substations",
        format!(
            "{:.0} kWh from the grid, {:.3} kWh per train-km",
            en.substation_source_kwh, en.source_per_train_km_kwh
        ),
    );
    line(
        "regeneration",
        format!(
            "{:.0} kWh: {:.0} reused, {:.0} returned, {:.0} burned",
            en.regen_offered_kwh, en.regen_reused_kwh, en.regen_returned_kwh, en.regen_burned_kwh
        ),
    );
    line(
        "losses",
        format!(
            "{:.0} kWh conductors, {:.0} kWh substations, {:.0} kWh converters",
            en.conductor_loss_kwh, en.substation_loss_kwh, en.converter_loss_kwh
        ),
    );
    line(
        "unserved",
        format!(
            "{:.1} kWh; {} steps in voltage collapse",
            en.unserved_kwh, e.steps_in_voltage_collapse
        ),
    );
    line(
        "energy balance",
        format!(
            "residual {:.2e} kWh ({:.1e} of delivered)",
            en.balance_residual_kwh, en.balance_residual_relative
        ),
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `train_supply.csv` is written without serde (`report::write_records_atomic`): the
    /// same bytes as the csv crate's serializer, header included.
    #[test]
    fn train_supply_records_are_the_serde_bytes() {
        let rows: Vec<TrainSupplyRow> = [
            (
                19_800.0,
                450.0,
                1647.6986810199453,
                91.03606243536481,
                150.0,
                150.0,
            ),
            (19_801.0, 0.0, -0.0, 1e-300, -2500.0, -1234.125),
            (
                1e17,
                f64::INFINITY,
                f64::NAN,
                5e-324,
                0.1 + 0.2,
                -9_007_199_254_740_991.0,
            ),
        ]
        .into_iter()
        .map(|(t, x, u, i, p, q)| TrainSupplyRow {
            time_s: t,
            service: "DN-\"2\"",
            track: "DN2",
            chainage_m: x,
            voltage_v: u,
            current_a: i,
            requested_kw: p,
            delivered_kw: q,
        })
        .collect();
        let (fast, serde) = report::records_and_serde_text(&rows);
        assert_eq!(fast, serde);
    }
}
