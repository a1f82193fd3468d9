//! Rectifier duty classes as data, and the rating assessment of a substation's worst
//! trailing windows against them.
//!
//! A duty class (IEC 60146-1-1, EN 50328, IEEE 1653.2) lists load levels relative to the
//! rated value: one continuous level (100 %, no duration) and overloads the equipment
//! carries for a stated time (class VI: 150 % for 2 h, 300 % for 1 min; domain.md
//! section 4, unverified there).
//!
//! Assessment: for each level, the worst trailing window of the level's duration is
//! compared with `rating x load_pct / 100`:
//! - a current rating (kA) with the worst trailing **RMS current** (thermal equivalent);
//! - a power rating (kW) with the worst trailing **mean power** (signed, as given: pass
//!   `max(P, 0)` to rate only the rectifier of a reversible substation).
//!
//! The continuous level is compared with the **longest window computed** (2 h with
//! [`DEFAULT_WINDOWS_S`](super::DEFAULT_WINDOWS_S)). When that is also an overload
//! duration (class VI's 2 h), the continuous level is the stricter test of the same
//! window; add a longer window (e.g. 3 h, as rating practice does) to test continuous
//! loading over a longer time.

use std::collections::HashMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::MetricsError;
use super::substation::{CurrentSummary, PowerSummary, same_duration};
use crate::input::{Problem, Problems, Validate};

/// A rectifier duty class: load levels in percent of the rated value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DutyClass {
    /// Unique name, e.g. "VI".
    pub name: String,
    /// Free text: the standard and edition the levels come from.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Exactly one continuous level (100 %, no `duration_s`) and any number of overloads;
    /// the load must rise as the duration falls.
    pub levels: Vec<LoadLevel>,
}

/// One level of a duty class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LoadLevel {
    /// Load in percent of the rated value (>= 100).
    pub load_pct: f64,
    /// How long the load may last (s); omitted for the continuous rating.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// A substation's (or feeder's) rating: power and/or current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SubstationRating {
    /// Rated output power (kW).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub power_kw: Option<f64>,
    /// Rated output current (kA).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_ka: Option<f64>,
}

impl DutyClass {
    /// Class VI of IEC 60146-1-1 / EN 50328 (heavy traction): 100 % continuous, 150 % for
    /// 2 h, 300 % for 1 min. The levels are as given in domain.md section 4, marked
    /// unverified there.
    pub fn class_vi() -> Self {
        DutyClass {
            name: "VI".into(),
            description: "IEC 60146-1-1 / EN 50328 class VI: 100 % continuous, 150 % for 2 h, \
                          300 % for 1 min (unverified)"
                .into(),
            levels: vec![
                LoadLevel {
                    load_pct: 100.0,
                    duration_s: None,
                },
                LoadLevel {
                    load_pct: 150.0,
                    duration_s: Some(7200.0),
                },
                LoadLevel {
                    load_pct: 300.0,
                    duration_s: Some(60.0),
                },
            ],
        }
    }

    /// Every problem of this class (empty when valid).
    pub fn problems(&self) -> Vec<Problem> {
        let mut p = Problems::new();
        self.validate(&mut p);
        p.into_vec()
    }

    /// The overload durations (s) the assessment needs windows for.
    pub fn window_durations_s(&self) -> Vec<f64> {
        self.levels.iter().filter_map(|l| l.duration_s).collect()
    }
}

impl Default for DutyClass {
    fn default() -> Self {
        Self::class_vi()
    }
}

/// `windows_s` with every overload duration of `classes` added, ascending, without
/// duplicates (equal to within 1e-9 relative); non-finite or non-positive durations are
/// left out.
pub fn windows_for_classes(windows_s: &[f64], classes: &[DutyClass]) -> Vec<f64> {
    let mut all: Vec<f64> = windows_s
        .iter()
        .copied()
        .chain(classes.iter().flat_map(DutyClass::window_durations_s))
        .filter(|w| w.is_finite() && *w > 0.0)
        .collect();
    all.sort_by(f64::total_cmp);
    all.dedup_by(|b, a| same_duration(*a, *b));
    all
}

