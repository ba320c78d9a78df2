//! `compensator run`: for every raw sample one nav sample, computed with the newest compensation.
//!
//! The newest estimate is taken first at every wake-up, then every pending raw sample is compensated, with the
//! compensation of the latest cycle that ended at or before its time ([`Compensations`]). In an
//! as-fast-as-possible run (speed 0) a sample of cycle j + 1 waits for the estimate of cycle j
//! ([`estimate_due`]), as it would in real time: the nav solution depends on simulated time only.
//! Counters: DIR/stats/compensator.json (rewritten every second and at the end).
//!
//! Latency: nothing slow runs on this thread while samples flow. The upstream liveness is listed by a
//! watcher thread and the histograms are saved by a saver thread, both at nice 19
//! ([`runtime::sched`]).
//!
//! # Faults
//! - Restart: a (re)started compensator gets the latest estimate from the service's history. When an estimate
//!   was published in this run before (the estimator's status file says so, [`EstimatorStatus`]) and the estimator is running, it
//!   waits up to [`HISTORY_WAIT`] for it before compensating the first sample (raw samples wait in the
//!   subscriber's buffer meanwhile), so it does not publish uncompensated nav for want of waiting a moment.
//! - Estimator or supervisor down or stalled (its heartbeat older than its timeout; [`upstream`](crate::upstream)):
//!   nav goes on with the last compensation, every sample flagged degraded; so does a compensation two cycles
//!   old.
//! - Bad input: a raw sample with a non-finite time or INS indication, or one not after the last accepted
//!   sample (its `seq` within the same sensor instance, or its time), is rejected: no nav sample, a counter per
//!   reason, and a log line for the first few of each reason. (The compensator judges what it uses; the
//!   meter readings are the estimator's business.) The samples a restarted sensor-sim publishes again are
//!   rejected this way as duplicates.
//! - The run's last raw samples lost (a full buffer in a paced run): once raw is drained and the source
//!   says it has sent the run to its end (looked at on the interval ticks), they are counted in `raw_gaps`
//!   and logged, and the raw hop's file is saved as the last sample would have had it saved.
//! - Its first nav sample after a start is logged (`first sample published since start (pid N)`).

use crate::compensate::{ActiveCompensation, Compensations, compensate};
use crate::upstream::{Liveness, Upstream};
use protocol::payloads::{Estimate, RawSample};
use protocol::screen::Rejection;
use protocol::{Backpressure, Bus, BusConfig, ProcessName, Receiver, WaitOutcome, monotonic_ns, services};
use records::Hop;
use runtime::latency::{HistogramSaver, ImmediateSaves};
use runtime::{
    EstimatorStatus, HopLatency, ProcessFigures, Publishing, Rejections, RunDir, SensorStatus, SeqTracker, SourceEnd,
    StatsFile, Waited, log, wait_until,
};
use scenario::Scenario;
use serde::Serialize;
use std::time::{Duration, Instant};

const PROCESS: &str = ProcessName::Compensator.as_str();

/// How long a restarted compensator waits for the latest estimate from the history (see the module docs).
pub const HISTORY_WAIT: Duration = Duration::from_secs(1);

#[derive(Debug, Default, Serialize)]
struct Counters {
    raw_received: u64,
    nav_published: u64,
    nav_degraded: u64,
    /// Of `nav_degraded`: published while the estimator or the supervisor was down.
    nav_degraded_upstream_down: u64,
    /// Of `nav_degraded_upstream_down`: while one of them was stalled (live, heartbeat older than its timeout).
    nav_degraded_upstream_stalled: u64,
    estimates_received: u64,
    /// Estimates older than the one in use (never applied).
    estimates_out_of_order: u64,
    raw_gaps: u64,
    /// Raw samples without a nav sample, by reason: non_finite_time, non_finite_ins, out_of_order_or_duplicate.
    rejected: Rejections,
    #[serde(flatten)]
    figures: ProcessFigures,
}

impl StatsFile for Counters {
    fn figures_mut(&mut self) -> &mut ProcessFigures {
        &mut self.figures
    }
}

/// The estimate hop's histogram and where its file goes: saved synchronously once the run's last estimate
/// is in, so the file counts every estimate of a complete run while the processes still run.
struct EstimateHop {
    latency: HopLatency,
    last_cycle: u64,
    started_ns: u64,
    saves: ImmediateSaves,
}

