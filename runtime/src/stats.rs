//! The figures every process's stats file `DIR/stats/NAME.json` ends with, whatever else the process counts.

use serde::{Deserialize, Serialize};

/// The process's own figures, the last keys of each stats file (a stats struct holds them as a
/// `#[serde(flatten)]` field, so the file keeps its flat layout).
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProcessFigures {
    /// Interval ticks that found a sample waiting without a wake-up (`protocol::Bus::tick_found_data`; 0 in a
    /// process that waits in no `protocol::Waiter`).
    pub tick_found_data: u64,
    /// Peak resident memory so far [KiB] ([`crate::resources::Usage`]).
    pub max_rss_kib: u64,
    /// CPU time of this start of the process so far, in user mode and in the kernel [s]
    /// ([`crate::resources::Usage`]); a restarted process starts from 0.
    pub cpu_user_s: f64,
    pub cpu_system_s: f64,
}

impl ProcessFigures {
    /// The figures of now, with the bus's `tick_found_data`.
    pub fn now(tick_found_data: u64) -> ProcessFigures {
        let usage = crate::resources::Usage::now();
        ProcessFigures {
            tick_found_data,
            max_rss_kib: usage.max_rss_kib,
            cpu_user_s: usage.cpu_user_s,
            cpu_system_s: usage.cpu_system_s,
        }
    }

    /// The figures at the end of `DIR/stats/PROCESS.json` (the process's other keys are its own); `Ok(None)`
    /// when the process wrote none.
    pub fn read(run_dir: &crate::RunDir, process: &str) -> Result<Option<ProcessFigures>, crate::CheckpointError> {
        crate::load_checkpoint(&run_dir.stats(process))
    }

    /// User + kernel CPU time [s].
    pub fn cpu_s(&self) -> f64 {
        self.cpu_user_s + self.cpu_system_s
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
        assert!(figures.max_rss_kib > 0 && figures.cpu_s() > 0.0, "{figures:?}");
        let set = ProcessFigures { max_rss_kib: 7, cpu_user_s: 0.5, cpu_system_s: 0.25, ..figures };
        let text = serde_json::to_string(&Stats { received: 1, figures: set });
        assert_eq!(
            text.unwrap(),
            r#"{"received":1,"tick_found_data":3,"max_rss_kib":7,"cpu_user_s":0.5,"cpu_system_s":0.25}"#
        );
        let back: Stats = serde_json::from_str(r#"{"received":2,"max_rss_kib":9}"#).unwrap();
        assert_eq!((back.received, back.figures), (2, ProcessFigures { max_rss_kib: 9, ..ProcessFigures::default() }));
    }

    /// The figures are read back from a process's stats file, whatever else it holds.
    #[test]
    fn read_from_a_stats_file() {
        let dir = std::env::temp_dir().join(format!("selforg-figures-{}", std::process::id()));
        let run_dir = crate::RunDir::new(&dir);
        run_dir.create().unwrap();
        assert_eq!(ProcessFigures::read(&run_dir, "probe").unwrap(), None);
        #[derive(Serialize)]
        struct Stats {
            received: u64,
            #[serde(flatten)]
            figures: ProcessFigures,
        }
        impl StatsFile for Stats {
            fn figures_mut(&mut self) -> &mut ProcessFigures {
                &mut self.figures
            }
        }
        Stats { received: 5, figures: ProcessFigures::default() }.save(&run_dir, "probe", 2).unwrap();
        let read = ProcessFigures::read(&run_dir, "probe").unwrap().expect("written");
        assert_eq!(read.tick_found_data, 2);
        assert!(read.cpu_s() > 0.0 && read.max_rss_kib > 0, "{read:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
