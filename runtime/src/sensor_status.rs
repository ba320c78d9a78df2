//! `DIR/checkpoints/NAME.status.json`: how far a paced publisher of `raw` (`sensor-sim run` or `replay`) is
//! ([`SensorStatus`]), so that no other process reads its private checkpoint. Written by the publisher with
//! every checkpoint (atomically, at every cycle end and at least every 100 ms of wall time), read by the
//! launcher's progress line, its `sim=` triggers and the simulated time of its fault records.

use crate::RunDir;
use crate::checkpoint::{CheckpointError, load_checkpoint, save_checkpoint_compact};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A paced publisher's progress as its last checkpoint holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorStatus {
    /// The next sample to publish (the number published so far).
    pub next_seq: u64,
    /// Simulated time of `next_seq` \[s\].
    pub next_t_s: f64,
}

impl SensorStatus {
    /// The file of publisher `process` in `run_dir`.
    pub fn path(run_dir: &RunDir, process: &str) -> PathBuf {
        run_dir.file(&format!("checkpoints/{process}.status.json"))
    }

    /// The status publisher `process` of `run_dir` wrote last; `Ok(None)` before it wrote one.
    pub fn read(run_dir: &RunDir, process: &str) -> Result<Option<SensorStatus>, CheckpointError> {
        load_checkpoint(&Self::path(run_dir, process))
    }

    /// Writes it atomically (the publisher's call).
    pub fn write(&self, run_dir: &RunDir, process: &str) -> Result<(), CheckpointError> {
        save_checkpoint_compact(&Self::path(run_dir, process), self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Absent before the publisher wrote it; read back as written.
    #[test]
    fn round_trip() {
        let dir = std::env::temp_dir().join(format!("selforg-sensor-status-{}", std::process::id()));
        let run_dir = RunDir::new(&dir);
        run_dir.create().unwrap();
        assert_eq!(SensorStatus::read(&run_dir, "sensor-sim").unwrap(), None);
        let status = SensorStatus { next_seq: 300, next_t_s: 3.0 };
        status.write(&run_dir, "sensor-sim").unwrap();
        assert_eq!(SensorStatus::read(&run_dir, "sensor-sim").unwrap(), Some(status));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
