//! Did a run close the loop? The verdict each scale run records and the soak and rate-sweep tests assert
//! ([`LoopOutcome`]), read from the run's `summary.json` (the keys it needs, typed: [`SummaryView`]) and
//! `records/estimates.jsonl` (each cycle's solve status).
//!
//! A run closed the loop when:
//! - every cycle of the scenario has a solution: it is in the summary with a finite σ for every estimated
//!   parameter, and its estimate record (when the run has one) has solve status 0;
//! - the compensated position RMS is at least [`MIN_RMS_RATIO`] times below the uncompensated one;
//! - every fault of the scenario that finds the estimator in reduced mode is followed by a reduced → full switch;
//! - its switches follow those of a reference run of the same scenario at 1 Hz ([`switch_problems`]): the loop
//!   that works at 1 Hz is the yardstick of the faster rates. This is what a run whose estimator refused every
//!   cycle failed without anyone noticing: fast, nothing lost, and nothing compensated.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use model::Mode;
use records::estimate::{ESTIMATES_JSONL, EstimateRecord, read_estimates};
use serde::{Deserialize, Serialize};

/// The compensated position RMS must be at least this many times below the uncompensated one (the reference day
/// reaches 77, the shortened scenarios of the tests 24 and more).
pub const MIN_RMS_RATIO: f64 = 10.0;

/// A return to reduced mode may come this many cycles later than in the reference run. The return is a k·σ
/// check on the dropped parameters of a compensated full cycle; on the second full cycle after a change of the
/// prior its statistic is wider than N(0, 1) (the carried prior's innovation against a posterior σ), so the
/// 1 Hz loop itself needs two or three full cycles depending on the noise (the reference day over 200 seeds:
/// two 49 %, three 48 %, four to six 2 %). An extra full cycle costs precision, not the loop.
pub const RETURN_LATE_CYCLES: u64 = 2;

/// The keys of `summary.json` the verdict and the benchmarks read ([`records::Summary`] has many more).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SummaryView {
    pub complete: bool,
    pub samples: SampleView,
    pub cycles: Vec<CycleView>,
    pub switches: Vec<SwitchView>,
    /// `null` in a run without truth.
    pub nav_error: Option<NavErrorView>,
}

/// The counts of `samples` the benchmarks read.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SampleView {
    pub nav: u64,
    pub lost: u64,
    #[serde(default)]
    pub nav_missing: u64,
}

/// One entry of `cycles`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CycleView {
    pub index: u64,
    pub mode: Mode,
    /// 1σ of each estimated parameter by SI name; `null` when not finite (no solution).
    pub sigma: BTreeMap<String, Option<f64>>,
}

/// One entry of `switches`: `cycle` is the first cycle in mode `to`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SwitchView {
    pub cycle: u64,
    pub from: Mode,
    pub to: Mode,
}

/// `nav_error`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct NavErrorView {
    pub uncompensated: PositionRms,
    pub compensated: PositionRms,
}

/// The part of a `nav_error` report the verdict reads.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct PositionRms {
    pub position_rms_m: f64,
}

impl SummaryView {
    /// Reads `dir/summary.json` (through its type, [`records::read_summary`]).
    pub fn read(dir: &Path) -> anyhow::Result<SummaryView> {
        SummaryView::of(&records::read_summary(dir)?)
    }

    /// The keys of `s` the verdict reads; an error for a mode that is not `full` / `reduced`.
    pub fn of(s: &records::Summary) -> anyhow::Result<SummaryView> {
        let mode = |name: &str| name.parse::<Mode>().map_err(|e| anyhow::anyhow!("summary.json: {e}"));
        let cycles = s
            .cycles
            .iter()
            .map(|c| Ok(CycleView { index: c.index, mode: mode(&c.mode)?, sigma: c.sigma.0.iter().cloned().collect() }))
            .collect::<anyhow::Result<_>>()?;
        let switches = s
            .switches
            .iter()
            .map(|w| Ok(SwitchView { cycle: w.cycle, from: mode(&w.from)?, to: mode(&w.to)? }))
            .collect::<anyhow::Result<_>>()?;
        let rms = |e: &records::summary::NavErrorReport| PositionRms { position_rms_m: e.position_rms_m };
        Ok(SummaryView {
            complete: s.complete,
            samples: SampleView { nav: s.samples.nav, lost: s.samples.lost, nav_missing: s.samples.nav_missing },
            cycles,
            switches,
            nav_error: s
                .nav_error
                .as_ref()
                .map(|e| NavErrorView { uncompensated: rms(&e.uncompensated), compensated: rms(&e.compensated) }),
        })
    }
}

