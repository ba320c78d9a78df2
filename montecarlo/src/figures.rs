//! The integrity figures of a study, from its days' records ([`RunRecord`]) and the scenario.
//!
//! Definitions (cycle c is decided on at its end; the decision governs cycle c + 1; a switch's `cycle` is the
//! first cycle in the new mode):
//! - A disturbance fault (`[[fault]]`) acts first in cycle k = ⌊at_s / cycle_s⌋. It is **detected** by the first
//!   reduced → full switch after k, at cycle d ≤ the next fault's cycle; time to detect d − k cycles (1 is the
//!   earliest the lock-step allows). A fault that finds the loop in full mode needs no detection (the full form
//!   re-estimates every disturbance): counted as `in_full_mode`, not as missed.
//! - A reduced → full switch that detects no fault is a **false switch**. The trials are the reduced cycles
//!   decided on while no fault is pending (acted and not yet detected): each could have given one.
//!   False switches per hour = the rate per trial × 3600 / cycle_s, with the trial's interval scaled alike.
//! - A meter fault (`[[meter_fault]]`) of meter m acting first in cycle k is **caught** by the first
//!   `excluded` or `reweighted` event of m at a cycle ≥ k; time to catch in cycles (0: in the cycle it began).
//!   Any other `excluded`/`reweighted` event is a **false meter event**; the trials are the (cycle, meter)
//!   pairs before that meter's first fault.

use scenario::Scenario;
use serde::{Deserialize, Serialize};

use crate::interval::{Percentiles, Proportion};
use crate::record::{RunRecord, is_declaration, is_meter_alarm};
use model::Mode;

/// One `[[fault]]`'s figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultFigures {
    /// The parameter's SI name, the step and the ramp rate, as in the scenario.
    pub param: String,
    pub at_s: f64,
    pub step: f64,
    pub ramp_per_s: f64,
    /// The cycle it acts first in.
    pub cycle: u64,
    /// Detected among the days on which it found the loop in reduced mode.
    pub detection: Proportion,
    pub missed: u64,
    /// Days on which it found the loop in full mode.
    pub in_full_mode: u64,
    /// Time to detect [cycles] over the days that detected it.
    pub time_to_detect_cycles: Percentiles,
}

/// One `[[meter_fault]]`'s figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeterFaultFigures {
    pub meter: String,
    pub kind: String,
    pub at_s: f64,
    pub cycle: u64,
    pub caught: Proportion,
    pub missed: u64,
    /// Time to catch [cycles] (0: in the cycle it began).
    pub time_to_catch_cycles: Percentiles,
}

/// False alarms: a proportion per trial and its rate per hour of operation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FalseAlarms {
    pub per_trial: Proportion,
    pub per_hour: f64,
    pub per_hour_lower_95: f64,
    pub per_hour_upper_95: f64,
    /// Per 1 000 h.
    pub per_1000_h: f64,
    pub per_1000_h_upper_95: f64,
}

impl FalseAlarms {
    fn of(count: u64, trials: u64, trial_s: f64) -> FalseAlarms {
        let per_trial = Proportion::of(count, trials);
        let per_hour = |p: f64| p * 3600.0 / trial_s;
        FalseAlarms {
            per_trial,
            per_hour: per_hour(per_trial.estimate),
            per_hour_lower_95: per_hour(per_trial.lower_95),
            per_hour_upper_95: per_hour(per_trial.upper_95),
            per_1000_h: 1000.0 * per_hour(per_trial.estimate),
            per_1000_h_upper_95: 1000.0 * per_hour(per_trial.upper_95),
        }
    }
}

/// The figures of a study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    pub runs: u64,
    pub cycle_s: f64,
    /// False reduced → full switches (see the module doc).
    pub false_switches: FalseAlarms,
    pub faults: Vec<FaultFigures>,
    /// False `excluded`/`reweighted` meter events per (cycle, meter).
    pub false_meter_events: FalseAlarms,
    pub meter_faults: Vec<MeterFaultFigures>,
    pub compensated_rms_m: Percentiles,
    pub uncompensated_rms_m: Percentiles,
    pub cycles_without_solution: u64,
}

/// The cycle a time falls in.
fn cycle_of(at_s: f64, cycle_s: f64) -> u64 {
    (at_s / cycle_s).floor() as u64
}

