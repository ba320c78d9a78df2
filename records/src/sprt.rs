//! `DIR/records/sprt.csv`: the supervisor's sequential tests, one [`SprtRow`] per cycle and monitored parameter
//! (written by the supervisor while it runs, appended to across its restarts; read by the analysis for
//! `sprt.svg`). In reduced mode a row per monitored test (Λ of its leading side, ln B, ln A); in full mode the
//! full → reduced check of the parameter that decided (f̃/σ, −k, +k). Floats as `Display` writes them.

use std::path::Path;

use model::Param;
use serde::{Deserialize, Serialize};

use crate::decision::Decision;
use crate::error::RecordError;
use crate::table::{TableRow, display, nan_if_empty, read_table};

/// File name of the supervisor's per-cycle sequential-test record.
pub const SPRT_CSV: &str = "sprt.csv";

/// Columns of `sprt.csv`.
pub const SPRT_COLUMNS: [&str; 7] =
    ["cycle", "t1_s", "param", "statistic", "threshold_low", "threshold_high", "decision"];

/// One row of `sprt.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SprtRow {
    /// `Estimate::cycle` the test was updated with.
    pub cycle: u64,
    /// The cycle's end \[s\] (simulated).
    #[serde(serialize_with = "display", deserialize_with = "nan_if_empty")]
    pub t1_s: f64,
    /// The monitored parameter.
    pub param: Param,
    /// The statistic (dimensionless).
    #[serde(serialize_with = "display", deserialize_with = "nan_if_empty")]
    pub statistic: f64,
    /// Its lower threshold.
    #[serde(serialize_with = "display", deserialize_with = "nan_if_empty")]
    pub threshold_low: f64,
    /// Its upper threshold.
    #[serde(serialize_with = "display", deserialize_with = "nan_if_empty")]
    pub threshold_high: f64,
    /// The cycle's decision.
    pub decision: Decision,
}

impl TableRow for SprtRow {
    const FILE: &'static str = SPRT_CSV;
    fn header() -> Vec<String> {
        SPRT_COLUMNS.map(String::from).to_vec()
    }
}

/// Reads `sprt.csv` of the records directory `dir` (`Ok(None)` when absent).
pub fn read_sprt(dir: &Path) -> Result<Option<Vec<SprtRow>>, RecordError> {
    read_table(dir)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{parse_table, write_table};

    #[test]
    fn rows_read_back_as_written() {
        let dir = std::env::temp_dir().join(format!("records-sprt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let row = |cycle, statistic| SprtRow {
            cycle,
            t1_s: 600.0 * cycle as f64,
            param: Param::GyroDrift,
            statistic,
            threshold_low: -4.59511985013459,
            threshold_high: 6.906754778648554,
            decision: Decision::Stay,
        };
        write_table(&dir, &[row(1, -0.25), row(2, f64::NAN)]).unwrap();
        let text = std::fs::read_to_string(dir.join(SPRT_CSV)).unwrap();
        assert_eq!(
            text,
            "cycle,t1_s,param,statistic,threshold_low,threshold_high,decision\n\
             1,600,gyro_drift_radps,-0.25,-4.59511985013459,6.906754778648554,stay\n\
             2,1200,gyro_drift_radps,NaN,-4.59511985013459,6.906754778648554,stay\n"
        );
        let back = parse_table::<SprtRow>(&text, Path::new(SPRT_CSV)).unwrap();
        assert_eq!(back[0], row(1, -0.25));
        assert!(back[1].statistic.is_nan());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
