//! The paced publisher of `raw` that `sensor-sim run` ([`crate::publish`]) and `sensor-sim replay`
//! ([`crate::replay`]) share: the start (the checkpoint, the wait for the subscribers), the pacing and the
//! stamps of each sample, the mid-run wait for a raw subscriber that went away ([`REJOIN_WAIT`]), the
//! checkpoints ([`CHECKPOINT_EVERY`]) and the end (the wait for the estimate of the last sample,
//! [`LINGER_MAX`]). What differs is the source of the samples and whether `truth` is published too.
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
//! - End: after the last sample the status says `finished` ([`SensorStatus`]: a consumer whose full buffer
//!   lost the last samples learns that nothing more will come). With consumers (`wait_subscribers` > 0) it
//!   then stays (up to [`LINGER_MAX`], or until a stop request) until the estimator has published the
//!   estimate of the last sample or of the last cycle, so that an estimator restarted near the end still finds
//!   the run's last samples in raw's history.
//! - Restart: the checkpoint `DIR/checkpoints/NAME.json` ([`SensorCheckpoint`]) holds the next sample to
//!   publish (and its time); it is written at every cycle end and at least every [`CHECKPOINT_EVERY`] of wall
//!   time, each time with the status the other processes read (`DIR/checkpoints/NAME.status.json`,
//!   [`SensorStatus`]). Delivery is at least once: the samples published after the last checkpoint are published again
//!   (same `seq`, same values, a new `sensor_instance`); the consumers reject them as duplicates.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::payloads::{Estimate, RawSample, TruthSample};
use protocol::{Backpressure, Bus, BusConfig, Receiver, SendStats, Sender, Stop, monotonic_ns, services};
use runtime::{RunDir, SensorStatus, load_checkpoint, log, save_checkpoint};
use scenario::Scenario;
use serde::{Deserialize, Serialize};

/// The longest wall time between two checkpoints (besides the one at every cycle end): bounds what a restart
/// publishes again and the resolution of a kill at a simulated time.
pub const CHECKPOINT_EVERY: Duration = Duration::from_millis(100);

/// The longest an as-fast run waits for a raw subscriber that went away mid-run to be back (a respawn takes
/// 0.1–0.2 s; a repeated failure backs off for up to 5 s, and then the loss is counted by the consumer).
pub const REJOIN_WAIT: Duration = Duration::from_secs(5);

/// The longest the publisher stays after its last sample for the estimate of that sample.
pub const LINGER_MAX: Duration = Duration::from_secs(5);

/// What survives a restart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorCheckpoint {
    /// The next sample to publish.
    pub next_seq: u64,
    /// The run was published to its end.
    pub finished: bool,
    /// Simulated time of `next_seq` [s] (for people; the other processes read [`SensorStatus`]).
    #[serde(default)]
    pub next_t_s: f64,
}

/// How a paced publisher starts and how fast it goes.
#[derive(Debug, Clone)]
pub struct PublishOptions {
    /// Subscribers of `raw` to wait for before publishing (estimator, compensator, recorder).
    pub wait_subscribers: usize,
    /// Give up waiting for them after this long and publish anyway.
    pub wait_timeout: Duration,
    /// Override the scenario's speed (simulated seconds per wall second; 0 = as fast as possible).
    pub speed: Option<f64>,
}

/// The checkpoint and status files of a paced publisher and when they were last written.
struct Checkpoints<'a> {
    run_dir: RunDir,
    process: &'static str,
    path: PathBuf,
    scenario: &'a Scenario,
    last: Instant,
}

impl Checkpoints<'_> {
    /// Writes that `next_seq` is the next sample to publish (and whether the run is over), and the status.
    fn save(&mut self, next_seq: u64, finished: bool) -> anyhow::Result<()> {
        let next_t_s = self.scenario.sample_time_s(next_seq);
        save_checkpoint(&self.path, &SensorCheckpoint { next_seq, finished, next_t_s })?;
        SensorStatus { next_seq, next_t_s, finished }.write(&self.run_dir, self.process)?;
        self.last = Instant::now();
        Ok(())
    }

    /// Tells the consumers, before the wait for the last estimate, that every sample up to `next_seq` − 1 has
    /// been sent (the status only: the checkpoint says `finished` once that wait is over, so a publisher
    /// restarted meanwhile still waits for a restarted estimator).
    fn announce_end(&self, next_seq: u64) -> anyhow::Result<()> {
        let next_t_s = self.scenario.sample_time_s(next_seq);
        SensorStatus { next_seq, next_t_s, finished: true }.write(&self.run_dir, self.process)?;
        Ok(())
    }
}

/// Where a publisher starts: its run directory, its checkpoint file and what that holds.
#[derive(Debug, Clone)]
pub struct ResumePoint {
    pub run_dir: RunDir,
    pub path: PathBuf,
    pub checkpoint: SensorCheckpoint,
}

