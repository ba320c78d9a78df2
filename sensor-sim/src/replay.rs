//! `sensor-sim replay`: a recorded raw stream as the pipeline's source. It publishes the samples of a raw
//! record (`records/raw-NNN.arrow`, written by a recorder with `[record] raw = "all"`; `records::arrow_raw`)
//! on `raw` exactly as recorded, and publishes no `truth` (run the recorder with `--no-truth`).
//!
//! - Same publisher as `sensor-sim run` (`protocol::Bus`): it waits for the raw subscribers (the attach
//!   handshake included), wakes the batch receivers, blocks on a full subscriber in as-fast runs (nothing is
//!   lost) and paces by `speed` otherwise (sample k due at start + t_k/speed, stamped `intended_ns`).
//! - Every field of a sample is published as recorded but the stamps (`origin_ns`, `intended_ns`: taken now, so
//!   latency is measured) and `sensor_instance` (one per replay start). The values are bit for bit those of the
//!   original run, so the estimator, supervisor and compensator compute the same estimates and modes.
//! - The record is checked before anything is published (a bad record is a configuration error, exit 2): every
//!   file readable as a raw record, every `seq` < the scenario's sample count and its `t_s` = seq / rate_hz of
//!   the scenario (to 1e-9 relative), naming file, row, seq and value otherwise. A `seq` not above the last one
//!   published (a record continued after a restart) is skipped and counted (`skipped` in the stats).
//! - Restart: `DIR/checkpoints/replay.json` holds the next `seq` to publish (written at every cycle end and
//!   every [`CHECKPOINT_EVERY`]); a restarted replay skips what was published before it (at least once: the
//!   consumers drop the duplicates).
//! - `DIR/stats/replay.json`: rows in the record, samples published, skipped, the raw sender's counts.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use protocol::payloads::RawSample;
use protocol::{Backpressure, Bus, BusConfig, monotonic_ns, services};
use runtime::{RunDir, load_checkpoint, log, save_checkpoint};
use scenario::Scenario;
use serde::Serialize;

use sensor_sim::publish::{CHECKPOINT_EVERY, SensorCheckpoint, instance_id, sleep_until};

/// Process name on the bus, in log lines and of the checkpoint, status and stats files.
pub const PROCESS: &str = "replay";

/// Options of `sensor-sim replay` beyond the common ones.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The raw record: files `raw-NNN.arrow` or directories holding them (in start order), in this order.
    pub records: Vec<PathBuf>,
    /// Subscribers of `raw` to wait for before publishing (estimator, compensator, recorder).
    pub wait_subscribers: usize,
    /// Give up waiting for them after this long and publish anyway.
    pub wait_timeout: Duration,
    /// Override the scenario's speed (simulated seconds per wall second; 0 = as fast as possible).
    pub speed: Option<f64>,
}

/// A record that cannot be replayed against the scenario (a configuration error: nothing was published).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A path given to `--record` holds no raw record.
    #[error("{path}: no raw record (expected raw-NNN.arrow files, written with [record] raw = \"all\")")]
    NoRecord {
        /// The path given.
        path: PathBuf,
    },
    /// A file cannot be read as a raw record.
    #[error("cannot read the raw record: {0}")]
    Read(#[source] records::RecordError),
    /// A sample that does not belong to the scenario's run.
    #[error("{path}: row {row}: seq {seq}: {message}")]
    Sample {
        /// The record file.
        path: PathBuf,
        /// 0-based row in that file.
        row: u64,
        /// The sample's `seq`.
        seq: u64,
        /// What is wrong.
        message: String,
    },
}

/// DIR/stats/replay.json (rewritten at every cycle end and at the end).
#[derive(Debug, Serialize)]
struct Stats {
    /// Rows in the record files.
    record_rows: u64,
    /// Distinct samples the record holds for this run (rows not skipped).
    record_samples: u64,
    samples_published: u64,
    /// Rows skipped: `seq` not above the last one published (a restart of this replay or a continued record).
    skipped: u64,
    raw_sent: u64,
    raw_retries: u64,
    raw_undelivered: u64,
    /// `tick_found_data` always 0: the replay waits in no [`protocol::Waiter`].
    #[serde(flatten)]
    figures: runtime::ProcessFigures,
}

