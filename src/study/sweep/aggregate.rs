//! Aggregation per sweep point: statistics of every figure over the point's scenarios,
//! the N-1 comparison against the base case, and the tables that hold them.
//!
//! Statistics of `n` values: mean; sample standard deviation (n - 1 in the denominator, 0
//! for one value); min and max; percentiles P5, P50, P95 by linear interpolation between
//! order statistics (the "type 7" definition of Hyndman and Fan, numpy's default). Sums
//! run in scenario order, so a result does not depend on how scenarios were scheduled.
//! The mean of a 0/1 figure (`rating_exceeded`) is the share of scenarios where it is 1:
//! the exceedance probability.

use serde::Serialize;

use super::plan::{Coordinates, Manifest};
use super::row::{KEY_COLUMNS, SUBSTATION_FIGURES, SYSTEM_FIGURES};

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub p5: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

/// Percentile `q` (0..=1) of sorted `x` by linear interpolation (type 7).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

impl Stats {
    /// Statistics of `values` (in scenario order); `None` for none.
    pub fn of(values: &[f64]) -> Option<Stats> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = if n > 1 {
            (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64).sqrt()
        } else {
            0.0
        };
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        Some(Stats {
            n,
            mean,
            std,
            min: sorted[0],
            p5: percentile(&sorted, 0.05),
            p50: percentile(&sorted, 0.5),
            p95: percentile(&sorted, 0.95),
            max: sorted[n - 1],
        })
    }
}

/// The results of one point.
#[derive(Debug, Clone, PartialEq)]
pub struct PointResult {
    pub point: u64,
    pub coords: Coordinates,
    /// Scenarios of the point found (ok or failed).
    pub scenarios: usize,
    pub failed: usize,
    /// One per figure column: [`SYSTEM_FIGURES`], then [`SUBSTATION_FIGURES`] per
    /// substation.
    pub figures: Vec<Option<Stats>>,
}

impl PointResult {
    pub fn system(&self, name: &str) -> Option<&Stats> {
        let i = SYSTEM_FIGURES.iter().position(|f| *f == name)?;
        self.figures[i].as_ref()
    }

    /// Figure `name` of substation number `k`.
    pub fn substation(&self, k: usize, name: &str) -> Option<&Stats> {
        let i = SUBSTATION_FIGURES.iter().position(|f| *f == name)?;
        self.figures[SYSTEM_FIGURES.len() + k * SUBSTATION_FIGURES.len() + i].as_ref()
    }
}

/// Collects the rows of one point at a time (rows come in scenario order, so each point's
/// rows are consecutive).
pub struct Aggregator<'a> {
    manifest: &'a Manifest,
    current: Option<(u64, usize, usize, Vec<Vec<f64>>)>,
    pub results: Vec<PointResult>,
}

impl<'a> Aggregator<'a> {
    pub fn new(manifest: &'a Manifest) -> Self {
        Aggregator {
            manifest,
            current: None,
            results: Vec::new(),
        }
    }

    fn figure_count(&self) -> usize {
        SYSTEM_FIGURES.len() + SUBSTATION_FIGURES.len() * self.manifest.substations.len()
    }

    /// Adds one row (its cells as in `scenarios.csv`).
    pub fn add(&mut self, cells: &csv::StringRecord) -> Result<(), String> {
        let expect = KEY_COLUMNS.len() + self.figure_count();
        if cells.len() != expect {
            return Err(format!(
                "a row has {} cells, expected {expect}",
                cells.len()
            ));
        }
        let point: u64 = cells[1]
            .parse()
            .map_err(|_| format!("bad point index {:?}", &cells[1]))?;
        if self.current.as_ref().is_some_and(|c| c.0 != point) {
            self.finish_point();
        }
        let n = self.figure_count();
        let cur = self
            .current
            .get_or_insert_with(|| (point, 0, 0, vec![Vec::new(); n]));
        cur.1 += 1;
        if &cells[8] != "ok" {
            cur.2 += 1;
            return Ok(());
        }
        for (k, cell) in cells.iter().skip(KEY_COLUMNS.len()).enumerate() {
            if cell.is_empty() {
                continue;
            }
            let v: f64 = cell.parse().map_err(|_| {
                format!(
                    "bad number {cell:?} in column {}",
                    self.manifest.columns[KEY_COLUMNS.len() + k]
                )
            })?;
            cur.3[k].push(v);
        }
        Ok(())
    }

