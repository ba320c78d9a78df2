//! [`RecorderError`]: everything `recorder run` can fail with, each variant naming the file,
//! the process or the value it is about.

use std::path::{Path, PathBuf};

use records::RecordError;

/// An error of the recorder. Every message is one line that names what it is about.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The scenario file cannot be read or is invalid (the scenario error names file, line and key).
    #[error(transparent)]
    Scenario(#[from] scenario::ScenarioError),
    /// Joining the bus or receiving failed (the bus error names the service and prefix).
    #[error("recorder: {0}")]
    Bus(#[from] protocol::BusError),
    /// A file of the run directory could not be written or read, or is malformed: a record file (the nav or raw
    /// record: Arrow IPC or `nav.csv`), a per-cycle CSV file, a JSON file or a checkpoint (the record error names
    /// the file, and the line for CSV and JSON).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The summary or a picture could not be written (the analysis error names the file).
    #[error(transparent)]
    Analysis(#[from] analysis::AnalysisError),
}

impl RecorderError {
    /// A closure turning an `io::Error` into a [`RecordError::Io`] about `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> RecorderError {
        let path = path.into();
        move |source| RecorderError::Record(RecordError::Io { path, source })
    }

    /// A [`RecordError::Csv`]: the CSV or JSON file `path` is malformed at `line` (1-based).
    pub fn csv(path: &Path, line: usize, message: String) -> RecorderError {
        RecorderError::Record(RecordError::Csv { path: path.to_path_buf(), line, message })
    }

    /// The checkpoint error of writing or reading `path`, as a [`RecordError::Io`] about it (an error that is not
    /// the operating system's becomes one of kind `kind`).
    pub fn checkpoint(path: &Path, kind: std::io::ErrorKind) -> impl FnOnce(runtime::CheckpointError) -> RecorderError {
        move |e| match e {
            runtime::CheckpointError::Io { path, source } => RecorderError::io(path)(source),
            other => RecorderError::io(path)(std::io::Error::new(kind, other.to_string())),
        }
    }
}
