//! `DIR/records/cycles.csv`: one [`CycleRow`] per distinct estimate (written by the recorder, read back by a
//! restarted recorder and by the analysis: the mode timeline, the loop warnings).
//!
//! The fixed columns ([`CYCLE_COLUMNS`]) are followed by `estimate_NAME` (ΔF of the cycle, relative to t0),
//! `sigma_NAME` (its 1σ) for each of the eight parameters (empty where inactive), then `compensation_NAME` (the
//! cumulative compensation after the cycle), then `unobservable_1_NAME` and `unobservable_2_NAME` (the weights
//! of the unobservable combinations, empty beyond `n_unobservable`), NAME being the SI name (`Param::name`).
//! `solve_status`, `mode_refused`, `prior_reset`, `n_unobservable` and `meters_in_use` are the payload's codes,
//! so that a restarted recorder rebuilds the summary's loop warnings.

use std::path::Path;

use model::{Mode, Param};
use protocol::payloads::{Estimate, PARAM_COUNT};
use serde::{Deserialize, Serialize};

use crate::error::RecordError;
use crate::table::{Num, TableRow, read_table};

/// File name of the per-cycle record.
pub const CYCLES_CSV: &str = "cycles.csv";

/// The fixed columns of `cycles.csv` (see the module docs).
pub const CYCLE_COLUMNS: [&str; 17] = [
    "cycle",
    "t0_s",
    "t1_s",
    "mode",
    "active_mask",
    "rank",
    "n_measurements",
    "residual_chi2",
    "dof",
    "compensation_id",
    "mode_command_seq",
    "published_ns",
    "solve_status",
    "mode_refused",
    "prior_reset",
    "n_unobservable",
    "meters_in_use",
];

/// Prefixes of the per-parameter columns, in order.
pub const PER_PARAM_PREFIXES: [&str; 5] =
    ["estimate_", "sigma_", "compensation_", "unobservable_1_", "unobservable_2_"];

/// One value per parameter, in `Param::ALL` order.
pub type PerParam = [Num; PARAM_COUNT];

/// One row of `cycles.csv`: the numbers of an [`Estimate`] the table keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleRow {
    pub cycle: u64,
    pub t0_s: Num,
    pub t1_s: Num,
    /// `full`, `reduced`, or `mode<N>` for a wire value the protocol does not define.
    #[serde(with = "wire_mode")]
    pub mode: u8,
    pub active_mask: u8,
    pub rank: u8,
    pub n_measurements: u64,
    pub residual_chi2: Num,
    pub dof: Num,
    pub compensation_id: u64,
    pub mode_command_seq: u64,
    pub published_ns: u64,
    pub solve_status: u8,
    pub mode_refused: u8,
    pub prior_reset: u8,
    pub n_unobservable: u8,
    pub meters_in_use: u8,
    /// ΔF of the cycle (empty where inactive).
    pub estimate: PerParam,
    /// Its 1σ (empty where inactive).
    pub sigma: PerParam,
    /// The cumulative compensation after the cycle.
    pub compensation: PerParam,
    /// The weights of the unobservable combinations (empty beyond `n_unobservable`).
    pub unobservable: [PerParam; 2],
}

impl TableRow for CycleRow {
    const FILE: &'static str = CYCLES_CSV;
    fn header() -> Vec<String> {
        let mut columns: Vec<String> = CYCLE_COLUMNS.iter().map(|c| c.to_string()).collect();
        for prefix in PER_PARAM_PREFIXES {
            columns.extend(Param::ALL.iter().map(|p| format!("{prefix}{}", p.name())));
        }
        columns
    }
}

impl CycleRow {
    /// The row of estimate `e`.
    pub fn of(e: &Estimate) -> CycleRow {
        let active = |values: &[f64; PARAM_COUNT]| {
            std::array::from_fn(|i| Num(if e.is_active(i) { values[i] } else { f64::NAN }))
        };
        let unobservable = |k: usize| -> PerParam {
            let valid = k < usize::from(e.n_unobservable);
            std::array::from_fn(|i| Num(if valid { e.unobservable[k * PARAM_COUNT + i] } else { f64::NAN }))
        };
        CycleRow {
            cycle: e.cycle,
            t0_s: Num(e.t0_s),
            t1_s: Num(e.t1_s),
            mode: e.mode,
            active_mask: e.active_mask,
            rank: e.rank,
            n_measurements: e.n_measurements,
            residual_chi2: Num(e.residual_chi2),
            dof: Num(e.dof),
            compensation_id: e.compensation_id,
            mode_command_seq: e.mode_command_seq,
            published_ns: e.published_ns,
            solve_status: e.solve_status,
            mode_refused: e.mode_refused,
            prior_reset: e.prior_reset,
            n_unobservable: e.n_unobservable,
            meters_in_use: e.meters_in_use,
            estimate: active(&e.delta),
            sigma: active(&e.sigma),
            compensation: e.compensation.map(Num),
            unobservable: [unobservable(0), unobservable(1)],
        }
    }