/// Effective duration of a level for ordering: continuous is longest.
fn order_duration(l: &LoadLevel) -> f64 {
    l.duration_s.unwrap_or(f64::INFINITY)
}

impl Validate for DutyClass {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        if !p.non_empty("levels", &self.levels) {
            return;
        }
        let continuous = self
            .levels
            .iter()
            .filter(|l| l.duration_s.is_none())
            .count();
        if continuous == 0 {
            p.message(
                "levels",
                "must have one continuous level (100 % without duration_s)",
            );
        }
        p.field("levels", |p| {
            let mut seen_continuous = false;
            for (i, l) in self.levels.iter().enumerate() {
                p.index(i, |p| {
                    let load_ok = l.load_pct.is_finite() && l.load_pct >= 100.0;
                    if !load_ok {
                        p.error("load_pct", l.load_pct, "must be >= 100 %");
                    }
                    let duration_ok = match l.duration_s {
                        None if seen_continuous => {
                            p.message_here("only one level may be continuous (without duration_s)");
                            false
                        }
                        None => {
                            seen_continuous = true;
                            if load_ok && l.load_pct != 100.0 {
                                p.error(
                                    "load_pct",
                                    l.load_pct,
                                    "the continuous level (without duration_s) must be 100 %",
                                );
                            }
                            true
                        }
                        Some(d) => p.positive("duration_s", d),
                    };
                    if !(load_ok && duration_ok) {
                        return;
                    }
                    // Pairwise with every earlier valid level: longer duration <=> lower load.
                    for (h, e) in self.levels[..i].iter().enumerate() {
                        let e_ok = e.load_pct.is_finite()
                            && e.load_pct >= 100.0
                            && e.duration_s.is_none_or(|d| d.is_finite() && d > 0.0);
                        if !e_ok || (e.duration_s.is_none() && l.duration_s.is_none()) {
                            continue;
                        }
                        let (de, dl) = (order_duration(e), order_duration(l));
                        if de == dl {
                            p.error(
                                "duration_s",
                                dl,
                                format!("must differ from the duration of levels[{h}]"),
                            );
                        } else if !(if de > dl {
                            e.load_pct < l.load_pct
                        } else {
                            l.load_pct < e.load_pct
                        }) {
                            p.error(
                                "load_pct",
                                l.load_pct,
                                format!(
                                    "not monotone against levels[{h}] ({} % for {}): the load must \
                                     rise as the duration falls",
                                    e.load_pct,
                                    e.duration_s
                                        .map_or("continuous".to_string(), |d| format!("{d} s")),
                                ),
                            );
                        }
                    }
                });
            }
        });
    }
}

/// Validates a list of duty classes: each class, and names unique across the list.
pub fn validate_duty_classes(classes: &[DutyClass], p: &mut Problems) {
    let mut first: HashMap<&str, usize> = HashMap::new();
    for (i, c) in classes.iter().enumerate() {
        p.index(i, |p| {
            c.validate(p);
            if let Some(&j) = first.get(c.name.as_str()) {
                p.error(
                    "name",
                    format!("{:?}", c.name),
                    format!("must be unique (also the name of [{j}])"),
                );
            } else {
                first.insert(&c.name, i);
            }
        });
    }
}

impl Validate for SubstationRating {
    fn validate(&self, p: &mut Problems) {
        if self.power_kw.is_none() && self.current_ka.is_none() {
            p.message_here("must give power_kw, current_ka or both");
        }
        if let Some(v) = self.power_kw {
            p.positive("power_kw", v);
        }
        if let Some(v) = self.current_ka
            && !(v.is_finite() && v > 0.0)
        {
            p.error("current_ka", v, "must be > 0 kA");
        }
    }
}

/// Which rated quantity a check compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RatedQuantity {
    /// Worst trailing mean power against the power rating.
    MeanPower,
    /// Worst trailing RMS current against the current rating.
    RmsCurrent,
}

