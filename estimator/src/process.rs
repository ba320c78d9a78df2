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
//! # Waiting for the supervisor
//! At each boundary it waits up to [`DECISION_WAIT`] for the decision on the cycle just closed (lockstep).
//! Meanwhile it keeps delivering the estimate history to new subscribers (a restarted supervisor gets the
//! estimate it must answer within 50 ms) and, when the sensor is paced, moves arriving raw samples into a
//! queue used after the decision, so a slow or restarting supervisor costs no samples.

mod checkpoint;
mod commands;
mod estimate;
mod screen;

use crate::runner::{Epoch, Runner, RunnerConfig};
use checkpoint::{Checkpoints, EstimatorCheckpoint, RawPosition};
use commands::ModeInput;
use estimate::build_estimate;
use model::{Mode, ParamSet};
use protocol::payloads::{Estimate, RawSample};
use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, monotonic_ns, services};
use runtime::latency::HistogramSaver;
use runtime::{
    HopLatency, ProcessFigures, Publishing, Rejections, RunDir, SeqTracker, StatsFile, load_checkpoint, log,
};
use scenario::Scenario;
use screen::{epoch_reason, screen};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

const PROCESS: &str = "estimator";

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
    /// Raw samples never received (gaps in seq within one sensor instance, and samples lost across a restart).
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

