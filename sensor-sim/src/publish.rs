//! `sensor-sim run`: publishes the scenario's samples on `raw` (and their truth on `truth`).
//!
//! - Pacing: with `speed` > 0, sample k is due at wall time start + t_k/speed and is stamped with that
//!   intended time (`intended_ns`), so latency can be measured without coordinated omission; a full
//!   subscriber then misses samples (counted by the receiver as gaps in `seq`). With `speed` = 0 the run goes
//!   as fast as the pipeline allows and the sender blocks while any subscriber's buffer is full: nothing is lost.
//! - Start: waits (sleeping, not spinning) until the expected subscribers are connected, so the first samples
//!   are not published into the void.
//! - Restart: the checkpoint DIR/checkpoints/sensor-sim.json holds the next sample to publish (and its time);
//!   it is written at every cycle end and at least every [`CHECKPOINT_EVERY`] of wall time, so a restarted
//!   simulator resumes at the simulated time it had reached (the samples are reproducible bit for bit, see
//!   [`Simulator::resume_at`]). Delivery is at least once: the samples published after the last checkpoint are
//!   published again (same `seq`, same values, a new `sensor_instance`); the consumers reject them as
//!   duplicates. The checkpoint's `next_t_s` is also the run's progress in simulated time (`launch.sh`'s
//!   `--kill NAME@sim=T` reads it).
//! - A second sensor-sim under the same prefix is refused: `raw` admits one publisher, so it exits with an
//!   error naming the service before it publishes or writes anything.
//! - Its first sample after a start is logged (`first sample published since start (pid N)`); `launch.sh`
//!   times recoveries with that line.

use crate::{SimSample, Simulator};
use protocol::payloads::{RawSample, TruthSample};
use protocol::{Backpressure, Bus, BusConfig, Sender, monotonic_ns, services, stop_requested};
use runtime::{RunDir, load_checkpoint, log, save_checkpoint};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

const PROCESS: &str = "sensor-sim";

/// The longest wall time between two checkpoints (besides the one at every cycle end): bounds what a restart
/// publishes again and the resolution of a kill at a simulated time.
pub const CHECKPOINT_EVERY: Duration = Duration::from_millis(100);

/// What survives a restart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorCheckpoint {
    /// The next sample to publish.
    pub next_seq: u64,
    /// The run was published to its end.
    pub finished: bool,
    /// Simulated time of `next_seq` [s] (progress, for people and `launch.sh`).
    #[serde(default)]
    pub next_t_s: f64,
}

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
    /// Always 0: the simulator waits in no [`protocol::Waiter`]; listed so every process's stats have it.
    tick_found_data: u64,
    /// Peak resident memory so far [KiB].
    max_rss_kib: u64,
}

impl Stats {
    fn save(run_dir: &RunDir, bus: &Bus, published: u64, raw: &Sender<RawSample>, truth: &Sender<TruthSample>) -> anyhow::Result<()> {
        let (r, t) = (raw.stats(), truth.stats());
        let stats = Stats {
            samples_published: published,
            raw_sent: r.sent,
            raw_retries: r.retries,
            raw_undelivered: r.undelivered,
            truth_sent: t.sent,
            truth_retries: t.retries,
            truth_undelivered: t.undelivered,
            tick_found_data: bus.tick_found_data(),
            max_rss_kib: runtime::resources::max_rss_kib(),
        };
        save_checkpoint(&run_dir.stats(PROCESS), &stats)?;
        Ok(())
    }
}

/// Options of `sensor-sim run` beyond the common ones.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    /// Subscribers of `raw` to wait for before publishing (estimator, compensator, recorder).
    pub wait_subscribers: usize,
    /// Give up waiting for them after this long and publish anyway.
    pub wait_timeout: Duration,
    /// Override the scenario's speed (simulated seconds per wall second; 0 = as fast as possible).
    pub speed: Option<f64>,
}

