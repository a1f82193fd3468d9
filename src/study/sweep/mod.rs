//! `railflow sweep` and `railflow merge`: many scenarios of one study (issue 6).
//!
//! A sweep file ([`crate::model::Sweep`]) names a base study and the dimensions to vary:
//! headway, random disturbances, outage cases, substation types, rolling stock; and the
//! Monte Carlo repetitions of each point. [`SweepPlan`] expands it:
//!
//! - Points are the cartesian product of the dimensions, numbered in mixed radix with
//!   headway varying fastest, then disturbance, outage case, substation type and rolling
//!   stock ([`plan::Dimensions`]). Scenario `s` is repetition `s % R` of point `s / R`.
//! - Each scenario's random numbers come from ChaCha20 keyed by the master seed, on stream
//!   `s` (or on stream `r` with `common_random_numbers`): see [`random`]. A scenario's
//!   result is thus a function of the sweep and its index alone, whatever the thread count,
//!   the order of execution or the sharding.
//! - [`run_sweep`] runs the scenarios of one shard (`s % N == I`) on a rayon pool,
//!   appending one row per finished scenario to `parts/part-IIII-of-NNNN.csv` (memory does
//!   not grow with the number of scenarios), skipping scenarios already in a part (resume),
//!   and stopping cleanly when asked. Its scenarios share their leg plans
//!   ([`crate::traffic::legs::LegPlanCache`]): each distinct plan is computed once.
//! - [`merge_parts`] puts the rows of all parts in scenario order into `scenarios.csv` and
//!   aggregates each point ([`aggregate`]): `points.csv`, `summary.json`,
//!   `contingency.csv` (outage cases against the base case) and the plots ([`report`]).

pub mod aggregate;
pub mod exec;
pub mod merge;
pub mod parts;
pub mod plan;
pub mod random;
pub mod report;
pub mod row;

use std::path::{Path, PathBuf};

pub use exec::{Progress, RunReport, SweepOptions, run_sweep};
pub use merge::{MergeReport, merge_parts};
pub use parts::Shard;
pub use plan::{Manifest, SweepPlan};
pub use report::{SweepSummary, format_sweep_summary};

use crate::input::InputError;
use crate::report::ReportError;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Input(#[from] InputError),
    #[error("cannot read or write {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("{}: {reason}", path.display())]
    Part { path: PathBuf, reason: String },
    #[error(
        "{} belongs to another sweep (fingerprint {found}; this one is {expected}): the sweep file or an input it reads has changed since it was written; remove that folder or choose another --out",
        path.display()
    )]
    Foreign {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("{} and {} are results of different sweeps", a.display(), b.display())]
    Mixed { a: PathBuf, b: PathBuf },
    #[error(
        "scenario {scenario} differs between {} and {}: parts of different runs of a changed program?",
        a.display(),
        b.display()
    )]
    Conflict {
        scenario: u64,
        a: PathBuf,
        b: PathBuf,
    },
    #[error(
        "{} is not a sweep results folder (no manifest.json in it or its parent)",
        .0.display()
    )]
    NotResults(PathBuf),
    #[error("no part files in {0}")]
    NoParts(String),
    #[error("{missing} of {total} scenarios are missing: {list}{shards}")]
    Missing {
        missing: u64,
        total: u64,
        list: String,
        shards: String,
    },
    #[error("cannot start the worker threads: {0}")]
    Threads(String),
}

impl SweepError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        SweepError::Io {
            path: path.to_owned(),
            source,
        }
    }
}
