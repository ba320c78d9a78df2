//! The test on simulated i.i.d. normal estimates against Wald's theory (`model.md`, "The sequential test").
//!
//! Settings: α = 0.05, β = 0.1, d = σ/4, where decisions take 15–45 cycles and Wald's no-overshoot
//! approximations are meaningful (the increments z have standard deviation 2d/σ = 0.5 against thresholds
//! −2.3 … +3.6). At d = σ/2 the overshoot already puts the one-sided ASN at the midpoint 55 % above Wald's.
//!
//! Tolerances. Runs are independent, so an empirical probability has the binomial standard error
//! SE = √(p(1 − p)/n); every check allows 5 SE of noise (two-sided tail probability 6e-7 per check, about
//! 3e-5 for the whole file). On top of that:
//! - error rates: Wald's inequalities α' ≤ α/(1 − β), β' ≤ β/(1 − α) are strict bounds, nothing added;
//! - OC: |P̂(accept H1) − Wald's| ≤ 0.03 + 5 SE. Wald's OC neglects the overshoot of Λ over the thresholds; at
//!   these settings that shifts the OC by up to 0.025 (measured, at level 2d), so 0.03 is a stated model
//!   tolerance, not noise;
//! - ASN: Wald's E[M] ≤ mean M̂ + 5 SE and M̂ ≤ 1.5 · Wald's: the overshoot only lengthens tests (measured
//!   ratios 1.10–1.25).
//!
//! n = 100 000 runs per level in debug builds (≈ 10 s CPU for the file), 400 000 in release.

use supervisor::oc::{OcInput, OcReport, run_oc};
use supervisor::sprt::{Form, Separation, SprtSpec};

const ALPHA: f64 = 0.05;
const BETA: f64 = 0.1;
const SIGMA: f64 = 2.0e-3;
const D: f64 = SIGMA / 4.0;
const NOISE_SE: f64 = 5.0;
const OC_MODEL_TOLERANCE: f64 = 0.03;

fn runs() -> u64 {
    if cfg!(debug_assertions) { 100_000 } else { 400_000 }
}

fn simulate(form: Form, level: f64, seed: u64) -> OcReport {
    let spec = SprtSpec { alpha: ALPHA, beta: BETA, separation: Separation::Si(D), form };
    let input = OcInput { spec, sigma: SIGMA, level, runs: runs(), seed, max_cycles: 100_000 };
    let report = run_oc(&input).unwrap();
    assert_eq!(report.undecided, 0, "{report:?}");
    eprintln!(
        "{form:?} level {:.0}d: P(H1) {:.4} ± {:.4} (Wald {:.4}), ASN {:.2} ± {:.2} (Wald {:.2}, ratio {:.3})",
        level / D,
        report.p_accept_h1,
        report.p_accept_h1_se,
        report.wald_p_accept_h1,
        report.asn,
        report.asn_se,
        report.wald_asn,
        report.asn / report.wald_asn
    );
    report
}

fn check_oc_and_asn(r: &OcReport) {
    let tolerance = OC_MODEL_TOLERANCE + NOISE_SE * r.p_accept_h1_se;
    assert!(
        (r.p_accept_h1 - r.wald_p_accept_h1).abs() <= tolerance,
        "OC at level {}: {} vs Wald {} (tolerance {tolerance})",
        r.level,
        r.p_accept_h1,
        r.wald_p_accept_h1
    );
    assert!(r.asn + NOISE_SE * r.asn_se >= r.wald_asn, "ASN {} below Wald's {}", r.asn, r.wald_asn);
    assert!(r.asn <= 1.5 * r.wald_asn, "ASN {} more than 50 % above Wald's {}", r.asn, r.wald_asn);
}

