//! One train's motion between two stops: the driver's strategy (accelerate, hold the limit,
//! coast, brake to a target) and an event-driven integrator.
//!
//! The state (chainage, speed and the energy integrals) is advanced with classical RK4. Every
//! change of force law is an event located by root finding and the step is split there:
//! mode changes, reaching a speed limit, profile breakpoints (gradient, curve, limit), speed
//! kinks of the effort curves, the end of the brake build-up, and the stop itself. Between
//! events the right-hand side is smooth, so results converge as O(h^4) in the step.

use super::params::{TrainParams, all_kinks, running_resistance_n};
use super::track::TrackLookup;
use serde::Serialize;
use std::cell::Cell;

/// What the driver is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Full tractive effort.
    Accelerate,
    /// Holding the speed limit (traction or electric brake as needed).
    Cruise,
    /// No traction, no brake.
    Coast,
    /// Braking towards a target (a stop or a lower limit ahead).
    Brake,
    /// At rest short of the movement authority, waiting for the line ahead to clear.
    Waiting,
    /// At rest at the stopping point.
    Stopped,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Accelerate => "accelerate",
            Mode::Cruise => "cruise",
            Mode::Coast => "coast",
            Mode::Brake => "brake",
            Mode::Waiting => "waiting",
            Mode::Stopped => "stopped",
        }
    }
}

/// How to drive one run from standstill to a stop.
#[derive(Debug, Clone, PartialEq)]
pub struct DrivingPlan {
    /// Where the front of the train stops (m).
    pub stop_m: f64,
    /// Chainage from which the driver coasts instead of holding the limit (m).
    pub coast_from_m: Option<f64>,
    /// While coasting, re-apply traction below this speed (m/s), up to the limit, then
    /// coast again (coast/remotor cycling).
    pub remotor_below_ms: f64,
}

/// Hysteresis of the movement authority (m): a train waiting at its authority restarts,
/// and a train braking for it releases, once the authority is this much beyond where the
/// train could stop. Without it a follower would creep and brake without end.
pub const AUTHORITY_RELEASE_M: f64 = 50.0;
/// A train that comes to rest this close to its stopping point has stopped there (m).
const AT_STOP_TOL_M: f64 = 0.5;

/// Forces on the train at one instant (N), all non-negative except gradient resistance.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Forces {
    pub traction_n: f64,
    pub electric_brake_n: f64,
    pub friction_brake_n: f64,
    pub running_resistance_n: f64,
    pub curve_resistance_n: f64,
    /// Positive uphill, negative downhill.
    pub gradient_resistance_n: f64,
}

impl Forces {
    pub fn resistance_n(&self) -> f64 {
        self.running_resistance_n + self.curve_resistance_n + self.gradient_resistance_n
    }
    pub fn net_n(&self) -> f64 {
        self.traction_n - self.electric_brake_n - self.friction_brake_n - self.resistance_n()
    }
}

/// Energy integrals over a run (J). Wheel quantities are mechanical; electrical ones are
/// at the pantograph.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EnergyTotals {
    pub traction_wheel_j: f64,
    pub electric_brake_wheel_j: f64,
    pub friction_brake_wheel_j: f64,
    pub running_resistance_j: f64,
    pub curve_resistance_j: f64,
    pub gradient_resistance_j: f64,
    /// Electrical energy drawn from the line (motoring plus auxiliaries).
    pub pantograph_drawn_j: f64,
    /// Electrical energy fed back to the line (regeneration net of auxiliaries).
    pub pantograph_returned_j: f64,
}

const N_STATE: usize = 10;
type State = [f64; N_STATE];

impl EnergyTotals {
    fn from_state(y: &State) -> Self {
        Self {
            traction_wheel_j: y[2],
            electric_brake_wheel_j: y[3],
            friction_brake_wheel_j: y[4],
            running_resistance_j: y[5],
            curve_resistance_j: y[6],
            gradient_resistance_j: y[7],
            pantograph_drawn_j: y[8],
            pantograph_returned_j: y[9],
        }
    }
}

/// Braking distance from `v0` to `vt` (m/s) when the brake command rises linearly from
/// zero to `decel` (m/s^2) in `build_up_s` and holds, and the train meanwhile decelerates
/// at least at its natural rate `natural_decel` (resistance only). Piecewise closed form
/// of v = v0 - a0 t - j t^2 / 2, s = v0 t - a0 t^2 / 2 - j t^3 / 6.
pub fn braking_distance_m(
    v0: f64,
    vt: f64,
    natural_decel: f64,
    decel: f64,
    build_up_s: f64,
) -> f64 {
    let dv = v0 - vt;
    if dv <= 0.0 {
        return 0.0;
    }
    if build_up_s <= 0.0 {
        return (v0 * v0 - vt * vt) / (2.0 * decel);
    }
    let a0 = natural_decel.clamp(0.0, decel);
    let jerk = decel / build_up_s;
    // Phase 1: the command is still below the natural deceleration: coast at a0.
    let t1 = a0 / jerk;
    if a0 > 0.0 && a0 * t1 >= dv {
        let t = dv / a0;
        return v0 * t - a0 * t * t / 2.0;
    }
    let d1 = v0 * t1 - a0 * t1 * t1 / 2.0;
    let v1 = v0 - a0 * t1;
    // Phase 2: deceleration rises from a0 to `decel` at the jerk.
    let t2 = (decel - a0) / jerk;
    let dv2 = a0 * t2 + jerk * t2 * t2 / 2.0;
    if v1 - dv2 <= vt {
        let t = (-a0 + (a0 * a0 + 2.0 * jerk * (v1 - vt)).sqrt()) / jerk;
        return d1 + v1 * t - a0 * t * t / 2.0 - jerk * t.powi(3) / 6.0;
    }
    let d2 = v1 * t2 - a0 * t2 * t2 / 2.0 - jerk * t2.powi(3) / 6.0;
    let v2 = v1 - dv2;
    // Phase 3: constant service deceleration.
    d1 + d2 + (v2 * v2 - vt * vt) / (2.0 * decel)
}

/// A point the train must pass at no more than `speed_ms` (a stop has speed 0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    pos_m: f64,
    speed_ms: f64,
}

/// Track properties under the train's front, frozen for one substep: substeps end at
/// profile breakpoints, so an RK4 stage that lands exactly on the next breakpoint must
/// still use this segment's law.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    /// Curve resistance of the train there (N), as [`TrainParams::curve_resistance_n`].
    curve_resistance_n: f64,
    /// Gradient resistance of the train there (N), as
    /// [`TrainParams::gradient_resistance_n`].
    gradient_resistance_n: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Control {
    Traction,
    Hold,
    Coast,
    /// Brake command rising from zero at `started_s` (absolute time).
    BrakeBuildUp {
        started_s: f64,
    },
    /// Brake to a deceleration computed at the start of the substep.
    BrakeTo {
        decel: f64,
    },
    Stopped,
}

/// Thresholds fixed at the start of a substep; an event fires when any function of them
/// turns non-negative.
#[derive(Debug, Clone, Copy)]
struct Events {
    next_breakpoint_m: f64,
    coast_from_m: f64,
    kink_above_ms: f64,
    kink_below_ms: f64,
    /// Speed to reach from below (speed limit) or -inf.
    rise_to_ms: f64,
    /// Speed to reach from above (brake target, remotor speed) or -inf.
    fall_to_ms: f64,
    /// Time at which the brake build-up ends, or +inf.
    build_up_end_s: f64,
    /// Terms already non-negative at the substep start are not events: the mode decision
    /// has dealt with them (a coasting train at its speed limit, say). Nor are terms that
    /// cannot be (an infinite threshold), nor the brake onset when it is not watched.
    armed: [bool; N_EVENTS],
}

impl Events {
    /// The event terms but the brake onset at (t, s, v), in the order of `armed`:
    /// breakpoint, coast point, kink above, kink below, end of build-up, speed to rise
    /// to, speed to fall to.
    fn terms(&self, t: f64, s: f64, v: f64) -> [f64; N_EVENTS - 1] {
        [
            s - self.next_breakpoint_m,
            s - self.coast_from_m,
            v - self.kink_above_ms,
            self.kink_below_ms - v,
            t - self.build_up_end_s,
            v - self.rise_to_ms,
            self.fall_to_ms - v,
        ]
    }
}

const N_EVENTS: usize = 8;

