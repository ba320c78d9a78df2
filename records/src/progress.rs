//! `DIR/progress.json`: how far the run is as the recorder has recorded it ([`Progress`]), for the launcher's
//! progress line. The recorder replaces it atomically (a reader never sees half of it) at most every 250 ms
//! while data flows, and once more, with `finished: true`, when it ends; `null` where a value is not known yet.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::RecordError;

/// File name of the progress file in the run directory.
pub const PROGRESS_JSON: &str = "progress.json";

/// The content of `DIR/progress.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Wall seconds since this start of the recorder.
    pub wall_s: f64,
    /// Distinct nav samples recorded so far (restored ones included).
    pub samples: u64,
    /// Samples the run has (`Scenario::sample_count`).
    pub samples_expected: u64,
    /// Nav samples per wall second since the previous write of the file (0 in the first one).
    pub samples_per_s: f64,
    /// Simulated time of the newest nav sample \[s\], `null` before the first.
    pub sim_t_s: Option<f64>,
    /// The scenario's duration \[s\].
    pub duration_s: f64,
    /// Cycles estimated so far (the newest estimate's cycle + 1).
    pub cycles: u64,
    /// Cycles the run has.
    pub cycles_expected: u64,
    /// Mode of the newest estimate (`full` / `reduced`), `null` before the first.
    pub mode: Option<String>,
    /// Raw samples never received so far (gaps in `seq`; the summary's `samples.raw_gaps`).
    pub lost: u64,
    /// Wall seconds left at the current rate, `null` while unknown (no rate yet).
    pub eta_s: Option<f64>,
    /// Whether the recorder has ended (its summary is written).
    pub finished: bool,
}

/// `dir/progress.json`.
pub fn progress_path(dir: &Path) -> PathBuf {
    dir.join(PROGRESS_JSON)
}

/// `dir/progress.json` read; `Ok(None)` before the recorder wrote one.
pub fn read_progress(dir: &Path) -> Result<Option<Progress>, RecordError> {
    let path = progress_path(dir);
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes).map(Some).map_err(|source| RecordError::Json { path, source }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(RecordError::io(path)(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Absent before the recorder wrote it; a file with unknown values (`null`) is read.
    #[test]
    fn absent_and_partial() {
        let dir = std::env::temp_dir().join(format!("records-progress-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(read_progress(&dir).unwrap(), None);
        let text = r#"{"wall_s":1.0,"samples":10,"samples_expected":100,"samples_per_s":0.0,"sim_t_s":null,
            "duration_s":100.0,"cycles":0,"cycles_expected":2,"mode":null,"lost":0,"eta_s":null,"finished":false}"#;
        std::fs::write(progress_path(&dir), text).unwrap();
        let progress = read_progress(&dir).unwrap().unwrap();
        assert_eq!((progress.samples, progress.sim_t_s, progress.mode), (10, None, None));
        std::fs::write(progress_path(&dir), "{").unwrap();
        assert!(read_progress(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
