//! `DIR/checkpoints/estimator.status.json`: what the estimator tells other processes about its progress
//! ([`EstimatorStatus`]), so that none of them reads its private checkpoint. Written by the estimator with
//! every checkpoint whose figures changed (atomically, like the checkpoint next to it: before the estimate
//! it announces is published), read by the launcher's progress line and by a (re)started compensator.

use crate::RunDir;
use crate::checkpoint::{CheckpointError, load_checkpoint, save_checkpoint_compact};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The estimator's progress as its last checkpoint holds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EstimatorStatus {
    /// The open cycle (the number of cycles closed).
    pub cycle: u64,
    /// The active parameter set's mask (bit k: parameter f(k+1)); 0xFF is the full mode.
    pub active_mask: u8,
    /// The cycle of the last estimate published in this run (it is in the checkpoint before it goes out);
    /// `None` before the first.
    pub last_estimate_cycle: Option<u64>,
}

impl EstimatorStatus {
    /// The file in `run_dir`.
    pub fn path(run_dir: &RunDir) -> PathBuf {
        run_dir.file("checkpoints/estimator.status.json")
    }

    /// The status the estimator of `run_dir` wrote last; `Ok(None)` before it wrote one.
    pub fn read(run_dir: &RunDir) -> Result<Option<EstimatorStatus>, CheckpointError> {
        load_checkpoint(&Self::path(run_dir))
    }

    /// Writes it atomically (the estimator's call).
    pub fn write(&self, run_dir: &RunDir) -> Result<(), CheckpointError> {
        save_checkpoint_compact(&Self::path(run_dir), self)
    }

    /// Whether this is the full mode (all eight parameters active).
    pub fn full(&self) -> bool {
        self.active_mask == 0xFF
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Absent before the estimator wrote it; read back as written.
    #[test]
    fn round_trip() {
        let dir = std::env::temp_dir().join(format!("selforg-estimator-status-{}", std::process::id()));
        let run_dir = RunDir::new(&dir);
        run_dir.create().unwrap();
        assert_eq!(EstimatorStatus::read(&run_dir).unwrap(), None);
        let status = EstimatorStatus { cycle: 3, active_mask: 0x1C, last_estimate_cycle: Some(2) };
        status.write(&run_dir).unwrap();
        assert_eq!(EstimatorStatus::read(&run_dir).unwrap(), Some(status));
        assert!(!status.full());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