/// What one day did with the disturbance faults: per fault its detection cycle, or `None` (missed), or the
/// marker that it found the loop in full mode; and its false switches and trials.
struct DayFaults {
    detections: Vec<Detection>,
    false_switches: u64,
    trials: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Detection {
    At(u64),
    Missed,
    InFullMode,
}

fn day_faults(run: &RunRecord, fault_cycles: &[u64], cycles: u64) -> DayFaults {
    let mut detections = Vec::with_capacity(fault_cycles.len());
    let mut used = vec![false; run.switches.len()];
    for (i, &k) in fault_cycles.iter().enumerate() {
        let next = fault_cycles.get(i + 1).copied().unwrap_or(u64::MAX);
        if run.mode(k) != Some(Mode::Reduced) {
            detections.push(Detection::InFullMode);
            continue;
        }
        let found = run
            .switches
            .iter()
            .enumerate()
            .find(|(j, s)| !used[*j] && is_declaration(s) && s.cycle > k && s.cycle <= next);
        detections.push(match found {
            Some((j, s)) => {
                used[j] = true;
                Detection::At(s.cycle)
            }
            None => Detection::Missed,
        });
    }
    let false_switches = run.switches.iter().zip(&used).filter(|(s, used)| !**used && is_declaration(s)).count() as u64;
    let pending = |c: u64| {
        fault_cycles.iter().zip(&detections).any(|(&k, d)| match d {
            Detection::At(at) => k <= c && c < *at,
            Detection::Missed => k <= c,
            Detection::InFullMode => false,
        })
    };
    let trials = (0..cycles).filter(|&c| run.mode(c) == Some(Mode::Reduced) && !pending(c)).count() as u64;
    DayFaults { detections, false_switches, trials }
}

/// A `[[fault]]` of either model kind: the disturbance's name and the fault's size.
struct DisturbanceFault {
    param: &'static str,
    at_s: f64,
    step: f64,
    ramp_per_s: f64,
}

/// The scenario's `[[fault]]` entries, whatever its model kind.
fn disturbance_faults(scenario: &Scenario) -> Vec<DisturbanceFault> {
    match scenario.model().local_level() {
        None => scenario
            .faults()
            .iter()
            .map(|f| DisturbanceFault { param: f.param.name(), at_s: f.at_s, step: f.step, ramp_per_s: f.ramp_per_s })
            .collect(),
        Some(ll) => ll
            .faults()
            .iter()
            .map(|f| DisturbanceFault { param: f.param.name(), at_s: f.at_s, step: f.step, ramp_per_s: f.ramp_per_s })
            .collect(),
    }
}

impl Figures {
    /// The figures of `runs`, days of `scenario`.
    pub fn of(scenario: &Scenario, runs: &[RunRecord]) -> Figures {
        let cycle_s = scenario.run().cycle_s;
        let cycles = scenario.cycle_count();
        let disturbance_faults = disturbance_faults(scenario);
        let fault_cycles: Vec<u64> = disturbance_faults.iter().map(|f| cycle_of(f.at_s, cycle_s)).collect();
        let days: Vec<DayFaults> = runs.iter().map(|r| day_faults(r, &fault_cycles, cycles)).collect();
        let faults = disturbance_faults
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let k = fault_cycles[i];
                let of = |want: fn(&Detection) -> bool| days.iter().filter(|d| want(&d.detections[i])).count() as u64;
                let detected = of(|d| matches!(d, Detection::At(_)));
                let missed = of(|d| *d == Detection::Missed);
                let times: Vec<f64> = days
                    .iter()
                    .filter_map(|d| if let Detection::At(at) = d.detections[i] { Some((at - k) as f64) } else { None })
                    .collect();
                FaultFigures {
                    param: f.param.into(),
                    at_s: f.at_s,
                    step: f.step,
                    ramp_per_s: f.ramp_per_s,
                    cycle: k,
                    detection: Proportion::of(detected, detected + missed),
                    missed,
                    in_full_mode: of(|d| *d == Detection::InFullMode),
                    time_to_detect_cycles: Percentiles::of(&times),
                }
            })
            .collect();
        let (false_count, trials) = days.iter().fold((0, 0), |(x, n), d| (x + d.false_switches, n + d.trials));
        let (meter_faults, false_meter_events) = meter_figures(scenario, runs);
        let rms = |pick: fn(&RunRecord) -> f64| Percentiles::of(&runs.iter().map(pick).collect::<Vec<_>>());
        Figures {
            runs: runs.len() as u64,
            cycle_s,
            false_switches: FalseAlarms::of(false_count, trials, cycle_s),
            faults,
            false_meter_events,
            meter_faults,
            compensated_rms_m: rms(|r| r.position_rms_m.compensated),
            uncompensated_rms_m: rms(|r| r.position_rms_m.uncompensated),
            cycles_without_solution: runs.iter().map(|r| r.cycles_without_solution).sum(),
        }
    }
}