/// Worst trailing mean power of one level's window against the allowed power.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct PowerCheck {
    /// Window compared (s): the level's duration, or the longest window for continuous.
    pub window_s: f64,
    pub window_longer_than_run: bool,
    pub worst_mean_power_kw: f64,
    pub worst_window_end_s: f64,
    /// `power_kw x load_pct / 100`.
    pub allowed_power_kw: f64,
    /// `worst_mean_power_kw / allowed_power_kw`.
    pub utilisation: f64,
    pub pass: bool,
}

/// Worst trailing RMS current of one level's window against the allowed current.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct CurrentCheck {
    pub window_s: f64,
    pub window_longer_than_run: bool,
    pub worst_rms_current_a: f64,
    pub worst_window_end_s: f64,
    /// `1000 x current_ka x load_pct / 100` (A).
    pub allowed_current_a: f64,
    /// `worst_rms_current_a / allowed_current_a`.
    pub utilisation: f64,
    pub pass: bool,
}

/// The checks of one duty-class level.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct LevelAssessment {
    pub load_pct: f64,
    /// None: the continuous level.
    pub duration_s: Option<f64>,
    pub power: Option<PowerCheck>,
    pub current: Option<CurrentCheck>,
    /// The larger utilisation of the checks made.
    pub utilisation: f64,
    pub pass: bool,
}

/// The check with the highest utilisation.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Governing {
    /// Index into `levels`.
    pub level_index: usize,
    pub load_pct: f64,
    pub duration_s: Option<f64>,
    pub quantity: RatedQuantity,
    pub window_s: f64,
    pub utilisation: f64,
}

/// A substation's worst windows against its rating and duty class.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct RatingAssessment {
    pub duty_class: String,
    pub rated_power_kw: Option<f64>,
    pub rated_current_a: Option<f64>,
    /// In the order of the class's levels.
    pub levels: Vec<LevelAssessment>,
    /// The highest utilisation (first if tied) decides the verdict.
    pub governing: Governing,
    /// Every check within its limit (utilisation <= 1).
    pub pass: bool,
}

/// The window a level is compared with: its own duration, or the longest for continuous.
fn level_window(level: &LoadLevel, durations: &[f64]) -> Result<usize, MetricsError> {
    match level.duration_s {
        Some(d) => durations
            .iter()
            .position(|&w| same_duration(w, d))
            .ok_or(MetricsError::MissingWindow { duration_s: d }),
        None => durations
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| i)
            .ok_or(MetricsError::NoWindows),
    }
}