/// The last accepted raw sample: sensor instance, seq, time.
type Last = Option<(u64, u64, f64)>;

/// Why a raw sample gets no nav sample: a non-finite time or INS indication, or not after the last accepted
/// sample (by seq within its sensor instance, by time across instances).
fn screen(raw: &RawSample, last: Last) -> Result<(), Rejection> {
    raw.screen(last.map(|(instance, seq, _)| (instance, seq)), RawSample::screen_ins)?;
    last.map_or(Ok(()), |(_, _, last_t_s)| raw.screen_time_after(last_t_s))
}

/// Takes one estimate: the newest compensation replaces the one in use; an older one is counted and ignored.
fn take_estimate(
    e: protocol::payloads::Estimate,
    counters: &mut Counters,
    compensations: &mut Compensations,
    hop: &mut EstimateHop,
) {
    counters.estimates_received += 1;
    let active = compensations.newest().copied();
    if active.is_some_and(|a| e.compensation_id < a.id) {
        counters.estimates_out_of_order += 1;
        return;
    }
    if active.is_none_or(|a| a.id != e.compensation_id) {
        // One published before this process started comes from the history: no latency sample.
        if e.published_ns >= hop.started_ns {
            hop.latency.record_since(e.published_ns, monotonic_ns());
        }
        if e.cycle == hop.last_cycle {
            hop.latency.save_now(&hop.saves, PROCESS);
        }
        log!(
            PROCESS,
            "applying compensation id {} from cycle {} (origin {} s)",
            e.compensation_id,
            e.cycle,
            e.compensation_origin_s
        );
    }
    compensations.receive(ActiveCompensation::from_estimate(&e), e.published_ns < hop.started_ns);
}

/// In an as-fast-as-possible run, the cycle boundary a sample must wait for: the estimate of the cycle that
/// ended at or before the sample's time (boundary = ⌊t / cycle_s⌋·cycle_s) exists in simulated time before the
/// sample does, so the compensator waits for it instead of racing the estimator (which may be a subscriber
/// buffer behind): the nav solution then depends on the simulated time only, not on the processes' timing.
/// `None` when the compensation in use is already that recent, or for the first cycle (nothing to wait for).
fn estimate_due(sample: &RawSample, active: Option<&ActiveCompensation>, cycle_s: f64) -> Option<f64> {
    let boundary = (sample.t_s / cycle_s).floor() * cycle_s;
    let have = active.map_or(0.0, |a| a.cycle_end_s);
    (boundary > 0.0 && have < boundary - 1e-9 * cycle_s).then_some(boundary)
}

/// How long an as-fast compensator waits for a due estimate before going on without it (then until an
/// estimate arrives again it does not wait).
pub const ESTIMATE_WAIT: Duration = Duration::from_secs(2);

/// What compensating one raw sample needs across samples.
struct Handler {
    last: Last,
    sequence: SeqTracker,
    error: Option<protocol::BusError>,
    /// `seq` of the run's last sample: before its nav sample goes out the raw hop's histogram is saved
    /// synchronously, so a recorder that completes on that nav sample finds it complete.
    run_last_seq: u64,
    /// The run's last sample was handled, or found never to arrive ([`Handler::missing_tail`]).
    tail_done: bool,
    saves: ImmediateSaves,
    publishing: Publishing,
}

impl Handler {
    /// Screens, compensates and publishes one raw sample.
    fn take(
        &mut self,
        sample: &RawSample,
        active: Option<&ActiveCompensation>,
        liveness: Liveness,
        nav: &protocol::Sender<protocol::payloads::NavSample>,
        counters: &mut Counters,
        raw_latency: &mut HopLatency,
    ) {
        let received_ns = monotonic_ns();
        counters.raw_received += 1;
        counters.raw_gaps += self.sequence.next(sample.sensor_instance, sample.seq).missed;
        if let Err(rejection) = screen(sample, self.last) {
            counters.rejected.reject_sample(PROCESS, rejection.reason().as_str(), rejection);
            return;
        }
        self.last = Some((sample.sensor_instance, sample.seq, sample.t_s));
        raw_latency.record_since(sample.origin_ns, received_ns);
        let mut out = compensate(sample, active);
        out.received_ns = received_ns;
        if !liveness.all_up() {
            counters.nav_degraded_upstream_down += 1;
            counters.nav_degraded_upstream_stalled += u64::from(liveness.any_stalled());
            out.degraded = 1;
        }
        counters.nav_degraded += u64::from(out.degraded);
        if sample.seq == self.run_last_seq {
            raw_latency.save_now(&self.saves, PROCESS);
            self.tail_done = true;
        }
        out.published_ns = monotonic_ns();
        match nav.send(out) {
            Ok(_) => {
                counters.nav_published += 1;
                self.publishing.published();
            }
            Err(e) => self.error = Some(e),
        }
    }
}

