//! `compensator run`: the compensation process of the pipeline.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "compensator", about = "Applies the newest compensation to every raw sample and publishes nav")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The pipeline process: subscribe raw and estimate, publish nav.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
    },
}

fn main() -> ExitCode {
    let Command::Run { common } = Cli::parse().command;
    let result = scenario::Scenario::from_file(&common.scenario).map_err(anyhow::Error::from).and_then(|scenario| {
        let bus = protocol::BusConfig::new(common.prefix.clone()).with_busy_poll(common.busy_poll);
        compensator::process::run(&scenario, bus, &runtime::RunDir::new(&common.run_dir))
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("compensator: {e:#}");
            ExitCode::from(2)
        }
    }
}
