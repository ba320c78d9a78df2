//! `sensor-sim run`: publishes the scenario's samples on `raw` (and their truth on `truth`).
//!
//! - Pacing: with `speed` > 0, sample k is due at wall time start + t_k/speed and is stamped with that
//!   intended time (`intended_ns`), so latency can be measured without coordinated omission; a full
//!   subscriber then misses samples (counted by the receiver as gaps in `seq`). With `speed` = 0 the run goes
//!   as fast as the pipeline allows and the sender blocks while any subscriber's buffer is full: nothing is lost.
//! - Start: waits (sleeping, not spinning) until the expected subscribers are connected, so the first samples
//!   are not published into the void. In an as-fast run it waits the same way (up to [`REJOIN_WAIT`]) whenever
//!   a raw subscriber is gone mid-run (a consumer killed and respawned: its dead port is removed when the new
//!   instance starts, and the new one subscribes a moment later), so nothing is published past it meanwhile.
//!   A restarted estimator takes the samples published since its last checkpoint from raw's history
//!   ([`protocol::services::RAW_HISTORY`]), delivered when the new subscriber connects.
//! - End: with consumers (`wait_subscribers` > 0), after the last sample it stays (up to [`LINGER_MAX`], or
//!   until a stop request) until the estimator has published the estimate of the run's last sample, so that
//!   an estimator restarted near the end still finds the run's last samples in raw's history.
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
use protocol::{Backpressure, Bus, BusConfig, Sender, Stop, monotonic_ns, services};
use runtime::{RunDir, load_checkpoint, log, save_checkpoint};
use scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

const PROCESS: &str = "sensor-sim";

/// The longest wall time between two checkpoints (besides the one at every cycle end): bounds what a restart
/// publishes again and the resolution of a kill at a simulated time.
pub const CHECKPOINT_EVERY: Duration = Duration::from_millis(100);

/// The longest an as-fast run waits for a raw subscriber that went away mid-run to be back (a respawn takes
/// 0.1–0.2 s; a repeated failure backs off for up to 5 s, and then the loss is counted by the consumer).
pub const REJOIN_WAIT: Duration = Duration::from_secs(5);

/// The longest sensor-sim stays after its last sample for the estimate of that sample.
pub const LINGER_MAX: Duration = Duration::from_secs(5);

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
    /// Waits of an as-fast run for a raw subscriber to come back mid-run, and their total [ms].
    raw_rejoin_waits: u64,
    raw_rejoin_wait_ms: u64,
    /// `tick_found_data` always 0: the simulator waits in no [`protocol::Waiter`]; listed so every process's
    /// stats have it.
    #[serde(flatten)]
    figures: runtime::ProcessFigures,
}

