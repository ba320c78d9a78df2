//! Integrity figures of the self-organizing loop by Monte Carlo: many independent days of a scenario, each
//! through the pipeline's own numerical code (sensor-sim's simulator, the estimator's runner with its meter
//! tests, the supervisor's policy, the compensation), in-process and in the pipeline's lock-step, without
//! iceoryx2. What a user qualifying the system states: false switches per hour, detection probability, time to
//! detect, missed detections, with exact confidence intervals.
//!
//! # Layout
//! - [`in_process`]: the loop in one thread ([`InProcessLoop`], [`run_loop`]), a simulated sample as the
//!   runner's input ([`in_process::epoch`]).
//! - [`record`]: what a day keeps ([`RunRecord`]: switches, meter events, position RMS).
//! - [`figures`]: the figures of a study and their definitions ([`Figures`]).
//! - [`interval`]: Clopper–Pearson intervals and percentiles.
//! - [`local_level`]: the loop on the local-level INS model in one thread ([`local_level::run_day`]).
//! - [`study`]: seeds, shards, worker threads, `montecarlo.json` ([`StudyFile`]) and the merge of shards.
//! - [`sweep`]: one study per value of a scenario number, with the same seeds (`sweep.json`, [`SweepFile`]).
//! - [`picture`]: a sweep's `montecarlo.svg` (detection, time to detect and false switches against the value).
//! - `bin/selforg-montecarlo`: the command (`selforg montecarlo` runs it).
//! - `examples/meter_loop`: the estimator's meter logic cycle by cycle, without a supervisor (for looking at the
//!   meters' statistics).

pub mod figures;
pub mod in_process;
pub mod interval;
pub mod local_level;
pub mod picture;
pub mod record;
pub mod study;
pub mod sweep;

pub use figures::Figures;
pub use in_process::{InProcessLoop, InProcessRun, run_loop};
pub use record::RunRecord;
pub use study::{MONTECARLO_JSON, Shard, StudyFile, StudySpec, merge, run_days};
pub use sweep::{SWEEP_JSON, Sweep, SweepFile, run_sweep};
