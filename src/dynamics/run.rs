//! A complete run from one stop to the next, sampled at a fixed timestep, and the
//! energy-saving coasting strategy that meets a scheduled running time.

use super::motion::{DrivingPlan, EnergyTotals, Forces, Mode, TrainMotion};
use super::params::{TrainParams, kmh_to_ms};
use super::track::TrackLookup;
use serde::Serialize;

/// When the driver coasts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CoastPolicy {
    /// Hold the limit until braking.
    Never,
    /// Coast from this chainage (m).
    FromChainage(f64),
    /// Coast from the latest point that still arrives within this running time (s): the
    /// time supplement is spent coasting. If even flat-out driving is slower, no coasting.
    MeetRunningTime(f64),
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    pub start_m: f64,
    pub stop_m: f64,
    /// Output and integration step (s), 0.01 to 1 s typically.
    pub dt_s: f64,
    pub coast: CoastPolicy,
    /// Coast/remotor cycling: re-apply traction below this speed while coasting (m/s).
    pub remotor_below_ms: f64,
    /// Give up if the train has not stopped after this long (s).
    pub max_duration_s: f64,
}

impl RunSpec {
    pub fn new(start_m: f64, stop_m: f64) -> Self {
        Self {
            start_m,
            stop_m,
            dt_s: 1.0,
            coast: CoastPolicy::Never,
            remotor_below_ms: kmh_to_ms(30.0),
            max_duration_s: 6.0 * 3600.0,
        }
    }
}

/// The state of the train at one sample time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub time_s: f64,
    pub pos_m: f64,
    pub speed_ms: f64,
    pub acceleration_ms2: f64,
    pub mode: Mode,
    pub forces: Forces,
    /// Power at the wheel (W): traction minus all braking, times speed.
    pub mechanical_power_w: f64,
    /// Power at the pantograph (W): positive drawn, negative fed back.
    pub electrical_power_w: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    pub samples: Vec<Sample>,
    /// Exact stop time minus start time (s), not rounded to the step.
    pub running_time_s: f64,
    pub distance_m: f64,
    /// Stop position minus the planned stopping point (m).
    pub stop_error_m: f64,
    pub top_speed_ms: f64,
    pub energy: EnergyTotals,
    /// The coasting point actually used.
    pub coast_from_m: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error("the stop at {stop_m} m is not ahead of the start at {start_m} m")]
    StopNotAhead { start_m: f64, stop_m: f64 },
    #[error("timestep {0} s is not in (0, 10] s")]
    BadTimestep(f64),
    #[error(
        "the train stalled at {pos_m:.1} m after {time_s} s: its tractive effort cannot overcome the resistance there"
    )]
    Stalled { time_s: f64, pos_m: f64 },
    #[error(
        "the train had not stopped after {time_s} s (front at {pos_m:.1} m of {stop_m} m): it cannot climb or its effort is too low"
    )]
    DidNotArrive {
        time_s: f64,
        pos_m: f64,
        stop_m: f64,
    },
}

fn sample(m: &TrainMotion) -> Sample {
    let forces = m.forces();
    let brake_n = forces.electric_brake_n + forces.friction_brake_n;
    Sample {
        time_s: m.time_s(),
        pos_m: m.pos_m(),
        speed_ms: m.speed_ms(),
        acceleration_ms2: m.acceleration_ms2(),
        mode: m.mode(),
        forces,
        mechanical_power_w: (forces.traction_n - brake_n) * m.speed_ms(),
        electrical_power_w: m.electrical_power_w(),
    }
}

