//! `railflow run` on the shipped studies, as a user would run it (issue 3).

mod common;
use common::*;
use std::path::Path;

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// A study over the reference metro with `extra` members, written with absolute paths.
fn metro_variant(dir: &Path, extra: &str) -> std::path::PathBuf {
    let root = repo_root();
    let text = format!(
        r#"{{"name": "variant", "network": "{}", "timetable": "{}",
            "rolling_stock": {{"emu8": "{}"}}, "start": "07:00", "end": "09:00", {extra}}}"#,
        root.join("networks/metro_line_1500v.json").display(),
        root.join("timetables/metro_line_1500v_weekday.json")
            .display(),
        root.join("rolling_stock/krri_emu_8car_1500v.json")
            .display(),
    );
    let path = dir.join("variant.json");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn the_reference_day_keeps_its_timetable() {
    let dir = tempfile::tempdir().unwrap();
    let o = railflow(&["run", "--timings", "--out", path_str(dir.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("train sets needed"), "{}", stdout(&o));
    assert!(stdout(&o).contains("traffic") && stdout(&o).contains("output"));
    let s = summary(dir.path());
    assert_eq!(s["services_completed"], s["services_scheduled"]);
    assert!(s["services_scheduled"].as_u64().unwrap() > 500);
    assert_eq!(s["punctual_share"].as_f64(), Some(1.0));
    assert_eq!(s["conflicts"].as_u64(), Some(0));
    for file in [
        "services.csv",
        "conflicts.csv",
        "trajectory.csv",
        "train_graph.svg",
        "substations.csv",
        "trains.csv",
        "zones.csv",
        "voltage_envelope.csv",
        "substation_timeseries.csv",
        "load_duration.svg",
        "voltage_envelope.svg",
    ] {
        assert!(dir.path().join(file).is_file(), "{file}");
    }
    // Issue 5: the energy balance of the whole day closes to 1e-6 of the energy
    // delivered, and regeneration splits exactly into reused + returned + burned.
    let e = &s["electrical"]["energy"];
    let f = |k: &str| e[k].as_f64().unwrap_or_else(|| panic!("{k} in {e}"));
    assert!(f("balance_residual_relative").abs() < 1e-6, "{e}");
    let split = f("regen_reused_kwh") + f("regen_returned_kwh") + f("regen_burned_kwh");
    assert!((split - f("regen_offered_kwh")).abs() <= 1e-9 * f("regen_offered_kwh"));
    assert!(
        f("regen_burned_kwh") > 0.0 && f("regen_returned_kwh") == 0.0,
        "diodes: {e}"
    );
    // Every substation is rated and assessed.
    let subs = s["electrical"]["substations"].as_array().unwrap();
    assert_eq!(subs.len(), 10);
    assert!(subs.iter().all(|x| x["rating"]["pass"].is_boolean()));
    // The busbar current is the sum of the feeder currents, so the feeders' net energy
    // adds up to the substation's.
    for x in subs {
        let net = x["power"]["net_energy_kwh"].as_f64().unwrap();
        let feeders: f64 = x["feeders"]
            .as_array()
            .unwrap()
            .iter()
            .map(|fd| {
                fd["energy_delivered_kwh"].as_f64().unwrap()
                    - fd["energy_returned_kwh"].as_f64().unwrap()
            })
            .sum();
        assert!(
            (feeders - net).abs() < 1e-6 * net.abs(),
            "{}: {feeders} vs {net}",
            x["id"]
        );
    }
    assert!(stdout(&o).contains("verdict") && stdout(&o).contains("regeneration"));
}

#[test]
fn an_injected_delay_shows_in_the_conflict_and_punctuality_report() {
    let dir = tempfile::tempdir().unwrap();
    let study = metro_variant(
        dir.path(),
        r#""delays": [{"service": "UP-28", "station": "UNI", "extra_dwell_s": 240}]"#,
    );
    let out = dir.path().join("out");
    let o = railflow(&["run", path_str(&study), "--out", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let conflicts = std::fs::read_to_string(out.join("conflicts.csv")).unwrap();
    assert!(
        conflicts.lines().any(|l| l.starts_with("UP-29,UP-28,")),
        "{conflicts}"
    );
    let s = summary(&out);
    assert!(s["max_terminal_delay_s"].as_f64().unwrap() > 100.0);
    assert!(s["punctual_share"].as_f64().unwrap() < 1.0);
    let services = std::fs::read_to_string(out.join("services.csv")).unwrap();
    let uni = services
        .lines()
        .find(|l| l.starts_with("UP-28,") && l.contains(",UNI,"))
        .unwrap();
    // Column 9 is departure_delay_s.
    let delay: f64 = uni.split(',').nth(9).unwrap().parse().unwrap();
    assert!((delay - 240.0).abs() < 1.0, "{uni}");
}

#[test]
fn fixed_block_signalling_runs_the_peak() {
    let dir = tempfile::tempdir().unwrap();
    let study = metro_variant(
        dir.path(),
        r#""separation": {"fixed_block": {"block_length_m": 600, "aspects": 3}}"#,
    );
    let out = dir.path().join("out");
    let o = railflow(&["run", path_str(&study), "--out", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    assert!(s["services_completed"].as_u64().unwrap() > 60, "{s}");
}

#[test]
fn the_branch_line_study_runs() {
    let dir = tempfile::tempdir().unwrap();
    let o = railflow(&[
        "run",
        "studies/tram_branch.json",
        "--out",
        path_str(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(dir.path());
    assert_eq!(s["services_completed"], s["services_scheduled"]);
}

#[test]
fn a_bad_study_reference_is_reported_in_its_file() {
    let dir = tempfile::tempdir().unwrap();
    let study = metro_variant(
        dir.path(),
        r#""separation": {"fixed_block": {"block_length_m": -5, "aspects": 3}}"#,
    );
    let o = railflow(&[
        "run",
        path_str(&study),
        "--out",
        path_str(&dir.path().join("o")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("variant.json:") && err.contains("separation.fixed_block.block_length_m"),
        "{err}"
    );
    assert!(!dir.path().join("o").exists(), "a failed run wrote results");
}

#[test]
fn a_failed_run_leaves_earlier_results_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = railflow(&["run", "studies/tram_branch.json", "--out", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read(out.join("summary.json")).unwrap();
    let bad = metro_variant(
        dir.path(),
        r#""delays": [{"service": "NOPE-1", "station": "UNI", "extra_dwell_s": 10}]"#,
    );
    let o = railflow(&["run", path_str(&bad), "--out", path_str(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("NOPE-1"), "{}", stderr(&o));
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), before);
}
