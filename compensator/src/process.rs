//! `compensator run`: for every raw sample one nav sample, computed with the newest compensation.
//!
//! The newest estimate is taken first at every wake-up, then every pending raw sample is compensated, with the
//! newest compensation from the end of the cycle that produced it on ([`Compensations`]). In an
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
//!   was published in this run before (the estimator's checkpoint exists) and the estimator is running, it
//!   waits up to [`HISTORY_WAIT`] for it before compensating the first sample (raw samples wait in the
//!   subscriber's buffer meanwhile), so it does not publish uncompensated nav for want of waiting a moment.
//! - Estimator or supervisor down ([`upstream`](crate::upstream)): nav goes on with the last compensation,
//!   every sample flagged degraded; so does a compensation two cycles old (a stalled estimator).
//! - Bad input: a raw sample with a non-finite time or INS indication, or one not after the last accepted
//!   sample (its `seq` within the same sensor instance, or its time), is rejected: no nav sample, a counter per
//!   reason, and a log line for the first few of each reason. (The compensator judges what it uses; the
//!   meter readings are the estimator's business.) The samples a restarted sensor-sim publishes again are
//!   rejected this way as duplicates.
//! - Its first nav sample after a start is logged (`first sample published since start (pid N)`).

use crate::compensate::{ActiveCompensation, Compensations, compensate};
use crate::upstream::{Liveness, Upstream};
use protocol::payloads::RawSample;
use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, monotonic_ns, services};
use runtime::{LatencyHistogram, RunDir, log, save_checkpoint};
use scenario::Scenario;
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

const PROCESS: &str = "compensator";

/// How long a restarted compensator waits for the latest estimate from the history (see the module docs).
pub const HISTORY_WAIT: Duration = Duration::from_secs(1);

/// Log the first few rejections of each reason, then every this many.
const LOG_EVERY: u64 = 1000;

#[derive(Debug, Default, Serialize)]
struct Counters {
    raw_received: u64,
    nav_published: u64,
    nav_degraded: u64,
    /// Of `nav_degraded`: published while the estimator or the supervisor was down.
    nav_degraded_upstream_down: u64,
    estimates_received: u64,
    /// Estimates older than the one in use (never applied).
    estimates_out_of_order: u64,
    raw_gaps: u64,
    /// Raw samples without a nav sample, by reason: non_finite_time, non_finite_ins, out_of_order_or_duplicate.
    rejected: BTreeMap<&'static str, u64>,
    /// Interval ticks that found a sample waiting without a wake-up ([`protocol::Bus::tick_found_data`]; 0).
    tick_found_data: u64,
    /// Peak resident memory so far [KiB].
    max_rss_kib: u64,
}

impl Counters {
    /// Writes DIR/stats/compensator.json with the bus's and the process's figures of now.
    fn save(&mut self, run_dir: &RunDir, bus: &Bus) -> anyhow::Result<()> {
        self.tick_found_data = bus.tick_found_data();
        self.max_rss_kib = runtime::resources::max_rss_kib();
        save_checkpoint(&run_dir.stats(PROCESS), self)?;
        Ok(())
    }
}

/// The estimate hop's histogram and where its file goes: saved synchronously once the run's last estimate
/// is in, so the file counts every estimate of a complete run while the processes still run.
struct EstimateHop {
    latency: LatencyHistogram,
    path: std::path::PathBuf,
    last_cycle: u64,
    started_ns: u64,
    saves: runtime::latency::ImmediateSaves,
}

/// The last accepted raw sample: sensor instance, seq, time.
type Last = Option<(u64, u64, f64)>;

/// Why a raw sample gets no nav sample, with a description.
fn screen(raw: &RawSample, last: Last) -> Result<(), (&'static str, String)> {
    let (seq, t) = (raw.seq, raw.t_s);
    if !t.is_finite() {
        return Err(("non_finite_time", format!("sample seq {seq}: time {t} is not finite")));
    }
    let ins = [raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m];
    if ins.iter().any(|v| !v.is_finite()) {
        return Err(("non_finite_ins", format!("sample seq {seq} at t = {t} s: INS indication {ins:?} is not finite")));
    }
    if let Some((instance, last_seq, last_t)) = last {
        if instance == raw.sensor_instance && seq <= last_seq {
            return Err(("out_of_order_or_duplicate", format!("sample seq {seq} at t = {t} s: not after the last accepted seq {last_seq}")));
        }
        if t <= last_t {
            return Err(("out_of_order_or_duplicate", format!("sample seq {seq} at t = {t} s: not after the last accepted t = {last_t} s")));
        }
    }
    Ok(())
}

