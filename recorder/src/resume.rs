//! Surviving a restart: the launcher respawns a recorder that died, and the new one carries on with the same
//! run instead of truncating it.
//!
//! At its start the recorder writes `DIR/checkpoints/recorder.json` ([`RecorderCheckpoint`]) with the prefix,
//! the scenario and `finished: false`, and sets `finished: true` (and `complete`) once the summary is written.
//! The launcher clears the checkpoints of a new launch, so a start finds a checkpoint of its scenario only when
//! an earlier recorder of the same run died (unfinished) or the run was stopped and is continued with
//! `--resume` (finished, incomplete; under a new prefix): it then reads its records back ([`restore`]) — the nav record (streamed: `nav-*.arrow`, repaired first if
//! its recorder was killed before the footer, or `nav.csv`), `cycles.csv`, `modes.csv` and the latency histograms
//! saved at the last cycle end — appends to the CSV files and writes a new Arrow file `nav-NNN.arrow`. Anything
//! else (no checkpoint, another scenario, a complete run) starts the records anew.
//!
//! What a restart cannot restore exactly: raw and truth samples are not recorded, so those of the restored nav
//! rows count as received; latency measured after the last cycle end before the crash is lost; an Arrow record
//! loses the rows not yet written as a batch (≤ `records::arrow_nav::FLUSH_INTERVAL` of wall time); with
//! `[record] nav = "every:N"` or `"none"` only the recorded rows are restored, so the summary under-counts the
//! samples before the restart. Samples that
//! arrived while no recorder ran show up as `lost` / `nav_missing`, so such a run is not complete.

use std::path::{Path, PathBuf};

use runtime::{LatencyHistogram, RunDir};
use serde::{Deserialize, Serialize};

use crate::error::RecorderError;
use crate::recorder::{Expected, Recorder};
use crate::sink::Sink;

/// Name of the recorder's checkpoint (`DIR/checkpoints/recorder.json`).
pub const CHECKPOINT: &str = "recorder";

/// What the recorder checkpoints: enough to tell a restart within the same run from a new run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecorderCheckpoint {
    /// The iceoryx2 prefix of the pipeline.
    pub prefix: String,
    /// The scenario file as given.
    pub scenario: String,
    /// What the run expects.
    pub samples: u64,
    /// Cycles the run expects.
    pub cycles: u64,
    /// Starts of the recorder in this run so far (1 = no restart).
    pub starts: u32,
    /// Whether the summary has been written.
    pub finished: bool,
    /// Whether that summary was of a complete run (every sample and cycle recorded).
    #[serde(default)]
    pub complete: bool,
}

impl RecorderCheckpoint {
    /// Whether a recorder starting with (`scenario`, `expected`) continues the run of this checkpoint: the
    /// same run, not complete (a restart within the launch, or a stopped run continued by `--resume`).
    pub fn continues(&self, scenario: &str, expected: Expected) -> bool {
        !(self.finished && self.complete)
            && self.scenario == scenario
            && self.samples == expected.samples
            && self.cycles == expected.cycles
    }
}

/// Reads the checkpoint of `run_dir`, `None` when absent. A corrupt one is an error naming the file.
pub fn load(run_dir: &RunDir) -> Result<Option<RecorderCheckpoint>, RecorderError> {
    runtime::load_checkpoint(&run_dir.checkpoint(CHECKPOINT)).map_err(|e| checkpoint_error(run_dir, e))
}

/// Writes the checkpoint of `run_dir` atomically.
pub fn save(run_dir: &RunDir, checkpoint: &RecorderCheckpoint) -> Result<(), RecorderError> {
    runtime::save_checkpoint(&run_dir.checkpoint(CHECKPOINT), checkpoint).map_err(|e| checkpoint_error(run_dir, e))
}

fn checkpoint_error(run_dir: &RunDir, e: runtime::CheckpointError) -> RecorderError {
    RecorderError::checkpoint(&run_dir.checkpoint(CHECKPOINT), std::io::ErrorKind::InvalidData)(e)
}

/// What [`restore`] read back.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Restored {
    /// Nav rows.
    pub nav: usize,
    /// Estimates.
    pub cycles: usize,
    /// Mode commands.
    pub modes: usize,
}

/// What [`repair_nav`] found: the nav record's files, and the files it rewrote with the rows each kept.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EarlierNav {
    /// The nav record files of the earlier starts, in order.
    pub files: Vec<PathBuf>,
    /// Arrow files (nav and raw records) that had no footer and were rewritten, with their rows.
    pub repaired: Vec<(PathBuf, u64)>,
}

/// Prepares the nav record of an earlier start in `records` for reading back: Arrow files without a footer
/// (their recorder was killed) are rewritten as valid files ([`records::arrow_nav::repair`]). Call it before the new
/// start creates its own file.
pub fn repair_nav(records: &Path) -> Result<EarlierNav, RecorderError> {
    let mut repaired = Vec::new();
    for path in records::arrow_nav::files(records)? {
        if let Some(rows) = records::arrow_nav::repair(&path)? {
            repaired.push((path, rows));
        }
    }
    // The raw record too (it is not read back, but a replay reads it): the new start writes the next file.
    for path in records::arrow_raw::files(records)? {
        if let Some(rows) = records::arrow_raw::repair(&path)? {
            repaired.push((path, rows));
        }
    }
    Ok(EarlierNav { files: records::nav_reader::record_files(records)?, repaired })
}

