//! The mode policy as a state machine (`supervisor::policy`): what it must do cycle by cycle.

use model::{Param, ParamSet};
use scenario::SprtSettings;
use supervisor::ConfigError;
use supervisor::policy::{CycleResult, Decision, Mode, ParamEstimate, Policy, PolicyError};
use supervisor::sprt::Verdict;

/// Reduced-form σ for a 3600 s cycle (`model.md`): f3 m/s, f4 rad, f5 m (1.4e-7 rad · R).
const SIGMA_F3: f64 = 7.5e-4;
const SIGMA_F4: f64 = 9.2e-8;
const SIGMA_F5: f64 = 0.89;

fn reduced(cycle: u64, f3: f64, f4: f64, f5: f64) -> CycleResult {
    let est = |param, estimate, sigma| ParamEstimate { param, estimate, sigma };
    CycleResult {
        cycle,
        mode: Mode::Reduced,
        estimates: vec![
            est(Param::InitialVelocity, f3 * SIGMA_F3, SIGMA_F3),
            est(Param::InitialTilt, f4 * SIGMA_F4, SIGMA_F4),
            est(Param::InitialPosition, f5 * SIGMA_F5, SIGMA_F5),
        ],
    }
}

/// A full cycle with every estimate at `ratio[i]`·σ_i (σ_i = 1 in SI for simplicity).
fn full(cycle: u64, ratios: [f64; 8]) -> CycleResult {
    let estimates = Param::ALL
        .iter()
        .zip(ratios)
        .map(|(&param, r)| ParamEstimate { param, estimate: r * 2.0, sigma: 2.0 })
        .collect();
    CycleResult { cycle, mode: Mode::Full, estimates }
}

fn policy(mode: Mode) -> Policy {
    Policy::new(SprtSettings::default(), ParamSet::REDUCED_DEFAULT, mode).unwrap()
}

/// A large bias in one monitored parameter switches reduced → full in its cycle; the record names the
/// parameter, gives Λ and both thresholds, and asks the full form to forget its carried prior.
#[test]
fn large_bias_in_one_monitored_parameter_switches_to_full_naming_it() {
    let mut p = policy(Mode::Reduced);
    for cycle in 0..5 {
        let r = p.step(&reduced(cycle, 0.3, -0.5, 1.0)).unwrap();
        assert_eq!(r.decision, Decision::Stay, "{r:?}");
        assert!(!r.forget_carried_prior);
    }
    let r = p.step(&reduced(5, 0.2, 12.0, -0.4)).unwrap();
    assert_eq!(r.decision, Decision::SwitchToFull, "{r:?}");
    assert_eq!(r.parameter, Some(Param::InitialTilt));
    assert_eq!((r.command, r.forget_carried_prior), (Mode::Full, true));
    let th = p.tests()[0].sprt.thresholds();
    assert_eq!((r.lower_threshold, r.upper_threshold), (Some(th.ln_lower), Some(th.ln_upper)));
    assert!(r.statistic.unwrap() >= th.ln_upper);
    assert!(r.reason.contains("initial_tilt_rad") && r.reason.contains("positive"), "{}", r.reason);
    // Thresholds of the two-sided default: α/2 = 5e-4 per side, β = 1e-2.
    assert!((th.ln_upper - (0.99f64 / 5e-4).ln()).abs() < 1e-12);
}

/// A negative bias switches too (two-sided default), and the reason says so.
#[test]
fn negative_bias_switches_to_full() {
    let mut p = policy(Mode::Reduced);
    let r = p.step(&reduced(0, -9.0, 0.0, 0.0)).unwrap();
    assert_eq!((r.decision, r.parameter), (Decision::SwitchToFull, Some(Param::InitialVelocity)));
    assert!(r.reason.contains("negative"), "{}", r.reason);
}

