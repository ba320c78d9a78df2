//! `estimator run`: the estimator process. Subscribes `raw` and `mode`, runs the [`Runner`], publishes one
//! `estimate` per cycle, checkpoints at every cycle end (`architecture.md`, "Processes and what each owns").
//!
//! Counters of everything it did not use are in DIR/stats/estimator.json (rewritten at every cycle) and in
//! its log: samples rejected (by reason), gaps in the raw sequence (samples it never saw), mode commands
//! ignored or refused.
//!
//! # Bad input
//! Every raw sample is screened as a whole before the [`Runner`] sees it: a non-finite time, a non-finite INS
//! indication, meter reading or σ of a meter it says is present, a σ ≤ 0, or a `seq` not after the last
//! accepted one of the same sensor instance rejects the whole sample (the runner never sees it, so it can
//! neither close a cycle nor move the clock); the runner itself rejects a time not after the last accepted
//! one. Each rejection counts under its reason and the first few of each reason (then every
//! [`runtime::rejections::LOG_EVERY`]th) are logged with the sample's seq and values ([`Rejections`]).
//!
//! # Restart
//! At a cycle end the checkpoint DIR/checkpoints/estimator.json (the [`RunnerState`] plus the estimate of
//! the cycle just closed) is written *before* that estimate is published. A restarted estimator restores the
//! state (cumulative compensation, mode, cycle counter; the open cycle restarts empty) and publishes the
//! saved estimate again, unchanged: if the kill came between checkpoint and publication the estimate is
//! delivered now, and otherwise the new publisher's history holds it again for late joiners (the supervisor
//! recognizes it as already seen, the compensator and the recorder as the same estimate). Its first
//! publication after a start is logged (`first sample published since start (pid N)`).
//!
//! # The end of a run
//! The run's last cycle closes on the run's last sample. In a paced run a full buffer loses what the sensor
//! publishes meanwhile; when that includes the run's last samples, nothing would close the last cycle. So
//! when raw is first drained after a boundary and at every interval tick, it looks whether the source has
//! sent the run to its end ([`SensorStatus::source_finished`]); if so and the last cycle is still open, the
//! samples it never got are counted in `raw_gaps`, a log line says the run's last sample never arrived, and
//! what is open is closed with the samples it has and published as at every cycle end.
//!
//! # Waiting for the supervisor
//! At each boundary it waits up to [`DECISION_WAIT`] for the decision on the cycle just closed (lockstep).
//! Meanwhile it keeps delivering the estimate history to new subscribers (a restarted supervisor gets the
//! estimate it must answer within 50 ms) and, when the sensor is paced, moves arriving raw samples into a
//! queue used after the decision, so a slow or restarting supervisor costs no samples.

mod checkpoint;
mod commands;
mod estimate;
mod intake;
mod screen;

use crate::runner::{CycleReport, Epoch, Runner, RunnerConfig};
use checkpoint::{Checkpoints, EstimatorCheckpoint, RawPosition};
use commands::ModeInput;
use estimate::build_estimate;
use intake::{Intake, RawIntake};
use model::{Mode, ParamSet};
use protocol::payloads::{Estimate, ModeCommand, RawSample};
use protocol::{Backpressure, Bus, BusConfig, ProcessName, Receiver, WaitOutcome, monotonic_ns, services};
use records::Hop;
use runtime::latency::{HistogramSaver, ImmediateSaves};
use runtime::{
    HopLatency, ProcessFigures, Publishing, Rejections, RunDir, SensorStatus, SeqTracker, SourceEnd, StatsFile, Waited,
    last_payload, load_checkpoint, log, republish_last, wait_until,
};
use scenario::Scenario;
use screen::{epoch_reason, screen};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

const PROCESS: &str = ProcessName::Estimator.as_str();

