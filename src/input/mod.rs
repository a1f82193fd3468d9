//! Loading hand-written JSON inputs, with errors that point into the file.
//!
//! [`parse_str`] / [`load_file`] deserialize with serde (callers' types should
//! use `#[serde(deny_unknown_fields)]`), then run [`Validate`]. Failures come back
//! as [`InputError`], whose `Display` ([`render`]) shows file, line:column, JSON
//! path, message and the offending source line with a caret.
//!
//! ```
//! use railflow::input::{InputError, Problems, Validate, exit_code, parse_str};
//!
//! #[derive(serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct Car { tare_mass_t: f64, axles: Vec<u32> }
//!
//! impl Validate for Car {
//!     fn validate(&self, p: &mut Problems) {
//!         p.positive("tare_mass_t", self.tare_mass_t);
//!         p.field("axles", |p| {
//!             for (i, &a) in self.axles.iter().enumerate() {
//!                 p.index(i, |p| if a == 0 { p.error_here(a, "must be > 0") });
//!             }
//!         });
//!     }
//! }
//!
//! let text = r#"{"tare_mass_t": -3, "axles": [1, 0]}"#;
//! let Err(err) = parse_str::<Car>("car.json", text) else { panic!() };
//! assert!(matches!(err, InputError::Invalid { .. }));
//! assert_eq!(err.to_string(), "\
//! error: car.json:1:17: tare_mass_t: must be > 0 t, found -3
//!   |
//! 1 | {\"tare_mass_t\": -3, \"axles\": [1, 0]}
//!   |                 ^^
//!
//! error: car.json:1:34: axles[1]: must be > 0, found 0
//!   |
//! 1 | {\"tare_mass_t\": -3, \"axles\": [1, 0]}
//!   |                                  ^
//!
//! 2 problems in car.json");
//! assert_eq!(exit_code(&err), 1);
//! ```

mod error;
mod locate;
mod path;
mod problems;

#[cfg(test)]
mod tests;

use std::path::Path;

use serde::de::DeserializeOwned;

pub use error::{
    Diagnostic, EXIT_INVALID_INPUT, EXIT_USAGE, InputError, Snippet, exit_code, render,
};
pub use locate::{Found, Lines, Located, Locator, Span, line_col, locate};
pub use path::{JsonPath, PathSeg};
pub use problems::{Problem, Problems, Validate, unit_of};

/// Like [`load_file`], then runs `check` (e.g. checks against other files); its
/// problems are reported in this file, with its paths.
pub fn load_file_checked<T: DeserializeOwned + Validate>(
    path: &Path,
    check: impl FnOnce(&T, &mut Problems),
) -> Result<T, InputError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| InputError::Io {
        file: file.clone(),
        source,
    })?;
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(&bytes);
    let text = std::str::from_utf8(bytes).map_err(|_| {
        // parse_bytes gives the proper error for text that is not UTF-8.
        parse_bytes::<T>(&file, bytes)
            .err()
            .unwrap_or_else(|| InputError::Io {
                file: file.clone(),
                source: std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8"),
            })
    })?;
    let value: T = deserialize_str(&file, text)?;
    // The file's own problems and those against the other files, all at once.
    let mut p = Problems::new();
    value.validate(&mut p);
    check(&value, &mut p);
    if p.is_empty() {
        Ok(value)
    } else {
        Err(invalid(&file, text, p.into_vec()))
    }
}

/// Deserializes `text` (named `file_name` in messages) and validates it.
pub fn parse_str<T: DeserializeOwned + Validate>(
    file_name: &str,
    text: &str,
) -> Result<T, InputError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let value: T = deserialize_str(file_name, text)?;
    let mut p = Problems::new();
    value.validate(&mut p);
    if p.is_empty() {
        Ok(value)
    } else {
        Err(invalid(file_name, text, p.into_vec()))
    }
}

