//! A sweep file loaded with its base study and checked against it, and the enumeration of
//! its scenarios: scenario index -> (point, repetition) -> the changed study to run.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::random::{DisturbanceModel, scenario_rng};
use crate::input::{InputError, Problems, Validate, load_file, load_file_checked};
use crate::model::{
    Electrical, MAX_SCENARIOS, RollingStock, Study, SubstationType, SupplySpec, Sweep,
};
use crate::traffic::graph::LoadedStudy;

/// Version of the part-file and manifest layout; parts of another layout are refused.
pub const FORMAT_VERSION: u32 = 1;

/// The dimensions of a sweep, fastest-varying last: rolling stock, substation type,
/// outage case, disturbance model, headway. Point `p` has the mixed-radix digits of `p` in
/// that order; scenario `s` is repetition `s % repetitions` of point `s / repetitions`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dimensions {
    /// `null` keeps the timetable's headways.
    pub headway_s: Vec<Option<f64>>,
    pub disturbance: Vec<String>,
    pub outage: Vec<String>,
    /// The element ids each outage case takes out (besides the base study's own).
    pub outage_ids: Vec<Vec<String>>,
    pub substation_type: Vec<String>,
    pub rolling_stock: Vec<String>,
    pub repetitions: u32,
}

/// Where a point sits in each dimension (indices into [`Dimensions`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Coordinates {
    pub rolling_stock: usize,
    pub substation_type: usize,
    pub outage: usize,
    pub disturbance: usize,
    pub headway: usize,
}

impl Dimensions {
    fn sizes(&self) -> [usize; 5] {
        [
            self.rolling_stock.len(),
            self.substation_type.len(),
            self.outage.len(),
            self.disturbance.len(),
            self.headway_s.len(),
        ]
    }

    pub fn points(&self) -> u64 {
        self.sizes().iter().map(|&n| n as u64).product()
    }

    pub fn scenarios(&self) -> u64 {
        self.points() * u64::from(self.repetitions)
    }

    /// `(point, repetition)` of scenario `s`.
    pub fn split(&self, scenario: u64) -> (u64, u32) {
        let r = u64::from(self.repetitions);
        (scenario / r, (scenario % r) as u32)
    }

    pub fn coordinates(&self, point: u64) -> Coordinates {
        let mut digits = [0usize; 5];
        let mut rest = point;
        for (d, &n) in digits.iter_mut().zip(&self.sizes()).rev() {
            *d = (rest % n as u64) as usize;
            rest /= n as u64;
        }
        Coordinates {
            rolling_stock: digits[0],
            substation_type: digits[1],
            outage: digits[2],
            disturbance: digits[3],
            headway: digits[4],
        }
    }

    pub fn point(&self, c: Coordinates) -> u64 {
        let digits = [
            c.rolling_stock,
            c.substation_type,
            c.outage,
            c.disturbance,
            c.headway,
        ];
        digits
            .iter()
            .zip(&self.sizes())
            .fold(0u64, |acc, (&d, &n)| acc * n as u64 + d as u64)
    }

    /// The outage case with nothing more out, if the sweep has one.
    pub fn base_outage(&self) -> Option<usize> {
        self.outage_ids.iter().position(Vec::is_empty)
    }
}

/// What a part directory carries besides its rows, so that `railflow merge` needs nothing
/// but the parts: written as `manifest.json` beside `parts/`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub railflow_version: String,
    /// The sweep's `name`.
    pub sweep: String,
    /// The sweep file's stem: the default results folder is `results/<out_name>/`.
    pub out_name: String,
    /// FNV-1a 64 of the railflow version, the sweep and every input it reads.
    pub fingerprint: String,
    pub seed: u64,
    pub common_random_numbers: bool,
    pub scenarios: u64,
    pub dimensions: Dimensions,
    /// Substation ids of the network, in file order (empty without electrical data).
    pub substations: Vec<String>,
    /// Substations with a rating (whose exceedance is assessed).
    pub rated: Vec<bool>,
    pub nominal_voltage_v: Option<f64>,
    pub rms_window_s: f64,
    pub columns: Vec<String>,
}

