//! `sensor-sim replay`: a recorded raw stream as the pipeline's source. It publishes the samples of a raw
//! record (`records/raw-NNN.arrow`, written by a recorder with `[record] raw = "all"`; `records::arrow_raw`)
//! on `raw` exactly as recorded, and publishes no `truth` (run the recorder with `--no-truth`).
//!
//! - Same paced publisher as `sensor-sim run` ([`crate::paced`]): it waits for the raw subscribers, wakes the
//!   batch receivers, blocks on a full subscriber in as-fast runs (nothing is lost; a raw subscriber gone
//!   mid-run is waited for, [`crate::paced::REJOIN_WAIT`]) and paces by `speed` otherwise (sample k due at
//!   start + t_k/speed, stamped `intended_ns`); after the last sample it waits for its estimate
//!   ([`crate::paced::LINGER_MAX`]).
//! - Every field of a sample is published as recorded but the stamps (`origin_ns`, `intended_ns`: taken now, so
//!   latency is measured) and `sensor_instance` (one per replay start). The values are bit for bit those of the
//!   original run, so the estimator, supervisor and compensator compute the same estimates and modes.
//! - The record is checked before anything is published (a bad record is a configuration error, exit 2): every
//!   file readable as a raw record, every `seq` < the scenario's sample count and its `t_s` = seq / rate_hz of
//!   the scenario (to 1e-9 relative), naming file, row, seq and value otherwise. A `seq` not above the last one
//!   published (a record continued after a restart) is skipped and counted (`skipped` in the stats).
//! - Restart: `DIR/checkpoints/replay.json` holds the next `seq` to publish (written at every cycle end and
//!   every [`crate::paced::CHECKPOINT_EVERY`]); a restarted replay skips what was published before it (at least once: the
//!   consumers drop the duplicates).
//! - `DIR/stats/replay.json`: rows in the record, samples published, skipped, the raw sender's counts and its
//!   mid-run waits.

use std::path::{Path, PathBuf};
use std::time::Instant;

use protocol::BusConfig;
use protocol::payloads::{RawSample, TruthSample};
use runtime::{RunDir, log, save_checkpoint};
use scenario::Scenario;
use serde::Serialize;

use crate::paced::{self, PacedPublisher, PublishOptions, Published, PublishedCounts};

/// Process name on the bus, in log lines and of the checkpoint, status and stats files.
pub const PROCESS: &str = "replay";

/// Options of `sensor-sim replay` beyond the common ones.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The raw record: files `raw-NNN.arrow` or directories holding them (in start order), in this order.
    pub records: Vec<PathBuf>,
    /// How it starts and how fast it goes.
    pub publishing: PublishOptions,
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
    /// Waits of an as-fast replay for a raw subscriber to come back mid-run, and their total [ms].
    raw_rejoin_waits: u64,
    raw_rejoin_wait_ms: u64,
    /// `tick_found_data` always 0: the replay waits in no [`protocol::Waiter`].
    #[serde(flatten)]
    figures: runtime::ProcessFigures,
}

impl Stats {
    fn save(run_dir: &RunDir, check: &RecordCheck, progress: &Progress, counts: PublishedCounts) -> anyhow::Result<()> {
        let stats = Stats {
            record_rows: check.rows,
            record_samples: check.samples,
            samples_published: counts.samples_published,
            skipped: progress.skipped,
            raw_sent: counts.raw.sent,
            raw_retries: counts.raw.retries,
            raw_undelivered: counts.raw.undelivered,
            raw_rejoin_waits: counts.raw_rejoin_waits,
            raw_rejoin_wait_ms: counts.raw_rejoin_wait_ms,
            figures: runtime::ProcessFigures::now(counts.tick_found_data),
        };
        save_checkpoint(&run_dir.stats(PROCESS), &stats)?;
        Ok(())
    }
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
    let resume = paced::resume_point(run_dir, PROCESS)?;
    let checkpoint = resume.checkpoint;
    if checkpoint.finished {
        log!(PROCESS, "{}: the record was already replayed to its end; nothing to do", resume.path.display());
        return Ok(());
    }
    let mut publisher = PacedPublisher::open(PROCESS, scenario, bus_config, resume, &options.publishing, false)?;
    log!(
        PROCESS,
        "publishing from seq {} (t = {} s), speed {}, instance {:016x}, no truth",
        checkpoint.next_seq,
        scenario.sample_time_s(checkpoint.next_seq),
        publisher.speed(),
        publisher.instance()
    );
    let mut progress = Progress { next_seq: checkpoint.next_seq, last_seq: None, skipped: 0, stopped: false };
    for path in &files {
        progress.replay_file(path, &mut publisher, run_dir, &check)?;
        if progress.stopped {
            break;
        }
    }
    let finished = publisher.finish(!progress.stopped, progress.last_seq, progress.next_seq)?;
    let counts = publisher.counts();
    Stats::save(run_dir, &check, &progress, counts)?;
    log!(
        PROCESS,
        "{} after {} samples in {:.2} s (next seq {}, {} rows skipped); raw sender: {:?}",
        if finished { "finished" } else { "stopped" },
        counts.samples_published,
        started.elapsed().as_secs_f64(),
        progress.next_seq,
        progress.skipped,
        counts.raw
    );
    Ok(())
}

/// Where the replay is.
struct Progress {
    /// The next `seq` it may publish (one above the last published).
    next_seq: u64,
    /// The last `seq` published since this start.
    last_seq: Option<u64>,
    skipped: u64,
    stopped: bool,
}

impl Progress {
    /// Publishes the rows of one record file in order (skipping those at or below the last published), until
    /// its end or a stop.
    fn replay_file(
        &mut self,
        path: &Path,
        publisher: &mut PacedPublisher<'_>,
        run_dir: &RunDir,
        check: &RecordCheck,
    ) -> anyhow::Result<()> {
        let mut failure: Option<anyhow::Error> = None;
        records::arrow_raw::read(path, &mut |sample| {
            if failure.is_none()
                && let Err(e) = self.replay_row(sample, publisher, run_dir, check)
            {
                failure = Some(e);
            }
        })
        .map_err(ReplayError::Read)?;
        failure.map_or(Ok(()), Err)
    }

    /// One row: skipped, published (stats at a cycle end), or nothing once stopped.
    fn replay_row(
        &mut self,
        sample: RawSample,
        publisher: &mut PacedPublisher<'_>,
        run_dir: &RunDir,
        check: &RecordCheck,
    ) -> anyhow::Result<()> {
        if self.stopped {
            return Ok(());
        }
        if publisher.stop_requested() {
            self.stopped = true;
            return Ok(());
        }
        if sample.seq < self.next_seq {
            self.skipped += 1;
            return Ok(());
        }
        // No truth is published: the closure is never called.
        match publisher.publish(RawSample { _pad: [0; 7], ..sample }, TruthSample::zeroed)? {
            Published::Stopped => self.stopped = true,
            Published::CycleEnd => {
                self.advance(sample.seq);
                Stats::save(run_dir, check, self, publisher.counts())?;
            }
            Published::Sent => self.advance(sample.seq),
        }
        Ok(())
    }

    fn advance(&mut self, published_seq: u64) {
        self.next_seq = published_seq + 1;
        self.last_seq = Some(published_seq);
    }
}
