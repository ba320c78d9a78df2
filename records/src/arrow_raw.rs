//! The raw record: every raw sample the recorder received, as Arrow IPC files `DIR/records/raw-000.arrow`,
//! `raw-001.arrow`, … (one per start of the recorder), written only with `[record] raw = "all"`. It is what a
//! replay publishes again (`sensor-sim replay`), so it keeps every field of `selforg.RawSample.v1`.
//!
//! # Format
//! One row per distinct `seq` received (a sample published twice by a restarted sensor-sim is written once), in
//! the order received, the columns of [`RAW_COLUMNS`]: `seq`, `sensor_instance`, `origin_ns`, `intended_ns`
//! UInt64; `meters_present` UInt8 (bit 0 velocity, bit 1 angle, bit 2 position); every other column Float64 in
//! the SI unit of its name. No nulls. 113 bytes of columns per sample (≈ 0.98 GB per day at 100 Hz). Batches,
//! flushing and a recorder killed before the footer work as in the nav record ([`arrow_file`]: batches
//! of [`BATCH_ROWS`], written at every cycle end and at least every [`FLUSH_INTERVAL`]; a torn file is read
//! up to its last complete batch and repaired by the next start of the recorder).
//!
//! A file's schema metadata `selforg.record` says `raw v1`; [`read`] refuses a file whose columns differ.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{ArrayRef, Float64Array, RecordBatch, UInt8Array, UInt64Array};
use arrow_schema::{ArrowError, DataType, Field, Schema, SchemaRef};
use protocol::payloads::RawSample;

use crate::arrow_file::{self, ArrowRecord, ArrowWriter, BatchColumns, column};
pub use crate::arrow_file::{BATCH_ROWS, FLUSH_INTERVAL, FileRead};
use crate::error::RecordError;

/// Columns of the raw record, in order (the fields of `RawSample` but its padding).
pub const RAW_COLUMNS: [&str; 15] = [
    "seq",
    "t_s",
    "ins_velocity_mps",
    "ins_angle_rad",
    "ins_position_m",
    "meter_velocity_mps",
    "meter_angle_rad",
    "meter_position_m",
    "sigma_velocity_mps",
    "sigma_angle_rad",
    "sigma_position_m",
    "meters_present",
    "sensor_instance",
    "origin_ns",
    "intended_ns",
];

/// Column indices: the ten Float64 columns (`t_s` … `sigma_position_m`), then the presence bits and the ids.
const FLOATS: std::ops::Range<usize> = 1..11;
const PRESENT: usize = 11;
const INSTANCE: usize = 12;
const ORIGIN: usize = 13;
const INTENDED: usize = 14;

/// Bytes of columns per sample (seq, 10 floats, the presence byte, instance and two stamps).
pub const BYTES_PER_SAMPLE: usize = 8 + 10 * 8 + 1 + 3 * 8;

/// The raw record as an [`ArrowRecord`]: one [`RawSample`] per row.
pub struct RawRecord;

/// Writes one `raw-NNN.arrow` file (see the module docs).
pub type ArrowRawWriter<W> = ArrowWriter<RawRecord, W>;

/// File name of the raw record of recorder start `index` (0 = the first start of the run).
pub fn file_name(index: usize) -> String {
    arrow_file::file_name::<RawRecord>(index)
}

/// The raw record files `raw-NNN.arrow` in `dir`, in start order (none when `dir` does not exist).
pub fn files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    arrow_file::files::<RawRecord>(dir)
}

/// The schema of the raw record (see the module docs).
pub fn schema() -> SchemaRef {
    let fields: Vec<Field> = RAW_COLUMNS
        .iter()
        .enumerate()
        .map(|(i, name)| match i {
            0 | INSTANCE | ORIGIN | INTENDED => Field::new(*name, DataType::UInt64, false),
            PRESENT => Field::new(*name, DataType::UInt8, false),
            _ => Field::new(*name, DataType::Float64, false),
        })
        .collect();
    Arc::new(Schema::new(fields))
}

