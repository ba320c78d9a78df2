//! The recorder process of selforg: it listens to the whole pipeline (`raw`, `truth`, `estimate`, `mode`,
//! `nav`), writes CSV records, measures latency, joins the navigation solution with the truth, and at the end of
//! a run writes `summary.json` and two SVG pictures into the run directory.
//!
//! # Layout
//! - [`recorder`]: [`Recorder`], the state without IPC: `on_raw`, `on_truth`, `on_nav`, `on_estimate`, `on_mode`,
//!   `finish`; counts ([`SampleCounts`]), completeness, latency histograms, error statistics.
//! - [`join`]: the bounded nav/truth join by `seq` and [`NavRow`] (one joined sample, its error definitions).
//! - [`stats`]: [`SeqSet`] (sequence numbers seen: gaps, duplicates, coverage) and RMS / max of error series.
//! - [`records`]: the CSV files `nav.csv`, `cycles.csv`, `modes.csv` (columns, line formatting), the [`Sink`]
//!   trait and [`CsvSink`].
//! - [`summary`]: `summary.json` ([`Summary`]): cycles, mode switches and their reasons (from the supervisor's
//!   `decisions.jsonl` or the commands), error, counts, latency of every hop, restarts and faults.
//! - [`plot`]: `position_error.svg` and `sprt.svg` from the CSV records (plotters, SVG backend only).
//! - [`table`]: a small CSV reader for `recorder plot`.
//! - [`report`]: `recorder report`, `summary.json` as a short text (launch.sh prints it).
//! - [`resume`]: the recorder's checkpoint; a restarted recorder reads its records back and appends to them.
//! - [`run`](mod@run): the IPC loop of `recorder run` (waiting, draining, when a run ends).
//! - [`error`]: the one error type, [`RecorderError`], each variant naming its file or value.
//! - `main.rs`: the command line: `recorder run`, `recorder plot`, `recorder report`.
//!
//! # Files of the run directory
//! ```text
//! DIR/records/nav.csv        one row per nav sample, joined with truth       (written)
//! DIR/records/cycles.csv     one row per distinct estimate                   (written)
//! DIR/records/modes.csv      one row per mode command                        (written)
//! DIR/records/decisions.jsonl, sprt.csv                                      (read; the supervisor's)
//! DIR/latency/raw_to_nav.hdr, raw_to_nav_intended.hdr, raw_to_recorder.hdr,
//!   nav_to_recorder.hdr                                                      (written)
//! DIR/latency/*.hdr          the other processes' hops                       (read)
//! DIR/restarts.json, faults.json, faults.jsonl                               (read; the launcher's)
//! DIR/checkpoints/recorder.json  prefix, scenario, starts, finished          (written)
//! DIR/summary.json, position_error.svg, sprt.svg                             (written at the end)
//! ```
//!
//! # Units
//! SI throughout, as in the column and key names: `_s` simulated seconds, `_m` metres, `_mps` m/s, `_rad`
//! radians, `_us` microseconds, `_ns` `CLOCK_MONOTONIC` nanoseconds; `wall_s` is wall-clock seconds.

pub mod arrow_nav;
pub mod decimate;
pub mod error;
pub mod join;
pub mod nav_reader;
pub mod plot;
pub mod progress;
pub mod recorder;
pub mod records;
pub mod report;
pub mod resume;
pub mod run;
pub mod stats;
pub mod summary;
pub mod table;
pub mod usage;

pub use error::RecorderError;
pub use join::{Join, NavRow};
pub use recorder::{Expected, Recorder, SampleCounts};
pub use decimate::Decimation;
pub use nav_reader::{nav_rows, read_nav};
pub use records::{NullSink, RecordSink, Sink};
pub use run::{RunOptions, RunReport, run};
pub use stats::SeqSet;
pub use summary::{EndReason, Summary};