/// Which way a switch went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    FullToReduced,
    ReducedToFull,
}

/// A mode switch: `cycle` is the first cycle estimated in the new mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SwitchAt {
    pub cycle: u64,
    pub direction: Direction,
}

impl SwitchAt {
    /// The switch of a summary entry (`None` for a switch that changes nothing).
    pub fn of(s: &SwitchView) -> Option<SwitchAt> {
        let direction = match (s.from, s.to) {
            (Mode::Full, Mode::Reduced) => Direction::FullToReduced,
            (Mode::Reduced, Mode::Full) => Direction::ReducedToFull,
            _ => return None,
        };
        Some(SwitchAt { cycle: s.cycle, direction })
    }
}

/// What a run's loop did, and whether it closed (see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopOutcome {
    pub loop_closed: bool,
    /// `nav_error.compensated.position_rms_m` (NaN without truth).
    pub compensated_rms_m: f64,
    /// `nav_error.uncompensated.position_rms_m` (NaN without truth).
    pub uncompensated_rms_m: f64,
    pub switches: Vec<SwitchAt>,
    /// Cycles of the scenario without a solution (absent from the summary, a σ not finite, or a solve status
    /// other than 0).
    pub cycles_without_solution: u64,
    /// Why the loop is not closed, one sentence each (empty when it is).
    #[serde(default)]
    pub problems: Vec<String>,
}

/// What the verdict needs to know of the scenario and the reference.
#[derive(Debug, Clone, Copy)]
pub struct LoopExpectation<'a> {
    /// Cycles of the scenario.
    pub cycles: u64,
    /// The cycle of each fault of the scenario (`at_s / cycle_s`, rounded down).
    pub fault_cycles: &'a [u64],
    /// The switches of the same scenario at 1 Hz; `None` for the reference run itself.
    pub reference: Option<&'a [SwitchAt]>,
}

/// The cycle of each fault of `scenario`.
pub fn fault_cycles(scenario: &scenario::Scenario) -> Vec<u64> {
    let cycle_s = scenario.run().cycle_s;
    scenario.faults().iter().map(|f| (f.at_s / cycle_s).floor() as u64).collect()
}

/// The verdict on the run in `dir` (its summary and, if present, its estimate record).
pub fn judge_run(dir: &Path, expect: &LoopExpectation) -> anyhow::Result<LoopOutcome> {
    let summary = SummaryView::read(dir)?;
    let path = dir.join("records").join(ESTIMATES_JSONL);
    let estimates = if path.exists() { Some(read_estimates(&path)?) } else { None };
    Ok(judge(&summary, estimates.as_deref(), expect))
}

/// The verdict on a run from its summary and estimate records.
pub fn judge(summary: &SummaryView, estimates: Option<&[EstimateRecord]>, expect: &LoopExpectation) -> LoopOutcome {
    let mut problems = Vec::new();
    let without = cycles_without_solution(summary, estimates, expect.cycles);
    if !without.is_empty() {
        problems.push(format!("{} of {} cycles without a solution: {without:?}", without.len(), expect.cycles));
    }
    let (compensated, uncompensated) = summary
        .nav_error
        .map_or((f64::NAN, f64::NAN), |n| (n.compensated.position_rms_m, n.uncompensated.position_rms_m));
    let compensates =
        compensated.is_finite() && uncompensated.is_finite() && compensated * MIN_RMS_RATIO <= uncompensated;
    if !compensates {
        problems.push(format!(
            "compensated position RMS {compensated:.2} m is not {MIN_RMS_RATIO} times below the uncompensated \
             {uncompensated:.2} m"
        ));
    }
    let switches: Vec<SwitchAt> = summary.switches.iter().filter_map(SwitchAt::of).collect();
    problems.extend(undetected_faults(summary, &switches, expect.fault_cycles));
    if let Some(reference) = expect.reference {
        problems.extend(switch_problems(&switches, reference, expect.fault_cycles));
    }
    LoopOutcome {
        loop_closed: problems.is_empty(),
        compensated_rms_m: compensated,
        uncompensated_rms_m: uncompensated,
        switches,
        cycles_without_solution: without.len() as u64,
        problems,
    }
}