    /// The row as an [`Estimate`]: the fields the table keeps (an empty per-parameter field as 0), the rest zero.
    pub fn estimate(&self) -> Estimate {
        let zero_nan = |v: Num| if v.0.is_finite() { v.0 } else { 0.0 };
        let mut e = Estimate {
            cycle: self.cycle,
            mode: self.mode,
            active_mask: self.active_mask,
            rank: self.rank,
            t0_s: self.t0_s.0,
            t1_s: self.t1_s.0,
            n_measurements: self.n_measurements,
            residual_chi2: self.residual_chi2.0,
            dof: self.dof.0,
            compensation_id: self.compensation_id,
            mode_command_seq: self.mode_command_seq,
            published_ns: self.published_ns,
            solve_status: self.solve_status,
            mode_refused: self.mode_refused,
            prior_reset: self.prior_reset,
            n_unobservable: self.n_unobservable,
            meters_in_use: self.meters_in_use,
            ..Estimate::zeroed()
        };
        e.delta = self.estimate.map(zero_nan);
        e.sigma = self.sigma.map(zero_nan);
        e.compensation = self.compensation.map(zero_nan);
        for (k, weights) in self.unobservable.iter().enumerate() {
            e.unobservable[k * PARAM_COUNT..(k + 1) * PARAM_COUNT].copy_from_slice(&weights.map(zero_nan));
        }
        e
    }

    /// Whether the cycle was estimated in full mode.
    pub fn is_full(&self) -> bool {
        Mode::from_wire(self.mode) == Ok(Mode::Full)
    }
}

/// Reads `records/cycles.csv` of the records directory `dir` (`Ok(None)` when absent; see
/// [`read_table`](crate::table::read_table)).
pub fn read_cycles(dir: &Path) -> Result<Option<Vec<CycleRow>>, RecordError> {
    read_table(dir)
}

/// `"full"`, `"reduced"`, or `"mode<N>"` for a value the protocol does not define.
pub fn mode_name(mode: u8) -> String {
    Mode::from_wire(mode).map_or_else(|unknown| format!("mode{}", unknown.0), |m| m.name().to_string())
}

/// The inverse of [`mode_name`] (`u8::MAX` for a name that is neither).
pub fn mode_value(name: &str) -> u8 {
    match name.parse::<Mode>() {
        Ok(mode) => mode.wire(),
        Err(_) => name.strip_prefix("mode").and_then(|n| n.parse().ok()).unwrap_or(u8::MAX),
    }
}

/// A wire mode written by its name ([`mode_name`], [`mode_value`]), for `#[serde(with)]`.
pub(crate) mod wire_mode {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(mode: &u8, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&super::mode_name(*mode))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<u8, D::Error> {
        Ok(super::mode_value(&std::borrow::Cow::<str>::deserialize(deserializer)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{parse_table, write_table};

    #[test]
    fn a_row_has_as_many_fields_as_the_header_and_keeps_the_estimate() {
        let mut e = Estimate { cycle: 3, mode: Mode::Reduced.wire(), active_mask: 0b0001_1100, ..Default::default() };
        e.published_ns = u64::MAX - 7;
        e.delta[2] = 1e-7;
        e.n_unobservable = 1;
        e.unobservable[3] = 0.5;
        let dir = std::env::temp_dir().join(format!("records-cycles-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_table(&dir, &[CycleRow::of(&e)]).unwrap();
        let text = std::fs::read_to_string(dir.join(CYCLES_CSV)).unwrap();
        let mut lines = text.lines();
        let header = lines.next().unwrap();
        let line = lines.next().unwrap();
        assert_eq!(line.split(',').count(), header.split(',').count());
        assert!(line.starts_with("3,0,0,reduced,28,"), "{line}");
        assert!(header.contains("estimate_gyro_drift_radps"));
        let back = parse_table::<CycleRow>(&text, Path::new(CYCLES_CSV)).unwrap();
        let restored = back[0].estimate();
        assert_eq!(restored.published_ns, e.published_ns, "nanosecond stamps above 2^53 are kept");
        assert_eq!((restored.delta, restored.unobservable), (e.delta, e.unobservable));
        assert!(!back[0].is_full());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
