//! The per-sample record as Arrow IPC files (Feather v2): `DIR/records/nav-000.arrow`, `nav-001.arrow`, … — one
//! file per start of the recorder, the columns of [`NAV_COLUMNS`] with native types.
//!
//! # Format
//! - `seq`, `compensation_id`: UInt64; `degraded`: Boolean; every other column Float64 in the SI unit of its
//!   name. The truth columns (`true_*`, `uncompensated_error_*`, `compensated_error_*`) are null where the nav
//!   sample has no truth sample (CSV: an empty field).
//! - Record batches of at most [`BATCH_ROWS`] rows, so the writer's memory is bounded (≈ 5 MB); the rows of a
//!   partial batch are written at every cycle end ([`ArrowNavWriter::write_waiting`]) and when
//!   [`ArrowNavWriter::flush`] (every second) finds the last batch older than [`FLUSH_INTERVAL`], so a recorder
//!   killed with SIGKILL loses at most the rows since the last cycle end or the last 10 s, whichever is shorter
//!   (and a slow paced run still writes batches of ≥ 10 s of rows, not one per second).
//! - The file's footer is written when the recorder ends (complete, timed out or stopped by a signal). A file
//!   without a footer (its recorder was killed) is still read, batch by batch up to the torn end, and the next
//!   start of the recorder in that run rewrites it as a valid file ([`repair`]).
//!
//! Load all of a run's files with polars: `pl.concat([pl.read_ipc(f, memory_map=True) for f in
//! sorted(glob("records/nav-*.arrow"))])`, or `pl.scan_ipc("records/nav-*.arrow")`.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use arrow_array::{Array, ArrayRef, BooleanArray, Float64Array, RecordBatch, UInt64Array};
use arrow_ipc::reader::{FileReader, StreamReader};
use arrow_ipc::writer::FileWriter;
use arrow_schema::{ArrowError, DataType, Field, Schema, SchemaRef};
use protocol::payloads::{NavSample, TruthSample};

use crate::error::RecorderError;
use crate::join::NavRow;
use crate::records::NAV_COLUMNS;

/// Rows per record batch (16 Ki: ≈ 2.4 MB of columns; the writer encodes a batch into one more buffer of that
/// size, so the record costs the recorder ≈ 5 MB whatever the run's length).
pub const BATCH_ROWS: usize = 1 << 14;

/// Longest wall time a row waits in memory before [`ArrowNavWriter::flush`] writes a partial batch.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(10);

/// The first bytes of an Arrow IPC file.
const MAGIC: &[u8; 6] = b"ARROW1";

/// Column indices: the 7 leading Float64 columns (`t_s` … `sigma_position_m`) and the 8 truth columns.
const LEADING: [usize; 7] = [1, 2, 3, 4, 5, 6, 7];
const COMPENSATION_ID: usize = 8;
const DEGRADED: usize = 9;
const TRUTH: [usize; 8] = [10, 11, 12, 13, 14, 15, 16, 17];
const LATENCY: usize = 18;

/// File name of the record of recorder start `index` (0 = the first start of the run).
pub fn file_name(index: usize) -> String {
    format!("nav-{index:03}.arrow")
}

/// The record files `nav-NNN.arrow` in `dir`, in start order.
pub fn files(dir: &Path) -> Result<Vec<PathBuf>, RecorderError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(RecorderError::Io { path: dir.to_path_buf(), source: e }),
    };
    let mut out: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.strip_prefix("nav-")
                    .and_then(|n| n.strip_suffix(".arrow"))
                    .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
            })
        })
        .collect();
    out.sort();
    Ok(out)
}

/// The schema of the nav record (see the module docs).
pub fn schema() -> SchemaRef {
    let fields: Vec<Field> = NAV_COLUMNS
        .iter()
        .enumerate()
        .map(|(i, name)| match i {
            0 | COMPENSATION_ID => Field::new(*name, DataType::UInt64, false),
            DEGRADED => Field::new(*name, DataType::Boolean, false),
            i if TRUTH.contains(&i) => Field::new(*name, DataType::Float64, true),
            _ => Field::new(*name, DataType::Float64, false),
        })
        .collect();
    Arc::new(Schema::new(fields))
}