/// The cycles 0..count that are missing from the summary, have a σ that is not finite there, or whose estimate
/// record has no solution.
pub fn cycles_without_solution(summary: &SummaryView, estimates: Option<&[EstimateRecord]>, count: u64) -> Vec<u64> {
    let solved_in_summary: BTreeSet<u64> = summary
        .cycles
        .iter()
        .filter(|c| c.sigma.values().all(|s| s.is_some_and(f64::is_finite)))
        .map(|c| c.index)
        .collect();
    let unsolved_records: BTreeSet<u64> =
        estimates.unwrap_or_default().iter().filter(|e| !e.solved()).map(|e| e.cycle).collect();
    (0..count).filter(|c| !solved_in_summary.contains(c) || unsolved_records.contains(c)).collect()
}

/// A fault that falls in a reduced cycle must be followed by a reduced → full switch (its declaration).
fn undetected_faults(summary: &SummaryView, switches: &[SwitchAt], fault_cycles: &[u64]) -> Vec<String> {
    fault_cycles
        .iter()
        .filter(|&&f| summary.cycles.iter().any(|c| c.index == f && c.mode == Mode::Reduced))
        .filter(|&&f| !switches.iter().any(|s| s.direction == Direction::ReducedToFull && s.cycle > f))
        .map(|f| {
            format!("the fault in cycle {f} (a reduced cycle) is never declared: no reduced → full switch after it")
        })
        .collect()
}