fn run_with_plan(
    params: &TrainParams,
    track: &TrackLookup,
    spec: &RunSpec,
    coast_from_m: Option<f64>,
    keep_samples: bool,
) -> Result<RunResult, RunError> {
    let plan = DrivingPlan {
        stop_m: spec.stop_m,
        coast_from_m,
        remotor_below_ms: spec.remotor_below_ms,
    };
    let mut motion = TrainMotion::new(params, track, spec.start_m, 0.0, plan);
    let mut samples = Vec::new();
    let mut top_speed_ms: f64 = 0.0;
    let steps = (spec.max_duration_s / spec.dt_s).ceil() as u64;
    for step in 0..=steps {
        if keep_samples {
            samples.push(sample(&motion));
        }
        top_speed_ms = top_speed_ms.max(motion.speed_ms());
        if let Some(stop_s) = motion.stopped_at_s() {
            return Ok(RunResult {
                samples,
                running_time_s: stop_s,
                distance_m: motion.pos_m() - spec.start_m,
                stop_error_m: motion.pos_m() - spec.stop_m,
                top_speed_ms,
                energy: motion.energy(),
                coast_from_m,
            });
        }
        if step > 0 && motion.is_stalled() {
            return Err(RunError::Stalled {
                time_s: motion.time_s(),
                pos_m: motion.pos_m(),
            });
        }
        // Steps are counted, not summed, so sample times stay on the grid.
        let next_s = (step + 1) as f64 * spec.dt_s;
        motion.advance(next_s - motion.time_s());
    }
    Err(RunError::DidNotArrive {
        time_s: motion.time_s(),
        pos_m: motion.pos_m(),
        stop_m: spec.stop_m,
    })
}

/// Runs one train from standstill at `spec.start_m` to a stop at `spec.stop_m`.
pub fn simulate_run(
    params: &TrainParams,
    track: &TrackLookup,
    spec: &RunSpec,
) -> Result<RunResult, RunError> {
    if spec.stop_m <= spec.start_m {
        return Err(RunError::StopNotAhead {
            start_m: spec.start_m,
            stop_m: spec.stop_m,
        });
    }
    if !(spec.dt_s > 0.0 && spec.dt_s <= 10.0) {
        return Err(RunError::BadTimestep(spec.dt_s));
    }
    match spec.coast {
        CoastPolicy::Never => run_with_plan(params, track, spec, None, true),
        CoastPolicy::FromChainage(c) => run_with_plan(params, track, spec, Some(c), true),
        CoastPolicy::MeetRunningTime(target_s) => {
            let coast = latest_coast_point(params, track, spec, target_s)?;
            run_with_plan(params, track, spec, coast, true)
        }
    }
}

