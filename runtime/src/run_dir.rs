//! The run directory's layout, in one place.
//!
//! ```text
//! DIR/pids/NAME.pid              written by the launcher (`selforg launch`) while NAME runs
//! DIR/logs/NAME.log              stderr of NAME (the launcher redirects it there)
//! DIR/checkpoints/NAME.json      state NAME restores when restarted with the same DIR
//! DIR/latency/HOP.hdr            HDR histogram of one hop (V2 deflate serialization), written by the receiver
//! DIR/stats/NAME.json           counters of received, rejected and lost samples of NAME
//! DIR/status/NAME.json, .beat    NAME's first publication and heartbeat (crate::status, crate::heartbeat)
//! DIR/records/                   per-sample (Arrow IPC or CSV) and per-cycle records (recorder)
//! DIR/summary.json               the run's summary (recorder)
//! ```
//!
//! Every file of a run directory: `docs/running.md`, "The run directory".

use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    pub fn new(root: impl Into<PathBuf>) -> RunDir {
        RunDir { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Creates the sub-directories a process writes to.
    pub fn create(&self) -> std::io::Result<()> {
        for sub in ["pids", "logs", "checkpoints", "latency", "records", "stats"] {
            std::fs::create_dir_all(self.root.join(sub))?;
        }
        Ok(())
    }

    pub fn checkpoint(&self, process: &str) -> PathBuf {
        self.root.join("checkpoints").join(format!("{process}.json"))
    }

    pub fn stats(&self, process: &str) -> PathBuf {
        self.root.join("stats").join(format!("{process}.json"))
    }

    pub fn latency(&self, hop: &str) -> PathBuf {
        self.root.join("latency").join(format!("{hop}.hdr"))
    }

    pub fn record(&self, name: &str) -> PathBuf {
        self.root.join("records").join(name)
    }

    pub fn summary(&self) -> PathBuf {
        self.root.join("summary.json")
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }
}
