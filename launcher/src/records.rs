//! What the launcher records in the run directory, as serde types: restarts, injected faults, recoveries.
//!
//! ```text
//! DIR/restarts.json   [Restart, …]                                  rewritten at each restart
//! DIR/faults.jsonl    one Injected per line, in the order they happened
//! DIR/faults.json     {"injected": [Injected, …], "recoveries": [Recovery, …], "stalled": [Stalled, …]}
//!                     rewritten at each change
//! ```
//!
//! `stalled` lists every stall the heartbeats showed ([`crate::liveness`]), injected (`--stall`) or not.
//!
//! The recorder copies `restarts.json` and `faults.json` into `summary.json` and lists `faults.jsonl` as
//! `injected_faults` (it reads them as JSON values, so these types are the format's definition). Times are
//! UTC stamps for people; durations are measured on CLOCK_MONOTONIC.

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use records::launcher::{Faults, Injected, Moment, NotInjected, OnStall, Recovery, Restart, Stalled};

#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct RecordError {
    pub path: PathBuf,
    #[source]
    pub source: std::io::Error,
}

/// The launcher's files of one run, kept in memory and rewritten as they change.
///
/// Once the run has begun, a file that cannot be written (a full disk, the run directory removed) does not end
/// the run: the failure is said once per file, kept in [`Records::write_failures`] for the run's final line,
/// and the next change tries again (the file in memory is complete, so one later success repairs it).
#[derive(Debug)]
pub struct Records {
    dir: PathBuf,
    pub restarts: Vec<Restart>,
    pub faults: Faults,
    /// The first write failure of each file since the run began.
    pub write_failures: Vec<RecordError>,
}