    fn finish_point(&mut self) {
        if let Some((point, scenarios, failed, values)) = self.current.take() {
            self.results.push(PointResult {
                point,
                coords: self.manifest.dimensions.coordinates(point),
                scenarios,
                failed,
                figures: values.iter().map(|v| Stats::of(v)).collect(),
            });
        }
    }

    pub fn finish(mut self) -> Vec<PointResult> {
        self.finish_point();
        self.results
    }
}

/// The labels of a point's coordinates.
pub fn labels(m: &Manifest, c: Coordinates) -> [String; 5] {
    let d = &m.dimensions;
    [
        d.headway_s[c.headway].map_or(String::new(), super::row::number),
        d.disturbance[c.disturbance].clone(),
        d.outage[c.outage].clone(),
        d.substation_type[c.substation_type].clone(),
        d.rolling_stock[c.rolling_stock].clone(),
    ]
}

/// `points.csv`, one row per (point, figure): the statistics of each figure, scenario-wide
/// figures first (empty `substation`), then each substation's.
pub fn points_rows(m: &Manifest, results: &[PointResult]) -> Vec<Vec<String>> {
    let header = [
        "point",
        "headway_s",
        "disturbance",
        "outage",
        "substation_type",
        "rolling_stock",
        "scenarios",
        "failed",
        "substation",
        "figure",
        "n",
        "mean",
        "std",
        "min",
        "p5",
        "p50",
        "p95",
        "max",
    ];
    let mut rows = vec![header.map(String::from).to_vec()];
    let num = super::row::number;
    for r in results {
        let l = labels(m, r.coords);
        let mut push = |substation: &str, figure: &str, s: Option<&Stats>| {
            let mut row = vec![r.point.to_string()];
            row.extend(l.iter().cloned());
            row.extend([
                r.scenarios.to_string(),
                r.failed.to_string(),
                substation.to_owned(),
                figure.to_owned(),
            ]);
            match s {
                Some(s) => row.extend([
                    s.n.to_string(),
                    num(s.mean),
                    num(s.std),
                    num(s.min),
                    num(s.p5),
                    num(s.p50),
                    num(s.p95),
                    num(s.max),
                ]),
                None => row.extend(
                    ["0".to_string()]
                        .into_iter()
                        .chain((0..7).map(|_| String::new())),
                ),
            }
            rows.push(row);
        };
        for (i, f) in SYSTEM_FIGURES.iter().enumerate() {
            push("", f, r.figures[i].as_ref());
        }
        for (k, id) in m.substations.iter().enumerate() {
            for (i, f) in SUBSTATION_FIGURES.iter().enumerate() {
                push(
                    id,
                    f,
                    r.figures[SYSTEM_FIGURES.len() + k * SUBSTATION_FIGURES.len() + i].as_ref(),
                );
            }
        }
    }
    rows
}

/// The worst outage case for one substation and one figure (means over the repetitions).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstCase {
    /// The base case's mean.
    pub base: Option<f64>,
    /// The outage case with the highest mean, and that mean.
    pub worst_case: Option<String>,
    pub worst: Option<f64>,
    /// `100 (worst / base - 1)`.
    pub rise_pct: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubstationContingency {
    pub id: String,
    pub peak_power_kw: WorstCase,
    pub rms_current_a: WorstCase,
    pub utilisation: WorstCase,
    /// Highest probability of exceeding the rating over the outage cases.
    pub rating_exceedance_probability: WorstCase,
}

/// The N-1 (and other outage) comparison for one combination of the other dimensions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContingencyGroup {
    pub headway_s: Option<f64>,
    pub disturbance: String,
    pub substation_type: String,
    pub rolling_stock: String,
    pub base_point: u64,
    pub substations: Vec<SubstationContingency>,
}

