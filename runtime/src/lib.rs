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
//! - [`resources`]: the process's peak memory and CPU time ([`resources::Usage`], the one `getrusage` reader)
//!   for its stats file.
//! - [`status`]: what a process tells its launcher: exit codes by meaning and `DIR/status/NAME.json`, written
//!   at the first publication ([`status::Publishing`]); the clock of every stamp ([`status::monotonic_ns`],
//!   protocol's).
//! - [`rejections`]: input not used, counted by reason, with a throttled log line ([`Rejections`]).
//! - [`sequence`]: gaps in a stream numbered per sender instance ([`SeqTracker`]).
//! - [`stats`]: the figures every process's stats file ends with ([`ProcessFigures`]).
//! - [`entry`]: what every `main` does around its run call: status, heartbeat, the error line and exit code.
//! - [`wait`]: blocking until a condition holds or a deadline passes ([`wait_until`]).
//! - [`restart`]: a restarted process's first publication, the payload its checkpoint holds
//!   ([`republish_last`]).
//! - [`estimator_status`]: `DIR/checkpoints/estimator.status.json`, the estimator's progress for other
//!   processes ([`EstimatorStatus`]).
//! - [`sensor_status`]: `DIR/checkpoints/NAME.status.json`, a paced publisher's progress for other processes
//!   ([`SensorStatus`]) and the end of the source ([`SourceEnd`]).
//! - [`heartbeat`]: `DIR/status/NAME.beat`, the proof that a process's main loop still turns (stall detection).

pub mod args;
pub mod capped;
pub mod checkpoint;
pub mod entry;
pub mod estimator_status;
pub mod heartbeat;
pub mod latency;
pub mod log;
pub mod rejections;
pub mod resources;
pub mod restart;
pub mod run_dir;
pub mod sched;
pub mod sensor_status;
pub mod sequence;
pub mod stats;
pub mod status;
pub mod wait;

pub use args::ProcessArgs;
pub use checkpoint::{CheckpointError, load_checkpoint, save_checkpoint, write_atomic};
pub use estimator_status::EstimatorStatus;
pub use latency::{HopLatency, LatencyHistogram};
pub use rejections::Rejections;
pub use restart::{LastPayloadError, last_payload, republish_last};
pub use run_dir::RunDir;
pub use sensor_status::{SensorStatus, SourceEnd};
pub use sequence::SeqTracker;
pub use stats::{ProcessFigures, StatsFile};
pub use status::Publishing;
pub use wait::{Waited, wait_until};