fn arrow_error(path: &Path) -> impl FnOnce(ArrowError) -> RecorderError + '_ {
    move |source| RecorderError::Arrow { path: path.to_path_buf(), source }
}

/// The rows of one batch being filled, column by column.
struct Columns {
    seq: Vec<u64>,
    leading: [Vec<f64>; 7],
    compensation_id: Vec<u64>,
    degraded: Vec<bool>,
    truth: [Vec<f64>; 8],
    has_truth: Vec<bool>,
    latency_us: Vec<f64>,
}

impl Columns {
    fn with_capacity(n: usize) -> Columns {
        Columns {
            seq: Vec::with_capacity(n),
            leading: std::array::from_fn(|_| Vec::with_capacity(n)),
            compensation_id: Vec::with_capacity(n),
            degraded: Vec::with_capacity(n),
            truth: std::array::from_fn(|_| Vec::with_capacity(n)),
            has_truth: Vec::with_capacity(n),
            latency_us: Vec::with_capacity(n),
        }
    }

    fn len(&self) -> usize {
        self.seq.len()
    }

    fn push(&mut self, row: &NavRow) {
        let n = &row.nav;
        self.seq.push(n.seq);
        let leading = [n.t_s, n.velocity_mps, n.angle_rad, n.position_m, n.sigma_velocity_mps, n.sigma_angle_rad, n.sigma_position_m];
        for (column, value) in self.leading.iter_mut().zip(leading) {
            column.push(value);
        }
        self.compensation_id.push(n.compensation_id);
        self.degraded.push(n.degraded != 0);
        let t = row.truth.as_ref();
        let truth = [
            t.map_or(f64::NAN, |t| t.vehicle_velocity_mps),
            t.map_or(f64::NAN, |t| t.vehicle_angle_rad),
            t.map_or(f64::NAN, |t| t.vehicle_position_m),
            row.uncompensated_error_velocity_mps(),
            row.uncompensated_error_position_m(),
            row.compensated_error_velocity_mps(),
            row.compensated_error_angle_rad(),
            row.compensated_error_position_m(),
        ];
        for (column, value) in self.truth.iter_mut().zip(truth) {
            column.push(value);
        }
        self.has_truth.push(t.is_some());
        self.latency_us.push(row.latency_us);
    }

    /// The batch of the rows so far; the columns start anew (the vectors move into the arrays without a copy).
    fn take_batch(&mut self, schema: &SchemaRef, capacity: usize) -> Result<RecordBatch, ArrowError> {
        let old = std::mem::replace(self, Columns::with_capacity(capacity));
        let all_truth = old.has_truth.iter().all(|h| *h);
        let mut arrays: Vec<ArrayRef> = Vec::with_capacity(NAV_COLUMNS.len());
        arrays.push(Arc::new(UInt64Array::from(old.seq)));
        arrays.extend(old.leading.into_iter().map(|c| Arc::new(Float64Array::from(c)) as ArrayRef));
        arrays.push(Arc::new(UInt64Array::from(old.compensation_id)));
        arrays.push(Arc::new(BooleanArray::from(old.degraded)));
        for column in old.truth {
            let array = if all_truth {
                Float64Array::from(column)
            } else {
                column.iter().zip(&old.has_truth).map(|(v, has)| has.then_some(*v)).collect()
            };
            arrays.push(Arc::new(array));
        }
        arrays.push(Arc::new(Float64Array::from(old.latency_us)));
        RecordBatch::try_new(schema.clone(), arrays)
    }
}

/// Writes one `nav-NNN.arrow` file (see the module docs).
pub struct ArrowNavWriter<W: Write> {
    path: PathBuf,
    schema: SchemaRef,
    writer: FileWriter<W>,
    columns: Columns,
    batch_rows: usize,
    last_batch: Instant,
    flush_interval: Duration,
    rows: u64,
    batches: u64,
}

