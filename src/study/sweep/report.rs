//! `summary.json`, the plots of each figure against headway with P5-P95 bands, and the
//! summary printed on the terminal.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::SweepError;
use super::aggregate::{ContingencyGroup, PointResult, Stats, contingency};
use super::plan::{Coordinates, Dimensions, Manifest};
use super::row::SYSTEM_FIGURES;
use crate::metrics::SupplyVoltageLimits;
use crate::report::{self, Chart, Series};

/// How the random numbers were drawn, as written in `summary.json`.
pub const SEEDING: &str = "ChaCha20 (rand_chacha::ChaCha20Rng): key = master seed as 8 little-endian bytes then 24 zero bytes; stream = scenario index (repetition index with common_random_numbers); scenario = point * repetitions + repetition";

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubstationPoint {
    pub id: String,
    /// Out of service in every scenario of the point.
    pub in_service: bool,
    /// Share of the point's scenarios whose rating assessment fails (absent: no rating).
    pub rating_exceedance_probability: Option<f64>,
    pub energy_kwh: Option<Stats>,
    pub peak_power_kw: Option<Stats>,
    pub rms_current_a: Option<Stats>,
    pub utilisation: Option<Stats>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointSummary {
    pub point: u64,
    pub headway_s: Option<f64>,
    pub disturbance: String,
    pub outage: String,
    pub substation_type: String,
    pub rolling_stock: String,
    pub scenarios: usize,
    pub failed: usize,
    /// Share of scenarios where some substation fails its rating.
    pub rating_exceedance_probability: Option<f64>,
    /// Statistics of every scenario-wide figure.
    pub figures: std::collections::BTreeMap<&'static str, Option<Stats>>,
    pub substations: Vec<SubstationPoint>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepSummary {
    pub sweep: String,
    pub railflow_version: String,
    pub fingerprint: String,
    pub seed: u64,
    pub seeding: &'static str,
    pub common_random_numbers: bool,
    pub repetitions: u32,
    pub rms_window_s: f64,
    pub scenarios: u64,
    pub completed: u64,
    pub failed: u64,
    pub missing: u64,
    pub dimensions: Dimensions,
    pub points: Vec<PointSummary>,
    /// Per combination of the other dimensions, the outage case that loads each
    /// substation most (when the sweep has outage cases and a base case).
    pub contingency: Vec<ContingencyGroup>,
}

impl SweepSummary {
    pub fn new(
        m: &Manifest,
        results: &[PointResult],
        present: u64,
        failed: u64,
        missing: u64,
    ) -> Self {
        let d = &m.dimensions;
        let points = results
            .iter()
            .map(|r| {
                let c = r.coords;
                PointSummary {
                    point: r.point,
                    headway_s: d.headway_s[c.headway],
                    disturbance: d.disturbance[c.disturbance].clone(),
                    outage: d.outage[c.outage].clone(),
                    substation_type: d.substation_type[c.substation_type].clone(),
                    rolling_stock: d.rolling_stock[c.rolling_stock].clone(),
                    scenarios: r.scenarios,
                    failed: r.failed,
                    rating_exceedance_probability: r.system("rating_exceeded").map(|s| s.mean),
                    figures: SYSTEM_FIGURES
                        .iter()
                        .zip(&r.figures)
                        .map(|(f, s)| (*f, *s))
                        .collect(),
                    substations: m
                        .substations
                        .iter()
                        .enumerate()
                        .map(|(k, id)| SubstationPoint {
                            id: id.clone(),
                            in_service: !d.outage_ids[c.outage].contains(id),
                            rating_exceedance_probability: r
                                .substation(k, "rating_exceeded")
                                .map(|s| s.mean),
                            energy_kwh: r.substation(k, "energy_kwh").copied(),
                            peak_power_kw: r.substation(k, "peak_power_kw").copied(),
                            rms_current_a: r.substation(k, "rms_current_a").copied(),
                            utilisation: r.substation(k, "utilisation").copied(),
                        })
                        .collect(),
                }
            })
            .collect();
        SweepSummary {
            sweep: m.sweep.clone(),
            railflow_version: m.railflow_version.clone(),
            fingerprint: m.fingerprint.clone(),
            seed: m.seed,
            seeding: SEEDING,
            common_random_numbers: m.common_random_numbers,
            repetitions: d.repetitions,
            rms_window_s: m.rms_window_s,
            scenarios: m.scenarios,
            completed: present - failed,
            failed,
            missing,
            dimensions: d.clone(),
            points,
            contingency: contingency(m, results),
        }
    }
}

/// The points grouped by everything but headway, each group in headway order.
fn curves<'a>(m: &Manifest, results: &'a [PointResult]) -> Vec<(String, Vec<&'a PointResult>)> {
    let d = &m.dimensions;
    let mut groups: Vec<(Coordinates, Vec<&PointResult>)> = Vec::new();
    for r in results {
        let key = Coordinates {
            headway: 0,
            ..r.coords
        };
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(r),
            None => groups.push((key, vec![r])),
        }
    }
    groups
        .into_iter()
        .map(|(c, mut pts)| {
            pts.sort_by(|a, b| {
                let h = |p: &PointResult| d.headway_s[p.coords.headway].unwrap_or(f64::NAN);
                h(a).total_cmp(&h(b))
            });
            let mut parts = Vec::new();
            if d.rolling_stock.len() > 1 {
                parts.push(d.rolling_stock[c.rolling_stock].clone());
            }
            if d.substation_type.len() > 1 {
                parts.push(d.substation_type[c.substation_type].clone());
            }
            if d.outage.len() > 1 {
                parts.push(format!("out: {}", d.outage[c.outage]));
            }
            if d.disturbance.len() > 1 {
                parts.push(d.disturbance[c.disturbance].clone());
            }
            (parts.join(", "), pts)
        })
        .collect()
}

