//! The kinds of input file, how to recognise them, check them and describe them as JSON
//! Schema.

use super::{Network, RollingStock, Study, Sweep, Timetable, TrackProfile};
use crate::input::{InputError, load_file};
use crate::supply::SnapshotFile;
use std::path::Path;

/// Every kind of input file railflow reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputKind {
    RollingStock,
    Track,
    Network,
    Timetable,
    Study,
    /// Trains at positions with requested powers, for `railflow snapshot`.
    Snapshot,
    /// A base study and the dimensions to vary over it, for `railflow sweep`.
    Sweep,
}

impl InputKind {
    pub const ALL: [InputKind; 7] = [
        InputKind::RollingStock,
        InputKind::Track,
        InputKind::Network,
        InputKind::Timetable,
        InputKind::Study,
        InputKind::Snapshot,
        InputKind::Sweep,
    ];

    /// The name used in schema file names (`<name>.schema.json`).
    pub fn name(self) -> &'static str {
        match self {
            InputKind::RollingStock => "rolling_stock",
            InputKind::Track => "track",
            InputKind::Network => "network",
            InputKind::Timetable => "timetable",
            InputKind::Study => "study",
            InputKind::Snapshot => "snapshot",
            InputKind::Sweep => "sweep",
        }
    }

    /// The JSON Schema of this kind, pretty-printed.
    pub fn schema_json(self) -> String {
        let schema = match self {
            InputKind::RollingStock => schemars::schema_for!(RollingStock),
            InputKind::Track => schemars::schema_for!(TrackProfile),
            InputKind::Network => schemars::schema_for!(Network),
            InputKind::Timetable => schemars::schema_for!(Timetable),
            InputKind::Study => schemars::schema_for!(Study),
            InputKind::Snapshot => schemars::schema_for!(SnapshotFile),
            InputKind::Sweep => schemars::schema_for!(Sweep),
        };
        let mut text = serde_json::to_string_pretty(&schema).expect("schemas serialize");
        text.push('\n');
        text
    }

    /// Recognises a file's kind from its `"$schema"` reference, else from a field only
    /// that kind has. `None` when neither tells.
    pub fn detect(text: &str) -> Option<InputKind> {
        let value: serde_json::Value = serde_json::from_str(text).ok()?;
        let object = value.as_object()?;
        if let Some(schema) = object.get("$schema").and_then(|s| s.as_str()) {
            let file = schema.rsplit('/').next().unwrap_or(schema);
            if let Some(kind) = Self::ALL
                .into_iter()
                .find(|k| file == format!("{}.schema.json", k.name()))
            {
                return Some(kind);
            }
        }
        if object.contains_key("cars") {
            Some(InputKind::RollingStock)
        } else if object.contains_key("tracks") {
            Some(InputKind::Network)
        } else if object.contains_key("patterns") {
            Some(InputKind::Timetable)
        } else if object.contains_key("trains") {
            Some(InputKind::Snapshot)
        } else if object.contains_key("study") {
            Some(InputKind::Sweep)
        } else if object.contains_key("timetable") {
            Some(InputKind::Study)
        } else if object.contains_key("end_m") {
            Some(InputKind::Track)
        } else {
            None
        }
    }

    /// Loads and validates a file of this kind, discarding the value.
    pub fn check(self, path: &Path) -> Result<(), InputError> {
        match self {
            InputKind::RollingStock => load_file::<RollingStock>(path).map(drop),
            InputKind::Track => load_file::<TrackProfile>(path).map(drop),
            InputKind::Network => load_file::<Network>(path).map(drop),
            InputKind::Timetable => load_file::<Timetable>(path).map(drop),
            // A study is checked with the files it names, against each other.
            InputKind::Study => crate::traffic::graph::LoadedStudy::load(path).map(drop),
            // Positions are checked against a network by `railflow snapshot`.
            InputKind::Snapshot => load_file::<SnapshotFile>(path).map(drop),
            // A sweep is checked with its base study and the alternatives it names.
            InputKind::Sweep => crate::study::sweep::SweepPlan::load(path).map(drop),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_detected_from_schema_or_fields() {
        let stock = r#"{"$schema": "../schemas/rolling_stock.schema.json"}"#;
        assert_eq!(InputKind::detect(stock), Some(InputKind::RollingStock));
        assert_eq!(
            InputKind::detect(r#"{"cars": []}"#),
            Some(InputKind::RollingStock)
        );
        assert_eq!(InputKind::detect(r#"{"end_m": 5}"#), Some(InputKind::Track));
        assert_eq!(
            InputKind::detect(r#"{"study": "metro_day.json"}"#),
            Some(InputKind::Sweep)
        );
        assert_eq!(InputKind::detect(r#"{"x": 5}"#), None);
        assert_eq!(InputKind::detect("[1"), None);
    }

    #[test]
    fn schemas_name_units_in_field_names() {
        let s = InputKind::RollingStock.schema_json();
        assert!(s.contains("tare_mass_t") && s.contains("service_deceleration_kmh_per_s"));
        assert!(s.contains("\"additionalProperties\": false"));
    }
}
