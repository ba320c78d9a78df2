//! The analysis of a selforg run: what is computed and drawn from what the recorder kept and the files of the
//! run directory, apart from the recording itself (crate `recorder`: the live loop, the sinks, the decimation,
//! the restart). A library: the recorder calls it at the end of a run, `recorder plot` / `recorder report` and
//! `bridge merge` call it afterwards. It reads the run directory only through crate `records`' typed readers
//! (`cycles.csv`, `sprt.csv`, `decisions.jsonl`, `decimation.json`, `summary.json`, `stats/bridge.json`) and
//! `runtime`'s latency histograms.
//!
//! # Layout
//! - [`summary`]: builds `summary.json` ([`summary::build`] from [`summary::Recorded`], what the recorder
//!   kept, and the other processes' files): cycles, mode switches and their reasons (from the supervisor's
//!   `decisions.jsonl` or the commands), error, counts, latency of every hop with its expected count
//!   (`records::Hop`), restarts and faults; [`summary::write`].
//! - [`loop_check`]: whether the estimation loop closed (`summary.loop_warnings`, `summary.prior_resets`): cycles
//!   without a solution, refused mode commands, cycles without the supervisor's answer.
//! - [`meters`]: the meters' part of the summary (per cycle, events, gated samples) and `meters.svg`.
//! - [`plot`]: `position_error.svg` (from the decimation) and `sprt.svg` (from `sprt.csv`'s rows), plotters' SVG
//!   backend only.
//! - [`report`]: `recorder report`, `summary.json` as a short text (the launcher prints it).
//! - [`merge`]: `bridge merge`, one summary for a run split over hosts.
//! - [`error`]: [`AnalysisError`], each variant naming its file.

pub mod error;
pub mod loop_check;
pub mod merge;
pub mod meters;
pub mod plot;
pub mod report;
pub mod summary;

pub use error::AnalysisError;
pub use summary::{Recorded, SummaryContext};
