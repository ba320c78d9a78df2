//! `sensor-sim`: validates a scenario (`check`) or writes its simulated samples as CSV (`dump`).
//! The iceoryx2 publisher comes later. Errors are one line on stderr and exit code 2.

use anyhow::Context;
use clap::{Parser, Subcommand};
use scenario::Scenario;
use sensor_sim::Simulator;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "sensor-sim", about = "Simulated INS and external meters for a scenario")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("sensor-sim: {err:#}");
            ExitCode::from(2)
        }
    }
}
