//! [`RecorderError`]: everything `recorder run` and `recorder plot` can fail with, each variant naming the file,
//! the process or the value it is about.

use std::path::PathBuf;

/// An error of the recorder. Every message is one line that names what it is about.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The scenario file cannot be read or is invalid (the scenario error names file, line and key).
    #[error(transparent)]
    Scenario(#[from] scenario::ScenarioError),
    /// Joining the bus or receiving failed (the bus error names the service and prefix).
    #[error("recorder: {0}")]
    Bus(#[from] protocol::BusError),
    /// Reading or writing a file of the run directory failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A CSV file of the run directory is malformed (`recorder plot` reads them back).
    #[error("{path}:{line}: {message}")]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (1 = the header).
        line: usize,
        /// What is wrong there.
        message: String,
    },
    /// An Arrow IPC record could not be written or read.
    #[error("{path}: {source}")]
    Arrow {
        /// The `.arrow` file.
        path: PathBuf,
        /// What the Arrow library said.
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// A plot could not be drawn.
    #[error("{path}: cannot draw the plot: {message}")]
    Plot {
        /// The SVG file being written.
        path: PathBuf,
        /// The drawing error.
        message: String,
    },
}

impl RecorderError {
    /// A closure turning an `io::Error` into [`RecorderError::Io`] about `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> RecorderError {
        let path = path.into();
        move |source| RecorderError::Io { path, source }
    }
}
