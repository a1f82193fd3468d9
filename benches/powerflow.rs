//! One power-flow timestep (Jacobian assembly + Newton solve), warm-started from the
//! previous step's solution as a simulation does, on a double-track 1500 V line.
//!
//! Line (domain.md section 3b): substations every 2.5 km, diode, 1650 V no load,
//! 0.03 ohm; contact line 0.1 ohm/km per track, rails 0.015 ohm/km per track; both
//! tracks' contact lines meet at the substation busbar and the rails are bonded there.
//! Trains run at 10-30 m/s (track 0 up, track 1 down, wrapping at the ends), their
//! power follows 0.5 + 3.5 sin(w t + phi) MW (between -3 and +4 MW), 1-s steps.
//! The network of each step is prepared before timing (except in the `*_with_build`
//! bench, which builds it in the timing, and `scaling_length_km_network_in_cache`,
//! which copies it just before the timing, so that it is in cache as after the
//! simulation's assembly); node numbering is stable (train k always owns the same two
//! nodes), so the previous solution is a valid warm start.
//!
//! Series: trains on 20 km (20, 100, 400), line length at 2 trains per km (20, 100,
//! 500, 1000, 2000 km), the linear solvers (structured, faer sparse, dense) on 40
//! trains, and trains on 20 km with an ideal return (`scaling_20km_ideal_return`: the
//! rails merged into the reference, one node per train, as domain.md 3b measured).
//! `metro_line_32_trains` runs the reference study's own network instead (assembled by
//! the simulation's `SupplySystem`: feeder and return cables, paralleling posts, 103
//! junctions against the bench line's 18 on 20 km), whose junction level is most of
//! the reference day's power flow.
//!
//! Run: `cargo bench --bench powerflow`.

use std::path::Path;

use divan::Bencher;
use railflow::powerflow::{
    LinearSolverKind, Network, PowerFlowSolution, PowerFlowSolver, SolverParameters,
    StructuredShape, SubstationKind, TrainElectricalLimits, TrainInjection,
};
use railflow::supply::SupplySystem;

const SUB_SPACING_KM: f64 = 2.5;
const CONTACT_OHM_KM: f64 = 0.1;
const RAIL_OHM_KM: f64 = 0.015;
/// Shortest conductor modelled between two nodes at (almost) the same place.
const MIN_SEGMENT_KM: f64 = 1e-3;
/// Steps precomputed per scenario (the benches cycle through them).
const STEPS: usize = 64;

/// Counts the allocations of each timed step (divan prints them beside the times): a
/// warm-started step must not allocate once the workspaces have grown.
#[global_allocator]
static ALLOC: divan::AllocProfiler = divan::AllocProfiler::system();

/// xorshift64* (deterministic scenarios).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
}

/// A train on the line: track 0 or 1, position (km) and power (W) at one step.
#[derive(Clone, Copy)]
struct TrainAt {
    track: usize,
    x_km: f64,
    power_w: f64,
}

/// How the bench line models the return circuit.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Return {
    /// The rails as conductors: a contact and a rail node per train (the line).
    Rails,
    /// The rails merged into the reference, their resistance added to the contact
    /// line's (the same loop resistance for one train): one node per train, the model
    /// of domain.md section 3b's 50 ns per train.
    Ideal,
}

/// Node numbering. [`Return::Rails`]: substation s has busbar 2s and rail 2s + 1 (node 1,
/// the rail at the first substation, is the reference); train k has contact node
/// 2 ns + 2k and rail node 2 ns + 2k + 1. [`Return::Ideal`]: node 0 is the reference
/// (all rails), substation s has busbar 1 + s, train k contact node 1 + ns + k.
impl Return {
    fn node_count(self, ns: usize, trains: usize) -> usize {
        match self {
            Return::Rails => 2 * ns + 2 * trains,
            Return::Ideal => 1 + ns + trains,
        }
    }

    fn reference(self) -> usize {
        match self {
            Return::Rails => 1,
            Return::Ideal => 0,
        }
    }

    /// (contact, rail) nodes of substation `s`.
    fn substation_nodes(self, s: usize) -> (usize, usize) {
        match self {
            Return::Rails => (2 * s, 2 * s + 1),
            Return::Ideal => (1 + s, 0),
        }
    }