/// Most curves on one chart (the palette's size).
const MAX_CURVES: usize = 10;

/// A chart of one statistic `get` against headway: per curve the P50 line and the P5-P95
/// band (`band` false: the mean only, e.g. for a probability).
fn chart(
    m: &Manifest,
    curves: &[(String, Vec<&PointResult>)],
    title: &str,
    y_label: &str,
    get: &dyn Fn(&PointResult) -> Option<Stats>,
    band: bool,
) -> Chart {
    let d = &m.dimensions;
    let shown = curves.len().min(MAX_CURVES);
    let title = if curves.len() > shown {
        format!("{title} (first {shown} of {} cases)", curves.len())
    } else {
        title.to_owned()
    };
    let what = if band { "P50, P5-P95 band" } else { "mean" };
    let mut c = Chart::new(format!("{title}: {what}"), "headway (s)", y_label);
    for (label, pts) in curves.iter().take(shown) {
        let xy = |f: &dyn Fn(&Stats) -> f64| -> Vec<(f64, f64)> {
            pts.iter()
                .filter_map(|p| Some((d.headway_s[p.coords.headway]?, f(&get(p)?))))
                .collect()
        };
        let name = if label.is_empty() {
            if band { "P50" } else { "mean" }.to_string()
        } else {
            label.clone()
        };
        if band {
            c = c.with_series(Series::band("", &xy(&|s| s.p5), &xy(&|s| s.p95)));
            c = c.with_series(Series::line(name, xy(&|s| s.p50)));
        } else {
            c = c.with_series(Series::line(name, xy(&|s| s.mean)));
        }
    }
    c
}

/// The SVG plots, when the sweep has at least two headways.
pub fn write_plots(
    m: &Manifest,
    results: &[PointResult],
    out: &Path,
) -> Result<Vec<PathBuf>, SweepError> {
    let headways = m
        .dimensions
        .headway_s
        .iter()
        .filter(|h| h.is_some())
        .count();
    if headways < 2 || m.substations.is_empty() {
        return Ok(Vec::new());
    }
    let groups = curves(m, results);
    let sys = |name: &'static str| move |p: &PointResult| p.system(name).copied();
    let mut written = Vec::new();
    let mut write = |file: &str, chart: Chart| -> Result<(), SweepError> {
        let path = out.join(file);
        report::write_svg_atomic(&path, &chart)?;
        written.push(path);
        Ok(())
    };
    write(
        "peak_power_vs_headway.svg",
        chart(
            m,
            &groups,
            "Highest substation peak power",
            "power (kW)",
            &sys("max_peak_power_kw"),
            true,
        ),
    )?;
    write(
        "rms_current_vs_headway.svg",
        chart(
            m,
            &groups,
            &format!("Highest substation RMS current over {} s", m.rms_window_s),
            "current (A)",
            &sys("max_rms_current_a"),
            true,
        ),
    )?;
    let mut v = chart(
        m,
        &groups,
        "Lowest pantograph voltage",
        "voltage (V)",
        &sys("min_pantograph_voltage_v"),
        true,
    );
    if let Some(l) = m
        .nominal_voltage_v
        .and_then(SupplyVoltageLimits::for_nominal)
    {
        v = v
            .with_reference_line(format!("Umin1 {} V", l.umin1_v), l.umin1_v)
            .with_reference_line(format!("Umin2 {} V", l.umin2_v), l.umin2_v);
    }
    write("min_voltage_vs_headway.svg", v)?;
    write(
        "energy_vs_headway.svg",
        chart(
            m,
            &groups,
            "Energy drawn by the substations",
            "energy (kWh)",
            &sys("substation_source_kwh"),
            true,
        ),
    )?;
    write(
        "regen_reuse_vs_headway.svg",
        chart(
            m,
            &groups,
            "Regenerated energy reused by other trains",
            "share of regenerated energy",
            &sys("regen_reuse_ratio"),
            true,
        ),
    )?;
    if m.rated.iter().any(|r| *r) {
        write(
            "rating_exceedance_vs_headway.svg",
            chart(
                m,
                &groups,
                "Probability that some substation exceeds its rating",
                "probability",
                &sys("rating_exceeded"),
                false,
            ),
        )?;
    }
    // Each substation's peak power for the first case (e.g. the base case).
    if let Some((label, pts)) = groups.first() {
        let d = &m.dimensions;
        let title = if label.is_empty() {
            "Peak power per substation: P50, P5-P95 band".to_string()
        } else {
            format!("Peak power per substation ({label}): P50, P5-P95 band")
        };
        let mut c = Chart::new(title, "headway (s)", "power (kW)");
        for (k, id) in m.substations.iter().enumerate().take(MAX_CURVES) {
            let xy = |f: &dyn Fn(&Stats) -> f64| -> Vec<(f64, f64)> {
                pts.iter()
                    .filter_map(|p| {
                        Some((
                            d.headway_s[p.coords.headway]?,
                            f(p.substation(k, "peak_power_kw")?),
                        ))
                    })
                    .collect()
            };
            c = c
                .with_series(Series::band("", &xy(&|s| s.p5), &xy(&|s| s.p95)))
                .with_series(Series::line(id.clone(), xy(&|s| s.p50)));
        }
        write("substation_peak_power_vs_headway.svg", c)?;
    }
    Ok(written)
}