fn check_form(form: Form, seed: u64) {
    let at_0 = simulate(form, 0.0, seed);
    let at_d = simulate(form, D, seed + 1);
    let at_2d = simulate(form, 2.0 * D, seed + 2);
    let alpha_bound = ALPHA / (1.0 - BETA);
    assert!(
        at_0.p_accept_h1 <= alpha_bound + NOISE_SE * at_0.p_accept_h1_se,
        "α' {} > {alpha_bound}",
        at_0.p_accept_h1
    );
    let beta_hat = 1.0 - at_2d.p_accept_h1;
    let beta_bound = BETA / (1.0 - ALPHA);
    assert!(beta_hat <= beta_bound + NOISE_SE * at_2d.p_accept_h1_se, "β' {beta_hat} > {beta_bound}");
    for r in [&at_0, &at_d, &at_2d] {
        check_oc_and_asn(r);
    }
}

/// The seed's one-sided test: α' ≤ α/(1 − β) at 0, β' ≤ β/(1 − α) at 2d, OC and ASN near Wald's at 0, d, 2d.
#[test]
fn one_sided_error_rates_oc_and_asn_match_wald() {
    check_form(Form::OneSided, 100);
}

/// The two-sided test (each sign at α/2): the same bounds, and its OC/ASN near the combined approximations of
/// `supervisor::wald`.
#[test]
fn two_sided_error_rates_oc_and_asn_match_wald() {
    check_form(Form::TwoSided, 200);
}

/// The two-sided test is symmetric: at −2d it accepts H1 as often as at +2d, on the negative side.
#[test]
fn two_sided_test_is_symmetric_in_the_sign_of_the_bias() {
    let plus = simulate(Form::TwoSided, 2.0 * D, 300);
    let minus = simulate(Form::TwoSided, -2.0 * D, 301);
    let se = (plus.p_accept_h1_se.powi(2) + minus.p_accept_h1_se.powi(2)).sqrt();
    assert!((plus.p_accept_h1 - minus.p_accept_h1).abs() <= NOISE_SE * se);
    // Wrong-sign decisions: the positive side accepting +2d at level −2d has Wald probability
    // (1 − B^3)/(A^3 − B^3) = 2.1e-5 (h = 3, A = 36, B = 0.103), about 2 (debug) or 9 (release) runs; allow 2e-4.
    assert!(minus.accepted_h1_positive as f64 <= 2e-4 * minus.runs as f64, "{minus:?}");
    check_oc_and_asn(&minus);
}

/// At the defaults (α = 1e-3, β = 1e-2, d = 3σ) a decision takes one cycle almost always, Wald's ASN is below
/// one cycle and meaningless, and the overshoot makes both error rates far smaller than α and β (measured:
/// α' ≈ 2e-5, β' ≈ 8e-5 with 1e6 runs).
#[test]
fn at_three_sigma_decisions_take_one_cycle_and_errors_are_far_below_nominal() {
    for form in [Form::OneSided, Form::TwoSided] {
        let spec = SprtSpec { alpha: 1e-3, beta: 1e-2, separation: Separation::Sigma(3.0), form };
        let run = |level: f64, seed| {
            let input = OcInput { spec, sigma: 1.0, level, runs: 50_000, seed, max_cycles: 1000 };
            run_oc(&input).unwrap()
        };
        let (at_0, at_2d) = (run(0.0, 400), run(6.0, 401));
        for r in [&at_0, &at_2d] {
            assert!(r.wald_asn < 1.0 && r.asn >= 1.0 && r.asn < 1.1, "{r:?}");
        }
        // Expected ≈ 1 and ≈ 4 of 50 000 runs (α' ≈ 2e-5, β' ≈ 8e-5); the bounds are 10 and 100 runs, beyond
        // any plausible Poisson fluctuation (P < 1e-7).
        assert!(at_0.p_accept_h1 < 1e-3 / 5.0, "{at_0:?}");
        assert!(1.0 - at_2d.p_accept_h1 < 1e-2 / 5.0, "{at_2d:?}");
    }
}