/// A sweep ready to run.
#[derive(Debug, Clone)]
pub struct SweepPlan {
    pub path: PathBuf,
    pub sweep: Sweep,
    /// The base study, its window as the sweep says and its trajectory output off.
    pub base: LoadedStudy,
    pub dims: Dimensions,
    pub fingerprint: String,
    /// Whether scenarios solve the power supply.
    pub electrical: bool,
    disturbances: Vec<Option<DisturbanceModel>>,
    substation_types: Vec<Option<SubstationType>>,
    stocks: Vec<BTreeMap<String, RollingStock>>,
    /// (pattern, period) pairs whose headway the grid replaces.
    headway_targets: Vec<(usize, usize)>,
}

/// 64-bit FNV-1a, a stable hash (the standard library's is not stable across releases).
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(pub u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub fn write_json<T: Serialize>(&mut self, value: &T) {
        let bytes = serde_json::to_vec(value).expect("inputs serialize");
        self.write(&(bytes.len() as u64).to_le_bytes());
        self.write(&bytes);
    }
}

fn outage_label(ids: &[String]) -> String {
    if ids.is_empty() {
        "none".into()
    } else {
        ids.join("+")
    }
}

fn type_label(t: &SubstationType) -> String {
    if let Some(l) = &t.label {
        return l.clone();
    }
    let kind = if t.diode.is_some() {
        "diode"
    } else if t.reversible.is_some() {
        "reversible"
    } else if t.mvdc_converter.is_some() {
        "mvdc converter"
    } else {
        "as built"
    };
    if t.substations.is_empty() {
        kind.into()
    } else {
        format!("{kind} ({})", t.substations.join("+"))
    }
}

fn stem(path: &str) -> String {
    Path::new(path)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.to_owned())
}

/// The supply of a substation now `spec`, changed to type `t` (`Err`: what is missing).
pub fn changed_supply(spec: &SupplySpec, t: &SubstationType) -> Result<SupplySpec, String> {
    let (own_e, own_rs) = match *spec {
        SupplySpec::Diode {
            no_load_v,
            internal_resistance_ohm,
        }
        | SupplySpec::Reversible {
            no_load_v,
            internal_resistance_ohm,
            ..
        } => (no_load_v, internal_resistance_ohm),
        SupplySpec::MvdcConverter {
            set_point_v,
            droop_ohm,
            ..
        } => (set_point_v, droop_ohm),
    };
    if let Some(d) = &t.diode {
        return Ok(SupplySpec::Diode {
            no_load_v: d.no_load_v.unwrap_or(own_e),
            internal_resistance_ohm: d.internal_resistance_ohm.unwrap_or(own_rs),
        });
    }
    if let Some(r) = &t.reversible {
        return Ok(SupplySpec::Reversible {
            no_load_v: r.no_load_v.unwrap_or(own_e),
            internal_resistance_ohm: r.internal_resistance_ohm.unwrap_or(own_rs),
            inverter_start_v: r.inverter_start_v,
            inverter_max_power_kw: r.inverter_max_power_kw,
            inverter_efficiency: r.inverter_efficiency,
        });
    }
    if let Some(m) = &t.mvdc_converter {
        let node = match (&m.mvdc_node, spec) {
            (Some(n), _) => n.clone(),
            (None, SupplySpec::MvdcConverter { mvdc_node, .. }) => mvdc_node.clone(),
            (None, _) => {
                return Err(
                    "needs \"mvdc_node\": the substation is not an MVDC converter already".into(),
                );
            }
        };
        return Ok(SupplySpec::MvdcConverter {
            mvdc_node: node,
            set_point_v: m.set_point_v,
            droop_ohm: m.droop_ohm,
            max_power_kw: m.max_power_kw,
            efficiency: m.efficiency,
        });
    }
    Ok(spec.clone())
}

/// Applies substation type `t` to `el` (every substation, or those `t` names).
fn apply_type(el: &mut Electrical, t: &SubstationType) -> Result<(), String> {
    for s in &mut el.substations {
        if t.substations.is_empty() || t.substations.contains(&s.id) {
            s.supply = changed_supply(&s.supply, t).map_err(|e| format!("{}: {e}", s.id))?;
        }
    }
    Ok(())
}

