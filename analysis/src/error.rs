//! [`AnalysisError`]: what reading a run and drawing its pictures can fail with, each variant naming its file.

use std::path::PathBuf;

use records::RecordError;

/// An error of the analysis. Every message is one line that names the file it is about.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// A file of the run directory could not be read or written, or is malformed (the record error names the
    /// file, and the line for CSV and JSON).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A picture could not be drawn.
    #[error("{path}: cannot draw the plot")]
    Plot {
        /// The SVG file being written (or the file it is drawn from).
        path: PathBuf,
        /// The drawing error (plotters' drawing-area error with the SVG backend's I/O error inside).
        #[source]
        source: crate::plot::DrawError,
    },
}
