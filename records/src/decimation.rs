//! [`Decimation`]: what the position picture draws, kept while recording, in memory that does not grow with the
//! run.
//!
//! The time axis \[0, `end_s`\] is cut into [`COLUMNS`] columns (about one per pixel of the picture's plotting
//! width). Per column it keeps, for each series the picture draws, the smallest and the largest value with the
//! simulated time of each ([`Extremes`]): a line through them, in time order, shows every spike and every extreme
//! of the full-rate series. The series: the uncompensated and the compensated position error, the compensated
//! error of the non-degraded samples only (the lower panel's scale), and the largest 1σ (the band's envelope).
//!
//! `recorder run` builds it and saves it as `DIR/records/decimation.json` at the end (≈ 0.3 MB whatever the
//! run's length); the analysis (`recorder plot`) draws from that file, never from the per-sample records.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::RecordError;
use crate::nav_row::NavRow;

/// File name of the saved decimation in `DIR/records/`.
pub const DECIMATION_JSON: &str = "decimation.json";

/// Columns of the time axis (the pictures are 1200 px wide, their plotting areas about 1100 px).
pub const COLUMNS: usize = 1200;

/// The smallest and the largest finite value seen in one column, with the simulated time \[s\] of each (the
/// first sample reaching it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Extremes {
    /// Smallest value.
    pub min: f64,
    /// Time of the smallest value \[s\].
    pub t_min_s: f64,
    /// Largest value.
    pub max: f64,
    /// Time of the largest value \[s\].
    pub t_max_s: f64,
}

impl Extremes {
    fn of(t_s: f64, v: f64) -> Extremes {
        Extremes { min: v, t_min_s: t_s, max: v, t_max_s: t_s }
    }

    fn add(slot: &mut Option<Extremes>, t_s: f64, v: f64) {
        if !v.is_finite() {
            return;
        }
        match slot {
            None => *slot = Some(Extremes::of(t_s, v)),
            Some(e) => {
                if v < e.min {
                    (e.min, e.t_min_s) = (v, t_s);
                }
                if v > e.max {
                    (e.max, e.t_max_s) = (v, t_s);
                }
            }
        }
    }

    /// The two points in time order (one when both are the same sample).
    pub fn points(&self) -> Vec<(f64, f64)> {
        let (a, b) = ((self.t_min_s, self.min), (self.t_max_s, self.max));
        if a == b {
            vec![a]
        } else if a.0 <= b.0 {
            vec![a, b]
        } else {
            vec![b, a]
        }
    }
}

/// One column of the time axis.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Column {
    /// Nav samples that fell into the column.
    pub samples: u64,
    /// Of which flagged degraded.
    pub degraded: u64,
    /// Of which without truth (their errors are unknown: the lines break here).
    pub without_truth: u64,
    /// Time of the first and the last sample \[s\].
    pub first_t_s: f64,
    /// Time of the last sample \[s\].
    pub last_t_s: f64,
    /// Uncompensated position error \[m\].
    pub uncompensated_m: Option<Extremes>,
    /// Compensated position error \[m\].
    pub compensated_m: Option<Extremes>,
    /// Compensated position error of the samples not flagged degraded \[m\].
    pub compensated_nominal_m: Option<Extremes>,
    /// Largest 1σ of the compensated position \[m\].
    pub sigma_max_m: Option<f64>,
    /// Largest 1σ of the non-degraded samples \[m\].
    pub sigma_nominal_max_m: Option<f64>,
}

/// The decimated series of a run (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decimation {
    /// End of the time axis \[s\] (the scenario's duration).
    pub end_s: f64,
    /// Smallest positive step between two consecutive samples seen \[s\] (the sample period): a longer stretch
    /// without samples than 1.5 of these breaks the lines. `None` before the second sample.
    pub min_step_s: Option<f64>,
    /// [`COLUMNS`] columns over \[0, `end_s`\].
    pub columns: Vec<Column>,
    #[serde(skip)]
    last_t_s: Option<f64>,
}

impl Decimation {
    /// An empty decimation of the time axis \[0, `end_s`\] (`end_s` ≤ 0 or not finite: \[0, 1\]).
    pub fn new(end_s: f64) -> Decimation {
        let end_s = if end_s.is_finite() && end_s > 0.0 { end_s } else { 1.0 };
        Decimation { end_s, min_step_s: None, columns: vec![Column::default(); COLUMNS], last_t_s: None }
    }

    /// The column of time `t_s` (times outside \[0, end_s\] go to the first or the last column).
    pub fn column_of(&self, t_s: f64) -> usize {
        let i = (t_s / self.end_s * COLUMNS as f64).floor();
        if i.is_nan() { 0 } else { (i.max(0.0) as usize).min(COLUMNS - 1) }
    }

    /// Adds one joined nav sample.
    pub fn add(&mut self, row: &NavRow) {
        let t_s = row.nav.t_s;
        if !t_s.is_finite() {
            return;
        }
        if let Some(last) = self.last_t_s {
            let step = t_s - last;
            if step > 0.0 && self.min_step_s.is_none_or(|m| step < m) {
                self.min_step_s = Some(step);
            }
        }
        self.last_t_s = Some(t_s);
        let i = self.column_of(t_s);
        let c = &mut self.columns[i];
        if c.samples == 0 {
            (c.first_t_s, c.last_t_s) = (t_s, t_s);
        } else {
            c.first_t_s = c.first_t_s.min(t_s);
            c.last_t_s = c.last_t_s.max(t_s);
        }
        c.samples += 1;
        let degraded = row.nav.degraded != 0;
        c.degraded += u64::from(degraded);
        if row.truth.is_none() {
            c.without_truth += 1;
        }
        Extremes::add(&mut c.uncompensated_m, t_s, row.uncompensated_error_position_m());
        let compensated = row.compensated_error_position_m();
        Extremes::add(&mut c.compensated_m, t_s, compensated);
        let sigma = row.nav.sigma_position_m;
        let larger = |slot: &mut Option<f64>| {
            if sigma.is_finite() && slot.is_none_or(|s| sigma > s) {
                *slot = Some(sigma);
            }
        };
        larger(&mut c.sigma_max_m);
        if !degraded {
            Extremes::add(&mut c.compensated_nominal_m, t_s, compensated);
            larger(&mut c.sigma_nominal_max_m);
        }
    }

