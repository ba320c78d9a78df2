//! `DIR/records/modes.csv`: one [`ModeRow`] per mode command (written by the recorder, read back by a restarted
//! recorder). `mode` is `full`/`reduced`; `monitored_param` the SI name (empty when none).

use std::path::Path;

use model::Param;
use protocol::payloads::{ModeCommand, NO_MONITORED_PARAM};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::RecordError;
use crate::table::{Num, TableRow, read_table};

/// File name of the mode-command record.
pub const MODES_CSV: &str = "modes.csv";

/// Columns of `modes.csv`.
pub const MODE_COLUMNS: [&str; 11] = [
    "seq",
    "decided_at_cycle",
    "mode",
    "active_mask",
    "forget_prior",
    "monitored_param",
    "reason_code",
    "statistic",
    "threshold_low",
    "threshold_high",
    "decided_ns",
];

/// One row of `modes.csv`: a [`ModeCommand`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeRow {
    pub seq: u64,
    pub decided_at_cycle: u64,
    #[serde(with = "crate::cycles::wire_mode")]
    pub mode: u8,
    pub active_mask: u8,
    pub forget_prior: u8,
    /// `ModeCommand::monitored_param`, written by its SI name (empty for none).
    #[serde(serialize_with = "param_name", deserialize_with = "param_index")]
    pub monitored_param: i32,
    pub reason_code: u32,
    pub statistic: Num,
    pub threshold_low: Num,
    pub threshold_high: Num,
    pub decided_ns: u64,
}

impl TableRow for ModeRow {
    const FILE: &'static str = MODES_CSV;
    fn header() -> Vec<String> {
        MODE_COLUMNS.map(String::from).to_vec()
    }
}

impl ModeRow {
    /// The row of command `c`.
    pub fn of(c: &ModeCommand) -> ModeRow {
        ModeRow {
            seq: c.seq,
            decided_at_cycle: c.decided_at_cycle,
            mode: c.mode,
            active_mask: c.active_mask,
            forget_prior: c.forget_prior,
            monitored_param: c.monitored_param,
            reason_code: c.reason_code,
            statistic: Num(c.statistic),
            threshold_low: Num(c.threshold_low),
            threshold_high: Num(c.threshold_high),
            decided_ns: c.decided_ns,
        }
    }

    /// The row as a [`ModeCommand`] (the rest zero).
    pub fn command(&self) -> ModeCommand {
        ModeCommand {
            seq: self.seq,
            mode: self.mode,
            active_mask: self.active_mask,
            forget_prior: self.forget_prior,
            decided_at_cycle: self.decided_at_cycle,
            monitored_param: self.monitored_param,
            reason_code: self.reason_code,
            statistic: self.statistic.0,
            threshold_low: self.threshold_low.0,
            threshold_high: self.threshold_high.0,
            decided_ns: self.decided_ns,
            ..ModeCommand::zeroed()
        }
    }
}

/// Reads `modes.csv` of the records directory `dir` (`Ok(None)` when absent).
pub fn read_modes(dir: &Path) -> Result<Option<Vec<ModeRow>>, RecordError> {
    read_table(dir)
}

/// The SI name of `ModeCommand::monitored_param`, `None` for -1 or an index out of range.
pub fn monitored_param_name(index: i32) -> Option<&'static str> {
    usize::try_from(index).ok().and_then(Param::from_index).map(Param::name)
}

fn param_name<S: Serializer>(index: &i32, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_str(monitored_param_name(*index).unwrap_or(""))
}

fn param_index<'de, D: Deserializer<'de>>(deserializer: D) -> Result<i32, D::Error> {
    let name = std::borrow::Cow::<str>::deserialize(deserializer)?;
    Ok(name.parse::<Param>().map_or(NO_MONITORED_PARAM, |p| p.index() as i32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{parse_table, write_table};

    #[test]
    fn a_command_survives_its_row() {
        let c = ModeCommand { seq: 2, monitored_param: 1, decided_ns: u64::MAX - 3, ..ModeCommand::default() };
        let none = ModeCommand { seq: 3, ..ModeCommand::default() };
        let dir = std::env::temp_dir().join(format!("records-modes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_table(&dir, &[ModeRow::of(&c), ModeRow::of(&none)]).unwrap();
        let text = std::fs::read_to_string(dir.join(MODES_CSV)).unwrap();
        let line = text.lines().nth(1).unwrap();
        assert_eq!(line.split(',').count(), MODE_COLUMNS.len());
        assert!(line.contains(",gyro_drift_radps,"), "{line}");
        let back = parse_table::<ModeRow>(&text, Path::new(MODES_CSV)).unwrap();
        assert_eq!(back[0].command().decided_ns, c.decided_ns);
        assert_eq!(back[1].command().monitored_param, NO_MONITORED_PARAM);
        assert_eq!(monitored_param_name(-1), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