/// A mid-cycle checkpoint is written after this many raw samples handled since the last checkpoint …
/// (with [`protocol::services::RAW_HISTORY`] = 16384: the samples after a checkpoint, plus a dead
/// subscriber's full buffer of 1024 in an as-fast run, stay well inside raw's history).
pub const CHECKPOINT_EVERY_SAMPLES: u64 = 8192;
/// … or after this much wall time with at least one sample handled (checked whenever raw is drained).
pub const CHECKPOINT_EVERY: Duration = Duration::from_millis(100);

/// Counters of the samples and commands the estimator did not use (cumulative over restarts: they are
/// checkpointed with the state).
#[derive(Debug, Default, Clone, Serialize, Deserialize)]
#[serde(default)]
struct Counters {
    raw_received: u64,
    epochs_accepted: u64,
    /// By reason: out_of_order_or_duplicate, non_finite_time, non_finite_value, non_finite_sigma,
    /// non_positive_sigma, time_went_backwards.
    rejected: Rejections,
    /// Raw samples never received (gaps in seq within one sensor instance, samples lost across a restart, and
    /// the run's last samples when they never arrived).
    raw_gaps: u64,
    sensor_instances: u64,
    /// Restarts that resumed from a checkpoint's raw position (the open cycle kept).
    resumes: u64,
    /// Samples raw's history delivered again after a restart that the checkpoint already held (not used again).
    raw_history_skipped: u64,
    /// Samples seen on both subscribers while a resumed estimator moved back to a normal-sized buffer.
    raw_handoff_duplicates: u64,
    /// Samples published after the checkpoint that raw's history no longer held when the estimator came
    /// back (a downtime longer than the history covers): lost to the open cycle, also in `raw_gaps`.
    raw_lost_at_restart: u64,
    /// Checkpoints written (cycle ends and mid-cycle), their total and largest cost (serialize + write + rename).
    checkpoints: u64,
    checkpoints_mid_cycle: u64,
    checkpoint_ns_total: u64,
    checkpoint_ns_max: u64,
    mode_commands: u64,
    mode_commands_ignored_fixed_mode: u64,
    mode_commands_refused: u64,
    estimates_published: u64,
    cycles_without_solution: u64,
    /// Full cycles whose data contradicted the carried prior (solved with the scenario's prior instead).
    prior_resets: u64,
    #[serde(flatten)]
    figures: ProcessFigures,
}

impl StatsFile for Counters {
    fn figures_mut(&mut self) -> &mut ProcessFigures {
        &mut self.figures
    }
}

/// The runner's configuration from the scenario.
pub fn runner_config(scenario: &Scenario) -> RunnerConfig {
    let run = scenario.run();
    RunnerConfig {
        cycle_s: run.cycle_s,
        prior_sigmas: scenario.prior_sigma(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: if run.mode.initial() == Mode::Reduced { ParamSet::REDUCED_DEFAULT } else { ParamSet::FULL },
        sample_period_s: Some(1.0 / run.rate_hz),
        run_end_s: Some(run.duration_s),
        meters: *scenario.meters(),
    }
}

/// How long the estimator waits at a cycle boundary for the supervisor's answer to the estimate it just
/// published, so that the decision on cycle j governs cycle j + 1 whatever the run's speed. When the
/// supervisor does not answer in time (it is down), the estimator goes on and stops waiting until the
/// supervisor answers again.
pub const DECISION_WAIT: Duration = Duration::from_secs(2);

/// Runs until a stop is requested: restores what a checkpoint holds, publishes its estimate again, then
/// alternates between accumulating a cycle and the lockstep at its boundary (module docs).
pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    run_dir.create()?;
    let restored = Restored::load(runner_config(scenario), &run_dir.checkpoint(PROCESS))?;
    let resuming = restored.position.is_some();
    let bus = Bus::open(bus_config, PROCESS)?;
    let mut raw = RawIntake::subscribe(&bus)?;
    let mode_receiver = bus.subscriber(services::MODE)?;
    let (mut estimator, last_estimate) = Estimator::start(scenario, run_dir, &bus, restored)?;
    if resuming {
        // The restored state again with this resume counted, at once: a kill before the next checkpoint would
        // otherwise forget that this instance resumed (the state itself is unchanged, so nothing else differs).
        estimator.checkpoint(true)?;
        // From here on the normal subscriber is drained (`intake::Handoff`).
        estimator.intake.open_history(&bus, &mut raw)?;
    }
    republish_last(&estimator.estimates, last_estimate, &mut estimator.publishing, |e| {
        format!("the estimate of cycle {} (compensation id {})", e.cycle, e.compensation_id)
    })?;
    // Resumed from the checkpoint of a cycle end (nothing of the next cycle in it yet): the decision on the
    // closed cycle is waited for first, as at every boundary, so it governs the next cycle as it would have.
    let state = estimator.runner.state();
    let mut boundary_first =
        (resuming && estimator.runner.open_readings() == 0 && state.cycle > 0).then(|| state.cycle - 1);
    loop {
        let closed_cycle = match boundary_first.take() {
            Some(closed) => closed,
            None => match estimator.accumulate(&bus, &raw, &mode_receiver)? {
                Accumulated::Closed(cycle) => cycle,
                Accumulated::CaughtUp => {
                    let through = estimator.position.sequence.last().map_or(0, |(_, seq)| seq);
                    estimator.intake.finish_handoff(&mut raw, through, &mut estimator.counters);
                    continue;
                }
                Accumulated::Stopped => break,
            },
        };
        if estimator.await_decision(&bus, &raw, &mode_receiver, closed_cycle)? == Waited::Stopped {
            break;
        }
    }
    estimator.stop(&bus)
}

