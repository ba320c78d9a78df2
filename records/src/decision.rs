//! `DIR/records/decisions.jsonl`: the supervisor's decision log, one [`DecisionRecord`] per cycle as a JSON
//! object. The supervisor (`supervisor::policy`) builds and writes the records; the recorder reads them back for
//! the reasons of the mode switches in `summary.json`. Both use this type, so the spelling of a decision or a
//! mode exists once (serde, snake_case).
//!
//! Each line is a [`DecisionLine`]: the record's own keys, then `t1_s` (the cycle's end, simulated), `from` and
//! `to` (the mode used and the mode commanded); [`read_decisions`], its one reader, reads the record and ignores
//! the last three.

use std::fmt;

use model::{Mode, Param};
use serde::{Deserialize, Serialize};

/// The decision log's file name in `DIR/records/`.
pub const DECISIONS_JSONL: &str = "decisions.jsonl";

/// What the supervisor's policy decided for one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    Stay,
    SwitchToFull,
    SwitchToReduced,
}

impl Decision {
    /// The name in the records (`decisions.jsonl`, `sprt.csv`): `stay`, `switch_to_full`, `switch_to_reduced`.
    pub fn name(self) -> &'static str {
        match self {
            Decision::Stay => "stay",
            Decision::SwitchToFull => "switch_to_full",
            Decision::SwitchToReduced => "switch_to_reduced",
        }
    }

    /// The mode a switch asks for; `None` for [`Decision::Stay`].
    pub fn target(self) -> Option<Mode> {
        match self {
            Decision::Stay => None,
            Decision::SwitchToFull => Some(Mode::Full),
            Decision::SwitchToReduced => Some(Mode::Reduced),
        }
    }

    /// Whether the decision asks for a mode change.
    pub fn is_switch(self) -> bool {
        self.target().is_some()
    }
}

impl fmt::Display for Decision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One decision-log entry. For a test in reduced mode `statistic` is Λ of the reported side and the thresholds
/// are ln B, ln A; for the full → reduced check `statistic` is f̃/σ of the parameter farthest from zero and the
/// thresholds are −k, +k.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionRecord {
    /// `Estimate::cycle` the decision was taken on.
    pub cycle: u64,
    pub mode_used: Mode,
    pub decision: Decision,
    /// The mode the estimator should use from its next cycle boundary.
    pub command: Mode,
    /// With a command to go full: drop the prior carried from earlier full cycles (set on the switch record and on
    /// the records that repeat the command while it is pending).
    pub forget_carried_prior: bool,
    pub parameter: Option<Param>,
    pub statistic: Option<f64>,
    pub lower_threshold: Option<f64>,
    pub upper_threshold: Option<f64>,
    /// The supervisor's explanation.
    pub reason: String,
}

/// One line of `decisions.jsonl`: the record, and when and between which modes it was decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecisionLine {
    #[serde(flatten)]
    pub record: DecisionRecord,
    /// End of the decided cycle (simulated) \[s\].
    pub t1_s: f64,
    /// The mode used (the record's `mode_used`) …
    pub from: Mode,
    /// … and the one commanded (its `command`).
    pub to: Mode,
}

impl DecisionLine {
    /// The line of `record`, for the cycle that ended at `t1_s`.
    pub fn new(record: DecisionRecord, t1_s: f64) -> DecisionLine {
        let (from, to) = (record.mode_used, record.command);
        DecisionLine { record, t1_s, from, to }
    }
}

/// Reads `decisions.jsonl`: one [`DecisionRecord`] per line (keys the record does not have are ignored). Returns
/// the records and a warning per line that is not such a record. An absent file gives no records.
pub fn read_decisions(path: &std::path::Path) -> (Vec<DecisionRecord>, Vec<String>) {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return (Vec::new(), Vec::new()),
        Err(e) => return (Vec::new(), vec![format!("{}: {e}", path.display())]),
    };
    let mut records = Vec::new();
    let mut warnings = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<DecisionRecord>(line) {
            Ok(record) => records.push(record),
            Err(e) => warnings.push(format!("{}:{}: not a decision record: {e}", path.display(), i + 1)),
        }
    }
    (records, warnings)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names serde writes are the ones `name` gives (the supervisor's `sprt.csv` uses `name`).
    #[test]
    fn decision_names_agree_with_serde() {
        for d in [Decision::Stay, Decision::SwitchToFull, Decision::SwitchToReduced] {
            assert_eq!(serde_json::to_string(&d).unwrap(), format!("\"{d}\""));
        }
        assert_eq!(Decision::SwitchToReduced.target(), Some(Mode::Reduced));
        assert!(!Decision::Stay.is_switch());
    }

    /// A line is the record's keys, then `t1_s`, `from`, `to`; the record alone reads it too.
    #[test]
    fn a_line_is_the_record_and_three_keys() {
        let record = DecisionRecord {
            cycle: 4,
            mode_used: Mode::Reduced,
            decision: Decision::SwitchToFull,
            command: Mode::Full,
            forget_carried_prior: true,
            parameter: Some(Param::ALL[2]),
            statistic: Some(5.5),
            lower_threshold: Some(-2.9),
            upper_threshold: Some(2.9),
            reason: "why".into(),
        };
        let text = serde_json::to_string(&DecisionLine::new(record.clone(), 3600.0)).unwrap();
        assert!(text.starts_with(r#"{"cycle":4,"mode_used":"reduced","decision":"switch_to_full","#), "{text}");
        assert!(text.ends_with(r#""reason":"why","t1_s":3600.0,"from":"reduced","to":"full"}"#), "{text}");
        assert_eq!(serde_json::from_str::<DecisionRecord>(&text).unwrap(), record);
        assert_eq!(serde_json::from_str::<DecisionLine>(&text).unwrap(), DecisionLine::new(record, 3600.0));
    }
}