impl Handler {
    /// raw is drained and the source has sent the run to its end ([`SensorStatus::source_finished`]) without
    /// the run's last samples reaching this compensator (a full buffer in a paced run): they are counted in
    /// `raw_gaps`, logged, and the raw hop's file is saved now, as the last sample would have had it saved.
    fn missing_tail(&mut self, run_dir: &RunDir, counters: &mut Counters, raw_latency: &mut HopLatency) {
        if self.tail_done {
            return;
        }
        let Some(SourceEnd { last_seq }) = SensorStatus::source_finished(run_dir) else { return };
        self.tail_done = true;
        let last_seen = self.sequence.last().map(|(_, seq)| seq);
        if last_seen.is_some_and(|seen| seen >= last_seq) {
            return;
        }
        let missing = last_seen.map_or(last_seq + 1, |seen| last_seq - seen);
        counters.raw_gaps += missing;
        raw_latency.save_now(&self.saves, PROCESS);
        log!(
            PROCESS,
            "the run's last raw sample (seq {last_seq}) never arrived: the source has sent the run to its end and {missing} samples after {} were not received (raw_gaps)",
            last_seen.map_or("the start".to_string(), |seen| format!("seq {seen}"))
        );
    }
}

/// Whether the estimator has published an estimate in this run ([`EstimatorStatus`], written before the
/// estimate goes out). That the estimator has written anything says nothing: it also checkpoints mid-cycle,
/// before any estimate.
fn estimate_published_before(run_dir: &RunDir) -> bool {
    EstimatorStatus::read(run_dir).ok().flatten().is_some_and(|status| status.last_estimate_cycle.is_some())
}

/// Runs until a stop is requested: after a restart the latest estimate from the history first, then
/// compensating every raw sample, in an as-fast run waiting at each cycle boundary for that cycle's estimate
/// (module docs).
pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    let started_ns = monotonic_ns();
    run_dir.create()?;
    let upstream = Upstream::start(&bus_config.prefix, run_dir.root())?;
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.subscriber(services::RAW)?;
    let estimates = bus.subscriber(services::ESTIMATE)?;
    let mut compensator = Compensator::start(scenario, run_dir, &bus, started_ns)?;
    if estimate_published_before(run_dir) && upstream.liveness().estimator {
        compensator.await_history(&bus, &estimates)?;
    }
    while let Some(due_boundary_s) = compensator.compensate(&bus, &raw, &estimates, &upstream)? {
        if compensator.await_estimate(&bus, &estimates, &upstream, due_boundary_s)? == Waited::Stopped {
            break;
        }
    }
    compensator.stop(&bus)
}

/// The compensator process's state between wake-ups (the receivers are the caller's: waiters borrow them).
struct Compensator<'a> {
    nav: protocol::Sender<protocol::payloads::NavSample>,
    compensations: Compensations,
    counters: Counters,
    /// Sample origin → received here: `DIR/latency/raw_to_compensator.hdr` (a restarted compensator
    /// continues it).
    raw_latency: HopLatency,
    estimate_hop: EstimateHop,
    handler: Handler,
    /// Saves every second off this thread (≈ 0.5 ms each); the last ones are written synchronously.
    saver: HistogramSaver,
    /// The upstream liveness last logged.
    reported: Liveness,
    /// A sample that waits for an estimate (as-fast runs).
    held: Option<RawSample>,
    /// After a wait that timed out, samples are compensated with what there is until an estimate arrives
    /// again.
    hold_for_estimates: bool,
    as_fast: bool,
    cycle_s: f64,
    run_dir: &'a RunDir,
}

