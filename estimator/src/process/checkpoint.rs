//! The estimator's checkpoint, DIR/checkpoints/estimator.json: what survives a restart (the process's module
//! docs, "Restart"), written compact and atomically at every cycle end and mid-cycle.

use super::{CHECKPOINT_EVERY, CHECKPOINT_EVERY_SAMPLES, Counters};
use crate::runner::{OpenCycle, Runner, RunnerState};
use protocol::payloads::Estimate;
use runtime::{EstimatorStatus, RunDir};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// What survives a restart: the runner's state, the open cycle's working state and the raw stream position
/// they reflect, the counters, and the estimate of the last closed cycle, exactly as it is (or was about to
/// be) published. Written at every cycle end and mid-cycle (module docs, "Restart").
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct EstimatorCheckpoint {
    #[serde(flatten)]
    pub(super) runner: RunnerState,
    /// The `Estimate` payload's bytes in hex (the payload is `#[repr(C)]` without implicit padding; hex keeps
    /// infinite σ and NaN exact, which JSON numbers cannot).
    #[serde(default)]
    pub(super) last_estimate: Option<String>,
    /// The open cycle's working state; absent in a checkpoint of an older estimator (the open cycle then
    /// restarts empty).
    #[serde(default)]
    pub(super) open: Option<OpenCycle>,
    /// The last raw sample the state reflects; absent in a checkpoint of an older estimator.
    #[serde(default)]
    pub(super) position: Option<RawPosition>,
    /// The counters up to that sample, so the stats of a resumed run are those of the whole run.
    #[serde(default)]
    pub(super) counters: Option<Counters>,
}

/// Where in the raw stream a checkpoint stands: every sample up to `last_raw` is in the state (used or
/// rejected), none after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(super) struct RawPosition {
    /// (sensor instance, seq) of the last raw sample handled.
    pub(super) last_raw: (u64, u64),
    /// (sensor instance, seq) of the last sample accepted by the screen.
    pub(super) last_accepted: Option<(u64, u64)>,
}

/// Where and when the estimator checkpoints: at every cycle end, after [`CHECKPOINT_EVERY_SAMPLES`] raw
/// samples handled, or after [`CHECKPOINT_EVERY`] of wall time with at least one handled. With every
/// checkpoint whose figures changed it writes [`EstimatorStatus`] beside it, for the other processes.
pub(super) struct Checkpoints {
    path: PathBuf,
    run_dir: RunDir,
    /// The last estimate published (its payload's hex), part of every checkpoint …
    last_estimate_hex: Option<String>,
    /// … and its cycle, part of the status.
    last_estimate_cycle: Option<u64>,
    /// The status last written (`None`: none yet by this instance).
    status: Option<EstimatorStatus>,
    /// Raw samples handled since the last checkpoint …
    since: u64,
    /// … which was written then.
    at: Instant,
}

impl Checkpoints {
    /// The checkpoints of `run_dir`'s estimator; `last_estimate`: the one a restored checkpoint holds.
    pub(super) fn new(run_dir: &RunDir, last_estimate: Option<&Estimate>) -> Checkpoints {
        Checkpoints {
            path: run_dir.checkpoint(super::PROCESS),
            run_dir: run_dir.clone(),
            last_estimate_hex: last_estimate.map(protocol::payloads::to_hex),
            last_estimate_cycle: last_estimate.map(|e| e.cycle),
            status: None,
            since: 0,
            at: Instant::now(),
        }
    }

    /// The estimate about to be published (the last of a cycle end's): part of every checkpoint from now on.
    pub(super) fn published(&mut self, last: Option<&Estimate>) {
        self.last_estimate_hex = last.map(protocol::payloads::to_hex);
        self.last_estimate_cycle = last.map(|e| e.cycle);
    }

    /// One more raw sample handled (used or rejected).
    pub(super) fn handled(&mut self) {
        self.since += 1;
    }

    /// Samples were handled since the last checkpoint.
    pub(super) fn pending(&self) -> bool {
        self.since > 0
    }

    /// A checkpoint is due by wall time.
    pub(super) fn due_by_time(&self) -> bool {
        self.pending() && self.at.elapsed() >= CHECKPOINT_EVERY
    }

    /// A checkpoint is due by the samples handled.
    pub(super) fn due_by_samples(&self) -> bool {
        self.since >= CHECKPOINT_EVERY_SAMPLES
    }

    /// Writes the checkpoint of now: the runner's state and open cycle, the raw position (`last_raw`, the last
    /// sample handled, and `last_accepted`, the last the screen accepted), the counters and the last estimate
    /// (compact JSON, atomically); counts it and its cost.
    pub(super) fn save(
        &mut self,
        runner: &Runner,
        last_raw: Option<(u64, u64)>,
        last_accepted: Option<(u64, u64)>,
        counters: &mut Counters,
        mid_cycle: bool,
    ) -> anyhow::Result<()> {
        let started = Instant::now();
        let checkpoint = EstimatorCheckpoint {
            runner: runner.state().clone(),
            last_estimate: self.last_estimate_hex.clone(),
            open: Some(runner.open_cycle()),
            position: last_raw.map(|last_raw| RawPosition { last_raw, last_accepted }),
            counters: Some(counters.clone()),
        };
        runtime::checkpoint::save_checkpoint_compact(&self.path, &checkpoint)?;
        self.write_status(runner)?;
        let ns = started.elapsed().as_nanos() as u64;
        counters.checkpoints += 1;
        counters.checkpoints_mid_cycle += u64::from(mid_cycle);
        counters.checkpoint_ns_total += ns;
        counters.checkpoint_ns_max = counters.checkpoint_ns_max.max(ns);
        (self.since, self.at) = (0, Instant::now());
        Ok(())
    }

    /// The status beside the checkpoint, when its figures changed.
    fn write_status(&mut self, runner: &Runner) -> anyhow::Result<()> {
        let state = runner.state();
        let status = EstimatorStatus {
            cycle: state.cycle,
            active_mask: state.active_mask,
            last_estimate_cycle: self.last_estimate_cycle,
        };
        if self.status != Some(status) {
            status.write(&self.run_dir)?;
            self.status = Some(status);
        }
        Ok(())
    }
}
