//! The mode policy: per-parameter sequential tests and the full ↔ reduced switching rule, as a pure state
//! machine (one cycle's result in, one [`DecisionRecord`] (crate `records`, the decision log's format) out, no IPC). Seed, "Full and reduced algorithm";
//! `model.md`, "Closing the loop".
//!
//! # reduced → full
//! In reduced mode every monitored parameter (default f3, f4, f5) feeds its own [`Sprt`] with the cycle's
//! estimate and σ. When any test accepts a1 (a systematic error of about ±2d) the policy commands full mode and
//! sets `forget_carried_prior`: a new systematic error has been declared, so the full estimator must not keep
//! the (now wrong) tight prior it carried from earlier full cycles. A test that accepts H0 restarts with the
//! next cycle (continuous monitoring).
//!
//! The σ of a reduced-form estimate must be the consider σ, which includes the propagated uncertainty of the
//! dropped, already compensated disturbances (K·P_c·Kᵀ, `model.md`); with the reduced σ alone the fault-free
//! loop switched falsely. The policy does not compute it: it uses whatever σ the estimator reports.
//!
//! # full → reduced: a k·σ check, not a sequential test
//! Every full cycle's ΔF is compensated at its end (`architecture.md`, "Cycles and compensation"). From the
//! second consecutive full cycle on (the first one after a compensated full cycle), the policy returns to reduced
//! when every disturbance the reduced form drops has |f̃_i| ≤ k·σ_i (k = `return_k_sigma`, default 3); the
//! tests then start afresh. Why this rule rather than a second SPRT:
//! - The question is different: not "is there a small bias?" but "did the compensated full estimator find
//!   anything left?", and one full cycle already measures every dropped parameter to its posterior σ.
//! - Both errors are cheap and self-correcting. Staying one cycle too long in full mode only costs precision
//!   (at k = 3 a truly compensated parameter fails with probability 0.27 %, five dropped parameters about 1.3 %
//!   per cycle). Returning too early leaves a residue that the reduced form's test sees in f3..f5 and answers
//!   with a switch back to full.
//! - Successive full estimates are not independent when the full form carries its posterior as the next prior,
//!   which the sums of an SPRT assume.
//! - A ramp that never stops keeps producing significant f2 and keeps the system in full mode, the right answer
//!   (`model.md`).
//! - A compensated full cycle that still finds a significant dropped disturbance also tells the estimator to
//!   forget the prior it carries (`forget_carried_prior` on the restated full command): the disturbance moved,
//!   so the carried posterior is wrong, and a tight wrong prior would block the re-estimation (with it kept, a
//!   4 h gyro ramp left the gyro drift thousands of σ off for the rest of a 16 h run).
//!
//! # Mode echo
//! The estimator applies a command at its next cycle boundary and echoes the mode it used. Until the echo
//! matches, results in the old mode are not tested (the record says the switch is pending and repeats the
//! command). A mode change that was not commanded (an estimator restarted in its default mode) is followed, with
//! fresh tests.

pub use model::Mode;
use model::{Param, ParamSet};
pub use records::{Decision, DecisionRecord};
use serde::{Deserialize, Serialize};

use scenario::SprtSettings;

use crate::config::ConfigError;
use crate::sprt::{Sprt, SprtSpec, Verdict};

/// One parameter's estimate f̃ (relative to the cycle's compensation) and its σ, both SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ParamEstimate {
    pub param: Param,
    pub estimate: f64,
    pub sigma: f64,
}

/// One cycle's result as the policy needs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleResult {
    pub cycle: u64,
    /// The mode the estimator used for this cycle.
    pub mode: Mode,
    /// At least the monitored parameters (reduced) or the dropped ones (full); others are ignored.
    pub estimates: Vec<ParamEstimate>,
}

/// A cycle result the policy cannot use; its state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    #[error("cycle {cycle} ({mode}): no estimate of {param}")]
    MissingEstimate { cycle: u64, mode: Mode, param: Param },
    #[error("cycle {cycle}: {param} estimate {estimate} with sigma {sigma}: need finite values and sigma > 0")]
    BadEstimate { cycle: u64, param: Param, estimate: f64, sigma: f64 },
    #[error("cycle {cycle}: not after the last cycle processed ({last})")]
    Stale { cycle: u64, last: u64 },
}

