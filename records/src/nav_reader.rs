//! The one typed reader of a run's per-sample nav record, whichever its format: [`read_nav`] streams the rows of
//! `DIR/records/nav-*.arrow` (in start order) and of `DIR/records/nav.csv` to a callback, one batch or one line
//! in memory at a time. The recorder's restart, the tests and the benchmarks read the record through it.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use protocol::payloads::{NavSample, TruthSample};

use crate::arrow_nav;
use crate::error::RecordError;
use crate::nav_csv::{NAV_COLUMNS, NAV_CSV, nav_header};
use crate::nav_row::NavRow;

/// What [`read_nav`] read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NavRead {
    /// Rows passed to the callback.
    pub rows: u64,
    /// The files read, in order.
    pub files: Vec<PathBuf>,
    /// Arrow files without a footer (their recorder was killed), read up to their last complete batch.
    pub torn: Vec<PathBuf>,
}

/// The nav record files in the records directory `dir`: the Arrow files in start order, then `nav.csv` (a run
/// has one or the other unless its format changed between recorder starts).
pub fn record_files(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let mut files = arrow_nav::files(dir)?;
    let csv = dir.join(NAV_CSV);
    if csv.exists() {
        files.push(csv);
    }
    Ok(files)
}

/// Calls `f` with every nav row recorded in the records directory `dir` ([`record_files`]). No record at all
/// gives no rows. A malformed file is an error naming the file (and the line, for CSV); a torn last CSV line is
/// skipped.
pub fn read_nav(dir: &Path, f: impl FnMut(NavRow)) -> Result<NavRead, RecordError> {
    read_files(&record_files(dir)?, f)
}

/// Calls `f` with every row of the nav record `files` in order (`.arrow` or CSV, by extension).
pub fn read_files(files: &[PathBuf], mut f: impl FnMut(NavRow)) -> Result<NavRead, RecordError> {
    let mut read = NavRead::default();
    for path in files {
        if path.extension().is_some_and(|e| e == "arrow") {
            let file = arrow_nav::read(path, &mut f)?;
            read.rows += file.rows;
            if file.torn {
                read.torn.push(path.clone());
            }
        } else {
            read.rows += read_csv(path, &mut f)?;
        }
        read.files.push(path.clone());
    }
    Ok(read)
}

/// All rows of the record in `dir`, sorted by `seq` (for tests and small runs: this holds every row).
pub fn nav_rows(dir: &Path) -> Result<Vec<NavRow>, RecordError> {
    let mut rows = Vec::new();
    read_nav(dir, |row| rows.push(row))?;
    rows.sort_by_key(|r| r.nav.seq);
    Ok(rows)
}

/// Streams `nav.csv` line by line (its header must be [`nav_header`]); returns the rows read.
fn read_csv(path: &Path, f: &mut impl FnMut(NavRow)) -> Result<u64, RecordError> {
    let file = std::fs::File::open(path).map_err(RecordError::io(path))?;
    let mut reader = std::io::BufReader::with_capacity(1 << 20, file);
    let error = |line: usize, message: String| RecordError::Csv { path: path.to_path_buf(), line, message };
    let mut line = String::new();
    let mut number = 0usize;
    let mut rows = 0;
    let mut fields: Vec<f64> = Vec::with_capacity(NAV_COLUMNS.len());
    loop {
        line.clear();
        let n = reader.read_line(&mut line).map_err(RecordError::io(path))?;
        if n == 0 {
            break;
        }
        number += 1;
        let complete = line.ends_with('\n');
        let text = line.trim_end_matches(['\n', '\r']);
        if number == 1 {
            if text != nav_header() {
                return Err(error(1, format!("header '{text}' is not the nav record's ('{}')", nav_header())));
            }
            continue;
        }
        if text.trim().is_empty() {
            continue;
        }
        fields.clear();
        let mut bad = None;
        for (i, field) in text.split(',').enumerate() {
            if field.is_empty() {
                fields.push(f64::NAN);
            } else if let Ok(v) = field.parse::<f64>() {
                fields.push(v);
            } else {
                bad.get_or_insert((i, field.to_string()));
                fields.push(f64::NAN);
            }
        }
        if fields.len() != NAV_COLUMNS.len() || bad.is_some() {
            if !complete {
                break; // a torn last line (the writer was killed mid-line)
            }
            return Err(match bad {
                Some((i, field)) => error(number, format!("column '{}': '{field}' is not a number", NAV_COLUMNS[i])),
                None => error(number, format!("{} fields, the header has {}", fields.len(), NAV_COLUMNS.len())),
            });
        }
        let c = &fields;
        let int = |v: f64| if v.is_finite() && v >= 0.0 { v as u64 } else { 0 };
        let nav = NavSample {
            seq: int(c[0]),
            t_s: c[1],
            velocity_mps: c[2],
            angle_rad: c[3],
            position_m: c[4],
            sigma_velocity_mps: c[5],
            sigma_angle_rad: c[6],
            sigma_position_m: c[7],
            compensation_id: int(c[8]),
            degraded: u8::from(c[9] != 0.0),
            ..NavSample::zeroed()
        };
        let truth = c[12].is_finite().then(|| TruthSample {
            seq: nav.seq,
            t_s: nav.t_s,
            vehicle_velocity_mps: c[10],
            vehicle_angle_rad: c[11],
            vehicle_position_m: c[12],
            error_velocity_mps: c[13],
            error_position_m: c[14],
            ..TruthSample::zeroed()
        });
        f(NavRow { nav, truth, latency_us: c[18] });
        rows += 1;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav_csv::write_nav_line;
    use records_fixtures::{nav, truth};

    #[test]
    fn reads_csv_rows_and_names_bad_lines() {
        let dir = std::env::temp_dir().join(format!("records-navreader-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut text = nav_header() + "\n";
        for seq in 0..5 {
            let row = NavRow { nav: nav(seq), truth: (seq != 2).then(|| truth(seq)), latency_us: 7.5 };
            write_nav_line(&mut text, &row);
            text.push('\n');
        }
        text.push_str("5,5,0,"); // torn
        std::fs::write(dir.join(NAV_CSV), &text).unwrap();
        let rows = nav_rows(&dir).unwrap();
        assert_eq!(rows.len(), 5);
        assert!(rows[2].truth.is_none() && rows[3].truth.is_some());
        assert_eq!(rows[4].compensated_error_position_m(), 3.0);
        assert_eq!(rows[1].nav.degraded, 1);

        let bad = text.replace("\n3,3.0,", "\n3,x,");
        std::fs::write(dir.join(NAV_CSV), bad).unwrap();
        let e = nav_rows(&dir).unwrap_err().to_string();
        assert!(e.ends_with("nav.csv:5: column 't_s': 'x' is not a number"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
