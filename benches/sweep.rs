//! Scaling of `railflow sweep`: the same 64 short scenarios (2 headways x 32 repetitions
//! with random departure jitter and dwell scatter, 10 min of the reference line's morning
//! peak each) on 1 and 2 worker threads. `cargo bench --bench sweep`.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use railflow::study::sweep::{Shard, SweepOptions, SweepPlan, run_sweep};

fn main() {
    divan::main();
}

fn plan(dir: &std::path::Path) -> SweepPlan {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = format!(
        r#"{{"name": "bench", "study": "{}", "start": "07:00", "end": "07:10",
            "seed": 1, "repetitions": 32, "headway": {{"values_s": [150, 200]}},
            "disturbances": [{{"label": "d",
              "departure_jitter_s": {{"exponential": {{"mean_s": 20}}}},
              "dwell": [{{"stations": ["ORC", "MIL", "ESH", "PIN"],
                          "extra_dwell_s": {{"lognormal": {{"mean_s": 8, "std_s": 8}}}}}}]}}]}}"#,
        root.join("studies/metro_day.json").display()
    );
    let path = dir.join("bench_sweep.json");
    std::fs::write(&path, text).unwrap();
    let plan = SweepPlan::load(&path).unwrap();
    assert_eq!(plan.scenarios(), 64);
    plan
}

#[divan::bench(args = [1, 2], sample_count = 3, sample_size = 1)]
fn sweep_64_scenarios(bencher: divan::Bencher, threads: usize) {
    let dir = tempfile::tempdir().unwrap();
    let plan = plan(dir.path());
    let mut run = 0;
    bencher
        .with_inputs(|| {
            run += 1;
            SweepOptions {
                out: dir.path().join(format!("out-{threads}-{run}")),
                threads: Some(threads),
                shard: Shard::WHOLE,
            }
        })
        .bench_local_refs(|opts| {
            let report = run_sweep(&plan, opts, &AtomicBool::new(false), &|_| {}).unwrap();
            assert_eq!(report.ran, 64);
        });
}
