//! `DIR/records/estimates.jsonl`: every distinct estimate the recorder received, one [`EstimateRecord`] per
//! line as a JSON object — the numbers of the `Estimate` payload that `cycles.csv` leaves out (the solve status,
//! ΔF's covariance, the cumulative compensation's origin and covariance). The recorder writes it next to
//! `cycles.csv`, with the same lines (an estimate received again unchanged is not written twice); tests and
//! benchmarks read it with [`read_estimates`] to judge the estimates against the truth.
//!
//! Vectors are indexed by parameter (0 = f1 … 7 = f8, SI, `model::Param`), matrices are `[row][column]`. A σ
//! that is not finite (a cycle without a solution has σ = ∞) is `null`.

use std::path::Path;

use model::{Mode, PARAM_COUNT};
use protocol::payloads::{Estimate, SOLVE_STATUS_SOLVED};
use serde::{Deserialize, Serialize};

use crate::error::RecordError;

/// The estimate record's file name in `DIR/records/`.
pub const ESTIMATES_JSONL: &str = "estimates.jsonl";

/// An 8×8 matrix, `[row][column]`.
pub type Matrix8 = [[f64; PARAM_COUNT]; PARAM_COUNT];

/// One estimate as recorded (field meanings as in `protocol::payloads::Estimate`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimateRecord {
    pub cycle: u64,
    /// `None` when the payload's mode byte is neither full nor reduced.
    pub mode: Option<Mode>,
    /// Bit i set: f(i+1) estimated in this cycle.
    pub active_mask: u8,
    /// `SOLVE_STATUS_*` of the payload: 0 = the cycle has a solution.
    pub solve_status: u8,
    pub rank: u8,
    /// The carried prior was contradicted by the cycle's data and replaced by the scenario's.
    pub prior_reset: bool,
    /// A mode command was refused at this cycle's start.
    pub mode_refused: bool,
    /// Cycle start and end \[s\] (simulated); `delta` is relative to `t0_s`.
    pub t0_s: f64,
    pub t1_s: f64,
    pub n_measurements: u64,
    /// ΔF of the cycle (0 where inactive).
    pub delta: [f64; PARAM_COUNT],
    /// 1σ of ΔF; `None` where not finite.
    pub sigma: [Option<f64>; PARAM_COUNT],
    /// 1σ against which the supervisor judges ΔF (the consider σ of a reduced cycle); `None` where not finite.
    pub consider_sigma: [Option<f64>; PARAM_COUNT],
    /// Covariance of ΔF.
    pub covariance: Matrix8,
    /// Time \[s\] the compensation refers to: its f3, f4, f5 are the INS error state then.
    pub compensation_origin_s: f64,
    /// The cumulative compensation after the cycle.
    pub compensation: [f64; PARAM_COUNT],
    /// Its covariance: the estimator's uncertainty of truth − compensation at `compensation_origin_s`.
    pub compensation_covariance: Matrix8,
    pub compensation_id: u64,
    pub mode_command_seq: u64,
}

impl EstimateRecord {
    /// The record of one estimate payload.
    pub fn of(e: &Estimate) -> EstimateRecord {
        let finite = |values: &[f64; PARAM_COUNT]| values.map(|v| v.is_finite().then_some(v));
        EstimateRecord {
            cycle: e.cycle,
            mode: Mode::from_wire(e.mode).ok(),
            active_mask: e.active_mask,
            solve_status: e.solve_status,
            rank: e.rank,
            prior_reset: e.prior_reset != 0,
            mode_refused: e.mode_refused != 0,
            t0_s: e.t0_s,
            t1_s: e.t1_s,
            n_measurements: e.n_measurements,
            delta: e.delta,
            sigma: finite(&e.sigma),
            consider_sigma: finite(&e.consider_sigma),
            covariance: matrix(&e.covariance),
            compensation_origin_s: e.compensation_origin_s,
            compensation: e.compensation,
            compensation_covariance: matrix(&e.compensation_covariance),
            compensation_id: e.compensation_id,
            mode_command_seq: e.mode_command_seq,
        }
    }

    /// Whether the cycle has a solution: solve status 0 and a finite σ for every active parameter.
    pub fn solved(&self) -> bool {
        self.solve_status == SOLVE_STATUS_SOLVED
            && (0..PARAM_COUNT).filter(|&i| self.active_mask & (1 << i) != 0).all(|i| self.sigma[i].is_some())
    }

    /// The record as one line of JSON (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).expect("an estimate record serializes")
    }
}

/// A row-major 8×8 payload matrix as rows.
fn matrix(flat: &[f64; PARAM_COUNT * PARAM_COUNT]) -> Matrix8 {
    std::array::from_fn(|i| std::array::from_fn(|j| flat[i * PARAM_COUNT + j]))
}

/// Reads `estimates.jsonl` (or a file of the same format): one record per non-empty line, in file order.
pub fn read_estimates(path: &Path) -> Result<Vec<EstimateRecord>, RecordError> {
    read_json_lines(path, "an estimate record")
}

/// Reads a JSON-lines file of `T`: one per non-empty line, in file order; a bad line is an error naming the
/// file, the line and what it is `not` (`an estimate record`).
pub(crate) fn read_json_lines<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<Vec<T>, RecordError> {
    let text = std::fs::read_to_string(path).map_err(RecordError::io(path))?;
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| RecordError::Csv {
                path: path.to_path_buf(),
                line: i + 1,
                message: format!("not {what}: {e}"),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record survives its line: every number back bit for bit, an infinite σ as `None`.
    #[test]
    fn a_record_reads_back_from_its_line() {
        let mut e = Estimate::zeroed();
        e.cycle = 4;
        e.mode = Mode::Reduced.wire();
        e.active_mask = 0b0001_1100;
        e.t1_s = 200.0;
        e.delta[2] = 0.1 + 0.2;
        e.sigma = [f64::INFINITY; PARAM_COUNT];
        e.sigma[2] = 1.0 / 3.0;
        e.compensation_covariance[PARAM_COUNT + 2] = -1.0 / 7.0;
        let record = EstimateRecord::of(&e);
        assert_eq!(record.compensation_covariance[1][2], -1.0 / 7.0);
        assert_eq!(record.sigma[0], None);
        assert!(!record.solved(), "f4 and f5 are active without a finite σ");
        let dir = std::env::temp_dir().join(format!("records-estimates-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(ESTIMATES_JSONL);
        std::fs::write(&path, format!("{}\n\n{}\n", record.to_line(), record.to_line())).unwrap();
        let back = read_estimates(&path).unwrap();
        assert_eq!(back, vec![record.clone(), record]);
        std::fs::write(&path, "{\"cycle\": 1}\n").unwrap();
        let err = read_estimates(&path).unwrap_err().to_string();
        assert!(err.contains(":1: not an estimate record"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