fn overlaps(from: u32, to: u32, window: (u32, u32)) -> bool {
    from < window.1 && to >= window.0
}

impl SweepPlan {
    /// Loads the sweep at `path`, its base study and the rolling stock alternatives, and
    /// checks the sweep against them; every problem is reported in the sweep file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let sweep: Sweep = load_file(path)?;
        let base_path = Study::resolve(path, &sweep.study);
        let mut base = LoadedStudy::load(&base_path)?;
        let mut alternatives: Vec<BTreeMap<String, RollingStock>> = Vec::new();
        for alt in &sweep.rolling_stock {
            let mut files = BTreeMap::new();
            for (id, file) in &alt.files {
                let stock: RollingStock = load_file(&Study::resolve(path, file))?;
                files.insert(id.clone(), stock);
            }
            alternatives.push(files);
        }
        let sweep: Sweep = load_file_checked(path, |s: &Sweep, p| {
            check_against_base(s, &base, &alternatives, p)
        })?;
        if let Some(start) = sweep.start {
            base.study.start = start;
        }
        if let Some(end) = sweep.end {
            base.study.end = end;
        }
        base.study.outputs.trajectory_interval_s = None;
        let electrical = base.network.electrical.is_some() && base.study.power_flow;
        let headway_targets = headway_targets(&sweep, &base);
        let dims = dimensions(&sweep, &base);
        let disturbances = if sweep.disturbances.is_empty() {
            vec![None]
        } else {
            sweep
                .disturbances
                .iter()
                .map(|d| Some(DisturbanceModel::new(d).expect("laws validated with the file")))
                .collect()
        };
        let substation_types = if sweep.substation_types.is_empty() {
            vec![None]
        } else {
            sweep.substation_types.iter().cloned().map(Some).collect()
        };
        if alternatives.is_empty() {
            alternatives.push(BTreeMap::new());
        }
        let mut h = Fnv1a::default();
        h.write(env!("CARGO_PKG_VERSION").as_bytes());
        h.write_json(&sweep);
        h.write_json(&base.study);
        h.write_json(&base.network);
        h.write_json(&base.timetable);
        h.write_json(&base.rolling_stock);
        h.write_json(&alternatives);
        Ok(SweepPlan {
            path: path.to_owned(),
            sweep,
            base,
            dims,
            fingerprint: format!("{:016x}", h.0),
            electrical,
            disturbances,
            substation_types,
            stocks: alternatives,
            headway_targets,
        })
    }

    pub fn scenarios(&self) -> u64 {
        self.dims.scenarios()
    }

    /// The sweep file's stem (the default results folder is `results/<stem>/`).
    pub fn out_name(&self) -> String {
        self.path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "sweep".into())
    }

    /// The random stream of scenario `s` (see [`super::random`]).
    pub fn stream(&self, scenario: u64) -> u64 {
        if self.sweep.common_random_numbers {
            u64::from(self.dims.split(scenario).1)
        } else {
            scenario
        }
    }

    /// The study that scenario `s` runs: the base study with its point's headway, outage
    /// case, substation type and rolling stock, and the delays its random stream draws.
    pub fn scenario_study(&self, scenario: u64) -> LoadedStudy {
        let (point, _) = self.dims.split(scenario);
        let c = self.dims.coordinates(point);
        let mut study = self.base.clone();
        if let Some(h) = self.dims.headway_s[c.headway] {
            for &(pattern, period) in &self.headway_targets {
                study.timetable.patterns[pattern].periods[period].headway_s = h;
            }
        }
        study
            .study
            .outages
            .extend(self.dims.outage_ids[c.outage].iter().cloned());
        if let (Some(t), Some(el)) = (
            &self.substation_types[c.substation_type],
            study.network.electrical.as_mut(),
        ) {
            apply_type(el, t).expect("checked when the sweep was loaded");
        }
        for (id, stock) in &self.stocks[c.rolling_stock] {
            study.rolling_stock.insert(id.clone(), stock.clone());
        }
        if let Some(model) = &self.disturbances[c.disturbance] {
            let mut rng = scenario_rng(self.sweep.seed, self.stream(scenario));
            let drawn = model.draw(&study.timetable, &mut rng);
            study.study.delays.extend(drawn);
        }
        study
    }

    /// The manifest of this sweep's part directories, for the given result columns.
    pub fn manifest(&self, columns: Vec<String>) -> Manifest {
        let el = self
            .base
            .network
            .electrical
            .as_ref()
            .filter(|_| self.electrical);
        Manifest {
            format: FORMAT_VERSION,
            railflow_version: env!("CARGO_PKG_VERSION").into(),
            sweep: self.sweep.name.clone(),
            out_name: self.out_name(),
            fingerprint: self.fingerprint.clone(),
            seed: self.sweep.seed,
            common_random_numbers: self.sweep.common_random_numbers,
            scenarios: self.scenarios(),
            dimensions: self.dims.clone(),
            substations: el
                .map(|e| e.substations.iter().map(|s| s.id.clone()).collect())
                .unwrap_or_default(),
            rated: el
                .map(|e| {
                    e.substations
                        .iter()
                        .map(|s| s.rated_power_kw.is_some() || s.rated_current_ka.is_some())
                        .collect()
                })
                .unwrap_or_default(),
            nominal_voltage_v: self.base.network.nominal_voltage_v,
            rms_window_s: self.sweep.rms_window_s,
            columns,
        }
    }
}