/// What a checkpoint restores (or a fresh start).
struct Restored {
    runner: Runner,
    counters: Counters,
    /// Where in raw the open cycle's state stands, when the checkpoint holds it (the estimator resumes).
    position: Option<RawPosition>,
    /// The estimate of the last closed cycle, published again at the start.
    last_estimate: Option<Estimate>,
}

impl Restored {
    /// From the checkpoint at `path`, if there is one.
    fn load(config: RunnerConfig, path: &std::path::Path) -> anyhow::Result<Restored> {
        let Some(checkpoint) = load_checkpoint::<EstimatorCheckpoint>(path)? else {
            return Ok(Restored {
                runner: Runner::new(config),
                counters: Counters::default(),
                position: None,
                last_estimate: None,
            });
        };
        let state = checkpoint.runner;
        let restored = format!(
            "restored from {}: cycle {}, mode {:?}, compensation id {}",
            path.display(),
            state.cycle,
            ParamSet::from_mask(state.active_mask).names(),
            state.compensation_id
        );
        let last_estimate = last_payload::<Estimate>(checkpoint.last_estimate.as_deref(), path, "last_estimate")?;
        let mut counters = checkpoint.counters.unwrap_or_default();
        let (runner, position) = match (checkpoint.open, checkpoint.position) {
            (Some(open), Some(p)) => {
                counters.resumes += 1;
                let runner = Runner::resume(config, state, open);
                log!(
                    PROCESS,
                    "{restored}; resuming after raw seq {} with the open cycle's {} readings so far (the rest from raw's history)",
                    p.last_raw.1,
                    runner.open_readings()
                );
                (runner, Some(p))
            }
            _ => {
                log!(PROCESS, "{restored} (no open-cycle state in the checkpoint: the open cycle restarts empty)");
                (Runner::restore(config, state), None)
            }
        };
        Ok(Restored { runner, counters, position, last_estimate })
    }
}

/// Where the estimator stands in the raw stream: the last sample handled (sensor instance, seq, its origin
/// stamp) and the last the screen accepted.
struct StreamPosition {
    sequence: SeqTracker,
    last_accepted: Option<(u64, u64)>,
    /// `origin_ns` of the last sample handled since this start (0 before one).
    last_origin_ns: u64,
}

/// How accumulating a cycle ended.
enum Accumulated {
    /// A cycle closed and its estimate is out: the lockstep waits for the decision on it.
    Closed(u64),
    /// A resumed estimator caught up from raw's history: the handoff to the normal subscriber is due.
    CaughtUp,
    Stopped,
}