impl Records {
    /// Starts the files of a run: `restarts.json` = `[]`, `faults.json` empty; `faults.jsonl` is appended to
    /// (a resumed run keeps the earlier lines). A failure here is the run's: nothing has started yet.
    pub fn create(dir: &Path) -> Result<Records, RecordError> {
        let records = Records {
            dir: dir.to_path_buf(),
            restarts: Vec::new(),
            faults: Faults::default(),
            write_failures: Vec::new(),
        };
        records.try_write("restarts.json", &records.restarts)?;
        records.try_write("faults.json", &records.faults)?;
        let jsonl = dir.join("faults.jsonl");
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&jsonl)
            .map_err(|source| RecordError { path: jsonl, source })?;
        Ok(records)
    }

    pub fn add_restart(&mut self, restart: Restart) {
        self.restarts.push(restart);
        self.write_restarts();
    }

    pub fn add_injected(&mut self, injected: Injected) {
        let path = self.dir.join("faults.jsonl");
        let mut line = serde_json::to_string(&injected).expect("records serialize");
        line.push('\n');
        let appended = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .and_then(|mut file| std::io::Write::write_all(&mut file, line.as_bytes()));
        if let Err(source) = appended {
            self.failed(RecordError { path, source });
        }
        self.faults.injected.push(injected);
        self.write_faults();
    }

    pub fn add_recovery(&mut self, recovery: Recovery) {
        self.faults.recoveries.push(recovery);
        self.write_faults();
    }

    /// Records a kill or stall the run ended before injecting.
    pub fn add_not_injected(&mut self, not_injected: NotInjected) {
        self.faults.not_injected.push(not_injected);
        self.write_faults();
    }

    /// Records a stall; returns its index for [`Records::update_stalled`].
    pub fn add_stalled(&mut self, stalled: Stalled) -> usize {
        self.faults.stalled.push(stalled);
        self.write_faults();
        self.faults.stalled.len() - 1
    }

    /// Changes stall `index` (its recovery) and rewrites `faults.json`.
    pub fn update_stalled(&mut self, index: usize, change: impl FnOnce(&mut Stalled)) {
        if let Some(s) = self.faults.stalled.get_mut(index) {
            change(s);
        }
        self.write_faults();
    }

    fn write_restarts(&mut self) {
        if let Err(e) = self.try_write("restarts.json", &self.restarts) {
            self.failed(e);
        }
    }

    fn write_faults(&mut self) {
        if let Err(e) = self.try_write("faults.json", &self.faults) {
            self.failed(e);
        }
    }

    /// Says a file's first failure and keeps it (a pid file's too); later failures of the same file are not
    /// repeated.
    pub fn failed(&mut self, error: RecordError) {
        if self.write_failures.iter().all(|f| f.path != error.path) {
            crate::run::say(&format!("cannot write {error}: the run goes on, this file is incomplete"));
            self.write_failures.push(error);
        }
    }

    fn try_write<T: Serialize>(&self, name: &str, value: &T) -> Result<(), RecordError> {
        let path = self.dir.join(name);
        runtime::save_checkpoint(&path, value).map_err(|e| match e {
            runtime::CheckpointError::Io { path, source } => RecordError { path, source },
            runtime::CheckpointError::Corrupt { path, .. } => {
                RecordError { path, source: std::io::Error::other("serialize") }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// The JSON the recorder and the tests read: the same keys as the shell launcher wrote.
    #[test]
    fn json_forms() {
        let kill = Injected::Kill {
            fault: 0,
            time: "t".into(),
            process: "estimator".into(),
            pid: 7,
            moment: Moment { at: "sim=2700".into(), sim_t_s: Some(2712.0) },
        };
        assert_eq!(
            serde_json::to_value(&kill).unwrap(),
            json!({"kind": "kill", "fault": 0, "time": "t", "process": "estimator", "pid": 7, "at": "sim=2700", "sim_t_s": 2712.0})
        );
        let drift = Injected::Drift {
            fault: 1,
            time: "t".into(),
            param: "gyro_drift_radps".into(),
            at_s: 3600.0,
            step: 5e-8,
            ramp_per_s: 0.0,
            until_s: None,
            spec: "gyro_drift_radps@3600:5e-8".into(),
        };
        let v = serde_json::to_value(&drift).unwrap();
        assert_eq!(
            (v["kind"].as_str(), v["param"].as_str(), v["step"].as_f64()),
            (Some("drift"), Some("gyro_drift_radps"), Some(5e-8))
        );
        let r = Recovery {
            publishing_again_after_s: Some(0.05),
            recovered: true,
            ..Recovery::failed(0, "estimator", Some(9), String::new())
        };
        let v = serde_json::to_value(Recovery { why: None, ..r }).unwrap();
        assert_eq!(
            v,
            json!({"fault": 0, "process": "estimator", "pid": 9, "recovered": true, "publishing_again_after_s": 0.05})
        );
        let back: Injected = serde_json::from_value(serde_json::to_value(&kill).unwrap()).unwrap();
        assert_eq!(back, kill);
        let stalled = Stalled {
            process: "estimator".into(),
            pid: 7,
            time: "t".into(),
            timeout_s: 1.0,
            no_heartbeat_s: 1.0,
            beats: 12,
            fault: Some(0),
            stopped_to_reported_s: Some(0.8),
            action: OnStall::Report,
            not_restarted: None,
            recovered: true,
            beating_again_after_s: Some(1.7),
            stalled_s: Some(2.7),
            beating_pid: Some(7),
            why: None,
        };
        let v = serde_json::to_value(&stalled).unwrap();
        assert_eq!(
            v,
            json!({"process": "estimator", "pid": 7, "time": "t", "timeout_s": 1.0, "no_heartbeat_s": 1.0, "beats": 12, "fault": 0,
                "stopped_to_reported_s": 0.8, "action": "report", "recovered": true, "beating_again_after_s": 1.7, "stalled_s": 2.7,
                "beating_pid": 7})
        );
        // A faults.json written before `stalled` existed still reads.
        let old: Faults = serde_json::from_value(json!({"injected": [], "recoveries": []})).unwrap();
        assert!(old.stalled.is_empty());
    }
}