/// Runs the publisher until the scenario ends or a stop is requested.
pub fn run(scenario: &Scenario, bus_config: BusConfig, run_dir: &RunDir, options: &PublishOptions) -> anyhow::Result<()> {
    run_dir.create()?;
    let checkpoint_path = run_dir.checkpoint(PROCESS);
    let checkpoint: SensorCheckpoint =
        load_checkpoint(&checkpoint_path)?.unwrap_or(SensorCheckpoint { next_seq: 0, finished: false, next_t_s: 0.0 });
    if checkpoint.finished {
        log!(PROCESS, "{}: the run was already published to its end ({} samples); nothing to do", checkpoint_path.display(), checkpoint.next_seq);
        return Ok(());
    }
    let speed = options.speed.unwrap_or(scenario.run().speed);
    let backpressure = if speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.publisher(services::RAW, backpressure)?;
    let truth = bus.publisher(services::TRUTH, backpressure)?;
    wait_for_subscribers(&raw, options.wait_subscribers, options.wait_timeout)?;

    let instance = instance_id();
    let mut sim = Simulator::resume_at(scenario, checkpoint.next_seq);
    let samples_per_cycle = ((scenario.run().cycle_s * scenario.run().rate_hz).round() as u64).max(1);
    let resume_t_s = scenario.sample_time_s(checkpoint.next_seq);
    // Wall-clock origin of simulated time 0 (moved back on resume so pacing continues where it stopped).
    let start_ns = monotonic_ns().saturating_sub(if speed > 0.0 { (resume_t_s / speed * 1e9) as u64 } else { 0 });
    log!(PROCESS, "publishing {} samples from seq {} (t = {resume_t_s} s), speed {speed}, instance {instance:016x}",
        sim.sample_count(), checkpoint.next_seq);
    let started = Instant::now();
    let mut published = 0u64;
    let mut last_checkpoint = Instant::now();
    let checkpoint_at = |seq: u64, finished: bool| SensorCheckpoint { next_seq: seq, finished, next_t_s: scenario.sample_time_s(seq) };
    while let Some(sample) = sim.next_sample() {
        if stop_requested() {
            break;
        }
        let intended_ns = if speed > 0.0 { start_ns + (sample.t_s / speed * 1e9) as u64 } else { 0 };
        if speed > 0.0 && !sleep_until(intended_ns)? {
            break;
        }
        // raw first: it is the latency path (truth only feeds the recorder, which would otherwise be woken first).
        let mut payload = raw_payload(&sample, instance);
        payload.origin_ns = monotonic_ns();
        payload.intended_ns = if speed > 0.0 { intended_ns } else { payload.origin_ns };
        raw.send(payload)?;
        truth.send(truth_payload(&sample))?;
        published += 1;
        if published == 1 {
            log!(PROCESS, "first sample published since start (pid {})", std::process::id());
            runtime::status::first_publication();
        }
        let cycle_end = (sample.seq + 1) % samples_per_cycle == 0;
        if cycle_end || last_checkpoint.elapsed() >= CHECKPOINT_EVERY {
            save_checkpoint(&checkpoint_path, &checkpoint_at(sample.seq + 1, false))?;
            last_checkpoint = Instant::now();
        }
        if cycle_end {
            Stats::save(run_dir, &bus, published, &raw, &truth)?;
        }
    }
    // Nothing delivered stays un-notified while the last files are written.
    raw.flush()?;
    truth.flush()?;
    let finished = sim.next_seq() >= sim.sample_count() && !stop_requested();
    save_checkpoint(&checkpoint_path, &checkpoint_at(sim.next_seq(), finished))?;
    Stats::save(run_dir, &bus, published, &raw, &truth)?;
    let stats = raw.stats();
    log!(PROCESS, "{} after {published} samples in {:.2} s (next seq {}); raw sender: {stats:?}",
        if finished { "finished" } else { "stopped" }, started.elapsed().as_secs_f64(), sim.next_seq());
    Ok(())
}

fn wait_for_subscribers(raw: &Sender<RawSample>, expected: usize, timeout: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    loop {
        raw.update_connections()?;
        let connected = raw.subscriber_count();
        if connected >= expected {
            return Ok(());
        }
        if stop_requested() {
            anyhow::bail!("stopped while waiting for subscribers");
        }
        if Instant::now() >= deadline {
            log!(PROCESS, "only {connected} of {expected} raw subscribers after {timeout:?}; publishing anyway");
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Longest single sleep of a paced run: a stop request is noticed within this time even at a slow speed.
const SLEEP_SLICE: Duration = Duration::from_millis(100);

/// Sleeps until `deadline_ns` (pacing); first notifies the batch receivers of every sample that would
/// otherwise wait longer than [`protocol::services::BATCH_MAX_AGE`] meanwhile. `false` when a stop was
/// requested.
fn sleep_until(deadline_ns: u64) -> Result<bool, protocol::BusError> {
    protocol::flush_batches_due_by(deadline_ns)?;
    loop {
        if stop_requested() {
            return Ok(false);
        }
        let now = monotonic_ns();
        if deadline_ns <= now {
            return Ok(true);
        }
        std::thread::sleep(Duration::from_nanos(deadline_ns - now).min(SLEEP_SLICE));
    }
}

/// A random id per process start (time and pid mixed by splitmix64).
fn instance_id() -> u64 {
    let mut z = monotonic_ns() ^ (u64::from(std::process::id()) << 32) ^ 0x9E37_79B9_7F4A_7C15;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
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
