//! The options every process of the pipeline takes.

use std::path::PathBuf;

/// Common options: which pipeline (prefix), where its files go (run directory), what it runs (scenario),
/// and how it waits.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// iceoryx2 prefix isolating this pipeline from others on the machine (letters, digits, '-').
    #[arg(long, env = "SELFORG_PREFIX", default_value = "selforg")]
    pub prefix: String,
    /// Run directory: checkpoints, records, logs, latency histograms.
    #[arg(long, env = "SELFORG_RUN_DIR", default_value = "runs/latest")]
    pub run_dir: PathBuf,
    /// Scenario file (TOML).
    #[arg(long, env = "SELFORG_SCENARIO", default_value = "scenarios/default.toml")]
    pub scenario: PathBuf,
    /// Spin on the inputs instead of blocking (lowest latency; needs a spare core per process).
    #[arg(long, env = "SELFORG_BUSY_POLL")]
    pub busy_poll: bool,
}
