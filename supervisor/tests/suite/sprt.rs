//! The statistic itself: the seed's form, per-cycle σ, both signs, restart, checkpoint, Wald's formulas at the
//! points where they are exact.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use supervisor::sprt::{Form, Separation, Side, Sprt, SprtSpec, Thresholds, Verdict, llr_increment, seed_sum_bounds};
use supervisor::wald;

fn spec(alpha: f64, beta: f64, separation: Separation, form: Form) -> SprtSpec {
    SprtSpec { alpha, beta, separation, form }
}

/// For constant σ the test on Λ = Σ z_j is the seed's inequality on Σ f̃_j (seed, "Sequential analysis"):
/// Λ_M = 2d/σ²·(Σ f̃ − M·d), and Λ ≥ ln A ⇔ Σ f̃ ≥ σ²/(2d)·ln A + M·d, Λ ≤ ln B ⇔ Σ f̃ ≤ σ²/(2d)·ln B + M·d.
#[test]
fn constant_sigma_statistic_is_the_seeds_inequality_on_the_sum() {
    let (sigma, d) = (7.5e-4, 3.0e-4); // reduced-form σ of f3 for a 3600 s cycle (model.md), m/s
    let s = spec(0.01, 0.05, Separation::Si(d), Form::OneSided);
    let th = s.thresholds();
    let mut rng = StdRng::seed_from_u64(11);
    let mut decisions = 0;
    for level in [0.0, d, 2.0 * d, 3.0 * d] {
        let normal = Normal::new(level, sigma).unwrap();
        for _ in 0..2000 {
            let mut sprt = Sprt::new(s).unwrap();
            let mut sum = 0.0;
            loop {
                let f = normal.sample(&mut rng);
                sum += f;
                let verdict = sprt.update(f, sigma).unwrap();
                let m = sprt.count();
                let llr = sprt.llr(Side::Positive).unwrap();
                let expected = 2.0 * d / (sigma * sigma) * (sum - m as f64 * d);
                assert!((llr - expected).abs() <= 1e-9 * (1.0 + expected.abs()), "Λ {llr} vs {expected}");
                let (lower, upper) = seed_sum_bounds(sigma, d, m, th);
                // Away from float ties, the two forms decide alike at every cycle.
                let tie = 1e-12 * sigma * m as f64;
                if (sum - upper).abs() > tie && (sum - lower).abs() > tie {
                    let seed = if sum >= upper {
                        Verdict::AcceptH1(Side::Positive)
                    } else if sum <= lower {
                        Verdict::AcceptH0
                    } else {
                        Verdict::Continue
                    };
                    assert_eq!(verdict, seed, "M = {m}, Σ = {sum}, bounds ({lower}, {upper})");
                }
                if verdict != Verdict::Continue {
                    decisions += 1;
                    break;
                }
            }
        }
    }
    assert_eq!(decisions, 8000);
}

/// The thresholds: ln B = ln(β/(1 − α)) < 0 < ln A = ln((1 − β)/α); the two-sided form uses α/2 per side.
#[test]
fn thresholds_follow_wald_and_the_two_sided_form_halves_alpha() {
    let th = Thresholds::from_error_rates(1e-3, 1e-2);
    assert!((th.ln_upper - (0.99f64 / 1e-3).ln()).abs() < 1e-12);
    assert!((th.ln_lower - (1e-2f64 / 0.999).ln()).abs() < 1e-12);
    let two = spec(1e-3, 1e-2, Separation::Sigma(3.0), Form::TwoSided);
    assert_eq!(two.thresholds(), Thresholds::from_error_rates(5e-4, 1e-2));
    assert!(two.thresholds().ln_upper > th.ln_upper);
}