/// A monitored parameter's test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonitoredTest {
    pub param: Param,
    pub sprt: Sprt,
}

/// A command not yet echoed by the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Command {
    mode: Mode,
    forget_carried_prior: bool,
}

/// The policy's whole state (serde, for checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    config: SprtSettings,
    /// Parameters the full form estimates and the reduced form drops.
    dropped: Vec<Param>,
    tests: Vec<MonitoredTest>,
    /// The mode in effect (as last echoed, or assumed at start).
    mode: Mode,
    pending: Option<Command>,
    /// The last full cycle processed in the current run of full cycles.
    last_full_cycle: Option<u64>,
    last_cycle: Option<u64>,
}

impl Policy {
    /// A policy with `config` (validated by crate `scenario`), the reduced form's parameter set, and the mode the
    /// estimator starts in.
    pub fn new(config: SprtSettings, reduced: ParamSet, initial_mode: Mode) -> Result<Policy, ConfigError> {
        if let Some(&param) = config.monitored.iter().find(|p| !reduced.contains(**p)) {
            return Err(ConfigError::NotInReduced { param, reduced: reduced.names().join(", ") });
        }
        let tests = config
            .monitored
            .iter()
            .map(|&param| Ok(MonitoredTest { param, sprt: Sprt::new(SprtSpec::for_param(&config, param))? }))
            .collect::<Result<_, ConfigError>>()?;
        Ok(Policy {
            dropped: ParamSet::FULL.minus(reduced).iter().collect(),
            config,
            tests,
            mode: initial_mode,
            pending: None,
            last_full_cycle: None,
            last_cycle: None,
        })
    }

    pub fn config(&self) -> &SprtSettings {
        &self.config
    }

    pub fn tests(&self) -> &[MonitoredTest] {
        &self.tests
    }

    /// The mode in effect.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The mode commanded: the pending one, else the one in effect.
    pub fn command(&self) -> Mode {
        self.pending.map_or(self.mode, |c| c.mode)
    }

    /// The parameters the reduced form drops (checked by the full → reduced rule).
    pub fn dropped(&self) -> &[Param] {
        &self.dropped
    }

    /// Takes one cycle's result and decides (see the module doc). On error nothing changes.
    pub fn step(&mut self, result: &CycleResult) -> Result<DecisionRecord, PolicyError> {
        self.step_reformed(result, ParamSet::EMPTY)
    }

    /// As [`Policy::step`] for an estimator re-formed around fewer meters: the parameters in `not_estimable`
    /// (left out because the meters in use cannot determine them) are neither required nor tested — the
    /// monitored set follows the active set; their tests keep their state for when they return.
    pub fn step_reformed(
        &mut self,
        result: &CycleResult,
        not_estimable: ParamSet,
    ) -> Result<DecisionRecord, PolicyError> {
        if let Some(last) = self.last_cycle.filter(|&last| result.cycle <= last) {
            return Err(PolicyError::Stale { cycle: result.cycle, last });
        }
        // The mode the estimator was expected to continue in; a pending command counts once it is echoed.
        let expected = match self.pending {
            Some(command) if command.mode != result.mode => {
                self.last_cycle = Some(result.cycle);
                let reason = format!(
                    "estimator used {} mode in cycle {}; the switch to {} is pending (applied at its next cycle \
                     boundary)",
                    result.mode, result.cycle, command.mode
                );
                return Ok(self.record(result, Decision::Stay, reason));
            }
            Some(command) => command.mode,
            None => self.mode,
        };
        let needed: Vec<Param> = match result.mode {
            Mode::Reduced => self.tests.iter().map(|t| t.param).collect(),
            Mode::Full => self.dropped.clone(),
        };
        let needed: Vec<Param> = needed.into_iter().filter(|p| !not_estimable.contains(*p)).collect();
        let estimates = Self::lookup(result, &needed)?;
        // Checked: from here on the state changes.
        let note = if self.pending.is_none() && result.mode != self.mode {
            format!("estimator switched to {} mode without a command; following it. ", result.mode)
        } else {
            String::new()
        };
        self.pending = None;
        self.mode = result.mode;
        self.last_cycle = Some(result.cycle);
        Ok(match result.mode {
            Mode::Reduced => self.step_reduced(result, expected, &estimates, note),
            Mode::Full => self.step_full(result, expected, &estimates, note),
        })
    }

