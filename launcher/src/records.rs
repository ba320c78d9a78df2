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

use serde::{Deserialize, Serialize};

/// One restart of a process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Restart {
    /// When the process was started again (UTC).
    pub time: String,
    pub process: String,
    /// How the previous instance ended: its exit code, or 128 + the signal that killed it.
    pub exit_code: i32,
    /// 1 for the first restart of this process in the run.
    pub restart: u32,
    /// The delay the restart policy chose [s] (0 for the first failure after a stable run).
    pub delay_s: f64,
    /// The new instance's pid.
    pub pid: u32,
    /// Why the previous instance ended, when the launcher ended it (`stalled: no heartbeat for 2.00 s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cause: Option<String>,
}

/// Where in the run a kill or stall was injected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Moment {
    /// The option's WHEN, as given (`2.5`, `sim=2700`, `cycle-end=4`).
    pub at: String,
    /// sensor-sim's progress when the signal was sent [s] (its checkpoint, up to 100 ms behind), if known.
    pub sim_t_s: Option<f64>,
}

/// An injected fault (`faults.jsonl`, `faults.json` → `injected`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Injected {
    /// `--fault`: a `[[fault]]` of the run's scenario.
    Drift {
        fault: usize,
        time: String,
        param: String,
        at_s: f64,
        step: f64,
        ramp_per_s: f64,
        until_s: Option<f64>,
        spec: String,
    },
    /// `--meter-fault`: a `[[meter_fault]]` of the run's scenario.
    Meter {
        fault: usize,
        time: String,
        meter: String,
        meter_fault: String,
        at_s: f64,
        factor: Option<f64>,
        until_s: Option<f64>,
        /// `rate=`: the fraction of readings an `outliers` fault hits.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rate: Option<f64>,
        spec: String,
    },
    /// `--kill`: SIGKILL.
    Kill {
        fault: usize,
        time: String,
        process: String,
        pid: u32,
        #[serde(flatten)]
        moment: Moment,
    },
    /// `--stall`: SIGSTOP, then SIGCONT after `duration_s`.
    Stall {
        fault: usize,
        time: String,
        process: String,
        pid: u32,
        #[serde(flatten)]
        moment: Moment,
        duration_s: f64,
    },
}

/// What followed a kill or a stall (`faults.json` → `recoveries`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    pub fault: usize,
    pub process: String,
    /// The new instance (kill) or the stalled one (stall).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pid: Option<u32>,
    pub recovered: bool,
    /// SIGKILL → the new instance started [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub respawned_after_s: Option<f64>,
    /// The new instance's first publication (UTC).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub publishing_again_at: Option<String>,
    /// SIGKILL → the new instance's first publication [s] (its status file's stamp).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub publishing_again_after_s: Option<f64>,
    /// SIGSTOP → SIGCONT [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resumed_after_s: Option<f64>,
    /// Why it did not recover.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

impl Recovery {
    pub fn failed(fault: usize, process: &str, pid: Option<u32>, why: String) -> Recovery {
        Recovery {
            fault,
            process: process.to_string(),
            pid,
            recovered: false,
            respawned_after_s: None,
            publishing_again_at: None,
            publishing_again_after_s: None,
            resumed_after_s: None,
            why: Some(why),
        }
    }
}

/// A stall the heartbeat showed (`faults.json` → `stalled`): reported, acted on, and how it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stalled {
    pub process: String,
    /// The stalled instance.
    pub pid: u32,
    /// When it was reported (UTC).
    pub time: String,
    /// Its heartbeat timeout [s].
    pub timeout_s: f64,
    /// Its last beat → the report [s] (≥ `timeout_s`; from its start when it never beat, `beats` = 0, after the
    /// start-up grace).
    pub no_heartbeat_s: f64,
    /// Beats of the instance before it stalled.
    pub beats: u64,
    /// The `--stall` in force when it was reported, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<usize>,
    /// That fault's SIGSTOP → the report [s]: at most `timeout_s` + the launcher's wake-up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_to_reported_s: Option<f64>,
    /// What the launcher did: `restart` (SIGKILL at the report; the restart policy respawns it) or `report`.
    pub action: crate::policy::OnStall,
    /// Why only reported although `on_stall = "restart"` (the restart policy would not respawn it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub not_restarted: Option<String>,
    /// It beats again: the same instance (after `report`) or the respawned one (after `restart`).
    pub recovered: bool,
    /// The report → the next beat [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_again_after_s: Option<f64>,
    /// The last beat before the stall → the next beat [s] (how long the loop did not turn; `report` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stalled_s: Option<f64>,
    /// The instance that beats again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beating_pid: Option<u32>,
    /// Why it did not recover.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
}

/// `faults.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Faults {
    pub injected: Vec<Injected>,
    pub recoveries: Vec<Recovery>,
    #[serde(default)]
    pub stalled: Vec<Stalled>,
}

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
            action: crate::policy::OnStall::Report,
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