fn fmt(x: Option<f64>, decimals: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.decimals$}"))
}

/// Most points listed on the terminal.
const MAX_LISTED: usize = 40;

/// The sweep summary as a compact table for the terminal.
pub fn format_sweep_summary(s: &SweepSummary) -> String {
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("  {k:<28} {v}\n"));
    line("sweep", s.sweep.clone());
    line(
        "scenarios",
        format!(
            "{} ({} points x {} repetitions): {} completed, {} failed, {} missing",
            s.scenarios,
            s.points.len(),
            s.repetitions,
            s.completed,
            s.failed,
            s.missing
        ),
    );
    line(
        "seed",
        format!(
            "{} (ChaCha20, stream per {})",
            s.seed,
            if s.common_random_numbers {
                "repetition"
            } else {
                "scenario"
            }
        ),
    );
    out.push_str(&format!(
        "\n  {:>5} {:>9} {:<24} {:>10} {:>10} {:>9} {:>9} {:>7} {:>7}\n",
        "point",
        "headway s",
        "case",
        "peak kW 50",
        "peak kW 95",
        "Umin V 5",
        "kWh mean",
        "reuse",
        "P(exc)"
    ));
    for p in s.points.iter().take(MAX_LISTED) {
        let f = |n: &str| p.figures.get(n).copied().flatten();
        let mut case: Vec<&str> = Vec::new();
        let d = &s.dimensions;
        if d.rolling_stock.len() > 1 {
            case.push(&p.rolling_stock);
        }
        if d.substation_type.len() > 1 {
            case.push(&p.substation_type);
        }
        if d.outage.len() > 1 {
            case.push(&p.outage);
        }
        if d.disturbance.len() > 1 {
            case.push(&p.disturbance);
        }
        let mut case = case.join(", ");
        if case.chars().count() > 24 {
            case = case.chars().take(23).collect::<String>() + "~";
        }
        out.push_str(&format!(
            "  {:>5} {:>9} {:<24} {:>10} {:>10} {:>9} {:>9} {:>7} {:>7}\n",
            p.point,
            p.headway_s.map_or("-".into(), |h| format!("{h}")),
            case,
            fmt(f("max_peak_power_kw").map(|s| s.p50), 0),
            fmt(f("max_peak_power_kw").map(|s| s.p95), 0),
            fmt(f("min_pantograph_voltage_v").map(|s| s.p5), 0),
            fmt(f("substation_source_kwh").map(|s| s.mean), 0),
            fmt(f("regen_reuse_ratio").map(|s| s.mean), 3),
            fmt(p.rating_exceedance_probability, 2),
        ));
    }
    if s.points.len() > MAX_LISTED {
        out.push_str(&format!(
            "  ... {} more points in points.csv\n",
            s.points.len() - MAX_LISTED
        ));
    }
    for g in s.contingency.iter().take(3) {
        out.push_str(&format!(
            "\n  worst outage case per substation{} (means over repetitions)\n",
            g.headway_s
                .map_or(String::new(), |h| format!(" at {h} s headway"))
        ));
        out.push_str(&format!(
            "  {:<10} {:>12} {:<14} {:>12} {:>8} {:<14} {:>9}\n",
            "substation", "base peak kW", "worst case", "peak kW", "rise", "worst RMS case", "rise"
        ));
        for sub in &g.substations {
            out.push_str(&format!(
                "  {:<10} {:>12} {:<14} {:>12} {:>8} {:<14} {:>9}\n",
                sub.id,
                fmt(sub.peak_power_kw.base, 0),
                sub.peak_power_kw.worst_case.clone().unwrap_or("-".into()),
                fmt(sub.peak_power_kw.worst, 0),
                sub.peak_power_kw
                    .rise_pct
                    .map_or("-".into(), |r| format!("{r:+.0} %")),
                sub.rms_current_a.worst_case.clone().unwrap_or("-".into()),
                sub.rms_current_a
                    .rise_pct
                    .map_or("-".into(), |r| format!("{r:+.0} %")),
            ));
        }
    }
    if s.contingency.len() > 3 {
        out.push_str(&format!(
            "  ... {} more cases in contingency.csv\n",
            s.contingency.len() - 3
        ));
    }
    out
}
