//! CSV tables, serialized in memory and written atomically.

use std::path::Path;

use serde::Serialize;

use std::io::{self, BufWriter, Write};

use super::{ReportError, write_atomic, write_atomic_with};

/// Serializes `rows` to CSV bytes; the header comes from the first row's field names.
///
/// With no rows the output is empty (no header either: there is no row to take it from).
pub fn rows_to_csv<R: Serialize>(
    rows: impl IntoIterator<Item = R>,
) -> Result<Vec<u8>, ReportError> {
    Ok(serialize_rows(Vec::new(), rows)?)
}

/// Serializes `rows` into `out` (header from the first row), flushed; returns `out`.
fn serialize_rows<W: io::Write, R: Serialize>(
    out: W,
    rows: impl IntoIterator<Item = R>,
) -> Result<W, ::csv::Error> {
    let mut w = ::csv::Writer::from_writer(out);
    for row in rows {
        w.serialize(row)?;
    }
    w.into_inner()
        .map_err(|e| ::csv::Error::from(e.into_error()))
}

/// Writes `rows` as a CSV file at `path`, atomically; the bytes are those of
/// [`rows_to_csv`], serialized straight into the temporary file through a buffer (a day's
/// train samples are some 10 MB: no copy of them is built in memory).
pub fn write_csv_atomic<R: Serialize>(
    path: &Path,
    rows: impl IntoIterator<Item = R>,
) -> Result<(), ReportError> {
    // A serialization error (not an I/O one) is kept aside and reported as such.
    let mut csv_error = None;
    let written = write_atomic_with(path, |file| {
        match serialize_rows(BufWriter::with_capacity(1 << 16, file), rows) {
            Ok(mut buffered) => buffered.flush(),
            Err(e) => {
                let message = e.to_string();
                if !e.is_io_error() {
                    csv_error = Some(e);
                } else if let ::csv::ErrorKind::Io(io) = e.into_kind() {
                    return Err(io);
                }
                Err(io::Error::other(message))
            }
        }
    });
    match csv_error {
        Some(e) => Err(ReportError::Csv(e)),
        None => written,
    }
}

/// One named column of a column-oriented table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column<'a> {
    pub name: &'a str,
    pub values: &'a [f64],
}

impl<'a> Column<'a> {
    pub fn new(name: &'a str, values: &'a [f64]) -> Self {
        Column { name, values }
    }
}

/// Serializes columns side by side: a header of names, then one row per index.
///
/// Shorter columns are padded with empty cells. Values use Rust's shortest round-trip
/// formatting; non-finite ones are written `NaN`, `inf`, `-inf`.
pub fn columns_to_csv(columns: &[Column<'_>]) -> Result<Vec<u8>, ReportError> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    if columns.is_empty() {
        return Ok(Vec::new());
    }
    w.write_record(columns.iter().map(|c| c.name))?;
    let len = columns.iter().map(|c| c.values.len()).max().unwrap_or(0);
    let mut record = Vec::with_capacity(columns.len());
    for i in 0..len {
        record.clear();
        record.extend(
            columns
                .iter()
                .map(|c| c.values.get(i).map_or_else(String::new, |&v| format_f64(v))),
        );
        w.write_record(&record)?;
    }
    w.into_inner()
        .map_err(|e| ReportError::Csv(::csv::Error::from(e.into_error())))
}

