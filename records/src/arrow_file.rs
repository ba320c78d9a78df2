//! What the nav and the raw record share as Arrow IPC files (Feather v2): one file per start of the recorder
//! (`PREFIX-NNN.arrow`), a batched writer, a reader of complete and torn files, repair of a torn file. A record
//! says only what is its own through [`ArrowRecord`]: its columns and schema, how a row goes into the columns
//! of a batch and how rows come back out of one.
//!
//! # Batches and flushing
//! Record batches of at most [`BATCH_ROWS`] rows, so the writer's memory is bounded; the rows of a partial batch
//! are written at every cycle end ([`ArrowWriter::write_waiting`]) and when [`ArrowWriter::flush`] (every second)
//! finds the last batch older than [`FLUSH_INTERVAL`], and every batch goes to the file as it is written, so a
//! recorder killed with SIGKILL loses at most the rows since the last cycle end, the last 10 s or the last
//! [`BATCH_ROWS`] rows, whichever is least (and a slow paced run still writes batches of ≥ 10 s of rows, not
//! one per second).
//!
//! # Torn files
//! The file's footer is written when the recorder ends (complete, timed out or stopped by a signal). A file
//! without a footer (its recorder was killed) is still read, batch by batch up to the torn end, and the next
//! start of the recorder in that run rewrites it as a valid file ([`repair`]).

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use arrow_array::{Array, RecordBatch};
use arrow_ipc::reader::{FileReader, StreamReader};
use arrow_ipc::writer::FileWriter;
use arrow_schema::{ArrowError, SchemaRef};

use crate::error::RecordError;

/// Rows per record batch (4 Ki: ≈ 0.6 MB of nav columns; the writer encodes a batch into one more buffer of
/// that size, so a record costs the recorder ≈ 1.5 MB whatever the run's length). Each batch goes to the file
/// as it is written, so a recorder killed with SIGKILL loses at most the rows of one partial batch.
pub const BATCH_ROWS: usize = 1 << 12;

/// Longest wall time a row waits in memory before [`ArrowWriter::flush`] writes a partial batch.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(10);

/// The first bytes of an Arrow IPC file.
const MAGIC: &[u8; 6] = b"ARROW1";

/// One record stored as Arrow IPC files: its name, columns and schema, and how its rows go into and come out
/// of record batches. The files, batching, flushing, torn files and repair are [`ArrowWriter`], [`read`] and
/// [`repair`]'s.
pub trait ArrowRecord {
    /// One row of the record.
    type Row;
    /// The rows of one batch being filled, column by column.
    type Columns: BatchColumns<Self::Row>;
    /// The file name prefix (`nav` for `nav-NNN.arrow`), also the record's name in errors.
    const NAME: &'static str;
    /// The column names, in order.
    const COLUMNS: &'static [&'static str];
    /// The schema metadata `selforg.record`: the record's name, version and what a row is.
    const METADATA: &'static str;

    /// The record's schema (its fields named by [`COLUMNS`](Self::COLUMNS)).
    fn schema() -> SchemaRef;

    /// Calls `f` with each row of `batch` (its column count checked by [`read`]; each column is taken with
    /// [`column`], which checks its name, type and nulls); `path` names the file in errors.
    fn rows_of(batch: &RecordBatch, path: &Path, f: &mut impl FnMut(Self::Row)) -> Result<(), RecordError>;
}

/// The columns of one batch being filled.
pub trait BatchColumns<Row> {
    /// Empty columns with room for `rows` rows.
    fn with_capacity(rows: usize) -> Self;
    /// Rows so far.
    fn len(&self) -> usize;
    /// Whether there are no rows.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Appends one row.
    fn push(&mut self, row: &Row);
    /// The batch of the rows (the vectors move into the arrays without a copy).
    fn into_batch(self, schema: &SchemaRef) -> Result<RecordBatch, ArrowError>;
}

/// File name of record `R`'s file of recorder start `index` (0 = the first start of the run).
pub fn file_name<R: ArrowRecord>(index: usize) -> String {
    format!("{}-{index:03}.arrow", R::NAME)
}

/// Record `R`'s files `NAME-NNN.arrow` in `dir`, in start order (none when `dir` does not exist).
pub fn files<R: ArrowRecord>(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(RecordError::Io { path: dir.to_path_buf(), source: e }),
    };
    let mut out: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.strip_prefix(R::NAME)
                    .and_then(|n| n.strip_prefix('-'))
                    .and_then(|n| n.strip_suffix(".arrow"))
                    .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
            })
        })
        .collect();
    out.sort();
    Ok(out)
}

