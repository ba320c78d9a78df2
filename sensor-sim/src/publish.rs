//! `sensor-sim run`: publishes the scenario's samples on `raw` (and their truth on `truth`) through the paced
//! publisher ([`crate::paced`]: pacing, start, mid-run rejoin, end, checkpoints).
//!
//! - Restart: the checkpoint DIR/checkpoints/sensor-sim.json holds the next sample to publish; a restarted
//!   simulator resumes at the simulated time it had reached (the samples are reproducible bit for bit, see
//!   [`Simulator::resume_at`]). The run's progress in simulated time is in the status beside it
//!   (`DIR/checkpoints/sensor-sim.status.json`, `runtime::SensorStatus`; `--kill NAME@sim=T` reads it).
//! - A second sensor-sim under the same prefix is refused: `raw` admits one publisher, so it exits with an
//!   error naming the service before it publishes or writes anything.
//! - Its first sample after a start is logged (`first sample published since start (pid N)`); `launch.sh`
//!   times recoveries with that line.

use crate::paced::{self, PacedPublisher, Published, PublishedCounts};
use crate::{SimSample, Simulator};
use protocol::BusConfig;
use protocol::monotonic_ns;
use protocol::payloads::{RawSample, TruthSample};
use runtime::{RunDir, log, save_checkpoint};
use scenario::Scenario;
use serde::Serialize;
use std::time::Instant;

pub use crate::paced::{
    CHECKPOINT_EVERY, LINGER_MAX, PublishOptions, REJOIN_WAIT, SensorCheckpoint, instance_id, sleep_until,
};

const PROCESS: &str = "sensor-sim";

/// DIR/stats/sensor-sim.json: what it sent (rewritten at every cycle end and at the end).
#[derive(Debug, Serialize)]
struct Stats {
    samples_published: u64,
    raw_sent: u64,
    /// Retries of blocked sends (a subscriber's buffer was full).
    raw_retries: u64,
    /// Samples that reached no subscriber.
    raw_undelivered: u64,
    truth_sent: u64,
    truth_retries: u64,
    truth_undelivered: u64,
    /// Waits of an as-fast run for a raw subscriber to come back mid-run, and their total [ms].
    raw_rejoin_waits: u64,
    raw_rejoin_wait_ms: u64,
    /// `tick_found_data` always 0: the simulator waits in no [`protocol::Waiter`]; listed so every process's
    /// stats have it.
    #[serde(flatten)]
    figures: runtime::ProcessFigures,
}

impl Stats {
    fn save(run_dir: &RunDir, counts: PublishedCounts) -> anyhow::Result<()> {
        let (r, t) = (counts.raw, counts.truth.unwrap_or_default());
        let stats = Stats {
            samples_published: counts.samples_published,
            raw_sent: r.sent,
            raw_retries: r.retries,
            raw_undelivered: r.undelivered,
            truth_sent: t.sent,
            truth_retries: t.retries,
            truth_undelivered: t.undelivered,
            raw_rejoin_waits: counts.raw_rejoin_waits,
            raw_rejoin_wait_ms: counts.raw_rejoin_wait_ms,
            figures: runtime::ProcessFigures::now(counts.tick_found_data),
        };
        save_checkpoint(&run_dir.stats(PROCESS), &stats)?;
        Ok(())
    }
}

/// Runs the publisher until the scenario ends or a stop is requested.
pub fn run(
    scenario: &Scenario,
    bus_config: BusConfig,
    run_dir: &RunDir,
    options: &PublishOptions,
) -> anyhow::Result<()> {
    run_dir.create()?;
    let resume = paced::resume_point(run_dir, PROCESS)?;
    let checkpoint = resume.checkpoint;
    if checkpoint.finished {
        log!(
            PROCESS,
            "{}: the run was already published to its end ({} samples); nothing to do",
            resume.path.display(),
            checkpoint.next_seq
        );
        return Ok(());
    }
    let mut publisher = PacedPublisher::open(PROCESS, scenario, bus_config, resume, options, true)?;
    let mut sim = Simulator::resume_at(scenario, checkpoint.next_seq);
    log!(
        PROCESS,
        "publishing {} samples from seq {} (t = {} s), speed {}, instance {:016x}",
        sim.sample_count(),
        checkpoint.next_seq,
        scenario.sample_time_s(checkpoint.next_seq),
        publisher.speed(),
        publisher.instance()
    );
    let started = Instant::now();
    while let Some(sample) = sim.next_sample() {
        match publisher.publish(raw_payload(&sample, publisher.instance()), || truth_payload(&sample))? {
            Published::Stopped => break,
            Published::CycleEnd => Stats::save(run_dir, publisher.counts())?,
            Published::Sent => {}
        }
    }
    let reached_end = sim.next_seq() >= sim.sample_count();
    let finished = publisher.finish(reached_end, sim.sample_count().checked_sub(1), sim.next_seq())?;
    let counts = publisher.counts();
    Stats::save(run_dir, counts)?;
    log!(
        PROCESS,
        "{} after {} samples in {:.2} s (next seq {}); raw sender: {:?}",
        if finished { "finished" } else { "stopped" },
        counts.samples_published,
        started.elapsed().as_secs_f64(),
        sim.next_seq(),
        counts.raw
    );
    Ok(())
}

/// The raw payload of one sample (stamps are set by the caller just before sending).
pub fn raw_payload(sample: &SimSample, instance: u64) -> RawSample {
    let mut p = RawSample::zeroed();
    p.seq = sample.seq;
    p.t_s = sample.t_s;
    [p.ins_velocity_mps, p.ins_angle_rad, p.ins_position_m] = sample.ins;
    [p.meter_velocity_mps, p.meter_angle_rad, p.meter_position_m] = sample.meter;
    [p.sigma_velocity_mps, p.sigma_angle_rad, p.sigma_position_m] = sample.sigma;
    p.meters_present = sample.present;
    p.sensor_instance = instance;
    p
}

/// The truth payload of one sample, stamped now.
pub fn truth_payload(sample: &SimSample) -> TruthSample {
    let mut p = TruthSample::zeroed();
    p.seq = sample.seq;
    p.t_s = sample.t_s;
    p.error_velocity_mps = sample.truth_error.velocity_mps;
    p.error_tilt_rad = sample.truth_error.tilt_rad;
    p.error_position_m = sample.truth_error.position_m;
    [p.vehicle_velocity_mps, p.vehicle_angle_rad, p.vehicle_position_m] = sample.vehicle;
    p.params = sample.true_params;
    p.origin_ns = monotonic_ns();
    p
}
