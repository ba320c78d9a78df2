//! Monte Carlo consistency of the estimates and their covariance (fixed seeds).
//!
//! Over 500 independent 600 s cycles the normalized errors z = (F̃ − F)/σ of each parameter must have mean ≈ 0
//! and variance ≈ 1. With n = 500 a correct estimator gives a sample mean with standard error 1/√500 = 0.045 and
//! a sample variance with standard error √(2/499) = 0.063; the tolerances 0.2 and 0.3 are 4.5 and 4.7 standard
//! errors, so a correct estimator fails with probability below 1e-5 per parameter for any seed (and the seeds
//! are fixed, so the run is repeatable). A covariance off by 25% in σ, or a bias of a fifth of σ, fails.
//! The residual χ² summed over all cycles must match its degrees of freedom to 5 standard errors.

mod common;

use common::*;
use estimator::{Prior, solve};
use model::{PARAM_COUNT, Param, ParamSet};
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, StandardNormal};

const CYCLES: usize = 500;
const CYCLE_S: usize = 600;

struct Stats {
    z: Vec<Vec<f64>>,
    chi2: f64,
    dof: f64,
}

fn run(params: ParamSet, prior: &Prior, mut truth: impl FnMut(&mut StdRng) -> [f64; PARAM_COUNT], seed: u64) -> Stats {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut stats = Stats { z: vec![Vec::new(); PARAM_COUNT], chi2: 0.0, dof: 0.0 };
    for cycle_index in 0..CYCLES {
        let f = truth(&mut rng);
        let noise: Vec<f64> = (0..3 * CYCLE_S).map(|_| StandardNormal.sample(&mut rng)).collect();
        let origin = (cycle_index * CYCLE_S) as f64;
        let acc = accumulate(origin, params, &cycle(origin, CYCLE_S, 1.0, &f, |k| noise[k]));
        let solution = solve(&acc, params, prior).expect("solvable");
        let sigma = solution.sigma();
        for p in params.iter() {
            let i = p.index();
            stats.z[i].push((solution.estimate[i] - f[i]) / sigma[i]);
        }
        stats.chi2 += solution.residual_chi2;
        stats.dof += solution.dof;
    }
    stats
}

fn check(stats: &Stats, params: ParamSet, what: &str) {
    for p in params.iter() {
        let z = &stats.z[p.index()];
        let n = z.len() as f64;
        let mean = z.iter().sum::<f64>() / n;
        let variance = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        assert!(mean.abs() < 0.2, "{what}, {p}: mean normalized error {mean:.3} (tolerance 0.2)");
        assert!(
            (variance - 1.0).abs() < 0.3,
            "{what}, {p}: variance of normalized error {variance:.3} (tolerance 1 ± 0.3)"
        );
    }
    // With a prior the measurements' χ² has slightly fewer effective dof than n − rank; 5 standard errors of a
    // χ² with that many dof (√(2·dof)) still catch a σ misstated by 1%.
    let chi2_tolerance = 5.0 * (2.0 * stats.dof).sqrt();
    assert!(
        (stats.chi2 - stats.dof).abs() < chi2_tolerance + 2.0 * CYCLES as f64,
        "{what}: total χ² {:.0} vs dof {:.0}",
        stats.chi2,
        stats.dof
    );
}

/// Reduced set (f3, f4, f5), no prior, a fixed truth with the other disturbances absent.
#[test]
fn reduced_set_normalized_errors_are_standard_normal() {
    let truth = |_: &mut StdRng| [0.0, 0.0, 0.2, 5e-5, 50.0, 0.0, 0.0, 0.0];
    let stats = run(ParamSet::REDUCED_DEFAULT, &Prior::none(), truth, 11);
    check(&stats, ParamSet::REDUCED_DEFAULT, "reduced");
}

/// Full set with `model.md`'s priors; the truth of each cycle is drawn from the prior, so every parameter,
/// including those only the prior decides, has a standard normal normalized error.
#[test]
fn full_set_with_priors_normalized_errors_are_standard_normal() {
    let sigmas = example_prior_sigmas();
    let prior = Prior::from_sigmas(&sigmas.map(Some)).unwrap();
    let truth = move |rng: &mut StdRng| {
        std::array::from_fn(|i| sigmas[i] * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng))
    };
    let stats = run(ParamSet::FULL, &prior, truth, 12);
    check(&stats, ParamSet::FULL, "full with priors");
    // The test must be able to fail: the same data judged with σ halved is far outside the tolerance.
    let z = &stats.z[Param::GyroDrift.index()];
    let doubled_variance = z.iter().map(|x| (2.0 * x).powi(2)).sum::<f64>() / z.len() as f64;
    assert!((doubled_variance - 1.0).abs() > 0.3);
}
