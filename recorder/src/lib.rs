//! The recorder process of selforg: it listens to the whole pipeline (`raw`, `truth`, `estimate`, `mode`,
//! `nav`), joins the navigation solution with the truth, writes the records (the nav record as Arrow IPC or CSV),
//! measures latency, keeps the run's statistics and the pictures' data streaming, and at the end of a run hands
//! what it kept to crate `analysis`, which writes `summary.json` and the SVG pictures into the run directory. Its
//! memory does not grow with the run. A run without truth (`recorder run --no-truth`: a replayed raw record, real
//! data) subscribes no `truth`, writes the nav rows without it, and its summary has `nav_error: null` with the
//! reason in `nav_error_absent`.
//!
//! # Layout
//! - [`recorder`]: [`Recorder`], the state without IPC: `on_raw`, `on_truth`, `on_nav`, `on_estimate`, `on_mode`,
//!   `finish`; counts ([`SampleCounts`]), completeness, latency histograms, error statistics, the decimation
//!   (`records::Decimation`, saved as `records/decimation.json`); `Recorder::recorded`, what the analysis reads.
//! - [`join`]: the bounded nav/truth join by `seq`, giving a `records::NavRow` (one joined sample, its error
//!   definitions).
//! - [`stats`]: [`SeqSet`] (sequence numbers seen, as ranges: gaps, duplicates, coverage) and RMS / max of error
//!   series, both streaming.
//! - [`sink`]: the recorder's output side, the [`Sink`] trait, [`RecordSink`] (when and where the records are
//!   written: the nav record by `[record]`: all / every N-th / none, Arrow or CSV; the raw record; `cycles.csv`,
//!   `estimates.jsonl`, `modes.csv`). The per-cycle tables' rows (`records::CycleRow`, `records::ModeRow`) and
//!   the per-sample record formats themselves (the nav and raw records' Arrow files, `nav.csv`, their writers,
//!   repair and the typed reader `records::read_nav`) are crate `records`.
//! - [`summary`]: the summary at the end of a run: [`summary::build`] hands the [`Recorder`] to
//!   `analysis::summary` (which builds `summary.json`: cycles, switches, error, counts, latency, restarts,
//!   faults) and writes it.
//! - [`resume`]: the recorder's checkpoint; a restarted recorder streams its records back and continues them.
//! - [`progress`]: `DIR/progress.json`, rewritten ≤ 4 times a second off the data path.
//! - [`usage`]: `DIR/stats/recorder.json` ([`usage::RecorderStats`]), with peak RSS and CPU time from
//!   `runtime::resources::Usage`.
//! - [`run`](mod@run): the IPC loop of `recorder run` (waiting, bounded draining, when a run ends).
//! - [`error`]: the one error type, [`RecorderError`], each variant naming its file or value.
//! - `main.rs`: the command line: `recorder run`, `recorder plot` (`analysis::plot`), `recorder report`
//!   (`analysis::report`).
//!
//! # Files of the run directory
//! ```text
//! DIR/records/nav-NNN.arrow  one row per nav sample (by [record] nav), joined with truth, per start (written)
//!   or DIR/records/nav.csv   the same as CSV ([record] format = "csv")                            (written)
//! DIR/records/raw-NNN.arrow  one row per raw sample, every field ([record] raw = "all"), per start (written)
//! DIR/records/cycles.csv     one row per distinct estimate                                       (written)
//! DIR/records/estimates.jsonl  the same estimates in full, covariances included                  (written)
//! DIR/records/modes.csv      one row per mode command                                            (written)
//! DIR/records/decimation.json  the position picture's data (≈ 0.57 MB)                           (written)
//! DIR/records/decisions.jsonl, sprt.csv                                                          (read; the supervisor's)
//! DIR/latency/raw_to_nav.hdr, raw_to_nav_intended.hdr, raw_to_recorder.hdr,
//!   nav_to_recorder.hdr                                                                          (written)
//! DIR/latency/*.hdr          the other processes' hops                                           (read)
//! DIR/restarts.json, faults.json, faults.jsonl                                                   (read; the launcher's)
//! DIR/checkpoints/recorder.json  prefix, scenario, starts, finished                              (written)
//! DIR/progress.json          progress while running (below)                                      (written)
//! DIR/stats/recorder.json    rows written, cpu_ns_per_sample, …, max_rss_kib, cpu_user_s, … at exit (written)
//! DIR/summary.json, position_error.svg, sprt.svg                                                 (written at the end)
//! ```
//!
//! # `DIR/progress.json`
//! One JSON object, replaced atomically at most every 250 ms while data flows and once more at the end
//! ([`progress::Progress`]): `wall_s` (since this recorder start), `samples` (distinct nav samples recorded,
//! restored ones included), `samples_expected`, `samples_per_s` (since the previous write), `sim_t_s` (newest
//! nav sample, null before the first), `duration_s`, `cycles` (newest estimate's cycle + 1), `cycles_expected`,
//! `mode` (`full`/`reduced` of the newest estimate, null before the first), `lost` (raw samples never received
//! so far), `eta_s` (wall seconds left at the current rate, null while unknown), `finished` (true once the
//! summary is written).
//!
//! # Units
//! SI throughout, as in the column and key names: `_s` simulated seconds, `_m` metres, `_mps` m/s, `_rad`
//! radians, `_us` microseconds, `_ns` `CLOCK_MONOTONIC` nanoseconds; `wall_s` is wall-clock seconds.

pub mod error;
pub mod join;
pub mod progress;
pub mod recorder;
pub mod resume;
pub mod run;
pub mod sink;
pub mod stats;
pub mod summary;
pub mod usage;

pub use error::RecorderError;
pub use join::Join;
pub use recorder::{Expected, Recorder, SampleCounts};
pub use records::Decimation;
pub use run::{RunOptions, RunReport, run};
pub use sink::{NullSink, RecordSink, Sink};
pub use stats::SeqSet;
pub use summary::{EndReason, Summary};
