//! One scenario with its power supply: the traffic time loop ([`crate::traffic::sim`])
//! calls [`ElectricalSupply`] every step, which assembles the network at the trains'
//! positions ([`crate::supply`]), solves the power flow ([`crate::powerflow`]) warm-
//! started from the previous step, hands each train the power it gets, and books every
//! step into a [`SupplyRecord`].
//!
//! Energy is booked per step as power at the start of the step times the step (the
//! same rule for every term, so the per-step power balance of the solver carries over
//! to the energies).

#[cfg(test)]
mod tests;

use crate::dynamics::TrainParams;
use crate::metrics::{MeanUsefulVoltage, VoltageEnvelope};
use crate::powerflow::{
    PowerFlowSolution, PowerFlowSolver, SolverParameters, TrainElectricalLimits,
};
use crate::supply::{SourceRef, SupplyStep, SupplySystem, TrainAt, train_limits};
use crate::traffic::sim::{PowerSupply, SupplyDemand};
use serde::Serialize;

/// Width of the chainage bins of the voltage envelope (m).
pub const ENVELOPE_BIN_M: f64 = 100.0;

/// Energy flows of a run or of one train (J). Balance (see [`EnergyBook::residual_j`]):
/// `source + regen_fed = traction + conductor + substation_internal + inversion +
/// converter + leakage + returned` on the network side; trains add `regen_fed +
/// burned = regen offered`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EnergyBook {
    /// Drawn from the AC grid by rectifiers and MVDC AC/DC stations (`E I`).
    pub source_j: f64,
    /// Fed into the line by regenerating trains.
    pub regen_fed_j: f64,
    /// Consumed by trains from the line (traction and auxiliaries).
    pub traction_j: f64,
    pub conductor_loss_j: f64,
    pub substation_internal_loss_j: f64,
    pub inversion_loss_j: f64,
    pub converter_loss_j: f64,
    pub leakage_loss_j: f64,
    /// Returned to the AC grid by reversible substations and MVDC stations.
    pub returned_j: f64,
    /// Regenerated energy burned in on-board resistors (curtailed).
    pub burned_j: f64,
    /// Traction energy requested but not delivered (derating, current limit, collapse).
    pub unserved_j: f64,
    /// Energy of the solver's remaining KCL residuals (booked so that the balance is
    /// exact in exact arithmetic).
    pub kcl_residual_j: f64,
}

impl EnergyBook {
    fn add_step(&mut self, s: &PowerFlowSolution, dt: f64) {
        self.source_j += s.rectifier_source_power_w * dt;
        self.regen_fed_j += s.regen_delivered_w * dt;
        self.traction_j += s.traction_consumed_w * dt;
        self.conductor_loss_j += s.conductor_loss_w * dt;
        self.substation_internal_loss_j += s.substation_internal_loss_w * dt;
        self.inversion_loss_j += s.inversion_loss_w * dt;
        self.converter_loss_j += s.converter_loss_w * dt;
        self.leakage_loss_j += s.leakage_loss_w * dt;
        self.returned_j += s.returned_power_w * dt;
        self.burned_j += s.curtailed_power_w * dt;
        self.unserved_j += s.unserved_power_w * dt;
        self.kcl_residual_j += s.balance.residual_power_w * dt;
    }

    /// Network losses: conductors, substations, inverters, converters, leakage.
    pub fn losses_j(&self) -> f64 {
        self.conductor_loss_j
            + self.substation_internal_loss_j
            + self.inversion_loss_j
            + self.converter_loss_j
            + self.leakage_loss_j
    }

    /// `source + regen_fed - traction - losses - returned - kcl_residual`: zero up to
    /// rounding when every term is booked.
    pub fn residual_j(&self) -> f64 {
        self.source_j + self.regen_fed_j
            - self.traction_j
            - self.losses_j()
            - self.returned_j
            - self.kcl_residual_j
    }

    /// Regenerated energy offered by the trains: fed into the line plus burned.
    pub fn regen_offered_j(&self) -> f64 {
        self.regen_fed_j + self.burned_j
    }
}

