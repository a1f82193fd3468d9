//! `railflow merge`: part files -> `scenarios.csv` in scenario order, then the
//! aggregated outputs. A single-machine `railflow sweep` ends with the same merge, so both
//! give the same files.
//!
//! Memory: the merge keeps 16 bytes per scenario (where its row is) and the statistics of
//! every point, never the rows themselves: rows are copied from the parts one by one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::SweepError;
use super::aggregate::{Aggregator, PointResult, contingency, contingency_rows, points_rows};
use super::exec::{header_row, read_manifest};
use super::parts::{list_parts, ranges, scan_part};
use super::plan::Manifest;
use super::report::{SweepSummary, write_plots};
use crate::report;

/// What a merge found and wrote.
#[derive(Debug, Clone)]
pub struct MergeReport {
    pub manifest: Manifest,
    pub out: PathBuf,
    pub parts: Vec<PathBuf>,
    pub present: u64,
    pub failed: u64,
    pub missing: u64,
    pub written: Vec<PathBuf>,
    pub summary: SweepSummary,
}

#[derive(Debug, Clone, Copy, Default)]
struct Loc {
    offset: u64,
    len: u32,
    file: u32,
}

/// The folder holding `manifest.json` for a PART_DIR argument (a results folder, or its
/// `parts/` folder), and the folder of its part files.
fn locate(dir: &Path) -> Result<(PathBuf, PathBuf), SweepError> {
    if dir.join("manifest.json").is_file() {
        return Ok((dir.to_owned(), dir.join("parts")));
    }
    if let Some(parent) = dir.parent()
        && parent.join("manifest.json").is_file()
    {
        return Ok((parent.to_owned(), dir.to_owned()));
    }
    Err(SweepError::NotResults(dir.to_owned()))
}

/// The manifest of the sweep whose parts are in `dir` (a results or parts folder).
pub fn manifest_of(dir: &Path) -> Result<Manifest, SweepError> {
    let (mdir, _) = locate(dir)?;
    read_manifest(&mdir)?.ok_or_else(|| SweepError::NotResults(dir.to_owned()))
}

