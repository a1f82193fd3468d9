//! Uniformly sampled series: whole-run statistics, trailing-window maxima, energy and the
//! load-duration curve.
//!
//! Sampling convention: sample `i` holds its value over `[t_i, t_i + dt)` with
//! `t_i = start_s + i * dt_s` (a zero-order hold, as a fixed-step simulation produces), so
//! the run lasts `n * dt_s` and every integral is the rectangle sum `sum x_i * dt_s`.

use super::MetricsError;
use super::sum::{Dd, sum};

/// Largest accepted magnitude of a sample, start time or run duration: keeps squares,
/// sums and integrals finite (1e100 squared times 1e100 samples is still below f64::MAX).
pub const MAX_MAGNITUDE: f64 = 1e100;

/// A uniformly sampled series (SI units of whatever it holds), checked on construction:
/// `dt_s` finite and > 0, at least one sample, every sample finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Series<'a> {
    start_s: f64,
    dt_s: f64,
    samples: &'a [f64],
}

/// Whole-run statistics of a [`Series`], in the unit of its samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunStats {
    /// Run duration `n * dt` (s).
    pub duration_s: f64,
    /// Largest sample and the start time of its (first) step.
    pub max: f64,
    pub max_at_s: f64,
    /// Smallest sample and the start time of its (first) step.
    pub min: f64,
    pub min_at_s: f64,
    /// Time mean `(1/T) integral x dt`.
    pub mean: f64,
    /// Root mean square `sqrt((1/T) integral x^2 dt)`.
    pub rms: f64,
}

/// The largest and the smallest sample of a [`Series`] (see [`Series::extremes`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extremes {
    /// Largest sample and the start time of its (first) step.
    pub max: f64,
    pub max_at_s: f64,
    /// Smallest sample and the start time of its (first) step.
    pub min: f64,
    pub min_at_s: f64,
}

/// The worst trailing window of one duration: the maximum over all windows of the mean
/// and of the RMS, in the unit of the samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowMax {
    /// Duration asked for (s).
    pub duration_s: f64,
    /// Duration actually averaged over (s): `k * dt` with `k = round(duration_s / dt)`
    /// samples (at least 1), or the whole run when the window is longer than the run.
    pub effective_duration_s: f64,
    /// True when `k` exceeds the number of samples: then the "window" is the whole run
    /// (its mean and RMS), ending at the end of the run.
    pub window_longer_than_run: bool,
    /// Largest trailing mean and the time at which that window ends (first if tied).
    pub max_mean: f64,
    pub max_mean_end_s: f64,
    /// Largest trailing RMS and the time at which that window ends (first if tied).
    pub max_rms: f64,
    pub max_rms_end_s: f64,
}

/// Integral of a signed series split by sign, in (unit of samples) x s; for power in W
/// this is energy in J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignedIntegral {
    /// `integral max(x, 0) dt`.
    pub positive: f64,
    /// `integral max(-x, 0) dt`, a non-negative number.
    pub negative: f64,
}

/// One point of a duration curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DurationPoint {
    /// Fraction of the run, 0..=1.
    pub time_fraction: f64,
    /// The same as a time from the start of the sorted curve (s).
    pub time_s: f64,
    /// Value of the curve there (unit of the samples).
    pub value: f64,
}

/// Prefix sums of the samples and of their squares, compensated ([`Dd`]).
struct Prefix {
    values: Vec<Dd>,
    squares: Vec<Dd>,
    /// The `hi` parts of `values` and `squares`, contiguous for [`max_window`]'s screen.
    values_hi: Vec<f64>,
    squares_hi: Vec<f64>,
    /// Bounds on how far the difference of two `hi` parts of `values` (of `squares`)
    /// lies from [`Dd::minus`] of the two sums (see [`screening_bound`]).
    values_bound: f64,
    squares_bound: f64,
}

/// Unit roundoff of f64 (half the machine epsilon).
const UNIT_ROUNDOFF: f64 = f64::EPSILON / 2.0;

/// Bound on `|fl(a.hi - b.hi) - a.minus(b)|` for any two sums of a prefix whose parts
/// satisfy `|hi| <= max_hi` and `|lo| <= max_lo`. `minus` rounds
/// `s + (e + (a.lo - b.lo))`, where `s = fl(a.hi - b.hi)` and `e` (`|e| <= u |s|`,
/// `|s| <= 2 (1 + u) max_hi`) is its exact error, so the distance is at most
/// `2 u |s| + 2 max_lo (1 + 3 u)` to first order in the unit roundoff `u` (Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., section 2.2); the factors
/// 2.5 and 5 leave room for the second-order terms and this expression's own rounding.
fn screening_bound(max_hi: f64, max_lo: f64) -> f64 {
    2.5 * max_lo + 5.0 * UNIT_ROUNDOFF * max_hi
}