/// The estimator process's state between wake-ups (the receivers are the caller's: waiters borrow them).
struct Estimator<'a> {
    runner: Runner,
    counters: Counters,
    position: StreamPosition,
    checkpoints: Checkpoints,
    intake: RawIntake,
    modes: ModeInput,
    estimates: protocol::Sender<Estimate>,
    publishing: Publishing,
    /// False after a lockstep timed out: until the supervisor answers again, boundaries do not wait.
    supervisor_answers: bool,
    /// `seq` of the run's last raw sample (its estimate's hop file is saved at once).
    run_last_seq: u64,
    /// The run's last cycle (closed without its last samples when they never arrive).
    last_cycle: u64,
    /// Saves the histograms at every cycle end off this thread (≈ 0.5 ms each, which would delay the wait
    /// for the supervisor's answer); the last ones are written synchronously.
    saver: HistogramSaver,
    saves: ImmediateSaves,
    run_dir: &'a RunDir,
}

impl<'a> Estimator<'a> {
    /// The process's state from what was restored; the restored last estimate is handed back for publication.
    fn start(
        scenario: &Scenario,
        run_dir: &'a RunDir,
        bus: &Bus,
        restored: Restored,
    ) -> anyhow::Result<(Estimator<'a>, Option<Estimate>)> {
        let Restored { runner, counters, position, last_estimate } = restored;
        // Mode commands up to this seq were seen before (a restart's history replay is no latency sample).
        let mode_seq_seen = runner.state().last_mode_seq.max(runner.state().pending.map_or(0, |p| p.seq));
        let pinned = Some(scenario.run().mode).filter(|mode| mode.fixed().is_some());
        let latency = HopLatency::load(run_dir.latency(Hop::RawToEstimator.stem()))?;
        let mode_latency = HopLatency::load(run_dir.latency(Hop::ModeToEstimator.stem()))?;
        let saver = HistogramSaver::start(PROCESS);
        let saves = saver.immediate();
        let estimator = Estimator {
            modes: ModeInput::new(mode_latency, mode_seq_seen, scenario.cycle_count() - 1, pinned),
            intake: RawIntake::new(latency, position.map(|p| p.last_raw.1)),
            estimates: bus.publisher(services::ESTIMATE, Backpressure::Block)?,
            publishing: Publishing::new(PROCESS),
            position: StreamPosition {
                sequence: SeqTracker::resume(position.map(|p| p.last_raw)),
                last_accepted: position.and_then(|p| p.last_accepted),
                last_origin_ns: 0,
            },
            checkpoints: Checkpoints::new(run_dir, last_estimate.as_ref()),
            supervisor_answers: true,
            run_last_seq: scenario.sample_count() - 1,
            last_cycle: scenario.cycle_count() - 1,
            runner,
            counters,
            saver,
            saves,
            run_dir,
        };
        Ok((estimator, last_estimate))
    }