/// Writes one file of record `R` (see the module docs).
pub struct ArrowWriter<R: ArrowRecord, W: Write> {
    path: PathBuf,
    schema: SchemaRef,
    writer: FileWriter<W>,
    columns: R::Columns,
    batch_rows: usize,
    last_batch: Instant,
    flush_interval: Duration,
    rows: u64,
    batches: u64,
}

impl<R: ArrowRecord> ArrowWriter<R, BufWriter<File>> {
    /// Creates (truncating) the file at `path` and writes its header and schema.
    pub fn create(path: &Path) -> Result<ArrowWriter<R, BufWriter<File>>, RecordError> {
        let file = File::create(path).map_err(RecordError::io(path))?;
        ArrowWriter::new(path, BufWriter::with_capacity(1 << 20, file), BATCH_ROWS)
    }
}

impl<R: ArrowRecord, W: Write> ArrowWriter<R, W> {
    /// A writer to `out` (`path` names it in errors) with batches of `batch_rows` rows (≥ 1).
    pub fn new(path: &Path, out: W, batch_rows: usize) -> Result<ArrowWriter<R, W>, RecordError> {
        let schema = R::schema();
        let mut writer = FileWriter::try_new(out, &schema).map_err(RecordError::arrow(path))?;
        writer.write_metadata("selforg.record", R::METADATA);
        let batch_rows = batch_rows.max(1);
        Ok(ArrowWriter {
            path: path.to_path_buf(),
            schema,
            writer,
            columns: R::Columns::with_capacity(batch_rows),
            batch_rows,
            last_batch: Instant::now(),
            flush_interval: FLUSH_INTERVAL,
            rows: 0,
            batches: 0,
        })
    }

    /// Appends one row; a full batch is written.
    pub fn push(&mut self, row: &R::Row) -> Result<(), RecordError> {
        self.columns.push(row);
        self.rows += 1;
        if self.columns.len() >= self.batch_rows { self.write_batch() } else { Ok(()) }
    }

    /// Sets how long rows may wait in memory before [`flush`](Self::flush) writes them (default
    /// [`FLUSH_INTERVAL`]; zero: every flush writes them).
    pub fn set_flush_interval(&mut self, interval: Duration) {
        self.flush_interval = interval;
    }

    /// Writes the rows waiting in memory as a (partial) batch if the last batch is older than the flush
    /// interval, and pushes the buffered bytes to the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if !self.columns.is_empty() && self.last_batch.elapsed() >= self.flush_interval {
            self.write_batch()?;
        }
        self.writer.flush().map_err(RecordError::arrow(&self.path))
    }

    /// Writes the rows waiting in memory as a (partial) batch now (at a cycle end), and pushes the buffered
    /// bytes to the file.
    pub fn write_waiting(&mut self) -> Result<(), RecordError> {
        if !self.columns.is_empty() {
            self.write_batch()?;
        }
        self.writer.flush().map_err(RecordError::arrow(&self.path))
    }

    /// Writes the waiting rows and the footer: the file is complete. Further rows are an error.
    pub fn finish(&mut self) -> Result<(), RecordError> {
        if !self.columns.is_empty() {
            self.write_batch()?;
        }
        self.writer.finish().map_err(RecordError::arrow(&self.path))?;
        self.writer.flush().map_err(RecordError::arrow(&self.path))
    }

    /// Rows pushed.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Record batches written.
    pub fn batches(&self) -> u64 {
        self.batches
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Pushes the buffered bytes to the file without writing the waiting rows or the footer (tests: a writer
    /// killed after its last batch).
    #[cfg(test)]
    pub(crate) fn flush_bytes(&mut self) {
        self.writer.flush().unwrap();
    }

    fn write_batch(&mut self) -> Result<(), RecordError> {
        let columns = std::mem::replace(&mut self.columns, R::Columns::with_capacity(self.batch_rows));
        let batch = columns.into_batch(&self.schema).map_err(RecordError::arrow(&self.path))?;
        self.writer.write(&batch).map_err(RecordError::arrow(&self.path))?;
        // In the file, not in the buffer: what a kill loses is bounded by the partial batch.
        self.writer.flush().map_err(RecordError::arrow(&self.path))?;
        self.batches += 1;
        self.last_batch = Instant::now();
        Ok(())
    }
}

/// What [`read`] found in one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileRead {
    /// Rows read.
    pub rows: u64,
    /// Whether the file had no footer (its writer was killed): read up to its last complete batch.
    pub torn: bool,
}