/// With d in units of σ the increment is z_j = ±2k·(f̃_j/σ_j ∓ k): a test on the standardized estimates, for
/// any sequence of σ_j; with d in SI it is (a1/σ_j²)·(f̃_j − a1/2) with the cycle's own σ_j.
#[test]
fn per_cycle_sigma_enters_each_increment() {
    let (k, d) = (0.1, 0.2);
    let samples = [(0.3, 1.0), (-2.0, 4.0), (1.2, 0.8), (0.0, 0.5)];
    let mut by_sigma = Sprt::new(spec(0.05, 0.1, Separation::Sigma(k), Form::TwoSided)).unwrap();
    let mut si = Sprt::new(spec(0.05, 0.1, Separation::Si(d), Form::TwoSided)).unwrap();
    let (mut pos, mut neg, mut pos_si, mut neg_si) = (0.0, 0.0, 0.0, 0.0);
    for (f, sigma) in samples {
        let u: f64 = f / sigma;
        pos += 2.0 * k * (u - k);
        neg += -2.0 * k * (u + k);
        pos_si += 2.0 * d / (sigma * sigma) * (f - d);
        neg_si += llr_increment(f, sigma, 0.0, -2.0 * d);
        assert_eq!(by_sigma.update(f, sigma).unwrap(), Verdict::Continue);
        assert_eq!(si.update(f, sigma).unwrap(), Verdict::Continue);
        assert!((by_sigma.llr(Side::Positive).unwrap() - pos).abs() < 1e-12);
        assert!((by_sigma.llr(Side::Negative).unwrap() - neg).abs() < 1e-12);
        assert!((si.llr(Side::Positive).unwrap() - pos_si).abs() < 1e-12);
        assert!((si.llr(Side::Negative).unwrap() - neg_si).abs() < 1e-12);
    }
    assert_eq!(by_sigma.count(), 4);
}

/// A bias of either sign: the two-sided test declares a negative one on its negative side; the seed's one-sided
/// test accepts H0 for it (it only sees positive bias).
#[test]
fn two_sided_test_detects_negative_bias_and_one_sided_does_not() {
    let sigma = 9.2e-8; // reduced-form σ of f4, rad (model.md)
    let normal = Normal::new(-6.0 * sigma, sigma).unwrap();
    let mut rng = StdRng::seed_from_u64(5);
    let mut two = Sprt::new(spec(1e-3, 1e-2, Separation::Sigma(3.0), Form::TwoSided)).unwrap();
    let mut one = Sprt::new(spec(1e-3, 1e-2, Separation::Sigma(3.0), Form::OneSided)).unwrap();
    let (mut decided, mut negative, mut one_h1) = (0u64, 0u64, 0u64);
    for _ in 0..1000 {
        let f = normal.sample(&mut rng);
        match two.update(f, sigma).unwrap() {
            Verdict::Continue => {}
            verdict => {
                decided += 1;
                negative += u64::from(verdict == Verdict::AcceptH1(Side::Negative));
            }
        }
        if matches!(one.update(f, sigma).unwrap(), Verdict::AcceptH1(_)) {
            one_h1 += 1;
        }
    }
    // A new test starts after each decision; at −6σ = −2d each test misses with β' ≤ 1e-2/(1 − 5e-4) (Wald), so
    // 2 % misses among ~950 tests would be far out in the binomial tail.
    assert!(decided > 500 && negative as f64 >= 0.98 * decided as f64, "{negative} of {decided} tests");
    assert_eq!(one_h1, 0);
    assert_eq!(two.completed(), decided);
}

/// Continuous monitoring: after a decision the next update starts a new test (Λ = 0, M = 0 before it); a side
/// that accepted a0 keeps its Λ and verdict until then.
#[test]
fn test_restarts_after_a_decision_and_decided_sides_stop() {
    let mut sprt = Sprt::new(spec(0.05, 0.1, Separation::Si(1.0), Form::TwoSided)).unwrap();
    // σ = 1, d = 1: z⁺ = 2(f − 1), z⁻ = −2(f + 1); ln B₂ = ln(0.1/0.975) = −2.277, ln A₂ = ln(0.9/0.025) = 3.584.
    let step = |sprt: &mut Sprt, f: f64| sprt.update(f, 1.0).unwrap();
    assert_eq!(step(&mut sprt, -0.5), Verdict::Continue); // Λ⁺ = −3: a0 on the positive side; Λ⁻ = −1
    assert_eq!(sprt.sides()[0].verdict, Verdict::AcceptH0);
    assert_eq!(step(&mut sprt, -1.5), Verdict::Continue); // Λ⁻ = 0
    assert_eq!(step(&mut sprt, -2.2), Verdict::Continue); // Λ⁻ = 2.4
    assert_eq!(step(&mut sprt, -1.8), Verdict::AcceptH1(Side::Negative)); // Λ⁻ = 4.0
    assert_eq!(sprt.llr(Side::Positive), Some(-3.0), "a decided side stops accumulating");
    assert!((sprt.llr(Side::Negative).unwrap() - 4.0).abs() < 1e-12);
    assert_eq!((sprt.count(), sprt.completed()), (4, 1));
    assert_eq!(sprt.leading_side().side, Side::Negative);

    assert_eq!(step(&mut sprt, 0.0), Verdict::Continue); // a new test: Λ⁺ = Λ⁻ = −2
    assert_eq!(sprt.count(), 1);
    assert_eq!(step(&mut sprt, 0.0), Verdict::AcceptH0); // both −4
    assert_eq!((sprt.count(), sprt.completed()), (2, 2));
    assert_eq!(step(&mut sprt, 3.0), Verdict::AcceptH1(Side::Positive)); // restarted: Λ⁺ = 4
    assert_eq!(sprt.count(), 1);

    sprt.restart();
    assert_eq!((sprt.count(), sprt.verdict(), sprt.llr(Side::Positive)), (0, Verdict::Continue, Some(0.0)));
}