    fn record(&self, result: &CycleResult, decision: Decision, reason: String) -> DecisionRecord {
        DecisionRecord {
            cycle: result.cycle,
            mode_used: result.mode,
            decision,
            command: self.command(),
            forget_carried_prior: self.pending.is_some_and(|c| c.forget_carried_prior),
            parameter: None,
            statistic: None,
            lower_threshold: None,
            upper_threshold: None,
            reason,
        }
    }

    /// The estimates of `params`, checked, in that order.
    fn lookup(result: &CycleResult, params: &[Param]) -> Result<Vec<ParamEstimate>, PolicyError> {
        params
            .iter()
            .map(|&param| {
                let e = result
                    .estimates
                    .iter()
                    .find(|e| e.param == param)
                    .copied()
                    .ok_or(PolicyError::MissingEstimate { cycle: result.cycle, mode: result.mode, param })?;
                if e.estimate.is_finite() && e.sigma.is_finite() && e.sigma > 0.0 {
                    Ok(e)
                } else {
                    Err(PolicyError::BadEstimate { cycle: result.cycle, param, estimate: e.estimate, sigma: e.sigma })
                }
            })
            .collect()
    }

    fn restart_tests(&mut self) {
        self.tests.iter_mut().for_each(|t| t.sprt.restart());
    }

    fn step_reduced(
        &mut self,
        result: &CycleResult,
        expected: Mode,
        estimates: &[ParamEstimate],
        note: String,
    ) -> DecisionRecord {
        if expected != Mode::Reduced {
            self.restart_tests();
        }
        self.last_full_cycle = None;
        let tested = |param: Param| estimates.iter().any(|e| e.param == param);
        for test in self.tests.iter_mut() {
            if let Some(e) = estimates.iter().find(|e| e.param == test.param) {
                test.sprt.update(e.estimate, e.sigma).expect("estimate checked by lookup");
            }
        }
        if !self.tests.iter().any(|t| tested(t.param)) {
            let reason = format!("{note}no monitored parameter is estimable with the meters in use: nothing tested");
            return self.record(result, Decision::Stay, reason);
        }
        // Report the test that accepted a1 most clearly, else the one closest to accepting it.
        let closeness = |t: &MonitoredTest| {
            let h1 = matches!(t.sprt.verdict(), Verdict::AcceptH1(_));
            (h1, t.sprt.leading_side().llr / t.sprt.thresholds().ln_upper)
        };
        let lead = self
            .tests
            .iter()
            .filter(|t| tested(t.param))
            .max_by(|a, b| closeness(a).partial_cmp(&closeness(b)).expect("finite Λ"))
            .expect("monitored is not empty")
            .clone();
        let side = lead.sprt.leading_side();
        let th = lead.sprt.thresholds();
        let summary = self.tests.iter().filter(|t| tested(t.param)).map(describe_test).collect::<Vec<_>>().join("; ");
        let decision = if let Verdict::AcceptH1(sign) = lead.sprt.verdict() {
            let reason = format!(
                "{note}{}: {sign} systematic error declared (Λ = {:.3} ≥ ln A = {:.3} after {} cycles); switch to \
                 full and forget the carried prior [{summary}]",
                lead.param,
                side.llr,
                th.ln_upper,
                lead.sprt.count()
            );
            self.pending = Some(Command { mode: Mode::Full, forget_carried_prior: true });
            self.restart_tests();
            (Decision::SwitchToFull, reason)
        } else {
            (Decision::Stay, format!("{note}no systematic error declared [{summary}]"))
        };
        let mut record = self.record(result, decision.0, decision.1);
        record.parameter = Some(lead.param);
        record.statistic = Some(side.llr);
        record.lower_threshold = Some(th.ln_lower);
        record.upper_threshold = Some(th.ln_upper);
        record
    }

