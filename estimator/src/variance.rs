//! Wald's sequential test of a meter's noise variance (`model.md`, "Meters: failures and unstable operation"),
//! its operating characteristic and average sample number, and the test alone on simulated data
//! (`estimator variance-oc`).
//!
//! Each cycle gives a variance ratio ν (observed over expected sum of squares at the meter's nominal σ) with k
//! degrees of freedom, k·ν ≈ s·χ²_k when the true variance is s·σ². Against H0: s = 1 and H1: s = λ the
//! log-likelihood ratio of one cycle is
//!
//! ```text
//! z = (k/2)·(−ln λ + (1 − 1/λ)·ν)
//! ```
//!
//! summed over cycles into Λ; accept H1 at Λ ≥ ln A = ln((1 − β)/α), H0 at Λ ≤ ln B = ln(β/(1 − α)), and
//! restart after either. λ > 1 is the noise test (upper tail), λ < 1 the collapse test (lower tail: a stuck
//! meter's noise vanishes); the formula and the thresholds are the same.
//!
//! Wald's operating characteristic (the probability L of accepting H0) at a true ratio s is parametric in
//! h ≠ 0 (from E[e^{h·z}] = 1):
//!
//! ```text
//! s(h) = (1 − λ^(−h)) / (h·(1 − 1/λ)),     L(h) = (A^h − 1) / (A^h − B^h)
//! ASN  = (L·ln B + (1 − L)·ln A) / E[z | s],   E[z | s] = (k/2)·(−ln λ + (1 − 1/λ)·s)
//! ```
//!
//! (h = 1 gives s = 1, L = 1 − α; h = −1 gives s = λ, L = β.)
//!
//! The meters' ν comes from second differences of the raw INS − meter differences ([`crate::gate`]), which
//! are correlated (lag 1: −2/3, lag 2: 1/6), so a cycle of n second differences counts as k = 18n/35
//! (the χ² with the same variance of ν: Var ν = 2·(1 + 2·(2/3)² + 2·(1/6)²)/n = (35/9)/n = 2/k).
//! [`simulate`] runs the test on exactly that statistic from white noise, so the approximation is checked, not
//! assumed.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{ChiSquared, Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Effective degrees of freedom of a mean of n squared second differences of white noise: 18n/35.
pub fn second_difference_dof(n: f64) -> f64 {
    18.0 * n / 35.0
}

/// Outcome of one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    Continue,
    /// H0 accepted (the test restarted).
    AcceptH0,
    /// H1 accepted (the test restarted).
    AcceptH1,
}

/// One variance test: H0 σ² against H1 λσ², with its running Λ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VarianceSprt {
    pub lambda: f64,
    /// ln B = ln(β/(1 − α)).
    pub ln_lower: f64,
    /// ln A = ln((1 − β)/α).
    pub ln_upper: f64,
    /// Λ after the last update (before a restart it caused: the value the decision was taken on).
    pub llr: f64,
    /// Λ the next update adds to (0 after a decision).
    running: f64,
    /// Cycles in the running test.
    pub count: u64,
}

impl VarianceSprt {
    pub fn new(lambda: f64, alpha: f64, beta: f64) -> VarianceSprt {
        VarianceSprt {
            lambda,
            ln_lower: (beta / (1.0 - alpha)).ln(),
            ln_upper: ((1.0 - beta) / alpha).ln(),
            llr: 0.0,
            running: 0.0,
            count: 0,
        }
    }

    /// z of one cycle with ratio `nu` and `k` degrees of freedom.
    pub fn increment(&self, k: f64, nu: f64) -> f64 {
        0.5 * k * (-self.lambda.ln() + (1.0 - 1.0 / self.lambda) * nu)
    }

    /// Adds one cycle; restarts after a decision. A cycle with k ≤ 0 (no data) changes nothing.
    pub fn update(&mut self, k: f64, nu: f64) -> Verdict {
        if k <= 0.0 || !nu.is_finite() {
            return Verdict::Continue;
        }
        self.running += self.increment(k, nu);
        self.count += 1;
        self.llr = self.running;
        let verdict = if self.running >= self.ln_upper {
            Verdict::AcceptH1
        } else if self.running <= self.ln_lower {
            Verdict::AcceptH0
        } else {
            Verdict::Continue
        };
        if verdict != Verdict::Continue {
            self.restart();
        }
        verdict
    }

    pub fn restart(&mut self) {
        self.running = 0.0;
        self.count = 0;
    }
}

/// Wald's OC and ASN at a true variance ratio `s` (see the module doc): (P(accept H1), ASN in cycles).
pub fn wald(lambda: f64, alpha: f64, beta: f64, k: f64, s: f64) -> (f64, f64) {
    let ln_a = ((1.0 - beta) / alpha).ln();
    let ln_b = (beta / (1.0 - alpha)).ln();
    let s_of = |h: f64| {
        if h.abs() < 1e-12 {
            lambda.ln() / (1.0 - 1.0 / lambda)
        } else {
            (1.0 - lambda.powf(-h)) / (h * (1.0 - 1.0 / lambda))
        }
    };
    // s(h) is monotone in h: decreasing for λ > 1, increasing for λ < 1. Bisect on a wide bracket.
    let (mut lo, mut hi) = (-60.0_f64, 60.0_f64);
    let decreasing = s_of(lo) > s_of(hi);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let above = s_of(mid) > s;
        if above == decreasing {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let h = 0.5 * (lo + hi);
    let l = if h.abs() < 1e-9 {
        ln_a / (ln_a - ln_b)
    } else {
        let (ah, bh) = ((h * ln_a).exp(), (h * ln_b).exp());
        (ah - 1.0) / (ah - bh)
    };
    let ez = 0.5 * k * (-lambda.ln() + (1.0 - 1.0 / lambda) * s);
    let asn = if ez.abs() < 1e-12 {
        -ln_a * ln_b / (0.5 * k * (1.0 - 1.0 / lambda).powi(2) * s * s)
    } else {
        (l * ln_b + (1.0 - l) * ln_a) / ez
    };
    (1.0 - l, asn)
}

/// What [`simulate`] draws per cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// ν = s·χ²_k/k exactly (the test's own model).
    ChiSquared,
    /// ν from n squared second differences of white noise of variance s, k = 18n/35 (what the meters use).
    SecondDifferences,
}

