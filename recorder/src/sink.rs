//! The records of a run under `DIR/records/`: the per-sample nav record (Arrow IPC files `nav-NNN.arrow`, see
//! [`records::arrow_nav`], or `nav.csv`, [`records::nav_csv`]; all samples, every N-th or none, by the scenario's
//! `[record]` table), the raw record ([`records::arrow_raw`], `raw = "all"`), `cycles.csv` (one row per distinct
//! estimate) and `modes.csv` (one row per mode command), each CSV with a header line, and `estimates.jsonl`
//! (the same estimates in full, covariances included: [`records::estimate`]).
//!
//! `cycles.csv` and `estimates.jsonl` get a line per distinct estimate: an estimate received again unchanged (the
//! service history after a restart) is not written twice; a changed one for the same cycle (a re-run cycle) is.
//!
//! CSV numbers are written in Rust's shortest round-trip form, SI units as in the column names; a value that does
//! not exist (an inactive parameter) is an empty field. [`Sink`] is what the
//! [`Recorder`](crate::Recorder) writes to; [`RecordSink`] writes the files through buffered writers.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use model::{Mode, Param};
use protocol::payloads::{Estimate, ModeCommand, PARAM_COUNT, RawSample};
use scenario::{NavSelection, RawSelection, Record, RecordFormat};

use records::NavRow;
use records::arrow_nav::{self, ArrowNavWriter};
use records::arrow_raw::{self, ArrowRawWriter};
use records::estimate::{ESTIMATES_JSONL, EstimateRecord};
use records::nav_csv::{NAV_CSV, nav_header, write_nav_line};

use crate::decimate::DECIMATION_JSON;
use crate::error::RecorderError;

/// File name of the per-cycle record.
pub const CYCLES_CSV: &str = "cycles.csv";
/// File name of the mode-command record.
pub const MODES_CSV: &str = "modes.csv";
/// File name of the supervisor's per-cycle sequential-test record (read, not written, by the recorder).
pub const SPRT_CSV: &str = "sprt.csv";

/// The fixed columns of `cycles.csv`; they are followed by `estimate_NAME` (ΔF of the cycle, relative to t0),
/// `sigma_NAME` (its 1σ) for each of the eight parameters (empty where inactive), then `compensation_NAME`
/// (the cumulative compensation after the cycle), then `unobservable_1_NAME` and `unobservable_2_NAME` (the
/// weights of the unobservable combinations, empty beyond `n_unobservable`), NAME being the SI name
/// (`Param::name`). `solve_status`, `mode_refused`, `prior_reset`, `n_unobservable` and `meters_in_use` are the
/// payload's codes, so that a restarted recorder rebuilds the summary's loop warnings.
pub const CYCLE_COLUMNS: [&str; 17] = [
    "cycle",
    "t0_s",
    "t1_s",
    "mode",
    "active_mask",
    "rank",
    "n_measurements",
    "residual_chi2",
    "dof",
    "compensation_id",
    "mode_command_seq",
    "published_ns",
    "solve_status",
    "mode_refused",
    "prior_reset",
    "n_unobservable",
    "meters_in_use",
];

/// Prefixes of the weights of the first and second unobservable combination in `cycles.csv`.
pub const UNOBSERVABLE_PREFIXES: [&str; 2] = ["unobservable_1_", "unobservable_2_"];

/// Columns of `modes.csv`. `mode` is `full`/`reduced`; `monitored_param` the SI name (empty when none).
pub const MODE_COLUMNS: [&str; 11] = [
    "seq",
    "decided_at_cycle",
    "mode",
    "active_mask",
    "forget_prior",
    "monitored_param",
    "reason_code",
    "statistic",
    "threshold_low",
    "threshold_high",
    "decided_ns",
];

/// `"full"`, `"reduced"`, or `"mode<N>"` for a value the protocol does not define.
pub fn mode_name(mode: u8) -> String {
    Mode::from_wire(mode).map_or_else(|unknown| format!("mode{}", unknown.0), |m| m.name().to_string())
}

/// The header line of `cycles.csv` (without the newline).
pub fn cycles_header() -> String {
    let mut columns: Vec<String> = CYCLE_COLUMNS.iter().map(|c| c.to_string()).collect();
    for prefix in ["estimate_", "sigma_", "compensation_"].into_iter().chain(UNOBSERVABLE_PREFIXES) {
        columns.extend(Param::ALL.iter().map(|p| format!("{prefix}{}", p.name())));
    }
    columns.join(",")
}

/// The header line of `modes.csv` (without the newline).
pub fn modes_header() -> String {
    MODE_COLUMNS.join(",")
}

/// A number, or an empty field when it is not finite.
fn num(value: f64) -> String {
    if value.is_finite() { value.to_string() } else { String::new() }
}