    /// Whether the stretch between two consecutive non-empty columns `a` and `b` has no samples for longer than
    /// 1.5 sample periods (a gap in the data: the lines break there).
    pub fn gap_between(&self, a: &Column, b: &Column) -> bool {
        self.min_step_s.is_some_and(|step| b.first_t_s - a.last_t_s > 1.5 * step)
    }

    /// Nav samples added.
    pub fn samples(&self) -> u64 {
        self.columns.iter().map(|c| c.samples).sum()
    }

    /// Writes the decimation to `path` as JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<(), RecordError> {
        let bytes = serde_json::to_vec(self).expect("a decimation serializes");
        let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
        std::fs::write(&tmp, bytes).map_err(RecordError::io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(RecordError::io(path))
    }

    /// Reads a decimation saved by [`Decimation::save`]; an error names the file.
    pub fn load(path: &Path) -> Result<Decimation, RecordError> {
        let bytes = std::fs::read(path).map_err(RecordError::io(path))?;
        let malformed = |line, message| RecordError::Csv { path: path.to_path_buf(), line, message };
        let d: Decimation =
            serde_json::from_slice(&bytes).map_err(|e| malformed(e.line(), format!("not a decimation: {e}")))?;
        if d.columns.len() != COLUMNS || !(d.end_s.is_finite() && d.end_s > 0.0) {
            let message = format!("{} columns over end_s {} (expected {COLUMNS} over > 0)", d.columns.len(), d.end_s);
            return Err(malformed(1, message));
        }
        Ok(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::payloads::{NavSample, TruthSample};

    fn row(seq: u64, t_s: f64, compensated_m: f64, degraded: bool, truth: bool) -> NavRow {
        NavRow {
            nav: NavSample {
                seq,
                t_s,
                position_m: compensated_m,
                sigma_position_m: 10.0 + t_s * 1e-3,
                degraded: u8::from(degraded),
                ..NavSample::zeroed()
            },
            truth: truth.then(|| TruthSample {
                seq,
                t_s,
                error_position_m: 1000.0 * (t_s / 5000.0).sin(),
                ..TruthSample::zeroed()
            }),
            latency_us: 1.0,
        }
    }

    /// Every column's extremes are the batch min / max of its samples, and the overall extremes survive.
    #[test]
    fn keeps_the_extremes_of_every_column() {
        let n = 100_000u64;
        let end_s = n as f64 / 10.0;
        let mut d = Decimation::new(end_s);
        let rows: Vec<NavRow> = (0..n)
            .map(|seq| {
                let t = seq as f64 / 10.0;
                let spike = if seq == 54_321 { 900.0 } else { 0.0 };
                row(seq, t, 5.0 * (t / 90.0).sin() + spike, seq < 3600, seq != 777)
            })
            .collect();
        rows.iter().for_each(|r| d.add(r));
        assert_eq!(d.samples(), n);
        assert!((d.min_step_s.unwrap() - 0.1).abs() < 1e-9, "{:?}", d.min_step_s);
        for (i, c) in d.columns.iter().enumerate() {
            let mine: Vec<&NavRow> = rows.iter().filter(|r| d.column_of(r.nav.t_s) == i).collect();
            assert_eq!(c.samples, mine.len() as u64);
            let values: Vec<f64> = mine.iter().map(|r| r.compensated_error_position_m()).collect();
            let e = c.compensated_m.unwrap();
            assert_eq!(e.min, values.iter().copied().fold(f64::INFINITY, f64::min));
            assert_eq!(e.max, values.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        }
        let top = d.columns.iter().filter_map(|c| c.compensated_m).map(|e| e.max).fold(f64::MIN, f64::max);
        assert!((top - (900.0 + 5.0 * (5432.1f64 / 90.0).sin())).abs() < 1e-9, "the spike survives: {top}");
        assert_eq!(d.columns.iter().map(|c| c.without_truth).sum::<u64>(), 1);
        assert_eq!(d.columns.iter().map(|c| c.degraded).sum::<u64>(), 3600);

        let path = std::env::temp_dir().join(format!("recorder-decimation-{}.json", std::process::id()));
        d.save(&path).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() < 1_000_000);
        assert_eq!(Decimation::load(&path).unwrap(), Decimation { last_t_s: None, ..d });
        std::fs::write(&path, "{\"end_s\": 1}").unwrap();
        let e = Decimation::load(&path).unwrap_err().to_string();
        assert!(e.contains("not a decimation"), "{e}");
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn gaps_are_longer_than_one_and_a_half_periods() {
        let mut d = Decimation::new(100.0);
        for (seq, t) in [0.0, 1.0, 2.0, 60.0, 61.0].into_iter().enumerate() {
            d.add(&row(seq as u64, t, 1.0, false, true));
        }
        let filled: Vec<Column> = d.columns.iter().copied().filter(|c| c.samples > 0).collect();
        assert_eq!(filled.len(), 5);
        assert!(!d.gap_between(&filled[0], &filled[1]));
        assert!(d.gap_between(&filled[2], &filled[3]));
    }
}
