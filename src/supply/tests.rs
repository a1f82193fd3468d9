use super::*;
use crate::input::parse_str;
use crate::powerflow::{PowerFlowSolution, PowerFlowSolver, SolverParameters};
use crate::test_rng::Rng;

/// A 4 km single track with a substation at each end; `extra` is spliced into the
/// `electrical` object, `subs` replaces the substations.
fn single_track(subs: &str, extra: &str) -> Network {
    let text = format!(
        r#"{{
      "name": "single", "nominal_voltage_v": 1500,
      "stations": [],
      "nodes": [{{"id": "A", "kind": "end"}}, {{"id": "B", "kind": "end"}}],
      "tracks": [{{"id": "T", "from_node": "A", "to_node": "B", "direction": "both",
                  "end_m": 4000, "line_speed_kmh": 80}}],
      "electrical": {{
        "contact_line_ohm_per_km": 0.03, "rail_ohm_per_km": 0.02,
        "substations": [{subs}]
        {extra}
      }}
    }}"#
    );
    crate::input::deserialize_str("single.json", &text).unwrap()
}

fn diode(id: &str, chainage_m: f64) -> String {
    format!(
        r#"{{"id": "{id}", "supply": {{"diode": {{"no_load_v": 1650, "internal_resistance_ohm": 0.03}}}},
            "feeders": [{{"id": "{id}-F", "track": "T", "chainage_m": {chainage_m}}}]}}"#
    )
}

fn two_diodes() -> String {
    format!("{}, {}", diode("S1", 0.0), diode("S2", 4000.0))
}

fn solve(sys: &mut SupplySystem, trains: &[TrainAt]) -> PowerFlowSolution {
    let mut step = sys.workspace();
    sys.assemble(trains, &mut step).unwrap();
    PowerFlowSolver::new(SolverParameters::default())
        .solve(&step.net, &step.injections, None)
        .unwrap()
}

fn train(chainage_m: f64, power_w: f64) -> TrainAt {
    TrainAt {
        track: 0,
        chainage_m,
        requested_power_w: power_w,
        limits: TrainElectricalLimits::constant_power(),
    }
}

/// Feeder and return cables default to MIN_LINK_OHM each, in series with Rs.
const RS: f64 = 0.03 + 2.0 * MIN_LINK_OHM;
const LOOP_OHM_PER_M: f64 = (0.03 + 0.02) / 1000.0;

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * b.abs()
}

#[test]
fn one_train_between_two_substations_matches_the_closed_form() {
    // domain.md section 3: R1 = Rs + r x, R2 = Rs + r (L - x), Rth = R1 R2 / (R1 + R2),
    // V = (E + sqrt(E^2 - 4 Rth P)) / 2, I_k = (E - V) / R_k.
    let mut sys = SupplySystem::new(&single_track(&two_diodes(), ""), &[]).unwrap();
    // The feeders at 0 and 4000 m are the track ends' points (contact and rail each),
    // not two more points 1 m inside them; two nodes per substation.
    assert_eq!(sys.base_node_count(), 2 * 2 + 2 * 2);
    for (x, p) in [(1000.0, 3.0e6), (2000.0, 4.0e6), (3700.0, 1.0e6)] {
        let sol = solve(&mut sys, &[train(x, p)]);
        let (e, r1, r2) = (
            1650.0,
            RS + LOOP_OHM_PER_M * x,
            RS + LOOP_OHM_PER_M * (4000.0 - x),
        );
        let rth = r1 * r2 / (r1 + r2);
        let v = (e + (e * e - 4.0 * rth * p).sqrt()) / 2.0;
        let t = &sol.trains[0];
        assert!(close(t.voltage_v, v, 1e-7), "x {x}: {} vs {v}", t.voltage_v);
        assert!(close(t.delivered_power_w, p, 1e-7));
        assert!(close(sol.substations[0].current_a, (e - v) / r1, 1e-6));
        assert!(close(sol.substations[1].current_a, (e - v) / r2, 1e-6));
        // Losses: I1^2 R1 + I2^2 R2 (conductors, cables and Rs together).
        let (i1, i2) = ((e - v) / r1, (e - v) / r2);
        let losses = sol.conductor_loss_w + sol.substation_internal_loss_w;
        assert!(close(losses, i1 * i1 * r1 + i2 * i2 * r2, 1e-6));
        assert!(sol.balance.relative_error < 1e-9);
    }
}

