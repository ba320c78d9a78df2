//! `supervisor run`: the sequential-test supervisor of the pipeline.
//!
//! For every `estimate` it feeds the [`Policy`] with the monitored parameters' estimates and σ (in reduced mode
//! the consider σ, which includes the dropped parameters' uncertainty) and answers with a `mode` command: the
//! commanded mode, restated when nothing changes (`reason_code` 0), so the estimator, which waits for the
//! answer at each cycle boundary, knows the decision on cycle j before cycle j + 1 starts. It writes the decision log (DIR/records/decisions.jsonl, one JSON object per cycle, and
//! DIR/records/sprt.csv, one row per cycle and monitored parameter) and checkpoints the policy (its test sums)
//! at every cycle in DIR/checkpoints/supervisor.json. A restarted supervisor continues its sums; the estimate
//! that the service's history replays to it is recognized as already seen.
//!
//! Restart: the checkpoint (policy, last command) is written *before* the command is published, and a
//! restarted supervisor first publishes its last command again, unchanged, so a kill between the two cannot
//! lose the answer the estimator waits for, and the new publisher's history holds the current command for a
//! late joiner (the estimator ignores a command `seq` it has already taken). Its first publication after a
//! start is logged (`first sample published since start (pid N)`). It updates its publisher's connections
//! every [`CONNECTION_CHECK`], so a restarted estimator gets the command history that soon.
//!
//! When the scenario pins the mode (`[run] mode = "full"` or `"reduced"`), it still runs and logs the tests but
//! only restates the pinned mode.

use crate::policy::{CycleResult, DecisionRecord, Mode, ParamEstimate, Policy, PolicyError};
use model::{Param, ParamSet};
use protocol::payloads::{Estimate, ModeCommand, NO_MONITORED_PARAM};
use protocol::{Backpressure, Bus, BusConfig, ProcessName, Sender, WaitOutcome, monotonic_ns, services};
use records::{DecisionLine, Hop, SprtRow, TableWriter};
use runtime::latency::{HistogramSaver, ImmediateSaves};
use runtime::{
    HopLatency, ProcessFigures, Publishing, RunDir, StatsFile, last_payload, load_checkpoint, log, republish_last,
    save_checkpoint,
};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

const PROCESS: &str = ProcessName::Supervisor.as_str();

/// `ModeCommand::reason_code`: the current mode restated (no switch).
pub const REASON_RESTATED: u32 = 0;
/// `ModeCommand::reason_code`: reduced → full, a monitored test accepted a systematic error.
pub const REASON_SYSTEMATIC_ERROR: u32 = 1;
/// `ModeCommand::reason_code`: full → reduced, the dropped disturbances are compensated.
pub const REASON_COMPENSATED: u32 = 2;

/// How often the supervisor looks for new subscribers of `mode` (to deliver the history to them).
pub const CONNECTION_CHECK: Duration = Duration::from_millis(100);

/// DIR/stats/supervisor.json: what it received and answered (rewritten after every answer and at the end).
#[derive(Debug, Default, Serialize)]
struct Stats {
    estimates_received: u64,
    /// Estimates of a cycle already answered (a restarted estimator's or the history's replay).
    estimates_stale: u64,
    commands_published: u64,
    #[serde(flatten)]
    figures: ProcessFigures,
}

impl StatsFile for Stats {
    fn figures_mut(&mut self) -> &mut ProcessFigures {
        &mut self.figures
    }
}

/// What survives a restart.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SupervisorCheckpoint {
    policy: Policy,
    last_command_seq: u64,
    /// The last `ModeCommand` payload's bytes in hex (`#[repr(C)]` without implicit padding; hex keeps its
    /// NaN fields exact), published again by a restarted supervisor.
    #[serde(default)]
    last_command: Option<String>,
}

/// Runs until a stop is requested: restores the checkpoint, publishes its last command again, then answers
/// every estimate (module docs).
pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    run_dir.create()?;
    let mut supervisor = Supervisor::start(scenario, run_dir)?;
    let bus = Bus::open(bus_config, PROCESS)?;
    let estimates = bus.subscriber(services::ESTIMATE)?;
    let modes = bus.publisher(services::MODE, Backpressure::Block)?;
    let last =
        last_payload::<ModeCommand>(supervisor.state.last_command.as_deref(), &supervisor.checkpoint, "last_command")?;
    republish_last(&modes, last, &mut supervisor.publishing, |command| {
        format!("command {} (decided at cycle {})", command.seq, command.decided_at_cycle)
    })?;
    let mut waiter = bus.waiter(&[&estimates])?.with_interval(CONNECTION_CHECK)?;
    let mut pending = Vec::new();
    while waiter.wait()? != WaitOutcome::Stop {
        modes.update_connections()?;
        estimates.drain(|e| pending.push((e, monotonic_ns())))?;
        supervisor.stats.estimates_received += pending.len() as u64;
        for (estimate, received_ns) in pending.drain(..) {
            supervisor.answer(&estimate, received_ns, &modes, &bus)?;
        }
    }
    supervisor.stop(&bus)
}

