//! Compensation consistency and input rejection.

mod common;

use common::*;
use estimator::{Accumulator, Measurement, MeasurementError, Prior, SolveError, solve};
use model::{Compensation, MeasurementKind, ParamSet};
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, StandardNormal};

/// Applying ΔF from one cycle and re-estimating on the same data, against the new compensation, gives ≈ 0
/// (with a prior, its mean moves by −ΔF, since the prior is about the disturbances and not the correction):
/// below 1e-6 σ for every parameter (the residual is roundoff; an error in the compensation rule shows up at
/// O(σ) or more).
#[test]
fn compensated_data_re_estimates_to_zero() {
    let origin = 7200.0;
    let truth = [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.02, 1e-5, 10.0];
    let mut rng = StdRng::seed_from_u64(3);
    let data = cycle(origin, 3600, 1.0, &truth, |_| StandardNormal.sample(&mut rng));
    let prior = Prior::from_sigmas(&example_prior_sigmas().map(Some)).unwrap();
    for params in [ParamSet::FULL, ParamSet::REDUCED_DEFAULT] {
        let prior = if params == ParamSet::FULL { prior } else { Prior::none() };
        let first = solve(&accumulate(origin, params, &data), params, &prior).unwrap();
        // An earlier compensation with another origin, then this cycle's ΔF applied at its origin t0.
        let before = Compensation { origin_s: 1000.0, values: [1e-5, 1e-9, 0.01, 1e-6, 5.0, 0.001, 1e-6, 2.0] };
        let shifted: Vec<Measurement> = data
            .iter()
            .map(|m| Measurement { value: m.value + before.predicted_measurement(m.kind, m.t_s), ..*m })
            .collect();
        let after = before.applied(&first.estimate, origin);
        let residuals: Vec<Measurement> = shifted
            .iter()
            .map(|m| Measurement { value: m.value - after.predicted_measurement(m.kind, m.t_s), ..*m })
            .collect();
        // The prior speaks of the disturbances themselves: relative to the new compensation its mean is −ΔF.
        let prior_after = Prior { mean: first.estimate.map(|x| -x), ..prior };
        let second = solve(&accumulate(origin, params, &residuals), params, &prior_after).unwrap();
        let sigma = first.sigma();
        for p in params.iter() {
            let i = p.index();
            assert!(
                second.estimate[i].abs() < 1e-6 * sigma[i],
                "{params:?} {p}: re-estimate {:e} vs σ {:e}",
                second.estimate[i],
                sigma[i]
            );
        }
        assert!((second.residual_chi2 - first.residual_chi2).abs() < 1e-6 * first.residual_chi2);
    }
}

/// Every kind of bad measurement is rejected with its own error and leaves the sums unchanged.
#[test]
fn bad_measurements_are_rejected_and_change_nothing() {
    let mut acc = Accumulator::new(0.0, ParamSet::FULL);
    for m in cycle(0.0, 100, 1.0, &[0.0; 8], |_| 0.3) {
        acc.add(&m).unwrap();
    }
    let before = acc.clone();
    let good = Measurement { t_s: 200.0, kind: MeasurementKind::Velocity, value: 0.1, sigma: 0.05 };
    let cases = [
        (Measurement { value: f64::NAN, ..good }, "NonFiniteValue"),
        (Measurement { value: f64::INFINITY, ..good }, "NonFiniteValue"),
        (Measurement { sigma: f64::NAN, ..good }, "NonFiniteSigma"),
        (Measurement { sigma: f64::INFINITY, ..good }, "NonFiniteSigma"),
        (Measurement { sigma: 0.0, ..good }, "NonPositiveSigma"),
        (Measurement { sigma: -0.05, ..good }, "NonPositiveSigma"),
        (Measurement { t_s: f64::NAN, ..good }, "NonFiniteTime"),
        (Measurement { t_s: 50.0, ..good }, "TimeWentBackwards"),
    ];
    for (bad, expected) in cases {
        let err = acc.add(&bad).unwrap_err();
        assert!(format!("{err:?}").starts_with(expected), "{bad:?}: {err:?}");
        assert_eq!(acc, before, "state changed by {bad:?}");
    }
    assert!(matches!(acc.add(&Measurement { t_s: 50.0, ..good }), Err(MeasurementError::TimeWentBackwards { .. })));
    acc.add(&good).unwrap();
    assert_eq!(acc.count(), before.count() + 1);
}

#[test]
fn too_few_measurements_and_empty_cycles_are_errors() {
    let empty = Accumulator::new(0.0, ParamSet::REDUCED_DEFAULT);
    assert_eq!(solve(&empty, ParamSet::REDUCED_DEFAULT, &Prior::none()), Err(SolveError::NoMeasurements));
    let mut two = Accumulator::new(0.0, ParamSet::REDUCED_DEFAULT);
    two.add(&Measurement { t_s: 1.0, kind: MeasurementKind::Velocity, value: 0.1, sigma: 0.05 }).unwrap();
    two.add(&Measurement { t_s: 2.0, kind: MeasurementKind::Position, value: 1.0, sigma: 30.0 }).unwrap();
    assert_eq!(
        solve(&two, ParamSet::REDUCED_DEFAULT, &Prior::none()),
        Err(SolveError::TooFewMeasurements { need: 3, have: 2 })
    );
    // Solving a parameter that was not accumulated is refused, never answered with zeros.
    assert!(matches!(solve(&two, ParamSet::FULL, &Prior::none()), Err(SolveError::ParamsNotAccumulated { .. })));
}

/// With only the velocity meter, f5 (initial position) is invisible: the request is refused and names it.
#[test]
fn a_single_unobservable_parameter_is_named() {
    let data: Vec<Measurement> =
        cycle(0.0, 600, 1.0, &[0.0; 8], |_| 0.0).into_iter().filter(|m| m.kind == MeasurementKind::Velocity).collect();
    let err = solve(&accumulate(0.0, ParamSet::REDUCED_DEFAULT, &data), ParamSet::REDUCED_DEFAULT, &Prior::none())
        .unwrap_err();
    let SolveError::Unobservable { rank: 2, need: 3, combinations } = &err else { panic!("{err}") };
    assert_eq!(combinations[0].weights, vec![(model::Param::InitialPosition, 1.0)]);
}

/// The seed's L̃ = A·F̃ reproduces the noise-free measurements when the data is noise-free.
#[test]
fn predicted_measurements_reproduce_noise_free_data() {
    let truth = [0.0, 0.0, 0.2, 5e-5, 50.0, 0.0, 0.0, 0.0];
    let data = cycle(100.0, 600, 1.0, &truth, |_| 0.0);
    let solution =
        solve(&accumulate(100.0, ParamSet::REDUCED_DEFAULT, &data), ParamSet::REDUCED_DEFAULT, &Prior::none()).unwrap();
    for m in data.iter().step_by(97) {
        let (value, sigma) = solution.predict(m.kind, m.t_s);
        assert!((value - m.value).abs() < 1e-6 * m.sigma, "{m:?}: L̃ = {value}");
        assert!(sigma > 0.0 && sigma < m.sigma);
    }
    assert!(solution.residual_chi2 < 1e-9);
}