impl Prefix {
    fn new(samples: &[f64]) -> Self {
        let n = samples.len() + 1;
        let mut values = Vec::with_capacity(n);
        let mut squares = Vec::with_capacity(n);
        let mut values_hi = Vec::with_capacity(n);
        let mut squares_hi = Vec::with_capacity(n);
        // Largest |hi| and |lo| of each prefix, for the screening bounds: folded in the
        // same pass, whose compensated sums are a serial chain that leaves time for them.
        let mut extent = [0.0f64; 4];
        let mut push = |v: Dd, q: Dd| {
            values.push(v);
            squares.push(q);
            values_hi.push(v.hi());
            squares_hi.push(q.hi());
            for (m, x) in extent.iter_mut().zip([v.hi(), v.lo(), q.hi(), q.lo()]) {
                *m = m.max(x.abs());
            }
        };
        let (mut v, mut q) = (Dd::default(), Dd::default());
        push(v, q);
        for &x in samples {
            v = v.add(x);
            q = q.add(x * x);
            push(v, q);
        }
        let [v_hi, v_lo, q_hi, q_lo] = extent;
        Prefix {
            values_bound: screening_bound(v_hi, v_lo),
            squares_bound: screening_bound(q_hi, q_lo),
            values_hi,
            squares_hi,
            values,
            squares,
        }
    }

    /// Sums of the `k` samples ending before index `j` (samples `j - k .. j`), for
    /// `j = k ..= n`, as `(j, sum, sum of squares)`. Requires `1 <= k <= n`.
    #[cfg(test)]
    fn windows(&self, k: usize) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        // Slices zipped rather than indexed: no bounds check per window.
        let ends = self.values[k..].iter().zip(&self.squares[k..]);
        let starts = self.values.iter().zip(&self.squares);
        ends.zip(starts)
            .enumerate()
            .map(move |(i, ((v, q), (v0, q0)))| (i + k, v.minus(*v0), q.minus(*q0)))
    }
}

/// Every window duration must be finite and > 0.
fn check_windows(windows_s: &[f64]) -> Result<(), MetricsError> {
    match windows_s
        .iter()
        .enumerate()
        .find(|(_, w)| !(w.is_finite() && **w > 0.0))
    {
        Some((index, &duration_s)) => Err(MetricsError::InvalidWindow { index, duration_s }),
        None => Ok(()),
    }
}

/// The largest `minus(p[j], p[j - k]) / k` over `j = k ..= n` and the first `j` that
/// reaches it (`k` if none exceeds minus infinity), for prefix sums `p` with `hi` parts
/// `hi` and screening bound `bound` ([`screening_bound`]). Equal, bit for bit, to
/// evaluating every window exactly, at the cost of one subtraction for most windows:
/// with `A` the largest leading-part difference `fl(hi[j] - hi[j - k])`, a window whose
/// difference is below `A - 4 bound - 8 u |A|` has an exact sum more than
/// `2 bound + 8 u |A|` below the sum at the window that reaches `A`, a gap that the
/// rounding of the division by `k` cannot close; so every window that can hold the
/// maximum (or tie with it) is evaluated exactly, in order, with the same strict
/// comparison.
fn max_window(p: &[Dd], hi: &[f64], k: usize, bound: f64) -> (f64, usize) {
    const LANES: usize = 4;
    debug_assert_eq!(p.len(), hi.len());
    let kf = k as f64;
    // Leading-part differences of the windows ending at k.., in chunks of four
    // (contiguous `hi` parts: the screen vectorises).
    let (ends, starts) = (&hi[k..], &hi[..hi.len() - k]);
    let chunks = || ends.chunks_exact(LANES).zip(starts.chunks_exact(LANES));
    let tail = ends.len() - ends.len() % LANES;
    let lead = |e: &[f64], s: &[f64]| -> [f64; LANES] { std::array::from_fn(|l| e[l] - s[l]) };
    let mut lanes = [f64::NEG_INFINITY; LANES];
    for (e, s) in chunks() {
        let a = lead(e, s);
        for l in 0..LANES {
            lanes[l] = if a[l] > lanes[l] { a[l] } else { lanes[l] };
        }
    }
    let top = lanes
        .into_iter()
        .chain(ends[tail..].iter().zip(&starts[tail..]).map(|(e, s)| e - s))
        .fold(f64::NEG_INFINITY, |t, a| if a > t { a } else { t });
    let floor = top - 4.0 * bound - 8.0 * UNIT_ROUNDOFF * top.abs();
    let (mut best, mut best_j) = (f64::NEG_INFINITY, k);
    let mut exact = |j: usize| {
        let mean = p[j].minus(p[j - k]) / kf;
        if mean > best {
            (best, best_j) = (mean, j);
        }
    };
    for (c, (e, s)) in chunks().enumerate() {
        let a = lead(e, s);
        if a.iter().fold(false, |any, &x| any | (x >= floor)) {
            let j0 = k + c * LANES;
            (0..LANES)
                .filter(|&l| a[l] >= floor)
                .for_each(|l| exact(j0 + l));
        }
    }
    for j in k + tail..p.len() {
        if hi[j] - hi[j - k] >= floor {
            exact(j);
        }
    }
    (best, best_j)
}

