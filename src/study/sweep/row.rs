//! One row of `scenarios.csv` per scenario: its coordinates, whether it ran, the headline
//! traffic and energy figures, and per substation the figures aggregated per point.
//!
//! Numbers are written in Rust's shortest round-trip form, so that a merge that reads them
//! back aggregates exactly what a single-machine run aggregates; an empty cell is a figure
//! that does not apply (e.g. an out-of-service substation, a failed scenario).

use super::plan::SweepPlan;
use crate::study::run::StudySummary;

/// Columns before the figures.
pub const KEY_COLUMNS: [&str; 10] = [
    "scenario",
    "point",
    "repetition",
    "headway_s",
    "disturbance",
    "outage",
    "substation_type",
    "rolling_stock",
    "status",
    "error",
];

/// Scenario-wide figures, in column order.
pub const SYSTEM_FIGURES: [&str; 27] = [
    "services_run",
    "services_completed",
    "punctual_share",
    "mean_terminal_delay_s",
    "max_terminal_delay_s",
    "conflicts",
    "total_held_time_s",
    "train_km",
    "substation_source_kwh",
    "substation_net_kwh",
    "source_per_train_km_kwh",
    "regen_offered_kwh",
    "regen_reused_kwh",
    "regen_returned_kwh",
    "regen_burned_kwh",
    "regen_reuse_ratio",
    "conductor_loss_kwh",
    "unserved_kwh",
    "min_pantograph_voltage_v",
    "max_pantograph_voltage_v",
    "min_mean_useful_voltage_v",
    "train_time_below_umin1_s",
    "steps_in_voltage_collapse",
    "max_peak_power_kw",
    "max_rms_current_a",
    "max_utilisation",
    "rating_exceeded",
];

/// Figures of each substation, columns `<id>_<figure>`.
pub const SUBSTATION_FIGURES: [&str; 5] = [
    "energy_kwh",
    "peak_power_kw",
    "rms_current_a",
    "utilisation",
    "rating_exceeded",
];

/// Every column of a row for a network with `substations`.
pub fn columns(substations: &[String]) -> Vec<String> {
    let mut c: Vec<String> = KEY_COLUMNS.iter().map(|s| s.to_string()).collect();
    c.extend(SYSTEM_FIGURES.iter().map(|s| s.to_string()));
    for id in substations {
        c.extend(SUBSTATION_FIGURES.iter().map(|f| format!("{id}_{f}")));
    }
    c
}

/// `x` in shortest round-trip form; `-0` as `0`; non-finite as an empty cell.
pub fn number(x: f64) -> String {
    if !x.is_finite() {
        String::new()
    } else if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), number)
}

fn flag(b: bool) -> f64 {
    if b { 1.0 } else { 0.0 }
}