/// The motion of one train over one run; advance it with [`TrainMotion::advance`].
#[derive(Debug, Clone)]
pub struct TrainMotion<'a> {
    params: &'a TrainParams,
    track: &'a TrackLookup,
    plan: DrivingPlan,
    breakpoints: Vec<f64>,
    /// Speeds where the laws of a command have a kink ([`TrainMotion::kinks_of`]).
    traction_kinks: Vec<f64>,
    braking_kinks: Vec<f64>,
    speed_kinks: Vec<f64>,
    /// Speed drops ahead, then the stop, then the movement authority (the last entry, at
    /// +inf when unrestricted).
    targets: Vec<Target>,
    time_s: f64,
    y: State,
    mode: Mode,
    /// Active braking: when it started and the index of the target braked for.
    braking: Option<(f64, usize)>,
    coasting: bool,
    remotoring: bool,
    control: Control,
    stopped_at_s: Option<f64>,
    /// Electrical power the line can deliver for traction and auxiliaries (W); the
    /// tractive effort is cut to fit it. Infinite when the supply is not limiting.
    supply_limit_w: f64,
    /// Last exact [`TrainMotion::brake_onset_unless_below`] evaluation: (s, v) bits and the result. It is a
    /// pure function of (s, v) while the targets stay the same; the integrator asks for
    /// it several times at the same state (end of a substep, mode decision, next
    /// substep's events).
    onset_cache: Cell<Option<OnsetCache>>,
    /// Last state (s, v) bits at which [`TrainMotion::onset_proven_below`] held, and the
    /// lowest floor it was proven for there. The proof holds for every higher floor too,
    /// and the integrator asks at the same state with floors at or above it (the end of a
    /// substep with its negative event value, then the mode decision and the next
    /// substep's events with zero).
    onset_below_cache: Cell<Option<(u64, u64, f64)>>,
    /// Last [`TrainMotion::segment_at`] result and the chainages `[lo, hi)` over which
    /// the track lookups return the same: the integrator asks for nearby chainages over
    /// and over within one substep.
    segment_cache: Cell<Option<(f64, f64, Segment)>>,
    /// The leading targets in non-decreasing order of chainage (not NaN): all but the
    /// authority, or none.
    sorted_targets: usize,
    /// [`onset_bound_params`] of the train.
    onset_bound_params: (f64, f64, bool),
    /// [`TrainParams::mass_effective_kg`] and [`TrainParams::running_resistance_si`],
    /// fixed per train.
    mass_effective_kg: f64,
    running_resistance_si: [f64; 3],
    /// `running_resistance_si` does not fall with speed (`r1, r2 >= 0`).
    resistance_rises_with_speed: bool,
    /// `1 / mass_effective_kg`: the RK4 stages multiply by it (a division there lies on
    /// the chain from each stage's speed to the next).
    inv_mass_effective_per_kg: f64,
    /// Last [`TrainMotion::speed_cap_ms`]: the chainage bits and the cap. It is a pure
    /// function of the chainage while the targets stay the same; the mode decision and
    /// the next substep's events ask for it at the same state.
    cap_cache: Cell<Option<(u64, f64)>>,
    /// Last speed limit under the train, see [`TrainMotion::speed_limit_under_train_ms`].
    limit_cache: Cell<Option<LimitCache>>,
    /// Index of the first breakpoint beyond the train at the last
    /// [`TrainMotion::next_breakpoint_index`]: the train only moves forward within a run,
    /// so the search resumes there.
    breakpoint_cursor: Cell<usize>,
}

/// A speed limit under the train and the intervals `[lo, hi)` of front and rear chainage
/// over which the lookup returns it.
#[derive(Debug, Clone, Copy)]
struct LimitCache {
    front: (f64, f64),
    rear: (f64, f64),
    limit_ms: f64,
}

type OnsetCache = (u64, u64, f64, Option<usize>);

/// Relative and absolute widening of the braking-distance bounds that prune the
/// brake-onset scan, far beyond the rounding error of [`braking_distance_m`].
const ONSET_BOUND_REL: f64 = 1e-6;
const ONSET_BOUND_ABS_M: f64 = 1e-6;

/// Root-finding tolerance for event times (s).
const EVENT_TIME_TOL_S: f64 = 1e-10;
/// Speeds within this of a threshold count as reached (m/s).
const SPEED_TOL_MS: f64 = 1e-9;

/// Tolerance of the root along the Hermite interpolant (s): the Newton steps that follow
/// converge quadratically from there, so it need not be tight.
const HERMITE_ROOT_TOL_S: f64 = 1e-6;
/// Newton iterations on RK4 steps after the interpolant's root, before Illinois takes over.
const NEWTON_STEPS: usize = 4;

/// The cubic Hermite interpolant of one step of length `h` from the states and their
/// derivatives at both ends.
struct Hermite<'s> {
    y0: &'s State,
    f0: &'s State,
    y1: &'s State,
    f1: &'s State,
    h: f64,
}

impl<'s> Hermite<'s> {
    fn new(y0: &'s State, f0: &'s State, y1: &'s State, f1: &'s State, h: f64) -> Self {
        Self { y0, f0, y1, f1, h }
    }

    /// Components 0 and 1 (chainage, speed) at `tau` and their derivatives in `tau`.
    fn position_and_speed(&self, tau: f64) -> ([f64; 2], [f64; 2]) {
        let h = self.h;
        let th = tau / h;
        let (th2, th3) = (th * th, th * th * th);
        let h00 = 2.0 * th3 - 3.0 * th2 + 1.0;
        let h10 = th3 - 2.0 * th2 + th;
        let h01 = 3.0 * th2 - 2.0 * th3;
        let h11 = th3 - th2;
        // d/dtau of the basis (times h for the derivative terms).
        let d00 = (6.0 * th2 - 6.0 * th) / h;
        let d10 = 3.0 * th2 - 4.0 * th + 1.0;
        let d11 = 3.0 * th2 - 2.0 * th;
        let value = |i: usize| {
            h00 * self.y0[i] + h10 * h * self.f0[i] + h01 * self.y1[i] + h11 * h * self.f1[i]
        };
        let slope =
            |i: usize| d00 * (self.y0[i] - self.y1[i]) + d10 * self.f0[i] + d11 * self.f1[i];
        ([value(0), value(1)], [slope(0), slope(1)])
    }
}

/// Illinois false position (falling back to bisection) on a bracket where `f` is
/// negative at `lo` and non-negative at `hi`, down to a width of `tol`. `f` returns the
/// function value and a payload; returns the final bracket and the payload at its upper
/// end, where the function is non-negative.
///
/// Each time the same end is kept again, its value is halved (the Illinois rule; halving
/// only on the first repeat let false position creep towards the root from one side),
/// and a run of three or more steps on one side that has not halved the bracket it
/// began with is cut short by a bisection. A kinked event function (the largest of two
/// terms of very different slopes, as at a speed kink during the brake build-up) then
/// converges like a smooth one: before, 200 iterations could end on a bracket of
/// 0.08 s (`illinois_converges_on_a_kinked_event_function`).
fn illinois<P>(
    mut f: impl FnMut(f64) -> (f64, P),
    (mut lo, mut g_lo): (f64, f64),
    (mut hi, (mut g_hi, mut p_hi)): (f64, (f64, P)),
    tol: f64,
) -> (f64, f64, P) {
    // Steps in a row that replaced the same end (positive: `hi`, negative: `lo`), and
    // the bracket's width when that run began.
    let mut side: i32 = 0;
    let mut run_width = hi - lo;
    for _ in 0..200 {
        if hi - lo <= tol {
            break;
        }
        let mut mid = (lo * g_hi - hi * g_lo) / (g_hi - g_lo);
        let bisect = !(mid > lo && mid < hi) || side.abs() >= 3 && hi - lo > 0.5 * run_width;
        if bisect {
            mid = 0.5 * (lo + hi);
        }
        let (g_mid, p_mid) = f(mid);
        let width = hi - lo;
        if g_mid >= 0.0 {
            if side >= 1 {
                g_lo *= 0.5;
            } else {
                run_width = width;
            }
            (hi, g_hi, p_hi) = (mid, g_mid, p_mid);
            side = side.max(0) + 1;
        } else {
            if side <= -1 {
                g_hi *= 0.5;
            } else {
                run_width = width;
            }
            (lo, g_lo) = (mid, g_mid);
            side = side.min(0) - 1;
        }
        if bisect {
            side = 0;
            run_width = hi - lo;
        }
    }
    #[cfg(test)]
    if !(hi - lo <= tol) {
        tests::UNCONVERGED_SEARCHES.with(|n| n.set(n.get() + 1));
    }
    (lo, hi, p_hi)
}

/// The root of an event function along a step's cubic interpolant, for the Newton steps
/// on RK4 steps of [`TrainMotion::locate_event`]: `f` returns the function and its rate
/// (NaN when unknown), negative at `lo` and non-negative at `hi`. Newton steps from the
/// secant point while they stay inside the bracket, bisection otherwise, until a step
/// falls below a quarter of [`HERMITE_ROOT_TOL_S`] or the bracket below it; where the
/// rate is unknown (the brake onset leads), Illinois on the bracket. Returns the root and
/// the rate there (NaN after Illinois).
fn cubic_root(
    f: impl Fn(f64) -> (f64, f64),
    (mut lo, mut g_lo): (f64, f64),
    (mut hi, mut g_hi): (f64, f64),
) -> (f64, f64) {
    let mut x = lo - g_lo * (hi - lo) / (g_hi - g_lo);
    for _ in 0..200 {
        if !(x > lo && x < hi) {
            x = 0.5 * (lo + hi);
        }
        let (g, rate) = f(x);
        if g >= 0.0 {
            (hi, g_hi) = (x, g);
        } else {
            (lo, g_lo) = (x, g);
        }
        if !(rate.is_finite() && rate > 0.0) {
            let value = |t: f64| (f(t).0, ());
            let (lo, hi, ()) = illinois(value, (lo, g_lo), (hi, (g_hi, ())), HERMITE_ROOT_TOL_S);
            return (0.5 * (lo + hi), f64::NAN);
        }
        let step = g / rate;
        let next = x - step;
        if next > lo && next < hi {
            if step.abs() <= 0.25 * HERMITE_ROOT_TOL_S {
                return (next, rate);
            }
            x = next;
        } else {
            if hi - lo <= HERMITE_ROOT_TOL_S {
                return (0.5 * (lo + hi), rate);
            }
            x = 0.5 * (lo + hi);
        }
    }
    (0.5 * (lo + hi), f64::NAN)
}

/// Service deceleration and build-up time for the onset bounds, and whether the bounds
/// hold (finite, positive deceleration and finite build-up).
fn onset_bound_params(p: &TrainParams) -> (f64, f64, bool) {
    let decel = p.service_deceleration_ms2;
    let build_up = p.brake_build_up_s.max(0.0);
    let bounded = decel > 0.0 && decel.is_finite() && build_up.is_finite();
    (decel, build_up, bounded)
}

/// Whether the brake-onset scan considers target `t` from (s, v): not behind the train
/// and slower than it.
#[inline]
fn onset_target_ahead(t: &Target, s: f64, v: f64) -> bool {
    !(t.pos_m < s - 1e-6 || v <= t.speed_ms + SPEED_TOL_MS)
}