/// One `cycles.csv` line (without the newline).
pub fn cycle_line(e: &Estimate) -> String {
    let mut fields = vec![
        e.cycle.to_string(),
        num(e.t0_s),
        num(e.t1_s),
        mode_name(e.mode),
        e.active_mask.to_string(),
        e.rank.to_string(),
        e.n_measurements.to_string(),
        num(e.residual_chi2),
        num(e.dof),
        e.compensation_id.to_string(),
        e.mode_command_seq.to_string(),
        e.published_ns.to_string(),
        e.solve_status.to_string(),
        e.mode_refused.to_string(),
        e.prior_reset.to_string(),
        e.n_unobservable.to_string(),
        e.meters_in_use.to_string(),
    ];
    let active = |i: usize, v: f64| if e.is_active(i) { num(v) } else { String::new() };
    fields.extend((0..PARAM_COUNT).map(|i| active(i, e.delta[i])));
    fields.extend((0..PARAM_COUNT).map(|i| active(i, e.sigma[i])));
    fields.extend(e.compensation.iter().map(|&v| num(v)));
    for k in 0..UNOBSERVABLE_PREFIXES.len() {
        let valid = k < usize::from(e.n_unobservable);
        fields.extend(
            (0..PARAM_COUNT).map(|i| if valid { num(e.unobservable[k * PARAM_COUNT + i]) } else { String::new() }),
        );
    }
    fields.join(",")
}

/// The SI name of `ModeCommand::monitored_param`, `None` for -1 or an index out of range.
pub fn monitored_param_name(index: i32) -> Option<&'static str> {
    usize::try_from(index).ok().and_then(Param::from_index).map(Param::name)
}

/// One `modes.csv` line (without the newline).
pub fn mode_line(c: &ModeCommand) -> String {
    [
        c.seq.to_string(),
        c.decided_at_cycle.to_string(),
        mode_name(c.mode),
        c.active_mask.to_string(),
        c.forget_prior.to_string(),
        monitored_param_name(c.monitored_param).unwrap_or("").to_string(),
        c.reason_code.to_string(),
        num(c.statistic),
        num(c.threshold_low),
        num(c.threshold_high),
        c.decided_ns.to_string(),
    ]
    .join(",")
}

/// Where the [`Recorder`](crate::Recorder) writes its records.
pub trait Sink {
    /// One joined nav sample.
    fn nav(&mut self, row: &NavRow) -> Result<(), RecorderError>;
    /// One estimate, as received.
    fn cycle(&mut self, estimate: &Estimate) -> Result<(), RecorderError>;
    /// One mode command (the first time its `seq` is seen).
    fn mode(&mut self, command: &ModeCommand) -> Result<(), RecorderError>;
    /// One raw sample (the first time its `seq` is seen); only a sink with a raw record writes it.
    fn raw(&mut self, _raw: &RawSample) -> Result<(), RecorderError> {
        Ok(())
    }
    /// Pushes what is buffered to its destination (an Arrow record: see [`ArrowNavWriter::flush`]).
    fn flush(&mut self) -> Result<(), RecorderError>;
    /// A cycle ended (an estimate arrived): everything so far goes to the files (an Arrow record writes its
    /// waiting rows as a batch), so a recorder killed later loses nothing before this cycle end.
    fn end_cycle(&mut self) -> Result<(), RecorderError> {
        self.flush()
    }
    /// Ends the records: everything written, files closed validly (an Arrow file gets its footer).
    fn finish(&mut self) -> Result<(), RecorderError> {
        self.flush()
    }
}

/// A sink that writes nothing (for tests and for replays that only need the summary).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl Sink for NullSink {
    fn nav(&mut self, _: &NavRow) -> Result<(), RecorderError> {
        Ok(())
    }
    fn cycle(&mut self, _: &Estimate) -> Result<(), RecorderError> {
        Ok(())
    }
    fn mode(&mut self, _: &ModeCommand) -> Result<(), RecorderError> {
        Ok(())
    }
    fn flush(&mut self) -> Result<(), RecorderError> {
        Ok(())
    }
}

/// One buffered file of lines: a CSV file (with its header line) or a JSON-lines file (`header` `None`).
struct LineFile {
    path: PathBuf,
    out: BufWriter<File>,
}

impl LineFile {
    fn create(path: PathBuf, header: Option<&str>) -> Result<LineFile, RecorderError> {
        let file = File::create(&path).map_err(RecorderError::io(&path))?;
        let mut csv = LineFile { path, out: BufWriter::with_capacity(1 << 16, file) };
        if let Some(header) = header {
            csv.line(header)?;
        }
        Ok(csv)
    }

