//! The `estimator` command: `run` is the pipeline process; `offline` estimates one cycle from a CSV file.

use clap::Parser;
use estimator::offline::{OfflineRequest, run};
use estimator::offline_local_level::LocalLevelRequest;
use model::ParamSet;
use model::local_level::DisturbanceSet;
use runtime::status::ConfigError;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "estimator", about = "Maximum-likelihood estimator of the eight systematic disturbances")]
enum Cli {
    /// The pipeline process: subscribe raw and mode, publish one estimate per cycle.
    Run {
        #[command(flatten)]
        common: runtime::ProcessArgs,
    },
    /// The meters' variance test alone on simulated cycles: empirical P(accept H1) and ASN next to Wald's
    /// (estimator::variance). Prints one JSON object.
    VarianceOc {
        /// H1 variance ratio λ (> 1: noise test, < 1: collapse test).
        #[arg(long, default_value_t = 2.0)]
        lambda: f64,
        #[arg(long, default_value_t = 0.05)]
        alpha: f64,
        #[arg(long, default_value_t = 0.1)]
        beta: f64,
        /// True variance ratio s (1 = H0, λ = H1).
        #[arg(long, default_value_t = 1.0)]
        level: f64,
        /// Samples (second differences) per cycle, or the χ² degrees of freedom with --chi2.
        #[arg(long, default_value_t = 20)]
        samples: u64,
        #[arg(long, default_value_t = 100_000)]
        runs: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Draw ν = s·χ²_k/k exactly instead of second differences of white noise.
        #[arg(long)]
        chi2: bool,
    },
    /// Estimate one cycle from a CSV file (header t_s,kind,value,sigma) and print one JSON object.
    Offline {
        /// Measurements: t_s,kind,value,sigma (kind velocity|angle|position, or with --scenario a local-level
        /// channel: position_n_m … heading_rad; value INS − meter, SI).
        #[arg(long)]
        input: PathBuf,
        /// full, reduced (the initial errors), or a comma-separated list of names (Schuler: or aliases f1..f8).
        #[arg(long, default_value = "full")]
        params: String,
        /// TOML file with a [prior] table of 1σ values keyed by parameter name (SI).
        #[arg(long, conflicts_with = "scenario")]
        prior: Option<PathBuf>,
        /// A local-level scenario: its model (latitude, reference motion) and its [prior].
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Skip malformed lines instead of refusing the file; the report counts and lists them.
        #[arg(long)]
        skip_invalid: bool,
        /// Cycle origin t0 [s]: the initial errors are estimated at this time.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        origin_s: f64,
    },
}

/// Exit codes (`runtime::status::Exit::for_error`): 2 for a bad scenario or option or a second estimator on the
/// prefix, 1 for any other failure; `offline` has its own (`OfflineError::exit_code`: 2 bad input, 3 unsolvable).
fn main() -> ExitCode {
    match Cli::parse() {
        Cli::Run { common } => runtime::entry::run_scenario("estimator", &common, estimator::process::run),
        Cli::VarianceOc { lambda, alpha, beta, level, samples, runs, seed, chi2 } => {
            let valid = lambda > 0.0
                && lambda != 1.0
                && lambda.is_finite()
                && (0.0..0.5).contains(&alpha)
                && alpha > 0.0
                && (0.0..0.5).contains(&beta)
                && beta > 0.0
                && level > 0.0
                && level.is_finite()
                && samples > 0
                && runs > 0;
            if !valid {
                let message = format!(
                    "variance-oc: need λ > 0 and ≠ 1, 0 < α, β < 0.5, level > 0, samples ≥ 1, runs ≥ 1 (got λ {lambda}, α {alpha}, β {beta}, level {level}, samples {samples}, runs {runs})"
                );
                return runtime::entry::finish("estimator", Err(ConfigError::Option(message).into()));
            }
            let statistic = if chi2 {
                estimator::variance::Statistic::ChiSquared
            } else {
                estimator::variance::Statistic::SecondDifferences
            };
            let report = estimator::variance::simulate(lambda, alpha, beta, statistic, samples, level, runs, seed);
            println!("{}", serde_json::to_string_pretty(&report).expect("report serializes"));
            ExitCode::SUCCESS
        }
        Cli::Offline { input, params, prior: _, skip_invalid, origin_s, scenario: Some(scenario) } => {
            offline_local_level(input, &params, &scenario, skip_invalid, origin_s)
        }
        Cli::Offline { input, params, prior, skip_invalid, origin_s, scenario: None } => {
            let params = match ParamSet::parse(&params) {
                Ok(p) if !p.is_empty() => p,
                Ok(_) => return fail(2, "estimator: --params: empty parameter list".to_string()),
                Err(e) => return fail(2, format!("estimator: --params: {e}")),
            };
            match run(&OfflineRequest { input, params, prior, skip_invalid, origin_s }) {
                Ok(report) => {
                    println!("{}", serde_json::to_string(&report).expect("report serializes"));
                    ExitCode::SUCCESS
                }
                Err(e) => fail(e.exit_code() as u8, format!("estimator: {e}")),
            }
        }
    }
}

/// `offline --scenario`: the local-level scenario's model and prior on the input.
fn offline_local_level(input: PathBuf, params: &str, scenario: &Path, skip_invalid: bool, origin_s: f64) -> ExitCode {
    let parsed = match scenario::Scenario::from_file(scenario) {
        Ok(s) => s,
        Err(e) => return fail(2, format!("estimator: --scenario: {e}")),
    };
    let Some(local_level) = parsed.model().local_level() else {
        return fail(
            2,
            format!("estimator: --scenario {}: a schuler scenario; give its prior with --prior", scenario.display()),
        );
    };
    let set = match DisturbanceSet::parse(params) {
        Ok(set) if !set.is_empty() => set,
        Ok(_) => return fail(2, "estimator: --params: empty parameter list".to_string()),
        Err(e) => return fail(2, format!("estimator: --params: {e}")),
    };
    let request = LocalLevelRequest { input, scenario: local_level.clone(), set, skip_invalid, origin_s };
    match estimator::offline_local_level::run(&request) {
        Ok(report) => {
            println!("{}", serde_json::to_string(&report).expect("report serializes"));
            ExitCode::SUCCESS
        }
        Err(e) => fail(e.exit_code() as u8, format!("estimator: {e}")),
    }
}

/// `offline`'s end: its message and its own exit code.
fn fail(code: u8, message: String) -> ExitCode {
    eprintln!("{message}");
    ExitCode::from(code)
}
