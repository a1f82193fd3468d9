//! The electrical network through the real CLI (issue 4): `railflow snapshot` on the
//! shipped metro line, and the errors of bad electrical data (issue 7).

mod common;
use common::*;

const METRO: &str = "networks/metro_line_1500v.json";

fn snapshot_json(dir: &std::path::Path, trains: &str) -> std::path::PathBuf {
    let path = dir.join("snap.json");
    std::fs::write(
        &path,
        format!(r#"{{"name": "test", "trains": [{trains}]}}"#),
    )
    .unwrap();
    path
}

#[test]
fn the_shipped_snapshot_solves_and_balances() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snap_result.json");
    let o = railflow(&[
        "snapshot",
        METRO,
        "snapshots/metro_peak_cluster.json",
        "--out",
        path_str(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("SS06") && text.contains("out_of_service"),
        "{text}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let trains = r["trains"].as_array().unwrap();
    assert_eq!(trains.len(), 5);
    for t in trains {
        let v = t["voltage_v"].as_f64().unwrap();
        let p = t["requested_kw"].as_f64().unwrap();
        // Motoring trains sag below the no-load voltage, the braking one rises above
        // the busbars near it.
        if p > 0.0 {
            assert!(v < 1600.0 && v > 1000.0, "{t}");
        }
    }
    // Power balance: what substations deliver at their busbars = trains + conductors.
    let subs: f64 = r["substations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["power_kw"].as_f64().unwrap())
        .sum();
    let got: f64 = trains
        .iter()
        .map(|t| t["delivered_kw"].as_f64().unwrap())
        .sum();
    let conductors = r["losses"]["conductor_kw"].as_f64().unwrap();
    assert!(
        (subs - got - conductors).abs() < 1e-6 * subs,
        "{subs} vs {got} + {conductors}"
    );
    assert!(r["max_kcl_residual_a"].as_f64().unwrap() < 1e-3);
    let nodes = r["nodes"].as_array().unwrap();
    assert!(nodes.iter().any(|n| n["what"] == "train UP-A pantograph"));
}

#[test]
fn heavier_demand_lowers_the_voltage_and_collapse_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let one = snapshot_json(
        dir.path(),
        r#"{"id": "A", "track": "UP1", "chainage_m": 7000, "power_kw": 3000}"#,
    );
    let o = railflow(&[
        "snapshot",
        METRO,
        path_str(&one),
        "--out",
        path_str(&dir.path().join("a.json")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("a.json")).unwrap()).unwrap();
    let va = a["trains"][0]["voltage_v"].as_f64().unwrap();
    // 40 MW at one point is far beyond what two 1650 V substations 2.6 km apart can
    // deliver: the trains derate towards Umin1 (1000 V) and the shortfall is reported.
    let many: Vec<String> = (0..10)
        .map(|k| {
            format!(r#"{{"id": "T{k}", "track": "UP1", "chainage_m": 7000, "power_kw": 4000}}"#)
        })
        .collect();
    let heavy = snapshot_json(dir.path(), &many.join(","));
    let o = railflow(&[
        "snapshot",
        METRO,
        path_str(&heavy),
        "--out",
        path_str(&dir.path().join("b.json")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("b.json")).unwrap()).unwrap();
    let vb = b["trains"][0]["voltage_v"].as_f64().unwrap();
    assert!(vb < va && vb < 1250.0, "{vb} vs {va}");
    let unserved: f64 = b["trains"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["unserved_kw"].as_f64().unwrap())
        .sum();
    assert!(unserved > 1000.0, "unserved {unserved} kW");
}

#[test]
fn a_snapshot_off_the_network_names_file_path_and_track() {
    let dir = tempfile::tempdir().unwrap();
    let bad = snapshot_json(
        dir.path(),
        r#"{"id": "A", "track": "UP1", "chainage_m": 7000, "power_kw": 3000},
           {"id": "B", "track": "UP9", "chainage_m": 100, "power_kw": 3000},
           {"id": "C", "track": "DN1", "chainage_m": 99999, "power_kw": 3000}"#,
    );
    let o = railflow(&["snapshot", METRO, path_str(&bad)]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("snap.json:") && err.contains("trains[1].track"),
        "{err}"
    );
    assert!(
        err.contains("\"UP9\"") && err.contains("must be the id of a track"),
        "{err}"
    );
    assert!(
        err.contains("trains[2].chainage_m") && err.contains("must be on track DN1"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

/// The metro network with `edit` applied to its JSON value, written to a temp file.
fn metro_variant(
    dir: &std::path::Path,
    edit: impl FnOnce(&mut serde_json::Value),
) -> std::path::PathBuf {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo_root().join(METRO)).unwrap()).unwrap();
    edit(&mut v);
    let path = dir.join("metro_variant.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    path
}

#[test]
fn bad_electrical_data_is_reported_with_paths() {
    let dir = tempfile::tempdir().unwrap();
    let path = metro_variant(dir.path(), |v| {
        let el = &mut v["electrical"];
        el["contact_line_ohm_per_km"] = serde_json::json!(-0.03);
        let s = &mut el["substations"][2];
        s["feeders"][0]["track"] = serde_json::json!("UP7");
        s["feeders"][1]["chainage_m"] = serde_json::json!(30000);
        el["substations"][3]["id"] = serde_json::json!("SS01");
        el["substations"][4]["supply"] = serde_json::json!({"reversible": {
            "no_load_v": 1650, "internal_resistance_ohm": 0.025, "inverter_start_v": 1600,
            "inverter_max_power_kw": 2000, "inverter_efficiency": 1.2}});
        el["ties"][0]["between"][1]["track"] = serde_json::json!("XX");
    });
    let o = railflow(&["check", path_str(&path)]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    for expected in [
        "electrical.contact_line_ohm_per_km: must be > 0",
        "electrical.substations[2].feeders[0].track: must be the id of a track",
        "electrical.substations[2].feeders[1].chainage_m: must be on track DN1",
        "electrical.substations[3].id: must be unique among electrical ids",
        "electrical.substations[4].supply.reversible.inverter_start_v: must be at least no_load_v",
        "electrical.substations[4].supply.reversible.inverter_efficiency: must be in (0, 1]",
        "electrical.ties[0].between[1].track: must be the id of a track",
    ] {
        assert!(err.contains(expected), "missing {expected:?} in\n{err}");
    }
    assert!(err.contains("metro_variant.json:"), "{err}");
}

#[test]
fn a_section_without_a_source_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    // Open insulators on both tracks past the last substation cut off the east end.
    let path = metro_variant(dir.path(), |v| {
        v["electrical"]["section_insulators"] = serde_json::json!([
            {"id": "SI-UP", "track": "UP2", "chainage_m": 24100},
            {"id": "SI-DN", "track": "DN2", "chainage_m": 24100}
        ]);
    });
    let o = railflow(&["check", path_str(&path)]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("has no source") && err.contains("UP2 24100-24200 m"),
        "{err}"
    );
}

#[test]
fn an_unknown_outage_in_a_study_is_reported_in_the_study() {
    let dir = tempfile::tempdir().unwrap();
    let study = metro_study(
        dir.path(),
        "outage",
        "07:00:00",
        "07:10:00",
        r#""outages": ["SS05", "SS55"]"#,
    );
    let o = railflow(&["check", path_str(&study)]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("outage.json:") && err.contains("outages[1]"),
        "{err}"
    );
    assert!(err.contains("\"SS55\""), "{err}");
}

#[test]
fn the_seed_train_sags_below_1500_v_motoring_and_rises_above_regenerating() {
    // Seed paper figures 11 and 12 (studies/seed_single_train.json).
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seed");
    let o = railflow(&[
        "run",
        "studies/seed_single_train.json",
        "--out",
        path_str(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("train_supply.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (v, req) = (col("voltage_v"), col("requested_kw"));
    let (mut motoring, mut braking) = (0, 0);
    for line in lines {
        let f: Vec<f64> = line
            .split(',')
            .enumerate()
            .filter(|(i, _)| *i == v || *i == req)
            .map(|(_, x)| x.parse().unwrap())
            .collect();
        let (volts, kw) = if v < req { (f[0], f[1]) } else { (f[1], f[0]) };
        if kw > 500.0 {
            motoring += 1;
            assert!(volts < 1500.0, "motoring at {kw} kW, {volts} V");
        } else if kw < -500.0 {
            braking += 1;
            assert!(volts > 1500.0, "regenerating at {kw} kW, {volts} V");
        }
    }
    assert!(
        motoring > 30 && braking > 10,
        "{motoring} motoring, {braking} braking steps"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let e = &s["electrical"]["energy"];
    assert!(
        e["balance_residual_relative"].as_f64().unwrap().abs() < 1e-9,
        "{e}"
    );
    // Reversible substations take back what the single train regenerates.
    assert!(e["regen_returned_kwh"].as_f64().unwrap() > 5.0, "{e}");
    for plot in [
        "train_power.svg",
        "pantograph_voltage.svg",
        "load_duration.svg",
    ] {
        assert!(out.join(plot).exists(), "{plot}");
    }
}

#[test]
fn compare_lists_what_changes_between_two_results() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let o = railflow(&[
        "run",
        "studies/seed_single_train.json",
        "--out",
        path_str(&a),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The same study with diode substations: nothing is returned, everything burned.
    let net: String = std::fs::read_to_string(repo_root().join("networks/seed_line_1500v.json"))
        .unwrap()
        .replace(
            r#""reversible": { "no_load_v": 1500, "internal_resistance_ohm": 0.03, "inverter_start_v": 1520, "inverter_max_power_kw": 3000, "inverter_efficiency": 0.95 }"#,
            r#""diode": { "no_load_v": 1500, "internal_resistance_ohm": 0.03 }"#,
        );
    assert!(net.contains("diode"));
    std::fs::write(dir.path().join("net.json"), net).unwrap();
    let root = repo_root();
    let study = std::fs::read_to_string(root.join("studies/seed_single_train.json"))
        .unwrap()
        .replace(
            "../networks/seed_line_1500v.json",
            &dir.path().join("net.json").display().to_string(),
        )
        .replace("../timetables/", &format!("{}/timetables/", root.display()))
        .replace(
            "../rolling_stock/",
            &format!("{}/rolling_stock/", root.display()),
        );
    std::fs::write(dir.path().join("study.json"), study).unwrap();
    let b = dir.path().join("b");
    let o = railflow(&[
        "run",
        path_str(&dir.path().join("study.json")),
        "--out",
        path_str(&b),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = railflow(&["compare", path_str(&a), path_str(&b)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let line = |key: &str| {
        text.lines()
            .find(|l| l.starts_with(key))
            .unwrap_or_else(|| panic!("{key} missing in\n{text}"))
            .to_string()
    };
    assert!(line("electrical.energy.regen_returned_kwh ").contains("-100.0 %"));
    assert!(line("electrical.substations[SS-W].kind").contains("diode"));
    line("electrical.energy.regen_burned_kwh ");
    // A result compared with itself has no differences.
    let o = railflow(&["compare", path_str(&a), path_str(&a)]);
    assert!(stdout(&o).contains("no differences"));
}

/// A study of the reference line from `start` to `end` with `extra` members, written as
/// `dir/<name>.json`.
fn metro_study(
    dir: &std::path::Path,
    name: &str,
    start: &str,
    end: &str,
    extra: &str,
) -> std::path::PathBuf {
    let root = repo_root();
    let study = dir.join(format!("{name}.json"));
    std::fs::write(
        &study,
        format!(
            r#"{{"name": "{name}", "network": "{}", "timetable": "{}",
                "rolling_stock": {{"emu8": "{}"}}, "start": "{start}", "end": "{end}",
                {extra}}}"#,
            root.join(METRO).display(),
            root.join("timetables/metro_line_1500v_weekday.json")
                .display(),
            root.join("rolling_stock/krri_emu_8car_1500v.json")
                .display()
        ),
    )
    .unwrap();
    study
}

/// The reference line for a quarter of an hour, plotting `plot_services` (issue 5: the
/// pantograph voltage of selected trains).
fn plot_study(dir: &std::path::Path, plot_services: &str) -> std::path::PathBuf {
    let extra = format!(r#""outputs": {{"plot_services": [{plot_services}]}}"#);
    metro_study(dir, "plot", "07:40:00", "07:55:00", &extra)
}

#[test]
fn plot_services_are_the_trains_drawn_at_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let study = plot_study(dir.path(), r#""UP-35", "DN-36""#);
    let out = dir.path().join("out");
    let o = railflow(&["run", path_str(&study), "--out", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let voltage = std::fs::read_to_string(out.join("pantograph_voltage.svg")).unwrap();
    assert!(voltage.contains("Pantograph voltage of UP-35, DN-36"));
    // One legend entry per train, besides the title.
    for id in ["UP-35", "DN-36"] {
        assert_eq!(voltage.matches(id).count(), 2, "{id}");
    }
    // No trajectory sampling in this study: the chosen trains are traced every step.
    assert!(!out.join("train_supply.csv").exists());
    let power = std::fs::read_to_string(out.join("train_power.svg")).unwrap();
    for series in ["UP-35 requested", "DN-36 delivered / fed"] {
        assert!(power.contains(series), "{series}");
    }

    // Without a choice: the lowest-voltage train's voltage; its power needs samples.
    let study = plot_study(dir.path(), "");
    let out = dir.path().join("default");
    let o = railflow(&["run", path_str(&study), "--out", path_str(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let voltage = std::fs::read_to_string(out.join("pantograph_voltage.svg")).unwrap();
    assert!(voltage.contains("(lowest minimum)"));
    assert!(!out.join("train_power.svg").exists());
}

#[test]
fn plot_services_unknown_or_outside_the_window_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let study = plot_study(dir.path(), r#""UP-35", "XX-1", "UP-60""#);
    let o = railflow(&["check", path_str(&study)]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(err.contains("plot.json:"), "{err}");
    assert!(
        err.contains("outputs.plot_services[1]") && err.contains("\"XX-1\""),
        "{err}"
    );
    assert!(
        err.contains("outputs.plot_services[2]")
            && err.contains("UP-60 departs at 08:50:00, outside the study's window"),
        "{err}"
    );
    assert!(!err.contains("plot_services[0]"), "{err}");
}
