//! The launcher: `selforg launch` runs a pipeline of processes (the five of selforg, or any set a pipeline
//! file names) under one iceoryx2 prefix and run directory, keeps them running, injects faults, shows
//! progress, and stops everything cleanly; `./launch.sh` builds if needed and hands over to it.
//!
//! # Layout
//! - [`plan`]: the command line ([`LaunchArgs`]) and the checked [`Plan`] it makes.
//! - [`config`]: the whole configuration checked before anything starts (scenario with `[sprt]`, overrides,
//!   pipeline), [`ConfigError`] (exit code 2).
//! - [`pipeline`]: the pipeline file (processes, commands, CPUs, restart policies; `pipelines/default.toml`).
//! - [`spec`]: the fault options (`--kill`, `--stall`, `--fault`, `--meter-fault`), parsed with `FromStr`.
//! - [`policy`]: the restart policy (first restart at once, back-off on repeated failure) and the heartbeat
//!   policy (timeout, start-up grace, `on_stall`).
//! - [`liveness`]: stall detection from each instance's heartbeat (`DIR/status/NAME.beat`).
//! - [`run`]: one run ([`run()`], its stop signal passed in): the loop's steps, [`Outcome`].
//! - [`processes`]: the pipeline's processes during a run (slots, starting an instance, the restart policy
//!   applied to its end).
//! - [`injection`]: the injected faults (kill and stall triggers, SIGCONTs) and the recoveries watched.
//! - [`stalls`]: the heartbeats read when due, stalls reported and acted on.
//! - [`shutdown`]: the end of a run (SIGINT, SIGTERM, SIGKILL).
//! - [`timers`]: the loop's timers in one min-heap.
//! - [`records`]: restarts, injected faults and recoveries as serde types (`restarts.json`, `faults.json`).
//! - [`child`]: starting one process (default signal dispositions, `sched_setaffinity`, the SIGTERM it gets
//!   when the launcher dies).
//! - [`environment`]: a full file system, a removed run directory, a full `/dev/shm`, named at the end.
//! - [`pid_files`]: `DIR/pids/NAME.pid`, live or stale.
//! - [`watch`]: inotify on the checkpoints and status files.
//! - [`progress`]: the progress line.
//!
//! # Exit codes of `selforg launch`
//! 0 the run ended and its summary was written; 3 the run ended and its summary was written, but the estimation
//! loop never closed: estimates arrived and none of them was solved, so nothing was compensated (the launcher
//! prints `selforg: the loop did not close: …` with the first cycle's reason; a run with some cycles solved
//! exits 0 and prints its loop warnings as `selforg: loop warning: …`); 1 a failure (no summary, or the launcher
//! could not run);
//! 2 a usage or configuration error (nothing was started, or a process exited with code 2 — a configuration
//! error the launcher never respawns — and the run was stopped; the recorder writes the summary of the
//! incomplete run if it had begun recording); 128 + N stopped by signal N (SIGINT 130,
//! SIGTERM 143) — the processes were stopped and the summary of the incomplete run written.

pub mod child;
pub mod config;
pub mod environment;
pub mod injection;
pub mod liveness;
pub mod pid_files;
pub mod pipeline;
pub mod plan;
pub mod policy;
pub mod processes;
pub mod progress;
pub mod records;
pub mod run;
pub mod shutdown;
pub mod spec;
pub mod stalls;
pub mod timers;
pub mod watch;

pub use config::ConfigError;
pub use pipeline::Pipeline;
pub use plan::{LaunchArgs, Locations, Plan};
pub use run::{LOOP_NOT_CLOSED_CODE, Outcome, RunError, StopRequest, run};
