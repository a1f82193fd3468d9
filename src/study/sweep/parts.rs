//! Part files: the rows of one shard, appended as scenarios finish.
//!
//! `parts/part-IIII-of-NNNN.csv` starts with a line
//! `# railflow sweep part format=1 fingerprint=<hex> shard=I/N`, then the column header,
//! then one row per finished scenario in the order they finished. A row is written with one
//! `write` call and the file is never rewritten, so an interrupted run leaves complete rows
//! and at most one incomplete last line, which readers ignore and a resumed run cuts off.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Mutex;

use super::SweepError;
use super::plan::FORMAT_VERSION;

/// Shard `index` of `count` (0-based): the scenarios `s` with `s % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

impl Shard {
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    pub fn contains(&self, scenario: u64) -> bool {
        scenario % self.count == self.index
    }

    /// How many of `0..total` fall in this shard.
    pub fn len(&self, total: u64) -> u64 {
        if total > self.index {
            (total - self.index).div_ceil(self.count)
        } else {
            0
        }
    }

    pub fn is_empty(&self, total: u64) -> bool {
        self.len(total) == 0
    }

    /// The `j`-th scenario of this shard.
    pub fn scenario(&self, j: u64) -> u64 {
        self.index + j * self.count
    }

    /// The shard a cluster scheduler asks for through the environment (`var` looks a
    /// variable up): Slurm job arrays (`SLURM_ARRAY_TASK_ID` less `SLURM_ARRAY_TASK_MIN`, of
    /// `SLURM_ARRAY_TASK_COUNT`), else Kubernetes indexed jobs (`JOB_COMPLETION_INDEX`, of
    /// `RAILFLOW_SHARDS`, which the job must set to its `completions`). `None` outside both.
    pub fn from_env(var: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, String> {
        let num = |name: &str| -> Result<Option<u64>, String> {
            match var(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse::<u64>()
                    .map(Some)
                    .map_err(|_| format!("{name}={v:?} is not a whole number")),
            }
        };
        let shard = |index: u64, count: u64, from: &str| {
            if count == 0 || index >= count {
                Err(format!("{from}: shard {index} of {count} does not exist"))
            } else {
                Ok(Some(Shard { index, count }))
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = num("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; pass --shard I/N",
            )?;
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id
                .checked_sub(min)
                .ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
            return shard(index, count, "Slurm job array");
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = num("RAILFLOW_SHARDS")?.ok_or(
                "JOB_COMPLETION_INDEX is set (Kubernetes indexed job) but RAILFLOW_SHARDS is not: set it to the job's completions, or pass --shard I/N",
            )?;
            return shard(index, count, "Kubernetes indexed job");
        }
        Ok(None)
    }
}

impl FromStr for Shard {
    type Err = String;

    /// `I/N` with 0 <= I < N.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || format!("invalid shard {s:?}: expected I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The part file of `shard` under the results folder `dir`.
pub fn part_path(dir: &Path, shard: Shard) -> PathBuf {
    dir.join("parts")
        .join(format!("part-{:04}-of-{:04}.csv", shard.index, shard.count))
}

/// The part files (`*.csv`) in `parts_dir`, sorted by name.
pub fn list_parts(parts_dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
    let entries = match std::fs::read_dir(parts_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(SweepError::io(parts_dir, e)),
    };
    let mut out = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| SweepError::io(parts_dir, e))?.path();
        let name = path.file_name().unwrap_or_default().to_string_lossy();
        if name.starts_with("part-") && name.ends_with(".csv") {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn header_line(fingerprint: &str, shard: Shard) -> String {
    format!(
        "# railflow sweep part format={FORMAT_VERSION} fingerprint={fingerprint} shard={shard}\n"
    )
}

/// What a part file's first line says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PartHeader {
    pub fingerprint: String,
    pub shard: Shard,
}

fn parse_header(line: &str) -> Option<PartHeader> {
    let rest = line.trim_end().strip_prefix("# railflow sweep part ")?;
    let mut fingerprint = None;
    let mut shard = None;
    let mut format = None;
    for kv in rest.split(' ') {
        let (k, v) = kv.split_once('=')?;
        match k {
            "format" => format = v.parse::<u32>().ok(),
            "fingerprint" => fingerprint = Some(v.to_owned()),
            "shard" => shard = v.parse().ok(),
            _ => {}
        }
    }
    (format? == FORMAT_VERSION).then_some(())?;
    Some(PartHeader {
        fingerprint: fingerprint?,
        shard: shard?,
    })
}

/// The rows of one part file.
#[derive(Debug, Clone)]
pub struct PartScan {
    pub header: PartHeader,
    /// Length of the file up to its last complete line.
    pub complete_len: u64,
    /// Bytes after that (an interrupted write), ignored.
    pub incomplete_tail: u64,
}

/// Reads the part file `path`, checking its header against `fingerprint` and `columns`,
/// and calls `row(scenario, offset, len)` for every complete row.
pub fn scan_part(
    path: &Path,
    fingerprint: &str,
    header_row: &[u8],
    total: u64,
    mut row: impl FnMut(u64, u64, u32) -> Result<(), SweepError>,
) -> Result<PartScan, SweepError> {
    let file = File::open(path).map_err(|e| SweepError::io(path, e))?;
    let mut r = BufReader::new(file);
    let bad = |why: String| SweepError::Part {
        path: path.to_owned(),
        reason: why,
    };
    let mut line = Vec::new();
    r.read_until(b'\n', &mut line)
        .map_err(|e| SweepError::io(path, e))?;
    let header = std::str::from_utf8(&line)
        .ok()
        .and_then(parse_header)
        .ok_or_else(|| bad("not a railflow sweep part file of this version (first line)".into()))?;
    if header.fingerprint != fingerprint {
        return Err(SweepError::Foreign {
            path: path.to_owned(),
            found: header.fingerprint,
            expected: fingerprint.to_owned(),
        });
    }
    let mut offset = line.len() as u64;
    line.clear();
    r.read_until(b'\n', &mut line)
        .map_err(|e| SweepError::io(path, e))?;
    if line.as_slice() != header_row {
        if !line.ends_with(b"\n") {
            // Interrupted before the column header was complete.
            return Ok(PartScan {
                header,
                complete_len: offset,
                incomplete_tail: line.len() as u64,
            });
        }
        return Err(bad("its column header is not this sweep's".into()));
    }
    offset += line.len() as u64;
    loop {
        line.clear();
        let n = r
            .read_until(b'\n', &mut line)
            .map_err(|e| SweepError::io(path, e))?;
        if n == 0 {
            return Ok(PartScan {
                header,
                complete_len: offset,
                incomplete_tail: 0,
            });
        }
        if !line.ends_with(b"\n") {
            return Ok(PartScan {
                header,
                complete_len: offset,
                incomplete_tail: n as u64,
            });
        }
        let first = line.split(|&b| b == b',').next().unwrap_or_default();
        let scenario = std::str::from_utf8(first)
            .ok()
            .and_then(|s| s.parse::<u64>().ok())
            .filter(|&s| s < total)
            .ok_or_else(|| {
                bad(format!(
                    "row at byte {offset} has no scenario index below {total}"
                ))
            })?;
        row(scenario, offset, n as u32)?;
        offset += n as u64;
    }
}

/// Reads `len` bytes at `offset` of `file`.
pub fn read_row(file: &mut File, offset: u64, len: u32, buf: &mut Vec<u8>) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    buf.resize(len as usize, 0);
    file.read_exact(buf)
}

/// Appends rows to a shard's part file, one `write` per row.
pub struct PartWriter {
    pub path: PathBuf,
    file: Mutex<File>,
}

impl PartWriter {
    /// Opens the part file of `shard` for appending, creating it with its header lines
    /// (atomically), or cutting off an incomplete last line left by an interrupted run.
    pub fn open(
        dir: &Path,
        shard: Shard,
        fingerprint: &str,
        header_row: &[u8],
        complete_len: Option<u64>,
    ) -> Result<Self, SweepError> {
        let path = part_path(dir, shard);
        let parent = path.parent().expect("parts folder");
        std::fs::create_dir_all(parent).map_err(|e| SweepError::io(parent, e))?;
        let file = match complete_len {
            Some(len) => {
                let f = OpenOptions::new()
                    .write(true)
                    .open(&path)
                    .map_err(|e| SweepError::io(&path, e))?;
                f.set_len(len).map_err(|e| SweepError::io(&path, e))?;
                drop(f);
                let mut f = OpenOptions::new()
                    .append(true)
                    .open(&path)
                    .map_err(|e| SweepError::io(&path, e))?;
                if len == 0 {
                    write_headers(&mut f, fingerprint, shard, header_row)
                        .map_err(|e| SweepError::io(&path, e))?;
                } else if len == header_line(fingerprint, shard).len() as u64 {
                    f.write_all(header_row)
                        .map_err(|e| SweepError::io(&path, e))?;
                }
                f
            }
            None => {
                // Written whole to a temporary file and renamed into place: the shards
                // of a job array start together and each scans every part file, so a
                // part file must never be seen without its header lines.
                let mut headers = Vec::new();
                write_headers(&mut headers, fingerprint, shard, header_row)
                    .map_err(|e| SweepError::io(&path, e))?;
                crate::report::write_atomic(&path, &headers)?;
                OpenOptions::new()
                    .append(true)
                    .open(&path)
                    .map_err(|e| SweepError::io(&path, e))?
            }
        };
        Ok(PartWriter {
            path,
            file: Mutex::new(file),
        })
    }

    /// Appends one complete row.
    pub fn append(&self, row: &[u8]) -> Result<(), SweepError> {
        let mut f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        f.write_all(row).map_err(|e| SweepError::io(&self.path, e))
    }

    /// Flushes the rows to stable storage.
    pub fn sync(&self) -> Result<(), SweepError> {
        let f = self.file.lock().unwrap_or_else(|e| e.into_inner());
        f.sync_all().map_err(|e| SweepError::io(&self.path, e))
    }
}

fn write_headers(
    f: &mut impl Write,
    fingerprint: &str,
    shard: Shard,
    header_row: &[u8],
) -> std::io::Result<()> {
    let mut bytes = header_line(fingerprint, shard).into_bytes();
    bytes.extend_from_slice(header_row);
    f.write_all(&bytes)
}

/// A set of scenario indices, one bit each.
#[derive(Debug, Clone, Default)]
pub struct ScenarioSet {
    words: Vec<u64>,
    len: u64,
}

impl ScenarioSet {
    pub fn new(total: u64) -> Self {
        ScenarioSet {
            words: vec![0; total.div_ceil(64) as usize],
            len: 0,
        }
    }

    /// Adds `s`; false when it was already there.
    pub fn insert(&mut self, s: u64) -> bool {
        let (w, b) = ((s / 64) as usize, s % 64);
        let had = self.words[w] >> b & 1 == 1;
        self.words[w] |= 1 << b;
        self.len += u64::from(!had);
        !had
    }

    pub fn contains(&self, s: u64) -> bool {
        self.words
            .get((s / 64) as usize)
            .is_some_and(|w| w >> (s % 64) & 1 == 1)
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// `3, 7-9, 12` for sorted indices.
pub fn ranges(indices: &[u64]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            i += 1;
            end += 1;
        }
        out.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    out.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression (a sharded sweep's CI run, 2026-12-15): the shards of a job array start
    /// together, and each scans every part file at its start; one shard read another's
    /// part file between its creation and its header lines ("not a railflow sweep part
    /// file of this version (first line)") and failed. A part file must appear with its
    /// header lines in place.
    #[test]
    fn a_part_file_never_shows_without_its_headers() {
        let header_row = b"scenario,status\n";
        for round in 0..50 {
            let tmp = tempfile::tempdir().unwrap();
            let dir = tmp.path().to_owned();
            let parts = dir.join("parts");
            std::fs::create_dir_all(&parts).unwrap();
            let done = std::sync::atomic::AtomicBool::new(false);
            std::thread::scope(|scope| {
                scope.spawn(|| {
                    for index in 0..16 {
                        let shard = Shard { index, count: 16 };
                        PartWriter::open(&dir, shard, "fp", header_row, None).unwrap();
                    }
                    done.store(true, std::sync::atomic::Ordering::SeqCst);
                });
                loop {
                    let finished = done.load(std::sync::atomic::Ordering::SeqCst);
                    for path in list_parts(&parts).unwrap() {
                        let scan = scan_part(&path, "fp", header_row, 16, |_, _, _| Ok(()));
                        assert!(scan.is_ok(), "round {round}: {path:?}: {scan:?}");
                    }
                    if finished {
                        break;
                    }
                }
            });
        }
    }

    #[test]
    fn shards_partition_the_scenarios() {
        let total = 10;
        let shards: Vec<Shard> = (0..3).map(|i| Shard { index: i, count: 3 }).collect();
        let lens: Vec<u64> = shards.iter().map(|s| s.len(total)).collect();
        assert_eq!(lens, [4, 3, 3]);
        for s in 0..total {
            assert_eq!(shards.iter().filter(|x| x.contains(s)).count(), 1);
        }
        assert_eq!(shards[2].scenario(2), 8);
        assert_eq!("1/4".parse::<Shard>(), Ok(Shard { index: 1, count: 4 }));
        assert!("4/4".parse::<Shard>().is_err());
        assert!("x".parse::<Shard>().is_err());
        assert_eq!(Shard { index: 5, count: 8 }.len(3), 0);
    }

    #[test]
    fn shards_come_from_slurm_or_kubernetes() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(Shard::from_env(env(&[])), Ok(None));
        assert_eq!(
            Shard::from_env(env(&[
                ("SLURM_ARRAY_TASK_ID", "3"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
                ("SLURM_ARRAY_TASK_COUNT", "3")
            ])),
            Ok(Some(Shard { index: 2, count: 3 }))
        );
        assert_eq!(
            Shard::from_env(env(&[
                ("JOB_COMPLETION_INDEX", "0"),
                ("RAILFLOW_SHARDS", "2")
            ])),
            Ok(Some(Shard { index: 0, count: 2 }))
        );
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0")])).is_err());
        assert!(
            Shard::from_env(env(&[
                ("SLURM_ARRAY_TASK_ID", "4"),
                ("SLURM_ARRAY_TASK_COUNT", "4")
            ]))
            .is_err()
        );
    }

    #[test]
    fn headers_round_trip_and_sets_count() {
        let s = Shard { index: 1, count: 3 };
        let h = parse_header(&header_line("00ff", s)).unwrap();
        assert_eq!(
            h,
            PartHeader {
                fingerprint: "00ff".into(),
                shard: s
            }
        );
        let mut set = ScenarioSet::new(130);
        assert!(set.insert(129) && !set.insert(129) && set.insert(0));
        assert!(set.contains(129) && !set.contains(128) && !set.contains(1000));
        assert_eq!(set.len(), 2);
        assert_eq!(ranges(&[1, 3, 4, 5, 9]), "1, 3-5, 9");
    }
}