/// What one service asked for and got (J, V).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainSupplyRecord {
    /// Energy requested while drawing (traction and auxiliaries).
    pub requested_j: f64,
    /// Energy drawn from the line.
    pub delivered_j: f64,
    /// Regenerated energy offered (fed plus burned).
    pub regen_offered_j: f64,
    /// Regenerated energy fed into the line.
    pub regen_fed_j: f64,
    pub burned_j: f64,
    pub unserved_j: f64,
    pub min_voltage_v: f64,
    pub max_voltage_v: f64,
    /// Steps on the line (running or dwelling).
    pub steps: u64,
    /// Time of its first step on the line (s).
    pub first_time_s: f64,
    /// Pantograph voltage at each of its steps (V), from `first_time_s` on.
    #[serde(skip)]
    pub voltage_v: Vec<f32>,
}

impl Default for TrainSupplyRecord {
    fn default() -> Self {
        Self {
            requested_j: 0.0,
            delivered_j: 0.0,
            regen_offered_j: 0.0,
            regen_fed_j: 0.0,
            burned_j: 0.0,
            unserved_j: 0.0,
            min_voltage_v: f64::INFINITY,
            max_voltage_v: f64::NEG_INFINITY,
            steps: 0,
            first_time_s: f64::NAN,
            voltage_v: Vec::new(),
        }
    }
}

/// One train at one solved instant (kept for the time-series outputs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrainSample {
    pub time_s: f64,
    pub service: usize,
    pub track: usize,
    pub chainage_m: f64,
    pub voltage_v: f64,
    pub current_a: f64,
    pub requested_power_w: f64,
    pub delivered_power_w: f64,
}

/// Everything booked over a run.
#[derive(Debug, Clone)]
pub struct SupplyRecord {
    pub step_s: f64,
    /// Time of each solved step (s after midnight).
    pub times_s: Vec<f64>,
    /// Per substation (order of [`SupplySystem::substations`]): power delivered at the
    /// busbar (W, negative when taking power back) and busbar current (A) per step.
    pub substation_power_w: Vec<Vec<f64>>,
    pub substation_current_a: Vec<Vec<f64>>,
    /// Per substation, per feeder in service: current per step (A).
    pub feeder_current_a: Vec<Vec<Vec<f64>>>,
    /// Per substation, per feeder in service: energy delivered into the line and taken
    /// back (J), as busbar voltage times feeder current (the feeder breaker's view).
    pub feeder_energy_j: Vec<Vec<(f64, f64)>>,
    pub energy: EnergyBook,
    /// Per service (index of `Timetable::services()`).
    pub trains: Vec<TrainSupplyRecord>,
    /// Every train at every solved step, when [`ElectricalSupply::keep_train_samples`].
    pub train_samples: Vec<TrainSample>,
    /// The services of [`ElectricalSupply::trace_services`] at every solved step.
    pub traced_samples: Vec<TrainSample>,
    /// EN 50388 mean useful voltage by (service, feeding zone of the supply system).
    pub useful_voltage: MeanUsefulVoltage<usize, usize>,
    /// Lowest and highest pantograph voltage per chainage bin of each track (index).
    pub envelope: VoltageEnvelope<usize>,
    pub steps_in_collapse: u64,
    pub max_kcl_residual_a: f64,
    pub max_balance_error: f64,
    pub newton_iterations: u64,
    /// Steps whose accepted solve fell back from the structured to a general LU.
    pub linear_fallback_steps: u64,
}

/// The power supply of one scenario, for [`crate::traffic::sim::simulate_traffic_with_progress`].
pub struct ElectricalSupply {
    system: SupplySystem,
    step: SupplyStep,
    solver: PowerFlowSolver,
    /// Line-voltage limits per rolling stock index.
    limits: Vec<TrainElectricalLimits>,
    trains_at: Vec<TrainAt>,
    warm: Vec<f64>,
    /// Last pantograph and rail voltage of each service (NaN when not on the line).
    last_train_v: Vec<(f64, f64)>,
    /// The services `last_train_v` holds voltages of (the others are NaN): only those
    /// are reset at the next step, not every service of the day.
    last_services: Vec<usize>,
    have_warm: bool,
    /// Keep train samples every this many steps (0: none).
    sample_every: u64,
    /// Per service: keep its samples at every step.
    traced: Vec<bool>,
    steps_done: u64,
    /// Wall-clock time spent assembling and solving (s).
    pub solve_time_s: f64,
    /// The last solution (its buffers are reused).
    solution: PowerFlowSolution,
    pub record: SupplyRecord,
}

