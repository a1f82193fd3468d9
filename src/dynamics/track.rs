//! Fast lookups along one track: gradient, curvature, speed limit, elevation.

use super::params::kmh_to_ms;
use crate::model::TrackProfile;

/// A piecewise-constant property along chainage: `values[i]` holds on
/// `[bounds[i], bounds[i + 1])`.
#[derive(Debug, Clone, PartialEq)]
struct Piecewise<T> {
    bounds: Vec<f64>,
    values: Vec<T>,
}

impl<T: Copy> Piecewise<T> {
    /// Sections (from, to, value) over `[start, end)`, in order and not overlapping
    /// (validated on input); gaps take `fill`.
    fn from_sections(start: f64, end: f64, fill: T, sections: &[(f64, f64, T)]) -> Self {
        let mut bounds = vec![start];
        let mut values = Vec::new();
        let mut at = start;
        for &(from, to, value) in sections {
            let (from, to) = (from.max(at), to.min(end));
            if to <= from {
                continue;
            }
            if from > at {
                values.push(fill);
                bounds.push(from);
            }
            values.push(value);
            bounds.push(to);
            at = to;
        }
        if at < end {
            values.push(fill);
            bounds.push(end);
        }
        Self { bounds, values }
    }

    fn index(&self, s: f64) -> usize {
        let i = self.bounds.partition_point(|&b| b <= s);
        i.saturating_sub(1).min(self.values.len() - 1)
    }

    fn at(&self, s: f64) -> T {
        self.values[self.index(s)]
    }

    /// [`Piecewise::index`] of `s` and the interval `[lo, hi)` of chainages with the same
    /// bound count below them, on which it is the same.
    fn index_with_range(&self, s: f64) -> (usize, (f64, f64)) {
        let i = self.bounds.partition_point(|&b| b <= s);
        let lo = if i > 0 {
            self.bounds[i - 1]
        } else {
            f64::NEG_INFINITY
        };
        let hi = self.bounds.get(i).copied().unwrap_or(f64::INFINITY);
        (i.saturating_sub(1).min(self.values.len() - 1), (lo, hi))
    }

    /// The value at `s`, as [`Piecewise::at`], and the interval `[lo, hi)` of chainages
    /// with the same bound count below them, on which [`Piecewise::at`] returns it too.
    fn at_with_range(&self, s: f64) -> (T, f64, f64) {
        let (i, (lo, hi)) = self.index_with_range(s);
        (self.values[i], lo, hi)
    }
}

/// One track's profile in SI units, ready for the integrator.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackLookup {
    pub start_m: f64,
    pub end_m: f64,
    gradient: Piecewise<f64>,
    radius: Piecewise<Option<f64>>,
    speed_limit: Piecewise<f64>,
    /// Elevation at each gradient bound (m), relative to the start.
    elevation_at_bounds: Vec<f64>,
    /// The gradient, curve and limit bounds, sorted and deduplicated: the part of
    /// [`TrackLookup::breakpoints`] that does not depend on the train.
    fixed_breakpoints: Vec<f64>,
}

impl TrackLookup {
    pub fn new(profile: &TrackProfile) -> Self {
        let (start, end) = (profile.start_m, profile.end_m);
        let gradients: Vec<_> = profile
            .gradients
            .iter()
            .map(|g| (g.from_m, g.to_m, g.per_mille))
            .collect();
        let curves: Vec<_> = profile
            .curves
            .iter()
            .map(|c| (c.from_m, c.to_m, Some(c.radius_m)))
            .collect();
        let limits: Vec<_> = profile
            .speed_limits
            .iter()
            .map(|l| (l.from_m, l.to_m, kmh_to_ms(l.speed_kmh)))
            .collect();
        let gradient = Piecewise::from_sections(start, end, 0.0, &gradients);
        let mut elevation_at_bounds = vec![0.0];
        for (i, g) in gradient.values.iter().enumerate() {
            let rise = g / 1000.0 * (gradient.bounds[i + 1] - gradient.bounds[i]);
            elevation_at_bounds.push(elevation_at_bounds[i] + rise);
        }
        let radius = Piecewise::from_sections(start, end, None, &curves);
        let speed_limit =
            Piecewise::from_sections(start, end, kmh_to_ms(profile.line_speed_kmh), &limits);
        let mut fixed_breakpoints: Vec<f64> = (gradient.bounds.iter())
            .chain(&radius.bounds)
            .chain(&speed_limit.bounds)
            .copied()
            .collect();
        fixed_breakpoints.sort_by(f64::total_cmp);
        fixed_breakpoints.dedup();
        Self {
            start_m: start,
            end_m: end,
            gradient,
            radius,
            speed_limit,
            elevation_at_bounds,
            fixed_breakpoints,
        }
    }

