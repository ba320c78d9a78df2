//! `compensator run`: the compensation process of the pipeline.

use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "compensator", about = "Applies the newest compensation to every raw sample and publishes nav")]
enum Cli {
    /// The pipeline process: subscribe raw and estimate, publish nav.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
    },
}

/// Exit codes (`runtime::status::Exit::for_error`): 2 for a bad scenario or a second compensator on the prefix
/// (not worth a restart), 1 for any other failure.
fn main() -> ExitCode {
    let Cli::Run { common } = Cli::parse();
    runtime::entry::run_scenario("compensator", &common, compensator::process::run)
}
