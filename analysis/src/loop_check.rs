//! Whether the estimation loop closed: `summary.loop_warnings` ([`loop_warnings`]) and `summary.prior_resets`
//! ([`prior_resets`]) from the estimates and mode commands the recorder received, each first occurrence's reason
//! rebuilt from the payloads (the types are crate `records`', which the launcher reads them back with).
//!
//! Per cycle j (one estimate each, in cycle order):
//! - without a solution: `solve_status` is not solved (the compensation stayed as it was);
//! - a mode command refused: `mode_refused` is set (the refused command is the one the estimate names in
//!   `mode_command_seq`);
//! - not answered: no mode command has `decided_at_cycle` = j. The supervisor answers every estimate, in a
//!   pinned mode too (a restatement), so this holds in every mode. The newest cycle received is not judged: its
//!   answer may still have been on its way when the recorder stopped, and the run's last one governs no cycle.
//!   A recorder restarted in the run may count the cycles whose answer came while no recorder ran;
//! - decided without a solution: a mode command decided on j while j has no solution.

use std::collections::BTreeMap;

use model::{MeasurementKind, Param, ParamSet};
use protocol::payloads::{
    Estimate, ModeCommand, SOLVE_STATUS_NO_MEASUREMENTS, SOLVE_STATUS_NOTHING_OBSERVABLE, SOLVE_STATUS_OTHER,
    SOLVE_STATUS_SOLVED, SOLVE_STATUS_UNOBSERVABLE,
};
use records::{LoopWarnings, PriorResets};

use records::cycles::mode_name;

/// The loop warnings of a run's estimates (by cycle) and mode commands (by `seq`), see the module docs.
pub fn loop_warnings(estimates: &BTreeMap<u64, Estimate>, commands: &BTreeMap<u64, ModeCommand>) -> LoopWarnings {
    // The first command (lowest seq) decided on each cycle.
    let mut decided: BTreeMap<u64, &ModeCommand> = BTreeMap::new();
    for c in commands.values() {
        decided.entry(c.decided_at_cycle).or_insert(c);
    }
    let newest = estimates.keys().next_back().copied();
    let mut w = LoopWarnings { cycles: estimates.len() as u64, ..LoopWarnings::default() };
    for e in estimates.values() {
        let solved = e.solve_status == SOLVE_STATUS_SOLVED;
        if solved {
            w.cycles_solved += 1;
        } else {
            w.without_solution.add(e.cycle, || no_solution_reason(e));
        }
        if e.mode_refused != 0 {
            w.mode_refused.add(e.cycle, || refused_reason(e, commands));
        }
        match decided.get(&e.cycle) {
            None if Some(e.cycle) != newest => w.unanswered.add(e.cycle, || unanswered_reason(e)),
            Some(command) if !solved => w.decided_without_solution.add(e.cycle, || decided_reason(command)),
            _ => {}
        }
    }
    w
}

/// The cycles solved with the scenario's prior because their data contradicted the carried one.
pub fn prior_resets(estimates: &BTreeMap<u64, Estimate>) -> PriorResets {
    let cycles: Vec<u64> = estimates.values().filter(|e| e.prior_reset != 0).map(|e| e.cycle).collect();
    PriorResets { count: cycles.len() as u64, first_cycle: cycles.first().copied() }
}

/// Why estimate `e` has no solution, from its `solve_status` and the fields that go with it.
pub fn no_solution_reason(e: &Estimate) -> String {
    match e.solve_status {
        SOLVE_STATUS_NO_MEASUREMENTS => "no measurement was accepted in the cycle".to_string(),
        SOLVE_STATUS_UNOBSERVABLE => unobservable_reason(e),
        SOLVE_STATUS_NOTHING_OBSERVABLE => format!(
            "the meters in use ({}) determine none of the {} mode's parameters",
            meter_names(e.meters_in_use),
            mode_name(e.mode)
        ),
        SOLVE_STATUS_OTHER => "the estimator could not solve the cycle (its log names why)".to_string(),
        other => format!("solve status {other}, which this recorder does not know"),
    }
}

/// `the measurements determine only R of N parameters; unobservable combinations: (…); (…)` from `rank`, the
/// active set and the `unobservable` weights; without combinations, the measurements against the parameters.
fn unobservable_reason(e: &Estimate) -> String {
    let need = e.active_mask.count_ones();
    let combinations: Vec<String> = e.unobservable_combinations().map(|c| format!("({})", describe(c))).collect();
    if combinations.is_empty() {
        return if e.n_measurements < u64::from(need) {
            format!("too few measurements for {need} parameters: {} accepted", e.n_measurements)
        } else {
            format!("the measurements determine only {} of {need} parameters", e.rank)
        };
    }
    format!(
        "the measurements determine only {} of {need} parameters; unobservable combinations: {}",
        e.rank,
        combinations.join("; ")
    )
}