    /// (contact, rail) nodes of train `k` on a line of `ns` substations.
    fn train_nodes(self, ns: usize, k: usize) -> (usize, usize) {
        match self {
            Return::Rails => (2 * ns + 2 * k, 2 * ns + 2 * k + 1),
            Return::Ideal => (1 + ns + k, 0),
        }
    }
}

/// Builds the network of one step (nodes as [`Return`] numbers them).
fn build_step(length_km: f64, trains: &[TrainAt], ret: Return) -> (Network, Vec<TrainInjection>) {
    let ns = (length_km / SUB_SPACING_KM).round() as usize + 1;
    let spacing = length_km / (ns - 1) as f64;
    let mut net = Network::new(ret.node_count(ns, trains.len()), ret.reference());
    let contact_ohm_km = match ret {
        Return::Rails => CONTACT_OHM_KM,
        Return::Ideal => CONTACT_OHM_KM + RAIL_OHM_KM,
    };
    for s in 0..ns {
        let kind = SubstationKind::Diode {
            no_load_v: 1650.0,
            internal_resistance_ohm: 0.03,
        };
        let (pos, neg) = ret.substation_nodes(s);
        net.add_substation(format!("SS{s}"), pos, neg, kind);
    }
    // Per track: (position, contact node, rail node) of substations and trains, in
    // position order, joined by contact and rail segments.
    let mut along: Vec<(f64, usize, usize)> = Vec::new();
    for track in 0..2 {
        along.clear();
        along.extend((0..ns).map(|s| {
            let (c, r) = ret.substation_nodes(s);
            (s as f64 * spacing, c, r)
        }));
        for (k, t) in trains.iter().enumerate() {
            if t.track == track {
                let (c, r) = ret.train_nodes(ns, k);
                along.push((t.x_km, c, r));
            }
        }
        along.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in along.windows(2) {
            let dx = (w[1].0 - w[0].0).max(MIN_SEGMENT_KM);
            net.add_branch(w[0].1, w[1].1, contact_ohm_km * dx);
            if ret == Return::Rails {
                net.add_branch(w[0].2, w[1].2, RAIL_OHM_KM * dx);
            }
        }
    }
    let limits = TrainElectricalLimits::for_nominal(1500.0);
    let injections = trains
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let (pos_node, neg_node) = ret.train_nodes(ns, k);
            TrainInjection {
                pos_node,
                neg_node,
                requested_power_w: t.power_w,
                limits,
            }
        })
        .collect();
    (net, injections)
}

/// Train states over `steps` 1-s steps.
fn trajectories(length_km: f64, n_trains: usize, steps: usize) -> Vec<Vec<TrainAt>> {
    let mut g = Rng(0x5EED_0000 ^ (n_trains as u64) << 20 ^ length_km as u64);
    let movers: Vec<(usize, f64, f64, f64, f64)> = (0..n_trains)
        .map(|k| {
            let track = k % 2;
            let x0 = g.range(0.0, length_km);
            let speed_km_s = g.range(0.010, 0.030);
            let omega = 2.0 * std::f64::consts::PI / g.range(60.0, 200.0);
            (track, x0, speed_km_s, omega, g.range(0.0, 6.3))
        })
        .collect();
    (0..steps)
        .map(|step| {
            let t = step as f64;
            movers
                .iter()
                .map(|&(track, x0, v, omega, phi)| {
                    let d = if track == 0 { v * t } else { -v * t };
                    TrainAt {
                        track,
                        x_km: (x0 + d).rem_euclid(length_km),
                        power_w: 0.5e6 + 3.5e6 * (omega * t + phi).sin(),
                    }
                })
                .collect()
        })
        .collect()
}