impl ArrowRecord for RawRecord {
    type Row = RawSample;
    type Columns = Columns;
    const NAME: &'static str = "raw";
    const COLUMNS: &'static [&'static str] = &RAW_COLUMNS;
    const METADATA: &'static str = "raw v1: every field of selforg.RawSample.v1, one row per seq, SI units";

    fn schema() -> SchemaRef {
        schema()
    }

    fn rows_of(batch: &RecordBatch, path: &Path, f: &mut impl FnMut(RawSample)) -> Result<(), RecordError> {
        let u64s = |i: usize| column::<RawRecord, UInt64Array>(batch, i, path);
        let seq = u64s(0)?;
        let floats: Vec<&Float64Array> =
            FLOATS.map(|i| column::<RawRecord, Float64Array>(batch, i, path)).collect::<Result<_, _>>()?;
        let present = column::<RawRecord, UInt8Array>(batch, PRESENT, path)?;
        let (instance, origin, intended) = (u64s(INSTANCE)?, u64s(ORIGIN)?, u64s(INTENDED)?);
        for r in 0..batch.num_rows() {
            let v = |k: usize| floats[k].value(r);
            let mut raw = RawSample::zeroed();
            raw.seq = seq.value(r);
            raw.t_s = v(0);
            [raw.ins_velocity_mps, raw.ins_angle_rad, raw.ins_position_m] = [v(1), v(2), v(3)];
            [raw.meter_velocity_mps, raw.meter_angle_rad, raw.meter_position_m] = [v(4), v(5), v(6)];
            [raw.sigma_velocity_mps, raw.sigma_angle_rad, raw.sigma_position_m] = [v(7), v(8), v(9)];
            raw.meters_present = present.value(r);
            raw.sensor_instance = instance.value(r);
            raw.origin_ns = origin.value(r);
            raw.intended_ns = intended.value(r);
            f(raw);
        }
        Ok(())
    }
}

/// The rows of one raw batch being filled, column by column.
pub struct Columns {
    seq: Vec<u64>,
    floats: [Vec<f64>; 10],
    present: Vec<u8>,
    instance: Vec<u64>,
    origin: Vec<u64>,
    intended: Vec<u64>,
}

impl BatchColumns<RawSample> for Columns {
    fn with_capacity(n: usize) -> Columns {
        Columns {
            seq: Vec::with_capacity(n),
            floats: std::array::from_fn(|_| Vec::with_capacity(n)),
            present: Vec::with_capacity(n),
            instance: Vec::with_capacity(n),
            origin: Vec::with_capacity(n),
            intended: Vec::with_capacity(n),
        }
    }

    fn len(&self) -> usize {
        self.seq.len()
    }

    fn push(&mut self, r: &RawSample) {
        self.seq.push(r.seq);
        let floats = [
            r.t_s,
            r.ins_velocity_mps,
            r.ins_angle_rad,
            r.ins_position_m,
            r.meter_velocity_mps,
            r.meter_angle_rad,
            r.meter_position_m,
            r.sigma_velocity_mps,
            r.sigma_angle_rad,
            r.sigma_position_m,
        ];
        for (column, value) in self.floats.iter_mut().zip(floats) {
            column.push(value);
        }
        self.present.push(r.meters_present);
        self.instance.push(r.sensor_instance);
        self.origin.push(r.origin_ns);
        self.intended.push(r.intended_ns);
    }

    fn into_batch(self, schema: &SchemaRef) -> Result<RecordBatch, ArrowError> {
        let mut arrays: Vec<ArrayRef> = Vec::with_capacity(RAW_COLUMNS.len());
        arrays.push(Arc::new(UInt64Array::from(self.seq)));
        arrays.extend(self.floats.into_iter().map(|c| Arc::new(Float64Array::from(c)) as ArrayRef));
        arrays.push(Arc::new(UInt8Array::from(self.present)));
        for column in [self.instance, self.origin, self.intended] {
            arrays.push(Arc::new(UInt64Array::from(column)));
        }
        RecordBatch::try_new(schema.clone(), arrays)
    }
}

