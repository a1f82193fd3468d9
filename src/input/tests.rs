//! Tests of the input layer.
//!
//! Run: `cargo test --release input::`. The proptests run 256 cases; run them
//! longer with `PROPTEST_CASES=100000 cargo test --release input`.

use serde::Deserialize;

use super::*;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Consist {
    name: String,
    cars: Vec<Car>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Car {
    tare_mass_t: f64,
    axles: u32,
    /// (speed km/h, effort kN) points.
    effort: Vec<[f64; 2]>,
}

impl Validate for Consist {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be blank");
        p.non_empty("cars", &self.cars);
        p.validate_field("cars", &self.cars);
    }
}

impl Validate for Car {
    fn validate(&self, p: &mut Problems) {
        p.positive("tare_mass_t", self.tare_mass_t);
        p.in_range("axles", self.axles.into(), 2.0, 8.0);
        p.field("effort", |p| {
            let speeds: Vec<f64> = self.effort.iter().map(|e| e[0]).collect();
            for (i, w) in speeds.windows(2).enumerate() {
                if w[1] <= w[0] {
                    p.index(i + 1, |p| {
                        p.index(0, |p| {
                            p.error_here(w[1], format!("speed must be > {} km/h", w[0]))
                        })
                    });
                }
            }
        });
    }
}

const GOOD: &str = r#"{
  "name": "EMU 4-car",
  "cars": [
    {
      "tare_mass_t": 38.5,
      "axles": 4,
      "effort": [[0, 200], [40, 180], [80, 90]]
    }
  ]
}"#;

fn err_of(text: &str) -> InputError {
    parse_str::<Consist>("rolling_stock/bad.json", text).expect_err("should fail")
}

/// Asserts `rendered` contains every needle.
fn assert_has(rendered: &str, needles: &[&str]) {
    for n in needles {
        assert!(rendered.contains(n), "missing {n:?} in:\n{rendered}");
    }
}

#[test]
fn good_input_loads() {
    let c: Consist = parse_str("ok.json", GOOD).unwrap();
    assert_eq!(c.cars[0].axles, 4);
    // A UTF-8 byte order mark is accepted.
    let bom = format!("\u{feff}{GOOD}");
    assert!(parse_bytes::<Consist>("ok.json", bom.as_bytes()).is_ok());
}

#[test]
fn semantic_error_renders_like_miette() {
    let e = err_of(&GOOD.replace("38.5", "-3"));
    let expected = r#"error: rolling_stock/bad.json:5:22: cars[0].tare_mass_t: must be > 0 t, found -3
  |
5 |       "tare_mass_t": -3,
  |                      ^^"#;
    assert_eq!(e.to_string(), expected);
    assert_eq!(render(&e), expected);
    assert_eq!(exit_code(&e), 1);
}

#[test]
fn semantic_errors_are_all_reported() {
    let text = GOOD
        .replace("38.5", "-3")
        .replace("[40, 180]", "[0, 180]")
        .replace("\"axles\": 4", "\"axles\": 1")
        .replace("EMU 4-car", " ");
    let e = err_of(&text);
    let InputError::Invalid { file, problems } = &e else {
        panic!("expected Invalid, got {e:?}");
    };
    assert_eq!(file, "rolling_stock/bad.json");
    let got: Vec<(String, usize, usize)> = problems
        .iter()
        .map(|d| (d.path.to_string(), d.line, d.column))
        .collect();
    assert_eq!(
        got,
        [
            ("name".to_string(), 2, 11),
            ("cars[0].tare_mass_t".to_string(), 5, 22),
            ("cars[0].axles".to_string(), 6, 16),
            ("cars[0].effort[1][0]".to_string(), 7, 29),
        ]
    );
    let r = e.to_string();
    assert_has(
        &r,
        &[
            "error: rolling_stock/bad.json:2:11: name: must not be blank\n",
            "error: rolling_stock/bad.json:6:16: cars[0].axles: must be between 2 and 8, found 1\n",
            "error: rolling_stock/bad.json:7:29: cars[0].effort[1][0]: speed must be > 0 km/h, found 0\n",
            "7 |       \"effort\": [[0, 200], [0, 180], [80, 90]]\n  |                             ^\n",
            "\n\n4 problems in rolling_stock/bad.json",
        ],
    );
}

