//! Golden file of a small study's summary (issue 5): any change in any figure of
//! `studies/seed_single_train.json` shows up here and in review. Numbers are compared at
//! 6 significant digits. After a deliberate change, rewrite the file with
//! `RAILFLOW_UPDATE_GOLDEN=1 cargo test --release --test golden_summary` and review the
//! diff.

mod common;
use common::*;
use railflow::study::compare::{Leaf, flatten, round_sig, short};

const GOLDEN: &str = "tests/golden/seed_single_train.summary.txt";

fn render(summary: &serde_json::Value) -> String {
    flatten(summary)
        .into_iter()
        .map(|(path, leaf)| match leaf {
            // Residuals are rounding noise: only their bound is a figure.
            Leaf::Number(x)
                if path.contains("residual")
                    || path.contains("balance")
                    || path.ends_with("relative_error") =>
            {
                format!(
                    "{path} {}\n",
                    if x.abs() < 1e-6 {
                        "< 1e-6"
                    } else {
                        "TOO LARGE"
                    }
                )
            }
            // Below 1e-9 (kWh, V, A, s) a figure is zero up to rounding.
            Leaf::Number(x) if x.abs() < 1e-9 => format!("{path} = 0\n"),
            Leaf::Number(x) => format!("{path} = {}\n", short(round_sig(x, 6))),
            Leaf::Text(t) => format!("{path} = {t:?}\n"),
        })
        .collect()
}

#[test]
fn the_seed_study_summary_matches_its_golden_file() {
    let dir = tempfile::tempdir().unwrap();
    let o = railflow(&[
        "run",
        "studies/seed_single_train.json",
        "--out",
        path_str(dir.path()),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    let got = render(&summary);
    let path = repo_root().join(GOLDEN);
    if std::env::var_os("RAILFLOW_UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, &got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_default();
    if got != want {
        let changed: Vec<String> = got
            .lines()
            .filter(|l| !want.lines().any(|w| w == *l))
            .map(|l| format!("  now   {l}"))
            .chain(
                want.lines()
                    .filter(|w| !got.lines().any(|l| l == *w))
                    .map(|w| format!("  was   {w}")),
            )
            .collect();
        panic!(
            "the summary of the seed study changed ({GOLDEN}; rewrite with RAILFLOW_UPDATE_GOLDEN=1 after review):\n{}",
            changed.join("\n")
        );
    }
}