/// One combination as `initial_tilt_rad = 1·δ, initial_position_m = 6371000·δ` (its non-zero weights).
fn describe(weights: &[f64]) -> String {
    Param::ALL
        .iter()
        .filter(|p| weights[p.index()] != 0.0)
        .map(|p| format!("{p} = {}·δ", weight(weights[p.index()])))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A weight as a short number: between 1e-3 and 1e7 with at most five decimals (fewer from 10 on, trailing
/// zeros dropped), else in exponent form with six significant digits.
fn weight(w: f64) -> String {
    if (1e-3..1e7).contains(&w.abs()) {
        let digits = 5usize.saturating_sub(w.abs().log10().floor().max(0.0) as usize);
        let text = format!("{w:.digits$}");
        if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_string() } else { text }
    } else {
        format!("{w:.5e}")
    }
}

/// The meters of a `meters_in_use` mask by name, `none` for none.
fn meter_names(mask: u8) -> String {
    let names: Vec<&str> =
        MeasurementKind::ALL.into_iter().filter(|k| mask & (1 << k.index()) != 0).map(MeasurementKind::name).collect();
    if names.is_empty() { "none".to_string() } else { names.join(", ") }
}

fn refused_reason(e: &Estimate, commands: &BTreeMap<u64, ModeCommand>) -> String {
    let seq = e.mode_command_seq;
    let stayed = format!("the cycle was estimated in {} mode (the estimator's log names why)", mode_name(e.mode));
    match commands.get(&seq).filter(|_| seq != 0) {
        Some(c) => format!(
            "mode command {seq} ({} mode: {}; decided at cycle {}) refused: {stayed}",
            mode_name(c.mode),
            ParamSet::from_mask(c.active_mask).names().join(", "),
            c.decided_at_cycle
        ),
        None => format!("mode command {seq} (not received by the recorder) refused: {stayed}"),
    }
}

fn unanswered_reason(e: &Estimate) -> String {
    format!(
        "no mode command was decided on the estimate of this cycle ({} mode): the next cycle began without the \
         supervisor's decision",
        mode_name(e.mode)
    )
}

fn decided_reason(c: &ModeCommand) -> String {
    let how = if c.reason_code == 0 { "restated" } else { "commanded" };
    format!(
        "mode command {} ({} mode {how}) was decided on an estimate without a solution (σ = ∞: nothing to test)",
        c.seq,
        mode_name(c.mode)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    use model::Mode;
    use protocol::payloads::PARAM_COUNT;
    use records_fixtures::estimate;

    fn by_cycle(estimates: impl IntoIterator<Item = Estimate>) -> BTreeMap<u64, Estimate> {
        estimates.into_iter().map(|e| (e.cycle, e)).collect()
    }

    fn by_seq(commands: impl IntoIterator<Item = ModeCommand>) -> BTreeMap<u64, ModeCommand> {
        commands.into_iter().map(|c| (c.seq, c)).collect()
    }

    /// The supervisor's answer to cycle `cycle` (restating full mode).
    fn answer(seq: u64, cycle: u64) -> ModeCommand {
        ModeCommand { seq, decided_at_cycle: cycle, ..ModeCommand::default() }
    }

    fn unsolved(cycle: u64, status: u8) -> Estimate {
        Estimate { solve_status: status, sigma: [f64::INFINITY; PARAM_COUNT], ..estimate(cycle, Mode::Full, cycle) }
    }

    /// A normal run: every cycle solved and answered: nothing to warn about, no line.
    #[test]
    fn a_closed_loop_has_no_warning() {
        let estimates = by_cycle((0..5).map(|k| estimate(k, Mode::Full, k)));
        let w = loop_warnings(&estimates, &by_seq((0..5).map(|k| answer(k + 1, k))));
        assert_eq!((w.cycles, w.cycles_solved), (5, 5));
        assert!(!w.any() && w.lines().is_empty(), "{w:?}");
        assert_eq!(prior_resets(&estimates), PriorResets { count: 0, first_cycle: None });
    }

    /// The user's run: 24 cycles, none solved, each answered by a restatement: the loop never closed, 24 cycles
    /// without a solution with the first one's reason, 24 decisions taken on them.
    #[test]
    fn a_run_without_any_solution_never_closed() {
        let estimates = by_cycle((0..24).map(|k| unsolved(k, SOLVE_STATUS_NO_MEASUREMENTS)));
        let w = loop_warnings(&estimates, &by_seq((0..24).map(|k| answer(k + 1, k))));
        assert!(w.never_closed());
        assert_eq!((w.without_solution.count, w.decided_without_solution.count, w.unanswered.count), (24, 24, 0));
        assert_eq!(
            w.lines()[0],
            "24 of 24 cycles without a solution, compensation unchanged (first: cycle 0: no measurement was \
             accepted in the cycle)"
        );
        assert_eq!(
            w.lines()[1],
            "24 decisions taken on an estimate without a solution (first: cycle 0: mode command 1 (full mode \
             restated) was decided on an estimate without a solution (σ = ∞: nothing to test))"
        );
    }

    /// The reason of an unobservable cycle names the rank, the active count and each combination's non-zero
    /// weights by parameter name.
    #[test]
    fn an_unobservable_cycle_names_its_combinations() {
        let mut e = unsolved(3, SOLVE_STATUS_UNOBSERVABLE);
        e.mode = Mode::Reduced.wire();
        e.active_mask = ParamSet::REDUCED_DEFAULT.mask();
        e.rank = 2;
        e.n_unobservable = 1;
        e.unobservable[Param::InitialTilt.index()] = 1.0;
        e.unobservable[Param::InitialPosition.index()] = 6_371_000.0;
        e.unobservable[PARAM_COUNT + Param::AccelBias.index()] = 9.80665; // beyond n_unobservable: not shown
        assert_eq!(
            no_solution_reason(&e),
            "the measurements determine only 2 of 3 parameters; unobservable combinations: (initial_tilt_rad = \
             1·δ, initial_position_m = 6371000·δ)"
        );
        e.n_unobservable = 2;
        e.unobservable[PARAM_COUNT + Param::GyroDrift.index()] = -1.5e-7;
        assert!(
            no_solution_reason(&e).ends_with("; (accel_bias_mps2 = 9.80665·δ, gyro_drift_radps = -1.50000e-7·δ)"),
            "{}",
            no_solution_reason(&e)
        );
        let few = Estimate { n_unobservable: 0, n_measurements: 2, ..e };
        assert_eq!(no_solution_reason(&few), "too few measurements for 3 parameters: 2 accepted");
        let nothing = Estimate { solve_status: SOLVE_STATUS_NOTHING_OBSERVABLE, meters_in_use: 0b010, ..e };
        assert_eq!(
            no_solution_reason(&nothing),
            "the meters in use (angle) determine none of the reduced mode's parameters"
        );
        assert!(no_solution_reason(&Estimate { solve_status: 9, ..e }).contains("solve status 9"));
    }

    /// A refused command is named with its mode, parameters and cycle; cycles 2 and 3 get no answer (cycle 5,
    /// the newest, is not judged); a prior reset is counted, not warned about.
    #[test]
    fn refusals_missing_answers_and_prior_resets() {
        let mut estimates = by_cycle((0..6).map(|k| estimate(k, Mode::Full, 0)));
        let reduced = ModeCommand {
            seq: 2,
            mode: Mode::Reduced.wire(),
            active_mask: ParamSet::REDUCED_DEFAULT.mask(),
            decided_at_cycle: 1,
            reason_code: 2,
            ..ModeCommand::default()
        };
        let commands = by_seq([answer(1, 0), reduced, answer(3, 4)]);
        for k in [2, 4] {
            let e = estimates.get_mut(&k).unwrap();
            e.mode_refused = 1;
            e.mode_command_seq = if k == 2 { 2 } else { 7 };
        }
        estimates.get_mut(&3).unwrap().prior_reset = 1;
        estimates.get_mut(&5).unwrap().prior_reset = 1;
        let w = loop_warnings(&estimates, &commands);
        assert_eq!((w.cycles_solved, w.mode_refused.count, w.unanswered.count), (6, 2, 2));
        let refused = w.mode_refused.first.as_ref().unwrap();
        assert_eq!(refused.cycle, 2);
        assert_eq!(
            refused.reason,
            "mode command 2 (reduced mode: initial_velocity_mps, initial_tilt_rad, initial_position_m; decided at \
             cycle 1) refused: the cycle was estimated in full mode (the estimator's log names why)"
        );
        assert_eq!(w.unanswered.first.as_ref().map(|o| o.cycle), Some(2));
        assert_eq!(w.lines().len(), 2, "{:?}", w.lines());
        assert!(w.lines()[1].starts_with("2 cycles the supervisor did not answer (first: cycle 2: no mode command"));
        assert_eq!(prior_resets(&estimates), PriorResets { count: 2, first_cycle: Some(3) });
        let unknown = loop_warnings(&by_cycle([estimates[&4]]), &commands);
        assert!(
            unknown.mode_refused.first.unwrap().reason.starts_with("mode command 7 (not received by the recorder)")
        );
    }

    #[test]
    fn weights_are_short_numbers() {
        assert_eq!(weight(1.0), "1");
        assert_eq!(weight(-0.61234567), "-0.61235");
        assert_eq!(weight(9.80665), "9.80665");
        assert_eq!(weight(6_371_000.0), "6371000");
        assert_eq!(weight(1.234e-5), "1.23400e-5");
    }
}