#[test]
fn an_open_section_insulator_leaves_single_end_feeding() {
    // Insulator at 2000 m: a train at 3000 m is fed from S2 alone, R = Rs + r (L - x).
    let ins = r#", "section_insulators": [{"id": "SI", "track": "T", "chainage_m": 2000}]"#;
    let mut sys = SupplySystem::new(&single_track(&two_diodes(), ins), &[]).unwrap();
    let p = 2.0e6;
    let sol = solve(&mut sys, &[train(3000.0, p)]);
    let (e, r) = (1650.0, RS + LOOP_OHM_PER_M * 1000.0);
    let v = (e + (e * e - 4.0 * r * p).sqrt()) / 2.0;
    assert!(close(sol.trains[0].voltage_v, v, 1e-7));
    assert!(sol.substations[0].current_a.abs() < 1e-3);
    // Bridged, both substations feed again.
    let bridged = r#", "section_insulators": [{"id": "SI", "track": "T", "chainage_m": 2000, "bridged": true}]"#;
    let mut sys = SupplySystem::new(&single_track(&two_diodes(), bridged), &[]).unwrap();
    let sol = solve(&mut sys, &[train(3000.0, p)]);
    assert!(sol.substations[0].current_a > 100.0);
    assert!(sol.trains[0].voltage_v > v);
    // The bridged insulator opened as an outage behaves like the open one.
    let mut sys =
        SupplySystem::new(&single_track(&two_diodes(), bridged), &["SI".to_string()]).unwrap();
    let sol = solve(&mut sys, &[train(3000.0, p)]);
    assert!(close(sol.trains[0].voltage_v, v, 1e-7));
}

#[test]
fn a_substation_outage_moves_its_load_to_the_neighbour() {
    let net = single_track(&two_diodes(), "");
    let mut sys = SupplySystem::new(&net, &["S1".to_string()]).unwrap();
    let p = 2.0e6;
    let sol = solve(&mut sys, &[train(1000.0, p)]);
    let (e, r) = (1650.0, RS + LOOP_OHM_PER_M * 3000.0);
    let v = (e + (e * e - 4.0 * r * p).sqrt()) / 2.0;
    assert!(close(sol.trains[0].voltage_v, v, 1e-7));
    assert_eq!(sol.substations.len(), 1);
    assert!(sys.substations[0].out_of_service);
    // A feeder outage has the same effect.
    let mut sys = SupplySystem::new(&net, &["S1-F".to_string()]).unwrap();
    let sol = solve(&mut sys, &[train(1000.0, p)]);
    assert!(close(sol.trains[0].voltage_v, v, 1e-7));
    assert!(matches!(
        SupplySystem::new(&net, &["S9".to_string()]),
        Err(SupplyError::UnknownOutage { .. })
    ));
}

#[test]
fn trains_at_the_same_point_and_at_feeders_share_the_load() {
    // Two 1 MW trains at one chainage draw like one 2 MW train, up to the 1 m minimum
    // segment between them.
    let mut sys = SupplySystem::new(&single_track(&two_diodes(), ""), &[]).unwrap();
    let two = solve(&mut sys, &[train(1500.0, 1.0e6), train(1500.0, 1.0e6)]);
    let one = solve(&mut sys, &[train(1500.0, 2.0e6)]);
    assert!(close(
        two.trains[0].voltage_v,
        one.trains[0].voltage_v,
        1e-5
    ));
    assert!(close(
        two.substations[0].current_a,
        one.substations[0].current_a,
        1e-4
    ));
    // A train right at a feeding point: only the cables and Rs between it and E.
    let sol = solve(&mut sys, &[train(0.0, 1.0e6)]);
    assert!(sol.trains[0].voltage_v > 1600.0);
    assert!(sol.balance.relative_error < 1e-9);
}

/// Double track (UP increasing, DN decreasing, same chainage) with substations at 0 and
/// 4000 m feeding both tracks, and `ties` (a JSON array) between them.
fn double_track(ties: &str) -> Network {
    double_track_with_cables(ties, "")
}

