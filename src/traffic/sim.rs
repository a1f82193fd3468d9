//! Many trains on the line graph on one clock: services start from their origin at their
//! departure time, run leg by leg with the single-train model, dwell, and are kept apart
//! by a separation rule that sets each train's movement authority every step.
//!
//! Separation rules:
//! - moving block: the authority ends `margin_m` behind the nearest part of another train
//!   ahead on the route; the follower brakes on its own braking curve (with brake
//!   build-up) to that point, so it stays at least its braking distance plus the margin
//!   behind whenever it is not already braking;
//! - fixed block: tracks are cut into blocks of `block_length_m` with a signal at each
//!   block entrance. With `aspects` = n, the signal ahead of a train shows how many of
//!   the next n - 1 blocks are clear; the driver may run to the first red signal, and
//!   never beyond the n-th signal ahead (the limit of what the aspects tell him).
//!
//! Authorities are computed from the positions at the start of each step and held during
//! it; trains ahead only move forward, so this is on the safe side.

use crate::dynamics::{
    CoastPolicy, DrivingPlan, EnergyTotals, Mode, RunError, RunSpec, TrackLookup, TrainMotion,
    TrainParams, kmh_to_ms, simulate_run,
};
use crate::model::{Timetable, TrainSets};
use crate::traffic::graph::{NetworkGraph, RouteError, RouteProfile};
use crate::traffic::legs::{LegPlan, LegPlanCache};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::Arc;

/// How trains are kept apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Separation {
    MovingBlock { margin_m: f64 },
    FixedBlock { block_length_m: f64, aspects: u8 },
}

impl Default for Separation {
    fn default() -> Self {
        Separation::MovingBlock { margin_m: 50.0 }
    }
}

/// Extra dwell forced on one service at one stop (to study delay propagation).
#[derive(Debug, Clone, PartialEq)]
pub struct InjectedDelay {
    pub service: String,
    pub station: String,
    pub extra_dwell_s: f64,
}

/// A train as the power supply sees it at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupplyDemand {
    /// Index of the service in `Timetable::services()`.
    pub service: usize,
    /// Index of its rolling stock in the `stock` slice.
    pub stock: usize,
    /// Track (index in the network file) and chainage of the pantograph, taken at the
    /// middle of the train.
    pub track: usize,
    pub chainage_m: f64,
    /// Electrical power the train asks for (W): positive drawn, negative fed back.
    pub requested_power_w: f64,
}

/// The electrical side of a run: called once per step with every train on the line.
pub trait PowerSupply {
    /// Solves the supply at `time_s` for the step of `step_s` that follows and writes
    /// the power each train gets (W, same order as `demands`) into `delivered_w`.
    fn supply(
        &mut self,
        time_s: f64,
        step_s: f64,
        demands: &[SupplyDemand],
        delivered_w: &mut Vec<f64>,
    ) -> Result<(), String>;
}

/// Delivered power counts as a limit when it falls short of the request by more than
/// this (W).
const SUPPLY_SHORTFALL_W: f64 = 1.0;

/// Settings of one traffic run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficSettings {
    /// Simulated window (s after midnight).
    pub start_s: f64,
    pub end_s: f64,
    pub step_s: f64,
    pub separation: Separation,
    /// Trajectory sampling interval (s); `None` records no trajectory.
    pub trajectory_interval_s: Option<f64>,
    pub delays: Vec<InjectedDelay>,
    /// Coast/remotor speed (km/h) for legs with time to spare.
    pub remotor_below_kmh: f64,
    /// How far ahead a train looks for trains and signals (m).
    pub lookahead_m: f64,
}

impl Default for TrafficSettings {
    fn default() -> Self {
        Self {
            start_s: 0.0,
            end_s: 86_400.0,
            step_s: 1.0,
            separation: Separation::default(),
            trajectory_interval_s: None,
            delays: Vec::new(),
            remotor_below_kmh: 30.0,
            lookahead_m: 5_000.0,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrafficError {
    #[error("pattern {pattern:?}: {source}")]
    Route {
        pattern: String,
        #[source]
        source: RouteError,
    },
    #[error("pattern {pattern:?}: rolling stock {stock:?} is not given")]
    UnknownStock { pattern: String, stock: String },
    #[error("pattern {pattern:?}, run {from} -> {to}: {source}")]
    Run {
        pattern: String,
        from: String,
        to: String,
        #[source]
        source: RunError,
    },
    #[error("injected delay: no service {0:?}")]
    UnknownDelayService(String),
    #[error("injected delay on {service}: it does not stop at {station:?}")]
    UnknownDelayStation { service: String, station: String },
    #[error("invalid traffic settings: {0}")]
    Settings(String),
    #[error("power supply at t = {time_s} s: {message}")]
    Supply { time_s: f64, message: String },
}

/// One stop of a service: scheduled and actual times (s after midnight).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StopTimes {
    pub station: String,
    pub scheduled_arrival_s: Option<f64>,
    pub arrival_s: Option<f64>,
    pub scheduled_departure_s: Option<f64>,
    pub departure_s: Option<f64>,
    /// Where the front stopped minus the stopping point (m).
    pub stop_error_m: Option<f64>,
}

impl StopTimes {
    pub fn arrival_delay_s(&self) -> Option<f64> {
        Some(self.arrival_s? - self.scheduled_arrival_s?)
    }
    pub fn departure_delay_s(&self) -> Option<f64> {
        Some(self.departure_s? - self.scheduled_departure_s?)
    }
}

/// What became of one service.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ServiceResult {
    pub id: String,
    pub pattern: String,
    pub train_set: usize,
    pub stops: Vec<StopTimes>,
    /// True when it reached its terminus inside the window.
    pub completed: bool,
    pub distance_m: f64,
    /// Energy integrals of all its legs (J); standing auxiliaries included.
    pub energy: EnergyTotals,
}

impl ServiceResult {
    /// Arrival delay at the terminus (s), if it arrived.
    pub fn final_delay_s(&self) -> Option<f64> {
        self.stops.last()?.arrival_delay_s()
    }
    /// Largest arrival or departure delay at any stop (s).
    pub fn max_delay_s(&self) -> f64 {
        self.stops
            .iter()
            .flat_map(|s| [s.arrival_delay_s(), s.departure_delay_s()])
            .flatten()
            .fold(0.0, f64::max)
    }
}

/// A train held back by another: braking for or waiting at its movement authority.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Conflict {
    /// The service that waited.
    pub service: String,
    /// The service whose occupation limited the authority when the hold began.
    pub blocked_by: String,
    pub start_s: f64,
    pub end_s: f64,
    /// Where the waiting train's front was when the hold began.
    pub track: String,
    pub chainage_m: f64,
}

