//! `railflow sweep` and `railflow merge` on the reference line, as a user would run them
//! (issue 6): identical results whatever the threads or the sharding, resume, Ctrl-C, the
//! headway trend, N-1, and clear errors for bad sweep files.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// A sweep file over the reference study with `body` as its other members.
fn write_sweep(dir: &Path, name: &str, body: &str) -> PathBuf {
    let text = format!(
        "{{\"name\": \"{name}\",\n\"study\": \"{}\",\n{body}}}\n",
        repo_root().join("studies/metro_day.json").display()
    );
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Six short scenarios (2 headways x 3 repetitions) with every kind of random draw.
const SMALL: &str = r#""start": "07:00", "end": "07:20", "seed": 11, "repetitions": 3,
"headway": {"values_s": [150, 300]},
"disturbances": [{"label": "jitter",
  "departure_jitter_s": {"exponential": {"mean_s": 30}},
  "dwell": [{"stations": ["CTH", "UNI"], "extra_dwell_s": {"normal": {"mean_s": 5, "std_s": 5}}}],
  "primary_delays": {"probability": 0.3, "delay_s": {"lognormal": {"mean_s": 60, "std_s": 30}}}}]"#;

fn run_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_railflow"));
    c.args(args)
        .current_dir(repo_root())
        .env_remove("RUST_BACKTRACE")
        .env_remove("RAYON_NUM_THREADS");
    for v in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
        "RAILFLOW_SHARDS",
    ] {
        c.env_remove(v);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("the railflow binary runs")
}

fn ok(args: &[&str]) -> Output {
    ok_env(args, &[])
}

fn ok_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let o = run_env(args, env);
    assert!(
        o.status.success(),
        "railflow {args:?} failed:\n{}\n{}",
        stdout(&o),
        stderr(&o)
    );
    o
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json(path: &Path) -> Value {
    serde_json::from_slice(&read(path)).unwrap()
}

/// `scenarios.csv` of the small sweep run on 2 threads, computed once.
fn reference() -> &'static Vec<u8> {
    static REF: OnceLock<Vec<u8>> = OnceLock::new();
    REF.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let file = write_sweep(dir.path(), "small", SMALL);
        let out = dir.path().join("ref");
        ok(&[
            "sweep",
            path_str(&file),
            "--threads",
            "2",
            "--out",
            path_str(&out),
        ]);
        read(&out.join("scenarios.csv"))
    })
}

#[test]
fn one_thread_two_threads_and_three_merged_shards_give_identical_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "small", SMALL);
    let f = path_str(&file);
    let d = |n: &str| dir.path().join(n);
    let one = ok(&["sweep", f, "--threads", "1", "--out", path_str(&d("one"))]);
    assert!(stdout(&one).contains("on 1 thread\n"), "{}", stdout(&one));
    // RAYON_NUM_THREADS is honoured when --threads is not given.
    let two = ok_env(
        &["sweep", f, "--out", path_str(&d("two"))],
        &[("RAYON_NUM_THREADS", "2")],
    );
    assert!(stdout(&two).contains("on 2 threads"), "{}", stdout(&two));
    // Three shards: two on one "machine" (folder), the third on another, the last one
    // told its shard by Slurm's job-array variables.
    for i in ["0/3", "1/3"] {
        let o = ok(&["sweep", f, "--shard", i, "--out", path_str(&d("cluster"))]);
        assert!(stdout(&o).contains("railflow merge"), "{}", stdout(&o));
        assert!(!d("cluster").join("scenarios.csv").exists());
    }
    // Two of three shards merged: the missing scenarios and their shard are named.
    let partial = run_env(
        &[
            "merge",
            path_str(&d("cluster")),
            "--out",
            path_str(&d("partial")),
        ],
        &[],
    );
    assert_eq!(partial.status.code(), Some(1), "{}", stdout(&partial));
    let e = stderr(&partial);
    assert!(e.contains("2 of 6 scenarios are missing: 2, 5"), "{e}");
    assert!(e.contains("shard 2 of 3"), "{e}");
    ok_env(
        &["sweep", f, "--out", path_str(&d("other"))],
        &[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    );
    assert!(d("other/parts/part-0002-of-0003.csv").is_file());
    let merged = ok(&[
        "merge",
        path_str(&d("cluster")),
        path_str(&d("other/parts")),
        "--out",
        path_str(&d("merged")),
    ]);
    assert!(
        stdout(&merged).contains("3 part files"),
        "{}",
        stdout(&merged)
    );

    let csv = read(&d("one/scenarios.csv"));
    assert_eq!(csv, read(&d("two/scenarios.csv")), "1 vs 2 threads");
    assert_eq!(
        csv,
        read(&d("merged/scenarios.csv")),
        "1 thread vs 3 shards"
    );
    assert_eq!(&csv, reference(), "another process, 2 threads");
    for file in ["points.csv", "summary.json"] {
        assert_eq!(
            read(&d("one").join(file)),
            read(&d("merged").join(file)),
            "{file}"
        );
    }
    // The rows are in scenario order and the repetitions really differ.
    let text = String::from_utf8(csv).unwrap();
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 6);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string());
        assert_eq!(r[8], "ok");
    }
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|h| *h == "substation_source_kwh")
        .unwrap();
    let energy: Vec<&str> = rows[..3].iter().map(|r| r[col]).collect();
    assert!(
        energy[0] != energy[1] && energy[1] != energy[2],
        "{energy:?}"
    );
    let s = json(&d("merged/summary.json"));
    assert_eq!(s["scenarios"], 6);
    assert_eq!(s["completed"], 6);
    assert_eq!(s["points"].as_array().unwrap().len(), 2);
    assert!(s["seeding"].as_str().unwrap().contains("ChaCha20"));
}