/// The one-sided (seed's) test does not see a negative bias: it accepts H0 and stays.
#[test]
fn one_sided_config_ignores_negative_bias() {
    let config = SprtSettings { one_sided: true, ..SprtSettings::default() };
    let mut p = Policy::new(config, ParamSet::REDUCED_DEFAULT, Mode::Reduced).unwrap();
    let r = p.step(&reduced(0, -9.0, 0.0, 0.0)).unwrap();
    assert_eq!(r.decision, Decision::Stay, "{r:?}");
    assert_eq!(p.tests()[0].sprt.verdict(), Verdict::AcceptH0);
}

/// Continuous monitoring: at d = 3σ a zero estimate accepts H0 in one cycle; the next cycle starts a new test.
#[test]
fn tests_restart_after_accepting_h0() {
    let mut p = policy(Mode::Reduced);
    for cycle in 0..4 {
        let r = p.step(&reduced(cycle, 0.0, 0.0, 0.0)).unwrap();
        assert_eq!(r.decision, Decision::Stay);
        assert!(r.reason.contains("H0 accepted after 1 cycles, test restarts"), "{}", r.reason);
        for t in p.tests() {
            assert_eq!((t.sprt.verdict(), t.sprt.count(), t.sprt.completed()), (Verdict::AcceptH0, 1, cycle + 1));
        }
    }
}

/// full → reduced only after a compensated full cycle (the second consecutive one) whose estimates of the
/// dropped disturbances are each within k·σ; then the tests start afresh.
#[test]
fn returns_to_reduced_only_after_a_compensated_full_cycle_with_insignificant_dropped_estimates() {
    let mut p = policy(Mode::Reduced);
    p.step(&reduced(10, 20.0, 0.0, 0.0)).unwrap(); // → full
    // The estimator was already in cycle 11 when the command came: still reduced, not tested.
    let r = p.step(&reduced(11, 0.0, 0.0, 0.0)).unwrap();
    assert_eq!((r.decision, r.command, r.forget_carried_prior), (Decision::Stay, Mode::Full, true));
    assert!(r.reason.contains("pending"), "{}", r.reason);
    assert!(p.tests().iter().all(|t| t.sprt.count() == 0));

    // First full cycle: never returns, even with every estimate at zero (it has not been compensated yet).
    let r = p.step(&full(12, [0.0; 8])).unwrap();
    assert_eq!((r.decision, r.command, r.forget_carried_prior), (Decision::Stay, Mode::Full, false));
    assert!(r.reason.contains("first full cycle"), "{}", r.reason);
    // Second full cycle with the gyro drift still at 4σ > 3σ: stays, naming it.
    let r = p.step(&full(13, [0.5, 4.0, 9.0, 9.0, 9.0, -1.0, 0.2, 0.0])).unwrap();
    assert_eq!(r.decision, Decision::Stay);
    assert_eq!((r.parameter, r.statistic), (Some(Param::GyroDrift), Some(4.0)));
    assert_eq!((r.lower_threshold, r.upper_threshold), (Some(-3.0), Some(3.0)));
    assert!(r.reason.contains("gyro_drift_radps"), "{}", r.reason);
    // A gap in the cycles: the last full cycle seen is not the one compensated before this one.
    let r = p.step(&full(15, [0.0; 8])).unwrap();
    assert_eq!(r.decision, Decision::Stay);
    // Next consecutive full cycle, dropped estimates within 3σ (f3..f5 are not checked): return.
    let r = p.step(&full(16, [-2.9, 1.0, 50.0, -50.0, 50.0, 2.5, 0.0, -1.0])).unwrap();
    assert_eq!((r.decision, r.command), (Decision::SwitchToReduced, Mode::Reduced), "{r:?}");
    assert_eq!((r.parameter, r.statistic), (Some(Param::AccelBias), Some(-2.9)));
    assert_eq!(p.dropped().len(), 5);
    // Pending until the estimator echoes reduced; then fresh tests.
    let r = p.step(&full(17, [9.0; 8])).unwrap();
    assert_eq!((r.decision, r.command), (Decision::Stay, Mode::Reduced));
    let r = p.step(&reduced(18, 0.1, 0.0, 0.0)).unwrap();
    assert_eq!(r.decision, Decision::Stay);
    assert_eq!(p.mode(), Mode::Reduced);
    // Fresh tests: one cycle each (decisions are counted over the policy's life: cycle 10, then cycle 18).
    assert!(p.tests().iter().all(|t| t.sprt.count() == 1 && t.sprt.completed() == 2));
}