/// Like [`parse_str`] for raw bytes, which must be UTF-8.
pub fn parse_bytes<T: DeserializeOwned + Validate>(
    file_name: &str,
    bytes: &[u8],
) -> Result<T, InputError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    match std::str::from_utf8(bytes) {
        Ok(text) => parse_str(file_name, text),
        Err(e) => {
            let at = e.valid_up_to();
            let lossy = String::from_utf8_lossy(bytes);
            let message = format!(
                "invalid UTF-8 (byte 0x{:02X}); input files must be UTF-8",
                bytes.get(at).copied().unwrap_or(0)
            );
            Err(syntax(
                file_name,
                &lossy,
                Span::new(at, at + 1),
                JsonPath::root(),
                message,
            ))
        }
    }
}

/// Reads, deserializes and validates the file at `path`.
pub fn load_file<T: DeserializeOwned + Validate>(path: &Path) -> Result<T, InputError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| InputError::Io {
        file: file.clone(),
        source,
    })?;
    parse_bytes(&file, &bytes)
}

/// Deserializes without running [`Validate`].
pub fn deserialize_str<T: DeserializeOwned>(file_name: &str, text: &str) -> Result<T, InputError> {
    let mut de = serde_json::Deserializer::from_str(text);
    match serde_path_to_error::deserialize::<_, T>(&mut de) {
        Ok(value) => match de.end() {
            Ok(()) => Ok(value),
            Err(e) => Err(from_serde(file_name, text, JsonPath::root(), &e)),
        },
        Err(e) => {
            let path = JsonPath::from_serde(e.path());
            Err(from_serde(file_name, text, path, e.inner()))
        }
    }
}

/// Turns collected problems into [`InputError::Invalid`], locating each one in `text`.
pub fn invalid(file_name: &str, text: &str, problems: Vec<Problem>) -> InputError {
    let mut locator = Locator::new(text);
    let lines = Lines::new(text);
    let problems = problems
        .into_iter()
        .map(|p| {
            let span = locator.locate(p.path.segments()).span;
            Diagnostic::from_lines(&lines, span, p.path, p.message)
        })
        .collect();
    InputError::Invalid {
        file: file_name.to_owned(),
        problems,
    }
}

fn syntax(file: &str, text: &str, span: Span, path: JsonPath, message: String) -> InputError {
    let d = Diagnostic::new(text, span, path, message);
    InputError::Syntax {
        file: file.to_owned(),
        line: d.line,
        column: d.column,
        path: d.path,
        message: d.message,
        snippet: Box::new(d.snippet),
    }
}

/// Text between the first pair of backticks in `message` after `prefix`.
fn quoted_after<'a>(message: &'a str, prefix: &str) -> Option<&'a str> {
    let rest = message.strip_prefix(prefix)?.strip_prefix('`')?;
    rest.split_once('`').map(|(name, _)| name)
}

/// Builds a `Syntax` error from a serde_json error. Data errors (wrong type,
/// unknown/missing field) point at the value or key found at `path`; others at
/// serde_json's position.
fn from_serde(file: &str, text: &str, mut path: JsonPath, e: &serde_json::Error) -> InputError {
    let full = e.to_string();
    let suffix = format!(" at line {} column {}", e.line(), e.column());
    let message = full.strip_suffix(&suffix).unwrap_or(&full).to_owned();

    // serde_json's column counts bytes; 1-based, 0 at a line start.
    let serde_at = if e.line() == 0 {
        0
    } else {
        Lines::new(text).line_span(e.line()).start + e.column().saturating_sub(1)
    };
    let serde_span = Span::new(serde_at, serde_at + 1);

    let span = if !e.is_data() || message.starts_with("duplicate field") {
        serde_span
    } else if let Some(name) = quoted_after(&message, "unknown field ") {
        if !matches!(path.segments().last(), Some(PathSeg::Key(k)) if k == name) {
            path.push(name);
        }
        let l = locate(text, path.segments());
        match l.found {
            Found::Value | Found::KeyOnly => l.key.unwrap_or(l.span),
            Found::Ancestor { .. } => serde_span,
        }
    } else {
        let l = locate(text, path.segments());
        match l.found {
            Found::Value | Found::KeyOnly => l.span,
            Found::Ancestor { .. } => serde_span,
        }
    };
    syntax(file, text, span, path, message)
}
