//! What one day of a study keeps: its switches and meter events (the types of `summary.json`'s), its position
//! RMS, and the cycles without a solution. Everything the figures are computed from, so that shards merge
//! into exactly the result of one run.

use model::Mode;
use records::summary::{MeterEventRecord, Switch};
use serde::{Deserialize, Serialize};

use crate::in_process::InProcessRun;
use crate::local_level::LocalLevelDay;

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
    pub switches: Vec<Switch>,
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
            .map(|w| Switch {
                cycle: w[1].0.cycle,
                t_s: w[1].0.t0_s,
                from: w[0].0.mode.name().into(),
                to: w[1].0.mode.name().into(),
                command_seq: Some(w[1].0.mode_command_seq),
                decided_at_cycle: w[0].1.as_ref().map(|d| d.cycle),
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
                        event: serde_name(&event),
                        reason: serde_name(&reason),
                        statistic: m.statistic,
                        sigma_nominal: m.sigma_nominal,
                        sigma_estimated: m.sigma_estimated,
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

    /// The record of a local-level day with `seed` (no meter tests on that model yet: no meter events).
    pub fn of_local_level(seed: u64, day: &LocalLevelDay, cycle_s: f64) -> RunRecord {
        let modes = day.cycles.iter().map(|c| if c.mode == Mode::Full { 'f' } else { 'r' }).collect();
        let switches = day
            .cycles
            .windows(2)
            .filter(|w| w[0].mode != w[1].mode)
            .map(|w| Switch {
                cycle: w[1].index,
                t_s: w[1].index as f64 * cycle_s,
                from: w[0].mode.name().into(),
                to: w[1].mode.name().into(),
                command_seq: None,
                decided_at_cycle: Some(w[0].index),
                reason: w[0].reason.clone().unwrap_or_default(),
            })
            .collect();
        RunRecord {
            seed,
            modes,
            switches,
            meter_events: Vec::new(),
            position_rms_m: PositionRms {
                uncompensated: day.uncompensated_horizontal_rms_m,
                compensated: day.compensated_horizontal_rms_m,
            },
            cycles_without_solution: 0,
        }
    }

    /// The mode of cycle `c`.
    pub fn mode(&self, cycle: u64) -> Option<Mode> {
        self.modes.as_bytes().get(cycle as usize).map(|&m| if m == b'f' { Mode::Full } else { Mode::Reduced })
    }
}

/// The name serde gives a unit variant (`"excluded"`, `"noise_excessive"`, …), as the summary writes it.
fn serde_name<T: Serialize>(value: &T) -> String {
    serde_json::to_value(value).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

/// Whether a switch goes from reduced to full (a declaration of a new systematic error).
pub fn is_declaration(s: &Switch) -> bool {
    s.from == Mode::Reduced.name() && s.to == Mode::Full.name()
}

/// Whether a meter event takes a meter out of its nominal weight (excluded or re-weighted).
pub fn is_meter_alarm(e: &MeterEventRecord) -> bool {
    e.event == "excluded" || e.event == "reweighted"
}