#[test]
fn rerunning_resumes_and_a_cut_off_row_is_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "small", SMALL);
    let f = path_str(&file);
    let out = dir.path().join("r");
    let o = path_str(&out);
    ok(&["sweep", f, "--shard", "0/2", "--out", o]);
    // A row cut off mid-write, as a killed run leaves it.
    let part = out.join("parts/part-0000-of-0002.csv");
    let complete = read(&part);
    let mut cut = complete.clone();
    cut.extend_from_slice(b"5,2,2,300,jit");
    std::fs::write(&part, &cut).unwrap();
    let again = ok(&["sweep", f, "--shard", "0/2", "--out", o]);
    assert!(
        stdout(&again).contains("(3 resumed, 0 run now, 0 failed)"),
        "{}",
        stdout(&again)
    );
    assert_eq!(read(&part), complete, "the cut-off row is removed");
    // The whole sweep on one machine picks up the other shard's work.
    std::fs::write(&part, &cut).unwrap();
    let whole = ok(&["sweep", f, "--out", o]);
    assert!(
        stdout(&whole).contains("(3 resumed, 3 run now, 0 failed)"),
        "{}",
        stdout(&whole)
    );
    assert_eq!(&read(&out.join("scenarios.csv")), reference());
    // Nothing left to do: a rerun runs nothing and rewrites the same results.
    let idle = ok(&["sweep", f, "--out", o]);
    assert!(
        stdout(&idle).contains("(6 resumed, 0 run now"),
        "{}",
        stdout(&idle)
    );
    assert_eq!(&read(&out.join("scenarios.csv")), reference());
}