/// Shortest round-trip text, in exponent form for very large or small magnitudes.
fn format_f64(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Writes columns as a CSV file at `path`, atomically (see [`columns_to_csv`]).
pub fn write_columns_atomic(path: &Path, columns: &[Column<'_>]) -> Result<(), ReportError> {
    write_atomic(path, &columns_to_csv(columns)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Row {
        time_s: f64,
        train: String,
        voltage_v: Option<f64>,
        count: u32,
    }

    fn rows() -> Vec<Row> {
        vec![
            Row {
                time_s: 0.0,
                train: "IC 1, \"fast\"".into(),
                voltage_v: Some(749.125),
                count: 3,
            },
            Row {
                time_s: 0.1 + 0.2,
                train: "line\nbreak".into(),
                voltage_v: None,
                count: 0,
            },
        ]
    }

    #[test]
    fn rows_round_trip() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("out/rows.csv");
        write_csv_atomic(&path, rows()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("time_s,train,voltage_v,count\n"), "{text}");
        let back: Vec<Row> = ::csv::Reader::from_path(&path)
            .unwrap()
            .deserialize()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back, rows());
    }

    /// The streamed file holds exactly `rows_to_csv`'s bytes, also past the buffer size;
    /// a row that cannot be serialized is a CSV error and leaves no file behind.
    #[test]
    fn streamed_file_is_rows_to_csv() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("many.csv");
        let many: Vec<Row> = (0..5000).flat_map(|_| rows()).collect();
        write_csv_atomic(&path, &many).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), rows_to_csv(&many).unwrap());

        #[derive(Serialize)]
        struct Nested {
            inner: std::collections::BTreeMap<String, f64>,
        }
        let bad = tmp.path().join("bad.csv");
        let rows = [Nested {
            inner: [("a".to_string(), 1.0)].into(),
        }];
        assert!(matches!(
            write_csv_atomic(&bad, rows),
            Err(ReportError::Csv(_))
        ));
        let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "only many.csv remains");
    }

    #[test]
    fn rows_by_reference() {
        let rows = rows();
        let bytes = rows_to_csv(&rows).unwrap();
        assert_eq!(bytes, rows_to_csv(rows.clone()).unwrap());
    }

    #[test]
    fn no_rows_gives_empty_output() {
        assert!(rows_to_csv(Vec::<Row>::new()).unwrap().is_empty());
    }

    #[test]
    fn unsupported_shape_is_csv_error_and_writes_nothing() {
        #[derive(Serialize)]
        struct Nested {
            inner: Vec<Vec<u8>>,
        }
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("bad.csv");
        let err = write_csv_atomic(
            &path,
            [Nested {
                inner: vec![vec![1]],
            }],
        )
        .unwrap_err();
        assert!(matches!(err, ReportError::Csv(_)), "{err:?}");
        assert!(!path.exists());
    }

    #[test]
    fn columns_round_trip_with_padding_and_non_finite() {
        let t = [0.0, 0.5, 1.0];
        let v = [750.0, f64::NAN, f64::NEG_INFINITY];
        let short = [1e-300];
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("cols.csv");
        write_columns_atomic(
            &path,
            &[
                Column::new("t_s", &t),
                Column::new("u_v", &v),
                Column::new("x", &short),
            ],
        )
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "t_s,u_v,x\n0,750,1e-300\n0.5,NaN,\n1,-inf,\n");

        let mut r = ::csv::Reader::from_path(&path).unwrap();
        assert_eq!(r.headers().unwrap(), vec!["t_s", "u_v", "x"]);
        let recs: Vec<::csv::StringRecord> = r.records().collect::<Result<_, _>>().unwrap();
        let parsed: Vec<f64> = recs.iter().map(|r| r[1].parse().unwrap()).collect();
        assert_eq!(parsed[0], 750.0);
        assert!(parsed[1].is_nan());
        assert_eq!(parsed[2], f64::NEG_INFINITY);
        assert_eq!(recs[0][2].parse::<f64>().unwrap(), 1e-300);
    }

    #[test]
    fn columns_edge_cases() {
        assert!(columns_to_csv(&[]).unwrap().is_empty());
        for v in [
            0.1 + 0.2,
            -0.0,
            1e-5,
            9.99e-6,
            1e16,
            1.5e20,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
        ] {
            let s = format_f64(v);
            assert!(s.len() <= 25, "{s}");
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{s}");
        }
        let bytes = columns_to_csv(&[Column::new("a", &[]), Column::new("b,c", &[])]).unwrap();
        assert_eq!(bytes, b"a,\"b,c\"\n");
    }
}