fn headway_targets(sweep: &Sweep, base: &LoadedStudy) -> Vec<(usize, usize)> {
    let Some(h) = &sweep.headway else {
        return Vec::new();
    };
    let window = (h.from.map_or(0, |t| t.0), h.to.map_or(u32::MAX, |t| t.0));
    let mut out = Vec::new();
    for (i, pattern) in base.timetable.patterns.iter().enumerate() {
        if !h.patterns.is_empty() && !h.patterns.contains(&pattern.id) {
            continue;
        }
        for (k, period) in pattern.periods.iter().enumerate() {
            if overlaps(period.from.0, period.to.0, window) {
                out.push((i, k));
            }
        }
    }
    out
}

fn outage_cases(sweep: &Sweep, base: &LoadedStudy) -> Vec<Vec<String>> {
    let Some(o) = &sweep.outages else {
        return vec![Vec::new()];
    };
    let mut cases: Vec<Vec<String>> = Vec::new();
    if o.n_minus_1 {
        cases.push(Vec::new());
        if let Some(el) = &base.network.electrical {
            for s in &el.substations {
                if !base.study.outages.contains(&s.id) {
                    cases.push(vec![s.id.clone()]);
                }
            }
        }
    }
    for set in &o.sets {
        let mut sorted = set.clone();
        sorted.sort();
        if !cases.iter().any(|c| {
            let mut c = c.clone();
            c.sort();
            c == sorted
        }) {
            cases.push(set.clone());
        }
    }
    cases
}

fn dimensions(sweep: &Sweep, base: &LoadedStudy) -> Dimensions {
    let outage_ids = outage_cases(sweep, base);
    Dimensions {
        headway_s: match &sweep.headway {
            Some(h) => h.values_s.iter().copied().map(Some).collect(),
            None => vec![None],
        },
        disturbance: if sweep.disturbances.is_empty() {
            vec!["none".into()]
        } else {
            sweep.disturbances.iter().map(|d| d.label.clone()).collect()
        },
        outage: outage_ids.iter().map(|ids| outage_label(ids)).collect(),
        outage_ids,
        substation_type: if sweep.substation_types.is_empty() {
            vec!["as built".into()]
        } else {
            sweep.substation_types.iter().map(type_label).collect()
        },
        rolling_stock: if sweep.rolling_stock.is_empty() {
            vec!["as in the study".into()]
        } else {
            sweep
                .rolling_stock
                .iter()
                .map(|a| {
                    a.label.clone().unwrap_or_else(|| {
                        a.files
                            .values()
                            .map(|f| stem(f))
                            .collect::<Vec<_>>()
                            .join("+")
                    })
                })
                .collect()
        },
        repetitions: sweep.repetitions,
    }
}