    /// Opens `path` to append to it: a torn last line (the writer was killed mid-line) is cut off first; a file
    /// that is absent, or (with a header) empty or with another header, is started anew.
    fn append(path: PathBuf, header: Option<&str>) -> Result<LineFile, RecorderError> {
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return LineFile::create(path, header),
            Err(e) => return Err(RecorderError::io(path)(e)),
        };
        if header.is_some_and(|header| text.lines().next() != Some(header)) {
            return LineFile::create(path, header);
        }
        let keep = text.rfind('\n').map_or(0, |i| i + 1);
        let file = std::fs::OpenOptions::new().write(true).open(&path).map_err(RecorderError::io(&path))?;
        file.set_len(keep as u64).map_err(RecorderError::io(&path))?;
        drop(file);
        let file = std::fs::OpenOptions::new().append(true).open(&path).map_err(RecorderError::io(&path))?;
        Ok(LineFile { path, out: BufWriter::with_capacity(1 << 16, file) })
    }

    fn line(&mut self, line: &str) -> Result<(), RecorderError> {
        writeln!(self.out, "{line}").map_err(RecorderError::io(&self.path))
    }

    fn flush(&mut self) -> Result<(), RecorderError> {
        self.out.flush().map_err(RecorderError::io(&self.path))
    }
}

/// Where the nav rows go.
enum NavOut {
    Csv { file: LineFile, line: String },
    Arrow(Box<ArrowNavWriter<BufWriter<File>>>),
    None,
}

/// Writes the nav record, `cycles.csv`, `estimates.jsonl` and `modes.csv` in a records directory (see the
/// module docs).
pub struct RecordSink {
    selection: NavSelection,
    nav: NavOut,
    /// The raw record (`[record] raw = "all"`).
    raw: Option<Box<ArrowRawWriter<BufWriter<File>>>>,
    cycles: LineFile,
    estimates: LineFile,
    modes: LineFile,
    nav_rows: u64,
}

impl RecordSink {
    /// Starts the records of a new run in `dir`: records of an earlier run there (`nav.csv`, `nav-*.arrow`,
    /// `raw-*.arrow`, `decimation.json`) are removed, the CSV files created with their headers, the nav record
    /// as `nav-000.arrow` or `nav.csv` (none with `nav = "none"`), the raw record as `raw-000.arrow` (with
    /// `raw = "all"`).
    pub fn create(dir: &Path, record: Record) -> Result<RecordSink, RecorderError> {
        std::fs::create_dir_all(dir).map_err(RecorderError::io(dir))?;
        let mut stale = arrow_nav::files(dir)?;
        stale.extend(arrow_raw::files(dir)?);
        stale.extend([dir.join(NAV_CSV), dir.join(DECIMATION_JSON)]);
        for path in stale {
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(RecorderError::io(path)(e));
                }
                _ => {}
            }
        }
        let nav = match (record.nav, record.format) {
            (NavSelection::None, _) => NavOut::None,
            (_, RecordFormat::Csv) => NavOut::Csv {
                file: LineFile::create(dir.join(NAV_CSV), Some(&nav_header()))?,
                line: String::with_capacity(512),
            },
            (_, RecordFormat::Arrow) => {
                NavOut::Arrow(Box::new(ArrowNavWriter::create(&dir.join(arrow_nav::file_name(0)))?))
            }
        };
        let raw = match record.raw {
            RawSelection::All => Some(Box::new(ArrowRawWriter::create(&dir.join(arrow_raw::file_name(0)))?)),
            RawSelection::None => None,
        };
        Ok(RecordSink {
            selection: record.nav,
            nav,
            raw,
            cycles: LineFile::create(dir.join(CYCLES_CSV), Some(&cycles_header()))?,
            estimates: LineFile::create(dir.join(ESTIMATES_JSONL), None)?,
            modes: LineFile::create(dir.join(MODES_CSV), Some(&modes_header()))?,
            nav_rows: 0,
        })
    }

    /// Continues the records in `dir` after a restart of the recorder in the same run: the CSV files are
    /// appended to (torn last lines cut off, a missing file created with its header); an Arrow record gets a
    /// new file `nav-NNN.arrow` after the existing ones (repair those first: [`arrow_nav::repair`]), the raw
    /// record likewise `raw-NNN.arrow` ([`arrow_raw::repair`]).
    pub fn append(dir: &Path, record: Record) -> Result<RecordSink, RecorderError> {
        std::fs::create_dir_all(dir).map_err(RecorderError::io(dir))?;
        let nav = match (record.nav, record.format) {
            (NavSelection::None, _) => NavOut::None,
            (_, RecordFormat::Csv) => NavOut::Csv {
                file: LineFile::append(dir.join(NAV_CSV), Some(&nav_header()))?,
                line: String::with_capacity(512),
            },
            (_, RecordFormat::Arrow) => {
                let next = arrow_nav::files(dir)?.len();
                NavOut::Arrow(Box::new(ArrowNavWriter::create(&dir.join(arrow_nav::file_name(next)))?))
            }
        };
        let raw = match record.raw {
            RawSelection::All => {
                let next = arrow_raw::files(dir)?.len();
                Some(Box::new(ArrowRawWriter::create(&dir.join(arrow_raw::file_name(next)))?))
            }
            RawSelection::None => None,
        };
        Ok(RecordSink {
            selection: record.nav,
            nav,
            raw,
            cycles: LineFile::append(dir.join(CYCLES_CSV), Some(&cycles_header()))?,
            estimates: LineFile::append(dir.join(ESTIMATES_JSONL), None)?,
            modes: LineFile::append(dir.join(MODES_CSV), Some(&modes_header()))?,
            nav_rows: 0,
        })
    }

    /// The nav record file this start writes, `None` with `nav = "none"`.
    pub fn nav_path(&self) -> Option<&Path> {
        match &self.nav {
            NavOut::Csv { file, .. } => Some(&file.path),
            NavOut::Arrow(w) => Some(w.path()),
            NavOut::None => None,
        }
    }

    /// Nav rows written by this start.
    pub fn nav_rows(&self) -> u64 {
        self.nav_rows
    }

    /// The raw record file this start writes, `None` without `raw = "all"`.
    pub fn raw_path(&self) -> Option<&Path> {
        self.raw.as_ref().map(|w| w.path())
    }

    /// Raw rows written by this start.
    pub fn raw_rows(&self) -> u64 {
        self.raw.as_ref().map_or(0, |w| w.rows())
    }

    /// See [`ArrowNavWriter::set_flush_interval`] (no effect on a CSV record).
    pub fn set_arrow_flush_interval(&mut self, interval: std::time::Duration) {
        if let NavOut::Arrow(w) = &mut self.nav {
            w.set_flush_interval(interval);
        }
    }
}