/// [`double_track`] with `cables` (e.g. `"cable_ohm": 0.003, `) spliced into each feeder.
fn double_track_with_cables(ties: &str, cables: &str) -> Network {
    let sub = |id: &str, x: f64| {
        format!(
            r#"{{"id": "{id}", "supply": {{"diode": {{"no_load_v": 1650, "internal_resistance_ohm": 0.03}}}},
               "feeders": [{{"id": "{id}-U", {cables} "track": "U", "chainage_m": {x}}},
                           {{"id": "{id}-D", {cables} "track": "D", "chainage_m": {x}}}]}}"#
        )
    };
    let text = format!(
        r#"{{
      "name": "double", "nominal_voltage_v": 1500, "stations": [],
      "nodes": [{{"id": "WU", "kind": "end"}}, {{"id": "EU", "kind": "end"}},
                {{"id": "WD", "kind": "end"}}, {{"id": "ED", "kind": "end"}}],
      "tracks": [{{"id": "U", "from_node": "WU", "to_node": "EU", "direction": "increasing",
                  "end_m": 4000, "line_speed_kmh": 80}},
                 {{"id": "D", "from_node": "WD", "to_node": "ED", "direction": "decreasing",
                  "end_m": 4000, "line_speed_kmh": 80}}],
      "electrical": {{
        "contact_line_ohm_per_km": 0.03, "rail_ohm_per_km": 0.02,
        "substations": [{}, {}],
        "ties": {ties}
      }}
    }}"#,
        sub("S1", 0.0),
        sub("S2", 4000.0)
    );
    parse_str("double.json", &text).unwrap()
}

#[test]
fn a_paralleling_post_raises_the_voltage_of_a_train_between_substations() {
    let ties = r#"[{"id": "PP", "kind": "paralleling_post",
                    "between": [{"track": "U", "chainage_m": 2000}, {"track": "D", "chainage_m": 2000}]},
                   {"id": "CB", "kind": "cross_bond",
                    "between": [{"track": "U", "chainage_m": 2000}, {"track": "D", "chainage_m": 2000}]}]"#;
    let net = double_track(ties);
    let on_up = |x| TrainAt {
        track: 0,
        ..train(x, 3.0e6)
    };
    let with = solve(&mut SupplySystem::new(&net, &[]).unwrap(), &[on_up(2000.0)]);
    let without = solve(
        &mut SupplySystem::new(&net, &["PP".into(), "CB".into()]).unwrap(),
        &[on_up(2000.0)],
    );
    assert!(with.trains[0].voltage_v > without.trains[0].voltage_v + 10.0);
    // Without ties, at the midpoint the DN track carries no current (by symmetry):
    // R1 = R2 = Rs + r x.
    let (e, r) = (1650.0, RS + LOOP_OHM_PER_M * 2000.0);
    let rth = r / 2.0;
    let v = (e + (e * e - 4.0 * rth * 3.0e6).sqrt()) / 2.0;
    assert!(
        (without.trains[0].voltage_v - v).abs() < 0.01,
        "{} vs {v}",
        without.trains[0].voltage_v
    );
}