impl ElectricalSupply {
    /// The supply `system` for trains of `stock` and `services` services.
    pub fn new(system: SupplySystem, stock: &[(String, TrainParams)], services: usize) -> Self {
        let limits = stock
            .iter()
            .map(|(_, p)| train_limits(&p.line_limits, system.nominal_voltage_v))
            .collect();
        let n_subs = system.substations.len();
        let record = SupplyRecord {
            step_s: 0.0,
            times_s: Vec::new(),
            substation_power_w: vec![Vec::new(); n_subs],
            substation_current_a: vec![Vec::new(); n_subs],
            feeder_energy_j: system
                .substations
                .iter()
                .map(|s| vec![(0.0, 0.0); s.feeders.len()])
                .collect(),
            feeder_current_a: system
                .substations
                .iter()
                .map(|s| vec![Vec::new(); s.feeders.len()])
                .collect(),
            energy: EnergyBook::default(),
            trains: vec![TrainSupplyRecord::default(); services],
            train_samples: Vec::new(),
            traced_samples: Vec::new(),
            useful_voltage: MeanUsefulVoltage::new(),
            envelope: VoltageEnvelope::new(ENVELOPE_BIN_M).expect("positive bin width"),
            steps_in_collapse: 0,
            max_kcl_residual_a: 0.0,
            max_balance_error: 0.0,
            newton_iterations: 0,
            linear_fallback_steps: 0,
        };
        Self {
            step: system.workspace(),
            system,
            solver: PowerFlowSolver::new(SolverParameters::default()),
            limits,
            trains_at: Vec::new(),
            warm: Vec::new(),
            last_train_v: vec![(f64::NAN, f64::NAN); services],
            last_services: Vec::new(),
            have_warm: false,
            sample_every: 0,
            traced: vec![false; services],
            steps_done: 0,
            solve_time_s: 0.0,
            solution: PowerFlowSolution::default(),
            record,
        }
    }

    /// Keeps every train's voltage and power every `every_steps` steps (from the
    /// first) in `record.train_samples`; `None` keeps none.
    pub fn keep_train_samples(mut self, every_steps: Option<u64>) -> Self {
        self.sample_every = every_steps.unwrap_or(0);
        self
    }

    /// Keeps the voltage and power of these services (indices of
    /// `Timetable::services()`) at every step in `record.traced_samples`.
    pub fn trace_services(mut self, services: &[usize]) -> Self {
        for &s in services {
            if let Some(t) = self.traced.get_mut(s) {
                *t = true;
            }
        }
        self
    }

    pub fn system(&self) -> &SupplySystem {
        &self.system
    }

    /// Warm start: the previous solution's base-node voltages, each train's own last
    /// voltages, or the nominal voltage for a train new on the line.
    fn fill_warm_start(&mut self, demands: &[SupplyDemand]) {
        let base = self.system.base_node_count();
        self.warm.truncate(base);
        for d in demands {
            let (vc, vr) = self.last_train_v[d.service];
            if vc.is_finite() {
                self.warm.extend([vc, vr]);
            } else {
                self.warm.extend([self.system.nominal_voltage_v, 0.0]);
            }
        }
    }