/// Assesses the worst trailing windows against `rating` and `class` (conventions in the
/// module documentation). `power` is needed when the rating has `power_kw`, `current`
/// when it has `current_ka`; each must hold a window for every overload duration of the
/// class (see [`windows_for_classes`]).
pub fn assess_rating(
    class: &DutyClass,
    rating: &SubstationRating,
    power: Option<&PowerSummary>,
    current: Option<&CurrentSummary>,
) -> Result<RatingAssessment, MetricsError> {
    let problems = class.problems();
    if !problems.is_empty() {
        return Err(MetricsError::invalid("duty class", &problems));
    }
    let mut p = Problems::new();
    rating.validate(&mut p);
    if !p.is_empty() {
        return Err(MetricsError::invalid("substation rating", p.problems()));
    }
    let power = match rating.power_kw {
        Some(kw) => Some((
            kw,
            power.ok_or(MetricsError::MissingSummary { quantity: "power" })?,
        )),
        None => None,
    };
    let current = match rating.current_ka {
        Some(ka) => Some((
            ka * 1e3,
            current.ok_or(MetricsError::MissingSummary {
                quantity: "current",
            })?,
        )),
        None => None,
    };

    let mut levels = Vec::with_capacity(class.levels.len());
    let mut governing: Option<Governing> = None;
    for (level_index, level) in class.levels.iter().enumerate() {
        let factor = level.load_pct / 100.0;
        let power_check = match power {
            Some((kw, sum)) => {
                let durations: Vec<f64> = sum.windows.iter().map(|w| w.duration_s).collect();
                let w = &sum.windows[level_window(level, &durations)?];
                let allowed_power_kw = kw * factor;
                // EN 50328 / IEC 60146-1-1 duty: load <= rating x level for the level's time.
                let utilisation = w.max_mean_power_kw / allowed_power_kw;
                Some(PowerCheck {
                    window_s: w.duration_s,
                    window_longer_than_run: w.window_longer_than_run,
                    worst_mean_power_kw: w.max_mean_power_kw,
                    worst_window_end_s: w.max_mean_power_end_s,
                    allowed_power_kw,
                    utilisation,
                    pass: utilisation <= 1.0,
                })
            }
            None => None,
        };
        let current_check = match current {
            Some((amps, sum)) => {
                let durations: Vec<f64> = sum.windows.iter().map(|w| w.duration_s).collect();
                let w = &sum.windows[level_window(level, &durations)?];
                let allowed_current_a = amps * factor;
                // Thermal equivalence: the RMS current over the level's time <= rating x level.
                let utilisation = w.max_rms_current_a / allowed_current_a;
                Some(CurrentCheck {
                    window_s: w.duration_s,
                    window_longer_than_run: w.window_longer_than_run,
                    worst_rms_current_a: w.max_rms_current_a,
                    worst_window_end_s: w.max_rms_current_end_s,
                    allowed_current_a,
                    utilisation,
                    pass: utilisation <= 1.0,
                })
            }
            None => None,
        };
        let candidates = [
            power_check
                .as_ref()
                .map(|c| (RatedQuantity::MeanPower, c.window_s, c.utilisation)),
            current_check
                .as_ref()
                .map(|c| (RatedQuantity::RmsCurrent, c.window_s, c.utilisation)),
        ];
        let mut utilisation = f64::NEG_INFINITY;
        for (quantity, window_s, u) in candidates.into_iter().flatten() {
            utilisation = utilisation.max(u);
            if governing.as_ref().is_none_or(|g| u > g.utilisation) {
                governing = Some(Governing {
                    level_index,
                    load_pct: level.load_pct,
                    duration_s: level.duration_s,
                    quantity,
                    window_s,
                    utilisation: u,
                });
            }
        }
        levels.push(LevelAssessment {
            load_pct: level.load_pct,
            duration_s: level.duration_s,
            power: power_check,
            current: current_check,
            utilisation,
            pass: utilisation <= 1.0,
        });
    }
    // Validation guarantees at least one level and one rated quantity.
    let governing = governing.ok_or(MetricsError::NoWindows)?;
    Ok(RatingAssessment {
        duty_class: class.name.clone(),
        rated_power_kw: rating.power_kw,
        rated_current_a: rating.current_ka.map(|ka| ka * 1e3),
        pass: levels.iter().all(|l| l.pass),
        levels,
        governing,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::parse_str;
    use crate::metrics::{DEFAULT_WINDOWS_S, Series};

    fn messages(problems: &[Problem]) -> Vec<String> {
        problems
            .iter()
            .map(|p| format!("{}: {}", p.path, p.message))
            .collect()
    }

    #[test]
    fn class_vi_is_valid_and_the_default() {
        let c = DutyClass::default();
        assert_eq!(c.name, "VI");
        assert!(c.problems().is_empty(), "{:?}", c.problems());
        assert_eq!(c.window_durations_s(), [7200.0, 60.0]);
        let w = windows_for_classes(&[60.0, 3600.0, 10800.0], &[c]);
        assert_eq!(w, [60.0, 3600.0, 7200.0, 10800.0]);
    }

    #[test]
    fn parses_from_json_and_rejects_unknown_fields() {
        let text = r#"{"name": "V", "levels": [
            {"load_pct": 100}, {"load_pct": 125, "duration_s": 7200},
            {"load_pct": 200, "duration_s": 10}]}"#;
        let c: DutyClass = parse_str("c.json", text).unwrap();
        assert_eq!(c.levels[2].duration_s, Some(10.0));
        let bad = r#"{"name": "V", "levels": [{"load_percent": 100}]}"#;
        assert!(parse_str::<DutyClass>("c.json", bad).is_err());
    }

    #[test]
    fn schemas_are_closed() {
        let schema = serde_json::to_value(schemars::schema_for!(DutyClass)).unwrap();
        assert_eq!(schema["additionalProperties"], serde_json::json!(false));
        assert_eq!(schema["required"], serde_json::json!(["name", "levels"]));
        let schema = serde_json::to_value(schemars::schema_for!(SubstationRating)).unwrap();
        assert_eq!(schema["additionalProperties"], serde_json::json!(false));
        let bad = r#"{"power_kw": 4000, "current_a": 3000}"#;
        assert!(parse_str::<SubstationRating>("r.json", bad).is_err());
        let bad = r#"{}"#;
        let err = parse_str::<SubstationRating>("r.json", bad).unwrap_err();
        assert!(
            err.to_string()
                .contains("must give power_kw, current_ka or both")
        );
    }

    #[test]
    fn validation_reports_every_problem() {
        let lvl = |load_pct: f64, duration_s: Option<f64>| LoadLevel {
            load_pct,
            duration_s,
        };
        let c = DutyClass {
            name: " ".into(),
            description: String::new(),
            levels: vec![
                lvl(110.0, None),         // continuous must be 100 %
                lvl(300.0, Some(60.0)),   // fine
                lvl(150.0, Some(30.0)),   // shorter than 60 s but lower load
                lvl(90.0, Some(10.0)),    // below 100 %
                lvl(200.0, Some(-5.0)),   // bad duration
                lvl(400.0, Some(60.0)),   // same duration as [1]
                lvl(100.0, None),         // a second continuous level
                lvl(f64::NAN, Some(1.0)), // not finite
            ],
        };
        assert_eq!(
            messages(&c.problems()),
            [
                "name: must not be empty",
                "levels[0].load_pct: the continuous level (without duration_s) must be 100 %, found 110",
                "levels[2].load_pct: not monotone against levels[1] (300 % for 60 s): the load must rise as the duration falls, found 150",
                "levels[3].load_pct: must be >= 100 %, found 90",
                "levels[4].duration_s: must be > 0 s, found -5",
                "levels[5].duration_s: must differ from the duration of levels[1], found 60",
                "levels[5].load_pct: not monotone against levels[2] (150 % for 30 s): the load must rise as the duration falls, found 400",
                "levels[6]: only one level may be continuous (without duration_s)",
                "levels[7].load_pct: must be >= 100 %, found NaN",
            ]
        );
        // Overloads below the continuous level's load are not monotone either.
        let c = DutyClass {
            name: "x".into(),
            description: String::new(),
            levels: vec![lvl(150.0, Some(60.0)), lvl(100.0, None)],
        };
        assert_eq!(c.problems().len(), 0);
        let c = DutyClass {
            name: "x".into(),
            description: String::new(),
            levels: vec![lvl(100.0, Some(60.0)), lvl(100.0, None)],
        };
        assert_eq!(
            messages(&c.problems()),
            [
                "levels[1].load_pct: not monotone against levels[0] (100 % for 60 s): the load must rise as the duration falls, found 100"
            ]
        );
        let c = DutyClass {
            name: "x".into(),
            description: String::new(),
            levels: vec![lvl(150.0, Some(60.0))],
        };
        assert_eq!(
            messages(&c.problems()),
            ["levels: must have one continuous level (100 % without duration_s)"]
        );
        let c = DutyClass {
            name: "x".into(),
            description: String::new(),
            levels: vec![],
        };
        assert_eq!(messages(&c.problems()), ["levels: must not be empty"]);
    }

    #[test]
    fn class_names_unique_in_a_list() {
        let mut other = DutyClass::class_vi();
        other.levels[1].load_pct = 50.0;
        let list = [DutyClass::class_vi(), other];
        let mut p = Problems::new();
        validate_duty_classes(&list, &mut p);
        assert_eq!(
            messages(p.problems()),
            [
                "[1].levels[1].load_pct: must be >= 100 %, found 50",
                "[1].name: must be unique (also the name of [0]), found \"VI\"",
            ]
        );
    }

    #[test]
    fn rating_validation() {
        let mut p = Problems::new();
        SubstationRating {
            power_kw: None,
            current_ka: None,
        }
        .validate(&mut p);
        SubstationRating {
            power_kw: Some(0.0),
            current_ka: Some(f64::NAN),
        }
        .validate(&mut p);
        assert_eq!(
            messages(p.problems()),
            [
                "(root): must give power_kw, current_ka or both",
                "power_kw: must be > 0 kW, found 0",
                "current_ka: must be > 0 kA, found NaN",
            ]
        );
    }

    /// A 2 h 30 min run at 1 s: 3 kA base current for the first 2 h (with an 8 kA, 60 s
    /// peak in it), then 1 kA. Rating 3 kA, 4.5 MW, class VI.
    ///
    /// Current by hand: 60 s window RMS = 8000 A -> 8000 / (3000 x 3) = 0.8889;
    /// 2 h window = the first 7200 s: mean square (7140 x 3000^2 + 60 x 8000^2) / 7200
    /// = 6.81e10 / 7200 = 9.4583e6 A^2 -> RMS 3075.44 A -> / 4500 = 0.6834 (150 %) and
    /// / 3000 = 1.0251
    /// continuous (longest window = 2 h): fails, governs.
    /// Power (P = 1500 V x I): 60 s mean 12 MW / 13.5 MW = 0.8889; 2 h mean
    /// (7140 x 4.5 + 60 x 12) / 7200 = 4.5625 MW -> 0.6759 and 1.0139.
    #[test]
    fn assessment_by_hand() {
        let mut i_a = vec![3000.0; 7200];
        i_a[1000..1060].fill(8000.0);
        i_a.extend([1000.0; 1800]);
        let p_w: Vec<f64> = i_a.iter().map(|i| 1500.0 * i).collect();
        let si = Series::new(0.0, 1.0, &i_a).unwrap();
        let sp = Series::new(0.0, 1.0, &p_w).unwrap();
        let class = DutyClass::class_vi();
        let windows = windows_for_classes(&DEFAULT_WINDOWS_S, std::slice::from_ref(&class));
        let cur = CurrentSummary::from_series(&si, &windows).unwrap();
        let pow = PowerSummary::from_series(&sp, &windows).unwrap();
        let rating = SubstationRating {
            power_kw: Some(4500.0),
            current_ka: Some(3.0),
        };
        let a = assess_rating(&class, &rating, Some(&pow), Some(&cur)).unwrap();
        let rms_2h = (6.81e10f64 / 7200.0).sqrt();
        let l = &a.levels;
        assert_eq!(l.len(), 3);
        let c0 = l[0].current.as_ref().unwrap();
        assert_eq!((c0.window_s, c0.allowed_current_a), (7200.0, 3000.0));
        assert!((c0.worst_rms_current_a - rms_2h).abs() < 1e-9);
        assert!((c0.utilisation - rms_2h / 3000.0).abs() < 1e-12);
        assert!(!c0.pass);
        let c1 = l[1].current.as_ref().unwrap();
        assert!((c1.utilisation - rms_2h / 4500.0).abs() < 1e-12);
        assert!(c1.pass);
        let c2 = l[2].current.as_ref().unwrap();
        assert_eq!((c2.window_s, c2.worst_rms_current_a), (60.0, 8000.0));
        assert_eq!(c2.worst_window_end_s, 1060.0);
        assert!((c2.utilisation - 8.0 / 9.0).abs() < 1e-12);
        let p0 = l[0].power.as_ref().unwrap();
        assert!((p0.worst_mean_power_kw - 4562.5).abs() < 1e-9);
        assert!((p0.utilisation - 4562.5 / 4500.0).abs() < 1e-12);
        let p1 = l[1].power.as_ref().unwrap();
        assert!((p1.utilisation - 4562.5 / 6750.0).abs() < 1e-12);
        let p2 = l[2].power.as_ref().unwrap();
        assert!((p2.utilisation - 12_000.0 / 13_500.0).abs() < 1e-12);
        assert_eq!(a.rated_current_a, Some(3000.0));

        assert!(!a.pass);
        assert!(!l[0].pass && l[1].pass && l[2].pass);
        assert_eq!(a.governing.level_index, 0);
        assert_eq!(a.governing.quantity, RatedQuantity::RmsCurrent);
        assert_eq!(a.governing.duration_s, None);
        assert!((l[0].utilisation - rms_2h / 3000.0).abs() < 1e-12);

        let v = serde_json::to_value(&a).unwrap();
        assert_eq!(v["governing"]["quantity"], serde_json::json!("rms_current"));
        assert_eq!(v["levels"][0]["duration_s"], serde_json::Value::Null);
        assert_eq!(
            v["levels"][2]["current"]["worst_rms_current_a"],
            serde_json::json!(8000.0)
        );
        assert_eq!(
            v["levels"][2]["power"]["allowed_power_kw"],
            serde_json::json!(13_500.0)
        );
        assert_eq!(v["pass"], serde_json::json!(false));

        // A 3.2 kA rating passes: governing is still continuous on current.
        let rating = SubstationRating {
            power_kw: None,
            current_ka: Some(3.2),
        };
        let a = assess_rating(&class, &rating, None, Some(&cur)).unwrap();
        assert!(a.pass);
        assert!(a.levels.iter().all(|l| l.power.is_none()));
        assert!((a.governing.utilisation - rms_2h / 3200.0).abs() < 1e-12);
    }

    #[test]
    fn assessment_errors() {
        let s = Series::new(0.0, 1.0, &[1.0, 2.0]).unwrap();
        let class = DutyClass::class_vi();
        let only_60 = CurrentSummary::from_series(&s, &[60.0]).unwrap();
        let rating = SubstationRating {
            power_kw: None,
            current_ka: Some(1.0),
        };
        assert_eq!(
            assess_rating(&class, &rating, None, Some(&only_60)),
            Err(MetricsError::MissingWindow { duration_s: 7200.0 })
        );
        assert_eq!(
            assess_rating(&class, &rating, None, None),
            Err(MetricsError::MissingSummary {
                quantity: "current"
            })
        );
        let pow = PowerSummary::from_series(&s, &[60.0, 7200.0]).unwrap();
        let rating_p = SubstationRating {
            power_kw: Some(1.0),
            current_ka: None,
        };
        assert!(assess_rating(&class, &rating_p, Some(&pow), None).is_ok());
        let mut bad = class.clone();
        bad.levels.clear();
        assert_eq!(
            assess_rating(&bad, &rating_p, Some(&pow), None),
            Err(MetricsError::InvalidInput {
                what: "duty class",
                problems: vec!["levels: must not be empty".into()],
            })
        );
        let none = SubstationRating {
            power_kw: None,
            current_ka: None,
        };
        assert!(matches!(
            assess_rating(&class, &none, Some(&pow), None),
            Err(MetricsError::InvalidInput {
                what: "substation rating",
                ..
            })
        ));
        // Continuous-only class with no windows at all.
        let cont = DutyClass {
            name: "c".into(),
            description: String::new(),
            levels: vec![LoadLevel {
                load_pct: 100.0,
                duration_s: None,
            }],
        };
        let empty = PowerSummary::from_series(&s, &[]).unwrap();
        assert_eq!(
            assess_rating(&cont, &rating_p, Some(&empty), None),
            Err(MetricsError::NoWindows)
        );
    }
}
