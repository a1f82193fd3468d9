//! Issue 8: "allocate nothing per step in the hot loop". Once a simulation's supply has
//! seen a sequence of timesteps, assembling each step's network
//! (`SupplySystem::assemble`) and solving its power flow (`PowerFlowSolver::solve_into`,
//! warm-started) must not allocate when the steps come again. The benches report
//! allocations (divan's profiler) but cannot fail; this test can. On steps not seen
//! before, the workspaces still grow now and then (32 trains on the reference network,
//! allocations per 200 steps from the start: 624, 100, 20, 18, 22, 1, then 0 but for 2
//! in the next 2,800 steps), which is why the test repeats the steps.
//!
//! The allocations are counted per thread (the test harness runs tests in parallel).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

use railflow::powerflow::{
    Network, PowerFlowSolution, PowerFlowSolver, SolverParameters, SubstationKind,
    TrainElectricalLimits, TrainInjection,
};
use railflow::supply::{SupplySystem, TrainAt};

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting the allocations (and reallocations) of each thread.
struct Counting;

fn count() {
    // `try_with`: a thread's counter is gone while the thread exits.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call to `System` unchanged; the counter is a const-initialised
// thread-local `Cell` without a destructor, whose access does not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// xorshift64* (deterministic trains).
struct Rng(u64);

impl Rng {
    fn range(&mut self, a: f64, b: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        a + (b - a) * u
    }
}

/// A train moving along `track` (index, start and end chainage) at `speed_m_s`,
/// wrapping at the end, drawing `0.5 + 3.5 sin(w t + phi)` MW: from 4 MW of traction
/// to 3 MW of regeneration.
struct Mover {
    track: (usize, f64, f64),
    start_m: f64,
    speed_m_s: f64,
    omega: f64,
    phi: f64,
}

impl Mover {
    fn at(&self, t: f64) -> (f64, f64) {
        let (_, a, b) = self.track;
        let chainage_m = a + (self.start_m - a + self.speed_m_s * t).rem_euclid(b - a);
        (
            chainage_m,
            0.5e6 + 3.5e6 * (self.omega * t + self.phi).sin(),
        )
    }
}

fn movers(tracks: &[(usize, f64, f64)], n: usize, seed: u64) -> Vec<Mover> {
    let mut g = Rng(seed);
    (0..n)
        .map(|k| {
            let track = tracks[k % tracks.len()];
            Mover {
                track,
                start_m: g.range(track.1, track.2),
                speed_m_s: g.range(10.0, 30.0),
                omega: 2.0 * std::f64::consts::PI / g.range(60.0, 200.0),
                phi: g.range(0.0, 6.3),
            }
        })
        .collect()
}

/// Allocations of the second pass over `steps` timesteps of `step(k, solver, prev,
/// next)` (a warm-started solve of step k into `next` from `prev`), after a first pass
/// over the same steps, with the solutions swapped after each step as a simulation does.
fn allocations_of_second_pass(
    steps: usize,
    mut step: impl FnMut(usize, &mut PowerFlowSolver, Option<&[f64]>, &mut PowerFlowSolution),
) -> u64 {
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let (mut prev, mut next) = (PowerFlowSolution::default(), PowerFlowSolution::default());
    let mut first = true;
    let mut before = 0;
    for pass in 0..2 {
        if pass == 1 {
            before = allocations();
        }
        for k in 0..steps {
            let warm = (!first).then_some(prev.node_voltages_v.as_slice());
            step(k, &mut solver, warm, &mut next);
            std::mem::swap(&mut prev, &mut next);
            first = false;
        }
    }
    allocations() - before
}

/// The reference study's network (`networks/metro_line_1500v.json`: feeder and return
/// cables, paralleling posts, 103 junctions) assembled by the simulation's own
/// `SupplySystem`, with 32 trains moving over its four main tracks, so that trains
/// pass substations and each other (the element pattern changes) and regenerate.
#[test]
fn assembling_and_solving_a_seen_step_allocates_nothing_on_the_reference_network() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("networks/metro_line_1500v.json");
    let net: railflow::model::Network = railflow::input::load_file(&file).expect("network");
    let main_tracks = ["UP1", "UP2", "DN1", "DN2"];
    let tracks: Vec<(usize, f64, f64)> = (net.tracks.iter().enumerate())
        .filter(|(_, t)| main_tracks.contains(&t.id.as_str()))
        .map(|(k, t)| (k, t.start_m, t.end_m))
        .collect();
    assert_eq!(
        tracks.len(),
        main_tracks.len(),
        "the main tracks of {file:?}"
    );
    let mut sys = SupplySystem::new(&net, &[]).expect("supply");
    let limits = railflow::supply::train_limits(&Default::default(), sys.nominal_voltage_v);
    let movers = movers(&tracks, 32, 0x5EED_3E70);
    let mut ws = sys.workspace();
    let mut trains: Vec<TrainAt> = Vec::with_capacity(movers.len());
    let allocated = allocations_of_second_pass(64, |k, solver, warm, out| {
        trains.clear();
        trains.extend(movers.iter().map(|m| {
            let (chainage_m, requested_power_w) = m.at(k as f64);
            TrainAt {
                track: m.track.0,
                chainage_m,
                requested_power_w,
                limits,
            }
        }));
        sys.assemble(&trains, &mut ws).expect("assemble");
        solver
            .solve_into(&ws.net, &ws.injections, warm, out)
            .expect("power flow");
    });
    assert_eq!(
        allocated, 0,
        "allocations in 64 warm-started steps seen before"
    );
}