/// Prepared steps and the solution of each step (the warm start of the next).
struct Scenario {
    length_km: f64,
    ret: Return,
    states: Vec<Vec<TrainAt>>,
    steps: Vec<(Network, Vec<TrainInjection>)>,
    solutions: Vec<PowerFlowSolution>,
    /// Structured analyses over the sequence (steps whose element pattern changed), and
    /// those of them that patched the analysis before.
    analyses: u64,
    patched: u64,
    fallbacks: usize,
    /// Newton steps over the sequence: (with a factorisation, chord steps).
    newton_steps: (u64, u64),
    /// Newton runs over the sequence in which a device changed piece after the first
    /// iteration.
    late_switches: u64,
    /// Structured factor shape of the last step.
    shape: StructuredShape,
}

impl Scenario {
    fn new(length_km: f64, n_trains: usize) -> Self {
        Self::with_return(length_km, n_trains, Return::Rails)
    }

    /// The bench line with the return modelled as `ret` (the same trains and powers).
    fn with_return(length_km: f64, n_trains: usize, ret: Return) -> Self {
        let states = trajectories(length_km, n_trains, STEPS);
        let steps: Vec<_> = states
            .iter()
            .map(|s| build_step(length_km, s, ret))
            .collect();
        Self::from_steps(length_km, ret, states, steps)
    }

    /// The reference study's network (`networks/metro_line_1500v.json`, built by the
    /// simulation's own `SupplySystem`: 10 substations with feeder and return cables,
    /// 18 ties at 9 cross-sections, 103 junctions) with `n_trains` spread over its four main tracks, moving
    /// and drawing as on the bench line (no `*_with_build` variant).
    fn metro(n_trains: usize) -> Self {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("networks/metro_line_1500v.json");
        let net: railflow::model::Network = railflow::input::load_file(&path).expect("network");
        let mut sys = SupplySystem::new(&net, &[]).expect("supply");
        let limits = railflow::supply::train_limits(&Default::default(), sys.nominal_voltage_v);
        let tracks: Vec<(usize, f64, f64)> = ["UP1", "UP2", "DN1", "DN2"]
            .iter()
            .map(|id| {
                let k = net.tracks.iter().position(|t| t.id == *id).expect("track");
                (k, net.tracks[k].start_m, net.tracks[k].end_m)
            })
            .collect();
        let mut g = Rng(0x5EED_3E70 ^ (n_trains as u64) << 20);
        let movers: Vec<(usize, f64, f64, f64, f64)> = (0..n_trains)
            .map(|k| {
                let (_, a, b) = tracks[k % tracks.len()];
                let omega = 2.0 * std::f64::consts::PI / g.range(60.0, 200.0);
                (
                    k % tracks.len(),
                    g.range(a, b),
                    g.range(10.0, 30.0),
                    omega,
                    g.range(0.0, 6.3),
                )
            })
            .collect();
        let mut ws = sys.workspace();
        let steps = (0..STEPS)
            .map(|step| {
                let t = step as f64;
                let trains: Vec<railflow::supply::TrainAt> = movers
                    .iter()
                    .map(|&(i, x0, v, omega, phi)| {
                        let (track, a, b) = tracks[i];
                        railflow::supply::TrainAt {
                            track,
                            chainage_m: a + (x0 - a + v * t).rem_euclid(b - a),
                            requested_power_w: 0.5e6 + 3.5e6 * (omega * t + phi).sin(),
                            limits,
                        }
                    })
                    .collect();
                sys.assemble(&trains, &mut ws).expect("assemble");
                (ws.net.clone(), ws.injections.clone())
            })
            .collect();
        Self::from_steps(24.2, Return::Rails, Vec::new(), steps)
    }

    fn from_steps(
        length_km: f64,
        ret: Return,
        states: Vec<Vec<TrainAt>>,
        steps: Vec<(Network, Vec<TrainInjection>)>,
    ) -> Self {
        let mut solver = PowerFlowSolver::new(SolverParameters::default());
        let mut solutions: Vec<PowerFlowSolution> = Vec::with_capacity(STEPS);
        for (net, trains) in &steps {
            let warm = solutions.last().map(|s| s.node_voltages_v.as_slice());
            solutions.push(solver.solve(net, trains, warm).expect("power flow"));
        }
        Self {
            length_km,
            ret,
            states,
            steps,
            solutions,
            analyses: solver.structured_analyses(),
            patched: solver.structured_patched_analyses(),
            newton_steps: solver.newton_steps(),
            late_switches: solver.late_switch_runs(),
            fallbacks: solver.linear_fallbacks(),
            shape: solver.structured_shape(),
        }
    }