/// The meter faults' figures and the false meter events (see the module doc).
fn meter_figures(scenario: &Scenario, runs: &[RunRecord]) -> (Vec<MeterFaultFigures>, FalseAlarms) {
    let cycle_s = scenario.run().cycle_s;
    let cycles = scenario.cycle_count();
    let alarm = is_meter_alarm;
    let figures = scenario
        .meter_faults()
        .iter()
        .map(|f| {
            let k = cycle_of(f.at_s, cycle_s);
            let meter = f.meter.name();
            let times: Vec<f64> = runs
                .iter()
                .filter_map(|r| {
                    r.meter_events
                        .iter()
                        .find(|e| alarm(e) && e.meter == meter && e.cycle >= k)
                        .map(|e| (e.cycle - k) as f64)
                })
                .collect();
            let caught = times.len() as u64;
            MeterFaultFigures {
                meter: meter.into(),
                kind: f.kind.name().into(),
                at_s: f.at_s,
                cycle: k,
                caught: Proportion::of(caught, runs.len() as u64),
                missed: runs.len() as u64 - caught,
                time_to_catch_cycles: Percentiles::of(&times),
            }
        })
        .collect();
    let first_fault = |meter: &str| {
        scenario.meter_faults().iter().filter(|f| f.meter.name() == meter).map(|f| cycle_of(f.at_s, cycle_s)).min()
    };
    let meters = model::MeasurementKind::ALL.map(|m| (m.name(), first_fault(m.name()).unwrap_or(cycles).min(cycles)));
    // The local-level loop has no meter tests yet: no trials, rather than trials that could not fail.
    let tested = scenario.model().local_level().is_none();
    let trials_per_day: u64 = if tested { meters.iter().map(|(_, until)| until).sum() } else { 0 };
    let false_events: u64 = runs
        .iter()
        .flat_map(|r| &r.meter_events)
        .filter(|e| alarm(e) && meters.iter().any(|(m, until)| *m == e.meter && e.cycle < *until))
        .count() as u64;
    (figures, FalseAlarms::of(false_events, trials_per_day * runs.len() as u64, cycle_s))
}

/// The figures as text, a line each.
pub fn text(f: &Figures) -> String {
    let mut out = format!("days: {}; cycles without a solution: {}\n", f.runs, f.cycles_without_solution);
    let alarms = |name: &str, a: &FalseAlarms| {
        format!(
            "{name}: {} in {} trials; {:.3} per 1000 h (95 %: {:.3} .. {:.3})\n",
            a.per_trial.count,
            a.per_trial.trials,
            a.per_1000_h,
            1000.0 * a.per_hour_lower_95,
            a.per_1000_h_upper_95
        )
    };
    out.push_str(&alarms("false switches", &f.false_switches));
    for x in &f.faults {
        let t = &x.time_to_detect_cycles;
        out.push_str(&format!(
            "fault {} step {:e} ramp {:e}/s at {} s (cycle {}): detected {} of {} ({:.4}, 95 %: {:.4} .. {:.4}); \
             in full mode {}; time to detect [cycles] p50 {} p90 {} p99 {} max {}\n",
            x.param,
            x.step,
            x.ramp_per_s,
            x.at_s,
            x.cycle,
            x.detection.count,
            x.detection.trials,
            x.detection.estimate,
            x.detection.lower_95,
            x.detection.upper_95,
            x.in_full_mode,
            t.p50,
            t.p90,
            t.p99,
            t.max
        ));
    }
    out.push_str(&alarms("false meter events", &f.false_meter_events));
    for m in &f.meter_faults {
        let t = &m.time_to_catch_cycles;
        out.push_str(&format!(
            "meter fault {} {} at {} s (cycle {}): caught {} of {}; time to catch [cycles] p50 {} p90 {} max {}\n",
            m.meter, m.kind, m.at_s, m.cycle, m.caught.count, m.caught.trials, t.p50, t.p90, t.max
        ));
    }
    let (c, u) = (&f.compensated_rms_m, &f.uncompensated_rms_m);
    out.push_str(&format!(
        "position RMS [m]: compensated mean {:.3} p50 {:.3} p90 {:.3} max {:.3}; uncompensated mean {:.3}",
        c.mean, c.p50, c.p90, c.max, u.mean
    ));
    out
}