/// Where a publisher starts: the checkpoint of `process` under `run_dir`, or the run's start.
pub fn resume_point(run_dir: &RunDir, process: &str) -> anyhow::Result<ResumePoint> {
    let path = run_dir.checkpoint(process);
    let checkpoint =
        load_checkpoint(&path)?.unwrap_or(SensorCheckpoint { next_seq: 0, finished: false, next_t_s: 0.0 });
    Ok(ResumePoint { run_dir: run_dir.clone(), path, checkpoint })
}

/// What one [`PacedPublisher::publish`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Published {
    /// Sent; the sample closed a cycle (the caller's stats are due).
    CycleEnd,
    /// Sent, inside a cycle.
    Sent,
    /// A stop was requested: nothing sent, the run ends.
    Stopped,
}

/// What a paced publisher sent so far, for its process's stats file.
#[derive(Debug, Clone, Copy)]
pub struct PublishedCounts {
    pub samples_published: u64,
    pub raw: SendStats,
    /// `None` without a truth publisher.
    pub truth: Option<SendStats>,
    /// Mid-run waits of an as-fast run for a raw subscriber to come back, and their total [ms].
    pub raw_rejoin_waits: u64,
    pub raw_rejoin_wait_ms: u64,
    pub tick_found_data: u64,
}

/// The publisher of `raw` (and `truth`) of one run (module docs).
pub struct PacedPublisher<'a> {
    process: &'static str,
    bus: Bus,
    raw: Sender<RawSample>,
    truth: Option<Sender<TruthSample>>,
    /// The estimator's estimates, to know at the end when the run's last sample has been used ([`linger`]).
    estimates: Receiver<Estimate>,
    /// The run's last cycle: its estimate ends the wait too (an estimator that missed the last samples closes
    /// it without them).
    last_cycle: u64,
    rejoin: Rejoin,
    wait_subscribers: usize,
    instance: u64,
    speed: f64,
    /// Wall-clock origin of simulated time 0 (moved back on resume so pacing continues where it stopped).
    start_ns: u64,
    samples_per_cycle: u64,
    checkpoints: Checkpoints<'a>,
    publishing: runtime::Publishing,
    published: u64,
}