/// Calls `f` with every row of record `R`'s file `path`, batch by batch (memory: one batch). A file without a
/// footer is read up to its last complete batch; a file of another record is refused with its name.
pub fn read<R: ArrowRecord>(path: &Path, f: &mut impl FnMut(R::Row)) -> Result<FileRead, RecordError> {
    let file = File::open(path).map_err(RecordError::io(path))?;
    let mut rows = 0;
    match FileReader::try_new_buffered(file, None) {
        Ok(reader) => {
            for batch in reader {
                rows += rows_of::<R>(&batch.map_err(RecordError::arrow(path))?, path, f)?;
            }
            Ok(FileRead { rows, torn: false })
        }
        Err(_) => {
            if let Some(reader) = torn_reader(path)? {
                // Batches up to the first one that cannot be read: the torn end.
                for batch in reader.map_while(Result::ok) {
                    rows += rows_of::<R>(&batch, path, f)?;
                }
            }
            Ok(FileRead { rows, torn: true })
        }
    }
}

/// A file without a footer, read as the IPC stream that follows its magic bytes and their padding (to the
/// writer's alignment, 64 bytes by default: the stream starts at the first continuation marker `FF FF FF FF`);
/// `None` when the writer was killed before the schema was complete (no rows) — also before its magic bytes
/// were all written (an empty file, or one holding the first bytes of the magic).
fn torn_reader(path: &Path) -> Result<Option<StreamReader<std::io::BufReader<File>>>, RecordError> {
    let mut file = File::open(path).map_err(RecordError::io(path))?;
    let mut head = [0u8; 256];
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]).map_err(RecordError::io(path))? {
            0 => break,
            k => n += k,
        }
    }
    if n < MAGIC.len() && head[..n] == MAGIC[..n] {
        return Ok(None);
    }
    if n < MAGIC.len() || head[..MAGIC.len()] != MAGIC[..] {
        return Err(RecordError::Arrow {
            path: path.to_path_buf(),
            source: ArrowError::IpcError("not an Arrow IPC file (no ARROW1 magic)".into()),
        });
    }
    let Some(start) = (MAGIC.len()..n.saturating_sub(3)).find(|&i| head[i..i + 4] == [0xff; 4]) else {
        return Ok(None);
    };
    file.seek(SeekFrom::Start(start as u64)).map_err(RecordError::io(path))?;
    Ok(StreamReader::try_new_buffered(file, None).ok())
}

/// Rewrites record `R`'s file `path`, when it has no footer, as a valid file holding its complete batches, one
/// batch in memory at a time. Returns the rows kept, `None` when the file was valid already.
pub fn repair<R: ArrowRecord>(path: &Path) -> Result<Option<u64>, RecordError> {
    let file = File::open(path).map_err(RecordError::io(path))?;
    if FileReader::try_new_buffered(file, None).is_ok() {
        return Ok(None);
    }
    let tmp = path.with_extension("arrow.repair");
    let mut writer = ArrowWriter::<R, _>::create(&tmp)?;
    let mut push_error = None;
    let read = read::<R>(path, &mut |row| {
        if push_error.is_none()
            && let Err(e) = writer.push(&row)
        {
            push_error = Some(e);
        }
    })?;
    if let Some(e) = push_error {
        return Err(e);
    }
    writer.finish()?;
    drop(writer);
    std::fs::rename(&tmp, path).map_err(RecordError::io(path))?;
    Ok(Some(read.rows))
}

/// Column `i` of `batch` as an array of type `T`, once its name is record `R`'s and it has no nulls where the
/// schema allows none.
pub fn column<'a, R: ArrowRecord, T: 'static>(
    batch: &'a RecordBatch,
    i: usize,
    path: &Path,
) -> Result<&'a T, RecordError> {
    let name = R::COLUMNS[i];
    let wrong = |what: String| RecordError::schema(path, what);
    let field = batch.schema_ref().field(i).clone();
    if field.name() != name {
        return Err(wrong(format!("column {i} is '{}', expected '{name}' (not a {} record?)", field.name(), R::NAME)));
    }
    let array = batch.column(i);
    if !R::schema().field(i).is_nullable() && array.null_count() > 0 {
        return Err(wrong(format!(
            "column '{name}' has {} nulls; the {} record has none",
            array.null_count(),
            R::NAME
        )));
    }
    array.as_any().downcast_ref::<T>().ok_or_else(|| wrong(format!("column '{name}' has type {}", array.data_type())))
}

/// Calls `f` with each row of `batch` once its column count is record `R`'s; returns the number of rows.
fn rows_of<R: ArrowRecord>(batch: &RecordBatch, path: &Path, f: &mut impl FnMut(R::Row)) -> Result<u64, RecordError> {
    if batch.num_columns() != R::COLUMNS.len() {
        return Err(RecordError::schema(
            path,
            format!(
                "{} columns, the {} record has {} (not a {} record?)",
                batch.num_columns(),
                R::NAME,
                R::COLUMNS.len(),
                R::NAME
            ),
        ));
    }
    R::rows_of(batch, path, f)?;
    Ok(batch.num_rows() as u64)
}

