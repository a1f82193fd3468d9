//! The `railflow` command line: a thin layer over the library.

use clap::{Args, Parser, Subcommand};
use railflow::input::{self, InputError};
use railflow::model::InputKind;
use railflow::report;
use railflow::study::sweep::{self, Shard, SweepError};
use railflow::study::train::{self, Coasting, TrainJob, TrainJobError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit code for invalid input or a run that cannot be done (0 ok, 2 usage errors).
const EXIT_FAILURE: u8 = 1;
/// Exit code of a sweep stopped by a signal (128 + SIGINT, as shells report Ctrl-C).
const EXIT_INTERRUPTED: u8 = 130;

/// Set by the first Ctrl-C (or SIGTERM, SIGHUP) during a sweep.
static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Failure with its exit code.
struct Failure(u8, String);

impl From<String> for Failure {
    fn from(message: String) -> Self {
        Failure(EXIT_FAILURE, message)
    }
}

#[derive(Parser)]
#[command(
    name = "railflow",
    version,
    about = "Simulator of DC electric railways"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a study: a timetable with all its trains over a network.
    Run {
        /// Study file (default: the bundled reference study).
        #[arg(default_value = "studies/metro_day.json")]
        study: PathBuf,
        /// Results folder (default: results/<study file name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print where the time went (loading, traffic, metrics, output).
        #[arg(long)]
        timings: bool,
    },
    /// Run one train from one stop to another over a track profile.
    Train(TrainArgs),
    /// Validate input files without running anything; reports every problem found.
    Check {
        /// Files to check (rolling stock, track profiles).
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Solve one power flow: trains at given positions with given powers.
    Snapshot {
        /// Network file with electrical data.
        network: PathBuf,
        /// Snapshot file: trains (track, chainage, power) and outages.
        trains: PathBuf,
        /// Write the full result (every node voltage) as JSON here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the scenarios of a sweep file (all, or one shard of them) in parallel.
    Sweep {
        /// Sweep file: a base study and the dimensions to vary.
        file: PathBuf,
        /// Results folder (default: results/<sweep file name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads (default: all cores, or RAYON_NUM_THREADS).
        #[arg(long)]
        threads: Option<usize>,
        /// Run only shard I of N (0-based, scenarios s with s % N == I) and write its part
        /// file; default from SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT, or
        /// JOB_COMPLETION_INDEX/RAILFLOW_SHARDS. Combine the parts with `railflow merge`.
        #[arg(long)]
        shard: Option<Shard>,
    },
    /// Combine the part files of a sharded sweep into its results.
    Merge {
        /// Results folders (or their parts/ folders) holding part files of one sweep.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Results folder (default: results/<sweep file name>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Aggregate what is there even when scenarios are missing.
        #[arg(long)]
        allow_missing: bool,
    },
    /// Print the differences between two results (summary.json files or their folders).
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Hide numbers that differ by less than this relative amount.
        #[arg(long, default_value_t = 1e-9)]
        tolerance: f64,
    },
    /// Write the JSON Schema of every input kind, and of `summary.json`.
    Schema {
        /// Folder for the `<kind>.schema.json` files.
        #[arg(long, default_value = "schemas")]
        out: PathBuf,
    },
}

#[derive(Args)]
struct TrainArgs {
    /// Rolling stock file.
    #[arg(default_value = "rolling_stock/krri_emu_8car_1500v.json")]
    stock: PathBuf,
    /// Track profile file.
    #[arg(default_value = "networks/seed_section.json")]
    track: PathBuf,
    /// Departure station (default: the first on the track).
    #[arg(long)]
    from: Option<String>,
    /// Arrival station (default: the last on the track).
    #[arg(long)]
    to: Option<String>,
    /// Integration and output step (s), from 0.01 to 10.
    #[arg(long, default_value_t = 1.0)]
    dt: f64,
    /// Coast from this chainage (m).
    #[arg(long, conflicts_with_all = ["running_time_s", "supplement_percent"])]
    coast_from_m: Option<f64>,
    /// Coast so as to arrive within this running time (s).
    #[arg(long, conflicts_with = "supplement_percent")]
    running_time_s: Option<f64>,
    /// Coast so as to arrive within the flat-out time plus this supplement (%).
    #[arg(long)]
    supplement_percent: Option<f64>,
    /// While coasting, re-apply traction below this speed (km/h).
    #[arg(long, default_value_t = 30.0)]
    remotor_below_kmh: f64,
    /// Results folder.
    #[arg(long, default_value = "results/train")]
    out: PathBuf,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command {
        Command::Run {
            study,
            out,
            timings,
        } => run_study(&study, out, timings),
        Command::Train(args) => run_train(args),
        Command::Check { files } => check(&files),
        Command::Snapshot {
            network,
            trains,
            out,
        } => snapshot(&network, &trains, out.as_deref()),
        Command::Compare { a, b, tolerance } => compare(&a, &b, tolerance),
        Command::Schema { out } => schema(&out),
        Command::Sweep {
            file,
            out,
            threads,
            shard,
        } => {
            return finish(run_sweep(&file, out, threads, shard));
        }
        Command::Merge {
            parts,
            out,
            allow_missing,
        } => merge(&parts, out, allow_missing),
    };
    finish(outcome.map_err(Failure::from))
}

fn finish(outcome: Result<(), Failure>) -> ExitCode {
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, message)) => {
            eprintln!("{message}");
            ExitCode::from(code)
        }
    }
}

