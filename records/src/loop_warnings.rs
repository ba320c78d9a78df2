//! `loop_warnings` and `prior_resets` of `DIR/summary.json`: whether the estimation loop closed in a run. The
//! recorder builds them from the estimates and mode commands it received (crate `recorder`, module
//! `loop_check`); the launcher reads them back ([`read_loop_warnings`]) for its end-of-run lines and its exit
//! code. Both use these types, so a key is spelt once.
//!
//! ```json
//! "loop_warnings": {
//!   "cycles": 12, "cycles_solved": 0,
//!   "without_solution": {"count": 12, "first": {"cycle": 0, "reason": "no measurement was accepted in the cycle"}},
//!   "mode_refused": {"count": 0, "first": null},
//!   "unanswered": {"count": 0, "first": null},
//!   "decided_without_solution": {"count": 12, "first": {"cycle": 0, "reason": "…"}}
//! },
//! "prior_resets": {"count": 0, "first_cycle": null}
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::RecordError;

/// The first cycle a loop warning was seen in, and why, in words rebuilt from that cycle's payloads.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Occurrence {
    /// `Estimate::cycle`.
    pub cycle: u64,
    /// What happened, in one sentence.
    pub reason: String,
}

/// One kind of loop warning: how many cycles had it, and the first of them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopWarning {
    /// Cycles with this warning.
    pub count: u64,
    /// The lowest such cycle with its reason; `null` when `count` is 0.
    pub first: Option<Occurrence>,
}

impl LoopWarning {
    /// One more cycle with this warning; `reason` is asked for only when it is the first. Cycles must come in
    /// ascending order.
    pub fn add(&mut self, cycle: u64, reason: impl FnOnce() -> String) {
        self.count += 1;
        if self.first.is_none() {
            self.first = Some(Occurrence { cycle, reason: reason() });
        }
    }

    /// ` (first: cycle J: REASON)`, or nothing when there is no occurrence.
    fn first_text(&self) -> String {
        self.first.as_ref().map_or_else(String::new, |o| format!(" (first: cycle {}: {})", o.cycle, o.reason))
    }
}

/// `summary.loop_warnings`: every cycle the estimation loop did not close, by kind. All counts 0 in a run
/// whose every cycle was solved and answered in time.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopWarnings {
    /// Cycles whose estimate the recorder received.
    pub cycles: u64,
    /// Of those, the cycles with an estimate (`solve_status` solved).
    pub cycles_solved: u64,
    /// Cycles without an estimate: the compensation stayed as it was (`Estimate::solve_status`).
    pub without_solution: LoopWarning,
    /// Cycles at whose start the estimator refused a mode command (`Estimate::mode_refused`).
    pub mode_refused: LoopWarning,
    /// Cycles with no mode command decided on them (the supervisor did not answer), the newest cycle received
    /// excepted: its answer may still have been on its way when the recorder stopped, and the run's last one
    /// governs no cycle.
    pub unanswered: LoopWarning,
    /// Cycles whose decision the supervisor took on an estimate without a solution (σ = ∞: it can only restate
    /// the mode).
    pub decided_without_solution: LoopWarning,
}

impl LoopWarnings {
    /// Whether cycles were estimated and none of them was solved: nothing was ever compensated.
    pub fn never_closed(&self) -> bool {
        self.cycles > 0 && self.cycles_solved == 0
    }

    /// Whether any kind has a count.
    pub fn any(&self) -> bool {
        self.kinds().iter().any(|w| w.count > 0)
    }

    fn kinds(&self) -> [&LoopWarning; 4] {
        [&self.without_solution, &self.mode_refused, &self.unanswered, &self.decided_without_solution]
    }

    /// One line per kind with a count, e.g. `24 of 24 cycles without a solution, compensation unchanged (first:
    /// cycle 0: no measurement was accepted in the cycle)`: the summary's `warnings` and the launcher print them.
    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        let w = &self.without_solution;
        if w.count > 0 {
            out.push(format!(
                "{} of {} cycles without a solution, compensation unchanged{}",
                w.count,
                self.cycles,
                w.first_text()
            ));
        }
        let w = &self.mode_refused;
        if w.count > 0 {
            out.push(format!("{} mode commands refused by the estimator{}", w.count, w.first_text()));
        }
        let w = &self.unanswered;
        if w.count > 0 {
            out.push(format!("{} cycles the supervisor did not answer{}", w.count, w.first_text()));
        }
        let w = &self.decided_without_solution;
        if w.count > 0 {
            out.push(format!("{} decisions taken on an estimate without a solution{}", w.count, w.first_text()));
        }
        out
    }
}

/// `summary.prior_resets`: full cycles whose data contradicted the carried prior, so the estimator solved them
/// with the scenario's prior (`Estimate::prior_reset`). Information, not a warning: it is how the full form
/// re-learns after a change it was not told about.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PriorResets {
    /// Cycles with a reset.
    pub count: u64,
    /// The first of them; `null` when `count` is 0.
    pub first_cycle: Option<u64>,
}

/// The part of `summary.json` that [`read_loop_warnings`] reads (every other key is ignored).
#[derive(Debug, Deserialize)]
struct LoopPart {
    /// Absent from a summary of a recorder that did not write it.
    #[serde(default)]
    loop_warnings: Option<LoopWarnings>,
}

/// `loop_warnings` of the `summary.json` at `path`; `None` when the summary has no such key.
pub fn read_loop_warnings(path: &Path) -> Result<Option<LoopWarnings>, RecordError> {
    let bytes = std::fs::read(path).map_err(RecordError::io(path))?;
    let part: LoopPart =
        serde_json::from_slice(&bytes).map_err(|source| RecordError::Json { path: path.to_path_buf(), source })?;
    Ok(part.loop_warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_name_each_kind_with_its_first_occurrence() {
        let mut w = LoopWarnings { cycles: 24, cycles_solved: 24, ..LoopWarnings::default() };
        assert!(!w.any() && !w.never_closed() && w.lines().is_empty());
        w.cycles_solved = 0;
        for cycle in 0..24 {
            w.without_solution.add(cycle, || format!("reason {cycle}"));
        }
        w.unanswered.add(3, || "no answer".into());
        assert!(w.any() && w.never_closed());
        assert_eq!(
            w.lines(),
            [
                "24 of 24 cycles without a solution, compensation unchanged (first: cycle 0: reason 0)",
                "1 cycles the supervisor did not answer (first: cycle 3: no answer)"
            ]
        );
        w.cycles_solved = 1;
        assert!(!w.never_closed());
        assert!(!LoopWarnings::default().never_closed(), "no cycle, no verdict");
    }

    #[test]
    fn the_launcher_reads_the_section_and_ignores_the_rest() {
        let dir = std::env::temp_dir().join(format!("records-loop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        let mut w = LoopWarnings { cycles: 2, cycles_solved: 1, ..LoopWarnings::default() };
        w.mode_refused.add(1, || "mode command 1 refused".into());
        let text = format!(
            "{{\"scenario\": \"s.toml\", \"loop_warnings\": {}, \"cycles\": []}}",
            serde_json::to_string(&w).unwrap()
        );
        std::fs::write(&path, text).unwrap();
        assert_eq!(read_loop_warnings(&path).unwrap(), Some(w));
        std::fs::write(&path, "{\"scenario\": \"s.toml\"}").unwrap();
        assert_eq!(read_loop_warnings(&path).unwrap(), None, "an older summary");
        std::fs::write(&path, "{\"loop_warnings\": 3}").unwrap();
        let error = read_loop_warnings(&path).unwrap_err().to_string();
        assert!(error.starts_with(&path.display().to_string()), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