/// Takes one estimate: the newest compensation replaces the one in use; an older one is counted and ignored.
fn take_estimate(e: protocol::payloads::Estimate, counters: &mut Counters, compensations: &mut Compensations, hop: &mut EstimateHop) {
    counters.estimates_received += 1;
    let active = compensations.newest;
    if active.is_some_and(|a| e.compensation_id < a.id) {
        counters.estimates_out_of_order += 1;
        return;
    }
    if active.is_none_or(|a| a.id != e.compensation_id) {
        // One published before this process started comes from the history: no latency sample.
        if e.published_ns >= hop.started_ns {
            hop.latency.record_since(e.published_ns, monotonic_ns());
        }
        if e.cycle == hop.last_cycle
            && let Err(error) = hop.saves.save(&hop.path, &hop.latency)
        {
            log!(PROCESS, "warning: {}: {error}", hop.path.display());
        }
        log!(PROCESS, "applying compensation id {} from cycle {} (origin {} s)", e.compensation_id, e.cycle, e.compensation_origin_s);
    }
    compensations.replace(ActiveCompensation::from_estimate(&e), e.published_ns < hop.started_ns);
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
    last_gap: Option<(u64, u64)>,
    error: Option<protocol::BusError>,
    /// `seq` of the run's last sample: before its nav sample goes out the raw hop's histogram is saved
    /// synchronously, so a recorder that completes on that nav sample finds it complete.
    run_last_seq: u64,
    raw_latency_path: std::path::PathBuf,
    saves: runtime::latency::ImmediateSaves,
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
        raw_latency: &mut LatencyHistogram,
    ) {
        let received_ns = monotonic_ns();
        counters.raw_received += 1;
        if let Some((instance, seq)) = self.last_gap
            && instance == sample.sensor_instance
            && sample.seq > seq + 1
        {
            counters.raw_gaps += sample.seq - seq - 1;
        }
        self.last_gap = Some((sample.sensor_instance, sample.seq));
        if let Err((why, what)) = screen(sample, self.last) {
            let count = counters.rejected.entry(why).or_default();
            *count += 1;
            if *count <= 5 || *count % LOG_EVERY == 0 {
                log!(PROCESS, "rejected sample ({why}, {count} so far): {what}");
            }
            return;
        }
        self.last = Some((sample.sensor_instance, sample.seq, sample.t_s));
        raw_latency.record_since(sample.origin_ns, received_ns);
        let mut out = compensate(sample, active);
        out.received_ns = received_ns;
        if !liveness.all_up() {
            counters.nav_degraded_upstream_down += 1;
            out.degraded = 1;
        }
        counters.nav_degraded += u64::from(out.degraded);
        if sample.seq == self.run_last_seq
            && let Err(error) = self.saves.save(&self.raw_latency_path, raw_latency)
        {
            log!(PROCESS, "warning: {}: {error}", self.raw_latency_path.display());
        }
        out.published_ns = monotonic_ns();
        match nav.send(out) {
            Ok(_) => {
                counters.nav_published += 1;
                if counters.nav_published == 1 {
                    log!(PROCESS, "first sample published since start (pid {})", std::process::id());
                    runtime::status::first_publication();
                }
            }
            Err(e) => self.error = Some(e),
        }
    }
}

pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    let started_ns = monotonic_ns();
    run_dir.create()?;
    let backpressure = if scenario.run().speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
    let upstream = Upstream::start(&bus_config.prefix)?;
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.subscriber(services::RAW)?;
    let estimates = bus.subscriber(services::ESTIMATE)?;
    let nav = bus.publisher(services::NAV, backpressure)?;
    let mut compensations = Compensations::default();
    let mut counters = Counters::default();
    // A restarted compensator continues its histograms.
    let (raw_latency_path, estimate_latency_path) = (run_dir.latency("raw_to_compensator"), run_dir.latency("estimate_to_compensator"));
    let mut raw_latency = LatencyHistogram::load(&raw_latency_path)?.unwrap_or_default();
    // Saves every second off this thread (≈ 0.5 ms each); the last ones below are written synchronously.
    let saver = runtime::latency::HistogramSaver::start(PROCESS);
    let mut estimate_hop = EstimateHop {
        latency: LatencyHistogram::load(&estimate_latency_path)?.unwrap_or_default(),
        path: estimate_latency_path.clone(),
        last_cycle: scenario.cycle_count() - 1,
        started_ns,
        saves: saver.immediate(),
    };

    if run_dir.checkpoint("estimator").exists() && upstream.liveness().estimator {
        let deadline = Instant::now() + HISTORY_WAIT;
        let mut waiter = bus.waiter(&[&estimates])?;
        loop {
            estimates.drain(|e| take_estimate(e, &mut counters, &mut compensations, &mut estimate_hop))?;
            let left = deadline.saturating_duration_since(Instant::now());
            if compensations.newest.is_some() || left.is_zero() || waiter.wait_timeout(left)? == WaitOutcome::Stop {
                break;
            }
        }
        if compensations.newest.is_none() {
            log!(PROCESS, "no estimate from the history within {HISTORY_WAIT:?}: nav is uncompensated (degraded) until one arrives");
        }
    }

    let as_fast = scenario.run().speed == 0.0;
    let cycle_s = scenario.run().cycle_s;
    let mut handler = Handler {
        last: None,
        last_gap: None,
        error: None,
        run_last_seq: scenario.sample_count() - 1,
        raw_latency_path: raw_latency_path.clone(),
        saves: saver.immediate(),
    };
    let mut reported = Liveness { estimator: true, supervisor: true };
    let mut held: Option<RawSample> = None;
    // After a wait that timed out, samples are compensated with what there is until an estimate arrives again.
    let mut hold_for_estimates = true;
    'run: loop {
        // Compensate until a sample needs an estimate that has not arrived (one WaitSet per process: the waiter
        // is rebuilt after each such wait).
        let mut waiter = bus.waiter(&[&raw, &estimates])?.with_interval(Duration::from_secs(1))?;
        let due_boundary_s = 'compensate: loop {
            match waiter.wait()? {
                WaitOutcome::Stop => break 'run,
                WaitOutcome::Tick => {
                    nav.update_connections()?;
                    counters.save(run_dir, &bus)?;
                    saver.save(&raw_latency_path, &raw_latency);
                    saver.save(&estimate_latency_path, &estimate_hop.latency);
                }
                WaitOutcome::Ready | WaitOutcome::Timeout => {}
            }
            let before = counters.estimates_received;
            estimates.drain(|e| take_estimate(e, &mut counters, &mut compensations, &mut estimate_hop))?;
            hold_for_estimates |= counters.estimates_received > before;
            let liveness = upstream.liveness();
            if liveness != reported {
                match liveness.down() {
                    down if down.is_empty() => log!(PROCESS, "estimator and supervisor running again: nav no longer flagged degraded for that"),
                    down => log!(PROCESS, "{} down: nav goes on with compensation id {}, flagged degraded",
                        down.join(" and "), compensations.newest.map_or(0, |a| a.id)),
                }
                reported = liveness;
            }
            loop {
                let Some(sample) = held.take().map_or_else(|| raw.try_recv(), |s| Ok(Some(s)))? else { break };
                if as_fast && hold_for_estimates && liveness.estimator
                    && let Some(boundary) = estimate_due(&sample, compensations.newest.as_ref(), cycle_s)
                {
                    held = Some(sample);
                    break 'compensate boundary;
                }
                handler.take(&sample, compensations.for_sample(sample.t_s), liveness, &nav, &mut counters, &mut raw_latency);
                if let Some(e) = handler.error.take() {
                    return Err(e.into());
                }
            }
        };
        drop(waiter);
        // In simulated time the estimate of the cycle that ended at the boundary exists before the next sample.
        let mut waiter = bus.waiter(&[&estimates])?;
        let deadline = Instant::now() + ESTIMATE_WAIT;
        while compensations.newest.is_none_or(|a| a.cycle_end_s < due_boundary_s) {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() || !upstream.liveness().estimator {
                hold_for_estimates = false;
                log!(PROCESS, "no estimate for the cycle ending at {due_boundary_s} s within {ESTIMATE_WAIT:?}: compensating with what there is until one arrives");
                break;
            }
            if waiter.wait_timeout(left.min(Duration::from_millis(50)))? == WaitOutcome::Stop {
                break 'run;
            }
            estimates.drain(|e| take_estimate(e, &mut counters, &mut compensations, &mut estimate_hop))?;
        }
    }
    // The queued saves first (same files), then the final ones.
    saver.finish();
    raw_latency.save(&raw_latency_path)?;
    estimate_hop.latency.save(&estimate_latency_path)?;
    counters.save(run_dir, &bus)?;
    log!(PROCESS, "stopped: {}", serde_json::to_string(&counters)?);
    Ok(())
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
        let reason = |s: RawSample| screen(&s, last).unwrap_err().0;
        assert_eq!(reason(sample(1, 11, f64::NAN)), "non_finite_time");
        assert_eq!(reason(RawSample { ins_angle_rad: f64::NEG_INFINITY, ..sample(1, 11, 11.0) }), "non_finite_ins");
        assert_eq!(reason(sample(1, 10, 10.5)), "out_of_order_or_duplicate");
        // A restarted sensor (new instance) publishing again what was published already.
        assert_eq!(reason(sample(2, 9, 9.0)), "out_of_order_or_duplicate");
        assert_eq!(screen(&sample(2, 11, 11.0), last), Ok(()));
    }
}