impl<'a> PacedPublisher<'a> {
    /// Opens the bus as `process`, the `raw` publisher (and `truth`'s with `with_truth`), waits for the
    /// subscribers and sets the pacing's origin for a start at `resume` (from [`resume_point`]).
    pub fn open(
        process: &'static str,
        scenario: &'a Scenario,
        bus_config: BusConfig,
        resume: ResumePoint,
        options: &PublishOptions,
        with_truth: bool,
    ) -> anyhow::Result<PacedPublisher<'a>> {
        let speed = options.speed.unwrap_or(scenario.run().speed);
        let backpressure = if speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
        let bus = Bus::open(bus_config, process)?;
        let raw = bus.publisher(services::RAW, backpressure)?;
        let truth = if with_truth { Some(bus.publisher(services::TRUTH, backpressure)?) } else { None };
        wait_for_subscribers(process, &raw, bus.stop(), options.wait_subscribers, options.wait_timeout)?;
        let estimates = bus.subscriber(services::ESTIMATE)?;
        let resume_t_s = scenario.sample_time_s(resume.checkpoint.next_seq);
        let start_ns = monotonic_ns().saturating_sub(if speed > 0.0 { (resume_t_s / speed * 1e9) as u64 } else { 0 });
        Ok(PacedPublisher {
            process,
            bus,
            raw,
            truth,
            estimates,
            last_cycle: scenario.cycle_count() - 1,
            rejoin: Rejoin::default(),
            wait_subscribers: options.wait_subscribers,
            instance: instance_id(),
            speed,
            start_ns,
            samples_per_cycle: ((scenario.run().cycle_s * scenario.run().rate_hz).round() as u64).max(1),
            checkpoints: Checkpoints {
                run_dir: resume.run_dir,
                process,
                path: resume.path,
                scenario,
                last: Instant::now(),
            },
            publishing: runtime::Publishing::new(process),
            published: 0,
        })
    }

    /// This start's `sensor_instance`.
    pub fn instance(&self) -> u64 {
        self.instance
    }

    /// Simulated seconds per wall second (0: as fast as possible).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    pub fn stop_requested(&self) -> bool {
        self.bus.stop_requested()
    }

    /// Publishes `payload` (all but its stamps and `sensor_instance`, set here) when it is due, then the
    /// truth `truth()` gives (stamped after raw: raw is the latency path); checkpoints at a cycle end and
    /// every [`CHECKPOINT_EVERY`].
    pub fn publish(
        &mut self,
        mut payload: RawSample,
        truth: impl FnOnce() -> TruthSample,
    ) -> anyhow::Result<Published> {
        runtime::heartbeat::beat();
        if self.bus.stop_requested() {
            return Ok(Published::Stopped);
        }
        let intended_ns = if self.speed > 0.0 { self.start_ns + (payload.t_s / self.speed * 1e9) as u64 } else { 0 };
        if self.speed > 0.0 && !sleep_until(self.bus.stop(), intended_ns)? {
            return Ok(Published::Stopped);
        }
        payload.sensor_instance = self.instance;
        payload.origin_ns = monotonic_ns();
        payload.intended_ns = if self.speed > 0.0 { intended_ns } else { payload.origin_ns };
        if self.speed == 0.0 {
            self.rejoin.check(self.process, &self.raw, self.bus.stop(), self.wait_subscribers)?;
        }
        self.raw.send(payload)?;
        if let Some(t) = &self.truth {
            t.send(truth())?;
        }
        self.published += 1;
        self.publishing.published();
        let next_seq = payload.seq + 1;
        let cycle_end = next_seq.is_multiple_of(self.samples_per_cycle);
        if cycle_end || self.checkpoints.last.elapsed() >= CHECKPOINT_EVERY {
            self.checkpoints.save(next_seq, false)?;
        }
        Ok(if cycle_end { Published::CycleEnd } else { Published::Sent })
    }

    /// The end of the run: notifies what is delivered, says in the status that the run was sent to its end
    /// ([`SensorStatus::finished`]), waits for the estimate of `last_seq` (or of the run's last cycle) when
    /// the run `reached_end` and has consumers ([`linger`]), writes the last checkpoint (`next_seq`); whether
    /// the run is finished (its end reached and no stop requested).
    pub fn finish(&mut self, reached_end: bool, last_seq: Option<u64>, next_seq: u64) -> anyhow::Result<bool> {
        // Nothing delivered stays un-notified while the last files are written.
        self.raw.flush()?;
        if let Some(t) = &self.truth {
            t.flush()?;
        }
        let finished = reached_end && !self.bus.stop_requested();
        if finished {
            // A consumer that missed the last samples (its buffer was full) closes what is open on this.
            self.checkpoints.announce_end(next_seq)?;
        }
        if let Some(last_seq) = last_seq.filter(|_| finished && self.wait_subscribers > 0) {
            linger(self, last_seq)?;
        }
        self.checkpoints.save(next_seq, finished)?;
        Ok(finished)
    }

    /// What it sent so far.
    pub fn counts(&self) -> PublishedCounts {
        PublishedCounts {
            samples_published: self.published,
            raw: self.raw.stats(),
            truth: self.truth.as_ref().map(Sender::stats),
            raw_rejoin_waits: self.rejoin.waits,
            raw_rejoin_wait_ms: self.rejoin.wait_ms,
            tick_found_data: self.bus.tick_found_data(),
        }
    }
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
    fn check(&mut self, process: &str, raw: &Sender<RawSample>, stop: &Stop, expected: usize) -> anyhow::Result<()> {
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
            process,
            "raw has {connected} of {expected} subscribers mid-run (a consumer restarting?): waiting up to {REJOIN_WAIT:?} before publishing on"
        );
        // Wake the consumers that are there, so what they hold is not left un-notified meanwhile.
        raw.flush()?;
        let back = wait_for_subscribers(process, raw, stop, expected, REJOIN_WAIT)?;
        let waited = started.elapsed();
        self.waits += 1;
        self.wait_ms += waited.as_millis() as u64;
        self.gave_up = !back;
        if back {
            log!(process, "raw has its {expected} subscribers again after {:.1} ms", waited.as_secs_f64() * 1e3);
        }
        Ok(())
    }
}

/// After the last sample: stays until the estimate of sample `last_seq` or of the run's last cycle has been
/// published (or [`LINGER_MAX`], or a stop request), delivering raw's history to a subscriber that (re)joins meanwhile
/// (a restarted estimator), so an estimator killed near the end still gets the run's last samples.
fn linger(p: &PacedPublisher<'_>, last_seq: u64) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut waiter = p.bus.waiter(&[&p.estimates])?;
    loop {
        runtime::heartbeat::beat();
        let mut done = false;
        p.estimates.drain(|e| done |= e.last_raw_seq >= last_seq || e.cycle >= p.last_cycle)?;
        if done {
            return Ok(());
        }
        if p.bus.stop_requested() || started.elapsed() >= LINGER_MAX {
            log!(
                p.process,
                "no estimate of the last sample (seq {last_seq}) within {:.1} s after publishing it; not waiting longer",
                started.elapsed().as_secs_f64()
            );
            return Ok(());
        }
        // A (re)joined subscriber gets the history now (raw has no more sends to do it).
        p.raw.update_connections()?;
        if p.raw.subscriber_count() < p.wait_subscribers {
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
    process: &str,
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
            log!(process, "only {connected} of {expected} raw subscribers after {timeout:?}; publishing anyway");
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
