//! The electrical results of a study run: substation loading, pantograph voltages and
//! where the energy went, as summary figures, CSV tables and SVG plots.

use crate::model::{Network, SupplySpec};
use crate::report::{self, Chart, ReportError, Series};
use crate::sim::{ElectricalSupply, SupplyRecord};
use crate::traffic::sim::TrafficResult;
use serde::Serialize;
use std::path::{Path, PathBuf};

const J_PER_KWH: f64 = 3.6e6;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubstationSummary {
    pub id: String,
    pub name: String,
    pub kind: &'static str,
    pub in_service: bool,
    /// Energy delivered into the line at the busbar.
    pub energy_delivered_kwh: f64,
    /// Energy taken back from the line (reversible substations, converters).
    pub energy_taken_back_kwh: f64,
    pub peak_power_kw: f64,
    pub mean_power_kw: f64,
    pub peak_current_a: f64,
    /// RMS busbar current over the whole run.
    pub rms_current_a: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rated_power_kw: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rated_current_a: Option<f64>,
}

/// Where the energy went (kWh). Regenerated energy splits exactly into
/// `regen_reused_kwh + regen_returned_kwh + regen_burned_kwh`.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ElectricalSummary {
    pub nominal_voltage_v: f64,
    pub outages: Vec<String>,
    pub substations: Vec<SubstationSummary>,
    pub min_pantograph_voltage_v: f64,
    /// The service that saw the minimum.
    pub min_voltage_service: String,
    pub max_pantograph_voltage_v: f64,
    pub energy: EnergySummary,
    pub steps_solved: usize,
    pub steps_in_voltage_collapse: u64,
    pub max_kcl_residual_a: f64,
    pub max_balance_relative_error: f64,
    pub mean_newton_iterations: f64,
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
) -> ElectricalSummary {
    let rec = &supply.record;
    let sys = supply.system();
    let el = network.electrical.as_ref().expect("supply has data");
    let dt = rec.step_s;
    let n = rec.times_s.len().max(1) as f64;
    let substations = sys
        .substations
        .iter()
        .zip(&el.substations)
        .enumerate()
        .map(|(k, (s, spec))| {
            let p = &rec.substation_power_w[k];
            let i = &rec.substation_current_a[k];
            SubstationSummary {
                id: s.id.clone(),
                name: s.name.clone(),
                kind: kind_name(&spec.supply),
                in_service: !s.out_of_service,
                energy_delivered_kwh: p.iter().map(|x| x.max(0.0)).sum::<f64>() * dt / J_PER_KWH,
                energy_taken_back_kwh: p.iter().map(|x| (-x).max(0.0)).sum::<f64>() * dt
                    / J_PER_KWH,
                peak_power_kw: p.iter().copied().fold(0.0, f64::max) / 1e3,
                mean_power_kw: p.iter().sum::<f64>() / n / 1e3,
                peak_current_a: i.iter().copied().fold(0.0, f64::max),
                rms_current_a: (i.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
                rated_power_kw: s.rated_power_w.map(|w| w / 1e3),
                rated_current_a: s.rated_current_a,
            }
        })
        .collect();
    let (mut vmin, mut vmax, mut who) = (f64::INFINITY, f64::NEG_INFINITY, String::new());
    for (t, svc) in rec.trains.iter().zip(&traffic.services) {
        if t.steps > 0 && t.min_voltage_v < vmin {
            vmin = t.min_voltage_v;
            who = svc.id.clone();
        }
        if t.steps > 0 {
            vmax = vmax.max(t.max_voltage_v);
        }
    }
    let e = &rec.energy;
    let kwh = |j: f64| j / J_PER_KWH;
    let requested: f64 = rec.trains.iter().map(|t| t.requested_j).sum();
    let residual = e.residual_j() + e.kcl_residual_j;
    let delivered = e.source_j + e.regen_fed_j;
    let train_km = traffic.services.iter().map(|s| s.distance_m).sum::<f64>() / 1e3;
    ElectricalSummary {
        nominal_voltage_v: sys.nominal_voltage_v,
        outages: sys.outages.clone(),
        substations,
        min_pantograph_voltage_v: vmin,
        min_voltage_service: who,
        max_pantograph_voltage_v: vmax,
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
    }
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
}

/// Writes `substations.csv`, `trains.csv`, `substation_power.svg` and
/// `pantograph_voltage.svg` into `dir`; returns the paths.
pub fn write_electrical_outputs(
    supply: &ElectricalSupply,
    summary: &ElectricalSummary,
    traffic: &TrafficResult,
    dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    let mut out = |name: &str| {
        let p = dir.join(name);
        written.push(p.clone());
        p
    };
    report::write_csv_atomic(&out("substations.csv"), summary.substations.iter())?;
    let kwh = |j: f64| j / J_PER_KWH;
    let rows = supply
        .record
        .trains
        .iter()
        .zip(&traffic.services)
        .map(|(t, s)| TrainRow {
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
        });
    report::write_csv_atomic(&out("trains.csv"), rows)?;
    report::write_svg_atomic(
        &out("substation_power.svg"),
        &substation_power_chart(&supply.record, summary),
    )?;
    if !supply.record.train_samples.is_empty() {
        report::write_svg_atomic(
            &out("pantograph_voltage.svg"),
            &voltage_chart(&supply.record, summary, traffic),
        )?;
    }
    Ok(written)
}

/// Mean power of each substation over 60-s bins (the plotted curve stays readable
/// over a day).
fn substation_power_chart(rec: &SupplyRecord, summary: &ElectricalSummary) -> Chart {
    let per_bin = ((60.0 / rec.step_s).round() as usize).max(1);
    let mut chart = Chart::new("Substation power (60 s means)", "time (h)", "power (MW)");
    for (k, s) in summary.substations.iter().enumerate() {
        let p = &rec.substation_power_w[k];
        let points = p
            .chunks(per_bin)
            .enumerate()
            .map(|(b, c)| {
                let t = rec.times_s[b * per_bin];
                (t / 3600.0, c.iter().sum::<f64>() / c.len() as f64 / 1e6)
            })
            .collect();
        chart = chart.with_series(Series::line(s.id.clone(), points));
    }
    chart
}

/// Pantograph voltage over time of the service that saw the minimum voltage.
fn voltage_chart(
    rec: &SupplyRecord,
    summary: &ElectricalSummary,
    traffic: &TrafficResult,
) -> Chart {
    let service = traffic
        .services
        .iter()
        .position(|s| s.id == summary.min_voltage_service)
        .unwrap_or(0);
    let points = rec
        .train_samples
        .iter()
        .filter(|s| s.service == service)
        .map(|s| (s.time_s / 3600.0, s.voltage_v))
        .collect();
    let nominal = summary.nominal_voltage_v;
    let (t0, t1) = rec
        .times_s
        .first()
        .zip(rec.times_s.last())
        .map_or((0.0, 1.0), |(a, b)| (*a / 3600.0, *b / 3600.0));
    Chart::new(
        format!(
            "Pantograph voltage of {} (lowest minimum)",
            summary.min_voltage_service
        ),
        "time (h)",
        "voltage (V)",
    )
    .with_series(Series::line(summary.min_voltage_service.clone(), points))
    .with_series(Series::line(
        format!("nominal {nominal} V"),
        vec![(t0, nominal), (t1, nominal)],
    ))
}

/// The electrical summary as a compact table for the terminal.
pub fn format_electrical_summary(e: &ElectricalSummary) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "\n  {:<10} {:>12} {:>10} {:>10} {:>10} {:>10}\n",
        "substation", "energy (kWh)", "peak (kW)", "mean (kW)", "Irms (A)", "Ipeak (A)"
    ));
    for x in &e.substations {
        if !x.in_service {
            s.push_str(&format!("  {:<10} out of service\n", x.id));
            continue;
        }
        s.push_str(&format!(
            "  {:<10} {:>12.0} {:>10.0} {:>10.0} {:>10.0} {:>10.0}\n",
            x.id,
            x.energy_delivered_kwh,
            x.peak_power_kw,
            x.mean_power_kw,
            x.rms_current_a,
            x.peak_current_a
        ));
    }
    let en = &e.energy;
    let mut line = |k: &str, v: String| s.push_str(&format!("  {k:<28} {v}\n"));
    line(
        "pantograph voltage",
        format!(
            "min {:.0} V ({}), max {:.0} V",
            e.min_pantograph_voltage_v, e.min_voltage_service, e.max_pantograph_voltage_v
        ),
    );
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
