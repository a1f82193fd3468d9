//! Supply voltage compliance per EN 50163 / IEC 60850 (domain.md section 4).
//!
//! EN 50163 Table 1 gives, per nominal voltage, the lowest non-permanent voltage Umin2,
//! the lowest permanent voltage Umin1, the highest permanent voltage Umax1 and the highest
//! non-permanent voltage Umax2. For DC systems Umin1 = Umin2. Voltages between Umax1 and
//! Umax2 are non-permanent: they may last at most 5 min (domain.md: unverified). This
//! module counts the time outside each limit and the longest continuous excursions
//! above Umax1 (the non-permanent band, which the 5 min limit bounds) and above Umax2.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::{MetricsError, Series};
use crate::input::{Problems, Validate};

/// Longest time the voltage may stay above Umax1 (up to Umax2) (s): 5 min, EN 50163
/// (unverified, domain.md section 4).
pub const NON_PERMANENT_LIMIT_S: f64 = 300.0;

/// EN 50163 supply voltage limits for one nominal voltage (V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SupplyVoltageLimits {
    pub nominal_v: f64,
    /// Lowest non-permanent voltage.
    pub umin2_v: f64,
    /// Lowest permanent voltage.
    pub umin1_v: f64,
    /// Highest permanent voltage.
    pub umax1_v: f64,
    /// Highest non-permanent voltage.
    pub umax2_v: f64,
}

impl SupplyVoltageLimits {
    /// EN 50163 / IEC 60850 Table 1 for DC traction: 600, 750, 1500 and 3000 V nominal
    /// (domain.md section 4). Other values give `None`; a caller may build the limits
    /// itself for a non-standard system.
    pub fn for_nominal(nominal_v: f64) -> Option<Self> {
        // (nominal, Umin2, Umin1, Umax1, Umax2), EN 50163 Table 1, DC rows.
        const TABLE: [[f64; 5]; 4] = [
            [600.0, 400.0, 400.0, 720.0, 800.0],
            [750.0, 500.0, 500.0, 900.0, 1000.0],
            [1500.0, 1000.0, 1000.0, 1800.0, 1950.0],
            [3000.0, 2000.0, 2000.0, 3600.0, 3900.0],
        ];
        TABLE
            .iter()
            .find(|row| (row[0] - nominal_v).abs() <= 1e-9 * row[0])
            .map(
                |&[nominal_v, umin2_v, umin1_v, umax1_v, umax2_v]| SupplyVoltageLimits {
                    nominal_v,
                    umin2_v,
                    umin1_v,
                    umax1_v,
                    umax2_v,
                },
            )
    }
}

impl Validate for SupplyVoltageLimits {
    fn validate(&self, p: &mut Problems) {
        let values = [
            ("umin2_v", self.umin2_v),
            ("umin1_v", self.umin1_v),
            ("nominal_v", self.nominal_v),
            ("umax1_v", self.umax1_v),
            ("umax2_v", self.umax2_v),
        ];
        let mut all_ok = true;
        for (name, v) in values {
            all_ok &= p.positive(name, v);
        }
        if !all_ok {
            return;
        }
        // Umin2 <= Umin1 < nominal < Umax1 <= Umax2.
        for (w, strict) in values.windows(2).zip([false, true, true, false]) {
            let ((lo_name, lo), (name, v)) = (w[0], w[1]);
            let bad = if strict { v <= lo } else { v < lo };
            if bad {
                let rel = if strict { ">" } else { ">=" };
                p.error(name, v, format!("must be {rel} {lo_name} ({lo} V)"));
            }
        }
    }
}

/// Compliance of one voltage series (a pantograph or busbar) with EN 50163 limits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VoltageCompliance {
    pub limits: SupplyVoltageLimits,
    /// Duration of the series (s).
    pub duration_s: f64,
    /// Lowest voltage (V) and the start of its (first) step (s).
    pub min_voltage_v: f64,
    pub min_voltage_at_s: f64,
    /// Highest voltage (V) and the start of its (first) step (s).
    pub max_voltage_v: f64,
    pub max_voltage_at_s: f64,
    /// Time with U < Umin2 (s).
    pub time_below_umin2_s: f64,
    /// Time with U < Umin1 (s).
    pub time_below_umin1_s: f64,
    /// Time with U > Umax1 (s).
    pub time_above_umax1_s: f64,
    /// Time with U > Umax2 (s).
    pub time_above_umax2_s: f64,
    /// Longest continuous time with U > Umax1 (s), and when it ends (s); the end is
    /// the series start when the voltage never exceeds Umax1.
    pub longest_above_umax1_s: f64,
    pub longest_above_umax1_end_s: f64,
    /// Longest continuous time with U > Umax2 (s).
    pub longest_above_umax2_s: f64,
    /// [`NON_PERMANENT_LIMIT_S`]: the longest allowed stay above Umax1 (s).
    pub non_permanent_limit_s: f64,
    /// The 5 min limit is not checked against the text of the standard.
    pub non_permanent_limit_unverified: bool,
    /// `longest_above_umax1_s <= non_permanent_limit_s`.
    pub longest_above_umax1_within_limit: bool,
}