fn sweep_error(e: SweepError) -> String {
    match e {
        SweepError::Input(e) => input::render(&e),
        other => {
            let mut message = format!("error: {other}");
            let mut source = std::error::Error::source(&other);
            while let Some(cause) = source {
                message.push_str(&format!(": {cause}"));
                source = cause.source();
            }
            message
        }
    }
}

/// Progress of a sweep: an indicatif bar on a terminal, else a line every 10 s.
fn sweep_progress(label: String) -> impl Fn(sweep::Progress) + Sync {
    use std::io::IsTerminal;
    use std::sync::Mutex;
    use std::time::{Duration, Instant};
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {prefix} {pos}/{len} scenarios [{bar:40}] {per_sec} ETA {eta} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(label.clone());
        bar
    });
    let last: Mutex<Option<(Instant, Instant)>> = Mutex::new(None);
    move |p: sweep::Progress| {
        if let Some(bar) = &bar {
            if bar.length() != Some(p.total) {
                bar.set_length(p.total);
                bar.set_position(p.done);
                bar.reset_eta();
            }
            bar.set_position(p.done);
            if p.failed > 0 {
                bar.set_message(format!("({} failed)", p.failed));
            }
            if p.done == p.total {
                bar.finish_and_clear();
            }
            return;
        }
        let mut last = last.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        let (start, shown) = *last.get_or_insert((now, now - Duration::from_secs(60)));
        if now - shown < Duration::from_secs(10) && p.done != p.total {
            return;
        }
        *last = Some((start, now));
        let ran = p.done - p.resumed;
        let elapsed = (now - start).as_secs_f64();
        let rate = if elapsed > 0.0 {
            ran as f64 / elapsed
        } else {
            0.0
        };
        let eta = if rate > 0.0 {
            format!(", ETA {:.0} s", (p.total - p.done) as f64 / rate)
        } else {
            String::new()
        };
        eprintln!(
            "{label}: {}/{} scenarios done ({} resumed, {} failed), {rate:.2}/s{eta}",
            p.done, p.total, p.resumed, p.failed
        );
    }
}

