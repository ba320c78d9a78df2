//! The records of a run under `DIR/records/`: the per-sample nav record (Arrow IPC files `nav-NNN.arrow`, see
//! [`records::arrow_nav`], or `nav.csv`, [`records::nav_csv`]; all samples, every N-th or none, by the scenario's
//! `[record]` table), the raw record ([`records::arrow_raw`], `raw = "all"`), `cycles.csv` (one row per distinct
//! estimate) and `modes.csv` (one row per mode command), each CSV with a header line, and `estimates.jsonl`
//! (the same estimates in full, covariances included: [`records::estimate`]).
//!
//! `cycles.csv` and `estimates.jsonl` get a line per distinct estimate: an estimate received again unchanged (the
//! service history after a restart) is not written twice; a changed one for the same cycle (a re-run cycle) is.
//!
//! The rows of `cycles.csv` and `modes.csv` are `records::CycleRow` and `records::ModeRow`, written through
//! `records::TableWriter` (their columns and number formats: [`records::cycles`], [`records::modes`]). [`Sink`] is what the
//! [`Recorder`](crate::Recorder) writes to; [`RecordSink`] writes the files through buffered writers.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use protocol::payloads::{Estimate, ModeCommand, RawSample};
use scenario::{NavSelection, RawSelection, Record, RecordFormat};

use records::arrow_nav::{self, ArrowNavWriter};
use records::arrow_raw::{self, ArrowRawWriter};
use records::estimate::{ESTIMATES_JSONL, EstimateRecord};
use records::nav_csv::{NAV_CSV, nav_header, write_nav_line};
use records::{CycleRow, ModeRow, NavRow, TableWriter};

use crate::error::RecorderError;
use records::DECIMATION_JSON;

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
    cycles: TableWriter<CycleRow>,
    estimates: LineFile,
    modes: TableWriter<ModeRow>,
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
            cycles: TableWriter::create(dir)?,
            estimates: LineFile::create(dir.join(ESTIMATES_JSONL), None)?,
            modes: TableWriter::create(dir)?,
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
            cycles: TableWriter::append(dir)?,
            estimates: LineFile::append(dir.join(ESTIMATES_JSONL), None)?,
            modes: TableWriter::append(dir)?,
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
        self.cycles.write(&CycleRow::of(estimate))?;
        self.estimates.line(&EstimateRecord::of(estimate).to_line())
    }

    fn mode(&mut self, command: &ModeCommand) -> Result<(), RecorderError> {
        Ok(self.modes.write(&ModeRow::of(command))?)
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
        Ok(self.modes.flush()?)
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