impl ArrowNavWriter<BufWriter<File>> {
    /// Creates (truncating) the file at `path` and writes its header and schema.
    pub fn create(path: &Path) -> Result<ArrowNavWriter<BufWriter<File>>, RecorderError> {
        let file = File::create(path).map_err(RecorderError::io(path))?;
        ArrowNavWriter::new(path, BufWriter::with_capacity(1 << 20, file), BATCH_ROWS)
    }
}

impl<W: Write> ArrowNavWriter<W> {
    /// A writer to `out` (`path` names it in errors) with batches of `batch_rows` rows (≥ 1).
    pub fn new(path: &Path, out: W, batch_rows: usize) -> Result<ArrowNavWriter<W>, RecorderError> {
        let schema = schema();
        let mut writer = FileWriter::try_new(out, &schema).map_err(arrow_error(path))?;
        writer.write_metadata("selforg.record", "nav v1: one row per nav sample joined with its truth, SI units");
        let batch_rows = batch_rows.max(1);
        Ok(ArrowNavWriter {
            path: path.to_path_buf(),
            schema,
            writer,
            columns: Columns::with_capacity(batch_rows),
            batch_rows,
            last_batch: Instant::now(),
            flush_interval: FLUSH_INTERVAL,
            rows: 0,
            batches: 0,
        })
    }

    /// Appends one row; a full batch is written.
    pub fn push(&mut self, row: &NavRow) -> Result<(), RecorderError> {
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
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        if self.columns.len() > 0 && self.last_batch.elapsed() >= self.flush_interval {
            self.write_batch()?;
        }
        self.writer.flush().map_err(arrow_error(&self.path))
    }

    /// Writes the rows waiting in memory as a (partial) batch now (at a cycle end), and pushes the buffered
    /// bytes to the file.
    pub fn write_waiting(&mut self) -> Result<(), RecorderError> {
        if self.columns.len() > 0 {
            self.write_batch()?;
        }
        self.writer.flush().map_err(arrow_error(&self.path))
    }

    /// Writes the waiting rows and the footer: the file is complete. Further rows are an error.
    pub fn finish(&mut self) -> Result<(), RecorderError> {
        if self.columns.len() > 0 {
            self.write_batch()?;
        }
        self.writer.finish().map_err(arrow_error(&self.path))?;
        self.writer.flush().map_err(arrow_error(&self.path))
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

    fn write_batch(&mut self) -> Result<(), RecorderError> {
        let batch = self.columns.take_batch(&self.schema, self.batch_rows).map_err(arrow_error(&self.path))?;
        self.writer.write(&batch).map_err(arrow_error(&self.path))?;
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

/// Calls `f` with every row of the Arrow nav file `path`, batch by batch (memory: one batch). A file without a
/// footer is read up to its last complete batch.
pub fn read(path: &Path, f: &mut impl FnMut(NavRow)) -> Result<FileRead, RecorderError> {
    let file = File::open(path).map_err(RecorderError::io(path))?;
    match FileReader::try_new_buffered(file, None) {
        Ok(reader) => {
            let mut rows = 0;
            for batch in reader {
                rows += rows_of(&batch.map_err(arrow_error(path))?, path, f)?;
            }
            Ok(FileRead { rows, torn: false })
        }
        Err(_) => {
            let mut rows = 0;
            if let Some(reader) = torn_reader(path)? {
                // Batches up to the first one that cannot be read: the torn end.
                for batch in reader.map_while(Result::ok) {
                    rows += rows_of(&batch, path, f)?;
                }
            }
            Ok(FileRead { rows, torn: true })
        }
    }
}

/// A file without a footer, read as the IPC stream that follows its magic bytes and their padding (to the
/// writer's alignment, 64 bytes by default: the stream starts at the first continuation marker `FF FF FF FF`);
/// `None` when the writer was killed before the schema was complete (no rows).
fn torn_reader(path: &Path) -> Result<Option<StreamReader<std::io::BufReader<File>>>, RecorderError> {
    let mut file = File::open(path).map_err(RecorderError::io(path))?;
    let mut head = [0u8; 256];
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]).map_err(RecorderError::io(path))? {
            0 => break,
            k => n += k,
        }
    }
    if n < MAGIC.len() || head[..MAGIC.len()] != MAGIC[..] {
        return Err(RecorderError::Arrow {
            path: path.to_path_buf(),
            source: ArrowError::IpcError("not an Arrow IPC file (no ARROW1 magic)".into()),
        });
    }
    let Some(start) = (MAGIC.len()..n.saturating_sub(3)).find(|&i| head[i..i + 4] == [0xff; 4]) else {
        return Ok(None);
    };
    file.seek(SeekFrom::Start(start as u64)).map_err(RecorderError::io(path))?;
    Ok(StreamReader::try_new_buffered(file, None).ok())
}