/// The test alone: empirical P(H1) and ASN next to Wald's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OcReport {
    pub lambda: f64,
    pub alpha: f64,
    pub beta: f64,
    pub statistic: Statistic,
    /// Second differences per cycle (SecondDifferences), or k/… for ChiSquared the dof.
    pub samples_per_cycle: u64,
    pub dof_per_cycle: f64,
    /// The true variance ratio s.
    pub level: f64,
    pub runs: u64,
    pub seed: u64,
    pub p_accept_h1: f64,
    pub p_accept_h1_se: f64,
    pub asn: f64,
    pub asn_se: f64,
    pub wald_p_accept_h1: f64,
    pub wald_asn: f64,
    /// Runs abandoned after 10 000 cycles.
    pub undecided: u64,
}

/// Runs `runs` independent tests (seeded) at true ratio `level` until each decides.
#[expect(clippy::too_many_arguments, reason = "the command line's options, one by one (`estimator variance-oc`)")]
pub fn simulate(
    lambda: f64,
    alpha: f64,
    beta: f64,
    statistic: Statistic,
    samples_per_cycle: u64,
    level: f64,
    runs: u64,
    seed: u64,
) -> OcReport {
    let n = samples_per_cycle.max(1);
    let k = match statistic {
        Statistic::ChiSquared => n as f64,
        Statistic::SecondDifferences => second_difference_dof(n as f64),
    };
    let mut rng = StdRng::seed_from_u64(seed);
    let chi = ChiSquared::new(k).expect("k > 0");
    let sd = level.sqrt();
    let (mut h1, mut decided, mut undecided) = (0u64, 0u64, 0u64);
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    for _ in 0..runs {
        let mut test = VarianceSprt::new(lambda, alpha, beta);
        // The white-noise stream of one run continues across its cycles (second differences straddle them).
        let (mut x0, mut x1) = (sd * rng.sample::<f64, _>(StandardNormal), sd * rng.sample::<f64, _>(StandardNormal));
        let mut cycles = 0u64;
        loop {
            cycles += 1;
            let nu = match statistic {
                Statistic::ChiSquared => level * chi.sample(&mut rng) / k,
                Statistic::SecondDifferences => {
                    let mut s = 0.0;
                    for _ in 0..n {
                        let x2 = sd * rng.sample::<f64, _>(StandardNormal);
                        let d = x2 - 2.0 * x1 + x0;
                        s += d * d / 6.0;
                        (x0, x1) = (x1, x2);
                    }
                    s / n as f64
                }
            };
            match test.update(k, nu) {
                Verdict::Continue if cycles < 10_000 => continue,
                Verdict::Continue => {
                    undecided += 1;
                    break;
                }
                verdict => {
                    decided += 1;
                    h1 += u64::from(verdict == Verdict::AcceptH1);
                    sum += cycles as f64;
                    sum_sq += (cycles * cycles) as f64;
                    break;
                }
            }
        }
    }
    let d = decided.max(1) as f64;
    let p = h1 as f64 / d;
    let asn = sum / d;
    let var = (sum_sq / d - asn * asn).max(0.0);
    let (wald_p, wald_asn) = wald(lambda, alpha, beta, k, level);
    OcReport {
        lambda,
        alpha,
        beta,
        statistic,
        samples_per_cycle: n,
        dof_per_cycle: k,
        level,
        runs,
        seed,
        p_accept_h1: p,
        p_accept_h1_se: (p * (1.0 - p) / d).sqrt(),
        asn,
        asn_se: (var / d).sqrt(),
        wald_p_accept_h1: wald_p,
        wald_asn,
        undecided,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wald_oc_passes_through_alpha_and_one_minus_beta() {
        for lambda in [2.0, 0.25] {
            let (p0, _) = wald(lambda, 0.05, 0.1, 10.0, 1.0);
            let (p1, _) = wald(lambda, 0.05, 0.1, 10.0, lambda);
            assert!((p0 - 0.05).abs() < 1e-6, "λ {lambda}: {p0}");
            assert!((p1 - 0.9).abs() < 1e-6, "λ {lambda}: {p1}");
        }
    }

    /// The pipeline's case: thousands of samples per cycle decide in one cycle either way.
    #[test]
    fn a_cycle_of_thousands_of_samples_decides_at_once() {
        let mut noise = VarianceSprt::new(2.0, 1e-3, 1e-2);
        let k = second_difference_dof(3600.0);
        assert_eq!(noise.update(k, 1.03), Verdict::AcceptH0);
        assert_eq!(noise.update(k, 25.0), Verdict::AcceptH1);
        let mut collapse = VarianceSprt::new(0.25, 1e-3, 1e-2);
        assert_eq!(collapse.update(k, 0.97), Verdict::AcceptH0);
        assert_eq!(collapse.update(k, 1e-6), Verdict::AcceptH1);
        assert_eq!(collapse.update(0.0, 0.0), Verdict::Continue);
    }
}
