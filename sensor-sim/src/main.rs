//! `sensor-sim`: publishes a scenario's samples (`run`), validates a scenario (`check`) or writes its
//! simulated samples as CSV (`dump`). Errors are one line on stderr; the exit code says what kind
//! (`runtime::status::Exit`: 2 for a bad option or scenario and for a second sensor-sim, 1 otherwise).

use anyhow::Context;
use clap::{Parser, Subcommand};
use scenario::Scenario;
use sensor_sim::Simulator;
use std::path::PathBuf;
use runtime::status::Exit;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "sensor-sim", about = "Simulated INS and external meters for a scenario")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Publish the scenario's samples on `raw` and `truth` (the pipeline's source).
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
        /// Raw subscribers to wait for before publishing (estimator, compensator, recorder).
        #[arg(long, default_value_t = 3)]
        wait_subscribers: usize,
        /// Seconds to wait for them before publishing anyway.
        #[arg(long, default_value_t = 30.0)]
        wait_timeout_s: f64,
        /// Override the scenario's [run] speed (simulated s per wall s; 0 = as fast as possible).
        #[arg(long)]
        speed: Option<f64>,
    },
    /// Validate a scenario file and print a one-line summary.
    Check {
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

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run { common, wait_subscribers, wait_timeout_s, speed } => {
            runtime::status::init(&common.run_dir, "sensor-sim");
            let scenario = Scenario::from_file(&common.scenario)?;
            if let Some(s) = speed
                && !(s.is_finite() && s >= 0.0)
            {
                return Err(anyhow::Error::new(BadOption(format!("--speed {s}: must be finite and >= 0"))));
            }
            let options = sensor_sim::publish::PublishOptions {
                wait_subscribers,
                wait_timeout: std::time::Duration::from_secs_f64(wait_timeout_s.max(0.0)),
                speed,
            };
            let bus = protocol::BusConfig::new(common.prefix.clone()).with_busy_poll(common.busy_poll);
            sensor_sim::publish::run(&scenario, bus, &runtime::RunDir::new(&common.run_dir), &options)?;
        }
        Command::Check { scenario } => {
            let scenario = Scenario::from_file(&scenario)?;
            println!("{}", sensor_sim::check::summary(&scenario));
        }
        Command::Dump { scenario, out, start_seq } => {
            let scenario = Scenario::from_file(&scenario)?;
            let file = std::fs::File::create(&out).with_context(|| format!("cannot create {}", out.display()))?;
            let mut writer = std::io::BufWriter::new(file);
            let mut sim = Simulator::resume_at(&scenario, start_seq);
            let rows = sensor_sim::csv::write_csv(&mut sim, &mut writer)
                .with_context(|| format!("cannot write {}", out.display()))?;
            eprintln!("{}: {rows} samples written to {}", scenario.origin(), out.display());
        }
    }
    Ok(())
}

/// A command-line value clap cannot check.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadOption(String);

/// Configuration errors (a bad scenario or option, a second sensor-sim on the prefix) exit with
/// `Exit::Config`, so a launcher does not respawn them; everything else is `Exit::Failure`.
fn exit_of(err: &anyhow::Error) -> Exit {
    let config = err.chain().any(|e| {
        e.is::<scenario::ScenarioError>()
            || e.is::<BadOption>()
            || matches!(e.downcast_ref::<protocol::BusError>(), Some(protocol::BusError::PublisherExists { .. }))
    });
    if config { Exit::Config } else { Exit::Failure }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => Exit::Ok.into(),
        Err(err) => {
            eprintln!("sensor-sim: {err:#}");
            exit_of(&err).into()
        }
    }
}
