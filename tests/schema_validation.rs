//! The shipped input files validate against the JSON Schemas `railflow schema` generates
//! (issue 7), checked by a small validator for the keywords those schemas use: `$ref`,
//! `type`, `properties`, `required`, `additionalProperties`, `items`, `minItems`,
//! `maxItems`, `minimum`, `maximum`, `enum`, `const`, `oneOf`, `anyOf` (`pattern` and
//! `format` other than unsigned integers are not checked).

mod common;
use common::*;
use serde_json::Value;

struct Validator<'a> {
    root: &'a Value,
}

impl Validator<'_> {
    fn resolve<'b>(&'b self, schema: &'b Value) -> &'b Value {
        match schema.get("$ref").and_then(Value::as_str) {
            Some(r) => {
                let name = r.strip_prefix("#/$defs/").expect("local $defs reference");
                &self.root["$defs"][name]
            }
            None => schema,
        }
    }

    /// Problems found for `value` at `path`, appended to `out`.
    fn check(&self, schema: &Value, value: &Value, path: &str, out: &mut Vec<String>) {
        let schema = self.resolve(schema);
        if schema == &Value::Bool(true) {
            return;
        }
        if let Some(types) = schema.get("type") {
            let names: Vec<&str> = match types {
                Value::String(s) => vec![s.as_str()],
                Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
                _ => vec![],
            };
            if !names.iter().any(|t| type_matches(t, value)) {
                out.push(format!("{path}: {value} is not of type {names:?}"));
                return;
            }
        }
        if let Some(f) = schema.get("format").and_then(Value::as_str)
            && f.starts_with("uint")
            && value.as_u64().is_none()
        {
            out.push(format!("{path}: {value} is not an unsigned integer"));
        }
        if let Some(options) = schema.get("enum").and_then(Value::as_array)
            && !options.contains(value)
        {
            out.push(format!("{path}: {value} not one of {options:?}"));
        }
        if let Some(c) = schema.get("const")
            && c != value
        {
            out.push(format!("{path}: {value} is not {c}"));
        }
        if let (Some(min), Some(v)) = (
            schema.get("minimum").and_then(Value::as_f64),
            value.as_f64(),
        ) && v < min
        {
            out.push(format!("{path}: {v} < minimum {min}"));
        }
        if let (Some(max), Some(v)) = (
            schema.get("maximum").and_then(Value::as_f64),
            value.as_f64(),
        ) && v > max
        {
            out.push(format!("{path}: {v} > maximum {max}"));
        }
        for (key, need_one) in [("oneOf", true), ("anyOf", false)] {
            if let Some(options) = schema.get(key).and_then(Value::as_array) {
                let passing = options
                    .iter()
                    .filter(|o| {
                        let mut p = Vec::new();
                        self.check(o, value, path, &mut p);
                        p.is_empty()
                    })
                    .count();
                if passing == 0 || (need_one && passing > 1) {
                    out.push(format!(
                        "{path}: {passing} of the {key} options match {value}"
                    ));
                }
            }
        }
        if let Value::Object(map) = value {
            let props = schema.get("properties").and_then(Value::as_object);
            if let Some(required) = schema.get("required").and_then(Value::as_array) {
                for r in required.iter().filter_map(Value::as_str) {
                    if !map.contains_key(r) {
                        out.push(format!("{path}: missing required {r}"));
                    }
                }
            }
            for (k, v) in map {
                let sub = format!("{path}.{k}");
                match props.and_then(|p| p.get(k)) {
                    Some(s) => self.check(s, v, &sub, out),
                    None => match schema.get("additionalProperties") {
                        Some(Value::Bool(false)) => out.push(format!("{sub}: not allowed")),
                        Some(s @ Value::Object(_)) => self.check(s, v, &sub, out),
                        _ => {}
                    },
                }
            }
        }
        if let Value::Array(items) = value {
            let n = items.len() as u64;
            if schema
                .get("minItems")
                .and_then(Value::as_u64)
                .is_some_and(|m| n < m)
            {
                out.push(format!("{path}: fewer than minItems"));
            }
            if schema
                .get("maxItems")
                .and_then(Value::as_u64)
                .is_some_and(|m| n > m)
            {
                out.push(format!("{path}: more than maxItems"));
            }
            if let Some(item) = schema.get("items") {
                for (i, v) in items.iter().enumerate() {
                    self.check(item, v, &format!("{path}[{i}]"), out);
                }
            }
        }
    }
}

fn type_matches(t: &str, v: &Value) -> bool {
    match t {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "boolean" => v.is_boolean(),
        "null" => v.is_null(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64(),
        _ => false,
    }
}

fn problems(kind: &str, value: &Value) -> Vec<String> {
    let text =
        std::fs::read_to_string(repo_root().join(format!("schemas/{kind}.schema.json"))).unwrap();
    let schema: Value = serde_json::from_str(&text).unwrap();
    let mut out = Vec::new();
    Validator { root: &schema }.check(&schema, value, "$", &mut out);
    out
}

fn kind_of(value: &Value) -> String {
    let schema = value["$schema"]
        .as_str()
        .expect("shipped files name their schema");
    let file = schema.rsplit('/').next().unwrap();
    file.strip_suffix(".schema.json").unwrap().to_owned()
}

#[test]
fn every_shipped_file_validates_against_its_schema() {
    let mut checked = 0;
    for dir in [
        "rolling_stock",
        "networks",
        "timetables",
        "studies",
        "snapshots",
    ] {
        for path in shipped_json(dir) {
            let value: Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            let found = problems(&kind_of(&value), &value);
            assert!(found.is_empty(), "{}: {found:?}", path.display());
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked}");
}

#[test]
fn the_validator_rejects_what_the_loaders_reject() {
    let stock: Value =
        serde_json::from_str(include_str!("../rolling_stock/metro_4car_750v.json")).unwrap();
    let mut typo = stock.clone();
    typo["lenght_m"] = Value::from(72);
    assert!(
        problems("rolling_stock", &typo)
            .iter()
            .any(|p| p.contains("lenght_m"))
    );
    let mut wrong = stock.clone();
    wrong["cars"][0]["kind"] = Value::from("locomotive");
    assert!(!problems("rolling_stock", &wrong).is_empty());
    let mut negative_count = stock;
    negative_count["cars"][0]["count"] = Value::from(-2);
    assert!(!problems("rolling_stock", &negative_count).is_empty());
    let study: Value = serde_json::from_str(include_str!("../studies/metro_day.json")).unwrap();
    let mut both = study;
    both["separation"] = serde_json::json!({"moving_block": {"margin_m": 5}, "fixed_block": {"block_length_m": 5, "aspects": 2}});
    assert!(!problems("study", &both).is_empty());
}
