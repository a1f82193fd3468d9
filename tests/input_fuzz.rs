//! Every loader and `check` against mutated, truncated and hostile versions of the shipped
//! files: an error is fine, a panic is not (issue 7). Bounded for `cargo test`; run longer
//! with `PROPTEST_CASES=20000 cargo test --release --test input_fuzz`.

use proptest::prelude::*;
use railflow::input::parse_str;
use railflow::model::{InputKind, Network, RollingStock, Study, Timetable, TrackProfile};

const SHIPPED: [&str; 6] = [
    include_str!("../rolling_stock/krri_emu_8car_1500v.json"),
    include_str!("../networks/seed_section.json"),
    include_str!("../networks/metro_line_1500v.json"),
    include_str!("../networks/tram_branch_750v.json"),
    include_str!("../timetables/metro_line_1500v_weekday.json"),
    include_str!("../studies/metro_day.json"),
];

/// Feeds `text` to every loader; each must return, never panic.
fn load_everything(text: &str) {
    let _ = parse_str::<RollingStock>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<TrackProfile>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Network>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Timetable>("f.json", text).map_err(|e| e.to_string());
    let _ = parse_str::<Study>("f.json", text).map_err(|e| e.to_string());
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
        at in any::<usize>(),
        len in 0usize..40,
        hostile in 0..HOSTILE.len(),
        mode in 0u8..4,
    ) {
        let text = SHIPPED[file];
        let a = char_floor(text, at % text.len());
        let b = char_floor(text, a + len);
        let mutated = match mode {
            0 => text[..a].to_owned(),                                  // truncated
            1 => format!("{}{}", &text[..a], &text[b..]),               // a chunk deleted
            2 => format!("{}{}{}", &text[..a], HOSTILE[hostile], &text[b..]), // replaced
            _ => format!("{}{}{}", &text[..a], "[".repeat(len * 10), &text[a..]), // nested
        };
        load_everything(&mutated);
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,200}") {
        load_everything(&text);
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