/// The latest coasting point whose running time is within `target_s` (bisection: the
/// later the coasting starts, the shorter the run). `None` when flat-out is too slow.
fn latest_coast_point(
    params: &TrainParams,
    track: &TrackLookup,
    spec: &RunSpec,
    target_s: f64,
) -> Result<Option<f64>, RunError> {
    let time_with = |c: Option<f64>| -> Result<f64, RunError> {
        Ok(run_with_plan(params, track, spec, c, false)?.running_time_s)
    };
    let flat_out = run_with_plan(params, track, spec, None, true)?;
    if flat_out.running_time_s >= target_s {
        return Ok(None);
    }
    // Coasting below the remotor speed would re-apply traction at once: the earliest
    // useful coasting point is where flat-out driving passes that speed.
    let Some(first) = flat_out
        .samples
        .iter()
        .find(|s| s.speed_ms > spec.remotor_below_ms)
    else {
        return Ok(None);
    };
    let (mut early, mut late) = (first.pos_m, spec.stop_m);
    if time_with(Some(early))? <= target_s {
        return Ok(Some(early));
    }
    // Invariant: coasting from `early` is too slow, from `late` fast enough.
    while late - early > 0.01 {
        let mid = 0.5 * (early + late);
        if time_with(Some(mid))? <= target_s {
            late = mid;
        } else {
            early = mid;
        }
    }
    Ok(Some(late))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dynamics::params::ms_to_kmh;
    use crate::model::{RollingStock, TrackProfile};

    pub(crate) fn emu() -> TrainParams {
        let stock: RollingStock =
            serde_json::from_str(include_str!("../../rolling_stock/krri_emu_8car_1500v.json"))
                .unwrap();
        TrainParams::from_stock(&stock)
    }

    fn track(text: &str) -> TrackLookup {
        let profile: TrackProfile = serde_json::from_str(text).unwrap();
        TrackLookup::new(&profile)
    }

    fn seed_track() -> TrackLookup {
        track(include_str!("../../networks/seed_section.json"))
    }

    fn hilly_track() -> TrackLookup {
        track(include_str!("../../networks/hilly_test_track.json"))
    }

    fn level_run(dt_s: f64, coast: CoastPolicy) -> RunResult {
        let mut spec = RunSpec::new(250.0, 3750.0);
        spec.dt_s = dt_s;
        spec.coast = coast;
        simulate_run(&emu(), &seed_track(), &spec).unwrap()
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn shipped_emu_masses_follow_seed_equation_6() {
        let p = emu();
        // W_full = 4 (41 + 10.4) + 4 (33 + 10.4) = 379.2 t;
        // M_dyn = 0.14 x 205.6 + 0.06 x 173.6 = 39.2 t; M = 418.4 t.
        assert!(rel(p.mass_full_kg, 379_200.0) < 1e-12);
        assert!(rel(p.mass_rotating_kg, 39_200.0) < 1e-12);
        assert!(rel(p.mass_effective_kg(), 418_400.0) < 1e-12);
    }

    #[test]
    fn emu_accelerates_uniformly_to_35_kmh_then_falls_off() {
        let r = level_run(0.1, CoastPolicy::Never);
        let p_emu = emu();
        // a(0) = (360 kN - 1.867 kgf/t x 379.2 t x 9.8) / 418.4 t = 0.843 84 m/s^2.
        let a0 = r.samples[0].acceleration_ms2;
        assert!((a0 - 0.843_84).abs() < 1e-4, "a0 = {a0}");
        let below: Vec<_> = r
            .samples
            .iter()
            .take_while(|s| ms_to_kmh(s.speed_ms) < 34.9)
            .collect();
        // Only the slowly rising running resistance changes the rate: within 2.5 %.
        for s in &below {
            assert!(rel(s.acceleration_ms2, a0) < 0.025, "{s:?}");
        }
        // 0 -> 35 km/h at about 3.0 km/h/s: close to the 11.67 s of domain.md §1.
        let t35 = below.last().unwrap().time_s;
        assert!((11.3..12.3).contains(&t35), "t35 = {t35}");
        let above: Vec<_> = r
            .samples
            .iter()
            .filter(|s| s.mode == Mode::Accelerate && ms_to_kmh(s.speed_ms) > 36.0)
            .collect();
        assert!(above.len() > 100);
        assert!(
            above
                .windows(2)
                .all(|w| w[1].acceleration_ms2 < w[0].acceleration_ms2)
        );
        // Constant power above 35 km/h: at 70 km/h F = 360 x 35 / 70 = 180 kN and
        // R = 8.0305 kgf/t x 379.2 t x 9.8 = 29.84 kN, so a = 150.16 / 418.4 = 0.3589 m/s^2.
        let near70 = above
            .iter()
            .min_by(|a, b| {
                (a.speed_ms - kmh_to_ms(70.0))
                    .abs()
                    .total_cmp(&(b.speed_ms - kmh_to_ms(70.0)).abs())
            })
            .unwrap();
        let f = 180e3 * 70.0 / ms_to_kmh(near70.speed_ms);
        let a = (f - p_emu.running_resistance_n(near70.speed_ms)) / 418_400.0;
        assert!(rel(near70.acceleration_ms2, a) < 1e-9);
        assert!((near70.acceleration_ms2 - 0.3589).abs() < 0.002);
    }

    #[test]
    fn brake_command_builds_up_over_14_s_and_the_electric_brake_peaks_then() {
        // Braking from 60 km/h, below the electric brake's 70 km/h base speed, so the
        // electric brake can carry the whole service rate (as in the seed's figure 6).
        let profile: TrackProfile =
            serde_json::from_str(r#"{"name": "flat", "end_m": 3000, "line_speed_kmh": 60}"#)
                .unwrap();
        let mut spec = RunSpec::new(100.0, 2000.0);
        spec.dt_s = 0.01;
        let p = emu();
        let r = simulate_run(&p, &TrackLookup::new(&profile), &spec).unwrap();
        let start = r
            .samples
            .iter()
            .position(|s| s.mode == Mode::Brake)
            .unwrap();
        let t0 = r.samples[start].time_s;
        let at = |dt: f64| {
            r.samples
                .iter()
                .find(|s| s.time_s >= t0 + dt - 1e-9)
                .unwrap()
        };
        let service = p.service_deceleration_ms2;
        let decel = |dt: f64| -at(dt).acceleration_ms2;
        // Linear build-up: half the service rate at 7 s (resistance adds a little), the
        // full rate at 14 s and not before.
        assert!(
            (0.45 * service..0.55 * service).contains(&decel(7.0)),
            "{}",
            decel(7.0)
        );
        assert!(decel(13.0) < 0.95 * service);
        assert!(rel(decel(14.0), service) < 0.01, "{}", decel(14.0));
        assert!(at(14.0).forces.friction_brake_n == 0.0);
        // Electric effort then only grows as the running resistance falls away with speed
        // (M a - R: 4.8 kgf/t of 379.2 t between 60 and 0 km/h, 4.5 % of 400 kN).
        let max_eb = r
            .samples
            .iter()
            .map(|s| s.forces.electric_brake_n)
            .fold(0.0, f64::max);
        assert!(at(14.0).forces.electric_brake_n > 0.95 * max_eb);
        assert!(at(10.0).forces.electric_brake_n < 0.75 * max_eb);
    }

    /// Traction work = kinetic + potential + resistance + braking work, with the potential
    /// and curve terms computed in closed form from the profile, not from the integrals.
    fn assert_energy_closes(p: &TrainParams, t: &TrackLookup, spec: &RunSpec, curve_work_j: f64) {
        let r = simulate_run(p, t, spec).unwrap();
        let e = r.energy;
        let potential_j = p.mass_full_kg
            * super::super::params::GRAVITY_M_PER_S2
            * (t.elevation_m(spec.stop_m) - t.elevation_m(spec.start_m));
        let kinetic_j = 0.0; // stop to stop
        let out = kinetic_j
            + potential_j
            + curve_work_j
            + e.running_resistance_j
            + e.electric_brake_wheel_j
            + e.friction_brake_wheel_j;
        assert!(
            rel(out, e.traction_wheel_j) < 1e-3,
            "{out} vs {}",
            e.traction_wheel_j
        );
        assert!(rel(e.gradient_resistance_j, potential_j) < 1e-6 || potential_j == 0.0);
        assert!(rel(e.curve_resistance_j, curve_work_j) < 1e-6 || curve_work_j == 0.0);
    }

    #[test]
    fn energy_is_conserved_over_runs() {
        let p = emu();
        let mut spec = RunSpec::new(250.0, 3750.0);
        assert_energy_closes(&p, &seed_track(), &spec, 0.0);
        spec.coast = CoastPolicy::FromChainage(1500.0);
        assert_energy_closes(&p, &seed_track(), &spec, 0.0);
        // Hilly: curve 900-1300 m at r = 300 m: 700 / 300 kgf/t x 379.2 t x 9.8 x 400 m.
        let curve_j = 700.0 / 300.0 * 379.2 * 9.8 * 400.0;
        assert_energy_closes(&p, &hilly_track(), &RunSpec::new(200.0, 2300.0), curve_j);
        // 2300 -> 5800 m: curve 3600-4100 m at r = 600 m.
        let curve_j = 700.0 / 600.0 * 379.2 * 9.8 * 500.0;
        assert_energy_closes(&p, &hilly_track(), &RunSpec::new(2300.0, 5800.0), curve_j);
    }

    #[test]
    fn halving_the_step_changes_running_time_by_less_than_0_1_percent() {
        for coast in [CoastPolicy::Never, CoastPolicy::FromChainage(2000.0)] {
            let mut previous: Option<f64> = None;
            for dt in [1.0, 0.5, 0.25, 0.1, 0.01] {
                let r = level_run(dt, coast);
                assert!(r.stop_error_m.abs() < 0.5, "dt {dt}: {}", r.stop_error_m);
                if let Some(prev) = previous {
                    assert!(rel(r.running_time_s, prev) < 1e-3, "dt {dt}");
                }
                previous = Some(r.running_time_s);
            }
        }
        for dt in [1.0, 0.5, 0.05] {
            let mut spec = RunSpec::new(2300.0, 5800.0);
            spec.dt_s = dt;
            let r = simulate_run(&emu(), &hilly_track(), &spec).unwrap();
            assert!(r.stop_error_m.abs() < 0.5);
        }
    }

    #[test]
    fn lower_limits_ahead_are_anticipated_and_held_under_the_whole_train() {
        let p = emu();
        let t = hilly_track();
        let mut spec = RunSpec::new(2300.0, 5800.0);
        spec.dt_s = 0.1;
        let r = simulate_run(&p, &t, &spec).unwrap();
        for s in &r.samples {
            let limit = t.speed_limit_under_train_ms(s.pos_m, p.length_m);
            assert!(
                s.speed_ms <= limit + 1e-6,
                "{} km/h at {} m",
                ms_to_kmh(s.speed_ms),
                s.pos_m
            );
        }
        // It does reach the 50 km/h restriction at speed, and leaves it only when the rear
        // (160 m behind) has cleared 4000 m.
        let in_limit: Vec<_> = r
            .samples
            .iter()
            .filter(|s| (3500.0..4160.0).contains(&s.pos_m))
            .collect();
        assert!(in_limit.iter().all(|s| ms_to_kmh(s.speed_ms) < 50.0 + 1e-6));
        assert!(in_limit.iter().any(|s| ms_to_kmh(s.speed_ms) > 49.9));
        assert!(r.top_speed_ms > kmh_to_ms(85.0));
    }

    #[test]
    fn coasting_meets_the_scheduled_running_time_with_less_energy() {
        let flat_out = level_run(0.5, CoastPolicy::Never);
        let target_s = flat_out.running_time_s * 1.08;
        let coasting = level_run(0.5, CoastPolicy::MeetRunningTime(target_s));
        assert!(coasting.running_time_s <= target_s);
        assert!(coasting.running_time_s > target_s - 0.5);
        assert!(coasting.energy.traction_wheel_j < 0.9 * flat_out.energy.traction_wheel_j);
        assert!(coasting.samples.iter().any(|s| s.mode == Mode::Coast));
        // A supplement below zero cannot be met: flat out, no coasting.
        let late = level_run(0.5, CoastPolicy::MeetRunningTime(10.0));
        assert_eq!(late.coast_from_m, None);
        assert_eq!(late.running_time_s, flat_out.running_time_s);
    }

    #[test]
    fn pantograph_power_is_traction_over_efficiency_plus_auxiliaries_minus_regeneration() {
        let p = emu();
        let r = level_run(0.5, CoastPolicy::Never);
        for s in &r.samples {
            let v = s.speed_ms;
            let expect = s.forces.traction_n * v / p.motoring_efficiency.at(v) + 150e3
                - s.forces.electric_brake_n * v * 0.85;
            assert!((s.electrical_power_w - expect).abs() < 1e-6 * expect.abs().max(1.0));
        }
        let e = r.energy;
        assert!(e.pantograph_returned_j > 0.0);
        assert!(e.pantograph_returned_j < 0.85 * e.electric_brake_wheel_j);
        assert!(e.pantograph_drawn_j > e.traction_wheel_j / 0.9);
    }

    #[test]
    fn a_train_too_weak_for_the_gradient_stalls_and_says_where() {
        let mut stock: RollingStock =
            serde_json::from_str(include_str!("../../rolling_stock/krri_emu_8car_1500v.json"))
                .unwrap();
        stock.traction.max_force_kn = 60.0; // 35 per mille needs 130 kN
        let p = TrainParams::from_stock(&stock);
        let mut spec = RunSpec::new(200.0, 2300.0);
        spec.max_duration_s = 3600.0;
        let err = simulate_run(&p, &hilly_track(), &spec).unwrap_err();
        assert!(
            matches!(err, RunError::Stalled { pos_m, .. } if pos_m > 600.0 && pos_m < 1400.0),
            "{err}"
        );
    }

    /// Regression: a train coasting at exactly its speed limit made the "reach the limit"
    /// event fire at zero length forever when the next breakpoint came; the clock stood
    /// still and the run never arrived.
    #[test]
    fn coasting_at_the_speed_limit_into_a_gradient_keeps_time_moving() {
        let profile: TrackProfile = serde_json::from_str(
            r#"{"name": "t", "end_m": 3000, "line_speed_kmh": 60,
                "gradients": [{"from_m": 1500, "to_m": 2000, "per_mille": 35}]}"#,
        )
        .unwrap();
        let mut spec = RunSpec::new(100.0, 2600.0);
        // Coasting starts at the limit just before the gradient's breakpoint.
        spec.coast = CoastPolicy::FromChainage(1495.0);
        spec.max_duration_s = 900.0;
        let r = simulate_run(&emu(), &TrackLookup::new(&profile), &spec).unwrap();
        assert!(r.stop_error_m.abs() < 0.5);
        assert!(r.running_time_s < 400.0, "{}", r.running_time_s);
    }
}
