//! Tests of the power-flow solver against closed forms (domain.md section 3) and
//! hand-derived operating points, plus property tests on random meshed networks.

use super::*;
use crate::test_rng::Rng;
use proptest::prelude::*;

const E: f64 = 1650.0;
const RS: f64 = 0.03;
/// Loop resistance per km: contact 0.030 + rail 0.010 ohm/km.
const R_KM: f64 = 0.04;
const R_CONTACT_KM: f64 = 0.03;
const R_RAIL_KM: f64 = 0.01;
const L_KM: f64 = 4.0;

fn diode() -> SubstationKind {
    SubstationKind::Diode {
        no_load_v: E,
        internal_resistance_ohm: RS,
    }
}

fn reversible(pmax: f64) -> SubstationKind {
    SubstationKind::Reversible {
        no_load_v: E,
        internal_resistance_ohm: RS,
        inversion_threshold_v: 1700.0,
        max_inversion_power_w: pmax,
        inversion_efficiency: 0.95,
    }
}

fn params(kind: LinearSolverKind) -> SolverParameters {
    SolverParameters {
        linear_solver: kind,
        ..Default::default()
    }
}

/// Every linear solver: the dense reference, faer's sparse LU and the structured LU.
const BOTH: [LinearSolverKind; 3] = [
    LinearSolverKind::Dense,
    LinearSolverKind::Sparse,
    LinearSolverKind::Structured,
];

/// Single track from substation A (0 km) to B (`L_KM`), trains at positions `xs` (km,
/// strictly inside, increasing). Loop resistance only: node 0 is the return
/// (reference), 1 = A busbar, 2.. = trains, last = B busbar. Returns the network and
/// the trains' positive nodes.
fn line(kind: SubstationKind, xs: &[f64]) -> (Network, Vec<usize>) {
    let n = xs.len() + 3;
    let mut net = Network::new(n, 0);
    let mut prev = (1usize, 0.0f64);
    let mut nodes = Vec::new();
    for (k, &x) in xs.iter().enumerate() {
        let node = 2 + k;
        net.add_branch(prev.0, node, R_KM * (x - prev.1));
        nodes.push(node);
        prev = (node, x);
    }
    net.add_branch(prev.0, n - 1, R_KM * (L_KM - prev.1));
    net.add_substation("A", 1, 0, kind.clone());
    net.add_substation("B", n - 1, 0, kind);
    (net, nodes)
}

/// Same single train geometry with explicit contact line and rail: node 0 = rail at A
/// (reference), 1 = A busbar, 2 = contact at the train, 3 = B busbar, 4 = rail at the
/// train, 5 = rail at B. Returns the network and the train's (pos, neg) nodes.
fn line_with_rail(x: f64) -> (Network, (usize, usize)) {
    let mut net = Network::new(6, 0);
    net.add_branch(1, 2, R_CONTACT_KM * x);
    net.add_branch(2, 3, R_CONTACT_KM * (L_KM - x));
    net.add_branch(0, 4, R_RAIL_KM * x);
    net.add_branch(4, 5, R_RAIL_KM * (L_KM - x));
    net.add_substation("A", 1, 0, diode());
    net.add_substation("B", 3, 5, diode());
    (net, (2, 4))
}

fn train(pos: usize, neg: usize, p: f64, limits: TrainElectricalLimits) -> TrainInjection {
    TrainInjection {
        pos_node: pos,
        neg_node: neg,
        requested_power_w: p,
        limits,
    }
}