/// Longest run of consecutive samples satisfying `pred`, as (length, end index exclusive).
fn longest_run(samples: &[f64], pred: impl Fn(f64) -> bool) -> (usize, usize) {
    let (mut best, mut best_end, mut run) = (0, 0, 0);
    for (i, &x) in samples.iter().enumerate() {
        if pred(x) {
            run += 1;
            if run > best {
                (best, best_end) = (run, i + 1);
            }
        } else {
            run = 0;
        }
    }
    (best, best_end)
}

impl VoltageCompliance {
    /// Evaluates the contiguous voltage series `voltage_v` (V) against `limits`. Each
    /// sample counts `dt` towards a time when strictly outside the limit.
    pub fn from_series(
        voltage_v: &Series,
        limits: &SupplyVoltageLimits,
    ) -> Result<Self, MetricsError> {
        let mut p = Problems::new();
        limits.validate(&mut p);
        if !p.is_empty() {
            return Err(MetricsError::invalid("supply voltage limits", p.problems()));
        }
        let x = voltage_v.samples();
        let dt = voltage_v.dt_s();
        let st = voltage_v.extremes();
        let time = |pred: &dyn Fn(f64) -> bool| x.iter().filter(|&&u| pred(u)).count() as f64 * dt;
        let (above1, above1_end) = longest_run(x, |u| u > limits.umax1_v);
        let (above2, _) = longest_run(x, |u| u > limits.umax2_v);
        let longest_above_umax1_s = above1 as f64 * dt;
        Ok(VoltageCompliance {
            limits: limits.clone(),
            duration_s: voltage_v.duration_s(),
            min_voltage_v: st.min,
            min_voltage_at_s: st.min_at_s,
            max_voltage_v: st.max,
            max_voltage_at_s: st.max_at_s,
            time_below_umin2_s: time(&|u| u < limits.umin2_v),
            time_below_umin1_s: time(&|u| u < limits.umin1_v),
            time_above_umax1_s: time(&|u| u > limits.umax1_v),
            time_above_umax2_s: time(&|u| u > limits.umax2_v),
            longest_above_umax1_s,
            longest_above_umax1_end_s: voltage_v.time_s(above1_end),
            longest_above_umax2_s: above2 as f64 * dt,
            non_permanent_limit_s: NON_PERMANENT_LIMIT_S,
            non_permanent_limit_unverified: true,
            longest_above_umax1_within_limit: longest_above_umax1_s <= NON_PERMANENT_LIMIT_S,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_values() {
        let l = SupplyVoltageLimits::for_nominal(1500.0).unwrap();
        assert_eq!(
            (l.umin2_v, l.umin1_v, l.umax1_v, l.umax2_v),
            (1000.0, 1000.0, 1800.0, 1950.0)
        );
        let l = SupplyVoltageLimits::for_nominal(750.0).unwrap();
        assert_eq!((l.umin1_v, l.umax1_v, l.umax2_v), (500.0, 900.0, 1000.0));
        let l = SupplyVoltageLimits::for_nominal(600.0).unwrap();
        assert_eq!((l.umin1_v, l.umax1_v, l.umax2_v), (400.0, 720.0, 800.0));
        let l = SupplyVoltageLimits::for_nominal(3000.0).unwrap();
        assert_eq!((l.umin1_v, l.umax1_v, l.umax2_v), (2000.0, 3600.0, 3900.0));
        for v in [1000.0, 0.0, f64::NAN, 25_000.0] {
            assert_eq!(SupplyVoltageLimits::for_nominal(v), None);
        }
        for v in [600.0, 750.0, 1500.0, 3000.0] {
            let l = SupplyVoltageLimits::for_nominal(v).unwrap();
            let mut p = Problems::new();
            l.validate(&mut p);
            assert!(p.is_empty());
        }
    }

    #[test]
    fn limits_parse_closed() {
        let text = r#"{"nominal_v": 825, "umin2_v": 550, "umin1_v": 550, "umax1_v": 990, "umax2_v": 1100}"#;
        let l: SupplyVoltageLimits = crate::input::parse_str("l.json", text).unwrap();
        assert_eq!(l.umax2_v, 1100.0);
        let bad = r#"{"nominal_v": 825, "umin2_v": 550, "umin1_v": 550, "umax1_v": 990, "umax2_v": 1100, "umax3_v": 1200}"#;
        assert!(crate::input::parse_str::<SupplyVoltageLimits>("l.json", bad).is_err());
    }

    #[test]
    fn limits_validation() {
        let l = SupplyVoltageLimits {
            nominal_v: 1500.0,
            umin2_v: 1100.0,
            umin1_v: 1000.0,
            umax1_v: 1500.0,
            umax2_v: 1950.0,
        };
        let mut p = Problems::new();
        l.validate(&mut p);
        let got: Vec<String> = p
            .problems()
            .iter()
            .map(|x| format!("{}: {}", x.path, x.message))
            .collect();
        assert_eq!(
            got,
            [
                "umin1_v: must be >= umin2_v (1100 V), found 1000",
                "umax1_v: must be > nominal_v (1500 V), found 1500",
            ]
        );
        let s = Series::new(0.0, 1.0, &[1500.0]).unwrap();
        assert!(matches!(
            VoltageCompliance::from_series(&s, &l),
            Err(MetricsError::InvalidInput { .. })
        ));
        let mut p = Problems::new();
        SupplyVoltageLimits {
            nominal_v: f64::NAN,
            ..l
        }
        .validate(&mut p);
        assert_eq!(p.len(), 1);
    }

    /// 1500 V system at 2 s steps (t0 = 10 s): 1600, 950, 990, 1850, 1960, 1970, 1820,
    /// 1500, 1900.
    /// Below 1000 V: 2 samples = 4 s. Above 1800: 1850, 1960, 1970, 1820, 1900 = 10 s,
    /// longest run 4 samples = 8 s ending at 10 + 7 x 2 = 24 s. Above 1950: 2 samples,
    /// one run of 4 s. Min 950 V at 12 s, max 1970 V at 20 s.
    #[test]
    fn compliance_by_hand() {
        let u = [
            1600.0, 950.0, 990.0, 1850.0, 1960.0, 1970.0, 1820.0, 1500.0, 1900.0,
        ];
        let s = Series::new(10.0, 2.0, &u).unwrap();
        let l = SupplyVoltageLimits::for_nominal(1500.0).unwrap();
        let c = VoltageCompliance::from_series(&s, &l).unwrap();
        assert_eq!((c.min_voltage_v, c.min_voltage_at_s), (950.0, 12.0));
        assert_eq!((c.max_voltage_v, c.max_voltage_at_s), (1970.0, 20.0));
        assert_eq!((c.time_below_umin1_s, c.time_below_umin2_s), (4.0, 4.0));
        assert_eq!((c.time_above_umax1_s, c.time_above_umax2_s), (10.0, 4.0));
        assert_eq!(
            (c.longest_above_umax1_s, c.longest_above_umax1_end_s),
            (8.0, 24.0)
        );
        assert_eq!(c.longest_above_umax2_s, 4.0);
        assert!(c.longest_above_umax1_within_limit);
        assert!(c.non_permanent_limit_unverified);
        assert_eq!(c.duration_s, 18.0);
    }

    /// Limits are strict: a voltage exactly at Umin1 or Umax1 is inside. A stay above
    /// Umax1 of 301 s breaks the 5 min limit; 300 s does not.
    #[test]
    fn boundaries_and_the_five_minute_limit() {
        let l = SupplyVoltageLimits::for_nominal(750.0).unwrap();
        let s = Series::new(0.0, 1.0, &[500.0, 900.0, 1000.0]).unwrap();
        let c = VoltageCompliance::from_series(&s, &l).unwrap();
        assert_eq!(c.time_below_umin1_s, 0.0);
        assert_eq!((c.time_above_umax1_s, c.time_above_umax2_s), (1.0, 0.0));

        let mut u = vec![750.0; 10];
        u.extend([950.0; 300]);
        let c = VoltageCompliance::from_series(&Series::new(0.0, 1.0, &u).unwrap(), &l).unwrap();
        assert_eq!(c.longest_above_umax1_s, 300.0);
        assert!(c.longest_above_umax1_within_limit);
        u.push(910.0);
        let c = VoltageCompliance::from_series(&Series::new(0.0, 1.0, &u).unwrap(), &l).unwrap();
        assert_eq!(
            (c.longest_above_umax1_s, c.longest_above_umax1_end_s),
            (301.0, 311.0)
        );
        assert!(!c.longest_above_umax1_within_limit);
        // Never above Umax1: no excursion, ending at the start.
        let c =
            VoltageCompliance::from_series(&Series::new(5.0, 1.0, &[750.0]).unwrap(), &l).unwrap();
        assert_eq!(
            (c.longest_above_umax1_s, c.longest_above_umax1_end_s),
            (0.0, 5.0)
        );
    }
}
