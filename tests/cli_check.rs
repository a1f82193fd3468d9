//! `railflow check` and input errors through the real CLI (issues 2 and 7): every error
//! names the file, line:column, the JSON path and the problem; nothing panics.

mod common;
use common::*;
use std::path::PathBuf;

const STOCK: &str = include_str!("../rolling_stock/krri_emu_8car_1500v.json");
const TRACK: &str = include_str!("../networks/hilly_test_track.json");

/// Writes `text` as `name` in a fresh temporary folder.
fn bad_file(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

/// Runs `check` on one file and returns stderr, asserting exit code 1 and no panic.
fn check_fails(name: &str, text: &str) -> String {
    let (_dir, path) = bad_file(name, text);
    let o = railflow(&["check", path_str(&path)]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(name), "file name missing: {err}");
    err
}

#[test]
fn every_shipped_input_file_checks() {
    let mut files = shipped_json("rolling_stock");
    files.extend(shipped_json("networks"));
    files.extend(shipped_json("timetables"));
    files.extend(shipped_json("studies"));
    files.extend(shipped_json("snapshots"));
    assert!(files.len() >= 4);
    let args: Vec<&str> = std::iter::once("check")
        .chain(files.iter().map(|p| path_str(p)))
        .collect();
    let o = railflow(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        stdout(&o).lines().filter(|l| l.starts_with("ok: ")).count(),
        files.len()
    );
}

#[test]
fn negative_mass_names_file_line_column_and_path() {
    let text = STOCK.replacen("\"tare_mass_t\": 41.0", "\"tare_mass_t\": -41.0", 1);
    let err = check_fails("negative_mass.json", &text);
    let line = text.lines().position(|l| l.contains("-41.0")).unwrap() + 1;
    assert!(
        err.contains(&format!("negative_mass.json:{line}:")),
        "{err}"
    );
    assert!(err.contains("cars[0].tare_mass_t"), "{err}");
    assert!(err.contains("must be > 0 t, found -41"), "{err}");
    // The offending line is shown.
    assert!(err.contains("-41.0, \"passenger_load_t\""), "{err}");
}

#[test]
fn non_monotonic_chainage_is_reported_with_its_path() {
    let text = TRACK.replacen("\"chainage_m\": 2300", "\"chainage_m\": 150", 1);
    let err = check_fails("stations_out_of_order.json", &text);
    assert!(err.contains("stations[1].chainage_m"), "{err}");
    assert!(err.contains("chainage order"), "{err}");
    let text = TRACK.replacen(
        "\"from_m\": 1400, \"to_m\": 2000",
        "\"from_m\": 1300, \"to_m\": 2000",
        1,
    );
    let err = check_fails("overlapping_gradients.json", &text);
    assert!(err.contains("gradients[1].from_m"), "{err}");
    assert!(err.contains("without overlap"), "{err}");
}

#[test]
fn unknown_field_names_the_field() {
    let text = STOCK.replacen("\"length_m\": 160", "\"lenght_m\": 160", 1);
    let err = check_fails("typo.json", &text);
    assert!(err.contains("lenght_m"), "{err}");
    assert!(err.contains("unknown field"), "{err}");
    let line = text.lines().position(|l| l.contains("lenght_m")).unwrap() + 1;
    assert!(err.contains(&format!("typo.json:{line}:")), "{err}");
}

#[test]
fn wrong_type_names_the_path_and_what_was_expected() {
    let text = STOCK.replacen("\"max_force_kn\": 360", "\"max_force_kn\": \"360 kN\"", 1);
    let err = check_fails("wrong_type.json", &text);
    assert!(err.contains("traction.max_force_kn"), "{err}");
    assert!(err.contains("expected f64"), "{err}");
}

#[test]
fn all_problems_are_reported_not_only_the_first() {
    let text = STOCK
        .replacen("\"length_m\": 160", "\"length_m\": 0", 1)
        .replacen(
            "\"motoring_efficiency\": 0.88",
            "\"motoring_efficiency\": 1.5",
            1,
        )
        .replacen("\"build_up_s\": 14", "\"build_up_s\": -1", 1);
    let err = check_fails("three_problems.json", &text);
    for path in [
        "length_m",
        "drive.motoring_efficiency",
        "braking.build_up_s",
    ] {
        assert!(
            err.contains(&format!(": {path}: ")),
            "{path} missing in {err}"
        );
    }
}

#[test]
fn truncated_and_garbage_files_are_errors_not_panics() {
    check_fails("truncated.json", &STOCK[..STOCK.len() / 2]);
    check_fails("garbage.json", "\u{1}\u{2} not json");
    check_fails(
        "huge.json",
        &TRACK.replacen("\"end_m\": 6000", "\"end_m\": 1e400", 1),
    );
}

#[test]
fn a_missing_file_and_an_unknown_kind_are_explained() {
    let o = railflow(&["check", "networks/does_not_exist.json"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("does_not_exist.json"));
    let err = check_fails("mystery.json", "{\"colour\": \"red\"}");
    assert!(err.contains("cannot tell what kind"), "{err}");
}

#[test]
fn train_reports_bad_stock_the_same_way() {
    let text = STOCK.replacen("\"count\": 4", "\"count\": -4", 1);
    let (_dir, path) = bad_file("bad_stock.json", &text);
    let o = railflow(&["train", path_str(&path), "--out", "/nonexistent/never"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("bad_stock.json:") && err.contains("cars[0].count"),
        "{err}"
    );
}