impl Sink for RecordSink {
    fn nav(&mut self, row: &NavRow) -> Result<(), RecorderError> {
        if !self.selection.keeps(row.nav.seq) {
            return Ok(());
        }
        self.nav_rows += 1;
        match &mut self.nav {
            NavOut::Csv { file, line } => {
                line.clear();
                write_nav_line(line, row);
                file.line(line)
            }
            NavOut::Arrow(w) => Ok(w.push(row)?),
            NavOut::None => Ok(()),
        }
    }

    fn cycle(&mut self, estimate: &Estimate) -> Result<(), RecorderError> {
        self.cycles.line(&cycle_line(estimate))?;
        self.estimates.line(&EstimateRecord::of(estimate).to_line())
    }

    fn mode(&mut self, command: &ModeCommand) -> Result<(), RecorderError> {
        self.modes.line(&mode_line(command))
    }

    fn raw(&mut self, raw: &RawSample) -> Result<(), RecorderError> {
        match &mut self.raw {
            Some(w) => Ok(w.push(raw)?),
            None => Ok(()),
        }
    }

    fn flush(&mut self) -> Result<(), RecorderError> {
        match &mut self.nav {
            NavOut::Csv { file, .. } => file.flush()?,
            NavOut::Arrow(w) => w.flush()?,
            NavOut::None => {}
        }
        if let Some(w) = &mut self.raw {
            w.flush()?;
        }
        self.cycles.flush()?;
        self.estimates.flush()?;
        self.modes.flush()
    }

    fn end_cycle(&mut self) -> Result<(), RecorderError> {
        if let NavOut::Arrow(w) = &mut self.nav {
            w.write_waiting()?;
        }
        if let Some(w) = &mut self.raw {
            w.write_waiting()?;
        }
        self.flush()
    }

    fn finish(&mut self) -> Result<(), RecorderError> {
        if let NavOut::Arrow(w) = &mut self.nav {
            w.finish()?;
        }
        if let Some(w) = &mut self.raw {
            w.finish()?;
        }
        self.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_have_as_many_fields_as_headers() {
        let e = Estimate { cycle: 3, mode: Mode::Reduced.wire(), active_mask: 0b0001_1100, ..Default::default() };
        let line = cycle_line(&e);
        assert_eq!(line.split(',').count(), cycles_header().split(',').count());
        assert!(line.starts_with("3,0,0,reduced,28,"), "{line}");
        assert!(cycles_header().contains("estimate_gyro_drift_radps"));

        let c = ModeCommand { seq: 2, monitored_param: 1, ..ModeCommand::default() };
        let line = mode_line(&c);
        assert_eq!(line.split(',').count(), MODE_COLUMNS.len());
        assert!(line.contains(",gyro_drift_radps,"), "{line}");
        assert_eq!(monitored_param_name(-1), None);
    }
}
