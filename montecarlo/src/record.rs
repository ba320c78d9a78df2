//! What one day of a study keeps: its switches and meter events (the shapes of `summary.json`'s), its position
//! RMS, and the cycles without a solution. Everything the figures are computed from, so that shards merge
//! into exactly the result of one run.

use estimator::meters::{MeterEvent, MeterReason};
use model::Mode;
use serde::{Deserialize, Serialize};

use crate::in_process::InProcessRun;

/// A mode switch: `cycle` is the first cycle in mode `to` (as in `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SwitchRecord {
    pub cycle: u64,
    /// The start of that cycle \[s\] (simulated).
    pub t_s: f64,
    pub from: Mode,
    pub to: Mode,
    /// The supervisor's reason for the command (its decision on the cycle before).
    pub reason: String,
}

/// A meter event of a cycle's meter test (as in `summary.json` `meter_events`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeterEventRecord {
    pub cycle: u64,
    /// The end of the cycle \[s\] (simulated).
    pub t_s: f64,
    /// `velocity`, `angle` or `position`.
    pub meter: String,
    pub event: MeterEvent,
    pub reason: MeterReason,
}

/// The position RMS of a day \[m\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositionRms {
    pub uncompensated: f64,
    pub compensated: f64,
}

/// One day of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub seed: u64,
    /// The mode of each cycle, `f` (full) or `r` (reduced), in order.
    pub modes: String,
    pub switches: Vec<SwitchRecord>,
    pub meter_events: Vec<MeterEventRecord>,
    pub position_rms_m: PositionRms,
    pub cycles_without_solution: u64,
}

impl RunRecord {
    /// The record of an in-process run with `seed`.
    pub fn of(seed: u64, run: &InProcessRun) -> RunRecord {
        let modes = run.cycles.iter().map(|(r, _)| if r.mode == Mode::Full { 'f' } else { 'r' }).collect();
        let switches = run
            .cycles
            .windows(2)
            .filter(|w| w[0].0.mode != w[1].0.mode)
            .map(|w| SwitchRecord {
                cycle: w[1].0.cycle,
                t_s: w[1].0.t0_s,
                from: w[0].0.mode,
                to: w[1].0.mode,
                reason: w[0].1.as_ref().map_or_else(|| "no decision (no solution)".into(), |d| d.reason.clone()),
            })
            .collect();
        let meter_events = run
            .cycles
            .iter()
            .flat_map(|(r, _)| {
                r.meters.iter().filter_map(|m| {
                    m.event.map(|(event, reason)| MeterEventRecord {
                        cycle: r.cycle,
                        t_s: r.t1_s,
                        meter: m.kind.name().into(),
                        event,
                        reason,
                    })
                })
            })
            .collect();
        RunRecord {
            seed,
            modes,
            switches,
            meter_events,
            position_rms_m: PositionRms { uncompensated: run.uncompensated_rms_m, compensated: run.compensated_rms_m },
            cycles_without_solution: run.cycles.iter().filter(|(r, _)| r.solution.is_err()).count() as u64,
        }
    }

    /// The mode of cycle `c`.
    pub fn mode(&self, cycle: u64) -> Option<Mode> {
        self.modes.as_bytes().get(cycle as usize).map(|&m| if m == b'f' { Mode::Full } else { Mode::Reduced })
    }
}
