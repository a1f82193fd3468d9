//! The `railflow` command line: a thin layer over the library.

use clap::{Args, Parser, Subcommand};
use railflow::input::{self, InputError};
use railflow::model::InputKind;
use railflow::report;
use railflow::study::train::{self, Coasting, TrainJob, TrainJobError};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit code for invalid input or a run that cannot be done (0 ok, 2 usage errors).
const EXIT_FAILURE: u8 = 1;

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
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("{message}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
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