/// What the check of the record found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordCheck {
    /// The record files, in order.
    pub files: Vec<PathBuf>,
    /// Rows in them.
    pub rows: u64,
    /// Rows with a `seq` above every earlier one (what a replay from the start publishes).
    pub samples: u64,
    /// Sequence numbers below the largest one that the record does not hold (lost by the recording run).
    pub gaps: u64,
}

/// The record files of `paths`: a file as given, a directory as its `raw-NNN.arrow` files in order.
pub fn record_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, ReplayError> {
    let mut out = Vec::new();
    for path in paths {
        if path.is_dir() {
            let files = records::arrow_raw::files(path).map_err(ReplayError::Read)?;
            if files.is_empty() {
                return Err(ReplayError::NoRecord { path: path.clone() });
            }
            out.extend(files);
        } else if path.is_file() {
            out.push(path.clone());
        } else {
            return Err(ReplayError::NoRecord { path: path.clone() });
        }
    }
    if out.is_empty() {
        return Err(ReplayError::NoRecord { path: PathBuf::from("(no --record given)") });
    }
    Ok(out)
}

/// Reads the whole record once (one batch in memory) and checks every row against `scenario` (see the module
/// docs).
pub fn check_record(scenario: &Scenario, files: &[PathBuf]) -> Result<RecordCheck, ReplayError> {
    let mut check = RecordCheck { files: files.to_vec(), ..RecordCheck::default() };
    let mut last: Option<u64> = None;
    for path in files {
        let mut row = 0u64;
        let mut bad: Option<ReplayError> = None;
        records::arrow_raw::read(path, &mut |raw| {
            if bad.is_none() {
                bad = check_sample(scenario, path, row, &raw).err();
                if last.is_none_or(|l| raw.seq > l) {
                    check.samples += 1;
                    last = Some(raw.seq);
                }
            }
            row += 1;
        })
        .map_err(ReplayError::Read)?;
        if let Some(e) = bad {
            return Err(e);
        }
        check.rows += row;
    }
    check.gaps = last.map_or(0, |l| l + 1 - check.samples);
    Ok(check)
}

/// One row against the scenario: `seq` inside the run, `t_s` = `scenario.sample_time_s(seq)` to 1e-9 relative.
fn check_sample(scenario: &Scenario, path: &Path, row: u64, raw: &RawSample) -> Result<(), ReplayError> {
    let bad = |message: String| Err(ReplayError::Sample { path: path.to_path_buf(), row, seq: raw.seq, message });
    if raw.seq >= scenario.sample_count() {
        return bad(format!(
            "beyond the scenario's run ({} samples: {}); replay with the recorded run's scenario (DIR/scenario.toml)",
            scenario.sample_count(),
            scenario.origin()
        ));
    }
    let t_s = scenario.sample_time_s(raw.seq);
    if !raw.t_s.is_finite() || (raw.t_s - t_s).abs() > 1e-9 * t_s.abs().max(1.0) {
        return bad(format!(
            "t_s {} but the scenario ({}) puts this sample at {t_s} s (another rate_hz?)",
            raw.t_s,
            scenario.origin()
        ));
    }
    Ok(())
}

