//! The `estimator` command: `run` is the pipeline process; `offline` estimates one cycle from a CSV file.

use clap::{Parser, Subcommand};
use estimator::offline::{OfflineRequest, run};
use model::ParamSet;
use std::path::PathBuf;
use runtime::status::Exit;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "estimator", about = "Maximum-likelihood estimator of the eight systematic disturbances")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The pipeline process: subscribe raw and mode, publish one estimate per cycle.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
    },
    /// Estimate one cycle from a CSV file (header t_s,kind,value,sigma) and print one JSON object.
    Offline {
        /// Measurements: t_s,kind,value,sigma (kind velocity|angle|position; value INS − meter, SI).
        #[arg(long)]
        input: PathBuf,
        /// full, reduced (f3,f4,f5), or a comma-separated list of names or aliases f1..f8.
        #[arg(long, default_value = "full")]
        params: String,
        /// TOML file with a [prior] table of 1σ values keyed by parameter name (SI).
        #[arg(long)]
        prior: Option<PathBuf>,
        /// Skip malformed lines instead of refusing the file; the report counts and lists them.
        #[arg(long)]
        skip_invalid: bool,
        /// Cycle origin t0 [s]: the initial errors are estimated at this time.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        origin_s: f64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { common } => {
            runtime::status::init(&common.run_dir, "estimator");
            let scenario = match scenario::Scenario::from_file(&common.scenario) {
                Ok(s) => s,
                Err(e) => return fail(Exit::Config.code(), format!("estimator: {e}")),
            };
            let bus = protocol::BusConfig::new(common.prefix.clone()).with_busy_poll(common.busy_poll);
            match estimator::process::run(&scenario, bus, &runtime::RunDir::new(&common.run_dir)) {
                Ok(()) => Exit::Ok.into(),
                Err(e) => fail(exit_of(&e).code(), format!("estimator: {e:#}")),
            }
        }
        Command::Offline { input, params, prior, skip_invalid, origin_s } => {
            let params = match ParamSet::parse(&params) {
                Ok(p) if !p.is_empty() => p,
                Ok(_) => return fail(2, "estimator: --params: empty parameter list".to_string()),
                Err(e) => return fail(2, format!("estimator: --params: {e}")),
            };
            match run(&OfflineRequest { input, params, prior, skip_invalid, origin_s }) {
                Ok(report) => {
                    println!("{report}");
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e.exit_code() as u8, format!("estimator: {e}")),
            }
        }
    }
}

/// `run`: a second estimator on the prefix is a configuration error (`Exit::Config`, not respawned), anything
/// else a failure (`Exit::Failure`).
fn exit_of(err: &anyhow::Error) -> Exit {
    let config = err
        .chain()
        .any(|e| matches!(e.downcast_ref::<protocol::BusError>(), Some(protocol::BusError::PublisherExists { .. })));
    if config { Exit::Config } else { Exit::Failure }
}

fn fail(code: u8, message: String) -> ExitCode {
    eprintln!("{message}");
    ExitCode::from(code)
}
