//! The meters' variance test against Wald's formulas (`estimator::variance`), the way `supervisor oc` checks
//! the mean test: 20 000 seeded runs per point, on the pipeline's own statistic (squared second differences
//! of white noise, k = 18n/35) with n = 4 per cycle so that the test is genuinely sequential.
//!
//! Tolerances: Wald's bounds on the error rates, α' ≤ α/(1 − β) and β' ≤ β/(1 − α), plus 4 binomial standard
//! errors (σ ≤ 0.0035 at 20 000 runs); at the indifference level (where E[z] = 0) the OC within 0.05 of Wald's
//! (measured: 0.02); the ASN between 0.9 and 1.6 times Wald's, which neglects the overshoot of the thresholds
//! and is therefore low (measured ratios 1.1–1.6).

use estimator::variance::{Statistic, simulate};

const RUNS: u64 = 20_000;

#[test]
fn variance_test_matches_walds_operating_characteristic() {
    let (alpha, beta) = (0.05, 0.1);
    for lambda in [1.5, 0.5] {
        let h0 = simulate(lambda, alpha, beta, Statistic::SecondDifferences, 4, 1.0, RUNS, 1);
        assert!(h0.p_accept_h1 <= alpha / (1.0 - beta) + 4.0 * h0.p_accept_h1_se, "λ {lambda}: {h0:?}");
        let h1 = simulate(lambda, alpha, beta, Statistic::SecondDifferences, 4, lambda, RUNS, 2);
        assert!(1.0 - h1.p_accept_h1 <= beta / (1.0 - alpha) + 4.0 * h1.p_accept_h1_se, "λ {lambda}: {h1:?}");
        // The level where E[z] = 0: ln λ / (1 − 1/λ).
        let middle = lambda.ln() / (1.0 - 1.0 / lambda);
        let mid = simulate(lambda, alpha, beta, Statistic::SecondDifferences, 4, middle, RUNS, 3);
        assert!((mid.p_accept_h1 - mid.wald_p_accept_h1).abs() < 0.05, "λ {lambda}: {mid:?}");
        for r in [&h0, &h1] {
            let ratio = r.asn / r.wald_asn;
            assert!((0.9..1.6).contains(&ratio), "λ {lambda}, level {}: ASN {} vs Wald {}", r.level, r.asn, r.wald_asn);
            assert_eq!(r.undecided, 0);
        }
    }
}
