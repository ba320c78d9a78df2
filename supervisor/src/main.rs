//! `supervisor`: `run` is the pipeline process; `oc` runs the sequential test alone on simulated sequences.

use clap::{Args, Parser};
use runtime::status::ConfigError;
use std::process::ExitCode;
use supervisor::oc::{self, OcInput};

#[derive(Parser)]
#[command(version, about = "Sequential test and mode policy of the self-organizing estimator")]
enum Cli {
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

/// Exit codes (`runtime::status::Exit::for_error`): 2 for a bad scenario, `[sprt]` table or `oc` option, or a
/// second supervisor on the prefix; 1 for any other failure.
fn main() -> ExitCode {
    match Cli::parse() {
        Cli::Run { common } => runtime::entry::run_scenario("supervisor", &common, supervisor::process::run),
        Cli::Oc(a) => runtime::entry::finish("supervisor", run_oc(&a)),
    }
}

fn run_oc(a: &OcArgs) -> anyhow::Result<()> {
    let spec = oc::spec_from_cli(a.alpha, a.beta, a.d, a.d_sigma, a.one_sided);
    let input = OcInput { spec, sigma: a.sigma, level: a.level, runs: a.runs, seed: a.seed, max_cycles: a.max_cycles };
    let report = oc::run_oc(&input).map_err(|e| {
        let (key, value, rule) = e.parts();
        ConfigError::Option(format!("{} = {value}: must satisfy {rule}", flags(key)))
    })?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// "d_sigma" → "--d-sigma", "alpha + beta" → "--alpha + --beta".
fn flags(key: &str) -> String {
    key.split(" + ").map(|k| format!("--{}", k.replace('_', "-"))).collect::<Vec<_>>().join(" + ")
}