    fn book(&mut self, time_s: f64, dt: f64, demands: &[SupplyDemand], sol: &PowerFlowSolution) {
        let keep = self.sample_every > 0 && self.steps_done % self.sample_every == 0;
        self.steps_done += 1;
        let rec = &mut self.record;
        rec.step_s = dt;
        rec.times_s.push(time_s);
        rec.energy.add_step(sol, dt);
        for (k, s) in self.system.substations.iter().enumerate() {
            let (p, i) = match s.source {
                _ if s.out_of_service => (0.0, 0.0),
                SourceRef::Substation(j) => {
                    (sol.substations[j].power_w, sol.substations[j].current_a)
                }
                SourceRef::Converter(j) => (
                    sol.converters[j].output_power_w,
                    sol.converters[j].output_current_a,
                ),
            };
            rec.substation_power_w[k].push(p);
            rec.substation_current_a[k].push(i);
            let busbar_v = sol.node_voltages_v[s.busbar_node] - sol.node_voltages_v[s.return_node];
            for (f, (_, branch)) in s.feeders.iter().enumerate() {
                let i = sol.branch_currents_a[*branch];
                rec.feeder_current_a[k][f].push(i);
                let e = &mut rec.feeder_energy_j[k][f];
                let p = busbar_v * i;
                if p >= 0.0 {
                    e.0 += p * dt;
                } else {
                    e.1 -= p * dt;
                }
            }
        }
        for (d, r) in demands.iter().zip(&sol.trains) {
            let zone = self.system.zone_of(d.track, d.chainage_m);
            // Finite by the solver's checks; a failure here would be a solver bug.
            let _ = rec
                .useful_voltage
                .add(&d.service, &zone, r.voltage_v, r.current_a, dt);
            let _ = rec.envelope.add(&d.track, d.chainage_m, r.voltage_v);
            let t = &mut rec.trains[d.service];
            if t.steps == 0 {
                t.first_time_s = time_s;
            }
            t.voltage_v.push(r.voltage_v as f32);
            t.steps += 1;
            t.min_voltage_v = t.min_voltage_v.min(r.voltage_v);
            t.max_voltage_v = t.max_voltage_v.max(r.voltage_v);
            if r.requested_power_w > 0.0 {
                t.requested_j += r.requested_power_w * dt;
                t.unserved_j += r.unserved_power_w * dt;
            } else {
                t.regen_offered_j += -r.requested_power_w * dt;
            }
            t.delivered_j += r.delivered_power_w.max(0.0) * dt;
            t.regen_fed_j += (-r.delivered_power_w).max(0.0) * dt;
            t.burned_j += r.curtailed_power_w * dt;
            let traced = self.traced[d.service];
            if keep || traced {
                let sample = TrainSample {
                    time_s,
                    service: d.service,
                    track: d.track,
                    chainage_m: d.chainage_m,
                    voltage_v: r.voltage_v,
                    current_a: r.current_a,
                    requested_power_w: r.requested_power_w,
                    delivered_power_w: r.delivered_power_w,
                };
                if keep {
                    rec.train_samples.push(sample);
                }
                if traced {
                    rec.traced_samples.push(sample);
                }
            }
        }
        rec.steps_in_collapse += u64::from(sol.voltage_collapse);
        rec.max_kcl_residual_a = rec.max_kcl_residual_a.max(sol.max_kcl_residual_a);
        rec.max_balance_error = rec.max_balance_error.max(sol.balance.relative_error);
        rec.newton_iterations += sol.total_iterations as u64;
        rec.linear_fallback_steps +=
            u64::from(sol.linear_solver != crate::powerflow::LinearSolverKind::Structured);
    }
}

impl PowerSupply for ElectricalSupply {
    fn supply(
        &mut self,
        time_s: f64,
        step_s: f64,
        demands: &[SupplyDemand],
        delivered_w: &mut Vec<f64>,
    ) -> Result<(), String> {
        let clock = std::time::Instant::now();
        self.trains_at.clear();
        self.trains_at.extend(demands.iter().map(|d| TrainAt {
            track: d.track,
            chainage_m: d.chainage_m,
            requested_power_w: d.requested_power_w,
            limits: self.limits[d.stock],
        }));
        self.system
            .assemble(&self.trains_at, &mut self.step)
            .map_err(|e| e.to_string())?;
        let warm = if self.have_warm {
            self.fill_warm_start(demands);
            Some(self.warm.as_slice())
        } else {
            None
        };
        let mut sol = std::mem::take(&mut self.solution);
        self.solver
            .solve_into(&self.step.net, &self.step.injections, warm, &mut sol)
            .map_err(|e| e.to_string())?;
        let base = self.system.base_node_count();
        self.warm.clear();
        self.warm.extend_from_slice(&sol.node_voltages_v[..base]);
        self.have_warm = true;
        for &s in &self.last_services {
            self.last_train_v[s] = (f64::NAN, f64::NAN);
        }
        self.last_services.clear();
        for (k, d) in demands.iter().enumerate() {
            self.last_train_v[d.service] = (
                sol.node_voltages_v[base + 2 * k],
                sol.node_voltages_v[base + 2 * k + 1],
            );
            self.last_services.push(d.service);
        }
        delivered_w.clear();
        delivered_w.extend(sol.trains.iter().map(|r| r.delivered_power_w));
        self.solve_time_s += clock.elapsed().as_secs_f64();
        self.book(time_s, step_s, demands, &sol);
        self.solution = sol;
        Ok(())
    }
}