/// Checks of the sweep against its base study and alternatives (problems at sweep paths).
fn check_against_base(
    s: &Sweep,
    base: &LoadedStudy,
    alternatives: &[BTreeMap<String, RollingStock>],
    p: &mut Problems,
) {
    let net = &base.network;
    let start = s.start.unwrap_or(base.study.start);
    let end = s.end.unwrap_or(base.study.end);
    if end <= start {
        let at = if s.end.is_some() { "end" } else { "start" };
        p.message(
            at,
            format!(
                "the window {start} - {end} is empty (the base study's window is {} - {})",
                base.study.start, base.study.end
            ),
        );
    }
    let station_ids: Vec<&str> = net.stations.iter().map(|s| s.id.as_str()).collect();
    let check_stations = |p: &mut Problems, name: &str, ids: &[String]| {
        p.field(name, |p| {
            let mut seen = HashSet::new();
            for (i, id) in ids.iter().enumerate() {
                p.index(i, |p| {
                    if net.station(id).is_none() {
                        p.error_here(
                            format!("{id:?}"),
                            format!(
                                "must be a station id of {} ({})",
                                net.name,
                                station_ids.join(", ")
                            ),
                        );
                    } else if !seen.insert(id.as_str()) {
                        p.error_here(format!("{id:?}"), "must not repeat a station of this list");
                    }
                });
            }
        });
    };
    if let Some(h) = &s.headway {
        p.field("headway", |p| {
            let ids: Vec<&str> = base
                .timetable
                .patterns
                .iter()
                .map(|x| x.id.as_str())
                .collect();
            p.field("patterns", |p| {
                p.unknown_ids(
                    &h.patterns,
                    &ids,
                    format!("must be a pattern id of the timetable ({})", ids.join(", ")),
                );
            });
        });
        if headway_targets(s, base).is_empty() {
            p.message(
                "headway",
                "no headway period of the timetable overlaps from-to in the chosen patterns: the grid would change nothing",
            );
        }
    }
    p.field("disturbances", |p| {
        for (i, d) in s.disturbances.iter().enumerate() {
            p.index(i, |p| {
                let mut classes: Vec<&str> = Vec::new();
                p.field("dwell", |p| {
                    for (k, c) in d.dwell.iter().enumerate() {
                        p.index(k, |p| {
                            check_stations(p, "stations", &c.stations);
                            p.field("stations", |p| {
                                for (j, id) in c.stations.iter().enumerate() {
                                    if classes.contains(&id.as_str()) {
                                        p.index(j, |p| {
                                            p.error_here(
                                                format!("{id:?}"),
                                                "is already in an earlier dwell class of this disturbance",
                                            )
                                        });
                                    }
                                }
                            });
                        });
                        classes.extend(c.stations.iter().map(String::as_str));
                    }
                });
                if let Some(pd) = &d.primary_delays {
                    p.field("primary_delays", |p| check_stations(p, "stations", &pd.stations));
                }
            });
        }
    });
    let random = s.disturbances.iter().any(DisturbanceModel::is_random);
    if s.repetitions > 1 && !random {
        p.error(
            "repetitions",
            s.repetitions,
            "must be 1 when no disturbance is random (every repetition would be the same)",
        );
    }
    let electrical = net.electrical.as_ref().filter(|_| base.study.power_flow);
    let needs_supply = format!(
        "needs the power supply: the network {} has no electrical data or the study {} sets \"power_flow\": false",
        net.name,
        base.path.display()
    );
    if let Some(o) = &s.outages {
        match electrical {
            None => p.message("outages", needs_supply.clone()),
            Some(el) => {
                let ids: Vec<&str> = el.element_ids().collect();
                p.field("outages", |p| {
                    p.field("sets", |p| {
                        for (i, set) in o.sets.iter().enumerate() {
                            p.index(i, |p| {
                                for (k, id) in set.iter().enumerate() {
                                    if !ids.contains(&id.as_str()) {
                                        p.index(k, |p| {
                                            p.error_here(
                                                format!("{id:?}"),
                                                format!(
                                                    "must be the id of an electrical element of {} (substations: {})",
                                                    net.name,
                                                    el.substations.iter().map(|s| s.id.as_str()).collect::<Vec<_>>().join(", ")
                                                ),
                                            )
                                        });
                                    } else if base.study.outages.contains(id) {
                                        p.index(k, |p| {
                                            p.error_here(
                                                format!("{id:?}"),
                                                "is already out of service in the base study",
                                            )
                                        });
                                    }
                                }
                            });
                        }
                    });
                });
            }
        }
    }
    if !s.substation_types.is_empty() {
        match electrical {
            None => p.message("substation_types", needs_supply),
            Some(el) => p.field("substation_types", |p| {
                for (i, t) in s.substation_types.iter().enumerate() {
                    p.index(i, |p| {
                        let ids: Vec<&str> = el.substations.iter().map(|s| s.id.as_str()).collect();
                        p.field("substations", |p| {
                            p.unknown_ids(
                                &t.substations,
                                &ids,
                                format!(
                                    "must be a substation id of {} ({})",
                                    net.name,
                                    ids.join(", ")
                                ),
                            )
                        });
                        let mut changed = net.clone();
                        let el = changed.electrical.as_mut().expect("checked above");
                        match apply_type(el, t) {
                            Err(e) => p.message_here(e),
                            Ok(()) => {
                                let mut q = Problems::new();
                                changed.validate(&mut q);
                                for problem in q.problems() {
                                    p.message_here(format!(
                                        "gives an invalid network: {}: {}",
                                        problem.path, problem.message
                                    ));
                                }
                            }
                        }
                    });
                }
            }),
        }
    }
    p.field("rolling_stock", |p| {
        for (i, (alt, loaded)) in s.rolling_stock.iter().zip(alternatives).enumerate() {
            p.index(i, |p| {
                p.field("files", |p| {
                    for id in alt.files.keys() {
                        if !base.study.rolling_stock.contains_key(id) {
                            let known: Vec<&str> = base
                                .study
                                .rolling_stock
                                .keys()
                                .map(String::as_str)
                                .collect();
                            p.message(
                                id,
                                format!(
                                    "must be a rolling stock id of the study ({})",
                                    known.join(", ")
                                ),
                            );
                        } else if let (Some(v), Some(stock)) =
                            (net.nominal_voltage_v, loaded.get(id))
                            && stock.nominal_voltage_v != v
                        {
                            p.message(
                                id,
                                format!(
                                    "rolling stock is built for {} V, the network is {v} V",
                                    stock.nominal_voltage_v
                                ),
                            );
                        }
                    }
                });
            });
        }
    });
    let dims = dimensions(s, base);
    let n = dims.points().checked_mul(u64::from(s.repetitions.max(1)));
    if n.is_none_or(|n| n > MAX_SCENARIOS) {
        p.message_here(format!(
            "the sweep expands to more than {MAX_SCENARIOS} scenarios; split it"
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims() -> Dimensions {
        Dimensions {
            headway_s: vec![Some(120.0), Some(150.0), Some(180.0)],
            disturbance: vec!["a".into()],
            outage: vec!["none".into(), "SS01".into()],
            outage_ids: vec![vec![], vec!["SS01".into()]],
            substation_type: vec!["as built".into()],
            rolling_stock: vec!["x".into(), "y".into()],
            repetitions: 4,
        }
    }

    #[test]
    fn points_and_scenarios_enumerate_in_mixed_radix() {
        let d = dims();
        assert_eq!(d.points(), 12);
        assert_eq!(d.scenarios(), 48);
        assert_eq!(d.split(13), (3, 1));
        let c = d.coordinates(7);
        assert_eq!((c.rolling_stock, c.outage, c.headway), (1, 0, 1));
        for p in 0..d.points() {
            assert_eq!(d.point(d.coordinates(p)), p);
        }
        assert_eq!(d.base_outage(), Some(0));
    }

    #[test]
    fn fnv1a_matches_the_reference_values() {
        let mut h = Fnv1a::default();
        h.write(b"a");
        assert_eq!(h.0, 0xaf63_dc4c_8601_ec8c);
    }
}