/// Rewrites a nav file without a footer as a valid file holding its complete batches, one batch in memory at a
/// time. Returns the rows kept, `None` when the file was valid already.
pub fn repair(path: &Path) -> Result<Option<u64>, RecorderError> {
    let file = File::open(path).map_err(RecorderError::io(path))?;
    if FileReader::try_new_buffered(file, None).is_ok() {
        return Ok(None);
    }
    let tmp = path.with_extension("arrow.repair");
    let mut writer = ArrowNavWriter::create(&tmp)?;
    let mut rows = 0;
    let mut push_error = None;
    let result = read(path, &mut |row| {
        if push_error.is_none()
            && let Err(e) = writer.push(&row)
        {
            push_error = Some(e);
        }
        rows += 1;
    });
    result?;
    if let Some(e) = push_error {
        return Err(e);
    }
    writer.finish()?;
    drop(writer);
    std::fs::rename(&tmp, path).map_err(RecorderError::io(path))?;
    Ok(Some(rows))
}

fn column<'a, T: 'static>(batch: &'a RecordBatch, i: usize, path: &Path) -> Result<&'a T, RecorderError> {
    let name = NAV_COLUMNS[i];
    let wrong = |what: String| RecorderError::Arrow { path: path.to_path_buf(), source: ArrowError::SchemaError(what) };
    if batch.schema().field(i).name() != name {
        return Err(wrong(format!("column {i} is '{}', expected '{name}'", batch.schema().field(i).name())));
    }
    batch
        .column(i)
        .as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| wrong(format!("column '{name}' has type {}", batch.column(i).data_type())))
}

