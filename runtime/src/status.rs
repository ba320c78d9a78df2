//! What a process tells its launcher about itself: its exit code and its status file.
//!
//! # Exit codes
//! One meaning per code, the same in every process ([`Exit`]): 0 the process ended normally (its work done or
//! a stop requested), 1 a runtime failure (worth a restart), 2 a usage or configuration error (a bad option,
//! scenario or setting: a restart would fail the same way, so the launcher never respawns it). A process
//! killed by a signal has no code; launchers report it as 128 + the signal number, as shells do.
//!
//! Which errors are configuration errors is one rule, [`Exit::for_error`]: an error whose chain holds a
//! [`ConfigError`] (a bad option or setting the process found itself), a `scenario::ScenarioError` (a bad
//! scenario file) or a `protocol::BusError::PublisherExists` (a second instance of the process on the prefix).
//!
//! # The status file
//! `DIR/status/NAME.json`, written atomically (temporary file, then rename) once per process instance, at its
//! first publication since it started:
//!
//! ```json
//! {"process": "estimator", "pid": 4242, "started_mono_ns": 81234000000, "started_utc": "YYYY-MM-DDT06:01:02.345Z",
//!  "first_published_mono_ns": 81262000000, "first_published_utc": "YYYY-MM-DDT06:01:02.373Z"}
//! ```
//!
//! The stamps are CLOCK_MONOTONIC, which is one clock for every process of the machine, so a launcher can time
//! a recovery (SIGKILL → the respawned instance publishing again) as `first_published_mono_ns` − the kill's
//! stamp. A status whose `pid` is not the instance the launcher started is an earlier instance's: the file is
//! replaced by each new instance at its first publication. What "first publication" means per process is
//! in its module docs (the sensor's first raw sample, the estimator's and supervisor's republished last
//! output, the compensator's first nav sample, the recorder's first sample recorded).
//!
//! [`init`] is called by `main` (it fixes the start stamp and where the file goes); [`first_publication`] at
//! the first publication, which a process loop reports through [`Publishing`]. Writing the status never fails the data path: a status that cannot be written is
//! logged and the process goes on (its launcher then reports it as not publishing).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

/// The exit code of a process, by meaning (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// 0: done, or stopped on request.
    Ok,
    /// 1: a runtime failure; a restart may help.
    Failure,
    /// 2: a usage or configuration error; a restart would fail again.
    Config,
}

impl Exit {
    pub const OK_CODE: i32 = 0;
    pub const FAILURE_CODE: i32 = 1;
    pub const CONFIG_CODE: i32 = 2;

    pub fn code(self) -> u8 {
        match self {
            Exit::Ok => Self::OK_CODE as u8,
            Exit::Failure => Self::FAILURE_CODE as u8,
            Exit::Config => Self::CONFIG_CODE as u8,
        }
    }

    /// The meaning of an exit code (any code other than 0 and 2 counts as a failure).
    pub fn of_code(code: i32) -> Exit {
        match code {
            Self::OK_CODE => Exit::Ok,
            Self::CONFIG_CODE => Exit::Config,
            _ => Exit::Failure,
        }
    }
}

impl Exit {
    /// The exit code of a process that failed with `error` (see the module docs): [`Exit::Config`] when any
    /// error of its chain is a configuration error, else [`Exit::Failure`].
    pub fn for_error(error: &anyhow::Error) -> Exit {
        let config = error.chain().any(|e| {
            e.is::<ConfigError>()
                || e.is::<scenario::ScenarioError>()
                || matches!(e.downcast_ref::<protocol::BusError>(), Some(protocol::BusError::PublisherExists { .. }))
        });
        if config { Exit::Config } else { Exit::Failure }
    }
}

/// A configuration error a process finds itself (exit code 2, never respawned): a command-line value clap
/// cannot check, or a setting a library refused. A bad scenario file (`scenario::ScenarioError`) needs no
/// wrapping.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A bad option, said as `--flag value: what is wrong`.
    #[error("{0}")]
    Option(String),
    /// A library's error that is a configuration error here (a bad `[sprt]` table, a bad link name); its
    /// text and source are the library's.
    #[error(transparent)]
    Invalid(Box<dyn std::error::Error + Send + Sync + 'static>),
}

impl ConfigError {
    /// `error` as a configuration error ([`ConfigError::Invalid`]), for `map_err`.
    pub fn invalid(error: impl std::error::Error + Send + Sync + 'static) -> ConfigError {
        ConfigError::Invalid(Box::new(error))
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(exit: Exit) -> Self {
        std::process::ExitCode::from(exit.code())
    }
}

/// The content of `DIR/status/NAME.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessStatus {
    pub process: String,
    pub pid: u32,
    /// CLOCK_MONOTONIC at [`init`] [ns].
    pub started_mono_ns: u64,
    pub started_utc: String,
    /// CLOCK_MONOTONIC just after the first publication [ns].
    pub first_published_mono_ns: u64,
    pub first_published_utc: String,
}

/// Where a run directory keeps the status of `process`.
pub fn status_path(run_dir: &Path, process: &str) -> PathBuf {
    run_dir.join("status").join(format!("{process}.json"))
}