    fn step_full(
        &mut self,
        result: &CycleResult,
        expected: Mode,
        estimates: &[ParamEstimate],
        note: String,
    ) -> DecisionRecord {
        let k = self.config.return_k_sigma;
        let after_compensated_full =
            expected == Mode::Full && self.last_full_cycle.is_some_and(|c| c + 1 == result.cycle);
        self.last_full_cycle = Some(result.cycle);
        let worst = estimates
            .iter()
            .map(|e| (e.param, e.estimate / e.sigma))
            .max_by(|a, b| a.1.abs().partial_cmp(&b.1.abs()).expect("finite ratio"));
        let (decision, reason) = match worst {
            _ if !after_compensated_full => (
                Decision::Stay,
                format!(
                    "{note}first full cycle of this run: its estimates are compensated at its end; the return check \
                     starts with the next full cycle"
                ),
            ),
            Some((param, ratio)) if ratio.abs() > k => (
                Decision::Stay,
                format!(
                    "{note}{param} still significant after compensation: |f̃/σ| = {:.2} > k = {k}: the disturbance \
                     is changing (a ramp) or the carried prior is wrong; stay in full mode and forget the carried prior",
                    ratio.abs()
                ),
            ),
            _ => {
                self.pending = Some(Command { mode: Mode::Reduced, forget_carried_prior: false });
                self.last_full_cycle = None;
                self.restart_tests();
                let largest = worst.map_or(String::new(), |(p, r)| format!(" (largest {p}: |f̃/σ| = {:.2})", r.abs()));
                (
                    Decision::SwitchToReduced,
                    format!(
                        "{note}after a compensated full cycle every dropped estimate is within {k}σ of zero{largest}; \
                         switch to reduced with fresh tests"
                    ),
                )
            }
        };
        let mut record = self.record(result, decision, reason);
        // A compensated full cycle that still finds a significant disturbance contradicts the prior carried from
        // the previous full cycle (`model.md`, "Closing the loop": a tight, wrong prior blocks re-estimation).
        if decision == Decision::Stay && after_compensated_full {
            record.forget_carried_prior = true;
        }
        if let Some((param, ratio)) = worst {
            record.parameter = Some(param);
            record.statistic = Some(ratio);
            record.lower_threshold = Some(-k);
            record.upper_threshold = Some(k);
        }
        record
    }
}

/// "initial_velocity_mps: H0 accepted after 2 cycles, test restarts" / "initial_tilt_rad: Λ = 1.200 in
/// (−4.595, 7.590) after 1 cycles".
fn describe_test(test: &MonitoredTest) -> String {
    let (sprt, th) = (&test.sprt, test.sprt.thresholds());
    let m = sprt.count();
    match sprt.verdict() {
        Verdict::AcceptH0 => format!("{}: H0 accepted after {m} cycles, test restarts", test.param),
        Verdict::AcceptH1(side) => format!("{}: H1 ({side}) accepted after {m} cycles", test.param),
        Verdict::Continue => format!(
            "{}: Λ = {:.3} in ({:.3}, {:.3}) after {m} cycles",
            test.param,
            sprt.leading_side().llr,
            th.ln_lower,
            th.ln_upper
        ),
    }
}

#[cfg(test)]
mod reformed_tests {
    use super::*;

    /// A parameter the estimator could not estimate (re-formed around fewer meters) is neither required nor
    /// tested; the others still decide. Without `not_estimable` its absence is an error, as before.
    #[test]
    fn monitored_set_follows_the_estimated_set() {
        let mut policy = Policy::new(SprtSettings::default(), ParamSet::REDUCED_DEFAULT, Mode::Reduced).unwrap();
        let est = |param, estimate| ParamEstimate { param, estimate, sigma: 1.0 };
        let without_f5 = CycleResult {
            cycle: 0,
            mode: Mode::Reduced,
            estimates: vec![est(Param::InitialVelocity, 0.0), est(Param::InitialTilt, 0.0)],
        };
        assert!(matches!(policy.clone().step(&without_f5), Err(PolicyError::MissingEstimate { .. })));
        let f5 = ParamSet::EMPTY.with(Param::InitialPosition);
        let record = policy.step_reformed(&without_f5, f5).unwrap();
        assert_eq!(record.decision, Decision::Stay);
        let shifted = CycleResult {
            cycle: 1,
            estimates: vec![est(Param::InitialVelocity, 50.0), est(Param::InitialTilt, 0.0)],
            ..without_f5.clone()
        };
        assert_eq!(policy.step_reformed(&shifted, f5).unwrap().decision, Decision::SwitchToFull);
        let nothing = CycleResult { cycle: 2, estimates: vec![], ..without_f5 };
        assert_eq!(policy.step_reformed(&nothing, ParamSet::FULL).unwrap().decision, Decision::Stay);
    }
}