    /// Accumulates until a cycle closes (one WaitSet per process: the waiter is rebuilt after each boundary and
    /// after a handoff), taking mode commands as they come. Off the latency path: woken once per batch of raw
    /// samples (`protocol::Wake`), per command on `mode`. During a handoff it drains before it first waits and
    /// wakes at least every [`intake::HANDOFF_POLL`], so the normal subscriber it holds never fills up.
    fn accumulate(
        &mut self,
        bus: &Bus,
        raw: &Receiver<RawSample>,
        mode_receiver: &Receiver<ModeCommand>,
    ) -> anyhow::Result<Accumulated> {
        let handoff = self.intake.in_handoff();
        let interval = if handoff { intake::HANDOFF_POLL } else { Duration::from_secs(1) };
        let mut waiter = bus.waiter(&[raw, mode_receiver])?.with_interval(interval)?;
        let mut drain_first = handoff;
        // The source's end is looked for when raw is first drained and at every interval tick.
        let mut look_for_end = true;
        loop {
            if self.intake.has_queued() || std::mem::take(&mut drain_first) {
                if bus.stop_requested() {
                    return Ok(Accumulated::Stopped);
                }
            } else {
                match waiter.wait()? {
                    WaitOutcome::Stop => return Ok(Accumulated::Stopped),
                    WaitOutcome::Tick => look_for_end = true,
                    WaitOutcome::Ready | WaitOutcome::Timeout => {}
                }
            }
            // A (re)started subscriber gets the latest estimate from the history now, not at the next tick.
            self.estimates.update_connections()?;
            self.modes.drain(mode_receiver, &mut self.runner, &mut self.counters, &self.saves)?;
            // Drain raw (the queued samples first), but stop at a cycle boundary: the next cycle's samples wait
            // for the decision.
            loop {
                match self.intake.next(raw, &mut self.counters, self.position.sequence.last())? {
                    Intake::Sample(sample) => {
                        if let Some(closed) = self.handle(&sample, bus)? {
                            return Ok(Accumulated::Closed(closed));
                        }
                    }
                    Intake::Drained => {
                        self.checkpoint_if_due_by_time()?;
                        if std::mem::take(&mut look_for_end)
                            && let Some(closed) = self.close_without_tail(bus)?
                        {
                            return Ok(Accumulated::Closed(closed));
                        }
                        break;
                    }
                    Intake::CaughtUp => {
                        self.checkpoint_if_due_by_time()?;
                        return Ok(Accumulated::CaughtUp);
                    }
                }
            }
        }
    }

    /// One raw sample: counted, screened, given to the runner; a cycle it closes is published. Returns the
    /// cycle whose decision the lockstep must wait for, if it closed one and the supervisor answers.
    fn handle(&mut self, sample: &RawSample, bus: &Bus) -> anyhow::Result<Option<u64>> {
        let counters = &mut self.counters;
        counters.raw_received += 1;
        let seen = self.position.sequence.next(sample.sensor_instance, sample.seq);
        self.position.last_origin_ns = sample.origin_ns;
        counters.raw_gaps += seen.missed;
        counters.sensor_instances += u64::from(seen.new_instance);
        self.checkpoints.handled();
        if let Err(rejection) = screen(sample, self.position.last_accepted) {
            counters.rejected.reject_sample(PROCESS, rejection.reason().as_str(), rejection);
            return Ok(None);
        }
        self.position.last_accepted = Some((sample.sensor_instance, sample.seq));
        let (reports, rejections) = self.runner.on_epoch(&epoch(sample));
        if rejections.is_empty() {
            counters.epochs_accepted += 1;
        }
        for rejection in rejections {
            if let Some(count) = counters.rejected.count(epoch_reason(&rejection).as_str()) {
                log!(PROCESS, "rejected ({} so far of this kind): {rejection}", count);
            }
        }
        let Some(last) = reports.last() else {
            if self.checkpoints.due_by_samples() {
                self.checkpoint(true)?;
            }
            return Ok(None);
        };
        let closed = last.cycle;
        self.publish(&reports, sample.origin_ns, sample.seq == self.run_last_seq, bus)?;
        Ok(self.lockstep_on(closed))
    }

    /// The cycle whose decision the lockstep waits for after `closed` is out: `closed` itself while the
    /// supervisor answers (again).
    fn lockstep_on(&mut self, closed: u64) -> Option<u64> {
        if !self.supervisor_answers && self.modes.last_decided_cycle.is_some_and(|c| c + 1 >= closed) {
            self.supervisor_answers = true;
        }
        self.supervisor_answers.then_some(closed)
    }

