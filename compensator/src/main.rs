//! `compensator run`: the compensation process of the pipeline.

use clap::{Parser, Subcommand};
use runtime::status::Exit;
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

/// Exit codes (`runtime::status::Exit`): 2 for a bad scenario or a second compensator on the prefix (not
/// worth a restart), 1 for any other failure.
fn main() -> ExitCode {
    let Command::Run { common } = Cli::parse().command;
    runtime::status::init(&common.run_dir, "compensator");
    let result = scenario::Scenario::from_file(&common.scenario).map_err(anyhow::Error::from).and_then(|scenario| {
        let bus = protocol::BusConfig::new(common.prefix.clone()).with_busy_poll(common.busy_poll);
        compensator::process::run(&scenario, bus, &runtime::RunDir::new(&common.run_dir))
    });
    match result {
        Ok(()) => Exit::Ok.into(),
        Err(e) => {
            eprintln!("compensator: {e:#}");
            let config = e.chain().any(|c| {
                c.is::<scenario::ScenarioError>()
                    || matches!(c.downcast_ref::<protocol::BusError>(), Some(protocol::BusError::PublisherExists { .. }))
            });
            if config { Exit::Config } else { Exit::Failure }.into()
        }
    }
}
