//! The recorder's own resource use, from `getrusage(RUSAGE_SELF)` ([`Usage`], crate `runtime`'s): peak memory and
//! CPU time, written into `DIR/stats/recorder.json` at exit ([`RecorderStats`]).

use serde::Serialize;

/// Peak resident memory and CPU time of this process so far (the one `getrusage` reader, in crate `runtime`).
pub use runtime::resources::Usage;

/// `DIR/stats/recorder.json`, written when the recorder ends; its last keys are every process's
/// [`ProcessFigures`](runtime::ProcessFigures) (peak memory, CPU time, `tick_found_data`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecorderStats {
    /// CPU time (user + kernel) per nav sample received by this start \[ns\] (`null` without samples).
    pub cpu_ns_per_sample: Option<f64>,
    /// Nav samples received by this start (duplicates included).
    pub nav_received: u64,
    /// Rows this start wrote to the nav record.
    pub nav_rows_written: u64,
    /// The nav record file of this start (`null` with `[record] nav = "none"`).
    pub nav_record: Option<String>,
    /// Rows this start wrote to the raw record (0 without `[record] raw = "all"`).
    pub raw_rows_written: u64,
    /// The raw record file of this start (`null` without `[record] raw = "all"`).
    pub raw_record: Option<String>,
    /// Ranges held by the raw and nav sequence sets at the end (1 each for a run without gaps).
    pub seq_ranges_raw: usize,
    /// See `seq_ranges_raw`.
    pub seq_ranges_nav: usize,
    #[serde(flatten)]
    pub figures: runtime::ProcessFigures,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_is_measured() {
        let u = Usage::now();
        assert!(u.max_rss_kib > 100, "{u:?}");
        assert!(u.cpu_s() >= 0.0);
    }
}