    /// raw is drained and the source says it has sent the run to its end ([`SourceEnd`]), but the run's last
    /// cycle is still open: its last samples never arrived (a full buffer in a paced run drops what the
    /// sensor sends meanwhile). Counts them as gaps, logs it, closes what is open with the samples it has
    /// ([`Runner::close_remaining`]) and publishes those estimates, so the run ends as it would have. Not
    /// while a resumed estimator still reads raw's history. Returns the cycle the lockstep waits for.
    fn close_without_tail(&mut self, bus: &Bus) -> anyhow::Result<Option<u64>> {
        if self.intake.in_handoff() || self.intake.has_queued() || self.runner.state().cycle > self.last_cycle {
            return Ok(None);
        }
        let Some(SourceEnd { last_seq }) = SensorStatus::source_finished(self.run_dir) else { return Ok(None) };
        let last_seen = self.position.sequence.last().map(|(_, seq)| seq);
        let missing = last_seen.map_or(last_seq + 1, |seen| last_seq.saturating_sub(seen));
        self.counters.raw_gaps += missing;
        let open = self.runner.state().cycle;
        let cycles =
            if open == self.last_cycle { format!(" {open} is") } else { format!("s {open}..={} are", self.last_cycle) };
        match last_seen {
            Some(seen) if missing == 0 => log!(
                PROCESS,
                "the source has sent the run to its end and its last raw sample (seq {seen}) closed no cycle (it was rejected): the final cycle{cycles} closed with the samples it has"
            ),
            _ => log!(
                PROCESS,
                "the run's last raw sample (seq {last_seq}) never arrived: the source has sent the run to its end and {missing} samples after {} were not received (raw_gaps); the final cycle{cycles} closed without them",
                last_seen.map_or("the start".to_string(), |seen| format!("seq {seen}")),
            ),
        }
        let reports = self.runner.close_remaining();
        let Some(last) = reports.last() else { return Ok(None) };
        let closed = last.cycle;
        self.publish(&reports, self.position.last_origin_ns, true, bus)?;
        Ok(self.lockstep_on(closed))
    }

    /// The estimates of the cycles closed on a sample stamped `origin_ns` (the last one handled):
    /// checkpointed first (write-ahead, module docs), then published; the stats file and the histograms
    /// follow. `run_over`: these are the run's last estimates.
    fn publish(&mut self, reports: &[CycleReport], origin_ns: u64, run_over: bool, bus: &Bus) -> anyhow::Result<()> {
        let published: Vec<Estimate> = reports
            .iter()
            .map(|report| Estimate {
                published_ns: monotonic_ns(),
                ..build_estimate(report, origin_ns, &mut self.counters)
            })
            .collect();
        self.checkpoints.published(published.last());
        self.counters.estimates_published += published.len() as u64;
        self.checkpoint(false)?;
        if run_over {
            // The run's last estimate: its hop's file is complete before a recorder can complete on it.
            self.intake.latency.save_now(&self.saves, PROCESS);
        }
        for estimate in published {
            self.estimates.send(estimate)?;
        }
        self.publishing.published();
        self.intake.latency.queue(&self.saver);
        self.modes.latency.queue(&self.saver);
        self.counters.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        Ok(())
    }

    /// Lockstep at the boundary: waits up to [`DECISION_WAIT`] for the decision on `closed_cycle` before the
    /// next sample is used. Meanwhile raw samples of a paced sensor are queued, and new subscribers of
    /// `estimate` (a restarted supervisor) get the history. Without an answer in time, the next boundaries do
    /// not wait until the supervisor answers again.
    fn await_decision(
        &mut self,
        bus: &Bus,
        raw: &Receiver<RawSample>,
        mode_receiver: &Receiver<ModeCommand>,
        closed_cycle: u64,
    ) -> anyhow::Result<Waited> {
        let paced = self.intake.paced;
        let inputs: Vec<&dyn protocol::Wakeable> = if paced { vec![mode_receiver, raw] } else { vec![mode_receiver] };
        let mut waiter = bus.waiter(&inputs)?.with_interval(Duration::from_millis(50))?;
        let waited = wait_until(&mut waiter, Instant::now() + DECISION_WAIT, || -> anyhow::Result<bool> {
            self.estimates.update_connections()?;
            self.intake.queue_from(raw, paced)?;
            self.modes.drain(mode_receiver, &mut self.runner, &mut self.counters, &self.saves)?;
            Ok(self.modes.last_decided_cycle.is_some_and(|c| c >= closed_cycle))
        })?;
        if waited == Waited::TimedOut {
            self.supervisor_answers = false;
            log!(
                PROCESS,
                "no decision on cycle {closed_cycle} from the supervisor within {DECISION_WAIT:?}: going on without waiting until it answers again"
            );
        }
        Ok(waited)
    }