/// For every combination of the other dimensions with its base case (no extra outage):
/// per substation, the outage case (among those keeping it in service) that loads it most.
pub fn contingency(m: &Manifest, results: &[PointResult]) -> Vec<ContingencyGroup> {
    let d = &m.dimensions;
    let Some(base_outage) = d.base_outage() else {
        return Vec::new();
    };
    if d.outage.len() < 2 {
        return Vec::new();
    }
    let by_point = |p: u64| results.iter().find(|r| r.point == p);
    let mut groups = Vec::new();
    for r in results.iter().filter(|r| r.coords.outage == base_outage) {
        let mut subs = Vec::new();
        for (k, id) in m.substations.iter().enumerate() {
            let worst = |figure: &str| {
                let base = r.substation(k, figure).map(|s| s.mean);
                let mut best: Option<(String, f64)> = None;
                for (o, ids) in d.outage_ids.iter().enumerate() {
                    if o == base_outage || ids.contains(id) {
                        continue;
                    }
                    let p = d.point(Coordinates {
                        outage: o,
                        ..r.coords
                    });
                    if let Some(v) = by_point(p)
                        .and_then(|x| x.substation(k, figure))
                        .map(|s| s.mean)
                        && best.as_ref().is_none_or(|b| v > b.1)
                    {
                        best = Some((d.outage[o].clone(), v));
                    }
                }
                WorstCase {
                    base,
                    rise_pct: match (base, &best) {
                        (Some(b), Some((_, w))) if b > 0.0 => Some(100.0 * (w / b - 1.0)),
                        _ => None,
                    },
                    worst_case: best.as_ref().map(|b| b.0.clone()),
                    worst: best.map(|b| b.1),
                }
            };
            subs.push(SubstationContingency {
                id: id.clone(),
                peak_power_kw: worst("peak_power_kw"),
                rms_current_a: worst("rms_current_a"),
                utilisation: worst("utilisation"),
                rating_exceedance_probability: worst("rating_exceeded"),
            });
        }
        groups.push(ContingencyGroup {
            headway_s: d.headway_s[r.coords.headway],
            disturbance: d.disturbance[r.coords.disturbance].clone(),
            substation_type: d.substation_type[r.coords.substation_type].clone(),
            rolling_stock: d.rolling_stock[r.coords.rolling_stock].clone(),
            base_point: r.point,
            substations: subs,
        });
    }
    groups
}

/// `contingency.csv`: one row per (group, substation).
pub fn contingency_rows(groups: &[ContingencyGroup]) -> Vec<Vec<String>> {
    let num = |x: Option<f64>| x.map_or(String::new(), super::row::number);
    let mut rows = vec![
        [
            "base_point",
            "headway_s",
            "disturbance",
            "substation_type",
            "rolling_stock",
            "substation",
            "base_peak_power_kw",
            "worst_peak_power_case",
            "worst_peak_power_kw",
            "peak_power_rise_pct",
            "base_rms_current_a",
            "worst_rms_current_case",
            "worst_rms_current_a",
            "rms_current_rise_pct",
            "base_utilisation",
            "worst_utilisation_case",
            "worst_utilisation",
            "base_rating_exceedance_probability",
            "worst_rating_exceedance_case",
            "worst_rating_exceedance_probability",
        ]
        .map(String::from)
        .to_vec(),
    ];
    for g in groups {
        for s in &g.substations {
            let mut row = vec![
                g.base_point.to_string(),
                num(g.headway_s),
                g.disturbance.clone(),
                g.substation_type.clone(),
                g.rolling_stock.clone(),
                s.id.clone(),
            ];
            for (w, with_rise) in [
                (&s.peak_power_kw, true),
                (&s.rms_current_a, true),
                (&s.utilisation, false),
                (&s.rating_exceedance_probability, false),
            ] {
                row.push(num(w.base));
                row.push(w.worst_case.clone().unwrap_or_default());
                row.push(num(w.worst));
                if with_rise {
                    row.push(num(w.rise_pct));
                }
            }
            rows.push(row);
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_follow_the_documented_definitions() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0, 5.0]).unwrap();
        assert_eq!((s.n, s.mean, s.min, s.max), (5, 3.0, 1.0, 5.0));
        assert!((s.std - 2.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.p50, 3.0);
        assert!((s.p5 - 1.2).abs() < 1e-12 && (s.p95 - 4.8).abs() < 1e-12);
        let one = Stats::of(&[7.0]).unwrap();
        assert_eq!((one.std, one.p5, one.p95), (0.0, 7.0, 7.0));
        assert!(Stats::of(&[]).is_none());
        assert_eq!(percentile(&[0.0, 10.0], 0.25), 2.5);
    }
}