/// An estimator that starts (or restarts) in full mode without a command is followed.
#[test]
fn uncommanded_mode_change_is_followed() {
    let mut p = policy(Mode::Reduced);
    let r = p.step(&full(0, [0.0; 8])).unwrap();
    assert_eq!((r.decision, r.command), (Decision::Stay, Mode::Full));
    assert!(r.reason.contains("without a command"), "{}", r.reason);
    let r = p.step(&full(1, [0.0; 8])).unwrap();
    assert_eq!(r.decision, Decision::SwitchToReduced);
}

/// Unusable results are refused with the cycle and parameter named, and change nothing.
#[test]
fn bad_results_are_refused_without_changing_the_state() {
    let mut p = policy(Mode::Reduced);
    p.step(&reduced(0, 1.0, 1.0, 1.0)).unwrap();
    let before = p.clone();
    let mut missing = reduced(1, 0.0, 0.0, 0.0);
    missing.estimates.remove(1);
    let err = p.step(&missing).unwrap_err();
    assert_eq!(err, PolicyError::MissingEstimate { cycle: 1, mode: Mode::Reduced, param: Param::InitialTilt });
    assert!(err.to_string().contains("initial_tilt_rad"), "{err}");
    let mut nan = reduced(1, 0.0, 0.0, 0.0);
    nan.estimates[2].sigma = 0.0;
    assert!(matches!(p.step(&nan).unwrap_err(), PolicyError::BadEstimate { param: Param::InitialPosition, .. }));
    assert_eq!(p.step(&reduced(0, 0.0, 0.0, 0.0)).unwrap_err(), PolicyError::Stale { cycle: 0, last: 0 });
    assert_eq!(p, before);
}

/// The policy's state is a checkpoint: restored from JSON it decides exactly as the original.
#[test]
fn policy_round_trips_through_a_checkpoint() {
    let config = SprtSettings { d_sigma: 0.5, ..SprtSettings::default() };
    let mut p = Policy::new(config, ParamSet::REDUCED_DEFAULT, Mode::Reduced).unwrap();
    p.step(&reduced(0, 0.4, -0.3, 0.2)).unwrap();
    let text = serde_json::to_string(&p).unwrap();
    let mut restored: Policy = serde_json::from_str(&text).unwrap();
    assert_eq!(restored, p);
    let next = reduced(1, 1.1, 0.2, -0.2);
    assert_eq!(restored.step(&next).unwrap(), p.step(&next).unwrap());
    let record = serde_json::to_value(p.step(&reduced(2, 0.0, 0.0, 0.0)).unwrap()).unwrap();
    assert_eq!(record["mode_used"], "reduced");
    assert!(record["parameter"].as_str().unwrap().starts_with("initial_"), "{record}");
}

/// A monitored parameter the reduced form does not estimate is a configuration error naming the key.
#[test]
fn monitored_parameters_must_be_in_the_reduced_set() {
    let config = SprtSettings { monitored: vec![Param::GyroDrift], ..SprtSettings::default() };
    let err = Policy::new(config, ParamSet::REDUCED_DEFAULT, Mode::Full).unwrap_err();
    assert!(matches!(err, ConfigError::NotInReduced { param: Param::GyroDrift, .. }));
    assert!(err.to_string().contains("monitored") && err.to_string().contains("gyro_drift_radps"), "{err}");
}
