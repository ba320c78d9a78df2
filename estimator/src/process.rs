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
//! [`LOG_EVERY`]th) are logged with the sample's seq and values.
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

use crate::meters as estimator_meters;
use crate::runner::{CycleReport, Epoch, EpochRejection, ModeRequest, Runner, RunnerConfig, RunnerState};
use model::{PARAM_COUNT, ParamSet};
use protocol::payloads::{Estimate, MODE_FULL, MODE_REDUCED, ModeCommand, RawSample};
use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, monotonic_ns, services};
use runtime::{LatencyHistogram, RunDir, load_checkpoint, log, save_checkpoint};
use scenario::{RunMode, Scenario};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

const PROCESS: &str = "estimator";

/// Log the first few rejections of each reason in full, then every this many.
pub const LOG_EVERY: u64 = 1000;

/// What survives a restart: the runner's state and the estimate of the last closed cycle, exactly as it is
/// (or was about to be) published.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct EstimatorCheckpoint {
    #[serde(flatten)]
    runner: RunnerState,
    /// The `Estimate` payload's bytes in hex (the payload is `#[repr(C)]` without implicit padding; hex keeps
    /// infinite σ and NaN exact, which JSON numbers cannot).
    #[serde(default)]
    last_estimate: Option<String>,
}

/// Counters of the samples and commands the estimator did not use.
#[derive(Debug, Default, Serialize)]
struct Counters {
    raw_received: u64,
    epochs_accepted: u64,
    /// By reason: out_of_order_or_duplicate, non_finite_time, non_finite_value, non_finite_sigma,
    /// non_positive_sigma, time_went_backwards.
    rejected: BTreeMap<&'static str, u64>,
    /// Raw samples never received (gaps in seq within one sensor instance).
    raw_gaps: u64,
    sensor_instances: u64,
    mode_commands: u64,
    mode_commands_ignored_fixed_mode: u64,
    mode_commands_refused: u64,
    estimates_published: u64,
    cycles_without_solution: u64,
    /// Interval ticks that found a sample waiting without a wake-up ([`protocol::Bus::tick_found_data`]; 0).
    tick_found_data: u64,
    /// Peak resident memory so far [KiB].
    max_rss_kib: u64,
}

impl Counters {
    /// Writes DIR/stats/estimator.json with the bus's and the process's figures of now.
    fn save(&mut self, run_dir: &RunDir, bus: &Bus) -> anyhow::Result<()> {
        self.tick_found_data = bus.tick_found_data();
        self.max_rss_kib = runtime::resources::max_rss_kib();
        save_checkpoint(&run_dir.stats(PROCESS), self)?;
        Ok(())
    }
}

/// Screens one raw sample as a whole (see the module docs): the reason and a description when it is rejected.
/// `last` is the sensor instance and seq of the last accepted sample.
fn screen(raw: &RawSample, last: Option<(u64, u64)>) -> Result<(), (&'static str, String)> {
    const NAMES: [&str; 3] = ["velocity", "angle", "position"];
    let seq = raw.seq;
    if !raw.t_s.is_finite() {
        return Err(("non_finite_time", format!("sample seq {seq}: time {} is not finite", raw.t_s)));
    }
    for k in 0..3 {
        if raw.meters_present & (1 << k) == 0 {
            continue;
        }
        let ins = [raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m][k];
        let meter = [raw.meter_velocity_mps, raw.meter_angle_rad, raw.meter_position_m][k];
        let sigma = [raw.sigma_velocity_mps, raw.sigma_angle_rad, raw.sigma_position_m][k];
        let (name, t) = (NAMES[k], raw.t_s);
        if !ins.is_finite() || !meter.is_finite() {
            return Err(("non_finite_value", format!("sample seq {seq} at t = {t} s: {name}: INS {ins}, meter {meter}")));
        }
        if !sigma.is_finite() {
            return Err(("non_finite_sigma", format!("sample seq {seq} at t = {t} s: {name} σ {sigma} is not finite")));
        }
        if sigma <= 0.0 {
            return Err(("non_positive_sigma", format!("sample seq {seq} at t = {t} s: {name} σ {sigma} ≤ 0")));
        }
    }
    if let Some((instance, last_seq)) = last
        && instance == raw.sensor_instance
        && seq <= last_seq
    {
        return Err(("out_of_order_or_duplicate", format!(
            "sample seq {seq} at t = {} s is not after the last accepted seq {last_seq} of sensor instance {instance:016x}",
            raw.t_s
        )));
    }
    Ok(())
}