/// Replays the record until it ends or a stop is requested.
pub fn run(
    scenario: &Scenario,
    bus_config: BusConfig,
    run_dir: &RunDir,
    options: &ReplayOptions,
) -> anyhow::Result<()> {
    run_dir.create()?;
    // Memory flat with the record's length (see the function).
    records::arrow_raw::return_batch_memory_to_the_system();
    let files = record_files(&options.records)?;
    let started = Instant::now();
    let check = check_record(scenario, &files)?;
    log!(
        PROCESS,
        "record {}: {} rows, {} samples of {} in the scenario, {} missing below the last (checked in {:.2} s)",
        files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
        check.rows,
        check.samples,
        scenario.sample_count(),
        check.gaps,
        started.elapsed().as_secs_f64()
    );
    let checkpoint_path = run_dir.checkpoint(PROCESS);
    let checkpoint: SensorCheckpoint =
        load_checkpoint(&checkpoint_path)?.unwrap_or(SensorCheckpoint { next_seq: 0, finished: false, next_t_s: 0.0 });
    if checkpoint.finished {
        log!(PROCESS, "{}: the record was already replayed to its end; nothing to do", checkpoint_path.display());
        return Ok(());
    }
    let speed = options.speed.unwrap_or(scenario.run().speed);
    let backpressure = if speed > 0.0 { Backpressure::Discard } else { Backpressure::Block };
    let bus = Bus::open(bus_config, PROCESS)?;
    let raw = bus.publisher(services::RAW, backpressure)?;
    if !raw.wait_for_subscribers(options.wait_subscribers, options.wait_timeout)? && !bus.stop_requested() {
        log!(
            PROCESS,
            "only {} of {} raw subscribers after {:?}; publishing anyway",
            raw.subscriber_count(),
            options.wait_subscribers,
            options.wait_timeout
        );
    }
    let instance = instance_id();
    let samples_per_cycle = ((scenario.run().cycle_s * scenario.run().rate_hz).round() as u64).max(1);
    let resume_t_s = scenario.sample_time_s(checkpoint.next_seq);
    let start_ns = monotonic_ns().saturating_sub(if speed > 0.0 { (resume_t_s / speed * 1e9) as u64 } else { 0 });
    log!(
        PROCESS,
        "publishing from seq {} (t = {resume_t_s} s), speed {speed}, instance {instance:016x}, no truth",
        checkpoint.next_seq
    );

    let checkpoint_at =
        |seq: u64, finished: bool| SensorCheckpoint { next_seq: seq, finished, next_t_s: scenario.sample_time_s(seq) };
    let mut state = Progress { next_seq: checkpoint.next_seq, published: 0, skipped: 0, stopped: false };
    let mut last_checkpoint = Instant::now();
    let mut publishing = runtime::Publishing::new(PROCESS);
    let mut failure: Option<anyhow::Error> = None;
    let save_stats = |state: &Progress| -> anyhow::Result<()> {
        let s = raw.stats();
        let stats = Stats {
            record_rows: check.rows,
            record_samples: check.samples,
            samples_published: state.published,
            skipped: state.skipped,
            raw_sent: s.sent,
            raw_retries: s.retries,
            raw_undelivered: s.undelivered,
            figures: runtime::ProcessFigures::now(bus.tick_found_data()),
        };
        save_checkpoint(&run_dir.stats(PROCESS), &stats)?;
        Ok(())
    };
    for path in &files {
        let mut publish = |sample: RawSample| -> anyhow::Result<()> {
            if state.stopped {
                return Ok(());
            }
            if bus.stop_requested() {
                state.stopped = true;
                return Ok(());
            }
            if sample.seq < state.next_seq {
                state.skipped += 1;
                return Ok(());
            }
            let intended_ns = if speed > 0.0 { start_ns + (sample.t_s / speed * 1e9) as u64 } else { 0 };
            if speed > 0.0 && !sleep_until(bus.stop(), intended_ns)? {
                state.stopped = true;
                return Ok(());
            }
            let mut payload = RawSample { sensor_instance: instance, _pad: [0; 7], ..sample };
            payload.origin_ns = monotonic_ns();
            payload.intended_ns = if speed > 0.0 { intended_ns } else { payload.origin_ns };
            raw.send(payload)?;
            state.published += 1;
            state.next_seq = sample.seq + 1;
            publishing.published();
            let cycle_end = state.next_seq.is_multiple_of(samples_per_cycle);
            if cycle_end || last_checkpoint.elapsed() >= CHECKPOINT_EVERY {
                save_checkpoint(&checkpoint_path, &checkpoint_at(state.next_seq, false))?;
                last_checkpoint = Instant::now();
            }
            if cycle_end {
                save_stats(&state)?;
            }
            Ok(())
        };
        records::arrow_raw::read(path, &mut |sample| {
            if failure.is_none()
                && let Err(e) = publish(sample)
            {
                failure = Some(e);
            }
        })
        .map_err(ReplayError::Read)?;
        if let Some(e) = failure.take() {
            return Err(e);
        }
        if state.stopped {
            break;
        }
    }
    raw.flush()?;
    let finished = !state.stopped && !bus.stop_requested();
    save_checkpoint(&checkpoint_path, &checkpoint_at(state.next_seq, finished))?;
    save_stats(&state)?;
    log!(
        PROCESS,
        "{} after {} samples in {:.2} s (next seq {}, {} rows skipped); raw sender: {:?}",
        if finished { "finished" } else { "stopped" },
        state.published,
        started.elapsed().as_secs_f64(),
        state.next_seq,
        state.skipped,
        raw.stats()
    );
    Ok(())
}

/// Where the replay is.
struct Progress {
    /// The next `seq` it may publish (one above the last published).
    next_seq: u64,
    published: u64,
    skipped: u64,
    stopped: bool,
}
