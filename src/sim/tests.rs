//! The coupled traffic and power-flow run on the reference metro line (issue 4).

use super::*;
use crate::model::{Network, SupplySpec};
use crate::study::run::traffic_settings;
use crate::traffic::graph::{LoadedStudy, NetworkGraph};
use crate::traffic::sim::{TrafficResult, simulate_traffic_with_progress};
use std::path::Path;

fn metro_study() -> LoadedStudy {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/metro_day.json");
    LoadedStudy::load(&path).unwrap()
}

/// Runs 07:30-08:00 (peak, 2.5 min headway) on `network` with its supply solved.
fn peak_run(
    study: &LoadedStudy,
    network: &Network,
    outages: &[&str],
) -> (TrafficResult, ElectricalSupply) {
    let graph = NetworkGraph::new(network).unwrap();
    let stock = study.train_params();
    let mut settings = traffic_settings(&study.study);
    settings.start_s = 7.5 * 3600.0;
    settings.end_s = 8.0 * 3600.0;
    settings.trajectory_interval_s = None;
    let outages: Vec<String> = outages.iter().map(|s| s.to_string()).collect();
    let system = SupplySystem::new(network, &outages).unwrap();
    let services = study.timetable.services().len();
    let mut supply = ElectricalSupply::new(system, &stock, services);
    let result = simulate_traffic_with_progress(
        &graph,
        &study.timetable,
        &stock,
        &settings,
        Some(&mut supply),
        &mut |_, _| {},
    )
    .unwrap();
    (result, supply)
}

fn assert_balanced(e: &EnergyBook) {
    let delivered = e.source_j + e.regen_fed_j;
    assert!(delivered > 1e9, "a peak half hour moves GJ");
    let residual = e.residual_j() + e.kcl_residual_j;
    assert!(
        residual.abs() < 1e-9 * delivered,
        "energy balance residual {residual} J of {delivered} J"
    );
}

/// Sum over services of their arrival delays at every stop reached (s).
fn total_arrival_delay_s(r: &TrafficResult) -> f64 {
    r.services
        .iter()
        .flat_map(|s| s.stops.iter().filter_map(|st| st.arrival_delay_s()))
        .sum()
}

fn train_km(r: &TrafficResult) -> f64 {
    r.services.iter().map(|s| s.distance_m).sum::<f64>() / 1e3
}

#[test]
fn a_weak_supply_slows_the_trains_and_the_energy_still_balances() {
    let study = metro_study();
    let (strong, strong_supply) = peak_run(&study, &study.network, &[]);
    // Only the two terminal substations left: long feeding distances.
    let outages = [
        "SS02", "SS03", "SS04", "SS05", "SS06", "SS07", "SS08", "SS09",
    ];
    let (weak, weak_supply) = peak_run(&study, &study.network, &outages);
    let (s, w) = (&strong_supply.record, &weak_supply.record);
    assert_balanced(&s.energy);
    assert_balanced(&w.energy);
    // On the strong network nearly everything asked for is delivered.
    assert!(s.energy.unserved_j < 1e-3 * s.energy.traction_j);
    // On the weak one the trains see low voltage and get less than they ask for ...
    let min_v = |r: &SupplyRecord| {
        r.trains
            .iter()
            .filter(|t| t.steps > 0)
            .map(|t| t.min_voltage_v)
            .fold(f64::INFINITY, f64::min)
    };
    assert!(min_v(w) < min_v(s) - 100.0, "{} vs {}", min_v(w), min_v(s));
    assert!(w.energy.unserved_j > 0.01 * w.energy.traction_j);
    // ... and so accelerate less: they arrive later and cover less ground in the
    // same half hour.
    let (ds, dw) = (total_arrival_delay_s(&strong), total_arrival_delay_s(&weak));
    assert!(dw > ds + 60.0, "weak {dw} s vs strong {ds} s");
    assert!(train_km(&weak) < train_km(&strong));
    // Conductor losses grow with the feeding distance.
    assert!(w.energy.conductor_loss_j > 1.5 * s.energy.conductor_loss_j);
}

#[test]
fn reversible_substations_return_energy_that_diodes_burn() {
    let study = metro_study();
    let (_, diode) = peak_run(&study, &study.network, &[]);
    let mut net = study.network.clone();
    for s in &mut net.electrical.as_mut().unwrap().substations {
        s.supply = SupplySpec::Reversible {
            no_load_v: 1650.0,
            internal_resistance_ohm: 0.025,
            inverter_start_v: 1700.0,
            inverter_max_power_kw: 3000.0,
            inverter_efficiency: 0.95,
        };
    }
    let (_, reversible) = peak_run(&study, &net, &[]);
    let (d, r) = (&diode.record.energy, &reversible.record.energy);
    assert_balanced(d);
    assert_balanced(r);
    assert_eq!(d.returned_j, 0.0);
    assert!(
        r.returned_j > 0.02 * r.regen_offered_j(),
        "returned {} J",
        r.returned_j
    );
    assert!(
        r.burned_j < 0.5 * d.burned_j,
        "burned {} vs {} J",
        r.burned_j,
        d.burned_j
    );
    // The trains brake the same way, so they offer about the same regenerated energy.
    let offered = (r.regen_offered_j() - d.regen_offered_j()).abs() / d.regen_offered_j();
    assert!(offered < 0.02, "offered differs by {offered}");
}

#[test]
fn network_and_train_energies_agree() {
    // The supply books each step at its start; the train model integrates within the
    // step. Over a half hour of peak the two agree closely.
    let study = metro_study();
    let (result, supply) = peak_run(&study, &study.network, &[]);
    let rec = &supply.record;
    let network_drawn: f64 = rec.trains.iter().map(|t| t.delivered_j).sum();
    let network_offered: f64 = rec.trains.iter().map(|t| t.regen_offered_j).sum();
    assert!((rec.energy.traction_j - network_drawn).abs() < 1e-6 * network_drawn);
    let train_drawn: f64 = result
        .services
        .iter()
        .map(|s| s.energy.pantograph_drawn_j)
        .sum();
    let train_fed: f64 = result
        .services
        .iter()
        .map(|s| s.energy.pantograph_returned_j)
        .sum();
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    // Measured: 1.0 % (drawn) and 0.1 % (fed) at 1-s steps.
    assert!(
        rel(network_drawn, train_drawn) < 0.03,
        "{network_drawn} vs {train_drawn}"
    );
    assert!(
        rel(network_offered, train_fed) < 0.01,
        "{network_offered} vs {train_fed}"
    );
}