fn reason(rejection: &EpochRejection) -> &'static str {
    use crate::MeasurementError as E;
    match rejection {
        EpochRejection::NotAfterLast { .. } => "out_of_order_or_duplicate",
        EpochRejection::BadMeasurement { error, .. } => match error {
            E::NonFiniteTime { .. } => "non_finite_time",
            E::NonFiniteValue { .. } => "non_finite_value",
            E::NonFiniteSigma { .. } => "non_finite_sigma",
            E::NonPositiveSigma { .. } => "non_positive_sigma",
            E::TimeWentBackwards { .. } => "time_went_backwards",
        },
    }
}

/// The runner's configuration from the scenario.
pub fn runner_config(scenario: &Scenario) -> RunnerConfig {
    let run = scenario.run();
    RunnerConfig {
        cycle_s: run.cycle_s,
        prior_sigmas: scenario.prior_sigma(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: if run.mode == RunMode::Reduced { ParamSet::REDUCED_DEFAULT } else { ParamSet::FULL },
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
    let mut runner = match load_checkpoint::<EstimatorCheckpoint>(&checkpoint_path)? {
        Some(checkpoint) => {
            let state = checkpoint.runner;
            log!(PROCESS, "restored from {}: cycle {}, mode {:?}, compensation id {}",
                checkpoint_path.display(), state.cycle, ParamSet::from_mask(state.active_mask).names(), state.compensation_id);
            last_estimate = checkpoint
                .last_estimate
                .as_deref()
                .map(protocol::payloads::from_hex::<Estimate>)
                .transpose()
                .map_err(|why| anyhow::anyhow!("{}: last_estimate: {why}", checkpoint_path.display()))?;
            Runner::restore(config, state)
        }
        None => Runner::new(config),
    };
    // Mode commands up to this seq were seen before (a restart's history replay is no latency sample).
    let mut mode_seq_seen = runner.state().last_mode_seq.max(runner.state().pending.map_or(0, |p| p.seq));
    let fixed_mode = scenario.run().mode != RunMode::Auto;
    let latency_path = run_dir.latency("raw_to_estimator");
    let mut latency = LatencyHistogram::load(&latency_path)?.unwrap_or_default();
    // Supervisor decision (ModeCommand::decided_ns) → received here. Saved only when the process stops: one
    // file write (with fsync) less per cycle boundary, where every raw sample waits.
    let mode_latency_path = run_dir.latency("mode_to_estimator");
    let mut mode_latency = LatencyHistogram::load(&mode_latency_path)?.unwrap_or_default();
    // Saves at every cycle end off this thread (≈ 0.5 ms each, which would delay the wait for the supervisor's
    // answer); the last ones below are written synchronously.
    let saver = runtime::latency::HistogramSaver::start(PROCESS);

    let bus = Bus::open(bus_config, PROCESS)?;
    // Off the latency path: woken once per batch of raw samples (`protocol::Wake`), per command on `mode`.
    let raw = bus.subscriber_with(services::RAW, protocol::Wake::Batch)?;
    let modes = bus.subscriber(services::MODE)?;
    let run_last_seq = scenario.sample_count() - 1;
    let last_cycle = scenario.cycle_count() - 1;
    let estimates = bus.publisher(services::ESTIMATE, Backpressure::Block)?;
    let mut supervisor_answers = true;
    let mut last_decided_cycle: Option<u64> = None;
    let mut counters = Counters::default();
    let mut last_raw: Option<(u64, u64)> = None; // (sensor_instance, seq)
    let mut last_accepted: Option<(u64, u64)> = None;
    let mut commands = Vec::new();
    if let Some(estimate) = last_estimate {
        // Published again unchanged, stamps included (see the module docs).
        estimates.send(estimate)?;
        log!(PROCESS, "published the estimate of cycle {} (compensation id {}) again after the restart",
            estimate.cycle, estimate.compensation_id);
        log!(PROCESS, "first sample published since start (pid {})", std::process::id());
        runtime::status::first_publication();
    }
    let mut first_published = last_estimate.is_some();
    // Raw samples received while waiting for a decision at a boundary from a paced sensor: taken out of the
    // subscriber's buffer (which the sensor would overflow, losing samples, while the supervisor is slow or
    // down) but used only after the decision. From an as-fast-as-possible sensor (`intended_ns` = `origin_ns`,
    // see `RawSample`) they stay in the buffer: the sensor waits for room, nothing is lost, and the other
    // consumers do not run further ahead of the estimator.
    let mut queued: VecDeque<RawSample> = VecDeque::new();
    #[allow(unused_assignments)] // every sample sets it before a boundary is reached
    let mut paced = false;
    'run: loop {
        // Accumulate until a cycle closes (one WaitSet per process: the waiter is rebuilt after each boundary).
        let mut waiter = bus.waiter(&[&raw, &modes])?.with_interval(Duration::from_secs(1))?;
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
            modes.drain(|c| {
                if c.seq > mode_seq_seen {
                    mode_seq_seen = c.seq;
                    mode_latency.record_since(c.decided_ns, monotonic_ns());
                    if c.decided_at_cycle == last_cycle {
                        save_or_warn(&saver, &mode_latency, &mode_latency_path);
                    }
                }
                commands.push(c)
            })?;
            for command in commands.drain(..) {
                take_command(&mut runner, &mut counters, &mut last_decided_cycle, fixed_mode, scenario, &command);
            }
            // Drain raw (the queued samples first), but stop at a cycle boundary: the next cycle's samples wait
            // for the decision.
            loop {
                let sample = match queued.pop_front() {
                    Some(sample) => sample,
                    None => match raw.try_recv()? {
                        Some(sample) => {
                            latency.record_since(sample.origin_ns, monotonic_ns());
                            sample
                        }
                        None => break,
                    },
                };
                counters.raw_received += 1;
                paced = sample.intended_ns != sample.origin_ns;
                track_gaps(&mut counters, &mut last_raw, &sample);
                if let Err((why, what)) = screen(&sample, last_accepted) {
                    let count = counters.rejected.entry(why).or_default();
                    *count += 1;
                    if *count <= 5 || *count % LOG_EVERY == 0 {
                        log!(PROCESS, "rejected sample ({why}, {count} so far): {what}");
                    }
                    continue;
                }
                last_accepted = Some((sample.sensor_instance, sample.seq));
                let (reports, rejections) = runner.on_epoch(&epoch(&sample));
                if rejections.is_empty() {
                    counters.epochs_accepted += 1;
                }
                for rejection in rejections {
                    let count = counters.rejected.entry(reason(&rejection)).or_default();
                    *count += 1;
                    if *count <= 5 || *count % LOG_EVERY == 0 {
                        log!(PROCESS, "rejected ({} so far of this kind): {rejection}", count);
                    }
                }
                if !reports.is_empty() {
                    // Write-ahead: the checkpoint holds the (last) estimate before it is published (module docs).
                    let published: Vec<Estimate> = reports
                        .iter()
                        .map(|report| Estimate { published_ns: monotonic_ns(), ..build_estimate(report, sample.origin_ns, &mut counters) })
                        .collect();
                    let last = published.last().map(protocol::payloads::to_hex);
                    save_checkpoint(&checkpoint_path, &EstimatorCheckpoint { runner: runner.state().clone(), last_estimate: last })?;
                    if sample.seq == run_last_seq {
                        // The run's last estimate: its hop's file is complete before a recorder can complete on it.
                        save_or_warn(&saver, &latency, &latency_path);
                    }
                    for estimate in published {
                        estimates.send(estimate)?;
                        counters.estimates_published += 1;
                    }
                    if !first_published {
                        first_published = true;
                        log!(PROCESS, "first sample published since start (pid {})", std::process::id());
                        runtime::status::first_publication();
                    }
                    saver.save(&latency_path, &latency);
                    saver.save(&mode_latency_path, &mode_latency);
                    counters.save(run_dir, &bus)?;
                }
                if let Some(report) = reports.last() {
                    if !supervisor_answers && last_decided_cycle.is_some_and(|c| c + 1 >= report.cycle) {
                        supervisor_answers = true;
                    }
                    if supervisor_answers {
                        break 'cycle report.cycle;
                    }
                }
            }
        };
        drop(waiter);
        // Lockstep at the boundary: wait for the decision on the cycle just closed before the next sample is
        // used. Meanwhile raw samples of a paced sensor are queued, and new subscribers of `estimate` (a
        // restarted supervisor) get the history.
        let inputs: Vec<&dyn protocol::Wakeable> = if paced { vec![&modes, &raw] } else { vec![&modes] };
        let mut mode_waiter = bus.waiter(&inputs)?.with_interval(Duration::from_millis(50))?;
        let deadline = std::time::Instant::now() + DECISION_WAIT;
        while last_decided_cycle.is_none_or(|c| c < closed_cycle) {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                supervisor_answers = false;
                log!(PROCESS, "no decision on cycle {closed_cycle} from the supervisor within {DECISION_WAIT:?}: going on without waiting until it answers again");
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
            modes.drain(|c| {
                if c.seq > mode_seq_seen {
                    mode_seq_seen = c.seq;
                    mode_latency.record_since(c.decided_ns, monotonic_ns());
                    if c.decided_at_cycle == last_cycle {
                        save_or_warn(&saver, &mode_latency, &mode_latency_path);
                    }
                }
                commands.push(c)
            })?;
            for command in commands.drain(..) {
                take_command(&mut runner, &mut counters, &mut last_decided_cycle, fixed_mode, scenario, &command);
            }
        }
    }
    // The queued saves first (same files), then the final ones.
    saver.finish();
    latency.save(&latency_path)?;
    mode_latency.save(&mode_latency_path)?;
    counters.save(run_dir, &bus)?;
    log!(PROCESS, "stopped at cycle {}: {}", runner.state().cycle, serde_json::to_string(&counters)?);
    Ok(())
}