    /// Mean Newton iterations (accepted attempt, all attempts), collapse steps.
    fn stats(&self) -> (f64, f64, usize) {
        let n = self.solutions.len() as f64;
        let it: usize = self.solutions.iter().map(|s| s.iterations).sum();
        let tot: usize = self.solutions.iter().map(|s| s.total_iterations).sum();
        let collapse = self.solutions.iter().filter(|s| s.voltage_collapse).count();
        (it as f64 / n, tot as f64 / n, collapse)
    }
}

/// Times step k (cycling over 1..STEPS) warm-started from the solution of step k - 1;
/// the solver (workspaces, cached analyses) and the output solution are reused as in a
/// simulation (`solve_into`: no allocation per step once the solver is warm).
fn timestep(bencher: Bencher, length_km: f64, n_trains: usize, with_build: bool) {
    timestep_with(
        bencher,
        length_km,
        n_trains,
        with_build,
        LinearSolverKind::default(),
    );
}

fn timestep_with(
    bencher: Bencher,
    length_km: f64,
    n_trains: usize,
    with_build: bool,
    kind: LinearSolverKind,
) {
    time_steps(
        bencher,
        &Scenario::new(length_km, n_trains),
        with_build,
        kind,
    );
}

/// A solver that has made one pass over the steps, as a long simulation's solver has:
/// divan takes one iteration per sample on the long lines, so without it most samples
/// would be the cold solver's first pass (its workspaces and junction-level cache
/// growing), not the steady state.
fn warmed_solver(sc: &Scenario, kind: LinearSolverKind) -> (PowerFlowSolver, PowerFlowSolution) {
    let mut solver = PowerFlowSolver::new(SolverParameters {
        linear_solver: kind,
        ..Default::default()
    });
    let mut out = PowerFlowSolution::default();
    for k in 1..STEPS {
        let warm = Some(sc.solutions[k - 1].node_voltages_v.as_slice());
        let (net, trains) = &sc.steps[k];
        solver
            .solve_into(net, trains, warm, &mut out)
            .expect("power flow");
    }
    (solver, out)
}

fn time_steps(bencher: Bencher, sc: &Scenario, with_build: bool, kind: LinearSolverKind) {
    let (mut solver, mut out) = warmed_solver(sc, kind);
    let mut k = 0;
    bencher.bench_local(|| {
        k = k % (STEPS - 1) + 1;
        let warm = Some(sc.solutions[k - 1].node_voltages_v.as_slice());
        if with_build {
            let (net, trains) = build_step(sc.length_km, &sc.states[k], sc.ret);
            solver
                .solve_into(&net, &trains, warm, &mut out)
                .expect("power flow");
        } else {
            let (net, trains) = &sc.steps[k];
            solver
                .solve_into(net, trains, warm, &mut out)
                .expect("power flow");
        }
        divan::black_box(&out);
    });
}

#[divan::bench]
fn line_20km_40_trains(bencher: Bencher) {
    timestep(bencher, 20.0, 40, false);
}

#[divan::bench]
fn line_20km_40_trains_with_build(bencher: Bencher) {
    timestep(bencher, 20.0, 40, true);
}

#[divan::bench]
fn line_100km_200_trains(bencher: Bencher) {
    timestep(bencher, 100.0, 200, false);
}

/// Scaling with the number of trains on the 20 km line.
/// The reference study's network with 32 trains, about its peak-hour occupancy.
#[divan::bench]
fn metro_line_32_trains(bencher: Bencher) {
    time_steps(
        bencher,
        &Scenario::metro(32),
        false,
        LinearSolverKind::default(),
    );
}

#[divan::bench(args = [20, 100, 400])]
fn scaling_20km(bencher: Bencher, n_trains: usize) {
    timestep(bencher, 20.0, n_trains, false);
}

