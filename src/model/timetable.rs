//! Timetable files (`timetables/*.json`): service patterns (route, rolling stock, stops,
//! scheduled dwell and running times, turnback) and when they depart from their origin,
//! either in periods of constant headway or at listed times.
//!
//! Times of day are strings `"HH:MM:SS"` (or `"HH:MM"`) counted from midnight of the
//! operating day; hours run to 47 so that `"24:30:00"` is half past midnight the next day.
//! Durations are numbers of seconds (`_s`). Checks against a network (routes, stations)
//! are in [`crate::traffic::graph::validate_against`].

use std::borrow::Cow;
use std::collections::HashSet;
use std::fmt;
use std::str::FromStr;

use super::network::unique_ids;
use crate::input::{Problems, Validate};
use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A time of day in whole seconds after midnight, written `"HH:MM:SS"` or `"HH:MM"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct TimeOfDay(pub u32);

impl TimeOfDay {
    /// Latest hour accepted (the operating day may run past midnight).
    pub const MAX_HOURS: u32 = 47;

    pub fn from_hms(h: u32, m: u32, s: u32) -> Self {
        Self(h * 3600 + m * 60 + s)
    }

    /// Seconds after midnight.
    pub fn seconds(self) -> f64 {
        f64::from(self.0)
    }
}

/// Why a time string was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid time {text:?}: {reason}; expected \"HH:MM:SS\" or \"HH:MM\", hours 0-47")]
pub struct TimeParseError {
    pub text: String,
    pub reason: &'static str,
}

impl FromStr for TimeOfDay {
    type Err = TimeParseError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let fail = |reason| TimeParseError {
            text: text.to_owned(),
            reason,
        };
        let parts: Vec<&str> = text.split(':').collect();
        if !(2..=3).contains(&parts.len()) {
            return Err(fail("not two or three fields separated by ':'"));
        }
        let mut v = [0u32; 3];
        for (i, part) in parts.iter().enumerate() {
            let digits_ok = part.bytes().all(|b| b.is_ascii_digit());
            let len_ok = if i == 0 {
                (1..=2).contains(&part.len())
            } else {
                part.len() == 2
            };
            if !(digits_ok && len_ok) {
                return Err(fail(
                    "fields must be digits, minutes and seconds two of them",
                ));
            }
            v[i] = part.parse().map_err(|_| fail("not a number"))?;
        }
        if v[0] > Self::MAX_HOURS {
            return Err(fail("hours above 47"));
        }
        if v[1] > 59 || v[2] > 59 {
            return Err(fail("minutes and seconds must be 00-59"));
        }
        Ok(Self::from_hms(v[0], v[1], v[2]))
    }
}

impl fmt::Display for TimeOfDay {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0;
        write!(f, "{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    }
}

impl Serialize for TimeOfDay {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for TimeOfDay {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = Cow::<str>::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

impl JsonSchema for TimeOfDay {
    fn schema_name() -> Cow<'static, str> {
        "TimeOfDay".into()
    }

    fn schema_id() -> Cow<'static, str> {
        concat!(module_path!(), "::TimeOfDay").into()
    }

    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "type": "string",
            "pattern": "^([0-3]?[0-9]|4[0-7]):[0-5][0-9](:[0-5][0-9])?$",
            "description": "Time of day \"HH:MM:SS\" or \"HH:MM\" after midnight of the operating day; hours 0-47.",
            "examples": ["05:30:00", "24:15"]
        })
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Timetable {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    /// Free text: where the data come from, what is made up.
    #[serde(default)]
    pub description: String,
    /// Dwell (s) at stops that give none, unless their pattern gives one.
    #[serde(default = "default_dwell_s")]
    pub default_dwell_s: f64,
    pub patterns: Vec<Pattern>,
}

fn default_dwell_s() -> f64 {
    30.0
}

/// A service pattern: one route and stop pattern, departing at many times.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Pattern {
    pub id: String,
    #[serde(default)]
    pub description: String,
    /// Track ids in running order; omit to take the shortest route through the stops.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub route: Option<Vec<String>>,
    /// Rolling stock id, a key of the study's `rolling_stock`.
    pub rolling_stock: String,
    /// Dwell (s) at this pattern's stops that give none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default_dwell_s: Option<f64>,
    /// Stops in order, origin first, terminus last.
    pub stops: Vec<Stop>,
    /// Departures from the origin at a constant headway, period by period.
    #[serde(default)]
    pub periods: Vec<Period>,
    /// Further departures from the origin at listed times.
    #[serde(default)]
    pub departures: Vec<TimeOfDay>,
    /// What the train set does at the terminus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turnback: Option<Turnback>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Stop {
    /// Station id in the network.
    pub station: String,
    /// Scheduled dwell (s); ignored at the origin and the terminus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell_s: Option<f64>,
    /// Scheduled running time (s) from departure at the previous stop to arrival here;
    /// time above the fastest run is spent coasting. Omit to run as fast as possible.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_time_s: Option<f64>,
}

/// Departures at `from`, `from + headway_s`, ... up to and including `to`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Period {
    pub from: TimeOfDay,
    pub to: TimeOfDay,
    pub headway_s: f64,
}

/// A train set that ends this pattern may form a departure of `to_pattern` (which starts
/// where this one ends) once `min_layover_s` has passed since its arrival.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Turnback {
    pub to_pattern: String,
    pub min_layover_s: f64,
}

/// One train run: a pattern departing at one time.
#[derive(Debug, Clone, PartialEq)]
pub struct Service {
    /// `"{pattern id}-{n}"`, n counting the pattern's departures from 1.
    pub id: String,
    /// Index into [`Timetable::patterns`].
    pub pattern: usize,
    /// Departure from the origin (s after midnight).
    pub departure_s: f64,
}

/// Which train set runs which service.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSets {
    /// Train set (0-based) of each service, in the order the services were given.
    pub set_of_service: Vec<usize>,
    /// Number of train sets needed.
    pub count: usize,
}

/// Departure times closer than this are one departure (s).
const SAME_TIME_S: f64 = 1e-6;

impl Pattern {
    /// Departure times from the origin (s after midnight), sorted, duplicates removed.
    pub fn departure_times_s(&self) -> Vec<f64> {
        let mut times: Vec<f64> = self.departures.iter().map(|t| t.seconds()).collect();
        for period in &self.periods {
            if !(period.headway_s > 0.0 && period.headway_s.is_finite()) {
                continue;
            }
            let (from, to) = (period.from.seconds(), period.to.seconds());
            let mut k = 0.0;
            loop {
                let t = from + k * period.headway_s;
                if t > to + SAME_TIME_S {
                    break;
                }
                times.push(t);
                k += 1.0;
            }
        }
        times.sort_by(f64::total_cmp);
        times.dedup_by(|a, b| (*a - *b).abs() < SAME_TIME_S);
        times
    }
}

impl Timetable {
    pub fn pattern(&self, id: &str) -> Option<&Pattern> {
        self.patterns.iter().find(|p| p.id == id)
    }

    pub fn pattern_index(&self, id: &str) -> Option<usize> {
        self.patterns.iter().position(|p| p.id == id)
    }

    /// Scheduled dwell (s) at stop `stop` of `pattern`: the stop's, else the pattern's,
    /// else the timetable's default.
    pub fn dwell_s(&self, pattern: &Pattern, stop: usize) -> f64 {
        pattern.stops[stop]
            .dwell_s
            .or(pattern.default_dwell_s)
            .unwrap_or(self.default_dwell_s)
    }

    /// Every service of the day, sorted by departure (then pattern order).
    pub fn services(&self) -> Vec<Service> {
        let mut out = Vec::new();
        for (pi, pattern) in self.patterns.iter().enumerate() {
            for (n, t) in pattern.departure_times_s().into_iter().enumerate() {
                out.push(Service {
                    id: format!("{}-{}", pattern.id, n + 1),
                    pattern: pi,
                    departure_s: t,
                });
            }
        }
        out.sort_by(|a, b| {
            a.departure_s
                .total_cmp(&b.departure_s)
                .then(a.pattern.cmp(&b.pattern))
        });
        out
    }

    /// Scheduled arrival at the terminus (s after midnight) of a service departing at
    /// `departure_s`, if every stop after the origin has a `run_time_s`.
    pub fn scheduled_arrival_s(&self, pattern: &Pattern, departure_s: f64) -> Option<f64> {
        let mut t = departure_s;
        let last = pattern.stops.len().checked_sub(1)?;
        for (i, stop) in pattern.stops.iter().enumerate().skip(1) {
            t += stop.run_time_s?;
            if i < last {
                t += self.dwell_s(pattern, i);
            }
        }
        Some(t)
    }

    /// Assigns train sets to `services` given each one's arrival at its terminus
    /// (`arrival_s[k]` for `services[k]`): a service takes the set that has waited
    /// longest among those turned back into its pattern with the layover done, else a
    /// new set.
    pub fn assign_train_sets(&self, services: &[Service], arrival_s: &[f64]) -> TrainSets {
        assert_eq!(services.len(), arrival_s.len(), "one arrival per service");
        let mut order: Vec<usize> = (0..services.len()).collect();
        order.sort_by(|&a, &b| services[a].departure_s.total_cmp(&services[b].departure_s));
        // Per pattern: (ready time, set) waiting at its origin.
        let mut waiting: Vec<Vec<(f64, usize)>> = vec![Vec::new(); self.patterns.len()];
        let mut set_of_service = vec![0; services.len()];
        let mut count = 0;
        for k in order {
            let s = &services[k];
            let pool = &mut waiting[s.pattern];
            let ready = pool
                .iter()
                .enumerate()
                .filter(|(_, (t, _))| *t <= s.departure_s + SAME_TIME_S)
                .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
                .map(|(i, _)| i);
            let set = match ready {
                Some(i) => pool.swap_remove(i).1,
                None => {
                    count += 1;
                    count - 1
                }
            };
            set_of_service[k] = set;
            if let Some(tb) = &self.patterns[s.pattern].turnback
                && let Some(next) = self.pattern_index(&tb.to_pattern)
            {
                waiting[next].push((arrival_s[k] + tb.min_layover_s, set));
            }
        }
        TrainSets {
            set_of_service,
            count,
        }
    }
}

impl Validate for Timetable {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.non_negative("default_dwell_s", self.default_dwell_s);
        p.non_empty("patterns", &self.patterns);
        let ids = unique_ids(p, "patterns", self.patterns.iter().map(|x| x.id.as_str()));
        p.field("patterns", |p| {
            for (i, pattern) in self.patterns.iter().enumerate() {
                p.index(i, |p| self.validate_pattern(pattern, &ids, p));
            }
        });
    }
}

impl Timetable {
    fn validate_pattern(&self, pat: &Pattern, ids: &HashSet<&str>, p: &mut Problems) {
        if let Some(route) = &pat.route {
            p.non_empty("route", route);
            p.field("route", |p| {
                for (i, track) in route.iter().enumerate() {
                    if track.trim().is_empty() {
                        p.index(i, |p| p.message_here("must not be empty"));
                    }
                }
            });
        }
        p.check(
            !pat.rolling_stock.trim().is_empty(),
            "rolling_stock",
            "must not be empty",
        );
        if let Some(d) = pat.default_dwell_s {
            p.non_negative("default_dwell_s", d);
        }
        if pat.stops.len() < 2 {
            p.message("stops", "needs at least two stops, origin and terminus");
        }
        p.field("stops", |p| {
            for (i, stop) in pat.stops.iter().enumerate() {
                p.index(i, |p| {
                    if stop.station.trim().is_empty() {
                        p.message("station", "must not be empty");
                    } else if i > 0 && pat.stops[i - 1].station == stop.station {
                        p.error(
                            "station",
                            format!("{:?}", stop.station),
                            "must differ from the previous stop",
                        );
                    }
                    if let Some(d) = stop.dwell_s {
                        p.non_negative("dwell_s", d);
                    }
                    match stop.run_time_s {
                        Some(_) if i == 0 => {
                            p.message("run_time_s", "the origin has no running time to it")
                        }
                        Some(t) => {
                            p.positive("run_time_s", t);
                        }
                        None => {}
                    }
                });
            }
        });
        p.field("periods", |p| {
            let mut previous_to: Option<TimeOfDay> = None;
            for (i, period) in pat.periods.iter().enumerate() {
                p.index(i, |p| {
                    if let Some(prev) = previous_to
                        && period.from < prev
                    {
                        p.error(
                            "from",
                            format!("{:?}", period.from.to_string()),
                            format!("periods must be in time order: must be at or after the previous period's end {prev}"),
                        );
                    }
                    if period.to < period.from {
                        p.error(
                            "to",
                            format!("{:?}", period.to.to_string()),
                            format!("must be at or after from ({})", period.from),
                        );
                    }
                    p.positive("headway_s", period.headway_s);
                });
                let end = period.to.max(period.from);
                previous_to = Some(previous_to.map_or(end, |t| t.max(end)));
            }
        });
        if pat.periods.is_empty() && pat.departures.is_empty() {
            p.message_here("pattern has no departures: give periods or departures");
        }
        if let Some(tb) = &pat.turnback {
            p.field("turnback", |p| {
                p.non_negative("min_layover_s", tb.min_layover_s);
                if !ids.contains(tb.to_pattern.as_str()) {
                    p.error(
                        "to_pattern",
                        format!("{:?}", tb.to_pattern),
                        "must be the id of a pattern",
                    );
                } else if let (Some(next), Some(last)) =
                    (self.pattern(&tb.to_pattern), pat.stops.last())
                    && let Some(first) = next.stops.first()
                    && first.station != last.station
                {
                    p.message(
                        "to_pattern",
                        format!(
                            "pattern {:?} starts at {:?}, not at this pattern's terminus {:?}",
                            next.id, first.station, last.station
                        ),
                    );
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::{deserialize_str, parse_str};

    #[test]
    fn time_parsing() {
        let t = |s: &str| s.parse::<TimeOfDay>();
        assert_eq!(t("05:30:00").unwrap(), TimeOfDay(5 * 3600 + 30 * 60));
        assert_eq!(t("7:05").unwrap(), TimeOfDay::from_hms(7, 5, 0));
        assert_eq!(t("24:30:15").unwrap().seconds(), 88215.0);
        assert_eq!(t("47:59:59").unwrap(), TimeOfDay::from_hms(47, 59, 59));
        assert_eq!(TimeOfDay::from_hms(5, 3, 9).to_string(), "05:03:09");
        for bad in [
            "",
            "7",
            "07:5",
            "07:60",
            "48:00",
            "07:00:00:00",
            "-1:00",
            "a:00",
            "07:00:5x",
            "+7:00",
        ] {
            assert!(t(bad).is_err(), "{bad:?} should fail");
        }
        assert_eq!(
            t("25:61").unwrap_err().to_string(),
            "invalid time \"25:61\": minutes and seconds must be 00-59; expected \"HH:MM:SS\" or \"HH:MM\", hours 0-47"
        );
        let json = serde_json::to_string(&TimeOfDay::from_hms(6, 0, 30)).unwrap();
        assert_eq!(json, "\"06:00:30\"");
        assert_eq!(serde_json::from_str::<TimeOfDay>(&json).unwrap().0, 21630);
    }

    #[test]
    fn bad_time_points_into_the_file() {
        let text = r#"{"from": "06:00", "to": "6h30", "headway_s": 300}"#;
        let err = deserialize_str::<Period>("t.json", text).unwrap_err();
        let shown = err.to_string();
        assert!(
            shown.contains("t.json:1:25: to: invalid time \"6h30\""),
            "{shown}"
        );
    }

    const TT: &str = r#"{
      "name": "t", "default_dwell_s": 20,
      "patterns": [
        {"id": "UP", "rolling_stock": "emu", "default_dwell_s": 25,
         "stops": [{"station": "A"}, {"station": "B", "run_time_s": 100, "dwell_s": 40},
                   {"station": "C", "run_time_s": 90}],
         "periods": [{"from": "06:00", "to": "06:10", "headway_s": 300},
                     {"from": "06:10", "to": "06:20", "headway_s": 150}],
         "departures": ["05:45:00"],
         "turnback": {"to_pattern": "DN", "min_layover_s": 120}},
        {"id": "DN", "rolling_stock": "emu",
         "stops": [{"station": "C"}, {"station": "B"}, {"station": "A"}],
         "departures": ["06:00", "06:05", "06:10"],
         "turnback": {"to_pattern": "UP", "min_layover_s": 120}}
      ]
    }"#;

    #[test]
    fn periods_expand_to_services() {
        let tt: Timetable = parse_str("t.json", TT).unwrap();
        let up = &tt.patterns[0];
        let hm = |h: f64, m: f64| h * 3600.0 + m * 60.0;
        assert_eq!(
            up.departure_times_s(),
            [
                hm(5.0, 45.0),
                hm(6.0, 0.0),
                hm(6.0, 5.0),
                hm(6.0, 10.0),
                hm(6.0, 12.5),
                hm(6.0, 15.0),
                hm(6.0, 17.5),
                hm(6.0, 20.0)
            ]
        );
        let services = tt.services();
        assert_eq!(services.len(), 11);
        assert_eq!(services[0].id, "UP-1");
        assert_eq!(services[1].id, "UP-2");
        assert_eq!(services[2].id, "DN-1");
        assert_eq!(tt.dwell_s(up, 1), 40.0);
        assert_eq!(tt.dwell_s(up, 2), 25.0);
        assert_eq!(tt.dwell_s(&tt.patterns[1], 1), 20.0);
        assert_eq!(tt.scheduled_arrival_s(up, 0.0), Some(230.0));
        assert_eq!(tt.scheduled_arrival_s(&tt.patterns[1], 0.0), None);
    }

    #[test]
    fn turnbacks_reuse_train_sets() {
        let tt: Timetable = parse_str("t.json", TT).unwrap();
        let services = tt.services();
        // Every run takes 10 min.
        let arrivals: Vec<f64> = services.iter().map(|s| s.departure_s + 600.0).collect();
        let sets = tt.assign_train_sets(&services, &arrivals);
        // UP-1 (05:45) arrives 05:55, ready 05:57: forms DN-1 at 06:00.
        let k = |id: &str| services.iter().position(|s| s.id == id).unwrap();
        assert_eq!(
            sets.set_of_service[k("DN-1")],
            sets.set_of_service[k("UP-1")]
        );
        // DN-1 arrives 06:10, ready 06:12: forms UP 06:12:30 (UP-5).
        assert_eq!(
            sets.set_of_service[k("UP-5")],
            sets.set_of_service[k("DN-1")]
        );
        assert_eq!(sets.count, 8);
    }

    #[test]
    fn reports_timetable_problems() {
        let text = r#"{
          "name": "t", "default_dwell_s": -1,
          "patterns": [
            {"id": "UP", "rolling_stock": "", "route": [],
             "stops": [{"station": "A", "run_time_s": 10}, {"station": "A", "dwell_s": -5, "run_time_s": 0}],
             "periods": [{"from": "07:00", "to": "06:00", "headway_s": 0},
                         {"from": "06:30", "to": "08:00", "headway_s": 300}],
             "turnback": {"to_pattern": "XX", "min_layover_s": 60}},
            {"id": "UP", "rolling_stock": "emu", "stops": [{"station": "B"}],
             "turnback": {"to_pattern": "UP", "min_layover_s": 60}}
          ]
        }"#;
        let tt: Timetable = deserialize_str("t.json", text).unwrap();
        let mut p = Problems::new();
        tt.validate(&mut p);
        let got: Vec<String> = p
            .problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect();
        assert_eq!(
            got,
            [
                "default_dwell_s: must be >= 0 s, found -1",
                "patterns[1].id: must be unique, found \"UP\"",
                "patterns[0].route: must not be empty",
                "patterns[0].rolling_stock: must not be empty",
                "patterns[0].stops[0].run_time_s: the origin has no running time to it",
                "patterns[0].stops[1].station: must differ from the previous stop, found \"A\"",
                "patterns[0].stops[1].dwell_s: must be >= 0 s, found -5",
                "patterns[0].stops[1].run_time_s: must be > 0 s, found 0",
                "patterns[0].periods[0].to: must be at or after from (07:00:00), found \"06:00:00\"",
                "patterns[0].periods[0].headway_s: must be > 0 s, found 0",
                "patterns[0].periods[1].from: periods must be in time order: must be at or after the previous period's end 07:00:00, found \"06:30:00\"",
                "patterns[0].turnback.to_pattern: must be the id of a pattern, found \"XX\"",
                "patterns[1].stops: needs at least two stops, origin and terminus",
                "patterns[1]: pattern has no departures: give periods or departures",
                "patterns[1].turnback.to_pattern: pattern \"UP\" starts at \"A\", not at this pattern's terminus \"B\"",
            ]
        );
    }
}
