//! What the launcher records in the run directory, as serde types: restarts, injected faults, recoveries and
//! stalls — one type each, written by the launcher, read back into `summary.json` by the analysis.
//!
//! ```text
//! DIR/restarts.json   [Restart, …]                                  rewritten at each restart
//! DIR/faults.jsonl    one Injected per line, in the order they happened
//! DIR/faults.json     {"injected": [Injected, …], "recoveries": [Recovery, …], "stalled": [Stalled, …], "not_injected": [NotInjected, …]}
//!                     rewritten at each change
//! ```
//!
//! Times are UTC stamps for people; durations are measured on CLOCK_MONOTONIC.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::RecordError;

/// `DIR/restarts.json`.
pub const RESTARTS_JSON: &str = "restarts.json";
/// `DIR/faults.json`.
pub const FAULTS_JSON: &str = "faults.json";
/// `DIR/faults.jsonl`.
pub const FAULTS_JSONL: &str = "faults.jsonl";

/// Reads `restarts.json`.
pub fn read_restarts(path: &Path) -> Result<Vec<Restart>, RecordError> {
    read_json(path)
}

/// Reads `faults.json`.
pub fn read_faults(path: &Path) -> Result<Faults, RecordError> {
    read_json(path)
}

/// Reads `faults.jsonl`: one [`Injected`] a line (blank lines skipped); a bad line is an error naming it.
pub fn read_injected(path: &Path) -> Result<Vec<Injected>, RecordError> {
    crate::estimate::read_json_lines(path, "an injected fault")
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, RecordError> {
    let text = std::fs::read_to_string(path).map_err(RecordError::io(path))?;
    serde_json::from_str(&text).map_err(|source| RecordError::Json { path: path.to_path_buf(), source })
}

/// What the launcher does with a stalled process (the pipeline file's `on_stall`, `faults.json` → `stalled`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnStall {
    /// SIGKILL; the restart policy respawns it.
    #[default]
    Restart,
    /// Report it (log, `faults.json` → `stalled`) and its recovery; leave it be.
    Report,
}

impl std::fmt::Display for OnStall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OnStall::Restart => "restart",
            OnStall::Report => "report",
        })
    }
}

impl std::str::FromStr for OnStall {
    type Err = String;

    fn from_str(text: &str) -> Result<OnStall, String> {
        match text {
            "restart" => Ok(OnStall::Restart),
            "report" => Ok(OnStall::Report),
            other => Err(format!("'{other}' is not restart or report")),
        }
    }
}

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
    pub action: OnStall,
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
    /// Kills and stalls asked for that the run ended before injecting (known at the launcher's end, after
    /// the recorder wrote `summary.json`: in `faults.json` only; absent when there is none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub not_injected: Vec<NotInjected>,
}

/// A `--kill` or `--stall` the run ended before injecting (`faults.json` → `not_injected`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NotInjected {
    /// Its number among the run's faults.
    pub fault: usize,
    /// `kill` or `stall`.
    pub kind: String,
    pub process: String,
    /// Its WHEN as given (`sim=T`, `cycle-end=N`, seconds).
    pub at: String,
    /// Why: its time never came, or its process was between two instances until the end.
    pub why: String,
}
