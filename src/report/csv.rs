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

/// A record of a large table written without serde by [`write_records_atomic`] (a
/// day's train samples and trajectories, some 10 MB each, and its service stops, which
/// the serde path formatted at about 4,300 instructions per row of eight fields).
pub trait CsvRecord {
    /// The header: one name per field.
    const HEADER: &'static [&'static str];
    /// Appends this record's fields, in the header's order.
    fn write_fields(&self, fields: &mut Fields<'_>);
}

impl<R: CsvRecord> CsvRecord for &R {
    const HEADER: &'static [&'static str] = R::HEADER;
    fn write_fields(&self, fields: &mut Fields<'_>) {
        (**self).write_fields(fields);
    }
}

/// The fields of one CSV record, written with the rules of the csv crate's default
/// writer (those of [`write_csv_atomic`], so that either gives the same bytes): `,`
/// between fields and `\n` after the record; a field holding `,`, `"`, `\r` or `\n`
/// quoted, with its quotes doubled; an empty record written `""`; numbers in ryu's
/// shortest round-trip form, as the csv crate's serializer writes them.
pub struct Fields<'a> {
    out: &'a mut Vec<u8>,
    start: usize,
    count: usize,
}

impl<'a> Fields<'a> {
    fn new(out: &'a mut Vec<u8>) -> Self {
        let start = out.len();
        Fields {
            out,
            start,
            count: 0,
        }
    }

    fn separate(&mut self) {
        if self.count > 0 {
            self.out.push(b',');
        }
        self.count += 1;
    }

    /// A floating-point field (`NaN`, `inf`, `-inf` when not finite).
    pub fn f64(&mut self, v: f64) {
        self.separate();
        // ryu writes a non-zero integer below 2^53 (every one of them exact) as its digits
        // and `.0`, which the integer formatter writes in a fraction of the time: the
        // times, and many chainages and powers, of a day's samples.
        if v.fract() == 0.0 && v != 0.0 && v.abs() < EXACT_INTEGERS {
            self.out
                .extend_from_slice(itoa::Buffer::new().format(v as i64).as_bytes());
            self.out.extend_from_slice(b".0");
        } else {
            self.out
                .extend_from_slice(ryu::Buffer::new().format(v).as_bytes());
        }
    }

    /// An integer field.
    pub fn u64(&mut self, v: u64) {
        self.separate();
        self.out
            .extend_from_slice(itoa::Buffer::new().format(v).as_bytes());
    }

    /// An empty field (what the csv crate writes for `None`).
    pub fn empty(&mut self) {
        self.separate();
    }

    /// [`Self::f64`], or an empty field for `None`.
    pub fn opt_f64(&mut self, v: Option<f64>) {
        match v {
            Some(v) => self.f64(v),
            None => self.empty(),
        }
    }

    /// A text field.
    pub fn str(&mut self, s: &str) {
        self.separate();
        let b = s.as_bytes();
        if b.iter().any(|&c| matches!(c, b',' | b'"' | b'\r' | b'\n')) {
            self.out.push(b'"');
            for &c in b {
                if c == b'"' {
                    self.out.push(b'"');
                }
                self.out.push(c);
            }
            self.out.push(b'"');
        } else {
            self.out.extend_from_slice(b);
        }
    }

    /// A text field from `Display` (formatted on the stack when it fits 64 bytes).
    pub fn display(&mut self, d: impl std::fmt::Display) {
        let mut buf = [0u8; 64];
        let mut cursor = io::Cursor::new(&mut buf[..]);
        match write!(cursor, "{d}").map(|()| cursor.position() as usize) {
            Ok(n) => self.str(std::str::from_utf8(&buf[..n]).unwrap_or_default()),
            Err(_) => self.str(&d.to_string()),
        }
    }

    fn end(self) {
        if self.out.len() == self.start {
            self.out.extend_from_slice(b"\"\"");
        }
        self.out.push(b'\n');
    }
}

/// 2^53: below it every integer is a float (see [`Fields::f64`]).
const EXACT_INTEGERS: f64 = 9_007_199_254_740_992.0;

/// Bytes buffered by [`write_records_atomic`] before each write to the file.
const RECORD_BUFFER: usize = 1 << 16;