/// The supervisor process's state between estimates.
struct Supervisor<'a> {
    state: SupervisorCheckpoint,
    checkpoint: PathBuf,
    log: DecisionLog,
    /// The scenario pins the mode: the tests run, the pinned mode is restated.
    pinned: bool,
    /// The scenario's initial mode (the pinned one when pinned).
    initial: Mode,
    /// The run's last cycle: the hop's file is saved at once before its answer goes out.
    last_cycle: u64,
    /// Estimate published → received here: `DIR/latency/estimate_to_supervisor.hdr`.
    latency: HopLatency,
    /// Saves after every answer off this thread (≈ 0.5 ms, which would delay the estimator waiting for the
    /// answer when both share a CPU); the last one is written synchronously.
    saver: HistogramSaver,
    saves: ImmediateSaves,
    publishing: Publishing,
    stats: Stats,
    scenario: &'a Scenario,
    run_dir: &'a RunDir,
}

impl<'a> Supervisor<'a> {
    /// From the checkpoint, if there is one, else a new policy from the scenario's `[sprt]`.
    fn start(scenario: &'a Scenario, run_dir: &'a RunDir) -> anyhow::Result<Supervisor<'a>> {
        let initial = scenario.run().mode.initial();
        let checkpoint = run_dir.checkpoint(PROCESS);
        let state = match load_checkpoint::<SupervisorCheckpoint>(&checkpoint)? {
            Some(state) => {
                log!(
                    PROCESS,
                    "restored from {}: mode {}, last command {}",
                    checkpoint.display(),
                    state.policy.mode(),
                    state.last_command_seq
                );
                state
            }
            None => SupervisorCheckpoint {
                policy: Policy::new(scenario.sprt().clone(), ParamSet::REDUCED_DEFAULT, initial)?,
                last_command_seq: 0,
                last_command: None,
            },
        };
        let log = DecisionLog::open(run_dir)?;
        let latency = HopLatency::load(run_dir.latency(Hop::EstimateToSupervisor.stem()))?;
        let saver = HistogramSaver::start(PROCESS);
        Ok(Supervisor {
            state,
            checkpoint,
            log,
            pinned: scenario.run().mode.fixed().is_some(),
            initial,
            last_cycle: scenario.cycle_count() - 1,
            latency,
            saves: saver.immediate(),
            saver,
            publishing: Publishing::new(PROCESS),
            stats: Stats::default(),
            scenario,
            run_dir,
        })
    }

    /// The answer to one estimate (every cycle gets one: the estimator waits for it at the boundary), logged,
    /// checkpointed and published; a stale estimate (already answered) is counted and ignored.
    fn answer(
        &mut self,
        estimate: &Estimate,
        received_ns: u64,
        modes: &Sender<ModeCommand>,
        bus: &Bus,
    ) -> anyhow::Result<()> {
        // The tests as this cycle's estimates leave them, before a decision restarts them (for sprt.csv).
        let statistics = updated_statistics(&self.state.policy, &cycle_result(estimate));
        let record = match self.state.policy.step_reformed(&cycle_result(estimate), not_estimable(estimate)) {
            Ok(record) => record,
            Err(PolicyError::Stale { cycle, last }) => {
                self.stats.estimates_stale += 1;
                log!(PROCESS, "estimate of cycle {cycle} already seen (last {last}): ignored");
                return Ok(());
            }
            Err(error) => return self.restate(estimate, &error, modes),
        };
        self.latency.record_since(estimate.published_ns, received_ns);
        self.log.write(&statistics, &record, estimate)?;
        let switch = record.decision.is_switch();
        self.log_switch(&record, switch);
        let commanded = if self.pinned { self.initial } else { record.command };
        self.state.last_command_seq += 1;
        let command = build_command(self.state.last_command_seq, &record, commanded, switch && !self.pinned);
        self.commit(command)?;
        if estimate.cycle == self.last_cycle {
            // The run's last answer: the hop's file is complete before the command goes out.
            self.latency.save_now(&self.saves, PROCESS);
        }
        modes.send(command)?;
        self.stats.commands_published += 1;
        self.publishing.published();
        self.latency.queue(&self.saver);
        self.stats.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        Ok(())
    }

    /// Still an answer when the estimate gave nothing to decide on (the estimator waits for one): the commanded
    /// mode, restated.
    fn restate(&mut self, estimate: &Estimate, error: &PolicyError, modes: &Sender<ModeCommand>) -> anyhow::Result<()> {
        let commanded = if self.pinned { self.initial } else { self.state.policy.command() };
        log!(PROCESS, "cycle {}: no decision: {error}; {commanded} mode restated", estimate.cycle);
        self.state.last_command_seq += 1;
        let command = restatement(self.state.last_command_seq, estimate.cycle, commanded);
        self.commit(command)?;
        modes.send(command)?;
        self.stats.commands_published += 1;
        Ok(())
    }

    /// Write-ahead (module docs): the checkpoint holds `command` before it is published.
    fn commit(&mut self, command: ModeCommand) -> anyhow::Result<()> {
        self.state.last_command = Some(protocol::payloads::to_hex(&command));
        save_checkpoint(&self.checkpoint, &self.state)?;
        Ok(())
    }

    /// A switch is logged (or, when the scenario pins the mode, that it is not made).
    fn log_switch(&self, record: &DecisionRecord, switch: bool) {
        if switch && self.pinned {
            log!(
                PROCESS,
                "cycle {}: the test says {:?}, but the scenario pins the mode to {}: no switch ({})",
                record.cycle,
                record.decision,
                self.scenario.run().mode.name(),
                record.reason
            );
        } else if switch {
            log!(
                PROCESS,
                "cycle {}: {:?} (command {}): {}",
                record.cycle,
                record.decision,
                self.state.last_command_seq + 1,
                record.reason
            );
        }
    }

    /// After the loop: the histogram and the stats file.
    fn stop(mut self, bus: &Bus) -> anyhow::Result<()> {
        self.saver.finish_hops(&[&self.latency])?;
        self.stats.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        log!(PROCESS, "stopped in {} mode after command {}", self.state.policy.mode(), self.state.last_command_seq);
        Ok(())
    }
}