/// Runs until a stop is requested.
pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    run_dir.create()?;
    let config = runner_config(scenario);
    let checkpoint_path = run_dir.checkpoint(PROCESS);
    let mut last_estimate = None;
    let mut last_estimate_hex: Option<String> = None;
    let mut counters = Counters::default();
    let mut position: Option<RawPosition> = None;
    let mut runner = match load_checkpoint::<EstimatorCheckpoint>(&checkpoint_path)? {
        Some(checkpoint) => {
            let state = checkpoint.runner;
            let restored = format!(
                "restored from {}: cycle {}, mode {:?}, compensation id {}",
                checkpoint_path.display(),
                state.cycle,
                ParamSet::from_mask(state.active_mask).names(),
                state.compensation_id
            );
            last_estimate = checkpoint
                .last_estimate
                .as_deref()
                .map(protocol::payloads::from_hex::<Estimate>)
                .transpose()
                .map_err(|why| anyhow::anyhow!("{}: last_estimate: {why}", checkpoint_path.display()))?;
            last_estimate_hex = checkpoint.last_estimate;
            counters = checkpoint.counters.unwrap_or_default();
            match (checkpoint.open, checkpoint.position) {
                (Some(open), Some(p)) => {
                    position = Some(p);
                    counters.resumes += 1;
                    let runner = Runner::resume(config, state, open);
                    log!(
                        PROCESS,
                        "{restored}; resuming after raw seq {} with the open cycle's {} readings so far (the rest from raw's history)",
                        p.last_raw.1,
                        runner.open_readings()
                    );
                    runner
                }
                _ => {
                    log!(PROCESS, "{restored} (no open-cycle state in the checkpoint: the open cycle restarts empty)");
                    Runner::restore(config, state)
                }
            }
        }
        None => Runner::new(config),
    };
    // Mode commands up to this seq were seen before (a restart's history replay is no latency sample).
    let mode_seq_seen = runner.state().last_mode_seq.max(runner.state().pending.map_or(0, |p| p.seq));
    let pinned = Some(scenario.run().mode).filter(|mode| mode.fixed().is_some());
    let mut latency = HopLatency::load(run_dir.latency("raw_to_estimator"))?;
    let mode_latency = HopLatency::load(run_dir.latency("mode_to_estimator"))?;
    // Saves at every cycle end off this thread (≈ 0.5 ms each, which would delay the wait for the supervisor's
    // answer); the last ones below are written synchronously.
    let saver = HistogramSaver::start(PROCESS);
    let saves = saver.immediate();

    let bus = Bus::open(bus_config, PROCESS)?;
    // Off the latency path: woken once per batch of raw samples (`protocol::Wake`), per command on `mode`.
    // Resuming, first with a buffer that holds raw's history, which delivers the samples published since the
    // checkpoint; once caught up, back to a normal buffer ([`Handoff`]).
    let resuming = position.is_some();
    let mut raw =
        bus.subscriber_with(if resuming { services::RAW_RESUME } else { services::RAW }, protocol::Wake::Batch)?;
    let mut handoff: Option<Handoff> = None;
    let mut needs_handoff = resuming;
    let mut skip = position.map(|p| Skip { through: p.last_raw.1, kind: SkipKind::History });
    let mode_receiver = bus.subscriber(services::MODE)?;
    let mut modes = ModeInput::new(mode_latency, mode_seq_seen, scenario.cycle_count() - 1, pinned);
    let run_last_seq = scenario.sample_count() - 1;
    let estimates = bus.publisher(services::ESTIMATE, Backpressure::Block)?;
    let mut publishing = Publishing::new(PROCESS);
    let mut supervisor_answers = true;
    // The last raw sample handled (sensor instance, seq) and the last accepted by the screen.
    let mut sequence = SeqTracker::resume(position.map(|p| p.last_raw));
    let mut last_accepted: Option<(u64, u64)> = position.and_then(|p| p.last_accepted);
    let mut checkpoints = Checkpoints::new(checkpoint_path, last_estimate_hex);
    if resuming {
        // The restored state again with this resume counted, at once: a kill before the next checkpoint would
        // otherwise forget that this instance resumed (the state itself is unchanged, so nothing else differs).
        checkpoints.save(&runner, sequence.last(), last_accepted, &mut counters, true)?;
    }
    if let Some(estimate) = last_estimate {
        // Published again unchanged, stamps included (see the module docs).
        estimates.send(estimate)?;
        log!(
            PROCESS,
            "published the estimate of cycle {} (compensation id {}) again after the restart",
            estimate.cycle,
            estimate.compensation_id
        );
        publishing.published();
    }
    // Raw samples received while waiting for a decision at a boundary from a paced sensor: taken out of the
    // subscriber's buffer (which the sensor would overflow, losing samples, while the supervisor is slow or
    // down) but used only after the decision. From an as-fast-as-possible sensor (`intended_ns` = `origin_ns`,
    // see `RawSample`) they stay in the buffer: the sensor waits for room, nothing is lost, and the other
    // consumers do not run further ahead of the estimator.
    let mut queued: VecDeque<RawSample> = VecDeque::new();
    #[allow(unused_assignments)] // every sample sets it before a boundary is reached
    let mut paced = false;
    // Resumed from the checkpoint of a cycle end (nothing of the next cycle in it yet): the decision on the
    // closed cycle is waited for first, as at every boundary, so it governs the next cycle as it would have.
    let mut boundary_first =
        (resuming && runner.open_readings() == 0 && runner.state().cycle > 0).then(|| runner.state().cycle - 1);
    'run: loop {
        let closed_cycle = if let Some(closed) = boundary_first.take() {
            closed
        } else {
            // Accumulate until a cycle closes (one WaitSet per process: the waiter is rebuilt after each boundary
            // and after a handoff).
            let mut waiter = bus.waiter(&[&raw, &mode_receiver])?.with_interval(Duration::from_secs(1))?;
            let mut switch = false;
            let closed_cycle = 'cycle: loop {
                if !queued.is_empty() {
                    if bus.stop_requested() {
                        break 'run;
                    }
                } else if waiter.wait()? == WaitOutcome::Stop {
                    break 'run;
                }
                // A (re)started subscriber gets the latest estimate from the history now, not at the next tick.
                estimates.update_connections()?;
                modes.drain(&mode_receiver, &mut runner, &mut counters, &saves)?;
                // Drain raw (the queued samples first), but stop at a cycle boundary: the next cycle's samples wait
                // for the decision.
                loop {
                    let (sample, fresh) = match queued.pop_front() {
                        Some(sample) => (sample, false),
                        None => match raw.try_recv()? {
                            Some(sample) => (sample, true),
                            None => {
                                // raw is drained: the handoff's steps and the checkpoint by wall time.
                                if needs_handoff && skip.is_none() {
                                    match &mut handoff {
                                        None => handoff = Some(Handoff::start(&bus)?),
                                        Some(h) => {
                                            if h.poll()? {
                                                if h.observed {
                                                    switch = true;
                                                } else {
                                                    // Everything sent before the normal subscriber's first sample
                                                    // is in the resume subscriber once it is drained again.
                                                    h.observed = true;
                                                    continue;
                                                }
                                            }
                                        }
                                    }
                                }
                                if checkpoints.due_by_time() {
                                    checkpoints.save(&runner, sequence.last(), last_accepted, &mut counters, true)?;
                                }
                                break;
                            }
                        },
                    };
                    if let Some(s) = skip {
                        if sample.seq <= s.through {
                            match s.kind {
                                SkipKind::History => counters.raw_history_skipped += 1,
                                SkipKind::Handoff => counters.raw_handoff_duplicates += 1,
                            }
                            continue;
                        }
                        skip = None;
                        if s.kind == SkipKind::History {
                            resumed_at(&mut counters, s.through, sequence.last(), &sample);
                        }
                    }
                    if fresh {
                        latency.record_since(sample.origin_ns, monotonic_ns());
                    }
                    counters.raw_received += 1;
                    paced = sample.intended_ns != sample.origin_ns;
                    let seen = sequence.next(sample.sensor_instance, sample.seq);
                    counters.raw_gaps += seen.missed;
                    counters.sensor_instances += u64::from(seen.new_instance);
                    checkpoints.handled();
                    if let Err(rejection) = screen(&sample, last_accepted) {
                        counters.rejected.reject_sample(PROCESS, rejection.reason().as_str(), rejection);
                        continue;
                    }
                    last_accepted = Some((sample.sensor_instance, sample.seq));
                    let (reports, rejections) = runner.on_epoch(&epoch(&sample));
                    if rejections.is_empty() {
                        counters.epochs_accepted += 1;
                    }
                    for rejection in rejections {
                        if let Some(count) = counters.rejected.count(epoch_reason(&rejection).as_str()) {
                            log!(PROCESS, "rejected ({} so far of this kind): {rejection}", count);
                        }
                    }
                    if !reports.is_empty() {
                        // Write-ahead: the checkpoint holds the (last) estimate before it is published (module docs).
                        let published: Vec<Estimate> = reports
                            .iter()
                            .map(|report| Estimate {
                                published_ns: monotonic_ns(),
                                ..build_estimate(report, sample.origin_ns, &mut counters)
                            })
                            .collect();
                        checkpoints.last_estimate_hex = published.last().map(protocol::payloads::to_hex);
                        counters.estimates_published += published.len() as u64;
                        checkpoints.save(&runner, sequence.last(), last_accepted, &mut counters, false)?;
                        if sample.seq == run_last_seq {
                            // The run's last estimate: its hop's file is complete before a recorder can complete on it.
                            latency.save_now(&saves, PROCESS);
                        }
                        for estimate in published {
                            estimates.send(estimate)?;
                        }
                        publishing.published();
                        latency.queue(&saver);
                        modes.latency.queue(&saver);
                        counters.save(run_dir, PROCESS, bus.tick_found_data())?;
                    } else if checkpoints.due_by_samples() {
                        checkpoints.save(&runner, sequence.last(), last_accepted, &mut counters, true)?;
                    }
                    if let Some(report) = reports.last() {
                        if !supervisor_answers && modes.last_decided_cycle.is_some_and(|c| c + 1 >= report.cycle) {
                            supervisor_answers = true;
                        }
                        if supervisor_answers {
                            break 'cycle Some(report.cycle);
                        }
                    }
                }
                if switch {
                    break 'cycle None;
                }
            };
            drop(waiter);
            let Some(closed_cycle) = closed_cycle else {
                // Caught up from the history: on with the normal subscriber; what it holds that the resume
                // subscriber delivered already is skipped.
                let h = handoff.take().expect("a handoff in progress");
                let through = sequence.last().map_or(0, |(_, seq)| seq);
                log!(
                    PROCESS,
                    "caught up after the restart at raw seq {through}: back to raw's normal buffer of {} (its first {} samples were already used)",
                    services::RAW.subscriber_buffer_size,
                    h.queue.iter().filter(|s| s.seq <= through).count()
                );
                queued.extend(h.queue);
                raw = h.next;
                needs_handoff = false;
                skip = Some(Skip { through, kind: SkipKind::Handoff });
                continue 'run;
            };
            closed_cycle
        };
        // A handoff not finished by a boundary starts again after it (the wait below drains only `raw`).
        handoff = None;
        // Lockstep at the boundary: wait for the decision on the cycle just closed before the next sample is
        // used. Meanwhile raw samples of a paced sensor are queued, and new subscribers of `estimate` (a
        // restarted supervisor) get the history.
        let inputs: Vec<&dyn protocol::Wakeable> =
            if paced { vec![&mode_receiver, &raw] } else { vec![&mode_receiver] };
        let mut mode_waiter = bus.waiter(&inputs)?.with_interval(Duration::from_millis(50))?;
        let deadline = Instant::now() + DECISION_WAIT;
        while modes.last_decided_cycle.is_none_or(|c| c < closed_cycle) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                supervisor_answers = false;
                log!(
                    PROCESS,
                    "no decision on cycle {closed_cycle} from the supervisor within {DECISION_WAIT:?}: going on without waiting until it answers again"
                );
                break;
            }
            if mode_waiter.wait_timeout(left)? == WaitOutcome::Stop {
                break 'run;
            }
            estimates.update_connections()?;
            if paced {
                raw.drain(|sample| {
                    latency.record_since(sample.origin_ns, monotonic_ns());
                    queued.push_back(sample);
                })?;
            }
            modes.drain(&mode_receiver, &mut runner, &mut counters, &saves)?;
        }
    }
    // The state of the last sample handled, so that a later `--resume` goes on from there.
    if checkpoints.pending() {
        checkpoints.save(&runner, sequence.last(), last_accepted, &mut counters, true)?;
    }
    saver.finish_hops(&[&latency, &modes.latency])?;
    counters.save(run_dir, PROCESS, bus.tick_found_data())?;
    log!(PROCESS, "stopped at cycle {}: {}", runner.state().cycle, serde_json::to_string(&counters)?);
    Ok(())
}

