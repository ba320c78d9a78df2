//! What the per-cycle tables of the run directory share (`cycles.csv`, `modes.csv`, `sprt.csv`): a header line,
//! then one row a line, written and read through the `csv` crate as a row type of its own ([`TableRow`]). The
//! rows are positional (the header is the row type's [`TableRow::header`], checked on reading), so a row may
//! hold arrays of columns (one per parameter).
//!
//! Numbers: integers as such; floats in Rust's shortest round-trip form (`Display`), through [`Num`] (a value
//! that is not finite is an empty field) or [`display`] (every value as `Display` writes it, `NaN` included).
//!
//! [`TableWriter`] creates or appends to a table (a torn last line cut off first); [`read_table`] reads one back
//! (absent: `None`; a torn last line, the writer killed mid-line, is left out).

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::RecordError;

/// One row type of a table: its file name and header; serde writes and reads its fields in the header's order.
pub trait TableRow: Serialize + DeserializeOwned {
    /// The file name in `DIR/records/`.
    const FILE: &'static str;
    /// The columns, in the order serde writes the fields.
    fn header() -> Vec<String>;
}

/// A float column: shortest round-trip `Display` when finite, an empty field otherwise (read back as `NaN`).
/// Two are equal when their fields are: the same bits, or both not finite.
#[derive(Debug, Clone, Copy, Default)]
pub struct Num(pub f64);

impl PartialEq for Num {
    fn eq(&self, other: &Num) -> bool {
        self.0.to_bits() == other.0.to_bits() || !(self.0.is_finite() || other.0.is_finite())
    }
}

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() { serializer.collect_str(&self.0) } else { serializer.serialize_str("") }
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Num, D::Error> {
        nan_if_empty(deserializer).map(Num)
    }
}

/// Writes a float as `Display` does (`NaN`, `inf` included), for `#[serde(serialize_with)]`.
pub fn display<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.collect_str(value)
}

/// Reads a float, an empty field as `NaN`, for `#[serde(deserialize_with)]`.
pub fn nan_if_empty<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    let text = std::borrow::Cow::<str>::deserialize(deserializer)?;
    if text.is_empty() { Ok(f64::NAN) } else { text.parse().map_err(serde::de::Error::custom) }
}

/// A table being written: rows go through a buffer to the file; [`TableWriter::flush`] pushes them out.
pub struct TableWriter<R: TableRow> {
    path: PathBuf,
    out: csv::Writer<BufWriter<File>>,
    row: std::marker::PhantomData<R>,
}

impl<R: TableRow> TableWriter<R> {
    /// Creates the table `dir/R::FILE` anew with its header line.
    pub fn create(dir: &Path) -> Result<TableWriter<R>, RecordError> {
        let path = dir.join(R::FILE);
        let file = File::create(&path).map_err(RecordError::io(&path))?;
        let mut table = TableWriter::over(path, file);
        table.out.write_record(R::header()).map_err(|e| RecordError::table(&table.path, e))?;
        Ok(table)
    }

    /// Opens `dir/R::FILE` to append to it: a torn last line (the writer was killed mid-line) is cut off first; a
    /// file that is absent, empty or with another header is started anew.
    pub fn append(dir: &Path) -> Result<TableWriter<R>, RecordError> {
        let path = dir.join(R::FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return TableWriter::create(dir),
            Err(e) => return Err(RecordError::io(path)(e)),
        };
        if text.lines().next() != Some(R::header().join(",").as_str()) {
            return TableWriter::create(dir);
        }
        let keep = text.rfind('\n').map_or(0, |i| i + 1);
        let file = std::fs::OpenOptions::new().write(true).open(&path).map_err(RecordError::io(&path))?;
        file.set_len(keep as u64).map_err(RecordError::io(&path))?;
        drop(file);
        let file = std::fs::OpenOptions::new().append(true).open(&path).map_err(RecordError::io(&path))?;
        Ok(TableWriter::over(path, file))
    }

    fn over(path: PathBuf, file: File) -> TableWriter<R> {
        let out = csv::WriterBuilder::new().has_headers(false).from_writer(BufWriter::with_capacity(1 << 16, file));
        TableWriter { path, out, row: std::marker::PhantomData }
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one row (buffered).
    pub fn write(&mut self, row: &R) -> Result<(), RecordError> {
        self.out.serialize(row).map_err(|e| RecordError::table(&self.path, e))
    }

    /// Pushes the buffered rows to the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.out.flush().map_err(RecordError::io(&self.path))
    }
}

