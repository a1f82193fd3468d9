//! Running the scenarios of one shard in parallel, streaming each row to the part file as
//! it finishes, skipping scenarios already written, stopping cleanly on request.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use super::SweepError;
use super::parts::{PartWriter, ScenarioSet, Shard, list_parts, part_path, scan_part};
use super::plan::{Manifest, SweepPlan};
use super::row::{SUBSTATION_FIGURES, SYSTEM_FIGURES, columns, encode, figures, key};
use crate::study::run::{StudyError, run_loaded_study_with_cache};
use crate::traffic::legs::LegPlanCache;

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Results folder (`manifest.json`, `parts/`, then the merged outputs).
    pub out: PathBuf,
    /// Worker threads; `None` for rayon's default (all cores, or `RAYON_NUM_THREADS`).
    pub threads: Option<usize>,
    pub shard: Shard,
}

/// Where a running sweep is, reported after every scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Scenarios of the shard written, those of earlier runs included.
    pub done: u64,
    /// Scenarios in the shard.
    pub total: u64,
    /// Written by earlier runs (skipped now).
    pub resumed: u64,
    /// Of `done` in this run, those that failed.
    pub failed: u64,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunReport {
    pub part: PathBuf,
    pub shard: Shard,
    pub threads: usize,
    pub scenarios: u64,
    pub in_shard: u64,
    pub resumed: u64,
    pub ran: u64,
    pub failed: u64,
    /// Stopped on request before the shard was done.
    pub interrupted: bool,
}

/// The header row of `scenarios.csv` and of the part files.
pub fn header_row(manifest: &Manifest) -> Vec<u8> {
    encode(&manifest.columns)
}

/// Reads `dir/manifest.json`, if there is one.
pub fn read_manifest(dir: &Path) -> Result<Option<Manifest>, SweepError> {
    let path = dir.join("manifest.json");
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| SweepError::Part {
                path,
                reason: format!("not a sweep manifest: {e}"),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(SweepError::io(&path, e)),
    }
}

/// The row of scenario `s` (run now), with the leg plans shared through `leg_plans`.
pub fn scenario_row(
    plan: &SweepPlan,
    manifest: &Manifest,
    scenario: u64,
    leg_plans: &LegPlanCache,
) -> (Vec<u8>, bool) {
    let study = plan.scenario_study(scenario);
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        run_loaded_study_with_cache(study, &mut |_, _| {}, Some(leg_plans))
    }));
    let error = match &outcome {
        Ok(Ok(_)) => None,
        Ok(Err(e)) => Some(study_error(e)),
        Err(panic) => Some(format!(
            "panic: {}",
            panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default()
        )),
    };
    let mut cells = key(plan, scenario, error.as_deref());
    match &outcome {
        Ok(Ok(run)) => cells.extend(figures(
            &run.summary,
            &manifest.substations,
            manifest.rms_window_s,
        )),
        _ => cells.extend(
            (0..SYSTEM_FIGURES.len() + SUBSTATION_FIGURES.len() * manifest.substations.len())
                .map(|_| String::new()),
        ),
    }
    (encode(&cells), error.is_some())
}

fn study_error(e: &StudyError) -> String {
    let mut message = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(cause) = source {
        message.push_str(&format!(": {cause}"));
        source = cause.source();
    }
    message
}

/// Writes `dir/manifest.json` for `plan`, or checks that the one there is this sweep's.
pub fn prepare_dir(plan: &SweepPlan, dir: &Path) -> Result<Manifest, SweepError> {
    let substations = plan.manifest(Vec::new()).substations;
    let manifest = plan.manifest(columns(&substations));
    match read_manifest(dir)? {
        Some(found) if found.fingerprint != manifest.fingerprint => Err(SweepError::Foreign {
            path: dir.join("manifest.json"),
            found: found.fingerprint,
            expected: manifest.fingerprint,
        }),
        Some(found) if found == manifest => Ok(manifest),
        _ => {
            crate::report::write_json_atomic(&dir.join("manifest.json"), &manifest)?;
            Ok(manifest)
        }
    }
}

