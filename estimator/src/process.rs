//! `estimator run`: the estimator process. Subscribes `raw` and `mode`, runs the [`Runner`], publishes one
//! `estimate` per cycle, checkpoints at every cycle end (`architecture.md`, "Processes and what each owns").
//!
//! Counters of everything it did not use are in DIR/stats/estimator.json (rewritten at every cycle) and in
//! its log: samples rejected (by reason), gaps in the raw sequence (samples it never saw), mode commands
//! ignored or refused.

use crate::runner::{CycleReport, Epoch, EpochRejection, ModeRequest, Runner, RunnerConfig, RunnerState};
use model::{PARAM_COUNT, ParamSet};
use protocol::payloads::{Estimate, MODE_FULL, MODE_REDUCED, ModeCommand, RawSample};
use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, monotonic_ns, services};
use runtime::{LatencyHistogram, RunDir, load_checkpoint, log, save_checkpoint};
use scenario::{RunMode, Scenario};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Duration;

const PROCESS: &str = "estimator";

/// Log the first few rejections of each reason in full, then every this many.
const LOG_EVERY: u64 = 1000;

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
    let mut runner = match load_checkpoint::<RunnerState>(&checkpoint_path)? {
        Some(state) => {
            log!(PROCESS, "restored from {}: cycle {}, mode {:?}, compensation id {}",
                checkpoint_path.display(), state.cycle, ParamSet::from_mask(state.active_mask).names(), state.compensation_id);
            Runner::restore(config, state)
        }
        None => Runner::new(config),
    };
    let fixed_mode = scenario.run().mode != RunMode::Auto;
    let latency_path = run_dir.latency("raw_to_estimator");
    let mut latency = LatencyHistogram::load(&latency_path)?.unwrap_or_default();
    // Supervisor decision (ModeCommand::decided_ns) → received here.
    let mode_latency_path = run_dir.latency("mode_to_estimator");
    let mut mode_latency = LatencyHistogram::load(&mode_latency_path)?.unwrap_or_default();

    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.subscriber(services::RAW)?;
    let modes = bus.subscriber(services::MODE)?;
    let estimates = bus.publisher(services::ESTIMATE, Backpressure::Block)?;
    let mut supervisor_answers = true;
    let mut last_decided_cycle: Option<u64> = None;
    let mut counters = Counters::default();
    let mut last_raw: Option<(u64, u64)> = None; // (sensor_instance, seq)
    let mut commands = Vec::new();
    'run: loop {
        // Accumulate until a cycle closes (one WaitSet per process: the waiter is rebuilt after each boundary).
        let mut waiter = bus.waiter(&[&raw, &modes])?.with_interval(Duration::from_secs(1))?;
        let closed_cycle = 'cycle: loop {
            match waiter.wait()? {
                WaitOutcome::Stop => break 'run,
                WaitOutcome::Tick => estimates.update_connections()?,
                WaitOutcome::Ready | WaitOutcome::Timeout => {}
            }
            modes.drain(|c| {
                mode_latency.record_since(c.decided_ns, monotonic_ns());
                commands.push(c)
            })?;
            for command in commands.drain(..) {
                take_command(&mut runner, &mut counters, &mut last_decided_cycle, fixed_mode, scenario, &command);
            }
            // Drain raw, but stop at a cycle boundary: the next cycle's samples wait for the decision.
            while let Some(sample) = raw.try_recv()? {
                latency.record_since(sample.origin_ns, monotonic_ns());
                counters.raw_received += 1;
                track_gaps(&mut counters, &mut last_raw, &sample);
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
                for report in &reports {
                    publish(&estimates, report, sample.origin_ns, &mut counters)?;
                    save_checkpoint(&checkpoint_path, runner.state())?;
                    latency.save(&latency_path)?;
                    mode_latency.save(&mode_latency_path)?;
                    save_checkpoint(&run_dir.stats(PROCESS), &counters)?;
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
        // Lockstep at the boundary: wait for the decision on the cycle just closed before the next sample.
        let mut mode_waiter = bus.waiter(&[&modes])?;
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
            modes.drain(|c| {
                mode_latency.record_since(c.decided_ns, monotonic_ns());
                commands.push(c)
            })?;
            for command in commands.drain(..) {
                take_command(&mut runner, &mut counters, &mut last_decided_cycle, fixed_mode, scenario, &command);
            }
        }
    }
    latency.save(&latency_path)?;
    mode_latency.save(&mode_latency_path)?;
    save_checkpoint(&run_dir.stats(PROCESS), &counters)?;
    log!(PROCESS, "stopped at cycle {}: {}", runner.state().cycle, serde_json::to_string(&counters)?);
    Ok(())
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

fn publish(
    sender: &protocol::Sender<Estimate>,
    report: &CycleReport,
    last_origin_ns: u64,
    counters: &mut Counters,
) -> anyhow::Result<()> {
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
    if let Some((request, why)) = &report.refused {
        counters.mode_commands_refused += 1;
        log!(PROCESS, "mode command {} ({:?}) {why}", request.seq, ParamSet::from_mask(request.active_mask).names());
    }
    e.published_ns = monotonic_ns();
    sender.send(e)?;
    counters.estimates_published += 1;
    Ok(())
}

fn flatten(m: &[[f64; PARAM_COUNT]; PARAM_COUNT]) -> [f64; PARAM_COUNT * PARAM_COUNT] {
    std::array::from_fn(|k| m[k / PARAM_COUNT][k % PARAM_COUNT])
}