/// Samples a (re)subscribed raw receiver delivers that the state already holds: from raw's history after a
/// restart (up to the checkpoint's last seq) or twice during the handoff (up to the last seq used).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Skip {
    through: u64,
    kind: SkipKind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum SkipKind {
    History,
    Handoff,
}

/// A resumed estimator's move from its history-sized raw subscriber ([`services::RAW_RESUME`]: its buffer
/// would otherwise let an as-fast sensor run 16384 samples ahead, all lost to a second kill) back to a normal
/// one ([`services::RAW`]), without a gap: the normal subscriber is opened once the resume subscriber is
/// drained; its samples are queued; when it has delivered one and the resume subscriber has been drained
/// again after that (so everything sent before that sample has been used), the resume subscriber is dropped
/// and the queue is used, without what was already used.
struct Handoff {
    next: protocol::Receiver<RawSample>,
    queue: VecDeque<RawSample>,
    observed: bool,
}

impl Handoff {
    fn start(bus: &Bus) -> anyhow::Result<Handoff> {
        Ok(Handoff {
            next: bus.subscriber_with(services::RAW, protocol::Wake::Batch)?,
            queue: VecDeque::new(),
            observed: false,
        })
    }

    /// Queues what the normal subscriber holds; whether it has delivered anything yet.
    fn poll(&mut self) -> anyhow::Result<bool> {
        self.next.drain(|s| self.queue.push_back(s))?;
        Ok(!self.queue.is_empty())
    }
}

/// The first sample after a restart that the checkpoint does not hold: a hole before it is the samples
/// raw's history no longer had (counted and logged; `raw_gaps` too when the sensor instance changed
/// meanwhile, which [`track_gaps`] does not count as a gap).
fn resumed_at(counters: &mut Counters, through: u64, last_raw: Option<(u64, u64)>, sample: &RawSample) {
    if sample.seq > through + 1 {
        let lost = sample.seq - through - 1;
        counters.raw_lost_at_restart += lost;
        if last_raw.is_none_or(|(instance, _)| instance != sample.sensor_instance) {
            counters.raw_gaps += lost;
        }
        log!(
            PROCESS,
            "resumed at raw seq {}: {lost} samples published after the checkpoint (seq {}..={}) were no longer in raw's history of {}: lost to the open cycle (raw_lost_at_restart, raw_gaps)",
            sample.seq,
            through + 1,
            sample.seq - 1,
            services::RAW_HISTORY
        );
    } else {
        log!(
            PROCESS,
            "resumed at raw seq {} from raw's history: no sample lost ({} samples the checkpoint held skipped)",
            sample.seq,
            counters.raw_history_skipped
        );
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
        let top: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(top["cycle"], 0, "the launcher reads the top-level cycle: {text}");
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
