//! The per-sample record as Arrow IPC files (Feather v2): `DIR/records/nav-000.arrow`, `nav-001.arrow`, … — one
//! file per start of the recorder, the columns of [`NAV_COLUMNS`] with native types.
//!
//! # Format
//! - `seq`, `compensation_id`: UInt64; `degraded`: Boolean; every other column Float64 in the SI unit of its
//!   name. The truth columns (`true_*`, `uncompensated_error_*`, `compensated_error_*`) are null where the nav
//!   sample has no truth sample (CSV: an empty field).
//! - Batches, flushing, torn files and their repair: [`arrow_file`] (batches of [`BATCH_ROWS`], written at
//!   every cycle end and at least every [`FLUSH_INTERVAL`]; a file without a footer is read up to its last
//!   complete batch and rewritten as a valid file by the next start of the recorder).
//!
//! Load all of a run's files with polars: `pl.concat([pl.read_ipc(f, memory_map=True) for f in
//! sorted(glob("records/nav-*.arrow"))])`, or `pl.scan_ipc("records/nav-*.arrow")`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, BooleanArray, Float64Array, RecordBatch, UInt64Array};
use arrow_schema::{ArrowError, DataType, Field, Schema, SchemaRef};
use protocol::payloads::{NavSample, TruthSample};

use crate::arrow_file::{self, ArrowRecord, ArrowWriter, BatchColumns, column};
pub use crate::arrow_file::{BATCH_ROWS, FLUSH_INTERVAL, FileRead};
use crate::error::RecordError;
use crate::nav_csv::NAV_COLUMNS;
use crate::nav_row::NavRow;

/// Column indices: the 7 leading Float64 columns (`t_s` … `sigma_position_m`) and the 8 truth columns.
const LEADING: [usize; 7] = [1, 2, 3, 4, 5, 6, 7];
const COMPENSATION_ID: usize = 8;
const DEGRADED: usize = 9;
const TRUTH: [usize; 8] = [10, 11, 12, 13, 14, 15, 16, 17];
const LATENCY: usize = 18;

/// The nav record as an [`ArrowRecord`]: one [`NavRow`] per row.
pub struct NavRecord;

/// Writes one `nav-NNN.arrow` file (see the module docs).
pub type ArrowNavWriter<W> = ArrowWriter<NavRecord, W>;

/// File name of the record of recorder start `index` (0 = the first start of the run).
pub fn file_name(index: usize) -> String {
    arrow_file::file_name::<NavRecord>(index)
}

/// The record files `nav-NNN.arrow` in `dir`, in start order.
pub fn files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    arrow_file::files::<NavRecord>(dir)
}

/// Calls `f` with every row of the Arrow nav file `path`, batch by batch (memory: one batch). A file without a
/// footer is read up to its last complete batch.
pub fn read(path: &Path, f: &mut impl FnMut(NavRow)) -> Result<FileRead, RecordError> {
    arrow_file::read::<NavRecord>(path, f)
}

/// Rewrites a nav file without a footer as a valid file holding its complete batches, one batch in memory at a
/// time. Returns the rows kept, `None` when the file was valid already.
pub fn repair(path: &Path) -> Result<Option<u64>, RecordError> {
    arrow_file::repair::<NavRecord>(path)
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

impl ArrowRecord for NavRecord {
    type Row = NavRow;
    type Columns = Columns;
    const NAME: &'static str = "nav";
    const COLUMNS: &'static [&'static str] = &NAV_COLUMNS;
    const METADATA: &'static str = "nav v1: one row per nav sample joined with its truth, SI units";

    fn schema() -> SchemaRef {
        schema()
    }

    fn rows_of(batch: &RecordBatch, path: &Path, f: &mut impl FnMut(NavRow)) -> Result<(), RecordError> {
        let float = |i: usize| column::<NavRecord, Float64Array>(batch, i, path);
        let seq = column::<NavRecord, UInt64Array>(batch, 0, path)?;
        let leading: Vec<&Float64Array> = LEADING.iter().map(|&i| float(i)).collect::<Result<_, _>>()?;
        let compensation_id = column::<NavRecord, UInt64Array>(batch, COMPENSATION_ID, path)?;
        let degraded = column::<NavRecord, BooleanArray>(batch, DEGRADED, path)?;
        let truth: Vec<&Float64Array> = TRUTH.iter().map(|&i| float(i)).collect::<Result<_, _>>()?;
        let latency = float(LATENCY)?;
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
        Ok(())
    }
}

/// The rows of one nav batch being filled, column by column.
pub struct Columns {
    seq: Vec<u64>,
    leading: [Vec<f64>; 7],
    compensation_id: Vec<u64>,
    degraded: Vec<bool>,
    truth: [Vec<f64>; 8],
    has_truth: Vec<bool>,
    latency_us: Vec<f64>,
}

impl BatchColumns<NavRow> for Columns {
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
        let leading = [
            n.t_s,
            n.velocity_mps,
            n.angle_rad,
            n.position_m,
            n.sigma_velocity_mps,
            n.sigma_angle_rad,
            n.sigma_position_m,
        ];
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

    /// The truth columns are null where a row has no truth (all valid, without a null buffer, when every row
    /// has it).
    fn into_batch(self, schema: &SchemaRef) -> Result<RecordBatch, ArrowError> {
        let all_truth = self.has_truth.iter().all(|h| *h);
        let mut arrays: Vec<ArrayRef> = Vec::with_capacity(NAV_COLUMNS.len());
        arrays.push(Arc::new(UInt64Array::from(self.seq)));
        arrays.extend(self.leading.into_iter().map(|c| Arc::new(Float64Array::from(c)) as ArrayRef));
        arrays.push(Arc::new(UInt64Array::from(self.compensation_id)));
        arrays.push(Arc::new(BooleanArray::from(self.degraded)));
        for column in self.truth {
            let array = if all_truth {
                Float64Array::from(column)
            } else {
                column.iter().zip(&self.has_truth).map(|(v, has)| has.then_some(*v)).collect()
            };
            arrays.push(Arc::new(array));
        }
        arrays.push(Arc::new(Float64Array::from(self.latency_us)));
        RecordBatch::try_new(schema.clone(), arrays)
    }
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::io::BufWriter;

    use arrow_ipc::reader::FileReader;

    use super::*;
    use records_fixtures::{nav, truth};

    fn row(seq: u64) -> NavRow {
        NavRow { nav: nav(seq), truth: (seq % 5 != 3).then(|| truth(seq)), latency_us: seq as f64 }
    }

    /// Rows written in batches come back equal, nulls where there was no truth; a file without its footer (a
    /// killed writer) is read up to its last batch and repaired into a valid file.
    #[test]
    fn writes_reads_and_repairs() {
        let dir = std::env::temp_dir().join(format!("records-arrow-nav-{}", std::process::id()));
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
            assert_eq!(
                (a.nav.degraded, a.nav.position_m, a.latency_us),
                (b.nav.degraded, b.nav.position_m, b.latency_us)
            );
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
        w.flush_bytes();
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