/// Regression: a paralleling post and a cross-bond at one chainage made two chain
/// points a `MIN_SEGMENT_M` apart (two extra nodes per track and a metre of conductor
/// that is not there), so the contact tie and the rail tie were different
/// cross-sections. Now they are one point; every contact resistance here is 1.5 times
/// its rail counterpart, so the contact and rail currents mirror each other and the
/// network is exactly its loop (contact + rail) network: the train's voltage is
/// (E + sqrt(E^2 - 4 Z P)) / 2 with Z the loop network's Thevenin resistance at it.
#[test]
fn a_paralleling_post_and_a_cross_bond_at_one_chainage_are_one_cross_section() {
    let ties = r#"[{"id": "PP", "kind": "paralleling_post", "resistance_ohm": 0.0015,
                    "between": [{"track": "U", "chainage_m": 2000}, {"track": "D", "chainage_m": 2000}]},
                   {"id": "CB", "kind": "cross_bond", "resistance_ohm": 0.001,
                    "between": [{"track": "U", "chainage_m": 2000}, {"track": "D", "chainage_m": 2000}]}]"#;
    let net = double_track_with_cables(ties, r#""cable_ohm": 0.003, "return_cable_ohm": 0.002,"#);
    let mut sys = SupplySystem::new(&net, &[]).unwrap();
    // Per track: its two end points (with the feeders at 0 and 4000 m) and one tie
    // point, two nodes each; two nodes per substation.
    assert_eq!(sys.base_node_count(), 2 * 3 * 2 + 2 * 2);
    let p = 3.0e6;
    let sol = solve(
        &mut sys,
        &[TrainAt {
            track: 0,
            ..train(3000.0, p)
        }],
    );
    // Loop network: 0 = S1, 1 = U at 2000 m, 2 = D at 2000 m, 3 = the train (U at
    // 3000 m), 4 = S2; the substations' EMFs shorted behind Rs.
    let (r, feeder, tie, rs) = (LOOP_OHM_PER_M, 0.005, 0.0025, 0.03);
    let edges = [
        (0, 1, feeder + 2000.0 * r),
        (0, 2, feeder + 2000.0 * r),
        (1, 2, tie),
        (1, 3, 1000.0 * r),
        (3, 4, 1000.0 * r + feeder),
        (2, 4, 2000.0 * r + feeder),
    ];
    let mut g = [[0.0f64; 6]; 5]; // conductances and the right-hand side (1 A into the train)
    for (a, b, ohm) in edges {
        g[a][a] += 1.0 / ohm;
        g[b][b] += 1.0 / ohm;
        g[a][b] -= 1.0 / ohm;
        g[b][a] -= 1.0 / ohm;
    }
    g[0][0] += 1.0 / rs;
    g[4][4] += 1.0 / rs;
    g[3][5] = 1.0;
    for k in 0..5 {
        let pivot = g[k];
        for row in g.iter_mut().skip(k + 1) {
            let m = row[k] / pivot[k];
            for (a, b) in row.iter_mut().zip(pivot).skip(k) {
                *a -= m * b;
            }
        }
    }
    let mut x = [0.0f64; 5];
    for k in (0..5).rev() {
        x[k] = (g[k][5] - (k + 1..5).map(|j| g[k][j] * x[j]).sum::<f64>()) / g[k][k];
    }
    let (e, z) = (1650.0, x[3]);
    let v = (e + (e * e - 4.0 * z * p).sqrt()) / 2.0;
    let got = sol.trains[0].voltage_v;
    assert!(close(got, v, 1e-8), "{got} vs {v}");
}

#[test]
fn regeneration_reaches_another_section_through_the_mvdc_grid() {
    // Two sections split by an insulator, each fed only by an MVDC converter; a braking
    // train in section 1 feeds a motoring train in section 2 via the MVDC grid.
    let conv = |id: &str, node: &str, x: f64| {
        format!(
            r#"{{"id": "{id}", "supply": {{"mvdc_converter": {{"mvdc_node": "{node}", "set_point_v": 1650,
                 "droop_ohm": 0.05, "max_power_kw": 5000, "efficiency": 0.97}}}},
               "feeders": [{{"id": "{id}-F", "track": "T", "chainage_m": {x}}}]}}"#
        )
    };
    let subs = format!("{}, {}", conv("C1", "M1", 0.0), conv("C2", "M2", 4000.0));
    let extra = r#", "section_insulators": [{"id": "SI", "track": "T", "chainage_m": 2000}],
        "mvdc": {"nominal_voltage_v": 20000,
                 "nodes": [{"id": "M1"}, {"id": "M2"}, {"id": "G"}],
                 "cables": [{"id": "K1", "from": "G", "to": "M1", "length_km": 5, "ohm_per_km": 0.1},
                            {"id": "K2", "from": "M1", "to": "M2", "length_km": 4, "ohm_per_km": 0.1}],
                 "stations": [{"id": "AC", "node": "G", "no_load_v": 20000, "internal_resistance_ohm": 0.5}]}"#;
    let net = single_track(&subs, extra);
    let mut sys = SupplySystem::new(&net, &[]).unwrap();
    let sol = solve(&mut sys, &[train(1000.0, -2.0e6), train(3000.0, 2.0e6)]);
    let (c1, c2) = (&sol.converters[0], &sol.converters[1]);
    assert!(
        c1.output_power_w < -1.5e6,
        "C1 takes the regenerated power back"
    );
    assert!(c2.output_power_w > 1.5e6, "C2 feeds the motoring train");
    // The AC station then supplies little more than the conversion and line losses
    // (2 x 3 % of about 2 MW, plus conductors), against about 2.1 MW without the
    // braking train.
    let ac = sol.substations[0].power_w;
    let alone = solve(&mut sys, &[train(3000.0, 2.0e6)]).substations[0].power_w;
    assert!(alone > 2.0e6, "AC station alone {alone} W");
    assert!(ac > 0.0 && ac < 0.15 * alone, "AC station {ac} W");
    let conv_in = c1.input_power_w + c2.input_power_w;
    assert!(
        ac > conv_in && ac < conv_in + 0.02e6,
        "MVDC cables lose little"
    );
    assert!(sol.balance.relative_error < 1e-9);
    assert!(sol.trains[0].voltage_v > 1650.0 && sol.trains[1].voltage_v < 1650.0);
}