/// Writes `rows` as a CSV file at `path`, atomically: the header of `R`, then one
/// record per row; no rows give an empty file (as [`write_csv_atomic`]).
pub fn write_records_atomic<R: CsvRecord>(
    path: &Path,
    rows: impl IntoIterator<Item = R>,
) -> Result<(), ReportError> {
    write_atomic_with(path, |file| {
        let mut rows = rows.into_iter().peekable();
        if rows.peek().is_none() {
            return Ok(());
        }
        let mut buf = Vec::with_capacity(RECORD_BUFFER + 1024);
        let mut header = Fields::new(&mut buf);
        for name in R::HEADER {
            header.str(name);
        }
        header.end();
        for row in rows {
            let mut fields = Fields::new(&mut buf);
            row.write_fields(&mut fields);
            fields.end();
            if buf.len() >= RECORD_BUFFER {
                file.write_all(&buf)?;
                buf.clear();
            }
        }
        file.write_all(&buf)
    })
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

/// The files `write_records_atomic` and `write_csv_atomic` (the csv crate's serializer)
/// write from the same rows, as text (for the tests of each [`CsvRecord`]).
#[cfg(test)]
pub(crate) fn records_and_serde_text<R: CsvRecord + Serialize>(rows: &[R]) -> (String, String) {
    let tmp = tempfile::tempdir().unwrap();
    let (fast, serde) = (tmp.path().join("fast.csv"), tmp.path().join("serde.csv"));
    write_records_atomic(&fast, rows).unwrap();
    write_csv_atomic(&serde, rows).unwrap();
    let text = |p: &Path| String::from_utf8(std::fs::read(p).unwrap()).unwrap();
    (text(&fast), text(&serde))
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

    /// A row for `write_records_atomic` and, to compare, for serde.
    #[derive(Serialize)]
    struct Record {
        x: f64,
        name: String,
        y: f64,
        n: u64,
        opt: Option<f64>,
    }

    impl CsvRecord for Record {
        const HEADER: &'static [&'static str] = &["x", "name", "y", "n", "opt"];
        fn write_fields(&self, f: &mut Fields<'_>) {
            f.f64(self.x);
            f.str(&self.name);
            f.f64(self.y);
            f.u64(self.n);
            f.opt_f64(self.opt);
        }
    }

    fn same_bytes_as_serde(rows: &[Record]) -> bool {
        let (fast, serde) = records_and_serde_text(rows);
        fast == serde
    }

    proptest::proptest! {
        /// Any float (its bits at random), any integer-valued one (the integer fast
        /// path and its edges at 2^53) and any text (quotes, delimiters, line breaks).
        #[test]
        fn records_are_the_serde_bytes(
            bits in proptest::prelude::any::<u64>(),
            int in -(1i64 << 54)..(1i64 << 54),
            name in "[a-z,\"\r\n -]{0,6}",
        ) {
            let rows = [
                Record { x: f64::from_bits(bits), name: name.clone(), y: int as f64, n: bits, opt: None },
                Record { x: int as f64 / 8.0, name: String::new(), y: -(int as f64), n: 0, opt: Some(f64::from_bits(bits)) },
            ];
            proptest::prop_assert!(same_bytes_as_serde(&rows));
        }
    }

    #[test]
    fn records_edge_cases_are_the_serde_bytes() {
        let specials = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1e15,
            9_007_199_254_740_991.0,
            9_007_199_254_740_992.0,
            1e16,
            1e21,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
        ];
        let rows: Vec<Record> = specials
            .iter()
            .map(|&v| Record {
                x: v,
                name: "a\"b".into(),
                y: -v,
                n: u64::MAX,
                opt: Some(v),
            })
            .collect();
        assert!(same_bytes_as_serde(&rows));
        let tmp = tempfile::tempdir().unwrap();
        let empty = tmp.path().join("empty.csv");
        write_records_atomic(&empty, Vec::<Record>::new()).unwrap();
        assert!(std::fs::read(&empty).unwrap().is_empty());
        // Past the buffer: many rows.
        let many: Vec<Record> = (0..20_000)
            .map(|k| Record {
                x: f64::from(k) * 0.37,
                name: format!("s{k}"),
                y: f64::from(k),
                n: k as u64,
                opt: (k % 3 == 0).then_some(0.5),
            })
            .collect();
        assert!(same_bytes_as_serde(&many));
    }

    /// A record whose only field is empty is written `""` (as the csv crate does).
    #[test]
    fn empty_single_field_record_is_quoted() {
        struct One(&'static str);
        impl CsvRecord for One {
            const HEADER: &'static [&'static str] = &["a"];
            fn write_fields(&self, f: &mut Fields<'_>) {
                f.str(self.0);
            }
        }
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("one.csv");
        write_records_atomic(&path, [One(""), One("x")]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "a\n\"\"\nx\n");
        let mut w = ::csv::Writer::from_writer(Vec::new());
        w.write_record(["a"]).unwrap();
        w.write_record([""]).unwrap();
        w.write_record(["x"]).unwrap();
        assert_eq!(w.into_inner().unwrap(), b"a\n\"\"\nx\n");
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