/// Runs the scenarios of `opts.shard` not yet in the part files under `opts.out`,
/// `progress` after each; returns early, keeping every finished row, once `stop` is set.
pub fn run_sweep(
    plan: &SweepPlan,
    opts: &SweepOptions,
    stop: &AtomicBool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<RunReport, SweepError> {
    let manifest = prepare_dir(plan, &opts.out)?;
    let header = header_row(&manifest);
    let total = manifest.scenarios;
    let shard = opts.shard;
    let own = part_path(&opts.out, shard);
    // Scenarios already written, in any part of this sweep (e.g. an earlier run with
    // another sharding).
    let mut done = ScenarioSet::new(total);
    let mut own_len = None;
    for path in list_parts(&opts.out.join("parts"))? {
        let scan = scan_part(&path, &manifest.fingerprint, &header, total, |s, _, _| {
            done.insert(s);
            Ok(())
        })?;
        if path == own {
            own_len = Some(scan.complete_len);
        }
    }
    let writer = PartWriter::open(&opts.out, shard, &manifest.fingerprint, &header, own_len)?;
    let in_shard = shard.len(total);
    let resumed = (0..in_shard)
        .filter(|&j| done.contains(shard.scenario(j)))
        .count() as u64;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .thread_name(|i| format!("sweep-{i}"))
        .build()
        .map_err(|e| SweepError::Threads(e.to_string()))?;
    let threads = pool.current_num_threads();
    let written = AtomicU64::new(resumed);
    let ran = AtomicU64::new(0);
    let failed = AtomicU64::new(0);
    let write_error: Mutex<Option<SweepError>> = Mutex::new(None);
    let halt = AtomicBool::new(false);
    progress(Progress {
        done: resumed,
        total: in_shard,
        resumed,
        failed: 0,
    });
    // Each worker takes the next scenario of the shard in index order (dynamic
    // scheduling: no worker idles while scenarios are left, whatever their cost, and an
    // interrupted run leaves roughly a prefix of the shard done).
    let next = AtomicU64::new(0);
    // Scenarios mostly differ in departures and delays, not in their leg plans.
    let leg_plans = LegPlanCache::new();
    let work = || {
        loop {
            if stop.load(Ordering::SeqCst) || halt.load(Ordering::SeqCst) {
                return;
            }
            let j = next.fetch_add(1, Ordering::SeqCst);
            if j >= in_shard {
                return;
            }
            let s = shard.scenario(j);
            if done.contains(s) {
                continue;
            }
            let (row, bad) = scenario_row(plan, &manifest, s, &leg_plans);
            if let Err(e) = writer.append(&row) {
                halt.store(true, Ordering::SeqCst);
                write_error
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .get_or_insert(e);
                return;
            }
            ran.fetch_add(1, Ordering::SeqCst);
            let f = failed.fetch_add(u64::from(bad), Ordering::SeqCst) + u64::from(bad);
            let d = written.fetch_add(1, Ordering::SeqCst) + 1;
            progress(Progress {
                done: d,
                total: in_shard,
                resumed,
                failed: f,
            });
        }
    };
    pool.scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|_| work());
        }
    });
    writer.sync()?;
    if let Some(e) = write_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let ran = ran.into_inner();
    Ok(RunReport {
        part: writer.path.clone(),
        shard,
        threads,
        scenarios: total,
        in_shard,
        resumed,
        ran,
        failed: failed.into_inner(),
        interrupted: resumed + ran < in_shard,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::run::{StudyRun, run_loaded_study};

    /// Scenarios sharing one leg-plan cache, in order, give exactly the summaries of
    /// uncached runs of their studies, also where the sweep changes the rolling stock
    /// (a crush-loaded variant: other plans, which a key missing the train would mix up).
    #[test]
    fn shared_leg_plans_change_no_result() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = tempfile::tempdir().unwrap();
        let base = root.join("rolling_stock/krri_emu_8car_1500v.json");
        let mut heavy: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&base).unwrap()).unwrap();
        for car in heavy["cars"].as_array_mut().unwrap() {
            car["passenger_load_t"] = serde_json::json!(20.8);
        }
        std::fs::write(dir.path().join("heavy.json"), heavy.to_string()).unwrap();
        let sweep = serde_json::json!({
            "name": "shared leg plans",
            "study": root.join("studies/metro_day.json"),
            "start": "07:00",
            "end": "07:05",
            "seed": 3,
            "common_random_numbers": true,
            "repetitions": 2,
            "headway": {"values_s": [150, 200]},
            "disturbances": [{"label": "jitter",
                "departure_jitter_s": {"exponential": {"mean_s": 20}}}],
            "rolling_stock": [
                {"label": "as built", "files": {"emu8": base}},
                {"label": "crush", "files": {"emu8": "heavy.json"}}
            ]
        });
        let path = dir.path().join("sweep.json");
        std::fs::write(&path, sweep.to_string()).unwrap();
        let plan = SweepPlan::load(&path).unwrap();
        assert_eq!(plan.scenarios(), 8);
        let cache = LegPlanCache::new();
        let summary = |run: StudyRun| serde_json::to_string(&run.summary).unwrap();
        let mut by_stock = Vec::new();
        for s in 0..plan.scenarios() {
            let cached =
                run_loaded_study_with_cache(plan.scenario_study(s), &mut |_, _| {}, Some(&cache));
            let fresh = run_loaded_study(plan.scenario_study(s), &mut |_, _| {});
            let (cached, fresh) = (summary(cached.unwrap()), summary(fresh.unwrap()));
            assert_eq!(cached, fresh, "scenario {s}");
            by_stock.push(cached);
        }
        // Scenario 4 is scenario 0 with the crush-loaded stock (the stock varies slowest;
        // common random numbers: the same delays).
        assert_ne!(by_stock[0], by_stock[4]);
        assert!(cache.len() >= 2);
    }
}