#[test]
fn semantic_error_on_absent_value_points_at_parent() {
    let e = err_of(r#"{"name": "x", "cars": []}"#);
    assert_eq!(
        e.to_string(),
        "error: rolling_stock/bad.json:1:23: cars: must not be empty\n  |\n1 | {\"name\": \"x\", \"cars\": []}\n  |                       ^^"
    );
}

#[test]
fn many_problems_in_long_array() {
    let car = r#"{"tare_mass_t": -1, "axles": 4, "effort": []}"#;
    let n = 20_000;
    let text = format!(
        r#"{{"name": "long", "cars": [{}]}}"#,
        vec![car; n].join(",\n")
    );
    let e = err_of(&text);
    let InputError::Invalid { problems, .. } = &e else {
        panic!("expected Invalid");
    };
    assert_eq!(problems.len(), n);
    let last = problems.last().unwrap();
    assert_eq!(
        last.path.to_string(),
        format!("cars[{}].tare_mass_t", n - 1)
    );
    assert_eq!((last.line, last.column), (n, 17));
}

#[test]
fn syntax_error() {
    let e = err_of(&GOOD.replace("[80, 90]", "[80, 90"));
    let InputError::Syntax {
        line,
        column,
        path,
        message,
        ..
    } = &e
    else {
        panic!("expected Syntax, got {e:?}");
    };
    assert_eq!((*line, *column), (8, 5));
    assert_eq!(path.to_string(), "cars[0].effort");
    assert_eq!(message, "expected `,` or `]`");
    assert_eq!(
        e.to_string(),
        "error: rolling_stock/bad.json:8:5: cars[0].effort: expected `,` or `]`\n  |\n8 |     }\n  |     ^"
    );
}

#[test]
fn wrong_type() {
    let e = err_of(&GOOD.replace("\"axles\": 4,", "\"axles\": \"four\","));
    assert_has(
        &e.to_string(),
        &[
            "error: rolling_stock/bad.json:6:16: cars[0].axles: invalid type: string \"four\", expected u32\n",
            "6 |       \"axles\": \"four\",\n  |                ^^^^^^",
        ],
    );
    // Nested array element of the wrong type.
    let e = err_of(&GOOD.replace("[40, 180]", "[40, true]"));
    assert_has(
        &e.to_string(),
        &[
            "rolling_stock/bad.json:7:33: cars[0].effort[1][1]: invalid type: boolean `true`, expected f64",
        ],
    );
}

#[test]
fn unknown_field_names_its_path() {
    let e = err_of(&GOOD.replace("\"axles\": 4,", "\"axles\": 4, \"colour\": 1,"));
    let InputError::Syntax { path, .. } = &e else {
        panic!("expected Syntax, got {e:?}");
    };
    assert_eq!(path.to_string(), "cars[0].colour");
    assert_has(
        &e.to_string(),
        &[
            "rolling_stock/bad.json:6:19: cars[0].colour: unknown field `colour`, expected one of `tare_mass_t`, `axles`, `effort`\n",
            "6 |       \"axles\": 4, \"colour\": 1,\n  |                   ^^^^^^^^",
        ],
    );
}

#[test]
fn missing_field() {
    let e = err_of(&GOOD.replace("\"axles\": 4,", ""));
    assert_has(
        &e.to_string(),
        &[
            "error: rolling_stock/bad.json:4:5: cars[0]: missing field `axles`\n  |\n4 |     {\n  |     ^",
        ],
    );
    let e = err_of("{}");
    assert_eq!(
        e.to_string(),
        "error: rolling_stock/bad.json:1:1: missing field `name`\n  |\n1 | {}\n  | ^^"
    );
}

#[test]
fn hostile_inputs_give_errors() {
    let cases: Vec<(String, &str)> = vec![
        (GOOD.replace("38.5", "1e999"), "number out of range"),
        (GOOD.replace("38.5", "NaN"), "expected value"),
        (
            GOOD.replace("38.5", "\"NaN\""),
            "invalid type: string \"NaN\", expected f64",
        ),
        (
            GOOD.replace("\"axles\": 4", "\"axles\": 99999999999999999999"),
            "expected u32",
        ),
        (
            GOOD.replace("\"axles\": 4", "\"axles\": -1"),
            "expected u32",
        ),
        (
            GOOD.replace("\"axles\": 4,", "\"axles\": 4, \"axles\": 4,"),
            "duplicate field `axles`",
        ),
        (format!("{GOOD} x"), "trailing characters"),
        (String::new(), "EOF while parsing a value"),
        (GOOD[..60].to_string(), "EOF while parsing"),
        ("{\"name\": \"a\\qb\"}".to_string(), "invalid escape"),
    ];
    for (text, needle) in cases {
        let e = err_of(&text);
        assert!(matches!(e, InputError::Syntax { .. }), "{e:?}");
        assert_has(&e.to_string(), &["rolling_stock/bad.json:", needle]);
    }
}

/// Accepts any JSON value; used for nesting tests.
#[derive(Debug, Deserialize)]
#[serde(transparent)]
struct Any(#[allow(dead_code)] serde_json::Value);

impl Validate for Any {
    fn validate(&self, _: &mut Problems) {}
}

#[test]
fn deep_nesting_hits_recursion_limit() {
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    let e = parse_str::<Any>("deep.json", &deep).unwrap_err();
    assert_has(
        &e.to_string(),
        &["deep.json:1:", "recursion limit exceeded"],
    );
    // The locator copes with any depth.
    let path: Vec<PathSeg> = (0..50_000).map(|_| PathSeg::Index(0)).collect();
    let l = locate(&deep, &path);
    assert_eq!(l.found, Found::Value);
    assert_eq!(l.span, Span::new(50_000, 150_000));
    assert_eq!(locate(&"[".repeat(100_000), &path).span.end, 100_000);
}

#[test]
fn non_utf8_bytes() {
    let mut bytes = GOOD.replace("EMU 4-car", "EMU \u{e9}").into_bytes();
    let at = bytes.iter().position(|&b| b == 0xC3).unwrap();
    bytes[at] = 0xFF;
    let e = parse_bytes::<Consist>("latin1.json", &bytes).unwrap_err();
    assert_has(
        &e.to_string(),
        &["error: latin1.json:2:16: invalid UTF-8 (byte 0xFF); input files must be UTF-8"],
    );
}

#[test]
fn load_file_reads_and_reports_io() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.json");
    std::fs::write(&good, GOOD).unwrap();
    assert!(load_file::<Consist>(&good).is_ok());

    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, GOOD.replace("38.5", "0")).unwrap();
    let e = load_file::<Consist>(&bad).unwrap_err();
    assert_eq!(e.file(), bad.display().to_string());
    assert_has(
        &e.to_string(),
        &["bad.json:5:22: cars[0].tare_mass_t: must be > 0 t, found 0"],
    );

    let missing = dir.path().join("nope.json");
    let e = load_file::<Consist>(&missing).unwrap_err();
    assert!(matches!(e, InputError::Io { .. }));
    assert!(std::error::Error::source(&e).is_some());
    assert_has(
        &e.to_string(),
        &["error: ", "nope.json: cannot read file: "],
    );
    assert_eq!(exit_code(&e), 1);
    assert_eq!(EXIT_USAGE, 2);
}