/// Bounds of the onset function g = d - (pos - s) of target `t` from (s, v): the braking
/// distance from `v` to the target speed lies within `[(v^2 - vt^2) / 2a, v T + (v^2 -
/// vt^2) / 2a]` for service deceleration `a` and build-up `T`, widened for rounding;
/// monotone rounding keeps the computed g between them.
#[inline]
fn onset_bounds(t: &Target, s: f64, v: f64, decel: f64, build_up: f64) -> (f64, f64) {
    let gap = t.pos_m - s;
    let plain = (v * v - t.speed_ms * t.speed_ms) / (2.0 * decel);
    let lo = plain * (1.0 - ONSET_BOUND_REL) - ONSET_BOUND_ABS_M;
    let hi = (v * build_up + plain) * (1.0 + ONSET_BOUND_REL) + ONSET_BOUND_ABS_M;
    (lo - gap, hi - gap)
}

impl<'a> TrainMotion<'a> {
    /// A train at rest with its front at `start_m`, at time `start_s`.
    pub fn new(
        params: &'a TrainParams,
        track: &'a TrackLookup,
        start_m: f64,
        start_s: f64,
        plan: DrivingPlan,
    ) -> Self {
        let mut targets: Vec<Target> = track
            .speed_drops_ms(start_m, plan.stop_m)
            .into_iter()
            .map(|(pos_m, speed_ms)| Target { pos_m, speed_ms })
            .collect();
        targets.push(Target {
            pos_m: plan.stop_m,
            speed_ms: 0.0,
        });
        targets.push(Target {
            pos_m: f64::INFINITY,
            speed_ms: 0.0,
        });
        let sorted_targets = targets.len() - 1;
        let sorted_targets = if targets[..sorted_targets].is_sorted_by(|a, b| a.pos_m <= b.pos_m) {
            sorted_targets
        } else {
            0
        };
        let mut y = [0.0; N_STATE];
        y[0] = start_m;
        let (traction_kinks, braking_kinks) =
            (params.traction_kinks_ms(), params.braking_kinks_ms());
        let running_resistance_si = params.running_resistance_si();
        let [_, r1, r2] = running_resistance_si;
        let mut motion = Self {
            params,
            track,
            breakpoints: track.breakpoints(params.length_m),
            speed_kinks: all_kinks(&traction_kinks, &braking_kinks),
            traction_kinks,
            braking_kinks,
            targets,
            plan,
            time_s: start_s,
            y,
            mode: Mode::Accelerate,
            braking: None,
            coasting: false,
            remotoring: false,
            control: Control::Traction,
            stopped_at_s: None,
            supply_limit_w: f64::INFINITY,
            onset_cache: Cell::new(None),
            onset_below_cache: Cell::new(None),
            segment_cache: Cell::new(None),
            limit_cache: Cell::new(None),
            cap_cache: Cell::new(None),
            breakpoint_cursor: Cell::new(0),
            sorted_targets,
            onset_bound_params: onset_bound_params(params),
            mass_effective_kg: params.mass_effective_kg(),
            running_resistance_si,
            resistance_rises_with_speed: r1 >= 0.0 && r2 >= 0.0,
            inv_mass_effective_per_kg: 1.0 / params.mass_effective_kg(),
        };
        motion.decide();
        motion
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }
    pub fn pos_m(&self) -> f64 {
        self.y[0]
    }
    pub fn speed_ms(&self) -> f64 {
        self.y[1]
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Limits how far the train may go (m): the end of its movement authority, e.g. the
    /// rear of the train ahead less a margin, or the next red signal. `None` lifts it.
    /// It is fixed during each [`TrainMotion::advance`]; call it between steps.
    pub fn set_authority_m(&mut self, end_m: Option<f64>) {
        let i = self.authority_index();
        let end_m = end_m.unwrap_or(f64::INFINITY);
        if self.targets[i].pos_m.to_bits() != end_m.to_bits() {
            // The brake onset depends on the targets: a cached value is stale.
            self.targets[i].pos_m = end_m;
            self.onset_cache.set(None);
            self.onset_below_cache.set(None);
            self.cap_cache.set(None);
        }
        self.decide();
    }

    pub fn authority_m(&self) -> Option<f64> {
        let end = self.targets[self.authority_index()].pos_m;
        end.is_finite().then_some(end)
    }

    /// True while the movement authority holds the train back: braking for it or waiting.
    pub fn is_held_by_authority(&self) -> bool {
        self.mode == Mode::Waiting
            || self
                .braking
                .is_some_and(|(_, target)| target == self.authority_index())
    }

    fn authority_index(&self) -> usize {
        self.targets.len() - 1
    }

    /// Distance to stand still from here with a service brake application started now,
    /// build-up included (m): the braking distance the separation rules are about.
    pub fn stopping_distance_m(&self) -> f64 {
        let (s, v) = (self.y[0], self.y[1]);
        let p = self.params;
        braking_distance_m(
            v,
            0.0,
            self.natural_decel_ms2(s, v),
            p.service_deceleration_ms2,
            p.brake_build_up_s,
        )
    }

    /// How far beyond the point where the train could stop the authority lies (m).
    fn authority_slack_m(&self) -> f64 {
        self.targets[self.authority_index()].pos_m - self.y[0] - self.stopping_distance_m()
    }

    /// True when the train stands short of its stop with too little effort to move.
    pub fn is_stalled(&self) -> bool {
        self.mode == Mode::Accelerate && self.y[1] <= 0.0 && self.acceleration_ms2() <= 0.0
    }

    /// Exact time of the stop, once stopped.
    pub fn stopped_at_s(&self) -> Option<f64> {
        self.stopped_at_s
    }
    pub fn energy(&self) -> EnergyTotals {
        EnergyTotals::from_state(&self.y)
    }

    /// Forces acting now.
    pub fn forces(&self) -> Forces {
        self.forces_at(
            self.control,
            self.segment_at(self.y[0]),
            self.time_s,
            self.y[1],
        )
    }

    /// Acceleration now (m/s^2).
    pub fn acceleration_ms2(&self) -> f64 {
        self.derivative(
            self.control,
            self.segment_at(self.y[0]),
            self.time_s,
            &self.y,
        )[1]
    }

    /// Electrical power at the pantograph now (W): positive drawn, negative fed back.
    pub fn electrical_power_w(&self) -> f64 {
        self.electrical_power_of(&self.forces(), self.y[1])
    }

    /// Electrical power the driver's command asks for now, whatever the supply can give
    /// (W): positive drawn, negative fed back. This is what the train requests from the
    /// network; [`TrainMotion::set_supply_limit_w`] passes back what it gets.
    pub fn requested_power_w(&self) -> f64 {
        if self.control == Control::Stopped {
            return self.params.auxiliary_power_w;
        }
        let f = self.raw_forces_at(
            self.control,
            self.segment_at(self.y[0]),
            self.time_s,
            self.y[1],
        );
        self.electrical_power_of(&f, self.y[1])
    }

    /// Limits the electrical power drawn for traction plus auxiliaries (W) until the
    /// next call, e.g. to what the line delivered at the last power flow; `None` lifts
    /// the limit. The tractive force is cut to `(limit - auxiliaries) * efficiency / v`.
    pub fn set_supply_limit_w(&mut self, limit_w: Option<f64>) {
        self.supply_limit_w = limit_w.map_or(f64::INFINITY, |w| w.max(0.0));
    }

    fn electrical_power_of(&self, f: &Forces, v: f64) -> f64 {
        let p = self.params;
        // A zero force draws or returns nothing: skip its efficiency lookup.
        let mut w = p.auxiliary_power_w;
        if f.traction_n != 0.0 {
            w += f.traction_n * v / p.motoring_efficiency.at(v);
        }
        if f.electric_brake_n != 0.0 {
            w -= f.electric_brake_n * v * p.regenerating_efficiency.at(v);
        }
        w
    }

    /// Advances the motion by `dt_s`, splitting the interval at every event.
    pub fn advance(&mut self, dt_s: f64) {
        let end_s = self.time_s + dt_s;
        // A bound on substeps guards against an event that would re-fire forever.
        for _ in 0..10_000 {
            if self.mode == Mode::Stopped || self.time_s >= end_s - EVENT_TIME_TOL_S {
                break;
            }
            let h = end_s - self.time_s;
            let control = self.control;
            let events = self.events();
            // The segment and the first stage are the same for every trial step from here.
            let seg = self.segment_at(self.y[0]);
            let k1 = self.derivative(control, seg, self.time_s, &self.y);
            let y_end = self.rk4(control, seg, self.time_s, &self.y, &k1, h);
            let g_end = self.event_value(&events, self.time_s + h, &y_end);
            if g_end < 0.0 {
                self.time_s += h;
                self.y = y_end;
            } else {
                let (tau, y_tau) = self.locate_event(control, seg, &events, &k1, h, (y_end, g_end));
                self.y = y_tau;
                self.time_s += tau;
            }
            self.decide();
        }
        if self.mode != Mode::Stopped {
            self.time_s = end_s;
        }
    }

    /// The effective speed cap here: the limit under the whole train, the train's top
    /// speed, and any limit drop just ahead (so a target reached at its chainage holds).
    fn speed_cap_ms(&self) -> f64 {
        let s = self.y[0];
        if let Some((ks, cap)) = self.cap_cache.get()
            && ks == s.to_bits()
        {
            return cap;
        }
        let mut cap = self
            .speed_limit_under_train_ms(s)
            .min(self.params.max_speed_ms);
        for t in &self.targets {
            if t.pos_m > s - 1e-6 && t.pos_m - s < 1e-3 && t.speed_ms > 0.0 {
                cap = cap.min(t.speed_ms);
            }
        }
        self.cap_cache.set(Some((s.to_bits(), cap)));
        cap
    }

    /// [`TrackLookup::speed_limit_under_train_ms`] for this train, from a cache of the last
    /// result and the chainages of front and rear over which it holds.
    fn speed_limit_under_train_ms(&self, front_m: f64) -> f64 {
        let rear_m = front_m - self.params.length_m;
        if let Some(c) = self.limit_cache.get()
            && c.front.0 <= front_m
            && front_m < c.front.1
            && c.rear.0 <= rear_m
            && rear_m < c.rear.1
        {
            return c.limit_ms;
        }
        let (limit_ms, front, rear) = self
            .track
            .speed_limit_under_train_with_ranges(front_m, self.params.length_m);
        self.limit_cache.set(Some(LimitCache {
            front,
            rear,
            limit_ms,
        }));
        limit_ms
    }

    fn natural_decel_ms2(&self, s: f64, v: f64) -> f64 {
        let f = self.forces_at(Control::Coast, self.segment_at(s), self.time_s, v);
        f.resistance_n() / self.mass_effective_kg
    }

    /// The scan of [`TrainMotion::brake_onset_unless_below`]. Every target ahead is first bounded
    /// cheaply: the braking distance from `v` to `vt` lies within
    /// `[(v^2 - vt^2) / 2a, v T + (v^2 - vt^2) / 2a]` for service deceleration `a` and
    /// build-up `T` (the deceleration never exceeds `a`, and it reaches `a` within `T`
    /// without the train ever speeding up), widened for rounding. A target whose upper
    /// bound falls below the best lower bound can neither win nor tie, so only the
    /// others get the exact [`braking_distance_m`], in the original order and with the
    /// original arithmetic: the result is the same, bit for bit. The natural
    /// deceleration is needed only for those exact evaluations.
    // Kept out of line: it runs rarely, and the cheap cached and proven paths of
    // `brake_onset_unless_below` inline without its register saves.
    #[inline(never)]
    fn brake_onset_uncached(&self, s: f64, v: f64) -> (f64, Option<usize>) {
        let p = self.params;
        let (decel, build_up, bounded) = self.onset_bound_params;
        let threshold = if bounded {
            self.targets
                .iter()
                .filter(|t| onset_target_ahead(t, s, v))
                .map(|t| onset_bounds(t, s, v, decel, build_up).0)
                .fold(f64::NEG_INFINITY, f64::max)
        } else {
            f64::NEG_INFINITY
        };
        let mut a_nat = None;
        let mut worst = (f64::NEG_INFINITY, None);
        for (i, t) in self.targets.iter().enumerate() {
            if !onset_target_ahead(t, s, v)
                || (bounded && onset_bounds(t, s, v, decel, build_up).1 < threshold)
            {
                continue;
            }
            let a_nat = *a_nat.get_or_insert_with(|| self.natural_decel_ms2(s, v));
            let d = braking_distance_m(
                v,
                t.speed_ms,
                a_nat,
                p.service_deceleration_ms2,
                p.brake_build_up_s,
            );
            let g = d - (t.pos_m - s);
            if g > worst.0 {
                worst = (g, Some(i));
            }
        }
        worst
    }

    /// How far the brake-onset curve is crossed at (s, v): >= 0 means braking must start
    /// now for some target ahead. Returns the value and the target index; or `(-inf,
    /// None)` when the upper bounds of the scan prove the value below `floor`: then
    /// `floor.max(g)` is the same either way (for a `floor` that is not NaN), and so is
    /// `g >= 0.0` for a `floor` of zero. `floor = -inf` always gives the exact value.
    #[inline]
    fn brake_onset_unless_below(&self, s: f64, v: f64, floor: f64) -> (f64, Option<usize>) {
        let key = (s.to_bits(), v.to_bits());
        if let Some((ks, kv, g, target)) = self.onset_cache.get()
            && (ks, kv) == key
        {
            return (g, target);
        }
        if let Some((ks, kv, proven)) = self.onset_below_cache.get()
            && (ks, kv) == key
            && floor >= proven
        {
            // Proven below a floor no higher than this one, at this state: below this too.
            return (f64::NEG_INFINITY, None);
        }
        if floor > f64::NEG_INFINITY && self.onset_proven_below(s, v, floor) {
            self.onset_below_cache.set(Some((key.0, key.1, floor)));
            return (f64::NEG_INFINITY, None);
        }
        let r = self.brake_onset_uncached(s, v);
        self.onset_cache.set(Some((key.0, key.1, r.0, r.1)));
        r
    }

    /// True when every target ahead has an upper onset bound below `floor`, so the scan
    /// of [`TrainMotion::brake_onset_uncached`] returns -inf or the exact g of an ahead
    /// target, below `floor` either way (NaN bounds bound nothing: their g is NaN, which
    /// the scan never picks).
    ///
    /// Over the targets sorted by chainage (all but the authority, unless unsorted), the
    /// bound of a target is at most `C - (pos - s)`, with `C` its formula at target speed
    /// zero: rounding is monotone, `v^2 - vt^2 <= v^2` and the other operations are
    /// monotone in the target speed and chainage. So once that falls below `floor`, it
    /// does for every target beyond.
    ///
    /// If it holds for a floor, it holds for every higher one: the scan stops no later and
    /// finds no more targets above.
    fn onset_proven_below(&self, s: f64, v: f64, floor: f64) -> bool {
        let (decel, build_up, bounded) = self.onset_bound_params;
        if !bounded {
            return false;
        }
        let above = |t: &Target| {
            onset_target_ahead(t, s, v) && onset_bounds(t, s, v, decel, build_up).1 >= floor
        };
        let (sorted, rest) = self.targets.split_at(self.sorted_targets);
        let speed_zero_bound = onset_bounds(
            &Target {
                pos_m: s,
                speed_ms: 0.0,
            },
            s,
            v,
            decel,
            build_up,
        )
        .1;
        // Every target before `first` is behind the train: not ahead.
        let first = sorted.partition_point(|t| t.pos_m < s - 1e-6);
        for t in &sorted[first..] {
            // `(hi + gap) - gap` at `gap = s - s = 0` is `hi`: the formula's `C`.
            if speed_zero_bound - (t.pos_m - s) < floor {
                break;
            }
            if above(t) {
                return false;
            }
        }
        !rest.iter().any(above)
    }

    /// Deceleration that brings the train exactly to the most demanding target ahead; the
    /// service rate for a train that has overrun its stop.
    fn required_decel_ms2(&self) -> f64 {
        let (s, v) = (self.y[0], self.y[1]);
        if s > self.plan.stop_m {
            return self.params.service_deceleration_ms2;
        }
        self.targets
            .iter()
            .filter(|t| t.pos_m > s && v > t.speed_ms)
            .map(|t| (v * v - t.speed_ms * t.speed_ms) / (2.0 * (t.pos_m - s)))
            .fold(0.0, f64::max)
    }

    /// Chooses the mode and control for the next substep from the current state.
    fn decide(&mut self) {
        let (s, v) = (self.y[0], self.y[1]);
        if self.mode == Mode::Stopped {
            return;
        }
        if v <= SPEED_TOL_MS && self.braking.is_none() {
            // At rest: move off only with enough authority ahead.
            if self.authority_slack_m() < AUTHORITY_RELEASE_M {
                self.mode = Mode::Waiting;
                self.control = Control::Stopped;
                return;
            }
            if self.mode == Mode::Waiting {
                self.mode = Mode::Accelerate;
            }
        }
        if let Some((started_s, target)) = self.braking
            && target == self.authority_index()
            && self.authority_slack_m() >= AUTHORITY_RELEASE_M
        {
            // The line ahead has cleared: release the brake, unless another target (the
            // stop, a lower limit) needs it now; then keep braking, for that one.
            // Only a non-negative onset matters here.
            self.braking = match self.brake_onset_unless_below(s, v, 0.0) {
                (g, Some(other)) if g >= 0.0 && other != target => Some((started_s, other)),
                _ => None,
            };
        }
        if let Some((started_s, target)) = self.braking {
            let target_speed_ms = self.targets[target].speed_ms;
            if v <= target_speed_ms + SPEED_TOL_MS {
                // Target reached: a stop, or a lower limit now to be held.
                self.braking = None;
                if target_speed_ms <= 0.0 || v <= SPEED_TOL_MS {
                    self.y[1] = 0.0;
                    self.control = Control::Stopped;
                    if s >= self.plan.stop_m - AT_STOP_TOL_M {
                        self.mode = Mode::Stopped;
                        self.stopped_at_s = Some(self.time_s);
                    } else {
                        self.mode = Mode::Waiting;
                    }
                    return;
                }
            } else {
                self.mode = Mode::Brake;
                self.control =
                    if self.time_s - started_s < self.params.brake_build_up_s - EVENT_TIME_TOL_S {
                        Control::BrakeBuildUp { started_s }
                    } else {
                        Control::BrakeTo {
                            decel: self.required_decel_ms2(),
                        }
                    };
                return;
            }
        }
        if let (g, Some(target)) = self.brake_onset_unless_below(s, v, 0.0)
            && g >= 0.0
        {
            self.braking = Some((self.time_s, target));
            self.mode = Mode::Brake;
            self.control = Control::BrakeBuildUp {
                started_s: self.time_s,
            };
            return;
        }
        if let Some(c) = self.plan.coast_from_m {
            self.coasting |= s >= c - 1e-9;
        }
        let cap = self.speed_cap_ms();
        // Whether the train can hold the cap; needed (and computed) only at the cap.
        let can_hold = || {
            let holding =
                self.forces_at(Control::Hold, self.segment_at(s), self.time_s, v.min(cap));
            holding.traction_n >= holding.resistance_n() - 1e-9 || holding.resistance_n() <= 0.0
        };
        let (mode, control) = if v >= cap - SPEED_TOL_MS {
            let can_hold = can_hold();
            self.y[1] = v.min(cap);
            self.remotoring = false;
            if self.coasting && self.natural_decel_ms2(s, v) >= 0.0 {
                (Mode::Coast, Control::Coast)
            } else if can_hold {
                (Mode::Cruise, Control::Hold)
            } else {
                (Mode::Accelerate, Control::Traction)
            }
        } else if self.coasting && !self.remotoring {
            if v <= self.plan.remotor_below_ms + SPEED_TOL_MS {
                self.remotoring = true;
                (Mode::Accelerate, Control::Traction)
            } else {
                (Mode::Coast, Control::Coast)
            }
        } else {
            (Mode::Accelerate, Control::Traction)
        };
        self.mode = mode;
        self.control = control;
    }

    /// Index of the first breakpoint beyond `s` (more than 1e-9 m): the breakpoints'
    /// `partition_point` (they are sorted), found by walking on from the last index
    /// while the train moves forward, by a binary search otherwise. The search's
    /// dependent loads (every probe waits for the previous one) had been the largest
    /// single cost of a substep in the wall clock (`results/bench/2026-12-15-perf11.md`).
    fn next_breakpoint_index(&self, s: f64) -> usize {
        let x = s + 1e-9;
        let bps = &self.breakpoints;
        let mut i = self.breakpoint_cursor.get().min(bps.len());
        if i == 0 || !(bps[i - 1] <= x) {
            i = bps.partition_point(|&b| b <= x);
        } else {
            while i < bps.len() && bps[i] <= x {
                i += 1;
            }
        }
        self.breakpoint_cursor.set(i);
        i
    }

    /// The speeds where a law that `control` uses from speed `v` on `seg` has a kink:
    /// crossing one is an event (each substep integrates smooth forces), crossing another
    /// is not. Traction uses the effort curve and the motoring efficiency; the brake
    /// build-up the electric brake and the regenerating efficiency; holding a speed uses
    /// either, and so does braking to a deceleration, which needs traction where the
    /// resistance exceeds the braking asked for (`m decel - R < 0`). With that demand not
    /// negative at the start, `decel >= 0` and a running resistance that does not fall
    /// with speed it brakes for the whole substep: the speed falls at `decel`, so `R`
    /// falls and the demand rises. Coasting and standing use neither.
    fn kinks_of(&self, control: Control, seg: Segment, v: f64) -> &[f64] {
        match control {
            Control::Traction => &self.traction_kinks,
            Control::BrakeBuildUp { .. } => &self.braking_kinks,
            Control::BrakeTo { decel }
                if decel >= 0.0
                    && self.resistance_rises_with_speed
                    && self.mass_effective_kg * decel
                        - self
                            .raw_forces_at(control, seg, self.time_s, v)
                            .resistance_n()
                        >= 0.0 =>
            {
                &self.braking_kinks
            }
            Control::Hold | Control::BrakeTo { .. } => &self.speed_kinks,
            Control::Coast | Control::Stopped => &[],
        }
    }

    fn events(&self) -> Events {
        let (s, v) = (self.y[0], self.y[1]);
        let next_breakpoint_m = self
            .breakpoints
            .get(self.next_breakpoint_index(s))
            .copied()
            .unwrap_or(f64::INFINITY);
        let kinks = self.kinks_of(self.control, self.segment_at(s), v);
        let kink_above_ms = kinks
            .iter()
            .copied()
            .find(|&k| k > v + SPEED_TOL_MS)
            .unwrap_or(f64::INFINITY);
        let kink_below_ms = kinks
            .iter()
            .rev()
            .copied()
            .find(|&k| k < v - SPEED_TOL_MS)
            .unwrap_or(f64::NEG_INFINITY);
        let coast_from_m = match self.plan.coast_from_m {
            Some(c) if !self.coasting && c > s => c,
            _ => f64::INFINITY,
        };
        let none = f64::NEG_INFINITY;
        let brake_target_ms = self
            .braking
            .map_or(0.0, |(_, target)| self.targets[target].speed_ms);
        let (rise_to_ms, fall_to_ms, build_up_end_s, watch_brake_onset) = match self.control {
            Control::Traction => (self.speed_cap_ms(), none, f64::INFINITY, true),
            Control::Hold => (none, none, f64::INFINITY, true),
            Control::Coast => {
                let fall = if self.remotoring {
                    none
                } else {
                    self.plan.remotor_below_ms
                };
                (self.speed_cap_ms(), fall, f64::INFINITY, true)
            }
            Control::BrakeBuildUp { started_s } => (
                none,
                brake_target_ms,
                started_s + self.params.brake_build_up_s,
                false,
            ),
            Control::BrakeTo { .. } => (none, brake_target_ms, f64::INFINITY, false),
            Control::Stopped => (none, none, f64::INFINITY, false),
        };
        let mut events = Events {
            next_breakpoint_m,
            coast_from_m,
            kink_above_ms,
            kink_below_ms,
            rise_to_ms,
            fall_to_ms,
            build_up_end_s,
            armed: [true; N_EVENTS],
        };
        // Armed: the term is negative now. For the onset, a value below zero is as good as
        // the exact one.
        let t = self.time_s;
        let onset = if watch_brake_onset {
            self.brake_onset_unless_below(s, v, 0.0).0
        } else {
            f64::NEG_INFINITY
        };
        // A term `x - inf` or `-inf - x` is -inf or NaN whatever x: it never raises the
        // fold of `f64::max` from -inf in `event_value` (never NaN), so it is not armed.
        let (inf, none) = (f64::INFINITY, f64::NEG_INFINITY);
        events.armed = [
            s - next_breakpoint_m < 0.0 && next_breakpoint_m != inf,
            s - coast_from_m < 0.0 && coast_from_m != inf,
            v - kink_above_ms < 0.0 && kink_above_ms != inf,
            kink_below_ms - v < 0.0 && kink_below_ms != none,
            t - build_up_end_s < 0.0 && build_up_end_s != inf,
            v - rise_to_ms < 0.0 && rise_to_ms != inf,
            fall_to_ms - v < 0.0 && fall_to_ms != none,
            onset < 0.0 && watch_brake_onset,
        ];
        events
    }

    /// The largest event function at (t, y): the first time it turns non-negative is the
    /// first event in the substep: `f64::max` folded from `-inf` over the armed terms in
    /// order (breakpoint, coast point, kink above, kink below, end of build-up, speed to
    /// rise to, speed to fall to, brake onset). The onset term comes last, so it is
    /// evaluated only when it could raise the fold (see
    /// [`TrainMotion::brake_onset_unless_below`]).
    fn event_value(&self, e: &Events, t: f64, y: &State) -> f64 {
        let (s, v) = (y[0], y[1]);
        let mut acc = f64::NEG_INFINITY;
        for (&term, &armed) in e.terms(t, s, v).iter().zip(&e.armed) {
            if armed {
                acc = acc.max(term);
            }
        }
        // An unwatched onset term is -inf, which leaves the fold (never NaN) unchanged; it
        // is not armed.
        if e.armed[N_EVENTS - 1] {
            acc = acc.max(self.brake_onset_unless_below(s, v, acc).0);
        }
        acc
    }

    /// [`TrainMotion::event_value`] at chainage and speed `sv` with their rates `dsv`, and
    /// the rate of the largest term (NaN when that is the brake onset, whose rate is not
    /// at hand).
    fn event_value_and_rate(&self, e: &Events, t: f64, sv: [f64; 2], dsv: [f64; 2]) -> (f64, f64) {
        let ([s, v], [ds, dv]) = (sv, dsv);
        // The rates of `Events::terms`, in its order.
        let rates = [ds, ds, dv, -dv, 1.0, dv, -dv];
        let mut acc = (f64::NEG_INFINITY, f64::NAN);
        let terms = e.terms(t, s, v);
        for ((&term, rate), &armed) in terms.iter().zip(rates).zip(&e.armed) {
            if armed && term > acc.0 {
                acc = (term, rate);
            }
        }
        if e.armed[N_EVENTS - 1] {
            let onset = self.brake_onset_unless_below(s, v, acc.0).0;
            if onset > acc.0 {
                acc = (onset, f64::NAN);
            }
        }
        acc
    }

    /// Time into the substep of the first event, within `EVENT_TIME_TOL_S`, on the side
    /// where it has happened, and the state there. `end` is the state at `h` and its event
    /// value.
    ///
    /// The state and its derivative are known at both ends of the step, so the root of the
    /// event function along their cubic Hermite interpolant costs no integration
    /// ([`cubic_root`]: Newton with the leading term's rate along the cubic). It is
    /// within the interpolant's error (O(h^5) in the state) of the root along the RK4
    /// steps, which Newton iterations on RK4 steps then reach; each iterate is pushed a
    /// quarter of the tolerance past the root so the bracket closes from both sides.
    /// Whatever they do not settle, Illinois false position finishes on the bracket.
    #[allow(clippy::too_many_arguments)]
    fn locate_event(
        &self,
        control: Control,
        seg: Segment,
        e: &Events,
        k1: &State,
        h: f64,
        end: (State, f64),
    ) -> (f64, State) {
        let g = |tau: f64| {
            let y = self.rk4(control, seg, self.time_s, &self.y, k1, tau);
            (self.event_value(e, self.time_s + tau, &y), y)
        };
        let (y_end, g_end) = end;
        // At tau = 0 the state is the current one (no integration needed).
        let g_start = self
            .event_value(e, self.time_s, &self.y)
            .min(-f64::MIN_POSITIVE);
        let k_end = self.derivative(control, seg, self.time_s + h, &y_end);
        let cubic = Hermite::new(&self.y, k1, &y_end, &k_end, h);
        let g_cubic = |tau: f64| {
            let (sv, dsv) = cubic.position_and_speed(tau);
            self.event_value_and_rate(e, self.time_s + tau, sv, dsv)
        };
        let (mut guess, mut slope) = cubic_root(g_cubic, (0.0, g_start), (h, g_end));
        if !slope.is_finite() {
            // The brake onset leads there: its rate by a central difference.
            let eta = 1e-6 * h;
            let (a, b) = ((guess - eta).max(0.0), (guess + eta).min(h));
            slope = (g_cubic(b).0 - g_cubic(a).0) / (b - a);
        }
        let (mut lo, mut g_lo) = (0.0, g_start);
        let (mut hi, mut y_hi, mut g_hi) = (h, y_end, g_end);
        for _ in 0..NEWTON_STEPS {
            if hi - lo <= EVENT_TIME_TOL_S || !(guess > lo && guess < hi) {
                break;
            }
            let (g_mid, y_mid) = g(guess);
            if g_mid >= 0.0 {
                (hi, y_hi, g_hi) = (guess, y_mid, g_mid);
            } else {
                (lo, g_lo) = (guess, g_mid);
            }
            if !(slope.is_finite() && slope > 0.0) {
                break;
            }
            let push = if g_mid >= 0.0 { -0.25 } else { 0.25 } * EVENT_TIME_TOL_S;
            guess += push - g_mid / slope;
        }
        let (_, hi, y_hi) = illinois(g, (lo, g_lo), (hi, (g_hi, y_hi)), EVENT_TIME_TOL_S);
        (hi, y_hi)
    }

    fn segment_at(&self, s: f64) -> Segment {
        if let Some((lo, hi, seg)) = self.segment_cache.get()
            && lo <= s
            && s < hi
        {
            return seg;
        }
        let (gradient_per_mille, radius_m, lo, hi) = self.track.gradient_and_radius_with_range(s);
        let p = self.params;
        let seg = Segment {
            curve_resistance_n: p.curve_resistance_n(radius_m),
            gradient_resistance_n: p.gradient_resistance_n(gradient_per_mille),
        };
        self.segment_cache.set(Some((lo, hi, seg)));
        seg
    }

    /// Forces with the tractive effort cut to the supply limit.
    fn forces_at(&self, control: Control, seg: Segment, t: f64, v: f64) -> Forces {
        self.forces_inline(control, seg, t, v)
    }

    /// [`TrainMotion::forces_at`], inlined into the RK4 stages
    /// ([`TrainMotion::derivative`]): out of line, its `Forces` came back through the
    /// stack, written field by field and read back in pairs, which store-to-load
    /// forwarding cannot serve, on the serial chain from one stage to the next
    /// (`results/bench/2026-12-15-perf11.md`). The other callers keep the call.
    #[inline(always)]
    fn forces_inline(&self, control: Control, seg: Segment, t: f64, v: f64) -> Forces {
        let mut f = self.raw_forces_inline(control, seg, t, v);
        if f.traction_n > 0.0 && self.supply_limit_w.is_finite() && v > 0.0 {
            let p = self.params;
            let wheel_w =
                (self.supply_limit_w - p.auxiliary_power_w).max(0.0) * p.motoring_efficiency.at(v);
            f.traction_n = f.traction_n.min(wheel_w / v);
        }
        f
    }

    /// Forces as the driver commands them, without the supply limit.
    fn raw_forces_at(&self, control: Control, seg: Segment, t: f64, v: f64) -> Forces {
        self.raw_forces_inline(control, seg, t, v)
    }

    /// [`TrainMotion::raw_forces_at`] inlined (see [`TrainMotion::forces_inline`]).
    #[inline(always)]
    fn raw_forces_inline(&self, control: Control, seg: Segment, t: f64, v: f64) -> Forces {
        let p = self.params;
        let mut f = Forces {
            running_resistance_n: running_resistance_n(&self.running_resistance_si, v),
            curve_resistance_n: seg.curve_resistance_n,
            gradient_resistance_n: seg.gradient_resistance_n,
            ..Forces::default()
        };
        let r = f.resistance_n();
        let m = self.mass_effective_kg;
        // Net retarding force the driver asks for, beyond resistance; negative means the
        // command needs traction.
        let brake_demand_n = match control {
            Control::Traction => {
                f.traction_n = p.max_tractive_force_n(v);
                return f;
            }
            Control::Coast | Control::Stopped => return f,
            Control::Hold => -r,
            Control::BrakeBuildUp { started_s } => {
                let ramp =
                    p.service_deceleration_ms2 * ((t - started_s) / p.brake_build_up_s).min(1.0);
                (m * ramp - r).max(0.0)
            }
            Control::BrakeTo { decel } => m * decel - r,
        };
        if brake_demand_n >= 0.0 {
            // Blending: electric brake first, friction for the rest.
            f.electric_brake_n = brake_demand_n.min(p.max_electric_brake_force_n(v));
            f.friction_brake_n = brake_demand_n - f.electric_brake_n;
        } else {
            f.traction_n = (-brake_demand_n).min(p.max_tractive_force_n(v));
        }
        f
    }

    // Inlined into the RK4 stages: the call and the returned array cost more than the
    // body at this many calls.
    #[inline(always)]
    fn derivative(&self, control: Control, seg: Segment, t: f64, y: &State) -> State {
        let v = y[1];
        if control == Control::Stopped {
            // Standing still: only the auxiliaries draw power.
            let mut d = [0.0; N_STATE];
            d[8] = self.params.auxiliary_power_w;
            return d;
        }
        let f = self.forces_inline(control, seg, t, v);
        let mut a = if control == Control::Hold && f.net_n().abs() < 1e-6 {
            0.0
        } else {
            // a = F_eff / M, M with the rotating mass (domain.md section 1).
            f.net_n() * self.inv_mass_effective_per_kg
        };
        if v <= 0.0 && a < 0.0 {
            // A train too weak for the gradient stands on its brakes; it does not roll back.
            a = 0.0;
        }
        let p_elec = self.electrical_power_of(&f, v);
        [
            v,
            a,
            f.traction_n * v,
            f.electric_brake_n * v,
            f.friction_brake_n * v,
            f.running_resistance_n * v,
            f.curve_resistance_n * v,
            f.gradient_resistance_n * v,
            p_elec.max(0.0),
            (-p_elec).max(0.0),
        ]
    }

    /// One classical Runge-Kutta step of length `h` from (t, y), with the track segment
    /// where it starts, `seg`; `k1` is the first stage there.
    fn rk4(&self, control: Control, seg: Segment, t: f64, y: &State, k1: &State, h: f64) -> State {
        let add = |a: &State, k: &State, c: f64| -> State {
            let mut out = *a;
            for i in 0..N_STATE {
                out[i] += c * k[i];
            }
            out
        };
        let k2 = self.derivative(control, seg, t + h / 2.0, &add(y, k1, h / 2.0));
        let k3 = self.derivative(control, seg, t + h / 2.0, &add(y, &k2, h / 2.0));
        let k4 = self.derivative(control, seg, t + h, &add(y, &k3, h));
        let mut out = *y;
        for i in 0..N_STATE {
            out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn braking_distance_without_build_up_is_v2_over_2a() {
        assert!((braking_distance_m(20.0, 0.0, 0.0, 1.0, 0.0) - 200.0).abs() < 1e-12);
        assert!((braking_distance_m(20.0, 10.0, 0.0, 1.0, 0.0) - 150.0).abs() < 1e-12);
    }

    #[test]
    fn braking_distance_with_build_up_matches_closed_form() {
        // a = 1 m/s^2 reached after T = 2 s (jerk 0.5): ramp loses a T / 2 = 1 m/s over
        // v0 T - j T^3 / 6 = 40 - 0.6667 m, then 19^2 / 2 = 180.5 m.
        let d = braking_distance_m(20.0, 0.0, 0.0, 1.0, 2.0);
        assert!((d - (40.0 - 8.0 * 0.5 / 6.0 + 180.5)).abs() < 1e-12);
        // Short ramp-only stop: from 0.25 m/s, t = sqrt(2 x 0.25 / 0.5) = 1 s,
        // d = 0.25 - 0.5 / 6.
        let d = braking_distance_m(0.25, 0.0, 0.0, 1.0, 2.0);
        assert!((d - (0.25 - 0.5 / 6.0)).abs() < 1e-12);
    }

    #[test]
    fn braking_distance_with_natural_deceleration_is_shorter() {
        let plain = braking_distance_m(20.0, 0.0, 0.0, 1.0, 14.0);
        let with_resistance = braking_distance_m(20.0, 0.0, 0.1, 1.0, 14.0);
        assert!(with_resistance < plain);
        // Continuity at a0 -> 0.
        let tiny = braking_distance_m(20.0, 0.0, 1e-12, 1.0, 14.0);
        assert!((tiny - plain).abs() < 1e-6);
    }

    #[test]
    fn hermite_interpolant_is_exact_for_cubics() {
        // s = 1 + 2 t + 3 t^2 / 2 - t^3 / 6 and its derivative, on a step of 2 s.
        let s = |t: f64| 1.0 + 2.0 * t + 1.5 * t * t - t.powi(3) / 6.0;
        let ds = |t: f64| 2.0 + 3.0 * t - 0.5 * t * t;
        let h = 2.0;
        let (mut y0, mut f0, mut y1, mut f1) = (
            [0.0; N_STATE],
            [0.0; N_STATE],
            [0.0; N_STATE],
            [0.0; N_STATE],
        );
        (y0[0], f0[0], y1[0], f1[0]) = (s(0.0), ds(0.0), s(h), ds(h));
        // The speed component: a quadratic and its derivative.
        let v = |t: f64| 3.0 - t + 0.25 * t * t;
        let dv = |t: f64| -1.0 + 0.5 * t;
        (y0[1], f0[1], y1[1], f1[1]) = (v(0.0), dv(0.0), v(h), dv(h));
        let cubic = Hermite::new(&y0, &f0, &y1, &f1, h);
        for tau in [0.0, 0.3, 1.0, 1.7, 2.0] {
            let ([s_at, v_at], [ds_at, dv_at]) = cubic.position_and_speed(tau);
            assert!((s_at - s(tau)).abs() < 1e-13, "tau {tau}");
            assert!((v_at - v(tau)).abs() < 1e-13, "tau {tau}");
            assert!((ds_at - ds(tau)).abs() < 1e-13, "tau {tau}: rate {ds_at}");
            assert!((dv_at - dv(tau)).abs() < 1e-13, "tau {tau}: rate {dv_at}");
        }
    }

    thread_local! {
        /// Illinois searches on this thread that stopped at their iteration limit with a
        /// bracket wider than their tolerance.
        pub(super) static UNCONVERGED_SEARCHES: std::cell::Cell<u64> =
            const { std::cell::Cell::new(0) };
    }

    /// Whole runs of the reference EMU between the stations of both bundled profiles
    /// (gradients, curves, a speed restriction), flat out and coasting to a supplement,
    /// at several steps: every event search converges. Before the Illinois fix (and the
    /// Newton search on the cubic) 3 searches here stopped at their iteration limit.
    #[test]
    fn event_searches_converge_over_whole_runs() {
        let p = crate::dynamics::run::tests::emu();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        UNCONVERGED_SEARCHES.with(|n| n.set(0));
        let mut runs = 0;
        for file in [
            "networks/hilly_test_track.json",
            "networks/seed_section.json",
        ] {
            let text = std::fs::read_to_string(root.join(file)).unwrap();
            let profile: crate::model::TrackProfile = serde_json::from_str(&text).unwrap();
            let track = TrackLookup::new(&profile);
            for leg in profile.stations.windows(2) {
                let (a, b) = (leg[0].chainage_m, leg[1].chainage_m);
                for dt_s in [1.0, 0.7, 0.5, 0.3] {
                    let mut spec = crate::dynamics::run::RunSpec::new(a, b);
                    spec.dt_s = dt_s;
                    let flat_out = crate::dynamics::run::simulate_run(&p, &track, &spec).unwrap();
                    spec.coast = crate::dynamics::run::CoastPolicy::MeetRunningTime(
                        1.08 * flat_out.running_time_s,
                    );
                    crate::dynamics::run::simulate_run(&p, &track, &spec).unwrap();
                    runs += 2;
                }
            }
        }
        assert!(runs >= 24);
        assert_eq!(UNCONVERGED_SEARCHES.with(|n| n.get()), 0);
    }

    /// The reference study's first quarter of an hour (trains under movement authority
    /// and supply limits): every event search converges. Before the Illinois fix (and the
    /// Newton search on the cubic) 10 searches here stopped at their iteration limit, one
    /// of them at a speed kink during a brake build-up (05:39, DN-1) with a bracket of
    /// 0.08 s.
    #[test]
    fn event_searches_converge_in_the_reference_study() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = tempfile::tempdir().unwrap();
        let study = serde_json::json!({
            "name": "reference study, 05:30-05:45",
            "network": root.join("networks/metro_line_1500v.json"),
            "timetable": root.join("timetables/metro_line_1500v_weekday.json"),
            "rolling_stock": {"emu8": root.join("rolling_stock/krri_emu_8car_1500v.json")},
            "start": "05:30:00",
            "end": "05:45:00",
            "step_s": 1
        });
        let path = dir.path().join("study.json");
        std::fs::write(&path, study.to_string()).unwrap();
        UNCONVERGED_SEARCHES.with(|n| n.set(0));
        let run = crate::study::run::run_study(&path, &mut |_, _| {}).unwrap();
        assert!(run.summary.services_run > 0 && run.summary.electrical.is_some());
        assert_eq!(UNCONVERGED_SEARCHES.with(|n| n.get()), 0);
    }

    /// The event function met at a speed kink during a brake build-up on the reference
    /// day (05:39, DN-1): the largest of a slowly rising term and a steep one, negative
    /// at the start by only 1e-4. Illinois then halved the kept end's value only on its
    /// first repeat, false position crept along the slow term and 200 iterations ended
    /// on a bracket of 0.08 s; the event was located 0.02 s late.
    fn kinked_event_function(t: f64) -> f64 {
        (-9.56e-5 + 0.092 * t).max(16.6 * (t - 0.001046))
    }

    #[test]
    fn illinois_converges_on_a_kinked_event_function() {
        let f = |t: f64| (kinked_event_function(t), ());
        let (lo, hi) = (0.0, 0.16066);
        let (g_lo, g_hi) = (kinked_event_function(lo), kinked_event_function(hi));
        // The slow term's root comes first.
        let root = 9.56e-5 / 0.092;
        for tol in [1e-6, 1e-10] {
            let mut evaluations = 0;
            let counted = |t: f64| {
                evaluations += 1;
                f(t)
            };
            let (a, b, ()) = illinois(counted, (lo, g_lo), (hi, (g_hi, ())), tol);
            assert!(b - a <= tol, "bracket [{a}, {b}] at tolerance {tol}");
            assert!(
                a <= root + 1e-15 && root <= b + 1e-15,
                "[{a}, {b}] misses {root}"
            );
            assert!(evaluations < 100, "{evaluations} evaluations");
        }
    }

    #[test]
    fn illinois_converges_on_smooth_functions_in_a_few_steps() {
        for (f, root, most) in [
            ((|t: f64| t * t - 0.3) as fn(f64) -> f64, 0.3f64.sqrt(), 12),
            (|t: f64| t.exp() - 2.0, 2f64.ln(), 12),
            (|t: f64| 16.6 * (t - 0.001046), 0.001046, 30),
        ] {
            let mut evaluations = 0;
            let counted = |t: f64| {
                evaluations += 1;
                (f(t), ())
            };
            let (a, b, ()) = illinois(counted, (0.0, f(0.0)), (1.0, (f(1.0), ())), 1e-10);
            assert!(b - a <= 1e-10 && a <= root + 1e-15 && root <= b + 1e-15);
            assert!(
                evaluations <= most,
                "{evaluations} evaluations for root {root}"
            );
        }
    }

    #[test]
    fn cubic_root_finds_smooth_kinked_and_rate_less_roots() {
        // Smooth: Newton from the secant point, the rate returned.
        let (r, rate) = cubic_root(|t: f64| (t * t - 0.3, 2.0 * t), (0.0, -0.3), (1.0, 0.7));
        assert!((r - 0.3f64.sqrt()).abs() < 1e-9 && (rate - 2.0 * r).abs() < 1e-6);
        // Kinked: the rate of the largest term.
        let kinked = |t: f64| {
            let (a, b) = (-9.56e-5 + 0.092 * t, 16.6 * (t - 0.001046));
            if a >= b { (a, 0.092) } else { (b, 16.6) }
        };
        let (r, _) = cubic_root(kinked, (0.0, kinked(0.0).0), (0.16066, kinked(0.16066).0));
        assert!(
            (r - 9.56e-5 / 0.092).abs() < 0.5 * HERMITE_ROOT_TOL_S,
            "root {r}"
        );
        // Without a rate (the brake onset leads): Illinois on the bracket, no rate.
        let (r, rate) = cubic_root(
            |t: f64| (kinked_event_function(t), f64::NAN),
            (0.0, kinked_event_function(0.0)),
            (0.16066, kinked_event_function(0.16066)),
        );
        assert!((r - 9.56e-5 / 0.092).abs() < HERMITE_ROOT_TOL_S && rate.is_nan());
    }

    /// A train on level track with no running resistance, below its base speed: constant
    /// acceleration a = F / M, so each event time is known in closed form.
    fn constant_acceleration_train() -> (TrainParams, TrackLookup) {
        let mut stock = crate::dynamics::params::tests::one_tonne();
        stock.running_resistance = crate::model::RunningResistance {
            a_kgf_per_t: 0.0,
            b_kgf_per_t_per_kmh: 0.0,
            c_kgf_per_t_per_kmh2: 0.0,
        };
        let profile: crate::model::TrackProfile =
            serde_json::from_str(r#"{"name": "flat", "end_m": 3000, "line_speed_kmh": 100}"#)
                .unwrap();
        (TrainParams::from_stock(&stock), TrackLookup::new(&profile))
    }

    fn located_event(m: &TrainMotion, h: f64) -> (f64, State) {
        let control = m.control;
        let events = m.events();
        let seg = m.segment_at(m.y[0]);
        let k1 = m.derivative(control, seg, m.time_s, &m.y);
        let y_end = m.rk4(control, seg, m.time_s, &m.y, &k1, h);
        let g_end = m.event_value(&events, m.time_s + h, &y_end);
        assert!(g_end >= 0.0, "no event within {h} s");
        m.locate_event(control, seg, &events, &k1, h, (y_end, g_end))
    }

    #[test]
    fn events_are_located_at_their_closed_form_times_under_constant_acceleration() {
        let (p, t) = constant_acceleration_train();
        let a = p.max_tractive_force_n / p.mass_effective_kg();
        let plan = |coast_from_m| DrivingPlan {
            stop_m: 2500.0,
            coast_from_m,
            remotor_below_ms: 0.0,
        };
        // Speed event: the effort curve's base speed (35 km/h) is the first kink of the
        // traction laws above rest, reached at v / a; the electric brake's fade (3 and
        // 8 km/h, crossed in the first 2.6 s) is not an event under traction.
        let m = TrainMotion::new(&p, &t, 100.0, 5.0, plan(None));
        let kink = p.traction_base_speed_ms;
        let (tau, y) = located_event(&m, 12.0);
        let exact = kink / a;
        assert!(
            tau >= exact - 1e-12 && tau - exact <= EVENT_TIME_TOL_S,
            "{tau} vs {exact}"
        );
        assert!(y[1] >= kink && y[1] - kink < 1e-9);
        assert!((y[0] - (100.0 + a * tau * tau / 2.0)).abs() < 1e-12);
        // Position event: coasting from 100.3 m, reached at sqrt(2 x 0.3 / a), before the
        // kink.
        let m = TrainMotion::new(&p, &t, 100.0, 5.0, plan(Some(100.3)));
        let (tau, y) = located_event(&m, 2.0);
        let exact = (2.0 * 0.3 / a).sqrt();
        assert!(exact < kink / a);
        assert!(
            tau >= exact - 1e-12 && tau - exact <= EVENT_TIME_TOL_S,
            "{tau} vs {exact}"
        );
        assert!(y[0] >= 100.3 && y[0] - 100.3 < 1e-9);
        assert!((y[1] - a * tau).abs() < 1e-12);
    }

    #[test]
    fn a_command_watches_only_the_kinks_of_the_laws_it_uses() {
        let (p, t) = constant_acceleration_train();
        let plan = DrivingPlan {
            stop_m: 2500.0,
            coast_from_m: None,
            remotor_below_ms: 0.0,
        };
        let m = TrainMotion::new(&p, &t, 100.0, 5.0, plan);
        let kmh = |v: f64| v / 3.6;
        // Effort curve: 35 and 70 km/h; electric brake: fade 3 to 8 km/h, base speed
        // 50 km/h; constant efficiencies.
        let traction = [kmh(35.0), kmh(70.0)];
        let braking = [kmh(3.0), kmh(8.0), kmh(50.0)];
        let either = [kmh(3.0), kmh(8.0), kmh(35.0), kmh(50.0), kmh(70.0)];
        let (seg, v) = (m.segment_at(m.y[0]), kmh(60.0));
        let kinks = |m: &TrainMotion, control| m.kinks_of(control, seg, v).to_vec();
        assert_eq!(kinks(&m, Control::Traction), traction);
        assert_eq!(kinks(&m, Control::BrakeBuildUp { started_s: 0.0 }), braking);
        assert_eq!(kinks(&m, Control::Hold), either);
        assert!(kinks(&m, Control::Coast).is_empty());
        assert!(kinks(&m, Control::Stopped).is_empty());
        // Braking to a deceleration on level track without resistance: the demand
        // m decel is not negative for decel >= 0; below zero it may need traction.
        assert_eq!(kinks(&m, Control::BrakeTo { decel: 0.5 }), braking);
        assert_eq!(kinks(&m, Control::BrakeTo { decel: 0.0 }), braking);
        assert_eq!(kinks(&m, Control::BrakeTo { decel: -0.1 }), either);
        // Up 20 per mille the gradient (196 N) exceeds m decel (114 N) at 0.1 m/s^2.
        let uphill = TrackLookup::new(
            &serde_json::from_str(
                r#"{"name": "up", "end_m": 3000, "line_speed_kmh": 100,
                    "gradients": [{"from_m": 0, "to_m": 3000, "per_mille": 20}]}"#,
            )
            .unwrap(),
        );
        let plan = m.plan.clone();
        let up = TrainMotion::new(&p, &uphill, 100.0, 5.0, plan.clone());
        let up_seg = up.segment_at(up.y[0]);
        let demand = |decel: f64| up.mass_effective_kg * decel - up_seg.gradient_resistance_n;
        assert!(demand(0.1) < 0.0 && demand(0.2) > 0.0);
        assert_eq!(
            up.kinks_of(Control::BrakeTo { decel: 0.1 }, up_seg, v),
            either
        );
        assert_eq!(
            up.kinks_of(Control::BrakeTo { decel: 0.2 }, up_seg, v),
            braking
        );
        // A running resistance that falls with speed: the demand may fall as the train
        // slows, so braking to a deceleration watches both.
        let mut falling = p.clone();
        falling.davis_kgf_per_t = [0.0, -0.001, 0.0];
        let m2 = TrainMotion::new(&falling, &t, 100.0, 5.0, plan);
        assert_eq!(kinks(&m2, Control::BrakeTo { decel: 0.5 }), either);
        // From rest under traction the fade's kinks are not events: none in 3 s.
        let (control, seg) = (m.control, m.segment_at(m.y[0]));
        assert_eq!(control, Control::Traction);
        let k1 = m.derivative(control, seg, m.time_s, &m.y);
        let y_end = m.rk4(control, seg, m.time_s, &m.y, &k1, 3.0);
        assert!(y_end[1] > kmh(8.0));
        assert!(m.event_value(&m.events(), m.time_s + 3.0, &y_end) < 0.0);
    }

    fn seed_emu_on_level_track() -> (TrainParams, TrackLookup) {
        let stock: crate::model::RollingStock =
            serde_json::from_str(include_str!("../../rolling_stock/krri_emu_8car_1500v.json"))
                .unwrap();
        let profile: crate::model::TrackProfile =
            serde_json::from_str(include_str!("../../networks/seed_section.json")).unwrap();
        (TrainParams::from_stock(&stock), TrackLookup::new(&profile))
    }

    #[test]
    fn breakpoint_cursor_finds_what_the_binary_search_finds() {
        let (params, track) = seed_emu_on_level_track();
        let plan = DrivingPlan {
            stop_m: 1000.0,
            coast_from_m: None,
            remotor_below_ms: 0.0,
        };
        let m = TrainMotion::new(&params, &track, 0.0, 0.0, plan);
        let bps = m.breakpoints.clone();
        assert!(bps.len() > 3, "{bps:?}");
        let last = *bps.last().unwrap();
        // Forward in small and large steps, onto and around the breakpoints themselves,
        // then backwards and jumps (the cursor is only a hint).
        let mut probes: Vec<f64> = (0..400).map(|i| i as f64 * (last + 50.0) / 400.0).collect();
        probes.extend(bps.iter().flat_map(|&b| [b - 1e-9, b, b + 5e-10, b + 2e-9]));
        probes.sort_by(f64::total_cmp);
        probes.extend([
            last + 1.0,
            0.0,
            last * 0.5,
            -10.0,
            last * 0.25,
            f64::NAN,
            3.0,
        ]);
        for &s in &probes {
            let expected = bps.partition_point(|&b| b <= s + 1e-9);
            assert_eq!(m.next_breakpoint_index(s), expected, "s = {s}");
        }
    }

    #[test]
    fn a_movement_authority_holds_the_train_short_and_releases_it() {
        let (p, t) = seed_emu_on_level_track();
        let plan = DrivingPlan {
            stop_m: 3750.0,
            coast_from_m: None,
            remotor_below_ms: 8.0,
        };
        let mut m = TrainMotion::new(&p, &t, 250.0, 0.0, plan);
        m.set_authority_m(Some(1500.0));
        let mut waited_s = 0.0;
        for _ in 0..300 {
            m.advance(1.0);
            assert!(
                m.pos_m() <= 1500.0 + 1e-6,
                "passed the authority: {}",
                m.pos_m()
            );
            if m.mode() == Mode::Waiting {
                waited_s += 1.0;
                assert!(m.is_held_by_authority());
            }
        }
        assert!(waited_s > 100.0, "never waited");
        assert!(m.pos_m() > 1499.0, "stopped {} m short", 1500.0 - m.pos_m());
        assert_eq!(m.stopped_at_s(), None);
        // Authority moved only a little: still waiting (hysteresis).
        m.set_authority_m(Some(1520.0));
        m.advance(1.0);
        assert_eq!(m.mode(), Mode::Waiting);
        // Line clear: it restarts and stops at the platform.
        m.set_authority_m(None);
        for _ in 0..400 {
            m.advance(1.0);
        }
        assert!(m.stopped_at_s().is_some());
        assert!((m.pos_m() - 3750.0).abs() < 0.5);
    }

    #[test]
    fn standing_trains_still_draw_auxiliary_power() {
        let (p, t) = seed_emu_on_level_track();
        let plan = DrivingPlan {
            stop_m: 3750.0,
            coast_from_m: None,
            remotor_below_ms: 8.0,
        };
        let mut m = TrainMotion::new(&p, &t, 250.0, 0.0, plan);
        m.set_authority_m(Some(250.0));
        m.advance(10.0);
        assert_eq!(m.mode(), Mode::Waiting);
        assert!((m.energy().pantograph_drawn_j - 150e3 * 10.0).abs() < 1e-6);
    }

    /// Regression: lifting the authority while the train was braking for it, already
    /// inside the braking curve of its stop, released the brake and restarted the
    /// build-up too late: the train overran the platform and never stopped.
    #[test]
    fn lifting_the_authority_near_the_stop_keeps_braking_for_the_stop() {
        let (p, t) = seed_emu_on_level_track();
        let plan = DrivingPlan {
            stop_m: 3750.0,
            coast_from_m: None,
            remotor_below_ms: 8.0,
        };
        let mut m = TrainMotion::new(&p, &t, 250.0, 0.0, plan);
        m.set_authority_m(Some(3690.0));
        while !(m.is_held_by_authority() && m.pos_m() > 3500.0) {
            m.advance(1.0);
            assert!(m.time_s() < 400.0);
        }
        m.set_authority_m(None);
        for _ in 0..300 {
            m.advance(1.0);
        }
        assert!(
            m.stopped_at_s().is_some(),
            "at {} m, {:?}",
            m.pos_m(),
            m.mode()
        );
        assert!((m.pos_m() - 3750.0).abs() < 0.5, "stopped at {}", m.pos_m());
    }
}
