//! The record formats of selforg, with no IPC and no process logic: what the recorder writes into
//! `DIR/records/`, what `sensor-sim replay` reads back, the supervisor's decision log, the loop section of `summary.json`, and the one typed reader
//! the recorder's restart, the tests and the benchmarks read the nav record with. When and where to write (the run directory's layout, the
//! `[record]` selection, the restart) is the recorder's (crate `recorder`).
//!
//! # Layout
//! - [`nav_row`]: [`NavRow`], one row of the nav record (a nav sample, its truth if any, its raw → nav latency)
//!   and the error definitions of its columns.
//! - [`nav_csv`]: `nav.csv`: [`NAV_CSV`](nav_csv::NAV_CSV), the nav record's columns
//!   ([`NAV_COLUMNS`](nav_csv::NAV_COLUMNS), shared with the Arrow file), header and line format.
//! - [`arrow_file`]: what both Arrow records share: the generic batched writer [`ArrowWriter`](arrow_file::ArrowWriter),
//!   reader of complete and torn files, repair, over a record's [`ArrowRecord`](arrow_file::ArrowRecord) (its
//!   columns, how a row goes into a batch and comes out of one).
//! - [`arrow_nav`]: the nav record as Arrow IPC files (`nav-NNN.arrow`, one per recorder start): its schema and
//!   columns.
//! - [`arrow_raw`]: the raw record (`raw-NNN.arrow`, `[record] raw = "all"`): every field of each raw sample,
//!   what `sensor-sim replay` publishes again: its schema and columns, and
//!   [`return_batch_memory_to_the_system`](arrow_raw::return_batch_memory_to_the_system) for a process that
//!   streams a long record.
//! - [`nav_reader`]: the one typed reader of the nav record, whichever its format ([`read_nav`], [`nav_rows`]).
//! - [`decimation`]: `decimation.json`, the position picture's data ([`Decimation`]: per column of the time
//!   axis the extremes of each series; built by the recorder while recording, drawn by the analysis).
//! - [`decision`]: `decisions.jsonl`, the supervisor's [`DecisionRecord`] per cycle, one [`DecisionLine`] each
//!   (written by the supervisor, read by the analysis for the summary, [`read_decisions`]).
//! - [`loop_warnings`]: `loop_warnings` and `prior_resets` of `summary.json` ([`LoopWarnings`], [`PriorResets`]):
//!   whether the estimation loop closed (written by the recorder, read by the launcher).
//! - [`estimate`]: `estimates.jsonl`, every estimate as an [`EstimateRecord`] (solve status, covariances, the
//!   compensation and its covariance; written by the recorder, read by tests and benchmarks,
//!   [`read_estimates`]).
//! - [`summary`]: `summary.json`, the whole run in one [`Summary`] (written by the recorder, read by `recorder
//!   report`, `bridge merge`, the benchmarks and the tests through [`read_summary`]); `stats/bridge.json`'s
//!   [`BridgeStats`](summary::BridgeStats), which a merged summary embeds.
//! - [`progress`]: `progress.json`, how far the run is as recorded ([`Progress`](progress::Progress); written by
//!   the recorder, read by the launcher's progress line through [`read_progress`](progress::read_progress)).
//! - [`table`]: what the per-cycle tables share: [`TableRow`] (a row type, its file and header),
//!   [`TableWriter`] (create, append after a restart), [`read_table`], the float columns' formats (through the
//!   `csv` crate).
//! - [`cycles`]: `cycles.csv`, one [`CycleRow`] per distinct estimate (written by the recorder, read by its
//!   restart and the analysis, [`read_cycles`]).
//! - [`modes`]: `modes.csv`, one [`ModeRow`] per mode command (written by the recorder, read by its restart,
//!   [`read_modes`]).
//! - [`sprt`]: `sprt.csv`, the supervisor's sequential tests, one [`SprtRow`] per cycle and monitored parameter
//!   (written by the supervisor, read by the analysis for `sprt.svg`, [`read_sprt`]).
//! - [`launcher`]: `restarts.json`, `faults.json`, `faults.jsonl` ([`Restart`](launcher::Restart),
//!   [`Faults`](launcher::Faults), [`Injected`](launcher::Injected); written by the launcher, read into the summary).
//! - [`hop`]: the latency hops ([`Hop`]): their file stems and what crosses each, hence their expected counts.
//! - [`keyed`]: [`Keyed`], a JSON object whose key order is part of the format.
//! - [`error`]: the one error type, [`RecordError`], each variant naming its file (and line, for CSV).
//!
//! The unit tests here and in the crates using records share their rows with known errors through crate
//! `records-fixtures` (`records/fixtures/`, a dev-dependency only).
//!
//! The rows are the payload types of crate `protocol` (`RawSample`, `NavSample`, `TruthSample`, `Estimate`);
//! nothing of its bus is used here.
//!
//! # Units
//! SI throughout, as in the column names: `_s` simulated seconds, `_m` metres, `_mps` m/s, `_rad` radians,
//! `_us` microseconds, `_ns` `CLOCK_MONOTONIC` nanoseconds.

pub mod arrow_file;
pub mod arrow_nav;
pub mod arrow_raw;
pub mod cycles;
pub mod decimation;
pub mod decision;
pub mod error;
pub mod estimate;
pub mod hop;
pub mod keyed;
pub mod launcher;
pub mod loop_warnings;
pub mod modes;
pub mod nav_csv;
pub mod nav_reader;
pub mod nav_row;
pub mod progress;
pub mod sprt;
pub mod summary;
pub mod table;

pub use arrow_file::FileRead;
pub use cycles::{CYCLES_CSV, CycleRow, read_cycles};
pub use decimation::{DECIMATION_JSON, Decimation};
pub use decision::{DECISIONS_JSONL, Decision, DecisionLine, DecisionRecord, read_decisions};
pub use error::RecordError;
pub use estimate::{ESTIMATES_JSONL, EstimateRecord, read_estimates};
pub use hop::{Crossing, Hop};
pub use keyed::Keyed;
pub use loop_warnings::{LoopWarning, LoopWarnings, Occurrence, PriorResets, read_loop_warnings};
pub use modes::{MODES_CSV, ModeRow, read_modes};
pub use nav_reader::{NavRead, nav_rows, read_nav};
pub use nav_row::NavRow;
pub use sprt::{SPRT_CSV, SprtRow, read_sprt};
pub use summary::{SUMMARY_JSON, Summary, read_summary, read_summary_file};
pub use table::{TableRow, TableWriter, read_table};