/// Calls `f` with each row of `batch`; returns the number of rows.
fn rows_of(batch: &RecordBatch, path: &Path, f: &mut impl FnMut(NavRow)) -> Result<u64, RecorderError> {
    if batch.num_columns() != NAV_COLUMNS.len() {
        return Err(RecorderError::Arrow {
            path: path.to_path_buf(),
            source: ArrowError::SchemaError(format!(
                "{} columns, the nav record has {}",
                batch.num_columns(),
                NAV_COLUMNS.len()
            )),
        });
    }
    let seq = column::<UInt64Array>(batch, 0, path)?;
    let leading: Vec<&Float64Array> = LEADING.iter().map(|&i| column(batch, i, path)).collect::<Result<_, _>>()?;
    let compensation_id = column::<UInt64Array>(batch, COMPENSATION_ID, path)?;
    let degraded = column::<BooleanArray>(batch, DEGRADED, path)?;
    let truth: Vec<&Float64Array> = TRUTH.iter().map(|&i| column(batch, i, path)).collect::<Result<_, _>>()?;
    let latency = column::<Float64Array>(batch, LATENCY, path)?;
    for r in 0..batch.num_rows() {
        let v = |c: &Float64Array| c.value(r);
        let nav = NavSample {
            seq: seq.value(r),
            t_s: v(leading[0]),
            velocity_mps: v(leading[1]),
            angle_rad: v(leading[2]),
            position_m: v(leading[3]),
            sigma_velocity_mps: v(leading[4]),
            sigma_angle_rad: v(leading[5]),
            sigma_position_m: v(leading[6]),
            compensation_id: compensation_id.value(r),
            degraded: u8::from(degraded.value(r)),
            ..NavSample::zeroed()
        };
        let has_truth = truth[2].is_valid(r);
        let truth = has_truth.then(|| TruthSample {
            seq: nav.seq,
            t_s: nav.t_s,
            vehicle_velocity_mps: v(truth[0]),
            vehicle_angle_rad: v(truth[1]),
            vehicle_position_m: v(truth[2]),
            error_velocity_mps: v(truth[3]),
            error_position_m: v(truth[4]),
            ..TruthSample::zeroed()
        });
        f(NavRow { nav, truth, latency_us: latency.value(r) });
    }
    Ok(batch.num_rows() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::tests::{nav, truth};

    fn row(seq: u64) -> NavRow {
        NavRow { nav: nav(seq), truth: (seq % 5 != 3).then(|| truth(seq)), latency_us: seq as f64 }
    }

    /// Rows written in batches come back equal, nulls where there was no truth; a file without its footer (a
    /// killed writer) is read up to its last batch and repaired into a valid file.
    #[test]
    fn writes_reads_and_repairs() {
        let dir = std::env::temp_dir().join(format!("recorder-arrow-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(file_name(0));
        let file = BufWriter::new(File::create(&path).unwrap());
        let mut w = ArrowNavWriter::new(&path, file, 1000).unwrap();
        let written: Vec<NavRow> = (0..2500).map(row).collect();
        written.iter().for_each(|r| w.push(r).unwrap());
        w.finish().unwrap();
        assert_eq!((w.rows(), w.batches()), (2500, 3));
        drop(w);
        let mut back = Vec::new();
        assert_eq!(read(&path, &mut |r| back.push(r)).unwrap(), FileRead { rows: 2500, torn: false });
        assert_eq!(back.len(), written.len());
        for (a, b) in written.iter().zip(&back) {
            assert_eq!(a.nav.seq, b.nav.seq);
            assert_eq!(a.truth.is_some(), b.truth.is_some());
            assert_eq!(a.compensated_error_position_m().to_bits(), b.compensated_error_position_m().to_bits());
            assert_eq!((a.nav.degraded, a.nav.position_m, a.latency_us), (b.nav.degraded, b.nav.position_m, b.latency_us));
        }
        // The reader polars would use sees nulls, not NaN.
        let reader = FileReader::try_new(File::open(&path).unwrap(), None).unwrap();
        let batch = reader.into_iter().next().unwrap().unwrap();
        assert_eq!(batch.column(17).null_count(), 200, "1000 rows, every fifth without truth");
        assert_eq!(batch.schema().field(17).name(), "compensated_error_position_m");

        // Killed after two batches: no footer.
        let torn = dir.join(file_name(1));
        let file = BufWriter::new(File::create(&torn).unwrap());
        let mut w = ArrowNavWriter::new(&torn, file, 1000).unwrap();
        (0..2500).for_each(|s| w.push(&row(s)).unwrap());
        w.writer.flush().unwrap();
        drop(w);
        let bytes = std::fs::read(&torn).unwrap();
        std::fs::write(&torn, &bytes[..bytes.len() - 100]).unwrap(); // and torn inside the second batch
        assert_eq!(read(&torn, &mut |_| {}).unwrap(), FileRead { rows: 1000, torn: true });
        assert_eq!(repair(&torn).unwrap(), Some(1000));
        assert_eq!(read(&torn, &mut |_| {}).unwrap(), FileRead { rows: 1000, torn: false });
        assert_eq!(repair(&torn).unwrap(), None);
        assert_eq!(files(&dir).unwrap(), [path.clone(), torn.clone()]);

        std::fs::write(&torn, "seq,t_s\n").unwrap();
        let e = read(&torn, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("nav-001.arrow") && e.contains("not an Arrow IPC file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
