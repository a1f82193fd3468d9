//! Benchmarks of the simulation beyond one power-flow step (issue 8):
//! - `dynamics_step`: one train's motion over one 1-s step (the seed EMU running the
//!   3.5 km seed section flat out, start to stop, divided by its steps);
//! - `reference_day`: the reference study (`studies/metro_day.json`: 20 h of a 24 km
//!   metro line at 1-s steps, 530 services, the power flow every step) end to end:
//!   loading, traffic, power flow, metrics and every output file.
//!
//! Run: `cargo bench --bench simulation`.

use divan::Bencher;
use railflow::dynamics::{DrivingPlan, TrackLookup, TrainMotion, TrainParams, kmh_to_ms};
use railflow::model::{RollingStock, TrackProfile};
use std::path::Path;

fn main() {
    divan::main();
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[divan::bench(sample_count = 200)]
fn dynamics_step(bencher: Bencher) {
    let stock = RollingStock::load(&root().join("rolling_stock/krri_emu_8car_1500v.json")).unwrap();
    let track = TrackProfile::load(&root().join("networks/seed_section.json")).unwrap();
    let params = TrainParams::from_stock(&stock);
    let lookup = TrackLookup::new(&track);
    let (from, to) = (track.stations[0].chainage_m, track.stations[1].chainage_m);
    let plan = DrivingPlan {
        stop_m: to,
        coast_from_m: None,
        remotor_below_ms: kmh_to_ms(30.0),
    };
    // Steps of one run, measured once outside the timing.
    let mut probe = TrainMotion::new(&params, &lookup, from, 0.0, plan.clone());
    let mut steps = 0u64;
    while probe.stopped_at_s().is_none() {
        probe.advance(1.0);
        steps += 1;
    }
    bencher
        .counter(divan::counter::ItemsCount::new(steps))
        .bench(|| {
            let mut m = TrainMotion::new(&params, &lookup, from, 0.0, plan.clone());
            while m.stopped_at_s().is_none() {
                m.advance(1.0);
            }
            divan::black_box(m.pos_m())
        });
}

#[divan::bench(sample_count = 3, sample_size = 1)]
fn reference_day(bencher: Bencher) {
    let out = tempfile::tempdir().unwrap();
    let study = root().join("studies/metro_day.json");
    bencher.bench(|| {
        let run = railflow::study::run::run_study(&study, &mut |_, _| {}).unwrap();
        railflow::study::run::write_study_outputs(&run, out.path()).unwrap();
        divan::black_box(run.summary.train_km)
    });
}