impl<'a> Series<'a> {
    /// Checks and wraps `samples` taken every `dt_s` seconds from `start_s`.
    pub fn new(start_s: f64, dt_s: f64, samples: &'a [f64]) -> Result<Self, MetricsError> {
        if !(start_s.is_finite() && start_s.abs() <= MAX_MAGNITUDE) {
            return Err(MetricsError::InvalidStart { start_s });
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(MetricsError::InvalidTimeStep { dt_s });
        }
        if samples.is_empty() {
            return Err(MetricsError::EmptySeries);
        }
        let duration_s = samples.len() as f64 * dt_s;
        if !(duration_s <= MAX_MAGNITUDE) {
            return Err(MetricsError::InvalidTimeStep { dt_s });
        }
        if let Some((index, &value)) = samples
            .iter()
            .enumerate()
            .find(|(_, x)| !(x.is_finite() && x.abs() <= MAX_MAGNITUDE))
        {
            return Err(MetricsError::InvalidSample { index, value });
        }
        Ok(Series {
            start_s,
            dt_s,
            samples,
        })
    }

    pub fn start_s(&self) -> f64 {
        self.start_s
    }

    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    pub fn samples(&self) -> &'a [f64] {
        self.samples
    }

    /// Number of samples (at least 1).
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Always false: construction rejects empty series.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Run duration `n * dt` (s).
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 * self.dt_s
    }

    /// Start time of step `i` (s): `start_s + i * dt_s`; `i = n` is the end of the run.
    pub fn time_s(&self, i: usize) -> f64 {
        self.start_s + i as f64 * self.dt_s
    }

    /// Peak, minimum, mean and RMS over the whole run.
    pub fn stats(&self) -> RunStats {
        // One pass: the two compensated sums are the same folds, term by term, as
        // separate `sum` calls would make.
        let (mut total, mut total_sq) = (Dd::default(), Dd::default());
        for &x in self.samples {
            total = total.add(x);
            total_sq = total_sq.add(x * x);
        }
        self.stats_from_sums(total, total_sq)
    }

    /// The largest and the smallest sample with the start times of their (first)
    /// steps: [`Series::stats`] without the sums.
    pub fn extremes(&self) -> Extremes {
        let (mut max_i, mut min_i) = (0, 0);
        let (mut max, mut min) = (self.samples[0], self.samples[0]);
        for (i, &x) in self.samples.iter().enumerate() {
            if x > max {
                (max, max_i) = (x, i);
            }
            if x < min {
                (min, min_i) = (x, i);
            }
        }
        Extremes {
            max,
            max_at_s: self.time_s(max_i),
            min,
            min_at_s: self.time_s(min_i),
        }
    }

    /// [`Series::stats`] from the compensated sums of the samples and of their squares.
    fn stats_from_sums(&self, total: Dd, total_sq: Dd) -> RunStats {
        let n = self.samples.len() as f64;
        let Extremes {
            max,
            max_at_s,
            min,
            min_at_s,
        } = self.extremes();
        // Mean and RMS of a zero-order-hold signal: (1/T) sum x_i dt = (1/n) sum x_i and
        // sqrt((1/n) sum x_i^2), the thermal-equivalent current of rectifier rating
        // practice (IEC 60146-1-1 / EN 50328; domain.md section 4).
        let mean = total.value() / n;
        let mean_square = total_sq.value() / n;
        RunStats {
            duration_s: self.duration_s(),
            max,
            max_at_s,
            min,
            min_at_s,
            mean,
            rms: mean_square.max(0.0).sqrt(),
        }
    }

    /// Integral over the run, split into its positive and negative parts (rectangle rule,
    /// `sum max(+-x_i, 0) * dt`).
    pub fn signed_integral(&self) -> SignedIntegral {
        // E+ = integral max(P, 0) dt, E- = integral max(-P, 0) dt (rectangle rule).
        let positive = sum(self.samples.iter().map(|x| x.max(0.0))) * self.dt_s;
        let negative = sum(self.samples.iter().map(|x| (-x).max(0.0))) * self.dt_s;
        SignedIntegral { positive, negative }
    }

    /// Number of samples averaged for a window of `duration_s`: `round(duration_s / dt)`,
    /// at least 1.
    fn window_samples(&self, duration_s: f64) -> usize {
        // `as` saturates for huge ratios, which then count as longer than the run.
        ((duration_s / self.dt_s).round() as usize).max(1)
    }

    /// For each window duration (s), the worst trailing window of the mean and of the RMS.
    ///
    /// A trailing window of `k` samples ending at step `j` averages samples
    /// `j - k + 1 ..= j`; the maximum is taken over every `j >= k - 1` (windows that fit
    /// entirely inside the run). Each window costs O(n) through compensated prefix sums
    /// (mean = (S_j - S_{j-k}) / k, mean square likewise from the sums of squares),
    /// evaluated exactly only where a one-subtraction screen cannot rule the window out
    /// ([`max_window`]).
    ///
    /// Windows longer than the run (`k > n`) report the mean and RMS of the whole run,
    /// ending at the end of the run, flagged `window_longer_than_run`: the load the
    /// equipment actually carried, rather than a mean diluted by an assumed idle time.
    pub fn window_maxima(&self, windows_s: &[f64]) -> Result<Vec<WindowMax>, MetricsError> {
        check_windows(windows_s)?;
        Ok(self.window_maxima_of(&Prefix::new(self.samples), windows_s))
    }

    /// [`Series::stats`] and [`Series::window_maxima`] together, bit for bit the same:
    /// the whole-run sums are the last prefix sums (the same folds), so the compensated
    /// sums, a serial chain per sample, run once instead of twice.
    pub fn stats_and_window_maxima(
        &self,
        windows_s: &[f64],
    ) -> Result<(RunStats, Vec<WindowMax>), MetricsError> {
        check_windows(windows_s)?;
        let prefix = Prefix::new(self.samples);
        let n = self.samples.len();
        let stats = self.stats_from_sums(prefix.values[n], prefix.squares[n]);
        Ok((stats, self.window_maxima_of(&prefix, windows_s)))
    }

    /// [`Series::window_maxima`] on the prefix sums of the samples, valid windows.
    fn window_maxima_of(&self, prefix: &Prefix, windows_s: &[f64]) -> Vec<WindowMax> {
        let n = self.samples.len();
        // Whole-run mean and RMS as `stats` gives them: its compensated sums are the
        // same folds as the last prefix sums, so they are read off instead of redone.
        let whole_mean = prefix.values[n].value() / n as f64;
        let whole_rms = (prefix.squares[n].value() / n as f64).max(0.0).sqrt();
        windows_s
            .iter()
            .map(|&duration_s| {
                let k = self.window_samples(duration_s);
                if k > n {
                    return WindowMax {
                        duration_s,
                        effective_duration_s: self.duration_s(),
                        window_longer_than_run: true,
                        max_mean: whole_mean,
                        max_mean_end_s: self.time_s(n),
                        max_rms: whole_rms,
                        max_rms_end_s: self.time_s(n),
                    };
                }
                let kf = k as f64;
                // Trailing-window mean (1/k) sum_{i=j-k}^{j-1} x_i and RMS
                // sqrt((1/k) sum x_i^2) for every window end j (domain.md section 4 rating
                // practice: the maximum of each window's RMS current / mean power).
                let p = prefix;
                let (best_mean, best_mean_j) =
                    max_window(&p.values, &p.values_hi, k, p.values_bound);
                let (best_ms, best_ms_j) =
                    max_window(&p.squares, &p.squares_hi, k, p.squares_bound);
                WindowMax {
                    duration_s,
                    effective_duration_s: kf * self.dt_s,
                    window_longer_than_run: false,
                    max_mean: best_mean,
                    max_mean_end_s: self.time_s(best_mean_j),
                    max_rms: best_ms.max(0.0).sqrt(),
                    max_rms_end_s: self.time_s(best_ms_j),
                }
            })
            .collect()
    }

    /// Duration curve: the samples sorted in descending order, read at `points` evenly
    /// spaced fractions of the run `f_k = k / (points - 1)`. The value at `f` is the sample
    /// of descending rank `floor(f * n)` (the minimum at `f = 1`): the level that is
    /// equalled or exceeded for more than the fraction `f` of the run. `points >= 2`.
    pub fn duration_curve(&self, points: usize) -> Result<Vec<DurationPoint>, MetricsError> {
        if points < 2 {
            return Err(MetricsError::InvalidPointCount { points });
        }
        let mut sorted = self.samples.to_vec();
        // Unstable is exact here: values equal under `total_cmp` have the same bits.
        sorted.sort_unstable_by(|a, b| b.total_cmp(a));
        let n = sorted.len();
        let last = points - 1;
        let out = (0..points)
            .map(|k| {
                // floor(k * n / last) in integers, so that fractions i/n land exactly.
                let rank = ((k as u128 * n as u128) / last as u128) as usize;
                let time_fraction = k as f64 / last as f64;
                DurationPoint {
                    time_fraction,
                    time_s: time_fraction * self.duration_s(),
                    value: sorted[rank.min(n - 1)],
                }
            })
            .collect();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1.0)
    }

    #[test]
    fn rejects_bad_series() {
        assert_eq!(
            Series::new(0.0, 0.0, &[1.0]),
            Err(MetricsError::InvalidTimeStep { dt_s: 0.0 })
        );
        assert!(matches!(
            Series::new(0.0, f64::NAN, &[1.0]),
            Err(MetricsError::InvalidTimeStep { .. })
        ));
        assert_eq!(
            Series::new(0.0, -1.0, &[1.0]),
            Err(MetricsError::InvalidTimeStep { dt_s: -1.0 })
        );
        assert_eq!(Series::new(0.0, 1.0, &[]), Err(MetricsError::EmptySeries));
        assert!(matches!(
            Series::new(0.0, 1.0, &[1.0, f64::NAN]),
            Err(MetricsError::InvalidSample { index: 1, .. })
        ));
        assert_eq!(
            Series::new(0.0, 1.0, &[f64::INFINITY]),
            Err(MetricsError::InvalidSample {
                index: 0,
                value: f64::INFINITY
            })
        );
        assert_eq!(
            Series::new(0.0, 1.0, &[1e101]),
            Err(MetricsError::InvalidSample {
                index: 0,
                value: 1e101
            })
        );
        assert!(matches!(
            Series::new(f64::NAN, 1.0, &[1.0]),
            Err(MetricsError::InvalidStart { .. })
        ));
        assert!(matches!(
            Series::new(0.0, 1e300, &[1.0]),
            Err(MetricsError::InvalidTimeStep { .. })
        ));
        let s = Series::new(0.0, 1.0, &[1.0]).unwrap();
        assert_eq!(
            s.window_maxima(&[60.0, 0.0]),
            Err(MetricsError::InvalidWindow {
                index: 1,
                duration_s: 0.0
            })
        );
        assert!(s.window_maxima(&[f64::NAN]).is_err());
        assert_eq!(
            s.duration_curve(1),
            Err(MetricsError::InvalidPointCount { points: 1 })
        );
    }

    /// Step: 0 A for 10 s, then 100 A for 5 s (dt = 1 s, t0 = 100 s).
    /// Whole run: mean 500/15 = 33.33 A, RMS sqrt(50000/15) = 57.735 A, peak 100 A at 110 s.
    /// A 4 s window fits inside the step: mean = RMS = 100 A, first ending at 114 s.
    /// An 8 s window ending at 115 s holds 3 zeros and 5 x 100: mean 62.5 A,
    /// RMS sqrt(5e4/8) = 79.057 A.
    #[test]
    fn step_series() {
        let mut x = vec![0.0; 10];
        x.extend([100.0; 5]);
        let s = Series::new(100.0, 1.0, &x).unwrap();
        let st = s.stats();
        assert_eq!(st.duration_s, 15.0);
        assert!(close(st.mean, 100.0 / 3.0, 1e-15));
        assert!(close(st.rms, (50_000.0f64 / 15.0).sqrt(), 1e-15));
        assert_eq!((st.max, st.max_at_s), (100.0, 110.0));
        assert_eq!((st.min, st.min_at_s), (0.0, 100.0));

        let w = s.window_maxima(&[4.0, 8.0]).unwrap();
        assert_eq!(w[0].max_mean, 100.0);
        assert_eq!(w[0].max_mean_end_s, 114.0);
        assert_eq!(w[0].max_rms, 100.0);
        assert_eq!(w[0].effective_duration_s, 4.0);
        assert!(!w[0].window_longer_than_run);
        assert_eq!(w[1].max_mean, 62.5);
        assert_eq!(w[1].max_mean_end_s, 115.0);
        assert!(close(w[1].max_rms, (50_000.0f64 / 8.0).sqrt(), 1e-15));
        assert_eq!(w[1].max_rms_end_s, 115.0);
    }

    /// Square wave 0 / 200 A, period 4 s (2 s each), dt = 0.5 s, 10 periods (40 s).
    /// 2 s window: mean = RMS = 200 A. 4 s window (any phase): mean 100 A,
    /// RMS sqrt(200^2 / 2) = 141.42 A. 3 s window: at best 4 of 6 samples high:
    /// mean 133.33 A, RMS 200 sqrt(2/3) = 163.30 A.
    /// A 60 s window is longer than the run: whole-run mean 100 A, RMS 141.42 A, ending
    /// at the end of the run; the run's 40 s window (exactly the run) is not flagged.
    #[test]
    fn square_wave_and_windows_longer_than_run() {
        let x: Vec<f64> = (0..80)
            .map(|i| if (i / 4) % 2 == 0 { 200.0 } else { 0.0 })
            .collect();
        let s = Series::new(0.0, 0.5, &x).unwrap();
        let w = s.window_maxima(&[2.0, 4.0, 3.0, 60.0, 40.0]).unwrap();
        assert_eq!((w[0].max_mean, w[0].max_rms), (200.0, 200.0));
        assert_eq!(w[0].max_mean_end_s, 2.0);
        assert!(close(w[1].max_mean, 100.0, 1e-15));
        assert!(close(w[1].max_rms, 200.0 / 2f64.sqrt(), 1e-15));
        assert!(close(w[2].max_mean, 400.0 / 3.0, 1e-15));
        assert!(close(w[2].max_rms, 200.0 * (2.0f64 / 3.0).sqrt(), 1e-15));
        assert_eq!(w[2].max_mean_end_s, 3.0);

        assert!(w[3].window_longer_than_run);
        assert_eq!(w[3].effective_duration_s, 40.0);
        assert!(close(w[3].max_mean, 100.0, 1e-15));
        assert!(close(w[3].max_rms, 200.0 / 2f64.sqrt(), 1e-15));
        assert_eq!((w[3].max_mean_end_s, w[3].max_rms_end_s), (40.0, 40.0));
        assert_eq!(w[3].duration_s, 60.0);

        assert!(!w[4].window_longer_than_run);
        assert_eq!(w[4].effective_duration_s, 40.0);
        assert!(close(w[4].max_mean, 100.0, 1e-15));
        assert_eq!(w[4].max_mean_end_s, 40.0);
    }

    /// Window durations are rounded to whole samples (at least one).
    #[test]
    fn window_rounding() {
        let x = [1.0, 5.0, 3.0];
        let s = Series::new(0.0, 2.0, &x).unwrap();
        // 0.5 s -> 1 sample (2 s); 3.2 s -> 2 samples (4 s); 7 s -> 4 samples > 3.
        let w = s.window_maxima(&[0.5, 3.2, 7.0]).unwrap();
        assert_eq!((w[0].effective_duration_s, w[0].max_mean), (2.0, 5.0));
        assert_eq!(w[0].max_mean_end_s, 4.0);
        assert_eq!((w[1].effective_duration_s, w[1].max_mean), (4.0, 4.0));
        assert_eq!(w[1].max_mean_end_s, 6.0);
        assert!(w[2].window_longer_than_run);
        assert_eq!(w[2].max_mean, 3.0);
        // Single sample: every window is that sample.
        let one = Series::new(5.0, 1.0, &[-7.0]).unwrap();
        let w = one.window_maxima(&[1.0, 3600.0]).unwrap();
        assert_eq!(
            (w[0].max_mean, w[0].max_rms, w[0].max_mean_end_s),
            (-7.0, 7.0, 6.0)
        );
        assert_eq!((w[1].max_mean, w[1].max_rms), (-7.0, 7.0));
        assert!(w[1].window_longer_than_run);
    }

    #[test]
    fn signed_integral_splits_by_sign() {
        // 2 s steps: +3, -1, +2, -4 -> positive (3 + 2) * 2 = 10, negative (1 + 4) * 2 = 10.
        let s = Series::new(0.0, 2.0, &[3.0, -1.0, 2.0, -4.0]).unwrap();
        let e = s.signed_integral();
        assert_eq!((e.positive, e.negative), (10.0, 10.0));
        let e = Series::new(0.0, 0.5, &[0.0]).unwrap().signed_integral();
        assert_eq!((e.positive, e.negative), (0.0, 0.0));
    }

    /// Every trailing-window sum from the compensated prefix sums equals the direct sum,
    /// even after a huge early spike that makes naive prefix sums lose small windows.
    #[test]
    fn prefix_windows_survive_a_huge_spike() {
        let mut x = vec![1e12];
        x.extend((0..1000).map(|i| 0.25 + (i % 7) as f64));
        let p = Prefix::new(&x);
        for k in [1, 3, 50] {
            for (j, s, q) in p.windows(k) {
                let direct = sum(x[j - k..j].iter().copied());
                let direct_sq = sum(x[j - k..j].iter().map(|v| v * v));
                assert!(close(s, direct, 1e-15), "k {k} j {j}: {s} vs {direct}");
                assert!(
                    close(q, direct_sq, 1e-15),
                    "k {k} j {j}: {q} vs {direct_sq}"
                );
            }
        }
        // The same with naive prefix sums of squares (1e24 then small terms) is wrong.
        let mut naive = 0.0;
        let prefix: Vec<f64> = std::iter::once(0.0)
            .chain(x.iter().map(|v| {
                naive += v * v;
                naive
            }))
            .collect();
        assert_ne!(prefix[3] - prefix[2], x[2] * x[2]);
    }

    /// `max_window` without the screen: every window evaluated exactly.
    fn max_window_direct(p: &[Dd], k: usize) -> (f64, usize) {
        let kf = k as f64;
        let (mut best, mut best_j) = (f64::NEG_INFINITY, k);
        for j in k..p.len() {
            let mean = p[j].minus(p[j - k]) / kf;
            if mean > best {
                (best, best_j) = (mean, j);
            }
        }
        (best, best_j)
    }

    /// The screened maxima equal the exhaustive ones bit for bit (value and first end),
    /// for the means and the mean squares, on series built to defeat a screen: ties
    /// (integers, plateaus, constants, all zeros), a huge spike before small windows,
    /// sign changes, rising ramps and values near `MAX_MAGNITUDE`'s square root.
    fn screened_equals_direct(x: &[f64]) {
        let p = Prefix::new(x);
        let n = x.len();
        for k in [1, 2, 3, 7, 60, n.div_ceil(2), n] {
            if k > n {
                continue;
            }
            for (pre, hi, bound) in [
                (&p.values, &p.values_hi, p.values_bound),
                (&p.squares, &p.squares_hi, p.squares_bound),
            ] {
                let (a, ja) = max_window(pre, hi, k, bound);
                let (b, jb) = max_window_direct(pre, k);
                assert_eq!(
                    (a.to_bits(), ja),
                    (b.to_bits(), jb),
                    "k {k}: {a} at {ja} vs {b} at {jb}"
                );
            }
        }
    }

    #[test]
    fn screened_window_maxima_equal_exhaustive_ones_on_hard_series() {
        let n = 500;
        let cases: Vec<Vec<f64>> = vec![
            vec![0.0; n],
            vec![1234.5; n],
            (0..n).map(|i| (i % 5) as f64).collect(),
            (0..n)
                .map(|i| if (i / 50) % 2 == 0 { 3.0 } else { -3.0 })
                .collect(),
            (0..n).map(|i| i as f64 * 0.1).collect(),
            (0..n).map(|i| -(i as f64)).collect(),
            std::iter::once(1e12)
                .chain((0..n).map(|i| 0.25 + (i % 7) as f64))
                .collect(),
            (0..n)
                .map(|i| if i % 97 < 20 { 1e49 } else { -1e49 })
                .collect(),
            (0..n).map(|i| 0.1 * (i % 3) as f64 + 0.2).collect(),
            vec![-5.0],
        ];
        for x in &cases {
            screened_equals_direct(x);
        }
    }

    /// One shared prefix gives the same statistics and window maxima, bit for bit, as
    /// the separate calls; `extremes` gives the same peak and trough as `stats`.
    #[test]
    fn stats_and_window_maxima_equal_the_separate_calls() {
        let x: Vec<f64> = (0..3000)
            .map(|i| {
                let t = i as f64;
                1e3 * (0.37 * t).sin() + 0.1 * t + if i % 211 == 0 { 4e3 } else { 0.0 }
            })
            .collect();
        let s = Series::new(18_000.0, 1.0, &x).unwrap();
        let windows = [1.0, 60.0, 900.0, 3600.0];
        let (stats, maxima) = s.stats_and_window_maxima(&windows).unwrap();
        assert_eq!(stats, s.stats());
        assert_eq!(maxima, s.window_maxima(&windows).unwrap());
        let e = s.extremes();
        assert_eq!(
            (e.max, e.max_at_s, e.min, e.min_at_s),
            (stats.max, stats.max_at_s, stats.min, stats.min_at_s)
        );
        assert!(s.stats_and_window_maxima(&[60.0, -1.0]).is_err());
    }

    proptest::proptest! {
        #[test]
        fn screened_window_maxima_equal_exhaustive_ones(
            seed in proptest::prelude::any::<u64>(),
            n in 1usize..400,
            levels in 1u32..6,
            scale_exp in -3i32..7,
        ) {
            // Few distinct levels (ties) times a random scale, with sparse spikes.
            let mut g = seed | 1;
            let mut next = || {
                g ^= g << 13;
                g ^= g >> 7;
                g ^= g << 17;
                g
            };
            let scale = 10f64.powi(scale_exp);
            let x: Vec<f64> = (0..n)
                .map(|_| {
                    let r = next();
                    let level = (r % levels as u64) as f64 - 1.0;
                    let spike = if r >> 60 == 0 { 1e6 } else { 0.0 };
                    (level + spike) * scale
                })
                .collect();
            screened_equals_direct(&x);
        }
    }

    /// A day at 1.2 s steps (72 000 samples) of a substation-like current: a base load
    /// with large steps and a slow ripple. Every window's maximum mean and RMS from the
    /// prefix sums matches a direct compensated sum over every window.
    #[test]
    fn day_long_series_matches_direct_computation() {
        let n = 72_000;
        let dt = 1.2;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                let base = 1500.0 + 800.0 * (t / 5400.0).sin();
                let train = if (i * 7919) % 97 < 20 { 3500.0 } else { 0.0 };
                let regen = if (i * 104_729) % 89 < 6 { -2500.0 } else { 0.0 };
                base + train + regen + (i % 13) as f64 * 0.1
            })
            .collect();
        let s = Series::new(21_600.0, dt, &x).unwrap();
        let windows = crate::metrics::DEFAULT_WINDOWS_S;
        let got = s.window_maxima(&windows).unwrap();
        for (w, g) in windows.iter().zip(&got) {
            let k = ((w / dt).round() as usize).max(1);
            // Plain sums: at most 6000 terms of one sign-mixed magnitude, error ~1e-13.
            let mean_of = |end: usize| x[end - k..end].iter().sum::<f64>() / k as f64;
            let ms_of = |end: usize| x[end - k..end].iter().map(|v| v * v).sum::<f64>() / k as f64;
            let best_mean = (k..=n).map(mean_of).fold(f64::NEG_INFINITY, f64::max);
            let best_ms = (k..=n).map(ms_of).fold(f64::NEG_INFINITY, f64::max);
            assert!(
                close(g.max_mean, best_mean, 1e-11),
                "{w} s: {g:?} vs {best_mean}"
            );
            assert!(close(g.max_rms, best_ms.sqrt(), 1e-11), "{w} s: {g:?}");
            // The reported end times point at windows that reach the maxima.
            let end = ((g.max_mean_end_s - 21_600.0) / dt).round() as usize;
            assert!(close(mean_of(end), best_mean, 1e-11), "{w} s: {g:?}");
            let end = ((g.max_rms_end_s - 21_600.0) / dt).round() as usize;
            assert!(close(ms_of(end), best_ms, 1e-11), "{w} s: {g:?}");
            assert_eq!(g.effective_duration_s, k as f64 * dt);
            assert!(!g.window_longer_than_run);
        }
        // The 1 s window (1 sample at 1.2 s) is the peak sample.
        assert_eq!(got[0].max_mean, s.stats().max);
    }

    #[test]
    fn duration_curve_sorts_and_resamples() {
        // Sorted descending: 9 7 5 3 (each a quarter of the 8 s run).
        let s = Series::new(0.0, 2.0, &[3.0, 9.0, 5.0, 7.0]).unwrap();
        let c = s.duration_curve(5).unwrap();
        let values: Vec<f64> = c.iter().map(|p| p.value).collect();
        assert_eq!(values, [9.0, 7.0, 5.0, 3.0, 3.0]);
        let fr: Vec<f64> = c.iter().map(|p| p.time_fraction).collect();
        assert_eq!(fr, [0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(c[2].time_s, 4.0);
        // Fewer points than samples: 0, 1/2, 1 of 4 samples -> ranks 0, 2, 3.
        let c = s.duration_curve(3).unwrap();
        let values: Vec<f64> = c.iter().map(|p| p.value).collect();
        assert_eq!(values, [9.0, 5.0, 3.0]);
        // A single sample is a flat curve.
        let one = Series::new(0.0, 1.0, &[4.0]).unwrap();
        assert!(
            one.duration_curve(4)
                .unwrap()
                .iter()
                .all(|p| p.value == 4.0)
        );
    }
}
