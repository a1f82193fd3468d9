//! Every loader and `check` against mutated, truncated and hostile versions of the shipped
//! files: an error is fine, a panic is not (issue 7). Bounded for `cargo test`; run longer
//! with `PROPTEST_CASES=20000 cargo test --release --test input_fuzz`.

use proptest::prelude::*;
use railflow::input::parse_str;
use railflow::model::{InputKind, Network, RollingStock, Study, Sweep, Timetable, TrackProfile};
use railflow::study::sweep::SweepPlan;
use railflow::supply::{SnapshotFile, load_snapshot, run_snapshot};
use std::path::Path;

const SHIPPED: [&str; 8] = [
    include_str!("../rolling_stock/krri_emu_8car_1500v.json"),
    include_str!("../networks/seed_section.json"),
    include_str!("../networks/metro_line_1500v.json"),
    include_str!("../networks/tram_branch_750v.json"),
    include_str!("../timetables/metro_line_1500v_weekday.json"),
    include_str!("../studies/metro_day.json"),
    include_str!("../studies/metro_headway_sweep.json"),
    include_str!("../snapshots/metro_peak_cluster.json"),
];

/// Files that name other files: mutated, then loaded with everything they name (and the
/// snapshot solved), from a temporary folder.
const WITH_REFERENCES: [(&str, &str); 2] = [
    ("sweep", include_str!("../studies/metro_headway_sweep.json")),
    (
        "snapshot",
        include_str!("../snapshots/metro_peak_cluster.json"),
    ),
];

/// Feeds `text` to every loader; each must return, never panic.
fn load_everything(text: &str) {
    let _ = parse_str::<RollingStock>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<TrackProfile>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Network>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Timetable>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Study>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Sweep>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<SnapshotFile>("f.json", text).map_err(|e| e.to_string());
    let _ = InputKind::detect(text);
}

/// Hostile replacements for a number or a string in a file.
const HOSTILE: [&str; 10] = [
    "1e400",
    "-1e400",
    "NaN",
    "\"NaN\"",
    "-0",
    "18446744073709551616",
    "null",
    "[[[[[[[[",
    "{}",
    "\"\\ud800\"",
];

/// Writes `text` as a sweep (its study made absolute) or a snapshot into `dir` and loads
/// it in full: the sweep with its base study and alternatives, the snapshot against the
/// reference network and then solved. Errors are fine; they must name a file (the
/// mutated one, or a file it names that cannot be read). Returns whether it loaded.
fn load_with_references(kind: &str, text: &str, dir: &Path) -> bool {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = dir.join(format!("{kind}.json"));
    if kind == "sweep" {
        let study = root.join("studies/metro_day.json");
        let text = text.replace(
            "\"metro_day.json\"",
            &format!("{:?}", study.display().to_string()),
        );
        std::fs::write(&path, text).unwrap();
        match SweepPlan::load(&path) {
            Ok(_) => true,
            Err(e) => {
                let e = e.to_string();
                let names = |p: &Path| e.contains(p.to_str().unwrap());
                assert!(names(dir) || names(root), "{e}");
                false
            }
        }
    } else {
        std::fs::write(&path, text).unwrap();
        let network = root.join("networks/metro_line_1500v.json");
        match load_snapshot(&network, &path) {
            Ok((net, snap)) => run_snapshot(&net, &snap).is_ok(),
            Err(e) => {
                assert!(e.to_string().contains("snapshot.json"), "{e}");
                false
            }
        }
    }
}

/// Where and how to mutate a file: see [`mutate`].
#[derive(Debug, Clone, Copy)]
struct Mutation {
    at: usize,
    len: usize,
    hostile: usize,
    mode: u8,
}

fn mutation() -> impl Strategy<Value = Mutation> {
    (any::<usize>(), 0usize..40, 0..HOSTILE.len(), 0u8..4).prop_map(|(at, len, hostile, mode)| {
        Mutation {
            at,
            len,
            hostile,
            mode,
        }
    })
}

/// `text` cut, with a chunk deleted, a value replaced by a hostile one, or deeply nested.
fn mutate(text: &str, m: Mutation) -> String {
    let Mutation {
        at,
        len,
        hostile,
        mode,
    } = m;
    let a = char_floor(text, at % text.len());
    let b = char_floor(text, a + len);
    match mode {
        0 => text[..a].to_owned(),
        1 => format!("{}{}", &text[..a], &text[b..]),
        2 => format!("{}{}{}", &text[..a], HOSTILE[hostile], &text[b..]),
        _ => format!("{}{}{}", &text[..a], "[".repeat(len * 10), &text[a..]),
    }
}

fn char_floor(text: &str, i: usize) -> usize {
    let mut i = i.min(text.len());
    while !text.is_char_boundary(i) {
        i -= 1;
    }
    i
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn mutated_shipped_files_never_panic(
        file in 0..SHIPPED.len(),
        m in mutation(),
    ) {
        let mutated = mutate(SHIPPED[file], m);
        load_everything(&mutated);
    }

    #[test]
    fn mutated_sweeps_and_snapshots_load_with_their_references_without_panic(
        file in 0..WITH_REFERENCES.len(),
        m in mutation(),
    ) {
        let (kind, text) = WITH_REFERENCES[file];
        let dir = tempfile::tempdir().unwrap();
        load_with_references(kind, &mutate(text, m), dir.path());
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,200}") {
        load_everything(&text);
    }
}

#[test]
fn the_unmutated_sweep_and_snapshot_load_with_their_references() {
    // Guards the fuzz test above: mutations start from files that load.
    for (kind, text) in WITH_REFERENCES {
        let dir = tempfile::tempdir().unwrap();
        assert!(load_with_references(kind, text, dir.path()), "{kind}");
    }
}

#[test]
fn check_survives_every_hostile_value_in_every_number_of_a_file() {
    // Deterministic sweep: each number of the rolling stock file replaced in turn.
    let text = SHIPPED[0];
    let digits: Vec<usize> = text
        .char_indices()
        .filter(|(i, c)| {
            c.is_ascii_digit() && !text[..*i].ends_with(|p: char| p.is_ascii_digit() || p == '.')
        })
        .map(|(i, _)| i)
        .collect();
    assert!(digits.len() > 20);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("stock.json");
    for (k, &i) in digits.iter().enumerate() {
        let end = text[i..]
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .map_or(text.len(), |e| i + e);
        let hostile = HOSTILE[k % HOSTILE.len()];
        let mutated = format!("{}{}{}", &text[..i], hostile, &text[end..]);
        std::fs::write(&path, &mutated).unwrap();
        let result = InputKind::RollingStock.check(&path);
        if let Err(e) = result {
            assert!(e.to_string().contains("stock.json:"), "{e}");
        }
    }
}