fn nominal() -> TrainElectricalLimits {
    TrainElectricalLimits::for_nominal(1500.0)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Independent checks on any accepted solution: KCL at every node recomputed from the
/// reported voltages and device currents (below 1e-6 A), the power balance (1e-6
/// relative), and the reported per-device bookkeeping.
fn check_solution(
    net: &Network,
    trains: &[TrainInjection],
    sol: &PowerFlowSolution,
    p: &SolverParameters,
) {
    let v = &sol.node_voltages_v;
    assert_eq!(v.len(), net.node_count);
    assert_eq!(v[net.reference_node], 0.0);
    let mut f = vec![0.0; net.node_count];
    for (i, &vi) in v.iter().enumerate() {
        if i != net.reference_node {
            f[i] += p.leakage_conductance_s * vi;
            f[net.reference_node] -= p.leakage_conductance_s * vi;
        }
    }
    for b in &net.branches {
        let c = (v[b.from] - v[b.to]) / b.resistance_ohm;
        f[b.from] += c;
        f[b.to] -= c;
    }
    for (s, r) in net.substations.iter().zip(&sol.substations) {
        assert!(rel(r.voltage_v, v[s.pos_node] - v[s.neg_node]) < 1e-12 || r.voltage_v == 0.0);
        f[s.pos_node] -= r.current_a;
        f[s.neg_node] += r.current_a;
        // Characteristic, checked from the numbers (not the code's piece selection).
        let (e, rs) = (s.kind.no_load_v(), s.kind.internal_resistance_ohm());
        if r.current_a > 1e-9 || matches!(s.kind, SubstationKind::Bidirectional { .. }) {
            assert!(
                (e - r.voltage_v - r.current_a * rs).abs() < 1e-6,
                "rectifier law"
            );
        } else if let SubstationKind::Diode { .. } = s.kind {
            assert!(
                r.current_a.abs() < 1e-9 && r.voltage_v >= e - 1e-6,
                "diode blocked law"
            );
        }
    }
    for (t, r) in trains.iter().zip(&sol.trains) {
        f[t.pos_node] += r.current_a;
        f[t.neg_node] -= r.current_a;
        assert!(
            (r.delivered_power_w - r.voltage_v * r.current_a).abs()
                <= 1e-9 * (1.0 + r.delivered_power_w.abs())
        );
        assert!(r.curtailed_power_w >= 0.0 && r.unserved_power_w >= 0.0);
        if t.requested_power_w > 0.0 {
            // Requested = delivered + unserved.
            assert!(
                (r.delivered_power_w + r.unserved_power_w - t.requested_power_w).abs()
                    < 1e-6 * t.requested_power_w.max(1.0)
            );
            assert!(r.current_a <= t.limits.max_traction_current_a * (1.0 + 1e-12));
            if r.voltage_v <= t.limits.traction_zero_v {
                assert_eq!(r.current_a, 0.0, "cut-off below traction_zero_v");
            }
        } else if t.requested_power_w < 0.0 {
            // Requested regen = fed in + burned.
            assert!(
                (-r.delivered_power_w + r.curtailed_power_w + t.requested_power_w).abs()
                    < 1e-6 * (-t.requested_power_w)
            );
            if r.voltage_v >= t.limits.regen_curtail_end_v {
                assert_eq!(r.current_a, 0.0);
            }
        }
    }
    assert_eq!(sol.converters.len(), net.converters.len());
    let mut conv_loss = 0.0;
    for (c, r) in net.converters.iter().zip(&sol.converters) {
        let (uo, ui) = (
            v[c.output_pos_node] - v[c.output_neg_node],
            v[c.input_pos_node] - v[c.input_neg_node],
        );
        assert_eq!((r.output_voltage_v, r.input_voltage_v), (uo, ui));
        f[c.output_pos_node] -= r.output_current_a;
        f[c.output_neg_node] += r.output_current_a;
        f[c.input_pos_node] += r.input_current_a;
        f[c.input_neg_node] -= r.input_current_a;
        let po = r.output_power_w;
        assert!((po - uo * r.output_current_a).abs() <= 1e-9 * (1.0 + po.abs()));
        assert!(
            (r.input_power_w - ui * r.input_current_a).abs()
                <= 1e-9 * (1.0 + r.input_power_w.abs())
        );
        // Efficiency law in both directions, power limit, droop law off the limit.
        let pin = if po >= 0.0 {
            po / c.efficiency
        } else {
            po * c.efficiency
        };
        assert!((r.input_power_w - pin).abs() <= 1e-9 * (1.0 + pin.abs()));
        assert!(r.loss_w >= 0.0 && (r.loss_w - (r.input_power_w - po)).abs() < 1e-6);
        assert!(po.abs() <= c.max_power_w * (1.0 + 1e-12));
        if r.state == ConverterState::AtLimit {
            assert!((po.abs() - c.max_power_w).abs() <= 1e-9 * c.max_power_w);
        } else {
            assert!(
                (uo - (c.set_point_v - c.droop_ohm * r.output_current_a)).abs() < 1e-6,
                "droop law"
            );
        }
        conv_loss += r.loss_w;
    }
    assert!((conv_loss - sol.converter_loss_w).abs() <= 1e-9 * (1.0 + conv_loss));
    let max_f = f.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    assert!(max_f < 1e-6, "KCL residual {max_f} A");
    assert!(sol.max_kcl_residual_a < 1e-6);
    assert!(sol.balance.relative_error < 1e-6, "{:?}", sol.balance);
    // The balance restated from the totals.
    let supply = sol.rectifier_source_power_w + sol.regen_delivered_w;
    let demand = sol.traction_consumed_w
        + sol.conductor_loss_w
        + sol.substation_internal_loss_w
        + sol.inversion_loss_w
        + sol.returned_power_w
        + sol.leakage_loss_w
        + sol.converter_loss_w;
    let gross = supply.max(demand) + sol.curtailed_power_w;
    // Residual power from the KCL residuals recomputed here (Tellegen: demand - supply
    // = sum V_i f_i); it is small: |f| < 1e-6 A at every node.
    let res: f64 = v.iter().zip(&f).map(|(vi, fi)| vi * fi).sum();
    let vsum: f64 = v.iter().map(|x| x.abs()).sum();
    assert!(res.abs() <= 1e-6 * vsum);
    assert!(
        (supply - demand + res).abs() < 1e-6 * gross.max(1.0),
        "balance {supply} vs {demand}, residual {res}"
    );
}

/// One train at x between two equal substations (domain.md section 3):
/// R1 = 0.03 + 0.04*1.5 = 0.09, R2 = 0.03 + 0.04*2.5 = 0.13, Rth = 0.0117/0.22 =
/// 0.0531818 ohm; P = 3 MW: V = (1650 + sqrt(1650^2 - 4*0.0531818*3e6))/2 =
/// (1650 + 1443.717)/2 = 1546.86 V; I1 = (1650 - V)/R1 = 1146.0 A, I2 = 793.4 A,
/// sum = P/V = 1939.4 A.
#[test]
fn single_train_matches_closed_form() {
    let x = 1.5;
    let p = 3e6;
    let (r1, r2) = (RS + R_KM * x, RS + R_KM * (L_KM - x));
    let rth = r1 * r2 / (r1 + r2);
    let v = (E + (E * E - 4.0 * rth * p).sqrt()) / 2.0;
    assert!((v - 1546.86).abs() < 0.01, "hand value {v}");
    for kind in BOTH {
        let pr = params(kind);
        // Loop-resistance model.
        let (net, nodes) = line(diode(), &[x]);
        let trains = [train(nodes[0], 0, p, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert!(rel(sol.trains[0].voltage_v, v) < 1e-6);
        assert!(rel(sol.substations[0].current_a, (E - v) / r1) < 1e-6);
        assert!(rel(sol.substations[1].current_a, (E - v) / r2) < 1e-6);
        assert!(rel(sol.trains[0].delivered_power_w, p) < 1e-9);
        assert_eq!(sol.trains[0].state, TrainState::Motoring);
        assert_eq!(sol.substations[0].state, SubstationState::Conducting);
        assert!(!sol.voltage_collapse && sol.served_fraction == 1.0);
        assert_eq!(sol.linear_solver, kind);
        // Conductor loss = I1^2 r x + I2^2 r (L - x); internal = (I1^2 + I2^2) Rs.
        let (i1, i2) = ((E - v) / r1, (E - v) / r2);
        assert!(
            rel(
                sol.conductor_loss_w,
                i1 * i1 * R_KM * x + i2 * i2 * R_KM * (L_KM - x)
            ) < 1e-6
        );
        assert!(rel(sol.substation_internal_loss_w, (i1 * i1 + i2 * i2) * RS) < 1e-6);

        // Explicit rail with its own nodes: the same loop, so the same answer.
        let (net2, (pos, neg)) = line_with_rail(x);
        let trains2 = [train(pos, neg, p, nominal())];
        let sol2 = solve(&net2, &trains2, &pr, None).unwrap();
        check_solution(&net2, &trains2, &sol2, &pr);
        assert!(rel(sol2.trains[0].voltage_v, v) < 1e-6);
        assert!(rel(sol2.substations[1].current_a, (E - v) / r2) < 1e-6);

        // Warm start from the solution converges at once to the same point.
        let mut solver = PowerFlowSolver::new(pr.clone());
        let sol3 = solver
            .solve(&net, &trains, Some(&sol.node_voltages_v))
            .unwrap();
        assert!(sol3.iterations <= 2, "{}", sol3.iterations);
        assert!(rel(sol3.trains[0].voltage_v, v) < 1e-9);
    }
}

/// Collapse threshold P = E^2 / (4 Rth) = 2722500 / 0.2127273 = 12.798 MW for a pure
/// constant-power train. 0.99 Pc solves at V = (E + E sqrt(0.01)) / 2 = 0.55 E =
/// 907.5 V; 1.01 Pc has no solution: the largest feasible fraction is 1/1.01 = 0.990099.
#[test]
fn collapse_threshold_detected() {
    let x = 1.5;
    let (r1, r2) = (RS + R_KM * x, RS + R_KM * (L_KM - x));
    let rth = r1 * r2 / (r1 + r2);
    let pc = E * E / (4.0 * rth);
    assert!((pc - 12.798e6).abs() < 1e3);
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(diode(), &[x]);
        let cp = TrainElectricalLimits::constant_power();

        let below = [train(nodes[0], 0, 0.99 * pc, cp)];
        let sol = solve(&net, &below, &pr, None).unwrap();
        check_solution(&net, &below, &sol, &pr);
        assert!(!sol.voltage_collapse);
        let v = (E + (E * E - 4.0 * rth * 0.99 * pc).sqrt()) / 2.0;
        assert!((v - 907.5).abs() < 1e-6);
        assert!(rel(sol.trains[0].voltage_v, v) < 1e-6);
        assert!(sol.unserved_power_w < 1e-6);

        let above = [train(nodes[0], 0, 1.01 * pc, cp)];
        let sol = solve(&net, &above, &pr, None).unwrap();
        check_solution(&net, &above, &sol, &pr);
        assert!(sol.voltage_collapse);
        let f = sol.served_fraction;
        assert!(f > 0.97 && f <= 1.0 / 1.01, "served fraction {f}");
        // The train takes exactly f * P at the high-voltage root of that load.
        let pf = f * 1.01 * pc;
        assert!(rel(sol.trains[0].delivered_power_w, pf) < 1e-9);
        assert!(rel(sol.unserved_power_w, 1.01 * pc - pf) < 1e-6);
        let vf = (E + (E * E - 4.0 * rth * pf).sqrt()) / 2.0;
        assert!(rel(sol.trains[0].voltage_v, vf) < 1e-6);
    }
}

/// Traction current limit: 4 MW limited to 2000 A. The network is E behind Rth, so
/// u = 1650 - 0.0531818 * 2000 = 1543.64 V (P/u = 2591 A > 2000 A: limited),
/// delivered = 3.0873 MW, unserved = 0.9127 MW.
#[test]
fn current_limit() {
    let x = 1.5;
    let (r1, r2) = (RS + R_KM * x, RS + R_KM * (L_KM - x));
    let rth = r1 * r2 / (r1 + r2);
    let (net, nodes) = line(diode(), &[x]);
    let trains = [train(
        nodes[0],
        0,
        4e6,
        nominal().with_max_traction_current_a(2000.0),
    )];
    let pr = SolverParameters::default();
    let sol = solve(&net, &trains, &pr, None).unwrap();
    check_solution(&net, &trains, &sol, &pr);
    let u = E - rth * 2000.0;
    assert!((u - 1543.64).abs() < 0.01);
    assert_eq!(sol.trains[0].state, TrainState::CurrentLimited);
    assert!(rel(sol.trains[0].voltage_v, u) < 1e-6);
    assert!(rel(sol.trains[0].unserved_power_w, 4e6 - 2000.0 * u) < 1e-6);
}

/// Undervoltage derating (EN 50163 Umin1 = 1000 V, full at 1250 V): 20 MW > Pc, so the
/// train settles in the derating band: I = k (1 - 1000/u), k = 20e6 / 250 = 80000, and
/// u = E - Rth I gives u^2 + (Rth k - E) u - Rth k 1000 = 0, i.e.
/// u^2 + 2604.5 u - 4.2545e6 = 0, u = 1137.1 V.
#[test]
fn undervoltage_derating() {
    let x = 1.5;
    let (r1, r2) = (RS + R_KM * x, RS + R_KM * (L_KM - x));
    let rth = r1 * r2 / (r1 + r2);
    let k = 20e6 / 250.0;
    let b = rth * k - E;
    let u = (-b + (b * b + 4.0 * rth * k * 1000.0).sqrt()) / 2.0;
    assert!((u - 1137.1).abs() < 0.1, "{u}");
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(diode(), &[x]);
        let trains = [train(nodes[0], 0, 20e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert!(!sol.voltage_collapse);
        assert_eq!(sol.trains[0].state, TrainState::Derated);
        assert!(rel(sol.trains[0].voltage_v, u) < 1e-6);
        let delivered = u * k * (1.0 - 1000.0 / u);
        assert!(rel(sol.trains[0].unserved_power_w, 20e6 - delivered) < 1e-6);
    }
}

/// Motoring 3 MW at 1.0 km and regenerating 1 MW at 1.5 km, diode substations: the
/// regenerated power all goes to the motoring train (nothing curtailed), and the
/// substations supply only the rest: 3 - 1 MW plus losses.
#[test]
fn regen_feeds_motoring_train_first() {
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(diode(), &[1.0, 1.5]);
        let trains = [
            train(nodes[0], 0, 3e6, nominal()),
            train(nodes[1], 0, -1e6, nominal()),
        ];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert_eq!(sol.trains[1].state, TrainState::Regenerating);
        assert_eq!(sol.curtailed_power_w, 0.0);
        assert!(rel(sol.regen_delivered_w, 1e6) < 1e-9);
        let losses = sol.conductor_loss_w + sol.substation_internal_loss_w;
        assert!(rel(sol.rectifier_source_power_w, 2e6 + losses) < 1e-6);
        assert!(losses < 0.1e6);
    }
}

/// Regenerating 2 MW at 1.5 km, motoring 0.5 MW at 2.0 km, diode substations. Both
/// substations block; the only path is 0.5 km of loop, R = 0.02 ohm, and the regen
/// train curtails. With motoring voltage ua, I = 0.5e6 / ua, ub = ua + I R and the
/// curtailment law Pr (1950 - ub) / 150 = ub I; solved here by bisection on ua
/// (ua = 1892 V approximately), burned power = 2 MW - 0.5 MW - I^2 R.
#[test]
fn diode_substations_block_and_regen_is_burned() {
    let (pr_w, pm_w, r) = (2e6, 0.5e6, R_KM * 0.5);
    let h = |ua: f64| {
        let i = pm_w / ua;
        let ub = ua + i * r;
        (pr_w * (1950.0 - ub) / 150.0 - ub * i, i, ub)
    };
    let (mut lo, mut hi) = (1700.0, 1950.0);
    assert!(h(lo).0 > 0.0 && h(hi).0 < 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if h(mid).0 > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (_, i, ub) = h(lo);
    let ua = lo;
    assert!(ua > E, "substations must block");
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(diode(), &[1.5, 2.0]);
        let trains = [
            train(nodes[0], 0, -pr_w, nominal()),
            train(nodes[1], 0, pm_w, nominal()),
        ];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert!(
            sol.substations
                .iter()
                .all(|s| s.state == SubstationState::Blocked)
        );
        assert_eq!(sol.trains[0].state, TrainState::Curtailed);
        assert!(rel(sol.trains[1].voltage_v, ua) < 1e-6);
        assert!(rel(sol.trains[0].voltage_v, ub) < 1e-6);
        assert!(rel(sol.curtailed_power_w, pr_w - pm_w - i * i * r) < 1e-5);
        assert_eq!(sol.returned_power_w, 0.0);
    }
}

/// The same 2 MW regenerating train alone at the midpoint of two reversible
/// substations (threshold 1700 V, efficiency 0.95, no binding limit). By symmetry the
/// train sees 1700 V behind R = (Rs + r L/2)/2 = (0.03 + 0.08)/2 = 0.055 ohm:
/// R I^2 + 1700 I - 2e6 = 0, I = 1134.8 A, u = 1700 + 0.055 I = 1762.4 V (< 1800 V:
/// no curtailment); each substation takes I/2, returned AC = 0.95 * 1700 * I.
#[test]
fn reversible_substations_return_regen() {
    let r = (RS + R_KM * L_KM / 2.0) / 2.0;
    let i = (-1700.0 + (1700.0f64.powi(2) + 4.0 * r * 2e6).sqrt()) / (2.0 * r);
    let u = 1700.0 + r * i;
    assert!(
        (i - 1134.8).abs() < 0.1 && (u - 1762.4).abs() < 0.1,
        "{i} {u}"
    );
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(reversible(5e6), &[2.0]);
        let trains = [train(nodes[0], 0, -2e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert_eq!(sol.trains[0].state, TrainState::Regenerating);
        assert!(rel(sol.trains[0].voltage_v, u) < 1e-6);
        for s in &sol.substations {
            assert_eq!(s.state, SubstationState::Inverting);
            assert!(rel(-s.current_a, i / 2.0) < 1e-6);
        }
        assert_eq!(sol.curtailed_power_w, 0.0);
        assert!(rel(sol.returned_power_w, 0.95 * 1700.0 * i) < 1e-6);
        assert!(rel(sol.inversion_loss_w, 0.05 * 1700.0 * i) < 1e-6);

        // With a motoring train nearby (the blocked-diode case above) nothing is burned:
        // the surplus goes back to the supply.
        let (net, nodes) = line(reversible(5e6), &[1.5, 2.0]);
        let trains = [
            train(nodes[0], 0, -2e6, nominal()),
            train(nodes[1], 0, 0.5e6, nominal()),
        ];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert_eq!(sol.curtailed_power_w, 0.0);
        assert!(sol.returned_power_w > 1.2e6);
        assert!(
            sol.substations
                .iter()
                .all(|s| s.state == SubstationState::Inverting)
        );
    }
}

/// Inverter power limit 0.3 MW each: both substations return exactly 0.3 MW (AtLimit)
/// and the train burns the rest: 2 MW = fed (2 * 0.3/0.95 MW + Rs and line losses) +
/// curtailed.
#[test]
fn inverter_power_limit_curtails_the_rest() {
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(reversible(0.3e6), &[2.0]);
        let trains = [train(nodes[0], 0, -2e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        for s in &sol.substations {
            assert_eq!(s.state, SubstationState::AtLimit);
            assert!(rel(s.returned_power_w, 0.3e6) < 1e-9);
        }
        assert_eq!(sol.trains[0].state, TrainState::Curtailed);
        let fed = 2.0 * 0.3e6 / 0.95 + sol.substation_internal_loss_w + sol.conductor_loss_w;
        assert!(rel(sol.curtailed_power_w, 2e6 - fed) < 1e-6);
    }
}

/// Only regenerating trains and diode substations: the positive network floats (held
/// only by the leakage conductance), the trains curtail to nearly zero and report the
/// power as burned. Without any substation at all the same holds.
#[test]
fn floating_network_stays_regular() {
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = line(diode(), &[1.0, 3.0]);
        let trains = [
            train(nodes[0], 0, -1.5e6, nominal()),
            train(nodes[1], 0, -2e6, nominal()),
        ];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert!(
            sol.substations
                .iter()
                .all(|s| s.state == SubstationState::Blocked)
        );
        // Fed-in power only covers the leakage (5 nodes * 1e-8 S * 1950^2 V^2 = 0.19 W).
        assert!(sol.regen_delivered_w < 1.0, "{}", sol.regen_delivered_w);
        assert!((sol.curtailed_power_w - 3.5e6).abs() < 1.0);
        for t in &sol.trains {
            assert!(
                t.voltage_v > 1949.0 && t.voltage_v <= 1950.0,
                "{}",
                t.voltage_v
            );
        }

        let mut net = Network::new(3, 0);
        net.add_branch(1, 2, 0.05);
        let trains = [train(1, 0, -1e6, nominal()), train(2, 0, 0.2e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        // The regen train feeds the motoring one; the rest is burned.
        assert_eq!(sol.trains[1].state, TrainState::Motoring);
        assert!(
            rel(
                sol.curtailed_power_w,
                0.8e6 - sol.conductor_loss_w - sol.leakage_loss_w
            ) < 1e-6
        );
    }
}

#[test]
fn input_errors() {
    let (net, _) = line(diode(), &[1.0]);
    let bad = [train(9, 0, 1e6, nominal())];
    assert!(matches!(
        solve(&net, &bad, &SolverParameters::default(), None),
        Err(PowerFlowError::BadNodeIndex { node: 9, .. })
    ));
    let ok = [train(2, 0, 1e6, nominal())];
    assert!(matches!(
        solve(&net, &ok, &SolverParameters::default(), Some(&[0.0; 2])),
        Err(PowerFlowError::WarmStartLength {
            expected: 4,
            got: 2
        })
    ));
    let mut net2 = net.clone();
    net2.branches[0].resistance_ohm = 0.0;
    assert!(matches!(
        solve(&net2, &ok, &SolverParameters::default(), None),
        Err(PowerFlowError::InvalidParameter { .. })
    ));
}

/// `Network::validate`'s fast branch test (one branch-free fold, run every step) accepts
/// and rejects exactly what the element-by-element checks do, at the edges of the range.
#[test]
fn branch_checks_reject_exactly_the_bad_resistances_and_nodes() {
    let (net, _) = line(diode(), &[1.0]);
    let ok = [train(2, 0, 1e6, nominal())];
    let with_r = |r: f64| {
        let mut n = net.clone();
        n.branches[1].resistance_ohm = r;
        n.validate(&ok)
    };
    for r in [5e-324, f64::MIN_POSITIVE, 1e-3, 1.0, f64::MAX] {
        assert!(with_r(r).is_ok(), "R = {r:e}");
    }
    for r in [
        0.0,
        -0.0,
        -1.0,
        -5e-324,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
    ] {
        assert!(
            matches!(with_r(r), Err(PowerFlowError::InvalidParameter { ref what, .. }) if what == "branch 1"),
            "R = {r:e}"
        );
    }
    let n = net.node_count;
    let mut last = net.clone();
    last.branches[1].to = n - 1;
    assert!(last.validate(&ok).is_ok());
    let mut past = net.clone();
    past.branches[1].from = n;
    assert!(matches!(
        past.validate(&ok),
        Err(PowerFlowError::BadNodeIndex { node, .. }) if node == n
    ));
}

/// `Network::validate` checks a train's limits only when they differ from the last
/// train's: a bad train is still named wherever it stands, also when its limits differ
/// from the good train before it in one field only (each of the five).
#[test]
fn train_checks_reject_bad_limits_after_good_trains_with_the_same_or_other_limits() {
    let (net, _) = line(diode(), &[1.0]);
    let good = nominal();
    let other = good.with_max_traction_current_a(2500.0);
    let no_derating = TrainElectricalLimits {
        traction_full_v: 0.0,
        traction_zero_v: 0.0,
        ..good
    };
    let bads = [
        TrainElectricalLimits {
            traction_full_v: good.traction_zero_v,
            ..good
        },
        TrainElectricalLimits {
            traction_zero_v: good.traction_full_v,
            ..good
        },
        TrainElectricalLimits {
            max_traction_current_a: 0.0,
            ..good
        },
        TrainElectricalLimits {
            regen_curtail_start_v: f64::NAN,
            ..good
        },
        TrainElectricalLimits {
            regen_curtail_end_v: good.regen_curtail_start_v,
            ..good
        },
    ];
    let mixed = [good, good, other, no_derating, other, good];
    let trains: Vec<_> = mixed.iter().map(|&l| train(2, 0, 1e6, l)).collect();
    assert!(net.validate(&trains).is_ok());
    for bad in bads {
        for at in 0..=mixed.len() {
            let mut trains = trains.clone();
            trains.insert(at, train(2, 0, 1e6, bad));
            assert!(
                matches!(net.validate(&trains),
                    Err(PowerFlowError::InvalidParameter { ref what, .. }) if *what == format!("train {at}")),
                "{bad:?} at {at}"
            );
        }
    }
}

/// Random meshed network: node 0 = reference, rail nodes 1..=nr (a tree to the
/// reference), positive nodes above (a tree plus extra mesh branches), 1-3 substations
/// (diode or reversible), 0-7 trains between -3 and +4 MW; in 30 % of the cases an
/// MVDC grid with converters.
fn random_case(seed: u64) -> (Network, Vec<TrainInjection>) {
    random_case_with(seed, 8, 1.0, 0.0)
}

/// `max_trains` trains, powers scaled by `load`, a fraction `cp` of the motoring
/// trains pure constant-power (no derating, so collapse is possible).
fn random_case_with(
    seed: u64,
    max_trains: usize,
    load: f64,
    cp: f64,
) -> (Network, Vec<TrainInjection>) {
    let mut g = Rng(seed | 1);
    let nr = 1 + g.below(4);
    let np = 2 + g.below(14);
    let mut net = Network::new(1 + nr + np, 0);
    for k in 1..=nr {
        let to = g.below(k);
        net.add_branch(k, to, g.range(0.001, 0.05));
    }
    let p0 = 1 + nr;
    for k in 1..np {
        let to = p0 + g.below(k);
        net.add_branch(p0 + k, to, g.range(0.005, 0.2));
    }
    for _ in 0..g.below(np / 2 + 1) {
        let (a, b) = (p0 + g.below(np), p0 + g.below(np));
        if a != b {
            net.add_branch(a, b, g.range(0.005, 0.2));
        }
    }
    let rail = |g: &mut Rng| g.below(nr + 1);
    for s in 0..1 + g.below(3) {
        let e = g.range(1600.0, 1700.0);
        let rs = g.range(0.01, 0.05);
        let kind = if g.unit() < 0.5 {
            SubstationKind::Diode {
                no_load_v: e,
                internal_resistance_ohm: rs,
            }
        } else {
            SubstationKind::Reversible {
                no_load_v: e,
                internal_resistance_ohm: rs,
                inversion_threshold_v: e + g.range(0.0, 100.0),
                max_inversion_power_w: g.range(0.5e6, 5e6),
                inversion_efficiency: g.range(0.85, 0.98),
            }
        };
        let pos = p0 + g.below(np);
        let neg = rail(&mut g);
        net.add_substation(format!("S{s}"), pos, neg, kind);
    }
    let mut trains = Vec::new();
    for _ in 0..g.below(max_trains) {
        let mut limits = nominal();
        if g.unit() < 0.3 {
            limits = limits.with_max_traction_current_a(g.range(2000.0, 4000.0));
        }
        let p = if g.unit() < 0.1 {
            0.0
        } else {
            load * g.range(-3e6, 4e6)
        };
        if p > 0.0 && g.unit() < cp {
            limits.traction_full_v = 0.0;
            limits.traction_zero_v = 0.0;
        }
        trains.push(train(p0 + g.below(np), rail(&mut g), p, limits));
    }
    // Sometimes an MVDC grid (appended nodes, a cable tree, 1-2 stations with the
    // reference as return) feeding 1-2 converters onto random positive nodes.
    if g.unit() < 0.3 {
        let nm = 1 + g.below(3);
        let m0 = net.node_count;
        for k in 0..nm {
            net.add_node();
            if k > 0 {
                let to = m0 + g.below(k);
                net.add_cable(m0 + k, to, g.range(1.0, 20.0), g.range(0.05, 0.15));
            }
        }
        for s in 0..1 + g.below(2) {
            let (e, r) = (g.range(10e3, 20e3), g.range(0.2, 1.0));
            net.add_mvdc_station(format!("M{s}"), m0 + g.below(nm), 0, e, r);
        }
        for c in 0..1 + g.below(2) {
            let conv = Converter {
                id: format!("C{c}"),
                input_pos_node: m0 + g.below(nm),
                input_neg_node: 0,
                output_pos_node: p0 + g.below(np),
                output_neg_node: rail(&mut g),
                set_point_v: g.range(1600.0, 1700.0),
                droop_ohm: g.range(0.01, 0.05),
                max_power_w: g.range(1e6, 5e6),
                efficiency: g.range(0.9, 0.99),
            };
            net.add_converter(conv);
        }
    }
    (net, trains)
}

/// A random case of up to 12 trains, 80 % of them regenerating.
fn regen_heavy_case(seed: u64) -> (Network, Vec<TrainInjection>) {
    let (net, mut trains) = random_case_with(seed, 12, 1.0, 0.0);
    let mut g = Rng(seed ^ 0x9E37_79B9_7F4A_7C15);
    for t in &mut trains {
        if g.unit() < 0.8 {
            t.requested_power_w = -t.requested_power_w.abs();
        }
    }
    (net, trains)
}

/// Solves `net` with the dense reference and every other linear solver; checks every
/// solution and that they agree (voltages to 1e-6 relative without collapse, served
/// fraction to 1e-3 with), and that a warm start from the solution is accepted at once.
fn all_solvers_agree(
    net: &Network,
    trains: &[TrainInjection],
) -> Result<PowerFlowSolution, TestCaseError> {
    let pd = params(LinearSolverKind::Dense);
    let sd = solve(net, trains, &pd, None).unwrap();
    check_solution(net, trains, &sd, &pd);
    for kind in [LinearSolverKind::Sparse, LinearSolverKind::Structured] {
        let ps = params(kind);
        let ss = solve(net, trains, &ps, None).unwrap();
        check_solution(net, trains, &ss, &ps);
        prop_assert_eq!(sd.voltage_collapse, ss.voltage_collapse, "{:?}", kind);
        prop_assert!((sd.served_fraction - ss.served_fraction).abs() <= 1e-3);
        if !sd.voltage_collapse {
            for (a, b) in sd.node_voltages_v.iter().zip(&ss.node_voltages_v) {
                prop_assert!(
                    (a - b).abs() <= 1e-6 * a.abs().max(1.0),
                    "{:?}: {} vs {}",
                    kind,
                    a,
                    b
                );
            }
        }
        // A warm start from the solution is accepted at once, at the same point.
        let sw = PowerFlowSolver::new(ps.clone())
            .solve(net, trains, Some(&ss.node_voltages_v))
            .unwrap();
        prop_assert!(sw.iterations <= 3);
        for (a, b) in sw.node_voltages_v.iter().zip(&ss.node_voltages_v) {
            prop_assert!(
                (a - b).abs() <= 1e-6 * a.abs().max(1.0),
                "{:?} warm {} vs {} ({:?} {:?})",
                kind,
                a,
                b,
                sw.voltage_collapse,
                ss.voltage_collapse
            );
        }
    }
    Ok(sd)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Every accepted solution satisfies KCL (< 1e-6 A at every node) and the power
    /// balance, and the sparse and structured paths agree with the dense reference.
    #[test]
    fn random_networks_kcl_and_sparse_matches_dense(seed in any::<u64>()) {
        let (net, trains) = random_case(seed);
        all_solvers_agree(&net, &trains)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Regeneration-heavy random networks (four in five trains braking, MVDC grids in
    /// a third of the cases): blocked diodes, curtailment, inverters and converters at
    /// their limits; every solver agrees with the dense reference.
    #[test]
    fn regen_heavy_random_networks_match_dense(seed in any::<u64>()) {
        let (net, trains) = regen_heavy_case(seed);
        all_solvers_agree(&net, &trains)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// Heavy load (up to 20 trains at 1.5 times the power, a third of them pure
    /// constant-power): every case gives an accepted solution (possibly a collapse with
    /// a served fraction) that satisfies KCL and the balance on every linear path.
    #[test]
    fn heavy_random_networks_always_answer(seed in any::<u64>()) {
        let (net, trains) = random_case_with(seed, 20, 1.5, 0.33);
        let pd = params(LinearSolverKind::Dense);
        let sd = solve(&net, &trains, &pd, None).unwrap();
        check_solution(&net, &trains, &sd, &pd);
        for kind in [LinearSolverKind::Sparse, LinearSolverKind::Structured] {
            let ps = params(kind);
            let ss = solve(&net, &trains, &ps, None).unwrap();
            check_solution(&net, &trains, &ss, &ps);
            prop_assert!((sd.served_fraction - ss.served_fraction).abs() <= 1e-3);
        }
        if sd.voltage_collapse {
            prop_assert!(sd.served_fraction < 1.0 && sd.unserved_power_w > 0.0);
        }
    }
}

/// One solver reused over a sequence of steps (cached sparse symbolic factorisation,
/// warm starts, and a topology change in between) gives the same answers as fresh
/// dense solves.
#[test]
fn reused_solver_matches_fresh_dense_solves() {
    for kind in [LinearSolverKind::Sparse, LinearSolverKind::Structured] {
        reused_solver_matches_fresh_dense_solves_with(kind);
    }
}

fn reused_solver_matches_fresh_dense_solves_with(kind: LinearSolverKind) {
    let mut solver = PowerFlowSolver::new(params(kind));
    let pd = params(LinearSolverKind::Dense);
    let mut warm: Option<Vec<f64>> = None;
    for step in 0..12 {
        // Topology alternates every 4 steps: 2 trains, then 3 trains.
        let xs: &[f64] = if (step / 4) % 2 == 0 {
            &[1.0, 2.5]
        } else {
            &[0.5, 2.0, 3.5]
        };
        let (net, nodes) = line(reversible(2e6), xs);
        let trains: Vec<_> = nodes
            .iter()
            .enumerate()
            .map(|(k, &n)| {
                let p = 3e6 * ((step as f64) * 0.7 + k as f64).sin();
                train(n, 0, p, nominal())
            })
            .collect();
        let w = warm.as_deref().filter(|w| w.len() == net.node_count);
        let s = solver.solve(&net, &trains, w).unwrap();
        let d = solve(&net, &trains, &pd, None).unwrap();
        check_solution(&net, &trains, &s, solver.params());
        for (a, b) in s.node_voltages_v.iter().zip(&d.node_voltages_v) {
            assert!(
                (a - b).abs() <= 1e-6 * a.abs().max(1.0),
                "step {step}: {a} vs {b}"
            );
        }
        warm = Some(s.node_voltages_v.clone());
    }
}

// --- MVDC grid and DC/DC converters ---------------------------------------------

/// MVDC station: 20 kV no load behind 0.5 ohm; a 10 km cable of 0.1 ohm/km to the
/// converters' MVDC bus (R = 0.5 + 1.0 = 1.5 ohm in total).
const EM: f64 = 20e3;
const RM: f64 = 0.5;
const R_MVDC: f64 = RM + 10.0 * 0.1;
/// Converters: set point 1700 V, droop 0.02 ohm, efficiency 0.96; each feeds its own
/// section, a train 2 km away over a loop resistance of 0.04 ohm/km (0.08 ohm).
const VSET: f64 = 1700.0;
const RD: f64 = 0.02;
const ETA: f64 = 0.96;
const RL: f64 = 0.08;

/// Node 0 = reference (MVDC and traction returns), 1 = MVDC station bus, 2 = MVDC bus
/// of the converters; section k: converter output node 3 + 2k, train node 4 + 2k. The
/// sections are connected only through the MVDC grid. Returns the train nodes.
fn mvdc_sections(sections: usize, max_power_w: f64) -> (Network, Vec<usize>) {
    let mut net = Network::new(3, 0);
    net.add_mvdc_station("M", 1, 0, EM, RM);
    net.add_cable(1, 2, 10.0, 0.1);
    let mut nodes = Vec::new();
    for k in 0..sections {
        let (out, tr) = (net.add_node(), net.add_node());
        net.add_branch(out, tr, RL);
        net.add_converter(Converter {
            id: format!("C{k}"),
            input_pos_node: 2,
            input_neg_node: 0,
            output_pos_node: out,
            output_neg_node: 0,
            set_point_v: VSET,
            droop_ohm: RD,
            max_power_w,
            efficiency: ETA,
        });
        nodes.push(tr);
    }
    (net, nodes)
}

/// Without load the converter sits at its set point and the MVDC grid at no load (up
/// to the leakage currents: 1e-8 S at 1.7 kV moves the output by < 1e-6 V).
#[test]
fn converter_without_load_sits_at_set_point() {
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = mvdc_sections(1, 6e6);
        for trains in [vec![], vec![train(nodes[0], 0, 0.0, nominal())]] {
            let sol = solve(&net, &trains, &pr, None).unwrap();
            check_solution(&net, &trains, &sol, &pr);
            let c = &sol.converters[0];
            assert!((c.output_voltage_v - VSET).abs() < 1e-5, "{c:?}");
            assert!((c.input_voltage_v - EM).abs() < 1e-2, "{c:?}");
            // Leakage of the two traction nodes: 2 * 1e-8 S * 1700^2 V^2 = 0.058 W.
            assert!(c.output_power_w.abs() < 0.1 && c.input_power_w.abs() < 0.1);
            assert!((sol.node_voltages_v[nodes[0]] - VSET).abs() < 1e-5);
        }
    }
}

/// One 3 MW train fed by one converter from one MVDC station. Traction side:
/// V_t = V_set - (R_d + R_l) I and V_t I = P give
/// V_t = (V_set + sqrt(V_set^2 - 4 (R_d + R_l) P)) / 2 = (1700 + sqrt(2.89e6 - 1.2e6))/2
/// = 1500 V, I = 2000 A, V_out = 1700 - 0.02 * 2000 = 1660 V, P_out = 3.32 MW,
/// P_in = P_out / 0.96 = 3.458333 MW. MVDC side: u_in = E_m - R I_in, u_in I_in = P_in:
/// u_in = (E_m + sqrt(E_m^2 - 4 R P_in)) / 2 = (2e4 + sqrt(4e8 - 2.075e7)) / 2 =
/// 19737.17 V, I_in = 175.219 A; the station supplies E_m I_in = 3.504386 MW =
/// P + R_l I^2 (0.32 MW) + conversion loss (138.33 kW) + R I_in^2 (46.05 kW).
/// MVDC quantities are compared to 1e-5: the leakage (1e-8 S at 20 kV, about 4 W per
/// MVDC node) shifts them by about 2e-6.
#[test]
fn converter_fed_train_matches_closed_form() {
    let p = 3e6;
    let vt = (VSET + (VSET * VSET - 4.0 * (RD + RL) * p).sqrt()) / 2.0;
    let i = p / vt;
    let (vo, po) = (VSET - RD * i, (VSET - RD * i) * i);
    let pin = po / ETA;
    let ui = (EM + (EM * EM - 4.0 * R_MVDC * pin).sqrt()) / 2.0;
    let ii = pin / ui;
    assert!((vt - 1500.0).abs() < 1e-9 && (vo - 1660.0).abs() < 1e-9);
    assert!((ui - 19737.17).abs() < 0.01 && (EM * ii - 3.504386e6).abs() < 1.0);
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = mvdc_sections(1, 6e6);
        let trains = [train(nodes[0], 0, p, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert_eq!(sol.trains[0].state, TrainState::Motoring);
        assert!(rel(sol.trains[0].voltage_v, vt) < 1e-6);
        let c = &sol.converters[0];
        assert_eq!(c.state, ConverterState::Conducting);
        assert!(rel(c.output_voltage_v, vo) < 1e-6);
        assert!(rel(c.output_current_a, i) < 1e-6);
        assert!(rel(c.output_power_w, po) < 1e-6);
        assert!(rel(c.input_power_w, pin) < 1e-6);
        assert!(rel(c.input_voltage_v, ui) < 1e-5);
        assert!(rel(c.input_current_a, ii) < 1e-5);
        assert!(rel(sol.converter_loss_w, pin - po) < 1e-6);
        let st = &sol.substations[0];
        assert_eq!(st.state, SubstationState::Conducting);
        assert!(rel(st.current_a, ii) < 1e-5);
        assert!(rel(st.source_power_w, EM * ii) < 1e-5);
        assert!(rel(st.internal_loss_w, RM * ii * ii) < 1e-5);
        assert!(sol.balance.relative_error < 1e-6);
    }
}

/// A 1.5 MW regenerating train in section A, a 3 MW motoring train in section B, the
/// sections connected only through the MVDC grid. Section A (converter absorbing on the
/// droop line): V_t = V_set + (R_d + R_l) I, V_t I = 1.5 MW give
/// I = (-1700 + sqrt(1700^2 + 4 * 0.1 * 1.5e6)) / 0.2 = 840.771 A, V_t = 1784.08 V
/// (below the 1800 V curtailment start), V_out = 1716.815 V, P_out = -1.443448 MW,
/// P_in = 0.96 P_out = -1.385710 MW (returned into the MVDC grid). Section B as in
/// `converter_fed_train_matches_closed_form`: P_in = 3.458333 MW. Both converters sit
/// on the same MVDC bus, so the station sees P = 2.072623 MW behind R = 1.5 ohm:
/// u_in = (2e4 + sqrt(4e8 - 6 P)) / 2 = 19843.33 V, I_in = 104.449 A, station power
/// E_m I_in = 2.088987 MW < 3 MW, B's demand: A's energy reaches B through the grid.
#[test]
fn regeneration_crosses_sections_through_mvdc() {
    let r = RD + RL;
    let ia = (-VSET + (VSET * VSET + 4.0 * r * 1.5e6).sqrt()) / (2.0 * r);
    let po_a = -(VSET + RD * ia) * ia;
    let pin_a = ETA * po_a;
    let vt_b = (VSET + (VSET * VSET - 4.0 * r * 3e6).sqrt()) / 2.0;
    let ib = 3e6 / vt_b;
    let pin_b = (VSET - RD * ib) * ib / ETA;
    let ptot = pin_a + pin_b;
    let ui = (EM + (EM * EM - 4.0 * R_MVDC * ptot).sqrt()) / 2.0;
    let ii = ptot / ui;
    assert!((ia - 840.771).abs() < 1e-3 && (EM * ii - 2.088987e6).abs() < 1.0);
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = mvdc_sections(2, 6e6);
        let trains = [
            train(nodes[0], 0, -1.5e6, nominal()),
            train(nodes[1], 0, 3e6, nominal()),
        ];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        assert_eq!(sol.trains[0].state, TrainState::Regenerating);
        assert_eq!(sol.trains[1].state, TrainState::Motoring);
        assert_eq!(sol.curtailed_power_w, 0.0);
        let (a, b) = (&sol.converters[0], &sol.converters[1]);
        assert_eq!(a.state, ConverterState::Inverting);
        assert_eq!(b.state, ConverterState::Conducting);
        assert!(rel(sol.trains[0].voltage_v, VSET + r * ia) < 1e-6);
        assert!(rel(a.output_power_w, po_a) < 1e-6);
        assert!(rel(a.input_power_w, pin_a) < 1e-6);
        assert!(rel(b.input_power_w, pin_b) < 1e-6);
        // A -> MVDC -> B: the station supplies less than B alone consumes.
        let st = &sol.substations[0];
        assert!(rel(st.source_power_w, EM * ii) < 1e-5);
        assert!(st.source_power_w < 3e6 && st.source_power_w > 0.0);
        assert!(rel(st.voltage_v, EM - RM * ii) < 1e-5);
        assert!(rel(a.input_voltage_v, ui) < 1e-5 && rel(b.input_voltage_v, ui) < 1e-5);
        assert!(sol.balance.relative_error < 1e-6, "{:?}", sol.balance);
    }
}

/// Power limit 2.5 MW, both directions. Feeding a 3 MW train: the converter is a
/// 2.5 MW constant-power source, the voltage sags into the train's derating band
/// (1000-1250 V), and the train gets 2.5 MW less R_l I^2. Taking 1.5 MW of regeneration
/// back with a 1 MW limit: the converter sinks exactly 1 MW, the train voltage rises
/// into curtailment, and it burns 1.5 MW - 1 MW - R_l I^2.
#[test]
fn converter_power_limit() {
    for kind in BOTH {
        let pr = params(kind);
        let (net, nodes) = mvdc_sections(1, 2.5e6);
        let trains = [train(nodes[0], 0, 3e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        let c = &sol.converters[0];
        assert_eq!(c.state, ConverterState::AtLimit);
        assert!(rel(c.output_power_w, 2.5e6) < 1e-9);
        assert!(rel(c.input_power_w, 2.5e6 / ETA) < 1e-9);
        let t = &sol.trains[0];
        assert_eq!(t.state, TrainState::Derated);
        let i = c.output_current_a;
        assert!(rel(t.delivered_power_w, 2.5e6 - RL * i * i) < 1e-6);

        let (net, nodes) = mvdc_sections(1, 1e6);
        let trains = [train(nodes[0], 0, -1.5e6, nominal())];
        let sol = solve(&net, &trains, &pr, None).unwrap();
        check_solution(&net, &trains, &sol, &pr);
        let c = &sol.converters[0];
        assert_eq!(c.state, ConverterState::AtLimit);
        assert!(rel(c.output_power_w, -1e6) < 1e-9);
        assert!(rel(c.input_power_w, -1e6 * ETA) < 1e-9);
        assert_eq!(sol.trains[0].state, TrainState::Curtailed);
        let i = c.output_current_a;
        assert!(rel(sol.curtailed_power_w, 1.5e6 - 1e6 - RL * i * i) < 1e-6);
        assert!(sol.balance.relative_error < 1e-6);
    }
}

// --- Structured linear solver on railway networks, allocation-free API -------------

/// Double-track line like the benchmark: substations every 2.5 km (busbar 2s, rail
/// 2s + 1, node 1 the reference), both tracks' contact lines meeting at the busbars and
/// the rails bonded there; train k on track k % 2 at `xs[k]` km with its own contact and
/// rail node.
fn double_track(length_km: f64, xs: &[f64], powers: &[f64]) -> (Network, Vec<TrainInjection>) {
    double_track_with(length_km, xs, powers, false)
}

/// [`double_track`], or with `ideal_return` the same line with its rails merged into
/// the reference (node 0; busbar s is node 1 + s, train k's contact node 1 + ns + k) and
/// their resistance added to the contact line's: one node per train.
fn double_track_with(
    length_km: f64,
    xs: &[f64],
    powers: &[f64],
    ideal_return: bool,
) -> (Network, Vec<TrainInjection>) {
    let ns = (length_km / 2.5).round() as usize + 1;
    let spacing = length_km / (ns - 1) as f64;
    // (contact, rail) nodes of substation s and of train k; the reference.
    let sub = |s: usize| {
        if ideal_return {
            (1 + s, 0)
        } else {
            (2 * s, 2 * s + 1)
        }
    };
    let tn = |k: usize| {
        if ideal_return {
            (1 + ns + k, 0)
        } else {
            (2 * ns + 2 * k, 2 * ns + 2 * k + 1)
        }
    };
    let (nodes, reference, contact_ohm_km) = if ideal_return {
        (1 + ns + xs.len(), 0, 0.115)
    } else {
        (2 * ns + 2 * xs.len(), 1, 0.1)
    };
    let mut net = Network::new(nodes, reference);
    for s in 0..ns {
        net.add_substation(format!("SS{s}"), sub(s).0, sub(s).1, diode());
    }
    for track in 0..2 {
        let mut along: Vec<(f64, (usize, usize))> =
            (0..ns).map(|s| (s as f64 * spacing, sub(s))).collect();
        for (k, &x) in xs.iter().enumerate() {
            if k % 2 == track {
                along.push((x, tn(k)));
            }
        }
        along.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in along.windows(2) {
            let dx = (w[1].0 - w[0].0).max(1e-3);
            net.add_branch(w[0].1.0, w[1].1.0, contact_ohm_km * dx);
            if !ideal_return {
                net.add_branch(w[0].1.1, w[1].1.1, 0.015 * dx);
            }
        }
    }
    let trains = powers
        .iter()
        .enumerate()
        .map(|(k, &p)| train(tn(k).0, tn(k).1, p, nominal()))
        .collect();
    (net, trains)
}

/// Start positions (km) and speeds (km/s) of `n` trains on a 10 km double-track line.
fn moving_trains(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut g = Rng(7);
    let x0 = (0..n).map(|_| g.range(0.0, 10.0)).collect();
    let v = (0..n).map(|_| g.range(0.01, 0.03)).collect();
    (x0, v)
}

/// Step `step` (1 s) of the trains of [`moving_trains`]: even ones run up, odd ones
/// down, wrapping at the ends, each drawing 0.5 + 3.5 sin(...) MW.
fn moving_trains_step(x0: &[f64], v: &[f64], step: usize) -> (Network, Vec<TrainInjection>) {
    let t = step as f64;
    let xs: Vec<f64> = (0..x0.len())
        .map(|k| {
            let d = if k % 2 == 0 { v[k] * t } else { -v[k] * t };
            (x0[k] + d).rem_euclid(10.0)
        })
        .collect();
    let powers: Vec<f64> = (0..x0.len())
        .map(|k| 0.5e6 + 3.5e6 * (0.05 * t + k as f64).sin())
        .collect();
    double_track(10.0, &xs, &powers)
}

/// Runs the warm-started sequence of [`moving_trains`] (16 trains, 40 steps) with one
/// solver for `pa` and one for `pb`: at every step both solutions pass
/// `check_solution` and the KCL tolerance, their voltages agree to `rel` (relative,
/// at least 1 V), and `each(step, a, b)` sees them. Returns the two solvers.
fn side_by_side(
    pa: SolverParameters,
    pb: SolverParameters,
    rel: f64,
    mut each: impl FnMut(usize, &PowerFlowSolution, &PowerFlowSolution),
) -> (PowerFlowSolver, PowerFlowSolver) {
    let (x0, v) = moving_trains(16);
    let mut a_solver = PowerFlowSolver::new(pa);
    let mut b_solver = PowerFlowSolver::new(pb);
    let (mut a, mut b) = (PowerFlowSolution::default(), PowerFlowSolution::default());
    for step in 0..40 {
        let (net, trains) = moving_trains_step(&x0, &v, step);
        let warm_a = (step > 0).then(|| a.node_voltages_v.clone());
        let warm_b = (step > 0).then(|| b.node_voltages_v.clone());
        a_solver
            .solve_into(&net, &trains, warm_a.as_deref(), &mut a)
            .unwrap();
        b_solver
            .solve_into(&net, &trains, warm_b.as_deref(), &mut b)
            .unwrap();
        for (sol, solver) in [(&a, &a_solver), (&b, &b_solver)] {
            check_solution(&net, &trains, sol, solver.params());
            assert!(sol.max_kcl_residual_a <= solver.params().kcl_tolerance_a);
        }
        for (x, y) in a.node_voltages_v.iter().zip(&b.node_voltages_v) {
            assert!(
                (x - y).abs() <= rel * x.abs().max(1.0),
                "step {step}: {x} vs {y}"
            );
        }
        each(step, &a, &b);
    }
    (a_solver, b_solver)
}

/// Runs the warm-started sequence of [`moving_trains`] with `fewer` and `more`: both
/// reach the same solutions within the tolerance (each checked by `check_solution`),
/// and `fewer` needs fewer factorisations. Returns the Newton steps of `fewer`
/// (factored, chord).
fn assert_fewer_factorisations(fewer: SolverParameters, more: SolverParameters) -> (u64, u64) {
    let (a_solver, b_solver) = side_by_side(fewer, more, 1e-5, |_, _, _| {});
    let (factored, _) = a_solver.newton_steps();
    let (more_factored, _) = b_solver.newton_steps();
    assert!(
        factored < more_factored,
        "{factored} factorisations against {more_factored}"
    );
    a_solver.newton_steps()
}

/// Chord steps (`SolverParameters::chord_steps`) reuse factorisations on a warm-started
/// sequence and reach the same solutions as Newton steps alone, within the tolerance.
#[test]
fn chord_steps_save_factorisations_and_agree_with_newton() {
    let newton_only = SolverParameters {
        chord_steps: false,
        ..SolverParameters::default()
    };
    let mut newton = PowerFlowSolver::new(newton_only.clone());
    let (x0, v) = moving_trains(16);
    let (net, trains) = moving_trains_step(&x0, &v, 0);
    newton.solve(&net, &trains, None).unwrap();
    assert_eq!(
        newton.newton_steps().1,
        0,
        "chord step with chord_steps off"
    );
    let (_, chord_steps) = assert_fewer_factorisations(SolverParameters::default(), newton_only);
    assert!(chord_steps > 0, "no chord step taken");
}

/// A warm-started solve may begin on the factors of the previous solve
/// (`SolverParameters::chord_from_previous_solve`): same solutions, fewer
/// factorisations than chord steps within each solve alone.
#[test]
fn chord_from_previous_solve_saves_factorisations() {
    let within_solve_only = SolverParameters {
        chord_from_previous_solve: false,
        ..SolverParameters::default()
    };
    assert_fewer_factorisations(SolverParameters::default(), within_solve_only);
}

/// The residual evaluated from the step (`SolverParameters::implicit_residual`) leads to
/// the solutions of the direct evaluation: on the warm-started moving-trains sequence
/// both pass `check_solution` (KCL recomputed from the branches at every node) with the
/// same Newton steps, and their voltages agree far inside the tolerance.
#[test]
fn residual_from_the_step_agrees_with_direct_evaluation() {
    let direct = SolverParameters {
        implicit_residual: false,
        ..SolverParameters::default()
    };
    let (from_step, evaluated) =
        side_by_side(SolverParameters::default(), direct, 1e-9, |step, a, b| {
            assert_eq!(a.iterations, b.iterations, "step {step}");
        });
    assert_eq!(from_step.newton_steps(), evaluated.newton_steps());
}

/// A simulated sequence on a double-track line: the structured solver, reused through
/// Solves step `step` (`net`, `trains`) afresh with the dense LU, checks that `s` has
/// its node voltages (to 1e-6, relative above 1 V) and returns it.
fn assert_matches_fresh_dense(
    net: &Network,
    trains: &[TrainInjection],
    s: &PowerFlowSolution,
    step: usize,
) -> PowerFlowSolution {
    let d = solve(net, trains, &params(LinearSolverKind::Dense), None).unwrap();
    for (a, b) in s.node_voltages_v.iter().zip(&d.node_voltages_v) {
        assert!(
            (a - b).abs() <= 1e-6 * a.abs().max(1.0),
            "step {step}: {a} vs {b}"
        );
    }
    d
}

/// `solve_into` with two alternating solutions, agrees with fresh dense solves at every
/// step, never falls back to the pivoted LU, and re-analyses only changed patterns.
#[test]
fn structured_solve_into_sequence_matches_dense() {
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let (mut prev, mut next) = (PowerFlowSolution::default(), PowerFlowSolution::default());
    let (x0, v) = moving_trains(16);
    let mut patterns = std::collections::HashSet::new();
    for step in 0..40 {
        let (net, trains) = moving_trains_step(&x0, &v, step);
        let pattern: Vec<(usize, usize)> = net.branches.iter().map(|b| (b.from, b.to)).collect();
        let new_pattern = patterns.insert(pattern.clone());
        let warm = (step > 0).then_some(prev.node_voltages_v.as_slice());
        let before = solver.structured_analyses();
        solver.solve_into(&net, &trains, warm, &mut next).unwrap();
        let analysed = solver.structured_analyses() - before;
        assert!(analysed <= 1 && (analysed == 1 || !new_pattern || step == 0));
        assert_eq!(next.linear_solver, LinearSolverKind::Structured);
        check_solution(&net, &trains, &next, solver.params());
        let d = assert_matches_fresh_dense(&net, &trains, &next, step);
        assert_eq!(next.substations.len(), d.substations.len());
        for (a, b) in next.substations.iter().zip(&d.substations) {
            assert_eq!(a.id, b.id);
            assert_eq!(a.state, b.state);
        }
        std::mem::swap(&mut prev, &mut next);
    }
    assert_eq!(solver.linear_fallbacks(), 0);
}

/// Regression (perf18's side finding): on a line whose trains return to the reference
/// (one node per train) the structured LU put every train in its junction level, whose
/// envelope grew with the trains until, at 400 trains on 20 km, every factorisation
/// fell back to the pivoted LU. The trains between two substations are now swept as a
/// chain: the moving trains' warm-started sequence solves on the structured LU at every
/// step, never falls back, and agrees with fresh dense solves.
#[test]
fn ideal_return_trains_never_fall_back_to_pivoted_lu() {
    let n = 400;
    let mut g = Rng(11);
    let x0: Vec<f64> = (0..n).map(|_| g.range(0.0, 20.0)).collect();
    let v: Vec<f64> = (0..n).map(|_| g.range(0.01, 0.03)).collect();
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let (mut prev, mut next) = (PowerFlowSolution::default(), PowerFlowSolution::default());
    for step in 0..6 {
        let t = step as f64;
        let xs: Vec<f64> = (0..n)
            .map(|k| (x0[k] + if k % 2 == 0 { v[k] * t } else { -v[k] * t }).rem_euclid(20.0))
            .collect();
        // 0.1 MW each on average (40 MW on the line), some regenerating.
        let powers: Vec<f64> = (0..n)
            .map(|k| 0.1e6 + 0.3e6 * (0.05 * t + k as f64).sin())
            .collect();
        let (net, trains) = double_track_with(20.0, &xs, &powers, true);
        let warm = (step > 0).then_some(prev.node_voltages_v.as_slice());
        solver.solve_into(&net, &trains, warm, &mut next).unwrap();
        assert_eq!(
            next.linear_solver,
            LinearSolverKind::Structured,
            "step {step}"
        );
        check_solution(&net, &trains, &next, solver.params());
        assert_matches_fresh_dense(&net, &trains, &next, step);
        std::mem::swap(&mut prev, &mut next);
    }
    assert_eq!(solver.linear_fallbacks(), 0);
    let shape = solver.structured_shape();
    assert_eq!(shape.ladder_unknowns, n);
    assert!(shape.max_fill_degree <= 6, "{shape:?}");
}

/// `solve_into` leaves its output untouched on error and gives the same solution as
/// `solve` otherwise, whatever the output held before.
#[test]
fn solve_into_reuses_or_keeps_output() {
    let (net, nodes) = line(reversible(2e6), &[1.0, 2.5]);
    let trains = [
        train(nodes[0], 0, 3e6, nominal()),
        train(nodes[1], 0, -2e6, nominal()),
    ];
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let fresh = solver.solve(&net, &trains, None).unwrap();
    // An output filled by a larger, different network.
    let (big, bn) = mvdc_sections(3, 2e6);
    let big_trains: Vec<_> = bn.iter().map(|&n| train(n, 0, 1e6, nominal())).collect();
    let mut out = solver.solve(&big, &big_trains, None).unwrap();
    solver.solve_into(&net, &trains, None, &mut out).unwrap();
    assert_eq!(out, fresh);
    let kept = out.clone();
    let bad = [train(99, 0, 1e6, nominal())];
    assert!(solver.solve_into(&net, &bad, None, &mut out).is_err());
    assert_eq!(out, kept);
}

/// A star of 80 spokes around one busbar: its front would exceed the structured
/// solver's capacity, so every step falls back to the pivoted LU, with the same answer
/// as the dense reference.
#[test]
fn too_wide_front_falls_back_to_pivoted_lu() {
    let spokes = 80;
    let mut net = Network::new(2 + spokes, 0);
    net.add_substation("S", 1, 0, diode());
    let mut trains = Vec::new();
    for k in 0..spokes {
        net.add_branch(1, 2 + k, 0.05 + 0.001 * k as f64);
        let p = 0.2e6 * ((k % 7) as f64 - 2.0);
        trains.push(train(2 + k, 0, p, nominal()));
    }
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let s = solver.solve(&net, &trains, None).unwrap();
    check_solution(&net, &trains, &s, solver.params());
    assert_eq!(s.linear_solver, LinearSolverKind::Sparse);
    assert!(solver.linear_fallbacks() > 0);
    let d = solve(&net, &trains, &params(LinearSolverKind::Dense), None).unwrap();
    for (a, b) in s.node_voltages_v.iter().zip(&d.node_voltages_v) {
        assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "{a} vs {b}");
    }
}

/// Regression (seeds 8839666509678180854 and 13035928567916804262 of
/// `regen_heavy_random_networks_match_dense` failed with `NoConvergence`): a train
/// regenerates slightly more than a reversible substation's inverter may return, so
/// the solution is the train curtailing just above 1800 V. Newton from the flat start
/// stopped at the inverter's power-limit kink near 1735 V, a local minimum of the
/// residual norm (above the kink the inverter is a constant-power sink whose current
/// falls faster with voltage than the train's, so the residual grows towards the
/// solution); it failed for limits of 673 to 677 kW here, and converges from the
/// curtailment start. Hand check at 675 kW: 710.5 kW DC behind Rs (95 %); the train's
/// 727 kW less the rail loss (about 403 A over 0.055 ohm, 8.9 kW) is 718.1 kW at the
/// busbar against 710.5 + 4.0 kW (Rs loss at about 401 A) absorbed: 3.6 kW (0.5 %)
/// curtailed, 1800 + 150 V * 3.6 / 727 = 1800.7 V. At 678 kW the inverter takes it all
/// below its limit, at 1733.5 V: the solution jumps by 67 V (a fold of the solution
/// branch, which a continuation on the power could not follow).
#[test]
fn regen_beyond_inverter_limit_curtails_the_train() {
    let case = |max_inversion_power_w| {
        let mut net = Network::new(3, 0);
        net.add_branch(1, 0, 0.055);
        let kind = SubstationKind::Reversible {
            no_load_v: 1620.0,
            internal_resistance_ohm: 0.025,
            inversion_threshold_v: 1700.0,
            max_inversion_power_w,
            inversion_efficiency: 0.95,
        };
        net.add_substation("S", 2, 1, kind);
        (net, [train(2, 0, -727e3, nominal())])
    };
    for kind in BOTH {
        let p = params(kind);
        let (net, trains) = case(675e3);
        let s = solve(&net, &trains, &p, None).unwrap();
        check_solution(&net, &trains, &s, &p);
        assert_eq!(s.substations[0].state, SubstationState::AtLimit, "{kind:?}");
        assert!(
            rel(s.returned_power_w, 675e3) <= 1e-9,
            "{}",
            s.returned_power_w
        );
        let t = &s.trains[0];
        assert_eq!(t.state, TrainState::Curtailed, "{kind:?}");
        assert!((t.voltage_v - 1800.7).abs() <= 0.1, "{}", t.voltage_v);

        let (net, trains) = case(678e3);
        let s = solve(&net, &trains, &p, None).unwrap();
        check_solution(&net, &trains, &s, &p);
        assert_eq!(
            s.substations[0].state,
            SubstationState::Inverting,
            "{kind:?}"
        );
        assert_eq!(s.trains[0].state, TrainState::Regenerating, "{kind:?}");
        assert!(
            (s.trains[0].voltage_v - 1733.5).abs() <= 0.1,
            "{}",
            s.trains[0].voltage_v
        );
    }
}

/// Regression (seed 13694753966272840962 of `regen_heavy_random_networks_match_dense`):
/// the same trap with an MVDC grid feeding converters; the curtailment start keeps the
/// MVDC stations as sources (opened, their grid floats and no converter input is
/// valid).
#[test]
fn regen_heavy_seed_13694753966272840962_converges() {
    let (net, trains) = regen_heavy_case(13694753966272840962);
    all_solvers_agree(&net, &trains).unwrap();
}

/// Five regenerating trains (2.25 MW) behind a blocked diode substation and one MVDC-fed
/// converter whose return limit (2.21 MW) binds, so the trains must curtail near
/// 1800 V; from the flat start Newton stalls at the converter's kink (see
/// `regen_beyond_inverter_limit_curtails_the_train`); it converges from the
/// curtailment start.
#[test]
fn regen_beyond_converter_limit_converges_seed_3791647764761258138() {
    let seed = 3791647764761258138u64;
    let (net, trains) = regen_heavy_case(seed);
    all_solvers_agree(&net, &trains).unwrap();
}

/// Regression (seed 14552070856293705605 of `regen_heavy_random_networks_match_dense`,
/// the one case of 300,000 in a scan that the curtailment start did not solve): a train
/// regenerating 1.03 MW at a reversible substation whose inverter limit (0.98 MW)
/// binds; the rest must go to a second reversible substation whose inversion threshold
/// (1701 V) lies 45 V above the first one's limit kink, where Newton stops. The
/// solution lies between that kink and the curtailment band, so neither the flat nor the
/// curtailment start leads to it; the inversion start (just above the highest inversion
/// threshold) does.
#[test]
fn regen_heavy_seed_14552070856293705605_converges() {
    let (net, trains) = regen_heavy_case(14552070856293705605);
    all_solvers_agree(&net, &trains).unwrap();
}

/// Regression (a clean-clone CI run failed on this seed of
/// `regen_heavy_random_networks_match_dense`: `NoConvergence` after 38 iterations,
/// 3.05 A): the trap of `regen_beyond_inverter_limit_curtails_the_train`.
#[test]
fn regen_heavy_seed_13035928567916804262_converges() {
    let (net, trains) = regen_heavy_case(13035928567916804262);
    all_solvers_agree(&net, &trains).unwrap();
}

/// `PowerFlowSolver::late_switch_runs` counts each Newton run once when a device
/// changes piece after its first iteration: on the warm-started moving-trains sequence
/// some runs do, and (every solve here being a single run) never more than the solves.
#[test]
fn late_switch_runs_are_counted_once_per_run() {
    let (x0, v) = moving_trains(16);
    let mut solver = PowerFlowSolver::new(SolverParameters::default());
    let mut warm: Option<Vec<f64>> = None;
    let solves = 40;
    for step in 0..solves {
        let (net, trains) = moving_trains_step(&x0, &v, step);
        let s = solver.solve(&net, &trains, warm.as_deref()).unwrap();
        assert_eq!(
            s.iterations, s.total_iterations,
            "step {step}: a second attempt"
        );
        warm = Some(s.node_voltages_v);
    }
    let late = solver.late_switch_runs();
    assert!(late > 0, "no late switch counted");
    assert!(
        late <= solves as u64,
        "{late} late-switch runs in {solves} runs"
    );
}