/// How `switches` differ from the reference run's more than allowed: the same directions in the same order;
/// each reduced → full switch no later than the reference's (a fault is declared at least as soon as at 1 Hz)
/// and after the fault it declares (the i-th fault for the i-th such switch: earlier would be a false alarm);
/// each return to reduced at most [`RETURN_LATE_CYCLES`] later than the reference's (earlier is fine).
pub fn switch_problems(switches: &[SwitchAt], reference: &[SwitchAt], fault_cycles: &[u64]) -> Vec<String> {
    let directions = |s: &[SwitchAt]| s.iter().map(|s| s.direction).collect::<Vec<_>>();
    if directions(switches) != directions(reference) {
        return vec![format!("switches {switches:?} do not follow the 1 Hz run's {reference:?}")];
    }
    let mut problems = Vec::new();
    let mut detections = 0;
    for (s, r) in switches.iter().zip(reference) {
        match s.direction {
            Direction::ReducedToFull => {
                let fault = fault_cycles.get(detections).copied();
                detections += 1;
                if s.cycle > r.cycle {
                    problems
                        .push(format!("reduced → full in cycle {}, later than at 1 Hz (cycle {})", s.cycle, r.cycle));
                }
                if let Some(f) = fault.filter(|&f| s.cycle <= f) {
                    problems.push(format!("reduced → full in cycle {}, before the fault of cycle {f} acted", s.cycle));
                }
            }
            Direction::FullToReduced if s.cycle > r.cycle + RETURN_LATE_CYCLES => problems.push(format!(
                "full → reduced in cycle {}, more than {RETURN_LATE_CYCLES} cycles after the 1 Hz run's (cycle {})",
                s.cycle, r.cycle
            )),
            Direction::FullToReduced => {}
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(cycle: u64, direction: Direction) -> SwitchAt {
        SwitchAt { cycle, direction }
    }

    const DAY: [SwitchAt; 3] = [
        SwitchAt { cycle: 3, direction: Direction::FullToReduced },
        SwitchAt { cycle: 13, direction: Direction::ReducedToFull },
        SwitchAt { cycle: 15, direction: Direction::FullToReduced },
    ];

    /// The reference day's pattern, with what may move and what may not.
    #[test]
    fn switches_follow_the_reference_within_what_is_allowed() {
        use Direction::*;
        let faults = [12];
        assert!(switch_problems(&DAY, &DAY, &faults).is_empty());
        let later_returns = [at(5, FullToReduced), at(12 + 1, ReducedToFull), at(17, FullToReduced)];
        assert!(switch_problems(&later_returns, &DAY, &faults).is_empty());
        let late_detection = [at(3, FullToReduced), at(14, ReducedToFull), at(16, FullToReduced)];
        assert_eq!(switch_problems(&late_detection, &DAY, &faults).len(), 1);
        let false_alarm = [at(3, FullToReduced), at(12, ReducedToFull), at(15, FullToReduced)];
        assert!(switch_problems(&false_alarm, &DAY, &faults)[0].contains("before the fault"));
        let too_late = [at(6, FullToReduced), at(13, ReducedToFull), at(15, FullToReduced)];
        assert_eq!(switch_problems(&too_late, &DAY, &faults).len(), 1);
        let extra = [at(3, FullToReduced), at(8, ReducedToFull), at(10, FullToReduced), at(13, ReducedToFull)];
        assert!(switch_problems(&extra, &DAY, &faults)[0].contains("do not follow"));
        assert!(switch_problems(&[], &DAY, &faults)[0].contains("do not follow"));
    }

    fn summary(sigma_f3: Option<f64>, rms: (f64, f64)) -> SummaryView {
        let cycle = |index, mode| CycleView {
            index,
            mode,
            sigma: [("initial_velocity_mps".to_string(), if index == 1 { sigma_f3 } else { Some(0.1) })].into(),
        };
        SummaryView {
            complete: true,
            samples: SampleView { nav: 300, lost: 0, nav_missing: 0 },
            cycles: vec![cycle(0, Mode::Full), cycle(1, Mode::Reduced), cycle(2, Mode::Full)],
            switches: vec![
                SwitchView { cycle: 1, from: Mode::Full, to: Mode::Reduced },
                SwitchView { cycle: 2, from: Mode::Reduced, to: Mode::Full },
            ],
            nav_error: Some(NavErrorView {
                uncompensated: PositionRms { position_rms_m: rms.0 },
                compensated: PositionRms { position_rms_m: rms.1 },
            }),
        }
    }

    /// Each condition alone makes the loop open, and says why.
    #[test]
    fn the_verdict_names_what_failed() {
        let expect = LoopExpectation { cycles: 3, fault_cycles: &[1], reference: None };
        let good = judge(&summary(Some(0.1), (1000.0, 30.0)), None, &expect);
        assert!(good.loop_closed, "{:?}", good.problems);
        assert_eq!(good.switches, [at(1, Direction::FullToReduced), at(2, Direction::ReducedToFull)]);
        let unsolved = judge(&summary(None, (1000.0, 30.0)), None, &expect);
        assert_eq!((unsolved.loop_closed, unsolved.cycles_without_solution), (false, 1));
        let missing = judge(&summary(Some(0.1), (1000.0, 30.0)), None, &LoopExpectation { cycles: 4, ..expect });
        assert_eq!(missing.cycles_without_solution, 1);
        let uncompensated = judge(&summary(Some(0.1), (1000.0, 900.0)), None, &expect);
        assert!(uncompensated.problems[0].contains("not 10 times below"), "{:?}", uncompensated.problems);
        let undetected =
            judge(&summary(Some(0.1), (1000.0, 30.0)), None, &LoopExpectation { fault_cycles: &[2], ..expect });
        assert!(undetected.loop_closed, "a fault in a full cycle needs no declaration");
        let mut no_switch = summary(Some(0.1), (1000.0, 30.0));
        no_switch.switches.pop();
        let undeclared = judge(&no_switch, None, &expect);
        assert!(undeclared.problems[0].contains("never declared"), "{:?}", undeclared.problems);
    }
}
