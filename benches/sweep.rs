//! Scaling of `railflow sweep`: the same 64 short scenarios (2 headways x 32 repetitions
//! with random departure jitter and dwell scatter, 10 min of the reference line's morning
//! peak each) on 1 and 2 worker threads. `cargo bench --bench sweep`.
//!
//! divan times the three 1-thread samples before the three 2-thread ones, so on a shared
//! machine a change of load between them enters the ratio; after divan's table the bench
//! also times interleaved pairs (1 thread, then 2) and prints their medians and ratio.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use railflow::study::sweep::{Shard, SweepOptions, SweepPlan, run_sweep};

/// Interleaved (1 thread, 2 threads) pairs timed after divan's samples.
const PAIRS: usize = 7;

fn main() {
    divan::main();
    if !std::env::args().any(|a| a == "--list" || a == "--test") {
        interleaved_pairs();
    }
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    x[x.len() / 2]
}

fn interleaved_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let plan = plan(dir.path());
    let time = |run: usize, threads: usize| {
        let opts = SweepOptions {
            out: dir.path().join(format!("pair-{run}-{threads}")),
            threads: Some(threads),
            shard: Shard::WHOLE,
        };
        let clock = Instant::now();
        let report = run_sweep(&plan, &opts, &AtomicBool::new(false), &|_| {}).unwrap();
        assert_eq!(report.ran, 64);
        clock.elapsed().as_secs_f64()
    };
    let (mut one, mut two, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    for run in 0..PAIRS {
        let (t1, t2) = (time(run, 1), time(run, 2));
        println!(
            "pair {run}: 1 thread {t1:.3} s, 2 threads {t2:.3} s, {:.2}x",
            t1 / t2
        );
        one.push(t1);
        two.push(t2);
        ratios.push(t1 / t2);
    }
    let (m1, m2) = (median(one), median(two));
    println!(
        "{PAIRS} interleaved pairs: medians 1 thread {m1:.3} s, 2 threads {m2:.3} s, {:.2}x; \
         median of the pairs' ratios {:.2}x",
        m1 / m2,
        median(ratios)
    );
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