    /// Gradient (per mille, positive uphill) at chainage `s`.
    pub fn gradient_per_mille(&self, s: f64) -> f64 {
        self.gradient.at(s)
    }

    /// Gradient and curve radius at `s`, as [`TrackLookup::gradient_per_mille`] and
    /// [`TrackLookup::curve_radius_m`], and an interval `[lo, hi)` (around `s`, unless `s`
    /// is NaN) over which both return the same.
    pub fn gradient_and_radius_with_range(&self, s: f64) -> (f64, Option<f64>, f64, f64) {
        let (g, g_lo, g_hi) = self.gradient.at_with_range(s);
        let (r, r_lo, r_hi) = self.radius.at_with_range(s);
        (g, r, g_lo.max(r_lo), g_hi.min(r_hi))
    }

    /// Curve radius (m) at `s`, `None` on straight track.
    pub fn curve_radius_m(&self, s: f64) -> Option<f64> {
        self.radius.at(s)
    }

    /// Speed limit (m/s) at chainage `s`.
    pub fn speed_limit_ms(&self, s: f64) -> f64 {
        self.speed_limit.at(s)
    }

    /// Lowest limit anywhere under a train of `length_m` whose front is at `front_m`: a
    /// train may speed up only once its rear has left a restriction.
    pub fn speed_limit_under_train_ms(&self, front_m: f64, length_m: f64) -> f64 {
        self.speed_limit_under_train_with_ranges(front_m, length_m)
            .0
    }

    /// [`TrackLookup::speed_limit_under_train_ms`], and the intervals `[lo, hi)` of front
    /// chainage and of rear chainage (`front_m - length_m`, computed so) over which it
    /// returns the same.
    pub fn speed_limit_under_train_with_ranges(
        &self,
        front_m: f64,
        length_m: f64,
    ) -> (f64, (f64, f64), (f64, f64)) {
        let sl = &self.speed_limit;
        let (last, front) = sl.index_with_range(front_m);
        let (first, rear) = sl.index_with_range(front_m - length_m);
        let limit = sl.values[first..=last]
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        (limit, front, rear)
    }

    /// Elevation (m) at `s` relative to the track start, from the gradient profile.
    pub fn elevation_m(&self, s: f64) -> f64 {
        let i = self.gradient.index(s);
        self.elevation_at_bounds[i]
            + self.gradient.values[i] / 1000.0 * (s - self.gradient.bounds[i])
    }

    /// Points where a speed limit drops, as (chainage, new limit m/s), in `(from, to]`.
    pub fn speed_drops_ms(&self, from: f64, to: f64) -> Vec<(f64, f64)> {
        let sl = &self.speed_limit;
        (1..sl.values.len())
            .filter(|&i| sl.values[i] < sl.values[i - 1])
            .map(|i| (sl.bounds[i], sl.values[i]))
            .filter(|&(s, _)| s > from && s <= to)
            .collect()
    }

    /// Chainages where a force law changes for a train of `length_m` whose front is at
    /// that point: gradient, curve and limit bounds, and limit bounds plus the length (the
    /// rear clearing a restriction). Sorted and deduplicated.
    pub fn breakpoints(&self, length_m: f64) -> Vec<f64> {
        merge_breakpoints(&self.fixed_breakpoints, &self.speed_limit.bounds, length_m)
    }
}