/// Reads the table `dir/R::FILE`: `Ok(None)` when absent; its first line must be `R::header()`; blank lines are
/// skipped and a torn last line (no newline at its end) is left out. A malformed row is an error naming the file
/// and its line.
pub fn read_table<R: TableRow>(dir: &Path) -> Result<Option<Vec<R>>, RecordError> {
    let path = dir.join(R::FILE);
    let mut text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RecordError::io(path)(e)),
    };
    text.truncate(text.rfind('\n').map_or(0, |i| i + 1));
    parse_table(&text, &path).map(Some)
}

/// Parses the rows of a table's `text` (see [`read_table`]); `path` names it in errors.
pub fn parse_table<R: TableRow>(text: &str, path: &Path) -> Result<Vec<R>, RecordError> {
    let mut reader = csv::ReaderBuilder::new().has_headers(false).from_reader(text.as_bytes());
    let mut records = reader.records();
    let header = match records.next() {
        Some(header) => header.map_err(|e| RecordError::table(path, e))?,
        None => return Err(RecordError::Csv { path: path.to_path_buf(), line: 1, message: "empty file".into() }),
    };
    let expected = R::header();
    if header.iter().ne(expected.iter().map(String::as_str)) {
        let message = format!("the header is not {}'s ({})", R::FILE, expected.join(","));
        return Err(RecordError::Csv { path: path.to_path_buf(), line: 1, message });
    }
    records.map(|record| record.and_then(|r| r.deserialize(None)).map_err(|e| RecordError::table(path, e))).collect()
}

/// Writes `rows` as the whole table `R::FILE` in `dir` (tests and tools that build a table at once).
pub fn write_table<R: TableRow>(dir: &Path, rows: &[R]) -> Result<(), RecordError> {
    let mut table = TableWriter::<R>::create(dir)?;
    for row in rows {
        table.write(row)?;
    }
    table.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Row {
        n: u64,
        name: String,
        x: Num,
        #[serde(serialize_with = "display", deserialize_with = "nan_if_empty")]
        y: f64,
        per: [Num; 2],
    }

    impl TableRow for Row {
        const FILE: &'static str = "t.csv";
        fn header() -> Vec<String> {
            ["n", "name", "x", "y", "per_a", "per_b"].map(String::from).to_vec()
        }
    }

    #[test]
    fn writes_and_reads_back_with_the_formats_of_display() {
        let dir = std::env::temp_dir().join(format!("records-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = u64::MAX - 1;
        let rows = [
            Row { n: big, name: "full".into(), x: Num(1.0), y: f64::NAN, per: [Num(1e-7), Num(f64::NAN)] },
            Row { n: 2, name: "reduced".into(), x: Num(f64::INFINITY), y: 0.5, per: [Num(2.5e20), Num(-0.0)] },
        ];
        write_table(&dir, &rows).unwrap();
        let text = std::fs::read_to_string(dir.join("t.csv")).unwrap();
        assert_eq!(
            text,
            format!("n,name,x,y,per_a,per_b\n{big},full,1,NaN,0.0000001,\n2,reduced,,0.5,250000000000000000000,-0\n")
        );
        let back = read_table::<Row>(&dir).unwrap().unwrap();
        assert_eq!(back[0].n, big, "integers are read exactly");
        assert!(back[0].y.is_nan() && back[0].per[1].0.is_nan() && back[1].x.0.is_nan());
        assert_eq!(back[1].per[0], Num(2.5e20));
        // A torn last line is left out, and cut off before appending.
        std::fs::write(dir.join("t.csv"), format!("{text}3,full,1")).unwrap();
        assert_eq!(read_table::<Row>(&dir).unwrap().unwrap().len(), 2);
        let mut table = TableWriter::<Row>::append(&dir).unwrap();
        table.write(&Row { n: 3, name: "x".into(), x: Num(3.0), y: 3.0, per: [Num(0.0); 2] }).unwrap();
        table.flush().unwrap();
        drop(table);
        assert_eq!(read_table::<Row>(&dir).unwrap().unwrap().len(), 3);
        // Errors name the file and line.
        std::fs::write(dir.join("t.csv"), "n,name,x,y,per_a,per_b\n1,a,b,1,2,3\n").unwrap();
        let e = read_table::<Row>(&dir).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("line: 2"), "{e}");
        std::fs::write(dir.join("t.csv"), "a,b\n").unwrap();
        let e = read_table::<Row>(&dir).unwrap_err().to_string();
        assert!(e.contains("t.csv:1: the header is not"), "{e}");
        std::fs::remove_file(dir.join("t.csv")).unwrap();
        assert!(read_table::<Row>(&dir).unwrap().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