impl<'a> Compensator<'a> {
    fn start(scenario: &Scenario, run_dir: &'a RunDir, bus: &Bus, started_ns: u64) -> anyhow::Result<Compensator<'a>> {
        let backpressure = if scenario.run().speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
        let nav = bus.publisher(services::NAV, backpressure)?;
        let raw_latency = HopLatency::load(run_dir.latency(Hop::RawToCompensator.stem()))?;
        let saver = HistogramSaver::start(PROCESS);
        let estimate_hop = EstimateHop {
            latency: HopLatency::load(run_dir.latency(Hop::EstimateToCompensator.stem()))?,
            last_cycle: scenario.cycle_count() - 1,
            started_ns,
            saves: saver.immediate(),
        };
        let handler = Handler {
            last: None,
            sequence: SeqTracker::default(),
            error: None,
            run_last_seq: scenario.sample_count() - 1,
            tail_done: false,
            saves: saver.immediate(),
            publishing: Publishing::new(PROCESS),
        };
        Ok(Compensator {
            nav,
            compensations: Compensations::default(),
            counters: Counters::default(),
            raw_latency,
            estimate_hop,
            handler,
            saver,
            reported: Liveness::ALL_UP,
            held: None,
            hold_for_estimates: true,
            as_fast: scenario.run().speed == 0.0,
            cycle_s: scenario.run().cycle_s,
            run_dir,
        })
    }

    /// Takes every estimate waiting; whether any arrived.
    fn take_estimates(&mut self, estimates: &Receiver<Estimate>) -> Result<bool, protocol::BusError> {
        let Compensator { counters, compensations, estimate_hop, .. } = self;
        let arrived = estimates.drain(|e| take_estimate(e, counters, compensations, estimate_hop))?;
        Ok(arrived > 0)
    }

    /// A restarted compensator in a run with estimates: waits up to [`HISTORY_WAIT`] for the latest from the
    /// history before the first sample (raw samples wait in the subscriber's buffer meanwhile).
    fn await_history(&mut self, bus: &Bus, estimates: &Receiver<Estimate>) -> anyhow::Result<()> {
        let mut waiter = bus.waiter(&[estimates])?;
        wait_until(&mut waiter, Instant::now() + HISTORY_WAIT, || -> anyhow::Result<bool> {
            self.take_estimates(estimates)?;
            Ok(self.compensations.newest().is_some())
        })?;
        if self.compensations.newest().is_none() {
            log!(
                PROCESS,
                "no estimate from the history within {HISTORY_WAIT:?}: nav is uncompensated (degraded) until one arrives"
            );
        }
        Ok(())
    }

    /// Compensates until a sample needs an estimate that has not arrived: returns that cycle boundary [s], or
    /// `None` on a stop (one WaitSet per process: the waiter is rebuilt after each such wait).
    fn compensate(
        &mut self,
        bus: &Bus,
        raw: &Receiver<RawSample>,
        estimates: &Receiver<Estimate>,
        upstream: &Upstream,
    ) -> anyhow::Result<Option<f64>> {
        let mut waiter = bus.waiter(&[raw, estimates])?.with_interval(Duration::from_secs(1))?;
        loop {
            let outcome = waiter.wait()?;
            match outcome {
                WaitOutcome::Stop => return Ok(None),
                WaitOutcome::Tick => self.on_tick(bus)?,
                WaitOutcome::Ready | WaitOutcome::Timeout => {}
            }
            self.hold_for_estimates |= self.take_estimates(estimates)?;
            let liveness = upstream.liveness();
            self.report(liveness);
            if let Some(boundary) = self.compensate_pending(raw, liveness)? {
                return Ok(Some(boundary));
            }
            if outcome == WaitOutcome::Tick {
                self.handler.missing_tail(self.run_dir, &mut self.counters, &mut self.raw_latency);
            }
        }
    }

    /// Every second: new nav subscribers, the stats file, the histograms (queued for the saver).
    fn on_tick(&mut self, bus: &Bus) -> anyhow::Result<()> {
        self.nav.update_connections()?;
        self.counters.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        self.raw_latency.queue(&self.saver);
        self.estimate_hop.latency.queue(&self.saver);
        Ok(())
    }

    /// Logs a change of the upstream liveness (nav is flagged degraded while the estimator or the supervisor
    /// is down).
    fn report(&mut self, liveness: Liveness) {
        if liveness == self.reported {
            return;
        }
        match liveness.down() {
            down if down.is_empty() => {
                log!(PROCESS, "estimator and supervisor running again: nav no longer flagged degraded for that")
            }
            down => log!(
                PROCESS,
                "{} down: nav goes on with compensation id {}, flagged degraded",
                down.join(" and "),
                self.compensations.newest().map_or(0, |a| a.id)
            ),
        }
        self.reported = liveness;
    }

    /// Compensates the held sample and every one pending on `raw`; in an as-fast run a sample whose cycle's
    /// estimate is due ([`estimate_due`]) is held and its boundary returned.
    fn compensate_pending(&mut self, raw: &Receiver<RawSample>, liveness: Liveness) -> anyhow::Result<Option<f64>> {
        while let Some(sample) = self.held.take().map_or_else(|| raw.try_recv(), |s| Ok(Some(s)))? {
            if self.as_fast
                && self.hold_for_estimates
                && liveness.estimator
                && let Some(boundary) = estimate_due(&sample, self.compensations.newest(), self.cycle_s)
            {
                self.held = Some(sample);
                return Ok(Some(boundary));
            }
            self.handler.take(
                &sample,
                self.compensations.for_sample(sample.t_s),
                liveness,
                &self.nav,
                &mut self.counters,
                &mut self.raw_latency,
            );
            if let Some(e) = self.handler.error.take() {
                return Err(e.into());
            }
        }
        Ok(None)
    }

    /// In simulated time the estimate of the cycle that ended at `due_boundary_s` exists before the next
    /// sample: waits up to [`ESTIMATE_WAIT`] for it while the estimator runs (the waiter's interval looks at
    /// its liveness every 50 ms). Without it, samples are compensated with what there is until an estimate
    /// arrives again.
    fn await_estimate(
        &mut self,
        bus: &Bus,
        estimates: &Receiver<Estimate>,
        upstream: &Upstream,
        due_boundary_s: f64,
    ) -> anyhow::Result<Waited> {
        let mut waiter = bus.waiter(&[estimates])?.with_interval(Duration::from_millis(50))?;
        let arrived =
            |compensations: &Compensations| compensations.newest().is_some_and(|a| a.cycle_end_s >= due_boundary_s);
        let waited = wait_until(&mut waiter, Instant::now() + ESTIMATE_WAIT, || -> anyhow::Result<bool> {
            self.take_estimates(estimates)?;
            Ok(arrived(&self.compensations) || !upstream.liveness().estimator)
        })?;
        if waited != Waited::Stopped && !arrived(&self.compensations) {
            self.hold_for_estimates = false;
            log!(
                PROCESS,
                "no estimate for the cycle ending at {due_boundary_s} s within {ESTIMATE_WAIT:?}: compensating with what there is until one arrives"
            );
        }
        Ok(waited)
    }

    /// After the loop: the histograms and the stats file.
    fn stop(mut self, bus: &Bus) -> anyhow::Result<()> {
        self.saver.finish_hops(&[&self.raw_latency, &self.estimate_hop.latency])?;
        self.counters.save(self.run_dir, PROCESS, bus.tick_found_data())?;
        log!(PROCESS, "stopped: {}", serde_json::to_string(&self.counters)?);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(instance: u64, seq: u64, t_s: f64) -> RawSample {
        let mut s = RawSample::zeroed();
        (s.sensor_instance, s.seq, s.t_s) = (instance, seq, t_s);
        s
    }

    /// Non-finite time or INS indication, or not after the last accepted sample (by seq within one sensor
    /// instance, by time across instances): rejected; a meter reading is not the compensator's business.
    #[test]
    fn screening_judges_what_the_compensator_uses() {
        let last = Some((1, 10, 10.0));
        assert_eq!(screen(&sample(1, 11, 11.0), last), Ok(()));
        assert_eq!(screen(&RawSample { meter_velocity_mps: f64::NAN, ..sample(1, 11, 11.0) }, last), Ok(()));
        let reason = |s: RawSample| screen(&s, last).unwrap_err().reason().as_str();
        assert_eq!(reason(sample(1, 11, f64::NAN)), "non_finite_time");
        assert_eq!(reason(RawSample { ins_angle_rad: f64::NEG_INFINITY, ..sample(1, 11, 11.0) }), "non_finite_ins");
        assert_eq!(reason(sample(1, 10, 10.5)), "out_of_order_or_duplicate");
        // A restarted sensor (new instance) publishing again what was published already.
        assert_eq!(reason(sample(2, 9, 9.0)), "out_of_order_or_duplicate");
        assert_eq!(screen(&sample(2, 11, 11.0), last), Ok(()));
    }
}