/// Feeds the records of an earlier start in `run_dir` into `recorder` (see the module docs): the nav rows of
/// `nav_files` (from [`repair_nav`]), streamed, and `cycles.csv`, `modes.csv`. Missing files count as empty; a
/// torn last line is skipped.
pub fn restore<S: Sink>(
    recorder: &mut Recorder<S>,
    run_dir: &RunDir,
    nav_files: &[PathBuf],
) -> Result<Restored, RecorderError> {
    let nav = records::nav_reader::read_files(nav_files, |row| recorder.restore_nav(&row))?.rows as usize;
    let mut restored = Restored { nav, ..Restored::default() };
    let records = run_dir.file("records");
    for row in records::read_cycles(&records)?.unwrap_or_default() {
        recorder.restore_estimate(&row.estimate());
        restored.cycles += 1;
    }
    for row in records::read_modes(&records)?.unwrap_or_default() {
        recorder.restore_mode(&row.command());
        restored.modes += 1;
    }
    let latencies = recorder.latencies_mut();
    for (hop, histogram) in [
        (records::Hop::RawToNav, &mut latencies.raw_to_nav),
        (records::Hop::RawToNavIntended, &mut latencies.raw_to_nav_intended),
        (records::Hop::RawToRecorder, &mut latencies.raw_to_recorder),
        (records::Hop::NavToRecorder, &mut latencies.nav_to_recorder),
    ] {
        let path = run_dir.latency(hop.stem());
        if let Some(saved) = LatencyHistogram::load(&path).map_err(RecorderError::io(&path))? {
            histogram.add(&saved);
        }
    }
    Ok(restored)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::tests::{estimate, nav, raw, truth};
    use crate::sink::RecordSink;
    use model::Mode;
    use protocol::payloads::{Estimate, ModeCommand, PARAM_COUNT};
    use records::nav_csv::NAV_CSV;
    use records::{CycleRow, MODES_CSV};
    use scenario::{NavSelection, Record, RecordFormat};

    /// A recorder that dies after half a run and one that continues it from the records: the second one's
    /// counts, errors, cycles and commands are those of an uninterrupted recorder (raw latency aside), and its
    /// nav record holds the same rows. With Arrow the dead recorder's file has no footer (repaired at the
    /// restart); with CSV its last line is torn (cut off).
    fn a_restarted_recorder_continues(format: RecordFormat) {
        let dir = std::env::temp_dir().join(format!("recorder-resume-{format}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let run_dir = RunDir::new(&dir);
        run_dir.create().unwrap();
        let record = Record { nav: NavSelection::All, format, ..Record::default() };
        let expected = Expected { samples: 20, cycles: 2, duration_s: 20.0 };
        let command = ModeCommand { seq: 1, mode: Mode::Reduced.wire(), monitored_param: 1, ..ModeCommand::default() };
        let feed = |r: &mut Recorder<RecordSink>, seqs: std::ops::Range<u64>| {
            for seq in seqs {
                r.on_raw(&raw(seq), 1_000_000 * seq + 1000).unwrap();
                if seq != 7 {
                    r.on_truth(&truth(seq)).unwrap();
                }
                r.on_nav(&nav(seq), 1_000_000 * seq + 2000).unwrap();
            }
        };

        let mut reference = Recorder::new(expected, RecordSink::create(&dir.join("reference"), record).unwrap());
        feed(&mut reference, 0..20);
        reference.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        reference.on_mode(&command).unwrap();
        reference.on_estimate(&estimate(1, Mode::Reduced, 1)).unwrap();
        reference.finish().unwrap();

        let records = dir.join("records");
        let mut sink = RecordSink::create(&records, record).unwrap();
        sink.set_arrow_flush_interval(std::time::Duration::ZERO); // every flush writes its rows as a batch
        let mut first = Recorder::new(expected, sink);
        feed(&mut first, 0..10);
        first.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        first.on_mode(&command).unwrap();
        first.flush().unwrap();
        drop(first); // killed: no footer
        if format == RecordFormat::Csv {
            // The crash tore the last line.
            let nav_path = run_dir.record(NAV_CSV);
            let mut text = std::fs::read_to_string(&nav_path).unwrap();
            text.push_str("10,10,0,");
            std::fs::write(&nav_path, text).unwrap();
        }

        let EarlierNav { files: nav_files, repaired } = repair_nav(&records).unwrap();
        assert_eq!(repaired.len(), usize::from(format == RecordFormat::Arrow), "{repaired:?}");
        let mut second = Recorder::new(expected, RecordSink::append(&records, record).unwrap());
        let restored = restore(&mut second, &run_dir, &nav_files).unwrap();
        assert_eq!(restored, Restored { nav: 10, cycles: 1, modes: 1 });
        feed(&mut second, 10..20);
        second.on_mode(&command).unwrap(); // history delivers the latest command again
        second.on_estimate(&estimate(1, Mode::Reduced, 1)).unwrap();
        assert!(second.is_complete());
        second.finish().unwrap();

        let (a, b) = (reference.counts(), second.counts());
        assert_eq!((b.raw, b.truth, b.nav, b.lost, b.degraded, b.nav_without_truth), (a.raw, a.truth, a.nav, 0, 2, 1));
        assert_eq!(b.estimates, 2);
        let (ra, rb) = (reference.compensated().report(), second.compensated().report());
        assert_eq!((ra.samples, ra.position_max_m), (rb.samples, rb.position_max_m));
        assert!((ra.position_rms_m - rb.position_rms_m).abs() < 1e-12);
        assert_eq!(second.commands()[&1].monitored_param, 1);
        assert_eq!(second.estimates()[&0].mode, Mode::Full.wire());
        assert_eq!(second.decimation(), reference.decimation(), "the pictures' data is restored too");

        let key = |r: &records::NavRow| (r.nav.seq, r.truth.is_some(), r.compensated_error_position_m().to_bits());
        let reference_rows: Vec<_> =
            records::nav_reader::nav_rows(&dir.join("reference")).unwrap().iter().map(key).collect();
        let resumed_rows: Vec<_> = records::nav_reader::nav_rows(&records).unwrap().iter().map(key).collect();
        assert_eq!(resumed_rows, reference_rows, "the continued nav record equals an uninterrupted one");
        if format == RecordFormat::Csv {
            let reference_nav = std::fs::read_to_string(dir.join("reference").join(NAV_CSV)).unwrap();
            let resumed_nav = std::fs::read_to_string(run_dir.record(NAV_CSV)).unwrap();
            assert_eq!(resumed_nav, reference_nav, "the appended nav.csv equals an uninterrupted one");
        } else {
            assert_eq!(records::arrow_nav::files(&records).unwrap().len(), 2, "one file per recorder start");
        }
        assert_eq!(std::fs::read_to_string(run_dir.record(MODES_CSV)).unwrap().lines().count(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_restarted_recorder_continues_its_csv_record() {
        a_restarted_recorder_continues(RecordFormat::Csv);
    }

    #[test]
    fn a_restarted_recorder_continues_its_arrow_record() {
        a_restarted_recorder_continues(RecordFormat::Arrow);
    }

    /// What the loop warnings need of an estimate survives `cycles.csv`: the solve status, the refusal and
    /// prior-reset flags, the meters in use, the rank and the valid unobservable combinations.
    #[test]
    fn cycles_csv_keeps_what_the_loop_warnings_need() {
        let mut e = Estimate {
            solve_status: protocol::payloads::SOLVE_STATUS_UNOBSERVABLE,
            mode_refused: 1,
            prior_reset: 1,
            rank: 2,
            n_unobservable: 1,
            meters_in_use: 0b011,
            sigma: [f64::INFINITY; PARAM_COUNT],
            ..estimate(4, Mode::Reduced, 3)
        };
        e.unobservable[3] = 1.0;
        e.unobservable[4] = 6_371_000.0;
        e.unobservable[PARAM_COUNT] = 5.0; // beyond n_unobservable: not written
        let dir = std::env::temp_dir().join(format!("recorder-cycles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        records::table::write_table(&dir, &[CycleRow::of(&e)]).unwrap();
        let back = records::read_cycles(&dir).unwrap().unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(back.len(), 1);
        let b = back[0].estimate();
        assert_eq!(
            (b.solve_status, b.mode_refused, b.prior_reset, b.rank, b.n_unobservable, b.meters_in_use),
            (e.solve_status, 1, 1, 2, 1, 0b011)
        );
        let mut expected = e.unobservable;
        expected[PARAM_COUNT] = 0.0;
        assert_eq!(b.unobservable, expected);
        assert_eq!(
            analysis::loop_check::no_solution_reason(&b),
            analysis::loop_check::no_solution_reason(&e),
            "the same reason after a restart"
        );
    }

    #[test]
    fn only_an_incomplete_run_of_the_same_scenario_continues() {
        let expected = Expected { samples: 5, cycles: 1, duration_s: 5.0 };
        let cp = RecorderCheckpoint {
            prefix: "p".into(),
            scenario: "s.toml".into(),
            samples: 5,
            cycles: 1,
            starts: 1,
            finished: false,
            complete: false,
        };
        assert!(cp.continues("s.toml", expected));
        assert!(!cp.continues("t.toml", expected));
        assert!(!cp.continues("s.toml", Expected { samples: 6, cycles: 1, duration_s: 6.0 }));
        let stopped = RecorderCheckpoint { finished: true, prefix: "q".into(), ..cp.clone() };
        assert!(stopped.continues("s.toml", expected), "a stopped run continued by --resume");
        assert!(!RecorderCheckpoint { finished: true, complete: true, ..cp }.continues("s.toml", expected));
    }
}