fn run_sweep(
    file: &Path,
    out: Option<PathBuf>,
    threads: Option<usize>,
    shard: Option<Shard>,
) -> Result<(), Failure> {
    use std::sync::atomic::Ordering;
    if threads == Some(0) {
        return Err(Failure(
            input::EXIT_USAGE as u8,
            "error: --threads must be at least 1".into(),
        ));
    }
    let shard = match shard {
        Some(s) => s,
        None => Shard::from_env(|k| std::env::var(k).ok())
            .map_err(|e| Failure(input::EXIT_USAGE as u8, format!("error: {e}")))?
            .unwrap_or(Shard::WHOLE),
    };
    let plan = sweep::SweepPlan::load(file).map_err(|e| input::render(&e))?;
    let out = out.unwrap_or_else(|| PathBuf::from("results").join(plan.out_name()));
    // Ctrl-C, SIGTERM (scancel, a time limit, a pod eviction) or SIGHUP: stop cleanly.
    // Where the signal is ignored (a `&` job of a script) the handler is not installed.
    let _ = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("interrupted again: quitting now; finished scenarios are kept");
            std::process::exit(i32::from(EXIT_INTERRUPTED));
        }
        eprintln!(
            "stopping: no new scenarios are started, running ones finish (interrupt again to quit now)"
        );
    });
    let opts = sweep::SweepOptions {
        out: out.clone(),
        threads,
        shard,
    };
    let label = if shard.count > 1 {
        format!("shard {shard}")
    } else {
        "sweep".to_string()
    };
    let report =
        sweep::run_sweep(&plan, &opts, &STOP, &sweep_progress(label)).map_err(sweep_error)?;
    println!(
        "  {:<28} {} of {} scenarios in shard {} ({} resumed, {} run now, {} failed) on {} thread{}",
        "scenarios",
        report.resumed + report.ran,
        report.in_shard,
        report.shard,
        report.resumed,
        report.ran,
        report.failed,
        report.threads,
        if report.threads == 1 { "" } else { "s" }
    );
    println!("  {:<28} {}", "part", report.part.display());
    if report.interrupted {
        return Err(Failure(
            EXIT_INTERRUPTED,
            format!(
                "interrupted: {} of {} scenarios written; run the same command again to resume",
                report.resumed + report.ran,
                report.in_shard
            ),
        ));
    }
    if shard.count > 1 {
        println!(
            "  {:<28} railflow merge {} (once every shard has finished)",
            "then",
            out.display()
        );
        return Ok(());
    }
    print_merge(std::slice::from_ref(&out), &out, false).map_err(Failure::from)
}

fn merge(parts: &[PathBuf], out: Option<PathBuf>, allow_missing: bool) -> Result<(), String> {
    let out = match out {
        Some(o) => o,
        None => PathBuf::from("results").join(
            sweep::merge::manifest_of(&parts[0])
                .map_err(sweep_error)?
                .out_name,
        ),
    };
    print_merge(parts, &out, allow_missing)
}

fn print_merge(parts: &[PathBuf], out: &Path, allow_missing: bool) -> Result<(), String> {
    let r = sweep::merge_parts(parts, out, allow_missing).map_err(sweep_error)?;
    print!("{}", sweep::format_sweep_summary(&r.summary));
    println!("  {:<28} {} part files", "merged", r.parts.len());
    println!("  {:<28} {}", "written", out.display());
    for path in &r.written {
        println!(
            "    {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    if r.missing > 0 {
        eprintln!(
            "warning: {} of {} scenarios missing; points are aggregated over the scenarios found",
            r.missing, r.manifest.scenarios
        );
    }
    Ok(())
}

fn run_train(args: TrainArgs) -> Result<(), String> {
    if !(args.dt >= 0.01 && args.dt <= 10.0) {
        return Err(format!("error: --dt {} s is outside 0.01..=10 s", args.dt));
    }
    let coasting = match (
        args.coast_from_m,
        args.running_time_s,
        args.supplement_percent,
    ) {
        (Some(c), _, _) => Coasting::FromChainage(c),
        (_, Some(t), _) => Coasting::RunningTime(t),
        (_, _, Some(p)) => Coasting::SupplementPercent(p),
        _ => Coasting::Never,
    };
    let job = TrainJob {
        stock_path: args.stock,
        track_path: args.track,
        from: args.from,
        to: args.to,
        dt_s: args.dt,
        coasting,
        remotor_below_kmh: args.remotor_below_kmh,
    };
    let report = train::run_train(&job).map_err(|e| match e {
        TrainJobError::Input(e) => input::render(&e),
        other => format!("error: {other}"),
    })?;
    let written = train::write_train_outputs(&report, &args.out).map_err(report_error)?;
    print!("{}", train::format_summary(&report.summary));
    println!("  {:<28} {}", "written", args.out.display());
    for path in written {
        println!(
            "    {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    Ok(())
}

fn run_study(path: &Path, out: Option<PathBuf>, timings: bool) -> Result<(), String> {
    use railflow::study::run::{self as study_run, StudyError};
    use std::io::IsTerminal;
    let out = out.unwrap_or_else(|| {
        let stem = path.file_stem().unwrap_or_default();
        PathBuf::from("results").join(stem)
    });
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} simulated {pos}/{len} steps [{bar:40}] {per_sec} ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar
    });
    let mut progress = |step: u64, steps: u64| {
        if let Some(bar) = &bar
            && (step % 300 == 0 || step == steps)
        {
            bar.set_length(steps);
            bar.set_position(step);
        }
    };
    let run = study_run::run_study(path, &mut progress).map_err(|e| match e {
        StudyError::Input(e) => input::render(&e),
        other => format!("error: {other}"),
    })?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let output_clock = std::time::Instant::now();
    let written = study_run::write_study_outputs(&run, &out).map_err(report_error)?;
    let output_s = output_clock.elapsed().as_secs_f64();
    print!("{}", study_run::format_study_summary(&run.summary));
    if timings {
        let t = run.timings;
        println!(
            "  {:<28} load {:.3} s, traffic {:.3} s (of which power flow {:.3} s), metrics {:.3} s, output {:.3} s",
            "timings", t.load_s, t.traffic_s, t.power_flow_s, t.metrics_s, output_s
        );
    }
    println!("  {:<28} {}", "written", out.display());
    for path in written {
        println!(
            "    {}",
            path.file_name().unwrap_or_default().to_string_lossy()
        );
    }
    Ok(())
}

