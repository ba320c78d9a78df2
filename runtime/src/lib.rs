//! What every selforg process shares that is not the IPC contract: the common command-line options, the run
//! directory's layout, atomic checkpoints, log lines, latency histogram files and background scheduling.
//!
//! # Layout
//! - [`args`]: `--prefix`, `--run-dir`, `--scenario`, `--busy-poll` ([`ProcessArgs`]).
//! - [`run_dir`]: where each file of a run lives ([`RunDir`]).
//! - [`checkpoint`]: write-temporary-then-rename JSON checkpoints.
//! - [`log`]: one-line, time-stamped log messages naming the process.
//! - [`latency`]: HDR histograms of one hop, saved to and merged from the run directory.
//! - [`sched`]: background threads at nice 19, so housekeeping never delays the data path.
//! - [`resources`]: the process's peak memory ([`resources::max_rss_kib`]) for its stats file.
//! - [`status`]: what a process tells its launcher: exit codes by meaning and `DIR/status/NAME.json`.

pub mod args;
pub mod checkpoint;
pub mod latency;
pub mod log;
pub mod resources;
pub mod run_dir;
pub mod sched;
pub mod status;

pub use args::ProcessArgs;
pub use checkpoint::{CheckpointError, load_checkpoint, save_checkpoint, write_atomic};
pub use latency::LatencyHistogram;
pub use run_dir::RunDir;