/// The decision log: `DIR/records/decisions.jsonl` (one JSON object per cycle) and `DIR/records/sprt.csv` (one
/// row per cycle and monitored parameter), appended to across restarts.
struct DecisionLog {
    decisions: std::fs::File,
    sprt: TableWriter<SprtRow>,
}

impl DecisionLog {
    fn open(run_dir: &RunDir) -> anyhow::Result<DecisionLog> {
        let decisions = append(&run_dir.record(records::DECISIONS_JSONL))?;
        let sprt = TableWriter::append(&run_dir.file("records"))?;
        Ok(DecisionLog { decisions, sprt })
    }

    fn write(
        &mut self,
        statistics: &[(Param, f64, f64, f64)],
        record: &DecisionRecord,
        estimate: &Estimate,
    ) -> anyhow::Result<()> {
        write_decision(&mut self.decisions, record, estimate)?;
        for row in sprt_rows(statistics, record, estimate) {
            self.sprt.write(&row)?;
        }
        self.sprt.flush()?;
        Ok(())
    }
}

fn append(path: &std::path::Path) -> anyhow::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The parameters the estimator could not estimate with the meters in use (re-formed around fewer meters, or
/// nothing observable at all): the supervisor does not monitor them in that cycle.
fn not_estimable(e: &Estimate) -> ParamSet {
    if e.meters_degraded != 0 { ParamSet::FULL } else { ParamSet::from_mask(e.reformed_dropped_mask) }
}

/// The policy's input from one estimate: the active parameters with the σ the supervisor must use.
fn cycle_result(e: &Estimate) -> CycleResult {
    // The estimator writes only the two wire values; any other byte is taken as reduced, as always.
    let mode = Mode::from_wire(e.mode).unwrap_or(Mode::Reduced);
    let estimates = Param::ALL
        .into_iter()
        .filter(|p| e.is_active(p.index()))
        .map(|param| {
            let i = param.index();
            ParamEstimate {
                param,
                estimate: e.delta[i],
                sigma: if mode == Mode::Full { e.sigma[i] } else { e.consider_sigma[i] },
            }
        })
        .collect();
    CycleResult { cycle: e.cycle, mode, estimates }
}

/// The answer to one cycle: the commanded mode (a restatement when nothing changes), with the test that decided.
fn build_command(seq: u64, record: &DecisionRecord, commanded: Mode, switch: bool) -> ModeCommand {
    let mut command = ModeCommand::zeroed();
    command.seq = seq;
    let full = commanded == Mode::Full;
    command.mode = commanded.wire();
    command.active_mask = if full { ParamSet::FULL.mask() } else { ParamSet::REDUCED_DEFAULT.mask() };
    command.forget_prior = u8::from(record.forget_carried_prior);
    command.decided_at_cycle = record.cycle;
    command.monitored_param = record.parameter.map_or(NO_MONITORED_PARAM, |p| p.index() as i32);
    command.reason_code = match (switch, full) {
        (false, _) => REASON_RESTATED,
        (true, true) => REASON_SYSTEMATIC_ERROR,
        (true, false) => REASON_COMPENSATED,
    };
    command.statistic = record.statistic.unwrap_or(f64::NAN);
    command.threshold_low = record.lower_threshold.unwrap_or(f64::NAN);
    command.threshold_high = record.upper_threshold.unwrap_or(f64::NAN);
    command.decided_ns = monotonic_ns();
    command
}

/// A restatement of `commanded` as the answer to cycle `cycle`, when the estimate gave nothing to test.
fn restatement(seq: u64, cycle: u64, commanded: Mode) -> ModeCommand {
    let mut command = ModeCommand::zeroed();
    command.seq = seq;
    let full = commanded == Mode::Full;
    command.mode = commanded.wire();
    command.active_mask = if full { ParamSet::FULL.mask() } else { ParamSet::REDUCED_DEFAULT.mask() };
    command.decided_at_cycle = cycle;
    command.monitored_param = NO_MONITORED_PARAM;
    command.reason_code = REASON_RESTATED;
    command.statistic = f64::NAN;
    command.threshold_low = f64::NAN;
    command.threshold_high = f64::NAN;
    command.decided_ns = monotonic_ns();
    command
}

/// Each monitored test's statistic (Λ of its leading side) and thresholds after this cycle's estimate, computed
/// on copies so that a decision's restart does not hide the value that caused it.
fn updated_statistics(policy: &Policy, result: &CycleResult) -> Vec<(Param, f64, f64, f64)> {
    if result.mode != Mode::Reduced {
        return Vec::new();
    }
    policy
        .tests()
        .iter()
        .filter_map(|test| {
            let e = result.estimates.iter().find(|e| e.param == test.param)?;
            let mut sprt = test.sprt.clone();
            sprt.update(e.estimate, e.sigma).ok()?;
            let th = sprt.thresholds();
            Some((test.param, sprt.leading_side().llr, th.ln_lower, th.ln_upper))
        })
        .collect()
}

/// One line of `decisions.jsonl`: the record, then the cycle's end and the modes ([`DecisionLine`]).
fn write_decision(decisions: &mut impl Write, record: &DecisionRecord, estimate: &Estimate) -> anyhow::Result<()> {
    let line = serde_json::to_string(&DecisionLine::new(record.clone(), estimate.t1_s))?;
    writeln!(decisions, "{line}")?;
    decisions.flush()?;
    Ok(())
}

/// The cycle's rows of `sprt.csv`: in reduced mode each monitored test's statistic and thresholds; in full mode
/// the check that decided, if any.
fn sprt_rows(statistics: &[(Param, f64, f64, f64)], record: &DecisionRecord, estimate: &Estimate) -> Vec<SprtRow> {
    let row = |param, statistic, threshold_low, threshold_high| SprtRow {
        cycle: record.cycle,
        t1_s: estimate.t1_s,
        param,
        statistic,
        threshold_low,
        threshold_high,
        decision: record.decision,
    };
    if record.mode_used == Mode::Reduced {
        statistics.iter().map(|&(param, llr, low, high)| row(param, llr, low, high)).collect()
    } else if let (Some(p), Some(s), Some(lo), Some(hi)) =
        (record.parameter, record.statistic, record.lower_threshold, record.upper_threshold)
    {
        vec![row(p, s, lo, hi)]
    } else {
        Vec::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The last command survives the checkpoint bit for bit, its NaN statistic included.
    #[test]
    fn command_round_trips_through_hex() {
        let c = restatement(12, 7, Mode::Reduced);
        let back = protocol::payloads::from_hex::<ModeCommand>(&protocol::payloads::to_hex(&c)).unwrap();
        assert_eq!(
            (back.seq, back.decided_at_cycle, back.mode, back.reason_code),
            (12, 7, Mode::Reduced.wire(), REASON_RESTATED)
        );
        assert!(back.statistic.is_nan() && back.decided_ns == c.decided_ns);
        assert!(protocol::payloads::from_hex::<ModeCommand>("zz").is_err());
    }
}
