//! `railflow train` and `railflow schema` run as a user would (issue 2).

mod common;
use common::*;

#[test]
fn train_runs_the_seed_example_and_writes_every_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seed");
    let o = railflow(&[
        "train",
        "--supplement-percent",
        "8",
        "--out",
        path_str(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    for figure in [
        "running time",
        "top speed",
        "traction energy",
        "regenerated",
    ] {
        assert!(text.contains(figure), "{text}");
    }
    for file in [
        "trajectory.csv",
        "summary.json",
        "speed_time.svg",
        "traction_force.svg",
        "braking_force.svg",
        "power.svg",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let time = summary["running_time_s"].as_f64().unwrap();
    let flat = summary["flat_out_running_time_s"].as_f64().unwrap();
    assert!(
        time <= flat * 1.08 + 1e-9 && time > flat * 1.07,
        "{time} vs {flat}"
    );
    assert!(summary["stop_error_m"].as_f64().unwrap().abs() < 0.5);
    assert!(
        summary["pantograph_regenerated_energy_kwh"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for column in [
        "time_s",
        "chainage_m",
        "speed_kmh",
        "acceleration_m_s2",
        "mode",
        "tractive_force_kn",
        "electric_brake_force_kn",
        "friction_brake_force_kn",
        "running_resistance_kn",
        "curve_resistance_kn",
        "gradient_resistance_kn",
        "mechanical_power_kw",
        "electrical_power_kw",
    ] {
        assert!(
            header.split(',').any(|c| c == column),
            "{column} not in {header}"
        );
    }
    assert!(csv.contains(",coast,") && csv.contains(",brake,") && csv.contains(",accelerate,"));
}

#[test]
fn train_between_named_stations_on_the_hilly_track_with_the_metro() {
    let dir = tempfile::tempdir().unwrap();
    let o = railflow(&[
        "train",
        "rolling_stock/metro_4car_750v.json",
        "networks/hilly_test_track.json",
        "--from",
        "Hill",
        "--to",
        "South",
        "--dt",
        "0.5",
        "--out",
        path_str(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("Hill -> South"));
}

#[test]
fn an_unknown_station_is_named_with_the_known_ones() {
    let o = railflow(&["train", "--to", "Nowhere", "--out", "/nonexistent/never"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("Nowhere") && err.contains("A, B"), "{err}");
}

#[test]
fn usage_errors_exit_with_2() {
    let o = railflow(&["train", "--no-such-flag"]);
    assert_eq!(o.status.code(), Some(2));
    let o = railflow(&[
        "train",
        "--coast-from-m",
        "100",
        "--supplement-percent",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn committed_schemas_are_up_to_date() {
    let dir = tempfile::tempdir().unwrap();
    let o = railflow(&["schema", "--out", path_str(dir.path())]);
    assert!(o.status.success(), "{}", stderr(&o));
    for entry in std::fs::read_dir(dir.path()).unwrap() {
        let generated = entry.unwrap().path();
        let name = generated.file_name().unwrap();
        let committed = repo_root().join("schemas").join(name);
        assert_eq!(
            std::fs::read_to_string(&committed).unwrap_or_default(),
            std::fs::read_to_string(&generated).unwrap(),
            "schemas/{} is stale: run `cargo run -- schema`",
            name.to_string_lossy()
        );
    }
}