#[test]
fn an_unfed_section_is_found() {
    // Only S1 at 0 m; an insulator at 3000 m leaves 3000-4000 m without a source.
    let ins = r#", "section_insulators": [{"id": "SI", "track": "T", "chainage_m": 3000}]"#;
    let net = single_track(&diode("S1", 0.0), ins);
    let sections = unfed_sections(&net);
    assert_eq!(sections, vec![vec![("T".to_string(), 3000.0, 4000.0)]]);
    assert!(unfed_sections(&single_track(&two_diodes(), "")).is_empty());
    // `railflow check` reports it.
    let mut p = crate::input::Problems::new();
    crate::input::Validate::validate(&net, &mut p);
    let got: Vec<String> = p
        .problems()
        .iter()
        .map(|x| format!("{}: {}", x.path, x.message))
        .collect();
    assert_eq!(
        got,
        ["electrical: contact line section T 3000-4000 m has no source: no substation feeds it"]
    );
    let mut p = crate::input::Problems::new();
    crate::input::Validate::validate(&single_track(&two_diodes(), ""), &mut p);
    assert!(p.is_empty());
}

#[test]
fn nodes_of_the_assembled_network_follow_the_trains() {
    let mut sys = SupplySystem::new(&single_track(&two_diodes(), ""), &[]).unwrap();
    let base = sys.base_node_count();
    let mut step = sys.workspace();
    sys.assemble(&[train(3000.0, 1e6), train(1000.0, 1e6)], &mut step)
        .unwrap();
    assert_eq!(step.net.node_count, base + 4);
    assert_eq!(step.injections[1].pos_node, base + 2);
    let branches = step.net.branches.len();
    // Reassembly with fewer trains reuses the buffers and drops the old segments.
    sys.assemble(&[train(2000.0, 1e6)], &mut step).unwrap();
    assert_eq!(step.net.node_count, base + 2);
    assert_eq!(step.net.branches.len(), branches - 2);
}

#[test]
fn feeding_zones_run_between_neighbouring_substations() {
    let net = double_track("[]");
    let sys = SupplySystem::new(&net, &[]).unwrap();
    let name = |track, x| sys.zone_names[sys.zone_of(track, x)].clone();
    assert_eq!(name(0, 2000.0), "S1..S2");
    assert_eq!(name(1, 3999.0), "S1..S2");
    assert_eq!(sys.zone_of(0, 2000.0), sys.zone_of(1, 100.0));
    assert_eq!(name(0, 4000.0), "S2..EU");
    // With S2 out, the zone runs from S1 to the end of the track.
    let sys = SupplySystem::new(&net, &["S2".into()]).unwrap();
    assert_eq!(sys.zone_names[sys.zone_of(0, 2000.0)], "S1..EU");
}

