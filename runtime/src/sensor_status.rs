//! `DIR/checkpoints/NAME.status.json`: how far a paced publisher of `raw` (`sensor-sim run` or `replay`) is
//! ([`SensorStatus`]), so that no other process reads its private checkpoint. Written by the publisher with
//! every checkpoint (atomically, at every cycle end and at least every 100 ms of wall time), and once more as
//! soon as the run's last sample is sent (`finished`); read by the launcher's progress line, its `sim=` triggers
//! and the simulated time of its fault records, and by the consumers of `raw` at the end of a run: a consumer
//! whose buffer was full when the run's last samples were published never gets them, and learns here
//! ([`SensorStatus::source_finished`]) that nothing more will come ([`SourceEnd`]).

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
    /// Every sample of the run has been sent: `next_seq − 1` is the run's last `seq`, and whatever a
    /// subscriber's buffer does not hold by now it will never get.
    #[serde(default)]
    pub finished: bool,
}

/// The publishers of `raw` whose status a consumer looks at (`sensor-sim run`, `sensor-sim replay`).
pub const RAW_PUBLISHERS: [&str; 2] = ["sensor-sim", "replay"];

/// The source of `raw` has sent the run to its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceEnd {
    /// `seq` of the run's last sample.
    pub last_seq: u64,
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

    /// The end of the run, if a publisher of [`RAW_PUBLISHERS`] says it has sent every sample (one small
    /// file read per publisher: a consumer asks on its interval ticks, not per sample). A missing or
    /// unreadable file says nothing.
    pub fn source_finished(run_dir: &RunDir) -> Option<SourceEnd> {
        RAW_PUBLISHERS.iter().find_map(|process| match Self::read(run_dir, process) {
            Ok(Some(status)) if status.finished && status.next_seq > 0 => {
                Some(SourceEnd { last_seq: status.next_seq - 1 })
            }
            _ => None,
        })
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
        let status = SensorStatus { next_seq: 300, next_t_s: 3.0, finished: false };
        status.write(&run_dir, "sensor-sim").unwrap();
        assert_eq!(SensorStatus::read(&run_dir, "sensor-sim").unwrap(), Some(status));
        assert_eq!(SensorStatus::source_finished(&run_dir), None, "still publishing");
        SensorStatus { finished: true, ..status }.write(&run_dir, "replay").unwrap();
        assert_eq!(SensorStatus::source_finished(&run_dir), Some(SourceEnd { last_seq: 299 }));
        // A status without the key (written before it existed) is not finished.
        std::fs::write(SensorStatus::path(&run_dir, "replay"), r#"{"next_seq":5,"next_t_s":5.0}"#).unwrap();
        assert_eq!(SensorStatus::source_finished(&run_dir), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