fn report_error(e: report::ReportError) -> String {
    let mut message = format!("error: {e}");
    let mut source = std::error::Error::source(&e);
    while let Some(cause) = source {
        message.push_str(&format!(": {cause}"));
        source = cause.source();
    }
    message
}

fn check_one(path: &Path) -> Result<InputKind, String> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        input::render(&InputError::Io {
            file: path.display().to_string(),
            source: e,
        })
    })?;
    let kind = InputKind::detect(&text).ok_or_else(|| {
        format!(
            "error: {}: cannot tell what kind of input this is; add \"$schema\": \"../schemas/<kind>.schema.json\" with kind one of: {}",
            path.display(),
            InputKind::ALL.map(|k| k.name()).join(", ")
        )
    })?;
    kind.check(path).map_err(|e| input::render(&e))?;
    Ok(kind)
}

fn check(files: &[PathBuf]) -> Result<(), String> {
    let mut failures = Vec::new();
    for path in files {
        match check_one(path) {
            Ok(kind) => println!("ok: {} ({})", path.display(), kind.name()),
            Err(message) => failures.push(message),
        }
    }
    if failures.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}\n{} of {} files invalid",
            failures.join("\n"),
            failures.len(),
            files.len()
        ))
    }
}

fn snapshot(network: &Path, trains: &Path, out: Option<&Path>) -> Result<(), String> {
    use railflow::supply;
    let (net, snap) = supply::load_snapshot(network, trains).map_err(|e| input::render(&e))?;
    let result = supply::run_snapshot(&net, &snap).map_err(|e| format!("error: {e}"))?;
    print!("{}", result.table());
    if let Some(path) = out {
        report::write_json_atomic(path, &result).map_err(report_error)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn compare(a: &Path, b: &Path, tolerance: f64) -> Result<(), String> {
    use railflow::study::compare;
    if tolerance.is_nan() || tolerance < 0.0 {
        return Err(format!("error: --tolerance {tolerance} must be >= 0"));
    }
    let (va, vb) = (
        compare::read_summary(a).map_err(|e| format!("error: {e}"))?,
        compare::read_summary(b).map_err(|e| format!("error: {e}"))?,
    );
    let diffs = compare::differences(&va, &vb, tolerance);
    print!(
        "{}",
        compare::format_differences(&a.display().to_string(), &b.display().to_string(), &diffs)
    );
    Ok(())
}

fn schema(out: &Path) -> Result<(), String> {
    for kind in InputKind::ALL {
        let path = out.join(format!("{}.schema.json", kind.name()));
        report::write_atomic(&path, kind.schema_json().as_bytes()).map_err(report_error)?;
        println!("wrote {}", path.display());
    }
    // The output of `railflow run`, documented the same way.
    let path = out.join("summary.schema.json");
    let text = railflow::study::run::summary_schema_json();
    report::write_atomic(&path, text.as_bytes()).map_err(report_error)?;
    println!("wrote {}", path.display());
    Ok(())
}