/// `fixed` (sorted by `total_cmp`, deduplicated) merged with `limits` shifted by
/// `length_m`, deduplicated: the same as sorting and deduplicating both together, as
/// each run of equal values keeps its first in `total_cmp` order either way (`-0.0`
/// before `0.0`). Falls back to the sort if the shifted bounds are out of order.
fn merge_breakpoints(fixed: &[f64], limits: &[f64], length_m: f64) -> Vec<f64> {
    let mut points = Vec::with_capacity(fixed.len() + limits.len());
    let shifted = limits.iter().map(|b| b + length_m);
    let in_order = limits
        .windows(2)
        .all(|w| (w[0] + length_m).total_cmp(&(w[1] + length_m)).is_le());
    if in_order {
        let mut rest = fixed;
        for x in shifted {
            let before = rest.partition_point(|f| f.total_cmp(&x).is_le());
            points.extend_from_slice(&rest[..before]);
            points.push(x);
            rest = &rest[before..];
        }
        points.extend_from_slice(rest);
    } else {
        points.extend_from_slice(fixed);
        points.extend(shifted);
        points.sort_by(f64::total_cmp);
    }
    points.dedup();
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{GradientSection, SpeedLimitSection, TrackProfile};

    /// Regression guard for the merge that replaced sorting all bounds per leg: the
    /// same values, bit for bit, as sorting and deduplicating everything (duplicates,
    /// signed zeros, shifted bounds landing on fixed ones, unsorted limits).
    #[test]
    fn merged_breakpoints_equal_the_sorted_union() {
        fn sorted_union(raw: &[f64], limits: &[f64], length_m: f64) -> Vec<f64> {
            let mut all: Vec<f64> = raw.to_vec();
            all.extend(limits.iter().map(|b| b + length_m));
            all.sort_by(f64::total_cmp);
            all.dedup();
            all
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut g: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = |m: u64| {
            g ^= g << 13;
            g ^= g >> 7;
            g ^= g << 17;
            g % m
        };
        for case in 0..2000 {
            let pick = |k: u64| [-0.0, 0.0, 100.0, 250.0, 250.0, 400.0, 1e3][k as usize];
            let raw: Vec<f64> = (0..next(8)).map(|_| pick(next(7))).collect();
            let mut limits: Vec<f64> = (0..next(6)).map(|_| pick(next(7))).collect();
            if case % 3 != 0 {
                limits.sort_by(f64::total_cmp);
            }
            let length_m = [0.0, -0.0, 150.0, 300.0][next(4) as usize];
            let mut fixed = raw.clone();
            fixed.sort_by(f64::total_cmp);
            fixed.dedup();
            assert_eq!(
                bits(&merge_breakpoints(&fixed, &limits, length_m)),
                bits(&sorted_union(&raw, &limits, length_m)),
                "raw {raw:?} limits {limits:?} length {length_m}"
            );
        }
    }

    fn profile() -> TrackProfile {
        TrackProfile {
            schema: None,
            name: "t".into(),
            description: String::new(),
            start_m: 0.0,
            end_m: 3000.0,
            line_speed_kmh: 90.0,
            gradients: vec![
                GradientSection {
                    from_m: 500.0,
                    to_m: 1500.0,
                    per_mille: 20.0,
                },
                GradientSection {
                    from_m: 1500.0,
                    to_m: 2000.0,
                    per_mille: -10.0,
                },
            ],
            curves: vec![],
            speed_limits: vec![SpeedLimitSection {
                from_m: 1000.0,
                to_m: 1200.0,
                speed_kmh: 36.0,
            }],
            stations: vec![],
        }
    }

    #[test]
    fn elevation_integrates_gradients() {
        let t = TrackLookup::new(&profile());
        assert_eq!(t.elevation_m(400.0), 0.0);
        assert!((t.elevation_m(1000.0) - 10.0).abs() < 1e-12);
        assert!((t.elevation_m(1500.0) - 20.0).abs() < 1e-12);
        assert!((t.elevation_m(2500.0) - 15.0).abs() < 1e-12);
        assert_eq!(t.gradient_per_mille(1500.0), -10.0);
    }

    #[test]
    fn limit_under_train_holds_until_rear_clears() {
        let t = TrackLookup::new(&profile());
        assert_eq!(t.speed_limit_ms(1250.0), 25.0);
        // Front at 1250 m, 100 m train: rear at 1150 m still inside the 36 km/h section.
        assert_eq!(t.speed_limit_under_train_ms(1250.0, 100.0), 10.0);
        assert_eq!(t.speed_limit_under_train_ms(1301.0, 100.0), 25.0);
        assert_eq!(t.speed_drops_ms(0.0, 3000.0), vec![(1000.0, 10.0)]);
        assert!(t.breakpoints(100.0).contains(&1300.0));
    }

    #[test]
    fn lookup_ranges_hold_the_same_values() {
        let mut p = profile();
        p.curves = vec![crate::model::CurveSection {
            from_m: 1200.0,
            to_m: 1700.0,
            radius_m: 400.0,
        }];
        let t = TrackLookup::new(&p);
        for s in [
            -5.0, 0.0, 499.0, 500.0, 1200.0, 1499.9, 1500.0, 1700.0, 3000.0, 4e3,
        ] {
            let (g, r, lo, hi) = t.gradient_and_radius_with_range(s);
            assert!(lo <= s && s < hi, "{s}: [{lo}, {hi})");
            assert_eq!((g, r), (t.gradient_per_mille(s), t.curve_radius_m(s)));
            let inside = [
                lo.max(-1e4),
                0.5 * (lo.max(-1e4) + hi.min(1e4)),
                hi.min(1e4).next_down(),
            ];
            for x in inside {
                assert_eq!(
                    (g, r),
                    (t.gradient_per_mille(x), t.curve_radius_m(x)),
                    "{s}: {x}"
                );
            }
        }
        assert_eq!(t.gradient_and_radius_with_range(1499.9).2, 1200.0);
        assert_eq!(t.gradient_and_radius_with_range(1499.9).3, 1500.0);
    }
}