    /// Writes the checkpoint of now (and the status file beside it).
    fn checkpoint(&mut self, mid_cycle: bool) -> anyhow::Result<()> {
        let position = &self.position;
        self.checkpoints.save(
            &self.runner,
            position.sequence.last(),
            position.last_accepted,
            &mut self.counters,
            mid_cycle,
        )
    }

    /// raw is drained: the checkpoint by wall time, if due.
    fn checkpoint_if_due_by_time(&mut self) -> anyhow::Result<()> {
        if self.checkpoints.due_by_time() {
            self.checkpoint(true)?;
        }
        Ok(())
    }

    /// After the loop: the state of the last sample handled, so that a later `--resume` goes on from there; the
    /// histograms and the stats file.
    fn stop(mut self, bus: &Bus) -> anyhow::Result<()> {
        if self.checkpoints.pending() {
            self.checkpoint(true)?;
        }
        self.saver.finish_hops(&[&self.intake.latency, &self.modes.latency])?;
        self.counters.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        log!(PROCESS, "stopped at cycle {}: {}", self.runner.state().cycle, serde_json::to_string(&self.counters)?);
        Ok(())
    }
}

fn epoch(raw: &RawSample) -> Epoch {
    Epoch {
        seq: raw.seq,
        t_s: raw.t_s,
        ins: [raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m],
        meter: [raw.meter_velocity_mps, raw.meter_angle_rad, raw.meter_position_m],
        sigma: [raw.sigma_velocity_mps, raw.sigma_angle_rad, raw.sigma_position_m],
        present: raw.meters_present,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::ModeRequest;
    use model::PARAM_COUNT;

    /// The checkpoint restores exactly: the runner state through JSON (float_roundtrip), the estimate through
    /// hex, infinite σ and all.
    #[test]
    fn checkpoint_round_trips_exactly() {
        let mut e = Estimate::zeroed();
        e.cycle = 4;
        e.sigma = [f64::INFINITY; PARAM_COUNT];
        e.compensation = [2e-4 / 3.0, 4.8e-8 * 1.1, -1730.4329044024857, 1.0 / 3.0, 0.1, 0.2, 0.3, 0.7];
        e.compensation_id = 6;
        let scenario = Scenario::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/short.toml")).unwrap();
        let mut state = Runner::new(runner_config(&scenario)).state().clone();
        state.compensation = e.compensation;
        state.compensation_covariance[2][3] = -1.0 / 7.0;
        state.last_t_s = Some(2699.0);
        let checkpoint = EstimatorCheckpoint {
            runner: state.clone(),
            last_estimate: Some(protocol::payloads::to_hex(&e)),
            open: None,
            position: None,
            counters: None,
        };
        let text = serde_json::to_string(&checkpoint).unwrap();
        let back: EstimatorCheckpoint = serde_json::from_str(&text).unwrap();
        assert_eq!(back.runner, state);
        let restored = protocol::payloads::from_hex::<Estimate>(back.last_estimate.as_deref().unwrap()).unwrap();
        assert_eq!(restored.compensation.map(f64::to_bits), e.compensation.map(f64::to_bits));
        assert_eq!((restored.cycle, restored.compensation_id, restored.sigma[3]), (4, 6, f64::INFINITY));
        assert!(protocol::payloads::from_hex::<Estimate>("00ff").is_err());
    }

    /// Drives a runner through the first `n` samples of `scenario` (the simulator's samples, a supervisor that
    /// asks for the reduced mode after cycle 1 and restates it after every later cycle); before sample k of
    /// `kills` the runner is checkpointed exactly as the process does (compact JSON of the whole checkpoint),
    /// dropped, and resumed from the parsed text. Returns every cycle report (Debug: bit-exact floats) and the
    /// text of the last checkpoint.
    fn drive(scenario: &Scenario, n: u64, kills: &[u64]) -> (Vec<String>, usize) {
        let mut runner = Runner::new(runner_config(scenario));
        let mut reports = Vec::new();
        let mut last_len = 0;
        let mut sim = sensor_sim::Simulator::new(scenario);
        let mut counters = Counters::default();
        let mut seq_request = 0;
        for k in 0..n {
            if kills.contains(&k) {
                let checkpoint = EstimatorCheckpoint {
                    runner: runner.state().clone(),
                    last_estimate: None,
                    open: Some(runner.open_cycle()),
                    position: Some(RawPosition {
                        last_raw: (7, k.saturating_sub(1)),
                        last_accepted: Some((7, k.saturating_sub(1))),
                    }),
                    counters: Some(counters.clone()),
                };
                let started = std::time::Instant::now();
                let text = serde_json::to_string(&checkpoint).unwrap();
                eprintln!(
                    "checkpoint at sample {k}: {} bytes serialized in {:.1} µs",
                    text.len(),
                    started.elapsed().as_secs_f64() * 1e6
                );
                last_len = text.len();
                drop(runner);
                let back: EstimatorCheckpoint = serde_json::from_str(&text).unwrap();
                assert_eq!(back.position, checkpoint.position);
                assert_eq!(serde_json::to_string(&back).unwrap(), text, "the checkpoint text round-trips");
                runner = Runner::resume(runner_config(scenario), back.runner, back.open.unwrap());
            }
            let s = sim.next_sample().unwrap();
            let raw = RawSample {
                seq: s.seq,
                t_s: s.t_s,
                ins_velocity_mps: s.ins[0],
                ins_angle_rad: s.ins[1],
                ins_position_m: s.ins[2],
                meter_velocity_mps: s.meter[0],
                meter_angle_rad: s.meter[1],
                meter_position_m: s.meter[2],
                sigma_velocity_mps: s.sigma[0],
                sigma_angle_rad: s.sigma[1],
                sigma_position_m: s.sigma[2],
                meters_present: s.present,
                ..RawSample::zeroed()
            };
            let (closed, _) = runner.on_epoch(&epoch(&raw));
            for report in closed {
                counters.estimates_published += 1;
                if report.cycle >= 1 {
                    seq_request += 1;
                    runner.request_mode(ModeRequest {
                        seq: seq_request,
                        active_mask: ParamSet::REDUCED_DEFAULT.mask(),
                        forget_prior: false,
                    });
                }
                reports.push(format!("{report:?}"));
            }
        }
        (reports, last_len)
    }

    /// The mid-cycle checkpoint round-trips exactly: a runner checkpointed and resumed mid-cycle (twice in
    /// one cycle, right after a cycle end with a mode command pending, and in the cycle of the outliers),
    /// gives bit for bit the cycle reports (estimates, σ, meter decisions, gated counts) of the runner that
    /// never stopped. Scenario: the velocity meter's 2 % outliers at 20σ from 6 h (the gates reject them).
    #[test]
    fn mid_cycle_checkpoint_resumes_exactly() {
        let scenario =
            Scenario::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/meter_velocity_outliers.toml"))
                .unwrap();
        let n = 9 * 3600;
        let (uninterrupted, _) = drive(&scenario, n, &[]);
        assert_eq!(uninterrupted.len(), 9);
        let gated = |r: &String| r.split("samples_gated: ").skip(1).any(|t| !t.starts_with("0,"));
        assert!(uninterrupted.iter().any(gated), "outliers were gated");
        let (resumed, len) =
            drive(&scenario, n, &[1800, 2700, 7200, 7201, 3 * 3600 + 1234, 6 * 3600 + 1000, 8 * 3600 + 3599]);
        assert_eq!(resumed.len(), uninterrupted.len());
        for (a, b) in uninterrupted.iter().zip(&resumed) {
            assert_eq!(a, b);
        }
        assert!(len < 100_000, "checkpoint of {len} bytes");
    }
}
