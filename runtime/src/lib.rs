//! What every selforg process shares that is not the IPC contract: the common command-line options, the run
//! directory's layout, atomic checkpoints, log lines, latency histogram files and background scheduling.
//!
//! # Layout
//! - [`args`]: `--prefix`, `--run-dir`, `--scenario`, `--busy-poll` ([`ProcessArgs`]).
//! - [`capped`]: a child program run under a hard wall-clock cap (the tests and the benchmarks).
//! - [`run_dir`]: where each file of a run lives ([`RunDir`]).
//! - [`checkpoint`]: write-temporary-then-rename JSON checkpoints.
//! - [`log`]: one-line, time-stamped log messages naming the process.
//! - [`latency`]: HDR histograms of one hop, saved to and merged from the run directory; a hop's histogram
//!   through a process's life ([`latency::HopLatency`]).
//! - [`sched`]: background threads at nice 19, so housekeeping never delays the data path.
//! - [`resources`]: the process's peak memory ([`resources::max_rss_kib`]) for its stats file.
//! - [`status`]: what a process tells its launcher: exit codes by meaning and `DIR/status/NAME.json`, written
//!   at the first publication ([`status::Publishing`]).
//! - [`rejections`]: input not used, counted by reason, with a throttled log line ([`Rejections`]).
//! - [`sequence`]: gaps in a stream numbered per sender instance ([`SeqTracker`]).
//! - [`stats`]: the figures every process's stats file ends with ([`ProcessFigures`]).
//! - [`entry`]: what every `main` does around its run call: status, heartbeat, the error line and exit code.
//! - [`heartbeat`]: `DIR/status/NAME.beat`, the proof that a process's main loop still turns (stall detection).

pub mod args;
pub mod capped;
pub mod checkpoint;
pub mod entry;
pub mod heartbeat;
pub mod latency;
pub mod log;
pub mod rejections;
pub mod resources;
pub mod run_dir;
pub mod sched;
pub mod sequence;
pub mod stats;
pub mod status;

pub use args::ProcessArgs;
pub use checkpoint::{CheckpointError, load_checkpoint, save_checkpoint, write_atomic};
pub use latency::{HopLatency, LatencyHistogram};
pub use rejections::Rejections;
pub use run_dir::RunDir;
pub use sequence::SeqTracker;
pub use stats::{ProcessFigures, StatsFile};
pub use status::Publishing;