/// Reassembling from the previous step's train order (insertion sort, or the full sort
/// when it gives up) builds the same network as a system that sorts from scratch, as
/// trains creep along, coincide, jump, swap places in the list and come and go.
#[test]
fn reused_train_order_builds_the_same_network() {
    let template = SupplySystem::new(&single_track(&two_diodes(), ""), &[]).unwrap();
    let mut sys = template.clone();
    let mut step = sys.workspace();
    let mut rng = Rng(0x1234_5678_9ABC_DEF1);
    let mut xs: Vec<f64> = (0..12).map(|k| 300.0 * k as f64).collect();
    for _ in 0..500 {
        let r = rng.next();
        match r % 10 {
            0 => xs.push((r >> 8) as f64 % 4200.0 - 100.0),
            1 if xs.len() > 1 => {
                xs.remove((r >> 8) as usize % xs.len());
            }
            2 => {
                let (a, b) = ((r >> 8) as usize % xs.len(), (r >> 16) as usize % xs.len());
                xs.swap(a, b);
            }
            3 => {
                let k = (r >> 8) as usize % xs.len();
                xs[k] = 2000.0; // Coinciding trains, and a train at a feeding point.
                xs[0] = 4000.0;
            }
            4 => xs.reverse(),
            _ => {}
        }
        for x in &mut xs {
            *x += (rng.next() % 41) as f64 - 20.0;
        }
        let trains: Vec<TrainAt> = xs.iter().map(|&x| train(x, 1e6)).collect();
        sys.assemble(&trains, &mut step).unwrap();
        let mut fresh = template.clone();
        let mut want = fresh.workspace();
        fresh.assemble(&trains, &mut want).unwrap();
        assert_eq!(step.net, want.net);
        assert_eq!(step.injections, want.injections);
        assert_eq!(step.net.branches, merged_branches(&template, &trains));
    }
}

/// The branches of `sys` with `trains`, by the plain merge of fixed points and trains
/// that computes every segment (what `add_chain` gives with its precomputed segments).
fn merged_branches(sys: &SupplySystem, trains: &[TrainAt]) -> Vec<powerflow::Branch> {
    let base_nodes = sys.base_node_count();
    let mut net = sys.base().clone();
    let mut order: Vec<usize> = (0..trains.len()).collect();
    order.sort_by(|&a, &b| {
        (trains[a].track, trains[a].chainage_m)
            .partial_cmp(&(trains[b].track, trains[b].chainage_m))
            .unwrap()
    });
    for (ti, chain) in sys.chains.iter().enumerate() {
        let on_track: Vec<usize> = order
            .iter()
            .copied()
            .filter(|&k| trains[k].track == ti)
            .collect();
        let mut fixed = chain.points.iter().peekable();
        let mut movers = on_track.iter().peekable();
        let mut prev: Option<(f64, usize, usize)> = None;
        loop {
            let take_fixed = match (fixed.peek(), movers.peek()) {
                (None, None) => break,
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (Some(p), Some(&&k)) => {
                    p.chainage_m <= trains[k].chainage_m.clamp(chain.start_m, chain.end_m)
                }
            };
            let (x, low, high, rail) = if take_fixed {
                let p = fixed.next().unwrap();
                (p.chainage_m, p.contact_low, p.contact_high, p.rail)
            } else {
                let k = *movers.next().unwrap();
                let x = trains[k].chainage_m.clamp(chain.start_m, chain.end_m);
                let c = base_nodes + 2 * k;
                (x, c, c, c + 1)
            };
            if let Some((px, pc, pr)) = prev {
                let len_m = (x - px).max(MIN_SEGMENT_M);
                net.add_branch(pc, low, chain.contact_ohm_per_m * len_m);
                net.add_branch(pr, rail, chain.rail_ohm_per_m * len_m);
            }
            prev = Some((x, high, rail));
        }
    }
    net.branches
}

#[test]
fn insertion_sort_matches_the_standard_sort_or_gives_up() {
    let mut rng = Rng(0xDEAD_BEEF_0BAD_F00D);
    for n in [0, 1, 2, 5, 30] {
        for _ in 0..50 {
            let keys: Vec<u64> = (0..n).map(|_| rng.next() % 7).collect();
            let cmp = |a: &usize, b: &usize| keys[*a].cmp(&keys[*b]).then(a.cmp(b));
            let mut want: Vec<usize> = (0..n).collect();
            want.sort_by(cmp);
            let mut v: Vec<usize> = (0..n).rev().collect();
            if insertion_sort(&mut v, n * n, cmp) {
                assert_eq!(v, want);
            } else {
                panic!("n * n shifts are always enough");
            }
            let mut v: Vec<usize> = (0..n).rev().collect();
            if !insertion_sort(&mut v, 2, cmp) {
                // Gave up: still a permutation, which the full sort then finishes.
                v.sort_by(cmp);
            }
            assert_eq!(v, want);
        }
    }
}
