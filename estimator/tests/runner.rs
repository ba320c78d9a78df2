//! The estimator's cycle logic without IPC: full then reduced, compensation converging on the truth.

mod common;

use common::*;
use estimator::runner::{Epoch, ModeRequest, Runner, RunnerConfig};
use model::{ErrorState, MeasurementKind, ParamSet, closed_form_state, measurement_row};
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, StandardNormal};

const TRUTH: [f64; 8] = [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.02, 1e-5, 10.0];

fn epoch(seq: u64, t_s: f64, noise: [f64; 3]) -> Epoch {
    let l = MeasurementKind::ALL.map(|k| {
        measurement_row(k, t_s).iter().zip(&TRUTH).map(|(a, f)| a * f).sum::<f64>()
            + SIGMAS[k.index()] * noise[k.index()]
    });
    Epoch { seq, t_s, ins: l, meter: [0.0; 3], sigma: SIGMAS, present: 0b111 }
}

fn true_error(t_s: f64) -> ErrorState {
    closed_form_state(
        t_s,
        TRUTH[0],
        TRUTH[1],
        &ErrorState { velocity_mps: TRUTH[2], tilt_rad: TRUTH[3], position_m: TRUTH[4] },
    )
}

/// One full cycle estimates the constants; after a reduced-mode command the following cycles run reduced;
/// the compensated position error at the end is under 100 m while the uncompensated one is kilometres.
#[test]
fn full_then_reduced_compensates_the_truth() {
    let config = RunnerConfig {
        cycle_s: 1800.0,
        prior_sigmas: example_prior_sigmas(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: ParamSet::FULL,
        sample_period_s: None,
        run_end_s: None,
        meters: Default::default(),
    };
    let mut runner = Runner::new(RunnerConfig { sample_period_s: Some(1.0), ..config });
    let mut rng = StdRng::seed_from_u64(5);
    let mut reports = Vec::new();
    for k in 0..(6 * 1800u64) {
        // The supervisor's answer to cycle 0 arrives before the first sample of cycle 1: cycle 1 runs reduced.
        if k == 1800 {
            runner.request_mode(ModeRequest {
                seq: 1,
                active_mask: ParamSet::REDUCED_DEFAULT.mask(),
                forget_prior: false,
            });
        }
        let noise = [0; 3].map(|_: i32| StandardNormal.sample(&mut rng));
        let (closed, rejected) = runner.on_epoch(&epoch(k, k as f64, noise));
        assert!(rejected.is_empty());
        reports.extend(closed);
    }
    assert_eq!(reports.len(), 6);
    assert!(reports[0].mode == model::Mode::Full && reports[0].solution.is_ok());
    for r in &reports[1..] {
        assert_eq!(r.active, ParamSet::REDUCED_DEFAULT, "cycle {}", r.cycle);
        let s = r.solution.as_ref().unwrap();
        let total = s.total_sigma();
        for p in ParamSet::REDUCED_DEFAULT.iter() {
            assert!(
                s.estimate_of(p).abs() < 5.0 * total[p.index()],
                "cycle {} {p}: {} vs σ {}",
                r.cycle,
                s.estimate_of(p),
                total[p.index()]
            );
        }
    }
    assert_eq!(reports.last().unwrap().compensation_id, 6);
    let t = 6.0 * 1800.0;
    let predicted = runner.compensation().predicted_error(t);
    let truth = true_error(t);
    assert!(truth.position_m.abs() > 2000.0, "uncompensated {}", truth.position_m);
    assert!(
        (truth.position_m - predicted.position_m).abs() < 100.0,
        "compensated error {} m",
        truth.position_m - predicted.position_m
    );
}

#[test]
fn duplicates_out_of_order_and_bad_values_are_rejected_without_effect() {
    let config = RunnerConfig {
        cycle_s: 600.0,
        prior_sigmas: example_prior_sigmas(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: ParamSet::FULL,
        sample_period_s: None,
        run_end_s: None,
        meters: Default::default(),
    };
    let mut runner = Runner::new(config);
    for k in 0..100 {
        runner.on_epoch(&epoch(k, k as f64, [0.0; 3]));
    }
    let before = runner.state().clone();
    let (_, rejected) = runner.on_epoch(&epoch(99, 99.0, [0.0; 3]));
    assert_eq!(rejected.len(), 1);
    let (_, rejected) = runner.on_epoch(&epoch(98, 50.0, [0.0; 3]));
    assert_eq!(rejected.len(), 1);
    let nan = epoch(100, f64::NAN, [0.0; 3]);
    assert_eq!(runner.on_epoch(&nan).1.len(), 1);
    assert_eq!(runner.state(), &before);
    // A NaN value drops that measurement only; the epoch's other meters are used.
    let mut nan = epoch(100, 100.0, [0.0; 3]);
    nan.ins[0] = f64::NAN;
    let (_, rejected) = runner.on_epoch(&nan);
    assert_eq!(rejected.len(), 1);
}

/// A reduced set that the meters cannot determine is refused at the boundary, and the mode stays.
#[test]
fn unobservable_mode_command_is_refused() {
    let config = RunnerConfig {
        cycle_s: 600.0,
        prior_sigmas: example_prior_sigmas(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: ParamSet::FULL,
        sample_period_s: None,
        run_end_s: None,
        meters: Default::default(),
    };
    let mut runner = Runner::new(config);
    // f5 and f8 together are not separable: position meter sees f5 − f8, the angle meter f5/R − f7 only.
    let bad = ParamSet::parse("f3,f5,f7,f8").unwrap();
    runner.request_mode(ModeRequest { seq: 1, active_mask: bad.mask(), forget_prior: false });
    let mut refused = None;
    // Noisy readings: noise-free ones would be stuck meters (their second differences vanish) and be excluded.
    let mut rng = StdRng::seed_from_u64(3);
    for k in 0..=1200 {
        let noise = [0; 3].map(|_| StandardNormal.sample(&mut rng));
        let (reports, _) = runner.on_epoch(&epoch(k, k as f64, noise));
        for r in reports {
            refused = refused.or(r.refused);
        }
    }
    let (request, reason) = refused.expect("the command is refused");
    assert_eq!(request.seq, 1);
    assert!(reason.contains("unobservable"), "{reason}");
    assert_eq!(runner.active(), ParamSet::FULL);
}

/// A run whose last 300 samples never arrive (3 cycles of 600 s, samples up to t = 1499 s):
/// `close_remaining` closes the open cycle with the samples it has (same report as the runner that saw
/// every sample would give on that data) and no more; with every sample the run's last sample has closed
/// the last cycle already and nothing is left to close.
#[test]
fn close_remaining_closes_the_last_cycle_with_the_samples_it_has() {
    let config = three_cycles();
    let mut rng = StdRng::seed_from_u64(9);
    let noises: Vec<[f64; 3]> = (0..1800).map(|_| [0; 3].map(|_: i32| StandardNormal.sample(&mut rng))).collect();
    let mut full = Runner::new(config.clone());
    let mut all = Vec::new();
    for k in 0..1800u64 {
        all.extend(full.on_epoch(&epoch(k, k as f64, noises[k as usize])).0);
    }
    assert_eq!(all.len(), 3);
    assert!(full.close_remaining().is_empty(), "the last sample closed the last cycle");

    let mut cut = Runner::new(config);
    let mut reports = Vec::new();
    for k in 0..1500u64 {
        reports.extend(cut.on_epoch(&epoch(k, k as f64, noises[k as usize])).0);
    }
    assert_eq!(reports.len(), 2);
    let last = cut.close_remaining();
    assert_eq!(last.len(), 1);
    let r = &last[0];
    assert_eq!((r.cycle, r.t0_s, r.t1_s, r.last_seq), (2, 1200.0, 1800.0, 1499));
    assert_eq!(r.solution.as_ref().unwrap().n_measurements, 3 * 300);
    assert_eq!(format!("{:?}", reports[1]), format!("{:?}", all[1]), "the cycles before are untouched");
    assert!(cut.close_remaining().is_empty(), "closed once");

    // Lost from inside the middle cycle on: that cycle with its samples, the last one empty.
    let mut early = Runner::new(three_cycles());
    for k in 0..900u64 {
        early.on_epoch(&epoch(k, k as f64, noises[k as usize]));
    }
    let rest = early.close_remaining();
    assert_eq!(rest.iter().map(|r| (r.cycle, r.last_seq)).collect::<Vec<_>>(), [(1, 899), (2, 899)]);
    assert!(rest[1].solution.is_err(), "an empty cycle has no solution");
}

/// 30 min at 1 Hz in three cycles of 600 s, starting full.
fn three_cycles() -> RunnerConfig {
    RunnerConfig {
        cycle_s: 600.0,
        prior_sigmas: example_prior_sigmas(),
        reduced: ParamSet::REDUCED_DEFAULT,
        initial_active: ParamSet::FULL,
        sample_period_s: Some(1.0),
        run_end_s: Some(1800.0),
        meters: Default::default(),
    }
}
