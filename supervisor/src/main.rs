//! `supervisor`: `run` is the pipeline process; `oc` runs the sequential test alone on simulated sequences.

use clap::{Args, Parser, Subcommand};
use runtime::status::Exit;
use supervisor::oc::{self, OcInput};

#[derive(Parser)]
#[command(version, about = "Sequential test and mode policy of the self-organizing estimator")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The pipeline process: subscribe estimate, decide the mode, publish mode commands.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
    },
    /// Empirical operating characteristic and average sample number of the test vs Wald's; prints one JSON object.
    #[command(allow_negative_numbers = true)]
    Oc(OcArgs),
}

#[derive(Args)]
struct OcArgs {
    /// Error of the first kind (two-sided: split α/2 per sign).
    #[arg(long)]
    alpha: f64,
    /// Error of the second kind.
    #[arg(long)]
    beta: f64,
    /// d: the hypotheses are 0 and ±2d, in the unit of --sigma and --level.
    #[arg(long, conflicts_with = "d_sigma", required_unless_present = "d_sigma")]
    d: Option<f64>,
    /// d as a multiple of σ instead of --d.
    #[arg(long)]
    d_sigma: Option<f64>,
    /// σ of every simulated estimate.
    #[arg(long)]
    sigma: f64,
    /// True mean of the simulated estimates.
    #[arg(long)]
    level: f64,
    /// Number of simulated runs.
    #[arg(long)]
    runs: u64,
    /// Seed of the random generator.
    #[arg(long)]
    seed: u64,
    /// The seed's one-sided test (a1 = +2d only) instead of the two-sided test.
    #[arg(long)]
    one_sided: bool,
    /// Cycles after which a run counts as undecided.
    #[arg(long, default_value_t = oc::DEFAULT_MAX_CYCLES)]
    max_cycles: u64,
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run { common } => {
            runtime::status::init(&common.run_dir, "supervisor");
            let scenario = scenario::Scenario::from_file(&common.scenario).map_err(config_error)?;
            supervisor::process::sprt_config(&scenario).map_err(config_error)?;
            let bus = protocol::BusConfig::new(common.prefix.clone()).with_busy_poll(common.busy_poll);
            supervisor::process::run(&scenario, bus, &runtime::RunDir::new(&common.run_dir))?;
        }
        Command::Oc(a) => {
            let spec = oc::spec_from_cli(a.alpha, a.beta, a.d, a.d_sigma, a.one_sided);
            let input =
                OcInput { spec, sigma: a.sigma, level: a.level, runs: a.runs, seed: a.seed, max_cycles: a.max_cycles };
            let report = oc::run_oc(&input).map_err(|e| {
                let (key, value, rule) = e.parts();
                config_error(format!("{} = {value}: must satisfy {rule}", flags(key)))
            })?;
            println!("{}", serde_json::to_string(&report)?);
        }
    }
    Ok(())
}

/// "d_sigma" → "--d-sigma", "alpha + beta" → "--alpha + --beta".
fn flags(key: &str) -> String {
    key.split(" + ").map(|k| format!("--{}", k.replace('_', "-"))).collect::<Vec<_>>().join(" + ")
}

/// A bad scenario or `[sprt]` table, or a bad `oc` option: not worth a restart.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct ConfigError(String);

fn config_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(ConfigError(e.to_string()))
}

/// Exit codes (`runtime::status::Exit`): 2 for a configuration error or a second supervisor on the prefix,
/// 1 for any other failure.
fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => Exit::Ok.into(),
        Err(error) => {
            eprintln!("supervisor: {error}");
            let config = error.chain().any(|e| {
                e.is::<ConfigError>()
                    || matches!(e.downcast_ref::<protocol::BusError>(), Some(protocol::BusError::PublisherExists { .. }))
            });
            if config { Exit::Config } else { Exit::Failure }.into()
        }
    }
}