#[test]
fn snippet_handles_tabs_crlf_and_long_lines() {
    let text = "{\r\n\t\"name\": \"\",\r\n\t\"cars\": []\r\n}";
    let e = err_of(text);
    assert_has(
        &e.to_string(),
        &[
            "error: rolling_stock/bad.json:2:10: name: must not be blank\n  |\n2 | \t\"name\": \"\",\n  | \t        ^^\n",
        ],
    );
    let long = format!(
        "{{\"name\": \"n\", {pad} \"cars\": [{{\"tare_mass_t\": -1, \"axles\": 4, \"effort\": []}}]{pad}}}",
        pad = " ".repeat(500)
    );
    let e = err_of(&long);
    let r = e.to_string();
    let lines: Vec<&str> = r.lines().collect();
    assert!(lines[0].starts_with("error: rolling_stock/bad.json:1:541: cars[0].tare_mass_t:"));
    assert!(
        lines[2].starts_with("1 | ...") && lines[2].ends_with("..."),
        "{r}"
    );
    let col = lines[3].find('^').unwrap();
    assert_eq!(&lines[2][col..col + 2], "-1", "{r}");
}

mod locator {
    use super::super::*;

    fn p(segs: &[PathSeg]) -> Vec<PathSeg> {
        segs.to_vec()
    }
    fn k(s: &str) -> PathSeg {
        PathSeg::Key(s.into())
    }
    fn i(n: usize) -> PathSeg {
        PathSeg::Index(n)
    }
    fn at<'a>(text: &'a str, path: &[PathSeg]) -> (&'a str, Found) {
        let l = locate(text, path);
        (&text[l.span.start..l.span.end], l.found)
    }

    const DOC: &str = r#" {
  "a": {"b": [1, {"c": "x\"y}]"}, [true, null]], "d": -1.5e3},
  "e\"q": "s", "\u0066\u00e9": 3, "é": 4, "\ud83d\ude00": 5,
  "a2": []
}"#;

    #[test]
    fn nested_paths() {
        assert_eq!(at(DOC, &[]).0, &DOC[1..]);
        assert_eq!(at(DOC, &p(&[k("a"), k("b"), i(0)])), ("1", Found::Value));
        assert_eq!(
            at(DOC, &p(&[k("a"), k("b"), i(1), k("c")])).0,
            r#""x\"y}]""#
        );
        assert_eq!(at(DOC, &p(&[k("a"), k("b"), i(2), i(1)])).0, "null");
        assert_eq!(at(DOC, &p(&[k("a"), k("d")])).0, "-1.5e3");
        assert_eq!(at(DOC, &p(&[k("a2")])).0, "[]");
        let l = locate(DOC, &p(&[k("a"), k("d")]));
        assert_eq!(&DOC[l.key.unwrap().start..l.key.unwrap().end], "\"d\"");
        assert_eq!(line_col(DOC, l.span.start), (2, 55));
    }

    #[test]
    fn escaped_keys() {
        assert_eq!(at(DOC, &p(&[k("e\"q")])).0, "\"s\"");
        assert_eq!(at(DOC, &p(&[k("fé")])).0, "3");
        assert_eq!(at(DOC, &p(&[k("é")])).0, "4");
        assert_eq!(at(DOC, &p(&[k("😀")])).0, "5");
        let l = locate(DOC, &p(&[k("é")]));
        assert_eq!(line_col(DOC, l.span.start), (3, 40));
    }

    #[test]
    fn missing_keys_and_indexes_give_nearest_ancestor() {
        let (s, f) = at(DOC, &p(&[k("a"), k("b"), i(7), k("z")]));
        assert_eq!(f, Found::Ancestor { matched: 2 });
        assert_eq!(s, r#"[1, {"c": "x\"y}]"}, [true, null]]"#);
        let (s, f) = at(DOC, &p(&[k("a"), k("nope")]));
        assert_eq!(f, Found::Ancestor { matched: 1 });
        assert!(s.starts_with("{\"b\"") && s.ends_with("-1.5e3}"));
        // Indexing into a scalar or keying into an array.
        assert_eq!(
            at(DOC, &p(&[k("a"), k("d"), i(0)])).1,
            Found::Ancestor { matched: 2 }
        );
        assert_eq!(
            at(DOC, &p(&[k("a"), k("b"), k("x")])).1,
            Found::Ancestor { matched: 2 }
        );
        assert_eq!(at(DOC, &p(&[k("a2"), i(0)])).0, "[]");
    }

    #[test]
    fn key_without_value() {
        let text = r#"{"a": 1, "b": }"#;
        let (s, f) = at(text, &p(&[k("b")]));
        assert_eq!((s, f), ("\"b\"", Found::KeyOnly));
        let (s, f) = at(r#"{"a": 1, "b":"#, &p(&[k("b")]));
        assert_eq!((s, f), ("\"b\"", Found::KeyOnly));
    }

    #[test]
    fn malformed_text() {
        // Truncated: spans run to the end of the text.
        assert_eq!(
            at(r#"{"a": [1, {"b": "xx"#, &p(&[k("a"), i(1), k("b")])).0,
            "\"xx"
        );
        assert_eq!(at(r#"{"a": [1, 2"#, &p(&[k("a")])).0, "[1, 2");
        assert_eq!(at(r#"{"a": [1, 2"#, &p(&[k("a"), i(1)])).0, "2");
        // Missing commas stop the scan of that container.
        assert_eq!(
            at(r#"{"a": 1 "b": 2}"#, &p(&[k("b")])).1,
            Found::Ancestor { matched: 0 }
        );
        assert_eq!(at("[1,,2]", &p(&[i(2)])).1, Found::Ancestor { matched: 0 });
        // Mismatched brackets, stray bytes, empty text.
        assert_eq!(at("[1, {]", &p(&[i(1)])).0, "{]");
        assert_eq!(at("", &p(&[k("a")])), ("", Found::Ancestor { matched: 0 }));
        assert_eq!(at("   ", &[]), ("", Found::Value));
        assert_eq!(at("\"\\", &p(&[k("a")])).0, "\"\\");
        assert_eq!(at("{\"\\", &p(&[k("a")])).0, "{\"\\");
        assert_eq!(
            at("{\"a\\\"", &p(&[k("a")])).1,
            Found::Ancestor { matched: 0 }
        );
        assert_eq!(at("{\"é\\é\": 1}", &p(&[k("é\u{fffd}")])).0, "1");
    }

    #[test]
    fn line_col_counts_chars() {
        let t = "ab\néé x\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 3), (2, 1));
        assert_eq!(line_col(t, 8), (2, 4));
        assert_eq!(line_col(t, 4), (2, 1)); // inside a char: clamped down
        assert_eq!(line_col(t, 999), (3, 1));
    }
}

mod fuzz {
    use proptest::prelude::*;
    use serde_json::Value;

    use super::super::*;
    use super::{Any, Consist, GOOD};

    fn check_locate(text: &str, path: &[PathSeg]) {
        let l = locate(text, path);
        let mut shared = Locator::new(text);
        for d in 0..=path.len() {
            shared.locate(&path[..d]);
        }
        assert_eq!(shared.locate(path), l);
        for s in [Some(l.span), l.key].into_iter().flatten() {
            assert!(s.start <= s.end && s.end <= text.len());
            assert!(text.is_char_boundary(s.start) && text.is_char_boundary(s.end));
        }
        let _ = line_col(text, l.span.start);
    }

    fn check_parse(bytes: &[u8]) {
        let paths: &[&[PathSeg]] = &[
            &[],
            &[
                PathSeg::Key("cars".into()),
                PathSeg::Index(0),
                PathSeg::Key("effort".into()),
            ],
            &[
                PathSeg::Key("cars".into()),
                PathSeg::Index(0),
                PathSeg::Key("effort".into()),
                PathSeg::Index(2),
                PathSeg::Index(1),
            ],
            &[PathSeg::Index(3), PathSeg::Key("name".into())],
        ];
        if let Err(e) = parse_bytes::<Consist>("f.json", bytes) {
            assert!(e.to_string().starts_with("error: f.json:"));
        }
        if let Err(e) = parse_bytes::<Any>("f.json", bytes) {
            let _ = e.to_string();
        }
        let text = String::from_utf8_lossy(bytes);
        for p in paths {
            check_locate(&text, p);
        }
    }

    fn path_seg() -> impl Strategy<Value = PathSeg> {
        prop_oneof![
            prop::sample::select(vec![
                "name",
                "cars",
                "tare_mass_t",
                "axles",
                "effort",
                "a",
                ""
            ])
            .prop_map(|k| PathSeg::Key(k.to_string())),
            (0usize..4).prop_map(PathSeg::Index),
        ]
    }

    /// JSON values without floats, so re-parsing a span gives an equal value.
    fn json() -> impl Strategy<Value = Value> {
        let leaf = prop_oneof![
            Just(Value::Null),
            any::<bool>().prop_map(Value::Bool),
            any::<i64>().prop_map(Value::from),
            "[a-z\"\\\\/é\u{0}-\u{1f}😀 ]{0,6}".prop_map(Value::String),
        ];
        leaf.prop_recursive(4, 48, 5, |inner| {
            prop_oneof![
                prop::collection::vec(inner.clone(), 0..5).prop_map(Value::Array),
                prop::collection::btree_map("[a-z\"\\\\é\n]{0,4}", inner, 0..5)
                    .prop_map(|m| Value::Object(m.into_iter().collect())),
            ]
        })
    }

    fn all_paths(v: &Value, here: &mut Vec<PathSeg>, out: &mut Vec<(Vec<PathSeg>, Value)>) {
        out.push((here.clone(), v.clone()));
        match v {
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    here.push(PathSeg::Index(i));
                    all_paths(x, here, out);
                    here.pop();
                }
            }
            Value::Object(m) => {
                for (k, x) in m {
                    here.push(PathSeg::Key(k.clone()));
                    all_paths(x, here, out);
                    here.pop();
                }
            }
            _ => {}
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(256)
        ))]

        #[test]
        fn random_bytes_never_panic(
            bytes in prop::collection::vec(any::<u8>(), 0..300),
            path in prop::collection::vec(path_seg(), 0..5),
        ) {
            check_parse(&bytes);
            check_locate(&String::from_utf8_lossy(&bytes), &path);
        }

        #[test]
        fn mutated_json_never_panics(
            edits in prop::collection::vec((0usize..GOOD.len(), any::<u8>(), 0u8..3), 1..8),
            path in prop::collection::vec(path_seg(), 0..5),
        ) {
            let mut bytes = GOOD.as_bytes().to_vec();
            for (at, b, op) in edits {
                let at = at.min(bytes.len());
                match op {
                    0 if at < bytes.len() => bytes[at] = b,
                    1 if at < bytes.len() => { bytes.remove(at); }
                    _ => bytes.insert(at, b),
                }
            }
            check_parse(&bytes);
            check_locate(&String::from_utf8_lossy(&bytes), &path);
        }

        #[test]
        fn truncated_json_never_panics(
            cut in 0usize..=GOOD.len(),
            path in prop::collection::vec(path_seg(), 0..5),
        ) {
            let text = &GOOD[..cut];
            if cut < GOOD.trim_end().len() {
                prop_assert!(parse_str::<Consist>("t.json", text).is_err());
            }
            check_parse(text.as_bytes());
            check_locate(text, &path);
        }

        /// On valid JSON every path is found and its span re-parses to the value.
        #[test]
        fn locate_finds_every_value(v in json(), pretty in any::<bool>()) {
            let text = if pretty {
                serde_json::to_string_pretty(&v).unwrap()
            } else {
                serde_json::to_string(&v).unwrap()
            };
            let mut paths = Vec::new();
            all_paths(&v, &mut Vec::new(), &mut paths);
            let mut shared = Locator::new(&text);
            for (path, want) in paths.iter().rev().chain(&paths) {
                let l = locate(&text, path);
                prop_assert_eq!(shared.locate(path), l);
                prop_assert_eq!(l.found, Found::Value);
                let got: Value = serde_json::from_str(&text[l.span.start..l.span.end]).unwrap();
                prop_assert_eq!(&got, want);
            }
        }
    }
}