/// The state survives a JSON checkpoint and the restored test continues identically.
#[test]
fn state_round_trips_through_a_checkpoint() {
    let mut sprt = Sprt::new(spec(1e-3, 1e-2, Separation::Sigma(1.0), Form::TwoSided)).unwrap();
    sprt.update(0.4, 1.0).unwrap();
    sprt.update(-0.1, 2.0).unwrap();
    let text = serde_json::to_string(&sprt).unwrap();
    let mut restored: Sprt = serde_json::from_str(&text).unwrap();
    assert_eq!(restored, sprt);
    assert_eq!(restored.update(1.0, 1.0).unwrap(), sprt.update(1.0, 1.0).unwrap());
    assert_eq!(restored, sprt);
    assert!(text.contains("\"llr\"") && text.contains("\"count\":2"), "{text}");
}

/// NaN or a non-positive σ would poison Λ: refused, the state unchanged.
#[test]
fn bad_samples_are_refused() {
    let mut sprt = Sprt::new(spec(1e-3, 1e-2, Separation::Sigma(3.0), Form::OneSided)).unwrap();
    let before = sprt.clone();
    assert!(sprt.update(f64::NAN, 1.0).is_err());
    assert!(sprt.update(1.0, 0.0).is_err());
    assert!(sprt.update(1.0, f64::INFINITY).is_err());
    assert_eq!(sprt, before);
    let err = Sprt::new(spec(1e-3, 1e-2, Separation::Si(-1.0), Form::OneSided)).unwrap_err();
    assert_eq!(err.key, "d");
}

/// Where Wald's approximations are exact by construction: P(accept a0) = 1 − α at a0 and β at a1 (one side);
/// the two-sided OC at 0 is 1 − α; the ASN is continuous through its h = 0 limit at a = d.
#[test]
fn wald_formulas_hit_their_design_points() {
    let (alpha, beta, sigma, d) = (0.05, 0.1, 1.0, 0.5);
    let one = spec(alpha, beta, Separation::Si(d), Form::OneSided);
    let two = SprtSpec { form: Form::TwoSided, ..one };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    assert!(close(wald::approximate(&one, sigma, 0.0).p_accept_h0, 1.0 - alpha));
    assert!(close(wald::approximate(&one, sigma, 2.0 * d).p_accept_h0, beta));
    assert!(close(wald::approximate(&two, sigma, 0.0).p_accept_h0, 1.0 - alpha));
    // At ±2d the two-sided OC is β minus the tiny chance of the wrong-sign side accepting a1.
    let at_2d = wald::approximate(&two, sigma, 2.0 * d).p_accept_h0;
    assert!(at_2d < beta && at_2d > beta - 1e-3, "{at_2d}");
    assert!(close(at_2d, wald::approximate(&two, sigma, -2.0 * d).p_accept_h0));
    // Far away: no overflow in A^h.
    assert!(close(wald::approximate(&one, sigma, 1e3).p_accept_h0, 0.0));
    assert!(close(wald::approximate(&one, sigma, -1e3).p_accept_h0, 1.0));
    for s in [one, two] {
        let mid = wald::approximate(&s, sigma, d);
        for eps in [1e-6, -1e-6] {
            let near = wald::approximate(&s, sigma, d + eps);
            assert!((near.asn - mid.asn).abs() < 1e-4 * mid.asn, "{:?} vs {:?}", near, mid);
            assert!((near.p_accept_h0 - mid.p_accept_h0).abs() < 1e-5);
        }
    }
    // One side at the midpoint: ln A/(ln A − ln B) and −ln A·ln B/E[z²], E[z²] = (2d/σ)² = 1.
    let th = one.thresholds();
    let mid = wald::approximate(&one, sigma, d);
    assert!(close(mid.p_accept_h0, th.ln_upper / (th.ln_upper - th.ln_lower)));
    assert!(close(mid.asn, -th.ln_upper * th.ln_lower));
}