/// Reads `DIR/status/NAME.json`: `None` when absent or unreadable (a launcher polls it while the process
/// starts; the file is replaced atomically, so a reader never sees a torn one).
pub fn read_status(run_dir: &Path, process: &str) -> Option<ProcessStatus> {
    let bytes = std::fs::read(status_path(run_dir, process)).ok()?;
    serde_json::from_slice(&bytes).ok()
}

struct Identity {
    process: String,
    path: PathBuf,
    started_mono_ns: u64,
    started_utc: String,
}

static IDENTITY: OnceLock<Identity> = OnceLock::new();
static WRITTEN: AtomicBool = AtomicBool::new(false);

/// Fixes this process's name, start stamp and status file (`run_dir/status/process.json`). Call once, first
/// thing in `main`; later calls are ignored.
pub fn init(run_dir: &Path, process: &str) {
    let _ = IDENTITY.set(Identity {
        process: process.to_string(),
        path: status_path(run_dir, process),
        started_mono_ns: monotonic_ns(),
        started_utc: crate::log::utc_now(),
    });
}

/// Writes the status file at this instance's first publication; later calls (and calls without [`init`]) do
/// nothing. A failure to write is logged, never returned (see the module docs).
pub fn first_publication() {
    let Some(id) = IDENTITY.get() else { return };
    if WRITTEN.swap(true, Ordering::Relaxed) {
        return;
    }
    let status = ProcessStatus {
        process: id.process.clone(),
        pid: std::process::id(),
        started_mono_ns: id.started_mono_ns,
        started_utc: id.started_utc.clone(),
        first_published_mono_ns: monotonic_ns(),
        first_published_utc: crate::log::utc_now(),
    };
    let written = id
        .path
        .parent()
        .map_or(Ok(()), std::fs::create_dir_all)
        .map_err(|source| crate::CheckpointError::Io { path: id.path.clone(), source });
    if let Err(e) = written.and_then(|()| crate::save_checkpoint(&id.path, &status)) {
        crate::log::line(&id.process, &format!("warning: cannot write the status file: {e}"));
    }
}

/// Whether this instance has published yet. At its first publication it logs
/// `first sample published since start (pid N)` (launchers and tests time recoveries with that line) and
/// writes the status file ([`first_publication`]); later publications cost one branch.
#[derive(Debug)]
pub struct Publishing {
    process: &'static str,
    published: bool,
}

impl Publishing {
    /// Nothing published yet by `process` since this instance started.
    pub fn new(process: &'static str) -> Publishing {
        Publishing { process, published: false }
    }

    /// Call after each publication: the first one is logged and written to the status file.
    #[inline]
    pub fn published(&mut self) {
        if !self.published {
            self.first();
        }
    }

    #[cold]
    fn first(&mut self) {
        self.published = true;
        crate::log!(self.process, "first sample published since start (pid {})", std::process::id());
        first_publication();
    }

    /// The process it speaks for.
    pub fn process(&self) -> &'static str {
        self.process
    }

    /// Whether anything has been published since this instance started.
    pub fn has_published(&self) -> bool {
        self.published
    }
}

/// CLOCK_MONOTONIC [ns] (the clock of the samples' stamps too): protocol's, the one reader of the clock.
pub use protocol::monotonic_ns;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes_round_trip() {
        for exit in [Exit::Ok, Exit::Failure, Exit::Config] {
            assert_eq!(Exit::of_code(i32::from(exit.code())), exit);
        }
        assert_eq!(Exit::of_code(137), Exit::Failure);
    }

    #[test]
    fn configuration_errors_exit_2_wherever_they_are_in_the_chain() {
        let option = anyhow::Error::new(ConfigError::Option("--speed -1: must be finite and >= 0".into()));
        assert_eq!(Exit::for_error(&option), Exit::Config);
        assert_eq!(Exit::for_error(&option.context("starting")), Exit::Config);
        let invalid = anyhow::Error::new(ConfigError::invalid(std::fmt::Error));
        assert_eq!(Exit::for_error(&invalid), Exit::Config);
        let scenario = scenario::Scenario::from_file(std::path::Path::new("/nonexistent/scenario.toml"))
            .expect_err("no such file");
        assert_eq!(Exit::for_error(&anyhow::Error::new(scenario)), Exit::Config);
        let second = protocol::BusError::PublisherExists {
            service: "selforg/raw".into(),
            process: "sensor-sim".into(),
            prefix: "p".into(),
        };
        assert_eq!(Exit::for_error(&anyhow::Error::new(second)), Exit::Config);
        let io = std::io::Error::other("disk full");
        assert_eq!(Exit::for_error(&anyhow::Error::new(io).context("saving")), Exit::Failure);
    }

    #[test]
    fn status_written_once_and_read_back() {
        let dir = std::env::temp_dir().join(format!("selforg-status-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(read_status(&dir, "probe"), None);
        init(&dir, "probe");
        first_publication();
        let status = read_status(&dir, "probe").expect("status written");
        assert_eq!((status.process.as_str(), status.pid), ("probe", std::process::id()));
        assert!(status.first_published_mono_ns >= status.started_mono_ns);
        std::fs::remove_file(status_path(&dir, "probe")).unwrap();
        first_publication();
        assert_eq!(read_status(&dir, "probe"), None, "written once per instance");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn publishing_remembers_the_first_publication() {
        let mut publishing = Publishing::new("probe");
        assert!(!publishing.has_published());
        publishing.published();
        assert!(publishing.has_published());
        publishing.published();
        assert!(publishing.has_published());
    }
}
