//! `compensator run`: for every raw sample one nav sample, computed with the newest compensation.
//!
//! The newest estimate is taken first at every wake-up, then every pending raw sample is compensated.
//! A (re)started compensator gets the latest estimate from the service's history. Counters: DIR/stats/compensator.json.

use crate::compensate::{ActiveCompensation, compensate};
use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, monotonic_ns, services};
use runtime::{LatencyHistogram, RunDir, log, save_checkpoint};
use scenario::Scenario;
use serde::Serialize;
use std::time::Duration;

const PROCESS: &str = "compensator";

#[derive(Debug, Default, Serialize)]
struct Counters {
    raw_received: u64,
    nav_published: u64,
    nav_degraded: u64,
    estimates_received: u64,
    /// Estimates older than the one in use (never applied).
    estimates_out_of_order: u64,
    raw_gaps: u64,
}

pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir) -> anyhow::Result<()> {
    run_dir.create()?;
    let backpressure = if scenario.run().speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.subscriber(services::RAW)?;
    let estimates = bus.subscriber(services::ESTIMATE)?;
    let nav = bus.publisher(services::NAV, backpressure)?;
    let mut waiter = bus.waiter(&[&raw, &estimates])?.with_interval(Duration::from_secs(1))?;
    let mut active: Option<ActiveCompensation> = None;
    let mut counters = Counters::default();
    let mut raw_latency = LatencyHistogram::new();
    let mut estimate_latency = LatencyHistogram::new();
    let mut last_seq: Option<(u64, u64)> = None;
    let mut error = None;
    loop {
        match waiter.wait()? {
            WaitOutcome::Stop => break,
            WaitOutcome::Tick => {
                nav.update_connections()?;
                save_checkpoint(&run_dir.stats(PROCESS), &counters)?;
            }
            WaitOutcome::Ready | WaitOutcome::Timeout => {}
        }
        estimates.drain(|e| {
            estimate_latency.record_since(e.published_ns, monotonic_ns());
            counters.estimates_received += 1;
            if active.is_some_and(|a| e.compensation_id < a.id) {
                counters.estimates_out_of_order += 1;
                return;
            }
            if active.is_none_or(|a| a.id != e.compensation_id) {
                log!(PROCESS, "applying compensation id {} from cycle {} (origin {} s)", e.compensation_id, e.cycle, e.compensation_origin_s);
            }
            active = Some(ActiveCompensation::from_estimate(&e));
        })?;
        raw.drain(|sample| {
            let received_ns = monotonic_ns();
            raw_latency.record_since(sample.origin_ns, received_ns);
            counters.raw_received += 1;
            if let Some((instance, seq)) = last_seq
                && instance == sample.sensor_instance
                && sample.seq > seq + 1
            {
                counters.raw_gaps += sample.seq - seq - 1;
            }
            last_seq = Some((sample.sensor_instance, sample.seq));
            let mut out = compensate(&sample, active.as_ref());
            out.received_ns = received_ns;
            counters.nav_degraded += u64::from(out.degraded);
            out.published_ns = monotonic_ns();
            match nav.send(out) {
                Ok(_) => counters.nav_published += 1,
                Err(e) => error = Some(e),
            }
        })?;
        if let Some(e) = error.take() {
            return Err(e.into());
        }
    }
    raw_latency.save(&run_dir.latency("raw_to_compensator"))?;
    estimate_latency.save(&run_dir.latency("estimate_to_compensator"))?;
    save_checkpoint(&run_dir.stats(PROCESS), &counters)?;
    log!(PROCESS, "stopped: {}", serde_json::to_string(&counters)?);
    Ok(())
}