/// Scaling with the number of trains on the 20 km line with an ideal return
/// ([`Return::Ideal`]: one node per train, swept as chains by the structured LU).
#[divan::bench(args = [20, 40, 100, 400])]
fn scaling_20km_ideal_return(bencher: Bencher, n_trains: usize) {
    time_steps(
        bencher,
        &Scenario::with_return(20.0, n_trains, Return::Ideal),
        false,
        LinearSolverKind::default(),
    );
}

/// Scaling with the line length at 2 trains per km. From about 500 km on, some train
/// changes the element pattern and some device changes piece in every step, so the
/// cost per km stops rising there: 1000 and 2000 km show the asymptote.
#[divan::bench(args = [20, 100, 500, 1000, 2000])]
fn scaling_length_km(bencher: Bencher, length_km: usize) {
    timestep(bencher, length_km as f64, 2 * length_km, false);
}

/// [`scaling_length_km`] with each step's network and trains written just before the
/// solve, outside the timing (a copy of the prepared step), as the simulation's
/// assembly hands them over: in cache. The other benches cycle through 64 prepared
/// steps, and on the long lines those (64 x 0.6 MB at 2000 km) come from beyond the
/// caches at each step, a cost the simulation does not have.
#[divan::bench(args = [20, 100, 500, 1000, 2000])]
fn scaling_length_km_network_in_cache(bencher: Bencher, length_km: usize) {
    let sc = Scenario::new(length_km as f64, 2 * length_km);
    let (mut solver, mut out) = warmed_solver(&sc, LinearSolverKind::default());
    let mut k = 0;
    bencher
        .with_inputs(|| {
            k = k % (STEPS - 1) + 1;
            (k, sc.steps[k].clone())
        })
        .bench_local_refs(|(k, (net, trains))| {
            let warm = Some(sc.solutions[*k - 1].node_voltages_v.as_slice());
            solver
                .solve_into(net, trains, warm, &mut out)
                .expect("power flow");
            divan::black_box(&out);
        });
}

/// The linear solvers on the 40-train, 20 km step.
#[divan::bench(args = ["structured", "faer_sparse", "dense"])]
fn solver_20km_40_trains(bencher: Bencher, solver: &str) {
    let kind = match solver {
        "structured" => LinearSolverKind::Structured,
        "faer_sparse" => LinearSolverKind::Sparse,
        _ => LinearSolverKind::Dense,
    };
    timestep_with(bencher, 20.0, 40, false, kind);
}

fn main() {
    let lines = [
        (20.0, 20),
        (20.0, 40),
        (20.0, 100),
        (20.0, 400),
        (100.0, 200),
        (500.0, 1000),
        (1000.0, 2000),
        (2000.0, 4000),
    ];
    let ideal = [(20.0, 40), (20.0, 400), (100.0, 200)];
    let scenarios = lines
        .iter()
        .map(|&(l, n)| (format!("{l} km, {n} trains"), Scenario::new(l, n)))
        .chain([("metro line, 32 trains".to_string(), Scenario::metro(32))])
        .chain(ideal.iter().map(|&(l, n)| {
            (
                format!("{l} km, {n} trains, ideal return"),
                Scenario::with_return(l, n, Return::Ideal),
            )
        }));
    for (label, sc) in scenarios {
        let (it, tot, collapse) = sc.stats();
        let s = &sc.solutions[STEPS - 1];
        eprintln!(
            "{label}: {} nodes, {:?} LU, mean Newton iterations {it:.2} \
             (all attempts {tot:.2}; per step {:.2} factorisations, {:.2} chord steps), \
             runs with a device switch after the first iteration {}/{STEPS}, collapse steps {collapse}/{STEPS}, \
             pattern analyses {}/{STEPS} ({} patched), pivoting fallbacks {}, ladder unknowns {}, \
             factor entries per unknown {:.2} (max fill degree {})",
            s.node_voltages_v.len(),
            s.linear_solver,
            sc.newton_steps.0 as f64 / STEPS as f64,
            sc.newton_steps.1 as f64 / STEPS as f64,
            sc.late_switches,
            sc.analyses,
            sc.patched,
            sc.fallbacks,
            sc.shape.ladder_unknowns,
            sc.shape.factor_entries as f64 / sc.shape.unknowns as f64,
            sc.shape.max_fill_degree,
        );
    }
    divan::main();
}