/// Saves a histogram now (end of the run's part of a hop); a failure is logged (a measurement, not state).
fn save_or_warn(saver: &runtime::latency::HistogramSaver, histogram: &LatencyHistogram, path: &std::path::Path) {
    if let Err(error) = saver.save_now(path, histogram) {
        log!(PROCESS, "warning: {}: {error}", path.display());
    }
}

/// One mode command (or the supervisor's restatement of the current mode) from the `mode` service.
fn take_command(
    runner: &mut Runner,
    counters: &mut Counters,
    last_decided_cycle: &mut Option<u64>,
    fixed_mode: bool,
    scenario: &Scenario,
    command: &ModeCommand,
) {
    counters.mode_commands += 1;
    *last_decided_cycle = Some(command.decided_at_cycle);
    if fixed_mode {
        if command.active_mask != runner.active().mask() {
            counters.mode_commands_ignored_fixed_mode += 1;
            log!(PROCESS, "mode command {} ignored: the scenario pins the mode to {}", command.seq, scenario.run().mode.name());
        }
    } else {
        runner.request_mode(ModeRequest { seq: command.seq, active_mask: command.active_mask, forget_prior: command.forget_prior != 0 });
    }
}

fn track_gaps(counters: &mut Counters, last: &mut Option<(u64, u64)>, sample: &RawSample) {
    match *last {
        Some((instance, seq)) if instance == sample.sensor_instance => {
            if sample.seq > seq + 1 {
                counters.raw_gaps += sample.seq - seq - 1;
            }
        }
        _ => counters.sensor_instances += 1,
    }
    *last = Some((sample.sensor_instance, sample.seq));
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

/// The estimate of one closed cycle (`published_ns` is left to the caller).
fn build_estimate(report: &CycleReport, last_origin_ns: u64, counters: &mut Counters) -> Estimate {
    let mut e = Estimate::zeroed();
    e.cycle = report.cycle;
    e.mode = if report.full { MODE_FULL } else { MODE_REDUCED };
    e.active_mask = report.active.mask();
    e.t0_s = report.t0_s;
    e.t1_s = report.t1_s;
    e.compensation_origin_s = report.compensation.origin_s;
    e.compensation = report.compensation.values;
    e.compensation_covariance = flatten(&report.compensation_covariance);
    e.compensation_id = report.compensation_id;
    e.mode_command_seq = report.mode_command_seq;
    e.last_raw_seq = report.last_seq;
    e.last_raw_origin_ns = last_origin_ns;
    match &report.solution {
        Ok(s) => {
            e.rank = s.observability.rank as u8;
            e.n_measurements = s.n_measurements;
            e.delta = s.estimate;
            e.sigma = s.sigma();
            e.consider_sigma = std::array::from_fn(|i| report.test_covariance[i][i].max(0.0).sqrt());
            e.covariance = flatten(&s.covariance);
            e.residual_chi2 = s.residual_chi2;
            e.dof = s.dof;
            e.n_unobservable = s.observability.unobservable.len().min(2) as u8;
            for (k, combination) in s.observability.unobservable.iter().take(2).enumerate() {
                for (param, weight) in &combination.weights {
                    e.unobservable[k * PARAM_COUNT + param.index()] = *weight;
                }
            }
            log!(PROCESS, "cycle {} [{}, {}) s {}: rank {}, χ²/dof {:.3}, compensation id {}",
                report.cycle, report.t0_s, report.t1_s, if report.full { "full" } else { "reduced" },
                s.observability.rank, s.residual_chi2 / s.dof.max(1.0), report.compensation_id);
        }
        Err(error) => {
            counters.cycles_without_solution += 1;
            e.sigma = [f64::INFINITY; PARAM_COUNT];
            e.consider_sigma = [f64::INFINITY; PARAM_COUNT];
            log!(PROCESS, "cycle {} [{}, {}) s: no estimate, compensation unchanged: {error}", report.cycle, report.t0_s, report.t1_s);
        }
    }
    fill_meters(&mut e, report);
    if let Some((request, why)) = &report.refused {
        counters.mode_commands_refused += 1;
        log!(PROCESS, "mode command {} ({:?}) {why}", request.seq, ParamSet::from_mask(request.active_mask).names());
    }
    e
}

/// The meters' part of the estimate (`Estimate::meters`, `meters_in_use`, …), and a log line per meter event.
fn fill_meters(e: &mut Estimate, report: &CycleReport) {
    use estimator_meters::{MeterEvent, MeterReason, MeterStatus};
    use protocol::payloads as p;
    e.meters_in_use = report.meters_in_use;
    e.reformed_dropped_mask = report.reformed_dropped().mask();
    e.meters_degraded = u8::from(report.meters_degraded());
    for (slot, m) in e.meters.iter_mut().zip(&report.meters) {
        slot.state = match m.status {
            MeterStatus::Nominal => p::METER_STATE_NOMINAL,
            MeterStatus::Reweighted => p::METER_STATE_REWEIGHTED,
            MeterStatus::Excluded => p::METER_STATE_EXCLUDED,
        };
        (slot.event, slot.reason) = match m.event {
            None => (p::METER_EVENT_NONE, p::METER_REASON_NONE),
            Some((event, reason)) => (
                match event {
                    MeterEvent::Excluded => p::METER_EVENT_EXCLUDED,
                    MeterEvent::Reweighted => p::METER_EVENT_REWEIGHTED,
                    MeterEvent::Readmitted => p::METER_EVENT_READMITTED,
                },
                match reason {
                    MeterReason::Noise => p::METER_REASON_NOISE,
                    MeterReason::NoiseExcessive => p::METER_REASON_NOISE_EXCESSIVE,
                    MeterReason::Collapse => p::METER_REASON_COLLAPSE,
                    MeterReason::Dead => p::METER_REASON_DEAD,
                    MeterReason::Gated => p::METER_REASON_GATED,
                    MeterReason::Passed => p::METER_REASON_PASSED,
                },
            ),
        };
        slot.passing_cycles = m.passing_cycles.min(255) as u8;
        slot.sigma_nominal_si = m.sigma_nominal;
        slot.sigma_used_si = m.sigma_used;
        slot.sigma_estimated_si = m.sigma_estimated;
        slot.rows_used = m.rows_used;
        slot.samples_gated = m.samples_gated;
        slot.samples_seen = m.samples_seen;
        slot.nu = m.nu;
        slot.expected_chi2 = m.dof;
        slot.llr_noise = m.llr_noise;
        slot.llr_collapse = m.llr_collapse;
        slot.threshold_low = m.ln_lower;
        slot.threshold_high = m.ln_upper;
        slot.last_reading_t_s = m.last_reading_t_s.unwrap_or(f64::NAN);
        if let Some((event, reason)) = m.event {
            log!(PROCESS, "cycle {}: {} meter {event:?} ({reason:?}): statistic {:.4}, σ nominal {:.4e}, σ estimated {:.4e}, σ used {:.4e}, ν {:.4} (k {:.1}), gated {} of {}",
                report.cycle, m.kind, m.statistic, m.sigma_nominal, m.sigma_estimated, m.sigma_used, m.nu, m.dof, m.samples_gated, m.samples_seen);
        }
    }
    if !report.reformed_dropped().is_empty() || report.meters_degraded() {
        log!(PROCESS, "cycle {}: meters in use {:?}: estimated {:?} of {:?}{}", report.cycle,
            crate::runner::meter_names(report.meters_in_use), report.active.names(), report.requested.names(),
            if report.meters_degraded() { " (nothing observable: compensation kept, degraded)" } else { "" });
    }
}

fn flatten(m: &[[f64; PARAM_COUNT]; PARAM_COUNT]) -> [f64; PARAM_COUNT * PARAM_COUNT] {
    std::array::from_fn(|k| m[k / PARAM_COUNT][k % PARAM_COUNT])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u64, t_s: f64) -> RawSample {
        let mut s = RawSample::zeroed();
        (s.seq, s.t_s, s.sensor_instance, s.meters_present) = (seq, t_s, 7, protocol::payloads::METERS_ALL);
        (s.sigma_velocity_mps, s.sigma_angle_rad, s.sigma_position_m) = (0.05, 2.4e-5, 30.0);
        s
    }

    /// Each kind of bad sample is rejected whole under its reason; a good one after the last passes.
    #[test]
    fn screening_rejects_whole_samples_by_reason() {
        let last = Some((7, 10));
        assert_eq!(screen(&sample(11, 11.0), last), Ok(()));
        let reason = |s: RawSample| screen(&s, last).unwrap_err().0;
        assert_eq!(reason(RawSample { t_s: f64::NAN, ..sample(11, 11.0) }), "non_finite_time");
        assert_eq!(reason(RawSample { ins_position_m: f64::INFINITY, ..sample(11, 11.0) }), "non_finite_value");
        assert_eq!(reason(RawSample { meter_angle_rad: f64::NAN, ..sample(11, 11.0) }), "non_finite_value");
        assert_eq!(reason(RawSample { sigma_velocity_mps: f64::INFINITY, ..sample(11, 11.0) }), "non_finite_sigma");
        assert_eq!(reason(RawSample { sigma_position_m: 0.0, ..sample(11, 11.0) }), "non_positive_sigma");
        assert_eq!(reason(sample(10, 10.5)), "out_of_order_or_duplicate");
        assert_eq!(reason(sample(3, 3.0)), "out_of_order_or_duplicate");
        // A meter marked absent is not judged; another sensor instance may start its seq anew.
        assert_eq!(screen(&RawSample { meters_present: 0b011, sigma_position_m: f64::NAN, ..sample(11, 11.0) }, last), Ok(()));
        assert_eq!(screen(&RawSample { sensor_instance: 8, ..sample(0, 12.0) }, last), Ok(()));
    }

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
        let checkpoint = EstimatorCheckpoint { runner: state.clone(), last_estimate: Some(protocol::payloads::to_hex(&e)) };
        let text = serde_json::to_string_pretty(&checkpoint).unwrap();
        assert!(text.contains("\n  \"cycle\": 0,"), "launch.sh reads the top-level cycle: {text}");
        let back: EstimatorCheckpoint = serde_json::from_str(&text).unwrap();
        assert_eq!(back.runner, state);
        let restored = protocol::payloads::from_hex::<Estimate>(back.last_estimate.as_deref().unwrap()).unwrap();
        assert_eq!(restored.compensation.map(f64::to_bits), e.compensation.map(f64::to_bits));
        assert_eq!((restored.cycle, restored.compensation_id, restored.sigma[3]), (4, 6, f64::INFINITY));
        assert!(protocol::payloads::from_hex::<Estimate>("00ff").is_err());
    }
}