/// A double-track line of 20 km (diode substations every 2.5 km, the bench line of
/// `benches/powerflow.rs`) with 400 trains, each step's network built beforehand: the
/// solver alone, with the element pattern changing at every step.
#[test]
fn solving_a_seen_step_allocates_nothing_with_400_trains() {
    const LENGTH_M: f64 = 20_000.0;
    let ns = 9;
    let movers = movers(&[(0, 0.0, LENGTH_M), (1, 0.0, LENGTH_M)], 400, 0x5EED_0400);
    let steps: Vec<(Network, Vec<TrainInjection>)> = (0..16)
        .map(|k| {
            let mut net = Network::new(2 * ns + 2 * movers.len(), 1);
            for s in 0..ns {
                let kind = SubstationKind::Diode {
                    no_load_v: 1650.0,
                    internal_resistance_ohm: 0.03,
                };
                net.add_substation(format!("SS{s}"), 2 * s, 2 * s + 1, kind);
            }
            let mut injections = Vec::new();
            for track in 0..2 {
                // (chainage, contact node, rail node) of the substations and the trains.
                let mut along: Vec<(f64, usize, usize)> = (0..ns)
                    .map(|s| (s as f64 * 2500.0, 2 * s, 2 * s + 1))
                    .collect();
                for (i, m) in movers
                    .iter()
                    .enumerate()
                    .filter(|(_, m)| m.track.0 == track)
                {
                    let (x, p) = m.at(k as f64);
                    let (c, r) = (2 * ns + 2 * i, 2 * ns + 2 * i + 1);
                    along.push((x, c, r));
                    injections.push(TrainInjection {
                        pos_node: c,
                        neg_node: r,
                        requested_power_w: p,
                        limits: TrainElectricalLimits::for_nominal(1500.0),
                    });
                }
                along.sort_by(|a, b| a.0.total_cmp(&b.0));
                for w in along.windows(2) {
                    let dx_km = ((w[1].0 - w[0].0) / 1000.0).max(1e-3);
                    net.add_branch(w[0].1, w[1].1, 0.1 * dx_km);
                    net.add_branch(w[0].2, w[1].2, 0.015 * dx_km);
                }
            }
            (net, injections)
        })
        .collect();
    let allocated = allocations_of_second_pass(steps.len(), |k, solver, warm, out| {
        let (net, trains) = &steps[k];
        solver
            .solve_into(net, trains, warm, out)
            .expect("power flow");
    });
    assert_eq!(
        allocated, 0,
        "allocations in 16 warm-started steps seen before"
    );
}