impl Conflict {
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// One train at one sample time. The names are shared (`Arc<str>`): a day has
/// 120,000 samples of a few dozen services and tracks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectorySample {
    pub time_s: f64,
    pub service: Arc<str>,
    pub track: Arc<str>,
    pub chainage_m: f64,
    /// Where the rear of the train is (its track and chainage).
    pub rear_track: Arc<str>,
    pub rear_chainage_m: f64,
    pub route_m: f64,
    pub speed_ms: f64,
    pub mode: &'static str,
    pub electrical_power_w: f64,
    /// End of the movement authority in route chainage, if limited.
    pub authority_route_m: Option<f64>,
    /// True while braking towards its movement authority.
    pub braking_for_authority: bool,
    /// Distance to stand still with a service brake application from now (m).
    pub stopping_distance_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrafficResult {
    pub services: Vec<ServiceResult>,
    pub conflicts: Vec<Conflict>,
    pub train_sets_needed: usize,
    pub trajectory: Vec<TrajectorySample>,
}

/// A train leaving later than this after its scheduled departure drives flat out (s).
const LATE_TOLERANCE_S: f64 = 1.0;

/// A pattern prepared for simulation: its route, per-leg coasting points and scheduled
/// running times.
struct PatternPlan {
    id: String,
    route: RouteProfile,
    lookup: TrackLookup,
    stock: usize,
    legs: Vec<LegPlan>,
}

enum Phase<'a> {
    NotStarted,
    /// At stop `stop` (index into the route's stops), may leave at `ready_s`.
    Dwelling {
        stop: usize,
        since_s: f64,
        ready_s: f64,
    },
    /// Running the leg from stop `leg` to `leg + 1`.
    Running {
        leg: usize,
        motion: Box<TrainMotion<'a>>,
        /// When the leg began (the end of the dwell).
        start_s: f64,
        /// Whether it had to wait for its movement authority before leaving.
        waited: bool,
    },
    Done,
}

struct TrainRun<'a> {
    service: usize,
    plan: usize,
    phase: Phase<'a>,
    stops: Vec<StopTimes>,
    energy: EnergyTotals,
    distance_m: f64,
    hold: Option<OpenHold>,
    /// End of the current movement authority (route m) and the train that sets it.
    authority: Option<(f64, usize)>,
}

/// A hold being recorded: since when, by which train, where the held train's front was.
struct OpenHold {
    start_s: f64,
    blocker: usize,
    track: String,
    chainage_m: f64,
}

impl OpenHold {
    fn close(self, service: usize, services: &[crate::model::Service], end_s: f64) -> Conflict {
        Conflict {
            service: services[service].id.clone(),
            blocked_by: services[self.blocker].id.clone(),
            start_s: self.start_s,
            end_s,
            track: self.track,
            chainage_m: self.chainage_m,
        }
    }
}

/// A part of a train's body on one track: chainage interval (lo, hi) and train index.
#[derive(Debug, Clone, Copy)]
struct Occupation {
    lo_m: f64,
    hi_m: f64,
    train: usize,
}

/// Runs the timetable over the network. `stock` gives the train parameters by the ids
/// the timetable's patterns use.
pub fn simulate_traffic(
    graph: &NetworkGraph,
    timetable: &Timetable,
    stock: &[(String, TrainParams)],
    settings: &TrafficSettings,
) -> Result<TrafficResult, TrafficError> {
    simulate_traffic_with_progress(graph, timetable, stock, settings, None, &mut |_, _| {})
}