/// Merges the parts under `dirs` into `out`. Fails listing the missing scenarios (and their
/// shards) unless `allow_missing`, in which case points are aggregated over what is there.
pub fn merge_parts(
    dirs: &[PathBuf],
    out: &Path,
    allow_missing: bool,
) -> Result<MergeReport, SweepError> {
    let mut manifest: Option<(PathBuf, Manifest)> = None;
    let mut files: Vec<PathBuf> = Vec::new();
    for dir in dirs {
        let (mdir, pdir) = locate(dir)?;
        let m = read_manifest(&mdir)?.ok_or_else(|| SweepError::NotResults(dir.clone()))?;
        match &manifest {
            Some((first, known)) if known.fingerprint != m.fingerprint => {
                return Err(SweepError::Mixed {
                    a: first.clone(),
                    b: mdir.join("manifest.json"),
                });
            }
            Some(_) => {}
            None => manifest = Some((mdir.join("manifest.json"), m)),
        }
        for p in list_parts(&pdir)? {
            let canonical = p.canonicalize().map_err(|e| SweepError::io(&p, e))?;
            if !files.contains(&canonical) {
                files.push(canonical);
            }
        }
    }
    let (_, manifest) = manifest.ok_or_else(|| SweepError::NotResults(PathBuf::new()))?;
    if files.is_empty() {
        return Err(SweepError::NoParts(
            dirs.iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        ));
    }
    let header = header_row(&manifest);
    let total = manifest.scenarios;
    let mut index = vec![Loc::default(); total as usize];
    let mut handles: Vec<File> = Vec::new();
    let mut shard_counts: Vec<u64> = Vec::new();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for (f, path) in files.iter().enumerate() {
        handles.push(File::open(path).map_err(|e| SweepError::io(path, e))?);
        let scan = scan_part(
            path,
            &manifest.fingerprint,
            &header,
            total,
            |s, offset, len| {
                let here = Loc {
                    offset,
                    len,
                    file: f as u32,
                };
                let known = index[s as usize];
                if known.len == 0 {
                    index[s as usize] = here;
                    return Ok(());
                }
                let read = |l: Loc, handles: &mut [File], buf: &mut Vec<u8>| {
                    super::parts::read_row(&mut handles[l.file as usize], l.offset, l.len, buf)
                        .map_err(|e| SweepError::io(&files[l.file as usize], e))
                };
                read(known, &mut handles, &mut a)?;
                read(here, &mut handles, &mut b)?;
                if a != b {
                    return Err(SweepError::Conflict {
                        scenario: s,
                        a: files[known.file as usize].clone(),
                        b: path.clone(),
                    });
                }
                Ok(())
            },
        )?;
        if !shard_counts.contains(&scan.header.shard.count) {
            shard_counts.push(scan.header.shard.count);
        }
    }
    let missing: Vec<u64> = (0..total).filter(|&s| index[s as usize].len == 0).collect();
    if !missing.is_empty() && !allow_missing {
        let shards = match shard_counts.as_slice() {
            [n] if *n > 1 => {
                let mut ids: Vec<u64> = missing.iter().map(|s| s % n).collect();
                ids.sort_unstable();
                ids.dedup();
                format!(
                    "; they belong to shard{} {} of {n}: rerun `railflow sweep FILE --shard I/{n}` for {}",
                    if ids.len() > 1 { "s" } else { "" },
                    ranges(&ids),
                    if ids.len() > 1 { "each" } else { "it" },
                )
            }
            _ => "; rerun `railflow sweep FILE` to run them".into(),
        };
        let mut list = ranges(&missing);
        if list.len() > 400 {
            let cut = list[..400].rfind(',').unwrap_or(400);
            list.truncate(cut);
            list.push_str(", ...");
        }
        return Err(SweepError::Missing {
            missing: missing.len() as u64,
            total,
            list,
            shards,
        });
    }
    let mut agg = Aggregator::new(&manifest);
    let mut failed = 0u64;
    let scenarios_path = out.join("scenarios.csv");
    let mut row = Vec::new();
    report::write_atomic_with(&scenarios_path, |file| {
        let mut w = BufWriter::new(file);
        w.write_all(&header)?;
        let mut record = csv::StringRecord::new();
        for s in 0..total {
            let l = index[s as usize];
            if l.len == 0 {
                continue;
            }
            super::parts::read_row(&mut handles[l.file as usize], l.offset, l.len, &mut row)?;
            w.write_all(&row)?;
            let mut r = csv::ReaderBuilder::new()
                .has_headers(false)
                .from_reader(row.as_slice());
            if !r.read_record(&mut record).map_err(std::io::Error::other)? {
                return Err(std::io::Error::other(format!("scenario {s}: empty row")));
            }
            failed += u64::from(record.get(8) != Some("ok"));
            agg.add(&record)
                .map_err(|e| std::io::Error::other(format!("scenario {s}: {e}")))?;
        }
        w.flush()
    })?;
    let results = agg.finish();
    let mut written = vec![scenarios_path];
    let present = total - missing.len() as u64;
    written.extend(write_aggregates(
        &manifest,
        &results,
        out,
        present,
        failed,
        missing.len() as u64,
    )?);
    let summary = SweepSummary::new(&manifest, &results, present, failed, missing.len() as u64);
    Ok(MergeReport {
        manifest,
        out: out.to_owned(),
        parts: files,
        present,
        failed,
        missing: missing.len() as u64,
        written,
        summary,
    })
}

fn write_aggregates(
    m: &Manifest,
    results: &[PointResult],
    out: &Path,
    present: u64,
    failed: u64,
    missing: u64,
) -> Result<Vec<PathBuf>, SweepError> {
    let mut written = Vec::new();
    let path = out.join("points.csv");
    report::write_csv_atomic(&path, points_rows(m, results))?;
    written.push(path);
    let summary = SweepSummary::new(m, results, present, failed, missing);
    let path = out.join("summary.json");
    report::write_json_atomic(&path, &summary)?;
    written.push(path);
    let groups = contingency(m, results);
    if !groups.is_empty() {
        let path = out.join("contingency.csv");
        report::write_csv_atomic(&path, contingency_rows(&groups))?;
        written.push(path);
    }
    written.extend(write_plots(m, results, out)?);
    Ok(written)
}
