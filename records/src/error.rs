//! [`RecordError`]: everything writing, repairing or reading a record can fail with, each variant naming its
//! file (and line, for CSV).

use std::path::{Path, PathBuf};

use arrow_schema::ArrowError;

/// An error of a record file. Every message is one line that names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Reading, writing or listing a record file or directory failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A CSV file (`nav.csv`, a per-cycle CSV file of the recorder) or a JSON file is malformed.
    #[error("{path}:{line}: {message}")]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number (1 = the header).
        line: usize,
        /// What is wrong there.
        message: String,
    },
    /// A per-cycle table (`cycles.csv`, `modes.csv`, `sprt.csv`) could not be written or read, or a row is
    /// malformed.
    #[error("{path}: {source}")]
    Table {
        /// The CSV file.
        path: PathBuf,
        /// What the csv crate said (with the line, for a malformed row).
        #[source]
        source: csv::Error,
    },
    /// A JSON file (`summary.json`) is not JSON or lacks what its reader expects.
    #[error("{path}: {source}")]
    Json {
        /// The JSON file.
        path: PathBuf,
        /// What serde_json said (with line and column).
        #[source]
        source: serde_json::Error,
    },
    /// An Arrow IPC record could not be written or read (also: not an Arrow file, or not this record's schema).
    #[error("{path}: {source}")]
    Arrow {
        /// The `.arrow` file.
        path: PathBuf,
        /// What the Arrow library said, or what is wrong with the schema.
        #[source]
        source: ArrowError,
    },
}

impl RecordError {
    /// A closure turning an `io::Error` into [`RecordError::Io`] about `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> RecordError {
        let path = path.into();
        move |source| RecordError::Io { path, source }
    }

    /// A csv crate error about the table `path`.
    pub(crate) fn table(path: &Path, source: csv::Error) -> RecordError {
        RecordError::Table { path: path.to_path_buf(), source }
    }

    /// A closure turning an `ArrowError` into [`RecordError::Arrow`] about `path`.
    pub(crate) fn arrow(path: &Path) -> impl FnOnce(ArrowError) -> RecordError + '_ {
        move |source| RecordError::Arrow { path: path.to_path_buf(), source }
    }

    /// A schema mismatch in the Arrow file `path`.
    pub(crate) fn schema(path: &Path, what: String) -> RecordError {
        RecordError::Arrow { path: path.to_path_buf(), source: ArrowError::SchemaError(what) }
    }
}