#[test]
fn ctrl_c_keeps_finished_scenarios_and_the_sweep_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let body = SMALL
        .replace("\"repetitions\": 3", "\"repetitions\": 5")
        .replace("\"07:20\"", "\"07:30\"");
    let file = write_sweep(dir.path(), "long", &body);
    let f = path_str(&file);
    let out = dir.path().join("i");
    let child = Command::new(env!("CARGO_BIN_EXE_railflow"))
        .args(["sweep", f, "--threads", "1", "--out", path_str(&out)])
        .current_dir(repo_root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let part = out.join("parts/part-0000-of-0001.csv");
    let rows = |p: &Path| {
        std::fs::read_to_string(p)
            .map(|t| t.lines().count().saturating_sub(2))
            .unwrap_or(0)
    };
    let clock = Instant::now();
    while rows(&part) == 0 {
        assert!(clock.elapsed() < Duration::from_secs(120), "no row written");
        std::thread::sleep(Duration::from_millis(20));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let written = rows(&part);
    if written < 10 {
        assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
        assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
        assert!(!out.join("scenarios.csv").exists());
    }
    let text = std::fs::read_to_string(&part).unwrap();
    assert!(text.ends_with('\n'), "only complete rows");
    let resumed = ok(&["sweep", f, "--out", path_str(&out)]);
    assert!(
        stdout(&resumed).contains(&format!("({written} resumed")),
        "{}",
        stdout(&resumed)
    );
    let fresh = dir.path().join("fresh");
    ok(&["sweep", f, "--threads", "2", "--out", path_str(&fresh)]);
    assert_eq!(
        read(&out.join("scenarios.csv")),
        read(&fresh.join("scenarios.csv"))
    );
}

/// Means of a scenario-wide figure per point, in the order of the points.
fn means(summary: &Value, figure: &str) -> Vec<f64> {
    summary["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["figures"][figure]["mean"].as_f64().unwrap())
        .collect()
}

#[test]
fn shorter_headways_raise_regeneration_reuse_and_peak_substation_power() {
    let dir = tempfile::tempdir().unwrap();
    // Headways shrinking from point to point; none near the ~120 s stop-to-stop cycle,
    // where trains brake and accelerate in step (see the shipped headway sweep).
    let file = write_sweep(
        dir.path(),
        "headways",
        r#""start": "07:00", "end": "08:00", "seed": 3, "repetitions": 2,
        "headway": {"values_s": [420, 300, 200, 150, 100]},
        "disturbances": [{"label": "typical",
          "departure_jitter_s": {"exponential": {"mean_s": 20}},
          "dwell": [{"stations": ["CTH", "MKT", "UNI", "SCI"],
                     "extra_dwell_s": {"lognormal": {"mean_s": 8, "std_s": 8}}}]}]"#,
    );
    let out = dir.path().join("out");
    let o = ok(&["sweep", path_str(&file), "--out", path_str(&out)]);
    let s = json(&out.join("summary.json"));
    let headways: Vec<f64> = s["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["headway_s"].as_f64().unwrap())
        .collect();
    assert_eq!(headways, [420.0, 300.0, 200.0, 150.0, 100.0]);
    let rising = |name: &str, v: &[f64]| {
        assert!(
            v.windows(2).all(|w| w[1] > w[0]),
            "{name} not rising as headway shrinks: {v:?}"
        );
    };
    rising("regeneration reuse ratio", &means(&s, "regen_reuse_ratio"));
    rising(
        "highest substation peak power",
        &means(&s, "max_peak_power_kw"),
    );
    rising("energy drawn", &means(&s, "substation_source_kwh"));
    // Every substation's own peak, averaged over the line, rises too.
    let line_peak: Vec<f64> = s["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let subs = p["substations"].as_array().unwrap();
            subs.iter()
                .map(|x| x["peak_power_kw"]["mean"].as_f64().unwrap())
                .sum::<f64>()
                / subs.len() as f64
        })
        .collect();
    rising("mean substation peak power", &line_peak);
    let min_v = means(&s, "min_pantograph_voltage_v");
    assert!(min_v.last() < min_v.first(), "{min_v:?}");
    for svg in [
        "peak_power_vs_headway.svg",
        "rms_current_vs_headway.svg",
        "min_voltage_vs_headway.svg",
        "energy_vs_headway.svg",
        "regen_reuse_vs_headway.svg",
        "rating_exceedance_vs_headway.svg",
        "substation_peak_power_vs_headway.svg",
    ] {
        let text = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(
            text.contains("<svg") && text.contains("P5-P95") || svg.starts_with("rating"),
            "{svg}"
        );
        assert!(
            text.contains("<polygon") || svg.starts_with("rating"),
            "{svg}: no band"
        );
    }
    // points.csv: one row per point and figure, P5 <= P50 <= P95.
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let mut lines = points.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let mut checked = 0;
    for l in lines {
        let c: Vec<&str> = l.split(',').collect();
        if c[at("figure")] == "peak_power_kw" && !c[at("p5")].is_empty() {
            let p = |n: &str| c[at(n)].parse::<f64>().unwrap();
            assert!(
                p("min") <= p("p5")
                    && p("p5") <= p("p50")
                    && p("p50") <= p("p95")
                    && p("p95") <= p("max")
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 5 * 10);
    assert!(
        stdout(&o).contains("10 (5 points x 2 repetitions): 10 completed"),
        "{}",
        stdout(&o)
    );
}

#[test]
fn n_minus_1_neighbours_take_the_load_and_the_worst_case_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(
        dir.path(),
        "n1",
        r#""start": "07:00", "end": "07:40", "outages": {"n_minus_1": true}"#,
    );
    let out = dir.path().join("out");
    let o = ok(&["sweep", path_str(&file), "--out", path_str(&out)]);
    let s = json(&out.join("summary.json"));
    let points = s["points"].as_array().unwrap();
    let labels: Vec<&str> = points
        .iter()
        .map(|p| p["outage"].as_str().unwrap())
        .collect();
    let ids: Vec<String> = (1..=10).map(|k| format!("SS{k:02}")).collect();
    assert_eq!(labels[0], "none");
    assert_eq!(
        labels[1..],
        ids.iter().map(String::as_str).collect::<Vec<_>>()[..]
    );
    let fig = |p: &Value, k: usize, f: &str| p["substations"][k][f]["mean"].as_f64();
    let base = &points[0];
    for (k, id) in ids.iter().enumerate() {
        let case = &points[k + 1];
        assert_eq!(case["substations"][k]["in_service"], false);
        assert!(
            fig(case, k, "energy_kwh").is_none(),
            "{id} is out: no figures"
        );
        for j in [k.wrapping_sub(1), k + 1] {
            if j >= ids.len() {
                continue;
            }
            for f in ["energy_kwh", "rms_current_a", "peak_power_kw"] {
                let (b, c) = (fig(base, j, f).unwrap(), fig(case, j, f).unwrap());
                assert!(
                    c > b,
                    "{id} out: {} {f} {c} not above the base case {b}",
                    ids[j]
                );
            }
        }
    }
    // The worst case of every substation is the outage of a neighbour.
    let groups = s["contingency"].as_array().unwrap();
    assert_eq!(groups.len(), 1);
    for (k, sub) in groups[0]["substations"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        for f in ["peak_power_kw", "rms_current_a"] {
            let worst = sub[f]["worst_case"].as_str().unwrap();
            let j = ids.iter().position(|i| i == worst).unwrap();
            assert_eq!(k.abs_diff(j), 1, "{}: worst {f} case {worst}", ids[k]);
            assert!(sub[f]["rise_pct"].as_f64().unwrap() > 0.0);
        }
    }
    let table = std::fs::read_to_string(out.join("contingency.csv")).unwrap();
    assert!(table.lines().nth(1).unwrap().contains(",SS01,"), "{table}");
    assert!(
        stdout(&o).contains("worst outage case per substation"),
        "{}",
        stdout(&o)
    );
}

/// Runs `railflow sweep` on a sweep with `body`; expects exit code 1 and returns stderr.
fn rejected(body: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "bad", body);
    let o = run_env(
        &[
            "sweep",
            path_str(&file),
            "--out",
            path_str(&dir.path().join("o")),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("bad.json:"), "names the file: {e}");
    assert!(!dir.path().join("o").exists(), "nothing written");
    e
}

#[test]
fn bad_sweep_files_are_reported_with_their_place() {
    let e = rejected(r#""headway": {"values_s": [150, -30]}"#);
    assert!(
        e.contains("bad.json:3:") && e.contains("headway.values_s[1]: a headway must be > 0 s"),
        "{e}"
    );
    let e = rejected(
        r#""disturbances": [{"label": "d", "dwell": [{"stations": ["CTH", "XYZ"],
            "extra_dwell_s": {"lognormal": {"mean_s": 0, "std_s": 5}}}]}]"#,
    );
    assert!(
        e.contains(
            "disturbances[0].dwell[0].extra_dwell_s.lognormal.mean_s: must be > 0 s, found 0"
        ),
        "{e}"
    );
    let e = rejected(
        r#""disturbances": [{"label": "d", "dwell": [{"stations": ["CTH", "XYZ"],
            "extra_dwell_s": {"exponential": {"mean_s": 5}}}]}], "repetitions": 2"#,
    );
    assert!(
        e.contains("disturbances[0].dwell[0].stations[1]: must be a station id of"),
        "{e}"
    );
    assert!(e.contains("\"XYZ\""), "{e}");
    let e = rejected(
        r#""disturbances": [{"label": "d", "primary_delays": {"probability": 2, "delay_s": {"uniform": {"min_s": 60, "max_s": 10}}}}]"#,
    );
    assert!(
        e.contains("primary_delays.probability: must be a probability between 0 and 1, found 2"),
        "{e}"
    );
    assert!(
        e.contains("primary_delays.delay_s.uniform.max_s: must be >= min_s (60 s), found 10"),
        "{e}"
    );
    let e = rejected(r#""outages": {"sets": [["SS99"]]}"#);
    assert!(
        e.contains("outages.sets[0][0]: must be the id of an electrical element"),
        "{e}"
    );
    let e = rejected(r#""substation_types": [{"substations": ["SS11"], "diode": {}}]"#);
    assert!(
        e.contains("substation_types[0].substations[0]: must be a substation id"),
        "{e}"
    );
    let e = rejected(
        r#""substation_types": [{"reversible": {"inverter_start_v": 1600, "inverter_max_power_kw": 500, "inverter_efficiency": 0.95}}]"#,
    );
    assert!(
        e.contains("gives an invalid network") && e.contains("inverter_start_v"),
        "{e}"
    );
    let e = rejected(r#""repetitions": 4"#);
    assert!(
        e.contains("repetitions: must be 1 when no disturbance is random"),
        "{e}"
    );
    let e = rejected(r#""headway": {"values_s": [150], "patterns": ["XX"]}"#);
    assert!(
        e.contains("headway.patterns[0]: must be a pattern id of the timetable (UP, DN)"),
        "{e}"
    );
    let e = rejected(r#""hedway": {"values_s": [150]}"#);
    assert!(e.contains("unknown field `hedway`"), "{e}");
    let e =
        rejected(r#""disturbances": [{"label": "d", "departure_jitter_s": {"gamma": {"k": 2}}}]"#);
    assert!(e.contains("unknown variant `gamma`"), "{e}");
    let stock = repo_root().join("rolling_stock/krri_emu_8car_1500v.json");
    let e = rejected(&format!(
        r#""rolling_stock": [{{"files": {{"emu6": "{}"}}}}]"#,
        stock.display()
    ));
    assert!(
        e.contains("rolling_stock[0].files.emu6: must be a rolling stock id of the study (emu8)"),
        "{e}"
    );
}

#[test]
fn usage_errors_and_foreign_results_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let tiny = r#""start": "07:00", "end": "07:05""#;
    let file = write_sweep(dir.path(), "tiny", tiny);
    let f = path_str(&file);
    let out = dir.path().join("o");
    let o = path_str(&out);
    for args in [
        vec!["sweep", f, "--shard", "3/3", "--out", o],
        vec!["sweep", f, "--shard", "x", "--out", o],
        vec!["sweep", f, "--threads", "0", "--out", o],
    ] {
        let r = run_env(&args, &[]);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", stderr(&r));
    }
    let r = run_env(&["sweep", f, "--out", o], &[("JOB_COMPLETION_INDEX", "1")]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("RAILFLOW_SHARDS"), "{}", stderr(&r));
    // A Kubernetes indexed job with its shard count: shard 1 of 2 of a 1-scenario sweep
    // has nothing to do.
    let k = ok_env(
        &["sweep", f, "--out", o],
        &[("JOB_COMPLETION_INDEX", "1"), ("RAILFLOW_SHARDS", "2")],
    );
    assert!(
        stdout(&k).contains("0 of 0 scenarios in shard 1/2"),
        "{}",
        stdout(&k)
    );
    ok(&["sweep", f, "--out", o]);
    // The same folder for a changed sweep is refused.
    let changed = write_sweep(dir.path(), "tiny", &format!("{tiny}, \"seed\": 5"));
    let r = run_env(&["sweep", path_str(&changed), "--out", o], &[]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        stderr(&r).contains("belongs to another sweep"),
        "{}",
        stderr(&r)
    );
    let r = run_env(&["merge", path_str(dir.path())], &[]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        stderr(&r).contains("is not a sweep results folder"),
        "{}",
        stderr(&r)
    );
    // The shipped sweep files check.
    let files: Vec<PathBuf> = shipped_json("studies")
        .into_iter()
        .filter(|p| p.file_name().unwrap().to_string_lossy().contains("sweep"))
        .collect();
    assert!(files.len() >= 3);
    let mut args = vec!["check"];
    args.extend(files.iter().map(|p| path_str(p)));
    let c = ok(&args);
    assert_eq!(
        stdout(&c).matches("(sweep)").count(),
        files.len(),
        "{}",
        stdout(&c)
    );
}
