//! Wald's approximations for the normal-mean SPRT: the operating characteristic (OC) and the average sample
//! number (ASN), `model.md` "The sequential test". They neglect the overshoot of Λ over its thresholds, so the
//! true error rates are a little smaller and the true ASN a little larger than these values.
//!
//! # One side (a0 = 0, a1 = ±2d, estimates N(a, σ²) with constant σ)
//! With A = (1 − β)/α, B = β/(1 − α) (the side's α), h(a) ≠ 0 solves E[exp(h·z)] = 1; for normal data
//!
//! ```text
//! h(a)   = (a1 + a0 − 2a)/(a1 − a0)
//! P(a)   = P(accept a0 | a) = (A^h − 1)/(A^h − B^h)               → ln A/(ln A − ln B) at h = 0 (a = (a0+a1)/2)
//! E[z|a] = (a1 − a0)/σ² · (a − (a0 + a1)/2)
//! E[M|a] ≈ (P·ln B + (1 − P)·ln A)/E[z|a]                        → −ln A·ln B/E[z²] at E[z] = 0,
//!                                                                   E[z²] = ((a1 − a0)/σ)²
//! ```
//!
//! # Two-sided form (each side at α/2, see [`crate::sprt`])
//! The sides never both accept a1, and the test stops after M = max(M⁺, M⁻) cycles (`sprt` module doc). So
//!
//! ```text
//! P(accept H0 | a) = P⁺(a) + P⁻(a) − 1                   exact given P±; P± are Wald's one-sided OCs at α/2
//! E[M | a] = E[M⁺] + E[M⁻] − E[min(M⁺, M⁻)]              exact identity
//!          ≈ E⁺(a) + E⁻(a) − τ(a)                        E±: Wald's one-sided ASNs at α/2
//! ```
//!
//! τ(a) approximates E[min(M⁺, M⁻)], the time both sides are still running. In terms of S = Σ f̃ that is the
//! time to leave the triangle |S| < b − d·M, b = σ²·|ln B|/(2d) (the lines where the negative and the positive
//! side accept a0; it closes at M = b/d, where both must have accepted a0). Wald's identities at the exit,
//! `E[S] = a·E[M]` and `E[(S − aM)²] = σ²·E[M]`, with |S| = b − d·M there and M replaced by its mean τ (no
//! overshoot, like Wald's own approximations), give after eliminating the probability of each exit (b − dτ)² − a²τ² = σ²τ, whose root in (0, b/(d + |a|)) is
//!
//! ```text
//! τ(a) = 2b² / ((2bd + σ²) + √(σ⁴ + 4bdσ² + 4a²b²))
//! ```
//!
//! (→ b/(d + |a|), the noiseless exit, as σ → 0). This is an approximation on top of Wald's: by Jensen's
//! inequality it underestimates `E[min]` at a = 0, so it tends to overestimate the two-sided ASN there, and it
//! ignores the overshoot over the thresholds, which makes it underestimate. For |a| ≥ d the side of the other
//! sign stops within a cycle or two and `E[M]` is close to the one-sided ASN of the side of a's sign.

use crate::sprt::{Form, Side, SprtSpec, Thresholds};

/// Wald's OC and ASN at one true level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaldApprox {
    /// P(accept H0 | a).
    pub p_accept_h0: f64,
    /// E[M | a], the average number of cycles to a decision.
    pub asn: f64,
}

impl WaldApprox {
    pub fn p_accept_h1(&self) -> f64 {
        1.0 - self.p_accept_h0
    }
}

/// |h| below which the h = 0 limits are used (the general formulas are 0/0 there; the limits are off by O(h)).
const H_LIMIT: f64 = 1e-9;

/// P(accept a0) = (A^h − 1)/(A^h − B^h), evaluated without overflow for large |h|.
fn p_accept_a0(h: f64, thresholds: Thresholds) -> f64 {
    let (ln_a, ln_b) = (thresholds.ln_upper, thresholds.ln_lower);
    if h.abs() < H_LIMIT {
        return ln_a / (ln_a - ln_b);
    }
    let (x, y) = (h * ln_a, h * ln_b);
    if h > 0.0 {
        // (1 − e^−x)/(1 − e^(y−x)), both factors in (0, 1].
        (-x).exp_m1() / (y - x).exp_m1()
    } else {
        // e^−y·(1 − e^x)/(1 − e^(x−y)).
        (-y).exp() * x.exp_m1() / (x - y).exp_m1()
    }
}

/// Wald's OC and ASN of one side testing a0 = 0 against a1, for estimates N(level, σ²).
pub fn one_side(a1: f64, sigma: f64, level: f64, thresholds: Thresholds) -> WaldApprox {
    let a0 = 0.0;
    let h = (a1 + a0 - 2.0 * level) / (a1 - a0);
    let p = p_accept_a0(h, thresholds);
    let (ln_a, ln_b) = (thresholds.ln_upper, thresholds.ln_lower);
    let asn = if h.abs() < H_LIMIT {
        let mean_sq = ((a1 - a0) / sigma).powi(2);
        -ln_a * ln_b / mean_sq
    } else {
        let mean = (a1 - a0) / (sigma * sigma) * (level - 0.5 * (a0 + a1));
        (p * ln_b + (1.0 - p) * ln_a) / mean
    };
    WaldApprox { p_accept_h0: p, asn }
}

/// Wald's OC and ASN of the whole test (one- or two-sided) for estimates N(level, σ²) with constant σ.
pub fn approximate(spec: &SprtSpec, sigma: f64, level: f64) -> WaldApprox {
    let d = spec.separation.d_si(sigma);
    let thresholds = spec.thresholds();
    let positive = one_side(Side::Positive.sign() * 2.0 * d, sigma, level, thresholds);
    match spec.form {
        Form::OneSided => positive,
        Form::TwoSided => {
            let negative = one_side(Side::Negative.sign() * 2.0 * d, sigma, level, thresholds);
            WaldApprox {
                p_accept_h0: (positive.p_accept_h0 + negative.p_accept_h0 - 1.0).max(0.0),
                asn: positive.asn + negative.asn - both_running(d, sigma, level, thresholds),
            }
        }
    }
}

/// τ(a) ≈ E[min(M⁺, M⁻)] of the two-sided form (module doc): the root of (b − dτ)² − a²τ² = σ²τ in
/// (0, b/(d + |a|)), b = σ²·|ln B|/(2d).
pub fn both_running(d: f64, sigma: f64, level: f64, thresholds: Thresholds) -> f64 {
    let var = sigma * sigma;
    let b = var * thresholds.ln_lower.abs() / (2.0 * d);
    let linear = 2.0 * b * d + var;
    let root = (var * var + 4.0 * b * d * var + 4.0 * level * level * b * b).sqrt();
    2.0 * b * b / (linear + root)
}
