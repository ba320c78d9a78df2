//! `sensor-sim`: publishes a scenario's samples (`run`) or a recorded raw stream (`replay`),
//! validates a scenario (`check`), writes its simulated samples as CSV (`dump`) or its true INS errors
//! (`ins-errors`). Errors are one line on stderr; the exit code says what kind
//! (`runtime::status::Exit`: 2 for a bad option or scenario and for a second sensor-sim, 1 otherwise).

use anyhow::Context;
use clap::Parser;
use runtime::status::ConfigError;
use scenario::Scenario;
use sensor_sim::Simulator;
use sensor_sim::paced::PublishOptions;
use sensor_sim::replay;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "sensor-sim", about = "Simulated INS and external meters for a scenario")]
enum Cli {
    /// Publish the scenario's samples on `raw` and `truth` (the pipeline's source).
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
        #[command(flatten)]
        publishing: Publishing,
    },
    /// Publish a recorded raw stream (records/raw-NNN.arrow of a run with [record] raw = "all") on `raw`,
    /// without truth: the pipeline's source in a replay (pipelines/replay.toml).
    Replay {
        #[command(flatten)]
        common: runtime::ProcessArgs,
        /// The raw record: raw-NNN.arrow files or directories holding them (e.g. DIR/records of the original
        /// run), replayed in this order.
        #[arg(long, num_args = 1.., required = true, env = "SELFORG_REPLAY_RECORD", value_delimiter = ':')]
        record: Vec<PathBuf>,
        #[command(flatten)]
        publishing: Publishing,
    },
    /// Validate a scenario file and print a one-line summary.
    Check {
        #[arg(long)]
        scenario: PathBuf,
    },
    /// Write the scenario's true INS errors without meter noise (position, velocity N/E, roll, pitch, heading)
    /// as CSV on stdout, one row per sample.
    InsErrors {
        #[arg(long)]
        scenario: PathBuf,
    },
    /// Write the simulated raw samples (INS, meters, truth) as CSV.
    Dump {
        #[arg(long)]
        scenario: PathBuf,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// First sample to write (as a restarted simulator would resume).
        #[arg(long, default_value_t = 0)]
        start_seq: u64,
    },
}

/// How `run` and `replay` start publishing and how fast they go.
#[derive(clap::Args)]
struct Publishing {
    /// Raw subscribers to wait for before publishing (estimator, compensator, recorder).
    #[arg(long, default_value_t = 3)]
    wait_subscribers: usize,
    /// Seconds to wait for them before publishing anyway.
    #[arg(long, default_value_t = 30.0)]
    wait_timeout_s: f64,
    /// Override the scenario's [run] speed (simulated s per wall s; 0 = as fast as possible).
    #[arg(long)]
    speed: Option<f64>,
}

impl Publishing {
    /// The paced publisher's options; `--speed` must be finite and >= 0 when given.
    fn options(&self) -> Result<PublishOptions, ConfigError> {
        Ok(PublishOptions {
            wait_subscribers: self.wait_subscribers,
            wait_timeout: std::time::Duration::from_secs_f64(self.wait_timeout_s.max(0.0)),
            speed: self.speed()?,
        })
    }

    /// `--speed`, which must be finite and >= 0 when given.
    fn speed(&self) -> Result<Option<f64>, ConfigError> {
        match self.speed {
            Some(s) if !(s.is_finite() && s >= 0.0) => {
                Err(ConfigError::Option(format!("--speed {s}: must be finite and >= 0")))
            }
            speed => Ok(speed),
        }
    }
}

/// Exit codes (`runtime::status::Exit::for_error`): 2 for a bad option, scenario or record and for a second
/// sensor-sim on the prefix (a launcher does not respawn them), 1 for any other failure.
fn main() -> ExitCode {
    match Cli::parse() {
        Cli::Run { common, publishing } => {
            runtime::entry::run_scenario("sensor-sim", &common, |scenario, bus, run_dir| {
                sensor_sim::publish::run(scenario, bus, run_dir, &publishing.options()?)
            })
        }
        Cli::Replay { common, record, publishing } => {
            // Its status and heartbeat are the replay's; its error line is sensor-sim's.
            runtime::entry::start(replay::PROCESS, &common.run_dir);
            runtime::entry::finish("sensor-sim", replay(&common, record, &publishing))
        }
        Cli::Check { scenario } => runtime::entry::finish("sensor-sim", check(&scenario)),
        Cli::InsErrors { scenario } => runtime::entry::finish("sensor-sim", ins_errors(&scenario)),
        Cli::Dump { scenario, out, start_seq } => {
            runtime::entry::finish("sensor-sim", dump(&scenario, &out, start_seq))
        }
    }
}

fn replay(common: &runtime::ProcessArgs, records: Vec<PathBuf>, publishing: &Publishing) -> anyhow::Result<()> {
    let scenario = common.load_scenario()?;
    let options = replay::ReplayOptions { records, publishing: publishing.options()? };
    replay::run(&scenario, common.bus(), &common.run_directory(), &options).map_err(|e| {
        // A record that does not fit the scenario: nothing was published, a restart would fail again.
        if e.chain().any(|c| c.is::<replay::ReplayError>()) { ConfigError::Invalid(e.into()).into() } else { e }
    })
}

fn check(scenario: &std::path::Path) -> anyhow::Result<()> {
    let scenario = Scenario::from_file(scenario)?;
    println!("{}", sensor_sim::check::summary(&scenario));
    Ok(())
}

fn ins_errors(scenario: &std::path::Path) -> anyhow::Result<()> {
    let scenario = Scenario::from_file(scenario)?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    sensor_sim::ins_errors::write_ins_errors(&scenario, &mut out).context("cannot write to stdout")?;
    out.flush().context("cannot write to stdout")?;
    Ok(())
}

fn dump(scenario: &std::path::Path, out: &std::path::Path, start_seq: u64) -> anyhow::Result<()> {
    let scenario = Scenario::from_file(scenario)?;
    let file = std::fs::File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut writer = std::io::BufWriter::new(file);
    let mut sim = Simulator::resume_at(&scenario, start_seq);
    let rows =
        sensor_sim::csv::write_csv(&mut sim, &mut writer).with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!("{}: {rows} samples written to {}", scenario.origin(), out.display());
    Ok(())
}
