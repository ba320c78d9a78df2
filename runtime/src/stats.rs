//! The figures every process's stats file `DIR/stats/NAME.json` ends with, whatever else the process counts.

use serde::{Deserialize, Serialize};

/// The process's own figures, the last keys of each stats file (a stats struct holds them as a
/// `#[serde(flatten)]` field, so the file keeps its flat layout).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProcessFigures {
    /// Interval ticks that found a sample waiting without a wake-up (`protocol::Bus::tick_found_data`; 0 in a
    /// process that waits in no `protocol::Waiter`).
    pub tick_found_data: u64,
    /// Peak resident memory so far [KiB] ([`crate::resources::max_rss_kib`]).
    pub max_rss_kib: u64,
}

impl ProcessFigures {
    /// The figures of now, with the bus's `tick_found_data`.
    pub fn now(tick_found_data: u64) -> ProcessFigures {
        ProcessFigures { tick_found_data, max_rss_kib: crate::resources::max_rss_kib() }
    }
}

/// A process's stats struct: whatever it counts, with the [`ProcessFigures`] as its last keys. Implementing
/// [`figures_mut`](Self::figures_mut) gives it [`save`](Self::save), the one way every process writes
/// `DIR/stats/NAME.json`.
pub trait StatsFile: Serialize + Sized {
    /// The flattened figures field.
    fn figures_mut(&mut self) -> &mut ProcessFigures;

    /// Writes `DIR/stats/PROCESS.json` of `run_dir` (atomically: a reader never sees half a file) with the
    /// figures of now and the bus's `tick_found_data`.
    fn save(
        &mut self,
        run_dir: &crate::RunDir,
        process: &str,
        tick_found_data: u64,
    ) -> Result<(), crate::CheckpointError> {
        *self.figures_mut() = ProcessFigures::now(tick_found_data);
        crate::save_checkpoint(&run_dir.stats(process), self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flattened into a stats struct, the figures are its last keys, as they always were.
    #[test]
    fn flattened_into_a_stats_file() {
        #[derive(Serialize, Deserialize)]
        struct Stats {
            received: u64,
            #[serde(flatten)]
            figures: ProcessFigures,
        }
        let figures = ProcessFigures::now(3);
        assert!(figures.max_rss_kib > 0);
        let text = serde_json::to_string(&Stats { received: 1, figures: ProcessFigures { max_rss_kib: 7, ..figures } });
        assert_eq!(text.unwrap(), r#"{"received":1,"tick_found_data":3,"max_rss_kib":7}"#);
        let back: Stats = serde_json::from_str(r#"{"received":2,"max_rss_kib":9}"#).unwrap();
        assert_eq!((back.received, back.figures), (2, ProcessFigures { tick_found_data: 0, max_rss_kib: 9 }));
    }
}
