//! Observability is reported, never hidden (`model.md`, "Observability: the full 8-parameter problem has rank 6").

mod common;

use common::*;
use estimator::{Prior, SolveError, solve};
use model::{EARTH_RADIUS_M, GRAVITY_MPS2, Param, ParamSet};

fn weight(c: &estimator::Combination, p: Param) -> f64 {
    c.weights.iter().find(|(q, _)| *q == p).map(|(_, w)| *w).unwrap_or(0.0)
}

fn assert_rel(got: f64, want: f64, tol: f64, what: &str) {
    assert!((got - want).abs() <= tol * want.abs(), "{what}: got {got}, want {want} (±{tol} relative)");
}

/// Without priors the full set is refused, naming (f1, f4, f7) = (g, 1, −1) and (f5, f7, f8) = (R, 1, R).
#[test]
fn full_set_without_prior_is_refused_naming_both_combinations() {
    for cycle_s in [600usize, 3600] {
        let acc = accumulate(0.0, ParamSet::FULL, &cycle(0.0, cycle_s, 1.0, &[0.0; 8], |_| 0.0));
        let err = solve(&acc, ParamSet::FULL, &Prior::none()).unwrap_err();
        let SolveError::Unobservable { rank, need, combinations } = &err else {
            panic!("expected Unobservable, got {err}")
        };
        assert_eq!((*rank, *need), (6, 8), "cycle {cycle_s} s");
        assert_eq!(combinations.len(), 2);
        let tilt = &combinations[0];
        assert_eq!(tilt.weights.len(), 3, "{}", tilt.describe());
        assert_rel(weight(tilt, Param::AccelBias), GRAVITY_MPS2, 1e-6, "f1 weight");
        assert_rel(weight(tilt, Param::InitialTilt), 1.0, 1e-6, "f4 weight");
        assert_rel(weight(tilt, Param::AngleMeterBias), -1.0, 1e-6, "f7 weight");
        let position = &combinations[1];
        assert_eq!(position.weights.len(), 3, "{}", position.describe());
        assert_rel(weight(position, Param::InitialPosition), EARTH_RADIUS_M, 1e-6, "f5 weight");
        assert_rel(weight(position, Param::AngleMeterBias), 1.0, 1e-6, "f7 weight");
        assert_rel(weight(position, Param::PositionMeterBias), EARTH_RADIUS_M, 1e-6, "f8 weight");
        let text = err.to_string();
        assert!(text.contains("accel_bias_mps2") && text.contains("position_meter_bias_m"), "{text}");
    }
}

/// With priors the full set is solved, and the report still names what only the priors decide.
/// Posterior σ / prior σ match `model.md`'s table (computed there independently) to 3%.
#[test]
fn full_set_with_priors_matches_model_md_ratios() {
    let priors = example_prior_sigmas();
    let prior = Prior::from_sigmas(&priors.map(Some)).unwrap();
    let table = [
        (600usize, [0.67, 0.11, 0.016, 0.34, 0.45, 0.073, 0.67, 0.89]),
        (3600, [0.67, 0.003, 0.004, 0.34, 0.45, 0.010, 0.67, 0.89]),
    ];
    for (cycle_s, ratios) in table {
        let acc = accumulate(0.0, ParamSet::FULL, &cycle(0.0, cycle_s, 1.0, &[0.0; 8], |_| 0.0));
        let solution = solve(&acc, ParamSet::FULL, &prior).unwrap();
        assert_eq!(solution.observability.rank, 6);
        assert_eq!(solution.observability.unobservable.len(), 2);
        let sigma = solution.sigma();
        for i in 0..8 {
            let ratio = sigma[i] / priors[i];
            // The table gives two significant digits (one for 0.003/0.004): allow half a unit of the last digit.
            let digits_tol: f64 = if ratios[i] < 0.1 { 0.0005 } else { 0.005 };
            assert!(
                (ratio - ratios[i]).abs() <= digits_tol.max(0.03 * ratios[i]),
                "cycle {cycle_s} s, {}: ratio {ratio:.4} vs model.md {}",
                Param::ALL[i],
                ratios[i]
            );
        }
    }
}

/// The reduced set (f3, f4, f5) has rank 3; its σ for a 3600 s cycle are `model.md`'s
/// 7.5e-4 m/s, 9.2e-8 rad and 1.4e-7 rad (= 0.89 m), to the two digits given.
#[test]
fn reduced_set_has_rank_three_and_model_md_sigmas() {
    let acc = accumulate(0.0, ParamSet::REDUCED_DEFAULT, &cycle(0.0, 3600, 1.0, &[0.0; 8], |_| 0.0));
    let solution = solve(&acc, ParamSet::REDUCED_DEFAULT, &Prior::none()).unwrap();
    assert_eq!(solution.observability.rank, 3);
    assert!(solution.observability.unobservable.is_empty());
    let sigma = solution.sigma();
    assert_rel(sigma[2], 7.5e-4, 0.07, "σ f3");
    assert_rel(sigma[3], 9.2e-8, 0.06, "σ f4");
    assert_rel(sigma[4] / EARTH_RADIUS_M, 1.4e-7, 0.04, "σ f5");
}