#[cfg(test)]
mod tests {
    //! The Arrow files' bytes are the format: a file written now must be byte for byte the file the writers
    //! wrote when the format was fixed (nav v1, raw v1). The fingerprints were taken from the two writers before
    //! they shared this module; a change of them means the files changed.

    use std::fs::File;
    use std::io::BufWriter;

    use protocol::payloads::{NavSample, TruthSample};

    use crate::NavRow;
    use crate::arrow_nav::ArrowNavWriter;
    use crate::arrow_raw::ArrowRawWriter;
    use records_fixtures::raw;

    use super::*;

    /// 64-bit FNV-1a of `bytes`, with their length.
    fn fingerprint(bytes: &[u8]) -> (usize, u64) {
        let hash =
            bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3));
        (bytes.len(), hash)
    }

    fn nav_row(seq: u64) -> NavRow {
        let x = seq as f64;
        let nav = NavSample {
            seq,
            t_s: x,
            velocity_mps: x.sin(),
            angle_rad: 1e-6 * x,
            position_m: 1e3 - x,
            sigma_velocity_mps: 0.01,
            sigma_angle_rad: 1e-5,
            sigma_position_m: 20.0 + x,
            compensation_id: seq / 100,
            degraded: u8::from(seq.is_multiple_of(7)),
            ..NavSample::zeroed()
        };
        let truth = (seq % 5 != 3).then(|| TruthSample {
            seq,
            t_s: x,
            vehicle_velocity_mps: x.cos(),
            vehicle_angle_rad: -1e-6 * x,
            vehicle_position_m: 990.0 - x,
            error_velocity_mps: 0.5 * x,
            error_position_m: 100.0 + x * x,
            ..TruthSample::zeroed()
        });
        NavRow { nav, truth, latency_us: 40.0 + x / 3.0 }
    }

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("records-format-{}-{name}", std::process::id()))
    }

    /// The bytes of a nav file of 2500 rows in batches of 1000 (the last one partial; every fifth row without truth).
    fn nav_bytes(path: &Path) -> Vec<u8> {
        let mut w = ArrowNavWriter::new(path, BufWriter::new(File::create(path).unwrap()), 1000).unwrap();
        (0..2500).for_each(|s| w.push(&nav_row(s)).unwrap());
        w.finish().unwrap();
        drop(w);
        let bytes = std::fs::read(path).unwrap();
        std::fs::remove_file(path).unwrap();
        bytes
    }

    /// The bytes of a raw file of 2500 samples in batches of 1000.
    fn raw_bytes(path: &Path) -> Vec<u8> {
        let mut w = ArrowRawWriter::new(path, BufWriter::new(File::create(path).unwrap()), 1000).unwrap();
        (0..2500).for_each(|s| w.push(&raw(s)).unwrap());
        w.finish().unwrap();
        drop(w);
        let bytes = std::fs::read(path).unwrap();
        std::fs::remove_file(path).unwrap();
        bytes
    }

    #[test]
    fn nav_file_bytes_are_nav_v1() {
        assert_eq!(fingerprint(&nav_bytes(&temp("nav-000.arrow"))), (369_338, 6_406_129_626_411_042_944));
    }

    #[test]
    fn raw_file_bytes_are_raw_v1() {
        assert_eq!(fingerprint(&raw_bytes(&temp("raw-000.arrow"))), (287_698, 5_270_083_618_494_498_044));
    }

    /// A writer killed before its magic bytes were out leaves an empty file or part of the magic: no rows,
    /// repaired to a valid empty file; a file that is not Arrow at all is refused.
    #[test]
    fn a_file_cut_inside_its_magic_holds_no_rows() {
        for (k, bytes) in [&b""[..], &b"ARR"[..]].into_iter().enumerate() {
            let path = temp(&format!("cut-{k}.arrow"));
            std::fs::write(&path, bytes).unwrap();
            let cut = read::<crate::arrow_nav::NavRecord>(&path, &mut |_| panic!("no row")).unwrap();
            assert_eq!((cut.rows, cut.torn), (0, true));
            assert_eq!(repair::<crate::arrow_nav::NavRecord>(&path).unwrap(), Some(0));
            assert!(!read::<crate::arrow_nav::NavRecord>(&path, &mut |_| panic!("no row")).unwrap().torn);
            std::fs::remove_file(&path).unwrap();
        }
        let path = temp("not-arrow.arrow");
        std::fs::write(&path, b"PAR1....").unwrap();
        assert!(
            read::<crate::arrow_nav::NavRecord>(&path, &mut |_| {})
                .unwrap_err()
                .to_string()
                .contains("no ARROW1 magic")
        );
        std::fs::remove_file(&path).unwrap();
    }
}
