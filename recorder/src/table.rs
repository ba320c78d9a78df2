//! A small reader for the run's CSV files (header line, comma-separated, no quoting): what `recorder plot` needs
//! to read `nav.csv`, `cycles.csv` and the supervisor's `sprt.csv` back.

use std::path::{Path, PathBuf};

use crate::error::RecorderError;

/// A CSV file read into memory.
#[derive(Debug, Clone)]
pub struct Table {
    path: PathBuf,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// Reads `path`: the first line is the header; blank lines are skipped; a row with another number of fields
    /// than the header is an error naming its line.
    pub fn read(path: &Path) -> Result<Table, RecorderError> {
        let text = std::fs::read_to_string(path).map_err(RecorderError::io(path))?;
        Table::parse(&text, path)
    }

    /// Parses CSV `text`; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Table, RecorderError> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let header: Vec<String> = match lines.next() {
            Some((_, line)) => line.split(',').map(|s| s.trim().to_string()).collect(),
            None => {
                return Err(RecorderError::csv(path, 1, "empty file".into()));
            }
        };
        let mut rows = Vec::new();
        for (i, line) in lines {
            let fields: Vec<String> = line.split(',').map(|s| s.trim().to_string()).collect();
            if fields.len() != header.len() {
                // A torn last line (the writer was killed mid-line) is skipped, anything else is an error.
                if i + 1 == text.lines().count() && !text.ends_with('\n') {
                    break;
                }
                return Err(RecorderError::csv(
                    path,
                    i + 1,
                    format!("{} fields, the header has {}", fields.len(), header.len()),
                ));
            }
            rows.push(fields);
        }
        Ok(Table { path: path.to_path_buf(), header, rows })
    }

    /// Number of data rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there is no data row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    fn index(&self, name: &str) -> Result<usize, RecorderError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            RecorderError::csv(&self.path, 1, format!("no column '{name}' (columns: {})", self.header.join(", ")))
        })
    }

    /// Column `name` as numbers; an empty field is `NaN`, anything else unparsable is an error naming the line.
    pub fn numbers(&self, name: &str) -> Result<Vec<f64>, RecorderError> {
        let i = self.index(name)?;
        self.rows
            .iter()
            .enumerate()
            .map(|(row, fields)| {
                let field = &fields[i];
                if field.is_empty() {
                    return Ok(f64::NAN);
                }
                field.parse::<f64>().map_err(|_| {
                    RecorderError::csv(&self.path, row + 2, format!("column '{name}': '{field}' is not a number"))
                })
            })
            .collect()
    }

    /// Column `name` as text.
    pub fn texts(&self, name: &str) -> Result<Vec<String>, RecorderError> {
        let i = self.index(name)?;
        Ok(self.rows.iter().map(|fields| fields[i].clone()).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_numbers_texts_and_names_errors() {
        let p = Path::new("x.csv");
        let t = Table::parse("a,b\n1,full\n,reduced\n\n2.5e3,full\n", p).unwrap();
        assert_eq!(t.len(), 3);
        let a = t.numbers("a").unwrap();
        assert_eq!(a[0], 1.0);
        assert!(a[1].is_nan());
        assert_eq!(a[2], 2500.0);
        assert_eq!(t.texts("b").unwrap(), ["full", "reduced", "full"]);
        let e = t.numbers("c").unwrap_err().to_string();
        assert!(e.starts_with("x.csv:1: no column 'c'"), "{e}");
        let e = Table::parse("a\nx\n", p).unwrap().numbers("a").unwrap_err().to_string();
        assert_eq!(e, "x.csv:2: column 'a': 'x' is not a number");
        let e = Table::parse("a,b\n1\n2,3\n", p).unwrap_err().to_string();
        assert_eq!(e, "x.csv:2: 1 fields, the header has 2");
        // A torn last line is dropped.
        assert_eq!(Table::parse("a,b\n1,2\n3", p).unwrap().len(), 1);
    }
}