/// [`simulate_traffic`] with an optional power supply, calling `progress(step, steps)`
/// once per step. With a supply, every step starts with one call of
/// [`PowerSupply::supply`] for all trains on the line (running or dwelling); a train
/// that gets less than it asked for runs the step with its traction cut to what it got
/// (the coupling lags by one step, as in co-simulation tools).
pub fn simulate_traffic_with_progress(
    graph: &NetworkGraph,
    timetable: &Timetable,
    stock: &[(String, TrainParams)],
    settings: &TrafficSettings,
    supply: Option<&mut dyn PowerSupply>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<TrafficResult, TrafficError> {
    simulate_traffic_with_cache(graph, timetable, stock, settings, supply, progress, None)
}

/// [`simulate_traffic_with_progress`] taking the leg plans from `leg_plans` when they
/// are there (and keeping those it computes): runs sharing a cache, e.g. the scenarios
/// of a sweep, plan each distinct pattern once. The result is the same with or without.
pub fn simulate_traffic_with_cache(
    graph: &NetworkGraph,
    timetable: &Timetable,
    stock: &[(String, TrainParams)],
    settings: &TrafficSettings,
    mut supply: Option<&mut dyn PowerSupply>,
    progress: &mut dyn FnMut(u64, u64),
    leg_plans: Option<&LegPlanCache>,
) -> Result<TrafficResult, TrafficError> {
    if !(settings.step_s > 0.0 && settings.end_s >= settings.start_s) {
        return Err(TrafficError::Settings(format!(
            "step {} s, window {}..{} s",
            settings.step_s, settings.start_s, settings.end_s
        )));
    }
    let plans = prepare_patterns(graph, timetable, stock, settings, leg_plans)?;
    let services = timetable.services();
    let ids: Vec<Arc<str>> = services.iter().map(|s| s.id.as_str().into()).collect();
    let mut trains: Vec<TrainRun> = services
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let plan = &plans[s.pattern];
            TrainRun {
                service: k,
                plan: s.pattern,
                phase: Phase::NotStarted,
                stops: scheduled_stops(plan, s.departure_s),
                energy: EnergyTotals::default(),
                distance_m: 0.0,
                hold: None,
                authority: None,
            }
        })
        .collect();
    let extra_dwell = injected_dwell(&services, &plans, &settings.delays)?;
    let n_tracks = graph.network().tracks.len();
    let mut conflicts = Vec::new();
    let mut trajectory = Vec::new();
    let steps = ((settings.end_s - settings.start_s) / settings.step_s).round() as u64;
    let sample_every = settings
        .trajectory_interval_s
        .map(|i| ((i / settings.step_s).round() as u64).max(1));
    let mut occupancy: Vec<Vec<Occupation>> = vec![Vec::new(); n_tracks];
    // Trains on the line (dwelling or running), by index; and the next to depart.
    let mut live: Vec<usize> = Vec::new();
    let mut by_departure: Vec<usize> = (0..trains.len()).collect();
    by_departure.sort_by(|&a, &b| {
        services[trains[a].service]
            .departure_s
            .total_cmp(&services[trains[b].service].departure_s)
            .then(a.cmp(&b))
    });
    let mut next_departure = 0;
    let mut demands: Vec<SupplyDemand> = Vec::new();
    let mut demand_of: Vec<usize> = Vec::new();
    let mut delivered_w: Vec<f64> = Vec::new();

    for k in 0..=steps {
        let t = settings.start_s + k as f64 * settings.step_s;
        let t_next = t + settings.step_s;
        // Services departing during this step appear at their origin platform; those
        // scheduled before the window are not run.
        let live_before = live.len();
        while let Some(&i) = by_departure.get(next_departure) {
            let departure_s = services[trains[i].service].departure_s;
            if departure_s >= t_next - 1e-9 {
                break;
            }
            next_departure += 1;
            if departure_s >= settings.start_s - 1e-9 {
                let tr = &mut trains[i];
                tr.phase = Phase::Dwelling {
                    stop: 0,
                    since_s: departure_s.max(t),
                    ready_s: departure_s + extra_dwell[tr.service][0],
                };
                live.push(i);
            }
        }
        if live.len() != live_before {
            live.sort_unstable();
        }
        fill_occupancy(&mut occupancy, &trains, &live, &plans, stock);
        // Authorities from the positions now.
        for &i in &live {
            let Some(front_m) = front_route_m(&trains[i], &plans) else {
                continue;
            };
            let limit = authority(i, front_m, &trains, &plans, &occupancy, settings);
            let tr = &mut trains[i];
            tr.authority = limit;
            if let Phase::Running { motion, .. } = &mut tr.phase {
                motion.set_authority_m(limit.map(|a| a.0));
            }
        }
        if let Some(every) = sample_every
            && k % every == 0
        {
            sample(t, &trains, &live, &plans, stock, &ids, &mut trajectory);
        }
        progress(k, steps);
        if k == steps {
            break;
        }
        if let Some(supply) = supply.as_deref_mut() {
            supply_step(
                supply,
                t,
                settings.step_s,
                &mut trains,
                &live,
                &plans,
                stock,
                (&mut demands, &mut demand_of, &mut delivered_w),
            )?;
        }
        for &i in &live {
            let tr = &mut trains[i];
            let plan = &plans[tr.plan];
            let params = &stock[plan.stock].1;
            // A dwell that ends during this step starts the next leg at its exact time.
            if let Phase::Dwelling {
                stop,
                since_s,
                ready_s,
            } = tr.phase
                && ready_s < t_next - 1e-9
            {
                let start_s = ready_s.max(t);
                tr.energy.pantograph_drawn_j += params.auxiliary_power_w * (start_s - since_s);
                // A late train spends no time supplement coasting: it runs flat out.
                let late = tr.stops[stop]
                    .scheduled_departure_s
                    .is_some_and(|d| start_s > d + LATE_TOLERANCE_S);
                let drive = DrivingPlan {
                    stop_m: plan.route.stops[stop + 1].route_m,
                    coast_from_m: plan.legs[stop].coast_from_m.filter(|_| !late),
                    remotor_below_ms: kmh_to_ms(settings.remotor_below_kmh),
                };
                let start_m = plan.route.stops[stop].route_m;
                let mut motion = TrainMotion::new(params, &plan.lookup, start_m, start_s, drive);
                motion.set_authority_m(tr.authority.map(|a| a.0));
                tr.phase = Phase::Running {
                    leg: stop,
                    motion: Box::new(motion),
                    start_s,
                    waited: false,
                };
            }
            let Phase::Running {
                leg,
                motion,
                start_s,
                waited,
            } = &mut tr.phase
            else {
                continue;
            };
            let leg = *leg;
            let start_m = plan.route.stops[leg].route_m;
            let before_m = motion.pos_m();
            track_hold(
                &mut tr.hold,
                motion,
                tr.authority,
                t,
                plan,
                &services,
                tr.service,
                &mut conflicts,
            );
            *waited |= motion.mode() == Mode::Waiting;
            motion.advance(t_next - motion.time_s());
            if before_m <= start_m + 1e-9 && motion.pos_m() > start_m + 1e-9 {
                // Left the platform: at its exact time unless it had to wait.
                tr.stops[leg].departure_s = Some(if *waited { t } else { *start_s });
            }
            if let Some(arrival_s) = motion.stopped_at_s() {
                let stop = leg + 1;
                tr.energy = add_energy(tr.energy, motion.energy());
                tr.distance_m += motion.pos_m() - start_m;
                tr.stops[stop].arrival_s = Some(arrival_s);
                tr.stops[stop].stop_error_m = Some(motion.pos_m() - plan.route.stops[stop].route_m);
                if let Some(hold) = tr.hold.take() {
                    conflicts.push(hold.close(tr.service, &services, arrival_s));
                }
                tr.phase = if stop + 1 == plan.route.stops.len() {
                    Phase::Done
                } else {
                    let dwell = plan.route.stops[stop].dwell_s + extra_dwell[tr.service][stop];
                    let scheduled = tr.stops[stop].scheduled_departure_s.unwrap_or(0.0);
                    Phase::Dwelling {
                        stop,
                        since_s: arrival_s,
                        ready_s: (arrival_s + dwell).max(scheduled),
                    }
                };
            }
        }
        live.retain(|&i| !matches!(trains[i].phase, Phase::Done));
    }
    // Close holds still open at the end of the window.
    for tr in &mut trains {
        if let Some(hold) = tr.hold.take() {
            conflicts.push(hold.close(tr.service, &services, settings.end_s));
        }
        if let Phase::Running { leg, motion, .. } = &tr.phase {
            tr.energy = add_energy(tr.energy, motion.energy());
            tr.distance_m += motion.pos_m() - plans[tr.plan].route.stops[*leg].route_m;
        }
    }
    conflicts.sort_by(|a, b| {
        a.start_s
            .total_cmp(&b.start_s)
            .then(a.service.cmp(&b.service))
    });
    let arrivals: Vec<f64> = trains
        .iter()
        .map(|tr| {
            tr.stops
                .last()
                .and_then(|s| s.arrival_s.or(s.scheduled_arrival_s))
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let TrainSets {
        set_of_service,
        count,
    } = timetable.assign_train_sets(&services, &arrivals);
    let results = trains
        .into_iter()
        .map(|tr| ServiceResult {
            id: services[tr.service].id.clone(),
            pattern: plans[tr.plan].id.clone(),
            train_set: set_of_service[tr.service],
            completed: matches!(tr.phase, Phase::Done),
            stops: tr.stops,
            distance_m: tr.distance_m,
            energy: tr.energy,
        })
        .collect();
    Ok(TrafficResult {
        services: results,
        conflicts,
        train_sets_needed: count,
        trajectory,
    })
}

/// One call of the power supply: collects the trains on the line, solves, and cuts the
/// traction of each train that got less than it asked for.
#[allow(clippy::too_many_arguments)]
fn supply_step(
    supply: &mut dyn PowerSupply,
    t: f64,
    step_s: f64,
    trains: &mut [TrainRun],
    live: &[usize],
    plans: &[PatternPlan],
    stock: &[(String, TrainParams)],
    (demands, demand_of, delivered_w): (&mut Vec<SupplyDemand>, &mut Vec<usize>, &mut Vec<f64>),
) -> Result<(), TrafficError> {
    demands.clear();
    demand_of.clear();
    for &i in live {
        let tr = &trains[i];
        let requested_power_w = match &tr.phase {
            Phase::Running { motion, .. } => motion.requested_power_w(),
            Phase::Dwelling { .. } => stock[plans[tr.plan].stock].1.auxiliary_power_w,
            Phase::NotStarted | Phase::Done => continue,
        };
        let Some(front) = front_route_m(tr, plans) else {
            continue;
        };
        let plan = &plans[tr.plan];
        let at = plan
            .route
            .locate(front - 0.5 * stock[plan.stock].1.length_m);
        demands.push(SupplyDemand {
            service: tr.service,
            stock: plan.stock,
            track: at.track,
            chainage_m: at.chainage_m,
            requested_power_w,
        });
        demand_of.push(i);
    }
    delivered_w.clear();
    supply
        .supply(t, step_s, demands, delivered_w)
        .map_err(|message| TrafficError::Supply { time_s: t, message })?;
    for (d, (&i, &got)) in demands.iter().zip(demand_of.iter().zip(delivered_w.iter())) {
        if let Phase::Running { motion, .. } = &mut trains[i].phase {
            let limited =
                d.requested_power_w > 0.0 && got < d.requested_power_w - SUPPLY_SHORTFALL_W;
            motion.set_supply_limit_w(limited.then_some(got));
        }
    }
    Ok(())
}

/// Opens a hold record when the train starts being held, closes it when released.
#[allow(clippy::too_many_arguments)]
fn track_hold(
    hold: &mut Option<OpenHold>,
    motion: &TrainMotion,
    authority: Option<(f64, usize)>,
    t: f64,
    plan: &PatternPlan,
    services: &[crate::model::Service],
    service: usize,
    conflicts: &mut Vec<Conflict>,
) {
    let held = motion.is_held_by_authority();
    match (hold.is_some(), held, authority.map(|a| a.1)) {
        (false, true, Some(b)) => {
            let at = plan.route.locate(motion.pos_m());
            let seg = &plan.route.segments[plan.route.segment_at(motion.pos_m())];
            *hold = Some(OpenHold {
                start_s: t,
                blocker: b,
                track: seg.track_id.to_string(),
                chainage_m: at.chainage_m,
            });
        }
        (true, false, _) => {
            let open = hold.take().expect("open hold");
            conflicts.push(open.close(service, services, t));
        }
        _ => {}
    }
}

fn add_energy(a: EnergyTotals, b: EnergyTotals) -> EnergyTotals {
    EnergyTotals {
        traction_wheel_j: a.traction_wheel_j + b.traction_wheel_j,
        electric_brake_wheel_j: a.electric_brake_wheel_j + b.electric_brake_wheel_j,
        friction_brake_wheel_j: a.friction_brake_wheel_j + b.friction_brake_wheel_j,
        running_resistance_j: a.running_resistance_j + b.running_resistance_j,
        curve_resistance_j: a.curve_resistance_j + b.curve_resistance_j,
        gradient_resistance_j: a.gradient_resistance_j + b.gradient_resistance_j,
        pantograph_drawn_j: a.pantograph_drawn_j + b.pantograph_drawn_j,
        pantograph_returned_j: a.pantograph_returned_j + b.pantograph_returned_j,
    }
}

fn prepare_patterns(
    graph: &NetworkGraph,
    timetable: &Timetable,
    stock: &[(String, TrainParams)],
    settings: &TrafficSettings,
    leg_plans: Option<&LegPlanCache>,
) -> Result<Vec<PatternPlan>, TrafficError> {
    timetable
        .patterns
        .iter()
        .map(|pattern| {
            let route = RouteProfile::for_pattern(graph, timetable, pattern).map_err(|source| {
                TrafficError::Route {
                    pattern: pattern.id.clone(),
                    source,
                }
            })?;
            let stock_index = stock
                .iter()
                .position(|(id, _)| *id == pattern.rolling_stock)
                .ok_or_else(|| TrafficError::UnknownStock {
                    pattern: pattern.id.clone(),
                    stock: pattern.rolling_stock.clone(),
                })?;
            let lookup = TrackLookup::new(&route.profile);
            let params = &stock[stock_index].1;
            let windows: Vec<_> = route.stops.windows(2).collect();
            let specs: Vec<RunSpec> = windows
                .iter()
                .map(|w| {
                    let mut spec = RunSpec::new(w[0].route_m, w[1].route_m);
                    spec.dt_s = settings.step_s.min(1.0);
                    spec.remotor_below_ms = kmh_to_ms(settings.remotor_below_kmh);
                    if let Some(t) = w[1].run_time_s {
                        spec.coast = CoastPolicy::MeetRunningTime(t);
                    }
                    spec
                })
                .collect();
            // The legs are independent runs (each a bisection over whole runs for its
            // coasting point): planned in parallel, collected in order, so the plan and
            // the first error reported do not depend on the threads.
            let plan_legs = || {
                windows
                    .par_iter()
                    .zip(&specs)
                    .map(|(w, spec)| {
                        let run = simulate_run(params, &lookup, spec).map_err(|source| {
                            TrafficError::Run {
                                pattern: pattern.id.clone(),
                                from: w[0].station.clone(),
                                to: w[1].station.clone(),
                                source,
                            }
                        })?;
                        Ok(LegPlan {
                            coast_from_m: run.coast_from_m,
                            scheduled_s: w[1].run_time_s.unwrap_or(run.running_time_s),
                        })
                    })
                    .collect::<Vec<Result<LegPlan, TrafficError>>>()
                    .into_iter()
                    .collect::<Result<Vec<LegPlan>, TrafficError>>()
            };
            let legs = match leg_plans {
                Some(cache) => cache.legs(params, &lookup, &specs, plan_legs)?,
                None => plan_legs()?,
            };
            Ok(PatternPlan {
                id: pattern.id.clone(),
                route,
                lookup,
                stock: stock_index,
                legs,
            })
        })
        .collect()
}

/// Scheduled times at every stop of a service departing at `departure_s`.
fn scheduled_stops(plan: &PatternPlan, departure_s: f64) -> Vec<StopTimes> {
    let stops = &plan.route.stops;
    let mut out = Vec::with_capacity(stops.len());
    let mut dep = departure_s;
    for (i, stop) in stops.iter().enumerate() {
        let arrival = (i > 0).then(|| dep + plan.legs[i - 1].scheduled_s);
        let departure = if i == 0 {
            Some(departure_s)
        } else if i + 1 < stops.len() {
            Some(arrival.unwrap_or(dep) + stop.dwell_s)
        } else {
            None
        };
        if let Some(d) = departure {
            dep = d;
        }
        out.push(StopTimes {
            station: stop.station.clone(),
            scheduled_arrival_s: arrival,
            arrival_s: None,
            scheduled_departure_s: departure,
            departure_s: None,
            stop_error_m: None,
        });
    }
    out
}

/// Extra dwell (s) per service and stop. Services are found by id through a map: a
/// sweep scenario draws delays for most of the day's services, and a search of the
/// service list per delay cost 9 % of a 10-min scenario's instructions.
fn injected_dwell(
    services: &[crate::model::Service],
    plans: &[PatternPlan],
    delays: &[InjectedDelay],
) -> Result<Vec<Vec<f64>>, TrafficError> {
    let mut extra: Vec<Vec<f64>> = services
        .iter()
        .map(|s| vec![0.0; plans[s.pattern].route.stops.len()])
        .collect();
    let mut by_id: HashMap<&str, usize> = HashMap::with_capacity(services.len());
    for (k, s) in services.iter().enumerate() {
        by_id.entry(s.id.as_str()).or_insert(k);
    }
    for d in delays {
        let k = *by_id
            .get(d.service.as_str())
            .ok_or_else(|| TrafficError::UnknownDelayService(d.service.clone()))?;
        let stops = &plans[services[k].pattern].route.stops;
        let i = stops
            .iter()
            .position(|s| s.station == d.station)
            .ok_or_else(|| TrafficError::UnknownDelayStation {
                service: d.service.clone(),
                station: d.station.clone(),
            })?;
        extra[k][i] += d.extra_dwell_s;
    }
    Ok(extra)
}

/// Front position (route m) of a train on the network, if it is there.
fn front_route_m(tr: &TrainRun, plans: &[PatternPlan]) -> Option<f64> {
    match &tr.phase {
        Phase::Dwelling { stop, .. } => Some(plans[tr.plan].route.stops[*stop].route_m),
        Phase::Running { motion, .. } => Some(motion.pos_m()),
        _ => None,
    }
}

/// Registers on each track the stretch each train's body covers.
fn fill_occupancy(
    occupancy: &mut [Vec<Occupation>],
    trains: &[TrainRun],
    live: &[usize],
    plans: &[PatternPlan],
    stock: &[(String, TrainParams)],
) {
    for o in occupancy.iter_mut() {
        o.clear();
    }
    for &i in live {
        let tr = &trains[i];
        let Some(front) = front_route_m(tr, plans) else {
            continue;
        };
        let plan = &plans[tr.plan];
        let rear = (front - stock[plan.stock].1.length_m).max(0.0);
        for seg in &plan.route.segments {
            if seg.route_end_m < rear || seg.route_start_m > front {
                continue;
            }
            let (a, b) = (
                seg.track_m(rear.max(seg.route_start_m)),
                seg.track_m(front.min(seg.route_end_m)),
            );
            occupancy[seg.step.track].push(Occupation {
                lo_m: a.min(b),
                hi_m: a.max(b),
                train: i,
            });
        }
    }
}

/// The end of train `i`'s movement authority (route m) and the train that sets it.
fn authority(
    i: usize,
    front_m: f64,
    trains: &[TrainRun],
    plans: &[PatternPlan],
    occupancy: &[Vec<Occupation>],
    settings: &TrafficSettings,
) -> Option<(f64, usize)> {
    let route = &plans[trains[i].plan].route;
    let horizon = front_m + settings.lookahead_m;
    // Nearest point of another train ahead on the route, in route chainage.
    let mut nearest: Option<(f64, usize)> = None;
    let first = route.segment_at(front_m);
    for seg in &route.segments[first..] {
        if seg.route_start_m > horizon {
            break;
        }
        for o in &occupancy[seg.step.track] {
            if o.train == i {
                continue;
            }
            let (a, b) = (seg.route_m(o.lo_m), seg.route_m(o.hi_m));
            let near = a.min(b);
            if a.max(b) > front_m + 1e-6
                && near > front_m - 1e-6
                && nearest.is_none_or(|n| near < n.0)
            {
                nearest = Some((near, o.train));
            }
        }
        if nearest.is_some() {
            break;
        }
    }
    match settings.separation {
        Separation::MovingBlock { margin_m } => nearest.map(|(m, j)| (m - margin_m, j)),
        Separation::FixedBlock {
            block_length_m,
            aspects,
        } => {
            let signals = signals_ahead(route, front_m, block_length_m, usize::from(aspects) + 1);
            // Signal k (0-based) protects the block from signals[k] to signals[k + 1].
            let occupied_from = nearest.map(|(m, _)| m);
            let n = usize::from(aspects.max(2));
            for k in 0..signals.len() {
                let block_end = signals.get(k + 1).copied().unwrap_or(f64::INFINITY);
                let red = occupied_from.is_some_and(|m| m < block_end);
                if red || k + 1 == n {
                    let blocker = nearest.map_or(i, |n| n.1);
                    return Some((signals[k], blocker));
                }
            }
            None
        }
    }
}

/// Block signals ahead of `front_m` on a route: every `block_length_m` of each track's
/// own chainage, mapped to route chainage. Up to `count` of them.
fn signals_ahead(
    route: &RouteProfile,
    front_m: f64,
    block_length_m: f64,
    count: usize,
) -> Vec<f64> {
    let mut out = Vec::with_capacity(count);
    let first = route.segment_at(front_m);
    for seg in &route.segments[first..] {
        let (a, b) = (seg.track_m(seg.route_start_m), seg.track_m(seg.route_end_m));
        let (lo, hi) = (a.min(b), a.max(b));
        let mut marks: Vec<f64> = Vec::new();
        let mut x = (lo / block_length_m).ceil() * block_length_m;
        while x <= hi {
            marks.push(seg.route_m(x));
            x += block_length_m;
        }
        marks.sort_by(f64::total_cmp);
        for m in marks {
            if m > front_m + 1e-6 && out.last().is_none_or(|&l| m > l + 1e-6) {
                out.push(m);
                if out.len() == count {
                    return out;
                }
            }
        }
    }
    out
}

fn sample(
    t: f64,
    trains: &[TrainRun],
    live: &[usize],
    plans: &[PatternPlan],
    stock: &[(String, TrainParams)],
    ids: &[Arc<str>],
    out: &mut Vec<TrajectorySample>,
) {
    for tr in live.iter().map(|&i| &trains[i]) {
        let Some(front) = front_route_m(tr, plans) else {
            continue;
        };
        let plan = &plans[tr.plan];
        let params = &stock[plan.stock].1;
        let rear = (front - params.length_m).max(0.0);
        let seg = &plan.route.segments[plan.route.segment_at(front)];
        let rear_seg = &plan.route.segments[plan.route.segment_at(rear)];
        let (speed_ms, mode, power_w, authority, braking, stopping) = match &tr.phase {
            Phase::Running { motion, .. } => (
                motion.speed_ms(),
                motion.mode().as_str(),
                motion.electrical_power_w(),
                motion.authority_m(),
                motion.mode() == Mode::Brake && motion.is_held_by_authority(),
                motion.stopping_distance_m(),
            ),
            _ => (0.0, "dwell", params.auxiliary_power_w, None, false, 0.0),
        };
        out.push(TrajectorySample {
            time_s: t,
            service: ids[tr.service].clone(),
            track: seg.track_id.clone(),
            chainage_m: seg.track_m(front),
            rear_track: rear_seg.track_id.clone(),
            rear_chainage_m: rear_seg.track_m(rear),
            route_m: front,
            speed_ms,
            mode,
            electrical_power_w: power_w,
            authority_route_m: authority,
            braking_for_authority: braking,
            stopping_distance_m: stopping,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::traffic::graph::LoadedStudy;
    use std::collections::HashMap;
    use std::path::Path;

    fn metro_study() -> LoadedStudy {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/metro_day.json");
        LoadedStudy::load(&path).unwrap()
    }

    fn run(study: &LoadedStudy, settings: &TrafficSettings) -> TrafficResult {
        let graph = NetworkGraph::new(&study.network).unwrap();
        simulate_traffic(&graph, &study.timetable, &study.train_params(), settings).unwrap()
    }

    /// The morning peak, 2.5 min headway, at 1 s steps, sampled every step.
    fn peak(delays: Vec<InjectedDelay>, separation: Separation) -> TrafficSettings {
        TrafficSettings {
            start_s: 7.0 * 3600.0,
            end_s: 8.5 * 3600.0,
            step_s: 1.0,
            separation,
            trajectory_interval_s: Some(1.0),
            delays,
            ..TrafficSettings::default()
        }
    }

    /// Services departing inside the window that had time to finish.
    fn judged(r: &TrafficResult, s: &TrafficSettings) -> Vec<ServiceResult> {
        r.services
            .iter()
            .filter(|x| {
                let dep = x.stops[0].scheduled_departure_s.unwrap();
                dep >= s.start_s && dep <= s.end_s - 3000.0
            })
            .cloned()
            .collect()
    }

    #[test]
    fn undisturbed_peak_keeps_the_timetable() {
        let study = metro_study();
        let settings = peak(vec![], Separation::default());
        let r = run(&study, &settings);
        let judged = judged(&r, &settings);
        assert!(judged.len() > 30, "{} services", judged.len());
        for s in &judged {
            assert!(s.completed, "{} did not finish", s.id);
            assert_stops_on_the_mark(s);
            for (i, stop) in s.stops.iter().enumerate() {
                if let Some(d) = stop.arrival_delay_s() {
                    assert!(d <= 1e-6, "{} late {d} s at stop {i}", s.id);
                }
                if let Some(d) = stop.departure_delay_s() {
                    assert!(
                        d.abs() <= 1e-6,
                        "{} left {d} s off schedule at stop {i}",
                        s.id
                    );
                }
                if let (Some(a), Some(dep)) = (stop.arrival_s, stop.departure_s) {
                    let dwell = dep - a;
                    let scheduled =
                        stop.scheduled_departure_s.unwrap() - stop.scheduled_arrival_s.unwrap();
                    assert!(
                        dwell >= scheduled - 1e-6,
                        "{} dwell {dwell} < {scheduled}",
                        s.id
                    );
                }
            }
        }
        let in_window: Vec<_> = r
            .conflicts
            .iter()
            .filter(|c| c.start_s > settings.start_s + 600.0)
            .collect();
        assert!(in_window.is_empty(), "{in_window:?}");
        assert!(r.train_sets_needed > 10);
    }

    fn assert_stops_on_the_mark(s: &ServiceResult) {
        for stop in &s.stops {
            if let Some(e) = stop.stop_error_m {
                assert!(
                    e.abs() < 0.5,
                    "{} stopped {e} m off at {}",
                    s.id,
                    stop.station
                );
            }
        }
    }

    /// Every pair of trains of one pattern (one route) at every step: the follower never
    /// closer than the margin to the leader's rear, and, unless already braking for its
    /// authority, at least its stopping distance plus the margin away.
    fn assert_separated(r: &TrafficResult, margin_m: f64, length_m: f64) -> usize {
        let mut by_time: HashMap<(u64, String), Vec<&TrajectorySample>> = HashMap::new();
        for s in &r.trajectory {
            let pattern = s.service.rsplit_once('-').unwrap().0.to_owned();
            by_time
                .entry((s.time_s as u64, pattern))
                .or_default()
                .push(s);
        }
        let mut pairs = 0;
        for samples in by_time.values_mut() {
            samples.sort_by(|a, b| a.route_m.total_cmp(&b.route_m));
            for w in samples.windows(2) {
                let (follower, leader) = (w[0], w[1]);
                let gap = leader.route_m - length_m - follower.route_m;
                pairs += 1;
                assert!(
                    gap >= margin_m - 1e-6,
                    "{} only {gap} m behind {} at {}",
                    follower.service,
                    leader.service,
                    follower.time_s
                );
                if follower.speed_ms > 0.0 && !follower.braking_for_authority {
                    assert!(
                        gap >= follower.stopping_distance_m + margin_m - 1e-6,
                        "{} at {} km/h needs {} m, has {gap} m at {}",
                        follower.service,
                        follower.speed_ms * 3.6,
                        follower.stopping_distance_m,
                        follower.time_s
                    );
                }
            }
        }
        pairs
    }

    /// Injected delays add up per service and stop; an unknown service or station is an
    /// error naming it.
    #[test]
    fn injected_dwell_adds_up_per_service_and_stop() {
        let study = metro_study();
        let graph = NetworkGraph::new(&study.network).unwrap();
        let stock = study.train_params();
        let settings = peak(vec![], Separation::default());
        let plans = prepare_patterns(&graph, &study.timetable, &stock, &settings, None).unwrap();
        let services = study.timetable.services();
        let delay = |service: &str, station: &str, extra_dwell_s| InjectedDelay {
            service: service.into(),
            station: station.into(),
            extra_dwell_s,
        };
        let delays = [
            delay("UP-28", "UNI", 30.0),
            delay("UP-28", "UNI", 12.5),
            delay("UP-3", "UNI", 7.0),
        ];
        let extra = injected_dwell(&services, &plans, &delays).unwrap();
        let at = |service: &str, station: &str| {
            let k = services.iter().position(|s| s.id == service).unwrap();
            let stops = &plans[services[k].pattern].route.stops;
            extra[k][stops.iter().position(|s| s.station == station).unwrap()]
        };
        assert_eq!(at("UP-28", "UNI"), 42.5);
        assert_eq!(at("UP-3", "UNI"), 7.0);
        let total: f64 = extra.iter().flatten().sum();
        assert_eq!(total, 49.5);
        let unknown = injected_dwell(&services, &plans, &[delay("UP-0", "UNI", 1.0)]);
        assert!(matches!(unknown, Err(TrafficError::UnknownDelayService(s)) if s == "UP-0"));
        let nowhere = injected_dwell(&services, &plans, &[delay("UP-3", "XYZ", 1.0)]);
        assert!(matches!(
            nowhere,
            Err(TrafficError::UnknownDelayStation { service, station })
                if service == "UP-3" && station == "XYZ"
        ));
    }

    #[test]
    fn a_delayed_train_holds_its_followers_at_a_safe_distance() {
        let study = metro_study();
        let delays = vec![InjectedDelay {
            service: "UP-28".into(),
            station: "UNI".into(),
            extra_dwell_s: 240.0,
        }];
        let settings = peak(delays, Separation::default());
        let r = run(&study, &settings);
        let delayed = r.services.iter().find(|s| s.id == "UP-28").unwrap();
        // 240 s late out of UNI; running flat out recovers part of the 7 % supplement.
        let final_delay = delayed.final_delay_s().unwrap();
        assert!((100.0..235.0).contains(&final_delay), "{final_delay}");
        let at_uni = delayed.stops.iter().find(|s| s.station == "UNI").unwrap();
        let left_late = at_uni.departure_delay_s().unwrap();
        assert!((left_late - 240.0).abs() < 1.0, "{left_late}");
        let held: Vec<_> = r
            .conflicts
            .iter()
            .filter(|c| c.blocked_by == "UP-28")
            .collect();
        assert!(!held.is_empty(), "nobody was held by UP-28");
        assert!(
            held.iter()
                .any(|c| c.service == "UP-29" && c.duration_s() > 60.0),
            "{held:?}"
        );
        let follower = r.services.iter().find(|s| s.id == "UP-29").unwrap();
        assert!(follower.final_delay_s().unwrap() > 60.0);
        for s in &r.services {
            assert_stops_on_the_mark(s);
        }
        assert!(judged(&r, &settings).iter().all(|s| s.completed));
        let length = TrainParams::from_stock(&study.rolling_stock["emu8"]).length_m;
        assert!(assert_separated(&r, 50.0, length) > 1000);
    }

    /// Fixed block, 600 m blocks, 3 aspects: with the same delay, a follower's front never
    /// enters the block that holds the rear of the train ahead (UP runs in increasing
    /// line chainage with route chainage equal to line chainage).
    #[test]
    fn fixed_block_keeps_an_empty_block_boundary_between_trains() {
        let study = metro_study();
        let delays = vec![InjectedDelay {
            service: "UP-28".into(),
            station: "UNI".into(),
            extra_dwell_s: 240.0,
        }];
        let separation = Separation::FixedBlock {
            block_length_m: 600.0,
            aspects: 3,
        };
        let settings = peak(delays, separation);
        let r = run(&study, &settings);
        assert!(
            r.conflicts
                .iter()
                .any(|c| c.service == "UP-29" && c.blocked_by == "UP-28")
        );
        let length = TrainParams::from_stock(&study.rolling_stock["emu8"]).length_m;
        let mut by_time: HashMap<u64, Vec<&TrajectorySample>> = HashMap::new();
        for s in r.trajectory.iter().filter(|s| s.service.starts_with("UP-")) {
            by_time.entry(s.time_s as u64).or_default().push(s);
        }
        let mut pairs = 0;
        for samples in by_time.values_mut() {
            samples.sort_by(|a, b| a.route_m.total_cmp(&b.route_m));
            for w in samples.windows(2) {
                let head_block = (w[0].route_m / 600.0).floor();
                let rear_block = ((w[1].route_m - length) / 600.0).floor();
                assert!(
                    head_block < rear_block,
                    "{} at {} m shares a block with the rear of {} at {} m (t = {})",
                    w[0].service,
                    w[0].route_m,
                    w[1].service,
                    w[1].route_m - length,
                    w[0].time_s
                );
                pairs += 1;
            }
        }
        assert!(pairs > 1000);
        for s in &r.services {
            assert_stops_on_the_mark(s);
        }
    }
}