/// The figures of a finished scenario: [`SYSTEM_FIGURES`] then [`SUBSTATION_FIGURES`] for
/// each of `substations`.
pub fn figures(s: &StudySummary, substations: &[String], rms_window_s: f64) -> Vec<String> {
    let mut out: Vec<String> = [
        s.services_run as f64,
        s.services_completed as f64,
        s.punctual_share,
        s.mean_terminal_delay_s,
        s.max_terminal_delay_s,
        s.conflicts as f64,
        s.total_held_time_s,
        s.train_km,
    ]
    .into_iter()
    .map(number)
    .collect();
    let Some(e) = &s.electrical else {
        out.extend((8..SYSTEM_FIGURES.len()).map(|_| String::new()));
        out.extend(
            substations
                .iter()
                .flat_map(|_| SUBSTATION_FIGURES.iter().map(|_| String::new())),
        );
        return out;
    };
    let en = &e.energy;
    let v = &e.voltage;
    let in_service = || e.substations.iter().filter(|x| x.in_service);
    let rms = |x: &crate::study::electrical::SubstationSummary| {
        x.current.window(rms_window_s).map(|w| w.max_rms_current_a)
    };
    let rated: Vec<_> = in_service().filter_map(|x| x.rating.as_ref()).collect();
    let max = |it: &mut dyn Iterator<Item = f64>| {
        it.fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    out.extend(
        [
            Some(en.substation_source_kwh),
            // Drawn less returned to the grid (reversible substations, MVDC stations).
            Some(en.substation_source_kwh - en.regen_returned_kwh),
            Some(en.source_per_train_km_kwh),
            Some(en.regen_offered_kwh),
            Some(en.regen_reused_kwh),
            Some(en.regen_returned_kwh),
            Some(en.regen_burned_kwh),
            (en.regen_offered_kwh > 0.0).then(|| en.regen_reused_kwh / en.regen_offered_kwh),
            Some(en.conductor_loss_kwh),
            Some(en.unserved_kwh),
            v.min_pantograph_voltage_v
                .is_finite()
                .then_some(v.min_pantograph_voltage_v),
            v.max_pantograph_voltage_v
                .is_finite()
                .then_some(v.max_pantograph_voltage_v),
            v.min_train_mean_useful_voltage_v,
            Some(v.train_time_below_umin1_s),
            Some(e.steps_in_voltage_collapse as f64),
            max(&mut in_service().map(|x| x.power.peak_power_kw)),
            max(&mut in_service().filter_map(rms)),
            max(&mut rated.iter().map(|r| r.governing.utilisation)),
            (!rated.is_empty()).then(|| flag(rated.iter().any(|r| !r.pass))),
        ]
        .into_iter()
        .map(opt),
    );
    for id in substations {
        match e.substations.iter().find(|x| &x.id == id && x.in_service) {
            None => out.extend(SUBSTATION_FIGURES.iter().map(|_| String::new())),
            Some(x) => {
                let r = x.rating.as_ref();
                out.extend(
                    [
                        Some(x.power.energy_delivered_kwh),
                        Some(x.power.peak_power_kw),
                        rms(x),
                        r.map(|r| r.governing.utilisation),
                        r.map(|r| flag(!r.pass)),
                    ]
                    .into_iter()
                    .map(opt),
                );
            }
        }
    }
    out
}

/// The key cells of scenario `s` with its status and error message.
pub fn key(plan: &SweepPlan, scenario: u64, error: Option<&str>) -> Vec<String> {
    let d = &plan.dims;
    let (point, rep) = d.split(scenario);
    let c = d.coordinates(point);
    vec![
        scenario.to_string(),
        point.to_string(),
        rep.to_string(),
        d.headway_s[c.headway].map_or(String::new(), number),
        d.disturbance[c.disturbance].clone(),
        d.outage[c.outage].clone(),
        d.substation_type[c.substation_type].clone(),
        d.rolling_stock[c.rolling_stock].clone(),
        if error.is_some() { "failed" } else { "ok" }.into(),
        error.unwrap_or_default().replace(['\n', '\r'], " "),
    ]
}

/// One CSV record (quoted as needed), ending in `\n`.
pub fn encode(cells: &[String]) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(cells).expect("writing to memory");
    w.into_inner().expect("writing to memory")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_and_zero_has_no_sign() {
        assert_eq!(number(-0.0), "0");
        assert_eq!(number(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(number(f64::NAN), "");
        assert_eq!(number(1500.0), "1500");
        let x = 1_234.567_890_123_f64;
        assert_eq!(number(x).parse::<f64>().unwrap(), x);
    }

    #[test]
    fn records_are_quoted_and_end_in_a_newline() {
        let cells = vec!["1".to_string(), "a,b".into(), String::new()];
        assert_eq!(encode(&cells), b"1,\"a,b\",\n");
        let c = columns(&["SS01".into()]);
        assert_eq!(c.len(), KEY_COLUMNS.len() + SYSTEM_FIGURES.len() + 5);
        assert_eq!(c.last().unwrap(), "SS01_rating_exceeded");
    }
}