/// Calls `f` with every sample of the raw file `path`, batch by batch (memory: one batch); a file without a
/// footer is read up to its last complete batch. The samples come back field for field as written
/// (`_pad` zero).
pub fn read(path: &Path, f: &mut impl FnMut(RawSample)) -> Result<FileRead, RecordError> {
    arrow_file::read::<RawRecord>(path, f)
}

/// Makes the C allocator give every freed block of ≥ 128 KiB back to the system at once (glibc: a fixed
/// `M_MMAP_THRESHOLD`). A reader of a long record allocates and frees one ≈ 1.9 MB batch after the other; with
/// glibc's default (a threshold that rises to the largest block freed) those blocks come from the heap, and a
/// replay publishing meanwhile grew from 14 MB to 21 and 29 MB at 86 400, 504 000 and 864 000 samples; with
/// the fixed threshold it stays at 15 MB. Call it once at the start of a process that streams a record.
pub fn return_batch_memory_to_the_system() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes a setting of the allocator; called before the reading starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

/// Rewrites a raw file without a footer as a valid file holding its complete batches; the rows kept, `None`
/// when the file was valid already.
pub fn repair(path: &Path) -> Result<Option<u64>, RecordError> {
    arrow_file::repair::<RawRecord>(path)
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::io::BufWriter;

    use super::*;
    use crate::arrow_nav;
    use records_fixtures::raw;

    /// Every field comes back bit for bit; a torn file is read up to its last batch and repaired; a file of
    /// another record is refused with its name.
    #[test]
    fn writes_reads_and_repairs_every_field() {
        let dir = std::env::temp_dir().join(format!("records-arrow-raw-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(file_name(0));
        let mut w = ArrowRawWriter::new(&path, BufWriter::new(File::create(&path).unwrap()), 1000).unwrap();
        let written: Vec<RawSample> = (0..2500).map(raw).collect();
        written.iter().for_each(|r| w.push(r).unwrap());
        w.finish().unwrap();
        assert_eq!(w.rows(), 2500);
        drop(w);
        let mut back = Vec::new();
        assert_eq!(read(&path, &mut |r| back.push(r)).unwrap(), FileRead { rows: 2500, torn: false });
        assert_eq!(back, written, "every field, bit for bit");

        let torn = dir.join(file_name(1));
        let mut w = ArrowRawWriter::new(&torn, BufWriter::new(File::create(&torn).unwrap()), 1000).unwrap();
        (0..2500).for_each(|s| w.push(&raw(s)).unwrap());
        w.flush_bytes();
        drop(w);
        let bytes = std::fs::read(&torn).unwrap();
        std::fs::write(&torn, &bytes[..bytes.len() - 100]).unwrap();
        assert_eq!(read(&torn, &mut |_| {}).unwrap(), FileRead { rows: 1000, torn: true });
        assert_eq!(repair(&torn).unwrap(), Some(1000));
        assert_eq!(read(&torn, &mut |_| {}).unwrap(), FileRead { rows: 1000, torn: false });
        assert_eq!(files(&dir).unwrap(), [path.clone(), torn.clone()]);

        // A nav record is not a raw record.
        let nav = dir.join("nav-000.arrow");
        let mut w = arrow_nav::ArrowNavWriter::create(&nav).unwrap();
        let row = crate::NavRow { nav: records_fixtures::nav(1), truth: None, latency_us: 1.0 };
        w.push(&row).unwrap();
        w.finish().unwrap();
        drop(w);
        let e = read(&nav, &mut |_| {}).unwrap_err().to_string();
        assert!(e.contains("nav-000.arrow") && e.contains("not a raw record"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