impl Stats {
    fn save(
        run_dir: &RunDir,
        bus: &Bus,
        published: u64,
        raw: &Sender<RawSample>,
        truth: &Sender<TruthSample>,
        rejoin: &Rejoin,
    ) -> anyhow::Result<()> {
        let (r, t) = (raw.stats(), truth.stats());
        let stats = Stats {
            samples_published: published,
            raw_sent: r.sent,
            raw_retries: r.retries,
            raw_undelivered: r.undelivered,
            truth_sent: t.sent,
            truth_retries: t.retries,
            truth_undelivered: t.undelivered,
            raw_rejoin_waits: rejoin.waits,
            raw_rejoin_wait_ms: rejoin.wait_ms,
            figures: runtime::ProcessFigures::now(bus.tick_found_data()),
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
pub fn run(
    scenario: &Scenario,
    bus_config: BusConfig,
    run_dir: &RunDir,
    options: &PublishOptions,
) -> anyhow::Result<()> {
    run_dir.create()?;
    let checkpoint_path = run_dir.checkpoint(PROCESS);
    let checkpoint: SensorCheckpoint =
        load_checkpoint(&checkpoint_path)?.unwrap_or(SensorCheckpoint { next_seq: 0, finished: false, next_t_s: 0.0 });
    if checkpoint.finished {
        log!(
            PROCESS,
            "{}: the run was already published to its end ({} samples); nothing to do",
            checkpoint_path.display(),
            checkpoint.next_seq
        );
        return Ok(());
    }
    let speed = options.speed.unwrap_or(scenario.run().speed);
    let backpressure = if speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.publisher(services::RAW, backpressure)?;
    let truth = bus.publisher(services::TRUTH, backpressure)?;
    wait_for_subscribers(&raw, bus.stop(), options.wait_subscribers, options.wait_timeout)?;
    // The estimator's estimates, to know at the end when the run's last sample has been used (see `linger`).
    let estimates = bus.subscriber(services::ESTIMATE)?;
    let mut rejoin = Rejoin::default();

    let instance = instance_id();
    let mut sim = Simulator::resume_at(scenario, checkpoint.next_seq);
    let samples_per_cycle = ((scenario.run().cycle_s * scenario.run().rate_hz).round() as u64).max(1);
    let resume_t_s = scenario.sample_time_s(checkpoint.next_seq);
    // Wall-clock origin of simulated time 0 (moved back on resume so pacing continues where it stopped).
    let start_ns = monotonic_ns().saturating_sub(if speed > 0.0 { (resume_t_s / speed * 1e9) as u64 } else { 0 });
    log!(
        PROCESS,
        "publishing {} samples from seq {} (t = {resume_t_s} s), speed {speed}, instance {instance:016x}",
        sim.sample_count(),
        checkpoint.next_seq
    );
    let started = Instant::now();
    let mut published = 0u64;
    let mut publishing = runtime::Publishing::new(PROCESS);
    let mut last_checkpoint = Instant::now();
    let checkpoint_at =
        |seq: u64, finished: bool| SensorCheckpoint { next_seq: seq, finished, next_t_s: scenario.sample_time_s(seq) };
    while let Some(sample) = sim.next_sample() {
        runtime::heartbeat::beat();
        if bus.stop_requested() {
            break;
        }
        let intended_ns = if speed > 0.0 { start_ns + (sample.t_s / speed * 1e9) as u64 } else { 0 };
        if speed > 0.0 && !sleep_until(bus.stop(), intended_ns)? {
            break;
        }
        // raw first: it is the latency path (truth only feeds the recorder, which would otherwise be woken first).
        let mut payload = raw_payload(&sample, instance);
        payload.origin_ns = monotonic_ns();
        payload.intended_ns = if speed > 0.0 { intended_ns } else { payload.origin_ns };
        if speed == 0.0 {
            rejoin.check(&raw, bus.stop(), options.wait_subscribers)?;
        }
        raw.send(payload)?;
        truth.send(truth_payload(&sample))?;
        published += 1;
        publishing.published();
        let cycle_end = (sample.seq + 1) % samples_per_cycle == 0;
        if cycle_end || last_checkpoint.elapsed() >= CHECKPOINT_EVERY {
            save_checkpoint(&checkpoint_path, &checkpoint_at(sample.seq + 1, false))?;
            last_checkpoint = Instant::now();
        }
        if cycle_end {
            Stats::save(run_dir, &bus, published, &raw, &truth, &rejoin)?;
        }
    }
    // Nothing delivered stays un-notified while the last files are written.
    raw.flush()?;
    truth.flush()?;
    let finished = sim.next_seq() >= sim.sample_count() && !bus.stop_requested();
    if finished && options.wait_subscribers > 0 {
        linger(&bus, &raw, &estimates, sim.sample_count() - 1, options.wait_subscribers)?;
    }
    save_checkpoint(&checkpoint_path, &checkpoint_at(sim.next_seq(), finished))?;
    Stats::save(run_dir, &bus, published, &raw, &truth, &rejoin)?;
    let stats = raw.stats();
    log!(
        PROCESS,
        "{} after {published} samples in {:.2} s (next seq {}); raw sender: {stats:?}",
        if finished { "finished" } else { "stopped" },
        started.elapsed().as_secs_f64(),
        sim.next_seq()
    );
    Ok(())
}

/// The mid-run wait of an as-fast run for raw subscribers that went away (module docs).
#[derive(Debug, Default)]
struct Rejoin {
    /// The last wait timed out: no waiting again until every expected subscriber was back once.
    gave_up: bool,
    waits: u64,
    wait_ms: u64,
}

impl Rejoin {
    /// Before a send: if fewer than `expected` subscribers are connected, waits (sleeping) until they are,
    /// up to [`REJOIN_WAIT`]. One atomic read when nothing is missing.
    fn check(&mut self, raw: &Sender<RawSample>, stop: &Stop, expected: usize) -> anyhow::Result<()> {
        let connected = raw.subscriber_count();
        if connected >= expected {
            self.gave_up = false;
            return Ok(());
        }
        if self.gave_up {
            return Ok(());
        }
        let started = Instant::now();
        log!(
            PROCESS,
            "raw has {connected} of {expected} subscribers mid-run (a consumer restarting?): waiting up to {REJOIN_WAIT:?} before publishing on"
        );
        // Wake the consumers that are there, so what they hold is not left un-notified meanwhile.
        raw.flush()?;
        let back = wait_for_subscribers(raw, stop, expected, REJOIN_WAIT)?;
        let waited = started.elapsed();
        self.waits += 1;
        self.wait_ms += waited.as_millis() as u64;
        self.gave_up = !back;
        if back {
            log!(PROCESS, "raw has its {expected} subscribers again after {:.1} ms", waited.as_secs_f64() * 1e3);
        }
        Ok(())
    }
}

/// After the last sample: stays until the estimate of sample `last_seq` has been published (or
/// [`LINGER_MAX`], or a stop request), delivering raw's history to a subscriber that (re)joins meanwhile
/// (a restarted estimator), so an estimator killed near the end still gets the run's last samples.
fn linger(
    bus: &Bus,
    raw: &Sender<RawSample>,
    estimates: &protocol::Receiver<protocol::payloads::Estimate>,
    last_seq: u64,
    expected: usize,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut waiter = bus.waiter(&[estimates])?;
    loop {
        runtime::heartbeat::beat();
        let mut done = false;
        estimates.drain(|e| done |= e.last_raw_seq >= last_seq)?;
        if done {
            return Ok(());
        }
        if bus.stop_requested() || started.elapsed() >= LINGER_MAX {
            log!(
                PROCESS,
                "no estimate of the last sample (seq {last_seq}) within {:.1} s after publishing it; not waiting longer",
                started.elapsed().as_secs_f64()
            );
            return Ok(());
        }
        // A (re)joined subscriber gets the history now (raw has no more sends to do it).
        raw.update_connections()?;
        if raw.subscriber_count() < expected {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        }
        if waiter.wait_timeout(Duration::from_millis(20))? == protocol::WaitOutcome::Stop {
            return Ok(());
        }
    }
}

/// Waits until `expected` raw subscribers are connected, up to `timeout`; whether they were.
fn wait_for_subscribers(
    raw: &Sender<RawSample>,
    stop: &Stop,
    expected: usize,
    timeout: Duration,
) -> anyhow::Result<bool> {
    let deadline = Instant::now() + timeout;
    loop {
        runtime::heartbeat::beat();
        raw.update_connections()?;
        let connected = raw.subscriber_count();
        if connected >= expected {
            return Ok(true);
        }
        if stop.is_requested() {
            anyhow::bail!("stopped while waiting for subscribers");
        }
        if Instant::now() >= deadline {
            log!(PROCESS, "only {connected} of {expected} raw subscribers after {timeout:?}; publishing anyway");
            return Ok(false);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Longest single sleep of a paced run: a stop request is noticed within this time even at a slow speed.
const SLEEP_SLICE: Duration = Duration::from_millis(100);

/// Sleeps until `deadline_ns` (pacing); first notifies the batch receivers of every sample that would
/// otherwise wait longer than [`protocol::services::BATCH_MAX_AGE`] meanwhile. `false` when a stop was
/// requested (`stop`, the bus's).
pub fn sleep_until(stop: &Stop, deadline_ns: u64) -> Result<bool, protocol::BusError> {
    protocol::flush_batches_due_by(deadline_ns)?;
    loop {
        runtime::heartbeat::beat();
        if stop.is_requested() {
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
pub fn instance_id() -> u64 {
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
