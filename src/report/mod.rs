//! Output writers: atomic file writes, CSV tables and SVG line charts.
//!
//! Every writer builds its output in memory (or a temporary file) and renames it over the
//! target, so a reader never sees a half-written file and a failed write leaves an existing
//! file untouched.

mod atomic;
mod csv;
mod svg;

use std::path::PathBuf;

pub use self::atomic::{write_atomic, write_atomic_with, write_json_atomic};
#[cfg(test)]
pub(crate) use self::csv::records_and_serde_text;
pub use self::csv::{
    Column, CsvRecord, Fields, columns_to_csv, rows_to_csv, write_columns_atomic, write_csv_atomic,
    write_records_atomic,
};
pub use self::svg::{
    Chart, DEFAULT_HEIGHT, DEFAULT_WIDTH, ReferenceLine, Series, SeriesStyle, render_svg,
    write_svg_atomic, write_svg_atomic_sized,
};

/// Errors from the output writers.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file system operation on `path` failed.
    #[error("cannot write {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// CSV serialization failed.
    #[error("CSV serialization failed")]
    Csv(#[from] ::csv::Error),
    /// JSON serialization failed.
    #[error("JSON serialization failed")]
    Json(#[from] serde_json::Error),
    /// Chart rendering failed.
    #[error("chart rendering failed: {0}")]
    Plot(String),
}

impl ReportError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ReportError::Io {
            path: path.into(),
            source,
        }
    }
}
