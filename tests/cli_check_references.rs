//! `railflow check` on a study whose files do not fit together (issue 7): references that
//! do not resolve, times out of order, negative dwell, routes that do not connect, duty
//! classes that are not monotone. Each message names the file, the JSON path and the
//! problem.

mod common;
use common::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn read(rel: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(repo_root().join(rel)).unwrap()).unwrap()
}

fn write(dir: &Path, name: &str, v: &Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
    p
}

/// A copy of the reference study using the given timetable and network files.
fn study(dir: &Path, timetable: &Path, network: &Path) -> PathBuf {
    let s = json!({
        "name": "broken", "network": network, "timetable": timetable,
        "rolling_stock": {"emu8": repo_root().join("rolling_stock/krri_emu_8car_1500v.json")},
        "start": "07:00:00", "end": "08:00:00"
    });
    write(dir, "study.json", &s)
}

fn check_fails(path: &Path) -> String {
    let o = railflow(&["check", path_str(path)]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn timetable_problems_are_reported_in_the_timetable() {
    let dir = tempfile::tempdir().unwrap();
    let mut tt = read("timetables/metro_line_1500v_weekday.json");
    let p = &mut tt["patterns"][0];
    p["stops"][1]["station"] = json!("XYZ");
    p["stops"][2]["dwell_s"] = json!(-5);
    p["periods"][1]["to"] = json!("06:00:00");
    tt["patterns"][1]["rolling_stock"] = json!("tram9");
    let tt = write(dir.path(), "tt.json", &tt);
    let net = repo_root().join("networks/metro_line_1500v.json");
    let err = check_fails(&study(dir.path(), &tt, &net));
    for expected in [
        "tt.json:",
        "patterns[0].stops[1].station",
        "\"XYZ\"",
        "patterns[0].stops[2].dwell_s",
        "patterns[0].periods[1].to",
        "patterns[1].rolling_stock",
        "\"tram9\"",
    ] {
        assert!(err.contains(expected), "missing {expected:?} in\n{err}");
    }
}

#[test]
fn a_route_over_tracks_that_do_not_connect_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let mut tt = read("timetables/metro_line_1500v_weekday.json");
    // UP1 then DN2: DN2 does not continue UP1 in its running direction.
    tt["patterns"][0]["route"] = json!(["UP1", "DN2"]);
    let tt = write(dir.path(), "tt.json", &tt);
    let net = repo_root().join("networks/metro_line_1500v.json");
    let err = check_fails(&study(dir.path(), &tt, &net));
    assert!(
        err.contains("tt.json:") && err.contains("patterns[0].route"),
        "{err}"
    );
}

#[test]
fn duty_classes_that_are_not_monotone_and_unknown_classes_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let mut net = read("networks/metro_line_1500v.json");
    net["electrical"]["duty_classes"] = json!([{
        "name": "odd",
        "levels": [{"load_pct": 100}, {"load_pct": 200, "duration_s": 7200},
                   {"load_pct": 150, "duration_s": 60}]
    }]);
    net["electrical"]["substations"][0]["duty_class"] = json!("odd");
    net["electrical"]["substations"][1]["duty_class"] = json!("VII");
    let path = write(dir.path(), "net.json", &net);
    let err = check_fails(&path);
    assert!(
        err.contains("net.json:") && err.contains("electrical.duty_classes[0].levels[2].load_pct"),
        "{err}"
    );
    assert!(err.contains("not monotone"), "{err}");
    assert!(
        err.contains("electrical.substations[1].duty_class") && err.contains("\"VII\""),
        "{err}"
    );
}
