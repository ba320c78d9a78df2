//! `recorder`: records a pipeline run (`run`), redraws its pictures from the records (`plot`) or prints its
//! summary (`report`). Errors are one line on stderr; exit code 2 for a bad option or scenario, 1 for any
//! other failure (`runtime::status::Exit`).

use runtime::status::ConfigError;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;

#[derive(Parser)]
#[command(name = "recorder", about = "Records a selforg run: Arrow or CSV records, latency, summary.json and plots")]
enum Cli {
    /// Subscribe to raw, truth, estimate, mode and nav and record the run until it is complete or stopped.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
        /// Wall seconds without new data, after the last sample arrived, before the run is summarized anyway.
        #[arg(long, default_value_t = 2.0)]
        grace_s: f64,
        /// Wall seconds without any data, before the last sample, after which the run is summarized anyway
        /// (the source is gone); 0 = wait until stopped.
        #[arg(long, default_value_t = 120.0)]
        idle_timeout_s: f64,
        /// Do not draw position_error.svg and sprt.svg at the end.
        #[arg(long)]
        no_plots: bool,
        /// Which nav samples get a row in the per-sample record: all, every:N, none (default: the scenario's
        /// [record] nav, else all).
        #[arg(long, value_parser = parse::<scenario::NavSelection>)]
        record_nav: Option<scenario::NavSelection>,
        /// Format of the per-sample record: arrow or csv (default: the scenario's [record] format, else arrow).
        #[arg(long, value_parser = parse::<scenario::RecordFormat>)]
        record_format: Option<scenario::RecordFormat>,
        /// Whether every raw sample is recorded (records/raw-NNN.arrow, what `sensor-sim replay` reads): all or
        /// none (default: the scenario's [record] raw, else none).
        #[arg(long, value_parser = parse::<scenario::RawSelection>)]
        record_raw: Option<scenario::RawSelection>,
        /// The run has no truth (a replayed record or real data): do not subscribe `truth`; the summary has
        /// `nav_error: null` and says why.
        #[arg(long)]
        no_truth: bool,
    },
    /// Redraw DIR/position_error.svg and DIR/sprt.svg from DIR/records/decimation.json (written by `run`),
    /// cycles.csv and sprt.csv.
    Plot {
        /// Run directory holding records/.
        #[arg(long, env = "SELFORG_RUN_DIR", default_value = "runs/latest")]
        run_dir: PathBuf,
        /// Scenario file (its faults are marked, its duration sets the time axis).
        #[arg(long, env = "SELFORG_SCENARIO")]
        scenario: Option<PathBuf>,
    },
    /// Print DIR/summary.json as a short text.
    Report {
        /// Run directory holding summary.json.
        #[arg(long, env = "SELFORG_RUN_DIR", default_value = "runs/latest")]
        run_dir: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse() {
        Cli::Run { common, grace_s, idle_timeout_s, no_plots, record_nav, record_format, record_raw, no_truth } => {
            runtime::entry::run("recorder", &common, || {
                for (name, value) in [("--grace-s", grace_s), ("--idle-timeout-s", idle_timeout_s)] {
                    if !(value.is_finite() && value >= 0.0) {
                        return Err(ConfigError::Option(format!("{name} {value}: must be finite and >= 0")).into());
                    }
                }
                let options = recorder::RunOptions {
                    grace: Duration::from_secs_f64(grace_s),
                    idle_timeout: (idle_timeout_s > 0.0).then(|| Duration::from_secs_f64(idle_timeout_s)),
                    plots: !no_plots,
                    record_nav,
                    record_format,
                    record_raw,
                    truth: !no_truth,
                    ..recorder::RunOptions::default()
                };
                match recorder::run(&common, &options) {
                    Ok(_) => Ok(()),
                    // The scenario's own error, so that it counts as a configuration error (`Exit::for_error`).
                    Err(recorder::RecorderError::Scenario(e)) => Err(e.into()),
                    Err(e) => Err(e.into()),
                }
            })
        }
        Cli::Plot { run_dir, scenario } => runtime::entry::finish("recorder", plot(run_dir, scenario)),
        Cli::Report { run_dir } => runtime::entry::finish("recorder", report(run_dir)),
    }
}

fn plot(run_dir: PathBuf, scenario: Option<PathBuf>) -> anyhow::Result<()> {
    let scenario = scenario.map(scenario::Scenario::from_file).transpose()?;
    let faults = scenario.as_ref().map_or_else(Vec::new, |s| analysis::plot::FaultMark::of(s.faults()));
    let duration_s = scenario.as_ref().map(|s| s.run().duration_s);
    for file in analysis::plot::plot_run(&runtime::RunDir::new(run_dir), None, &faults, duration_s)? {
        println!("{}", file.display());
    }
    Ok(())
}

fn report(run_dir: PathBuf) -> anyhow::Result<()> {
    print!("{}", analysis::report::report_file(&runtime::RunDir::new(run_dir).summary())?);
    Ok(())
}

/// A command-line value parsed by its `FromStr` (the error says what is accepted).
fn parse<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}
