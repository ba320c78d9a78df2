//! Exact (Clopper–Pearson) confidence intervals for a binomial proportion, and nearest-rank percentiles.
//!
//! For x successes in n trials the two-sided 1 − α interval is
//! [B⁻¹(α/2; x, n − x + 1), B⁻¹(1 − α/2; x + 1, n − x)], B⁻¹ the quantile of the beta distribution
//! (0 for x = 0 and 1 for x = n at the ends). The beta CDF is the regularized incomplete beta function
//! I_z(a, b), evaluated with its continued fraction (modified Lentz), and inverted by bisection.

use serde::{Deserialize, Serialize};

/// A proportion x/n with its two-sided 95 % Clopper–Pearson interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Proportion {
    pub count: u64,
    pub trials: u64,
    /// x/n (NaN without trials).
    pub estimate: f64,
    pub lower_95: f64,
    pub upper_95: f64,
}

impl Proportion {
    /// x of n, with its 95 % interval.
    pub fn of(count: u64, trials: u64) -> Proportion {
        let (lower_95, upper_95) = clopper_pearson(count, trials, 0.05);
        let estimate = if trials == 0 { f64::NAN } else { count as f64 / trials as f64 };
        Proportion { count, trials, estimate, lower_95, upper_95 }
    }
}

/// The two-sided 1 − `alpha` Clopper–Pearson interval of `x` successes in `n` trials ((0, 1) for n = 0).
pub fn clopper_pearson(x: u64, n: u64, alpha: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (xf, nf) = (x as f64, n as f64);
    let lower = if x == 0 { 0.0 } else { beta_quantile(alpha / 2.0, xf, nf - xf + 1.0) };
    let upper = if x == n { 1.0 } else { beta_quantile(1.0 - alpha / 2.0, xf + 1.0, nf - xf) };
    (lower, upper)
}

/// The p-quantile of Beta(a, b): the z with I_z(a, b) = p, by bisection to 1e-15.
pub fn beta_quantile(p: f64, a: f64, b: f64) -> f64 {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if regularized_beta(mid, a, b) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// I_z(a, b) = B(z; a, b)/B(a, b), from the continued fraction of z^a (1 − z)^b / (a B(a, b)), on the side
/// where it converges fast (z < (a + 1)/(a + b + 2), else through I_z(a, b) = 1 − I_{1−z}(b, a)).
pub fn regularized_beta(z: f64, a: f64, b: f64) -> f64 {
    if z <= 0.0 {
        return 0.0;
    }
    if z >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * z.ln() + b * (1.0 - z).ln();
    if z < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_fraction(z, a, b) / a
    } else {
        1.0 - ln_front.exp() * beta_fraction(1.0 - z, b, a) / b
    }
}

/// The continued fraction of the incomplete beta function (modified Lentz, relative accuracy 1e-15).
fn beta_fraction(z: f64, a: f64, b: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * z / qap;
    d = 1.0 / if d.abs() < TINY { TINY } else { d };
    let mut h = d;
    for m in 1..10_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        for aa in [m * (b - m) * z / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * z / ((a + m2) * (qap + m2))] {
            d = 1.0 + aa * d;
            d = 1.0 / if d.abs() < TINY { TINY } else { d };
            c = 1.0 + aa / c;
            c = if c.abs() < TINY { TINY } else { c };
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, nine coefficients: relative error below 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let sum = G[0] + G.iter().enumerate().skip(1).map(|(i, g)| g / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + sum.ln()
}

/// The nearest-rank percentiles p50, p90, p99 and the maximum of some values. Of no values they are NaN,
/// which JSON writes as `null` and reads back as NaN.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub count: u64,
    #[serde(deserialize_with = "nan_if_null")]
    pub p50: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub p90: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub p99: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
}

/// A number, or `null` (what serde_json writes for NaN) as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

impl Percentiles {
    /// Of `values` (NaN figures when empty).
    pub fn of(values: &[f64]) -> Percentiles {
        let mut sorted: Vec<f64> = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let rank = |q: f64| {
            if sorted.is_empty() {
                return f64::NAN;
            }
            let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
            sorted[k - 1]
        };
        let mean = if sorted.is_empty() { f64::NAN } else { sorted.iter().sum::<f64>() / sorted.len() as f64 };
        Percentiles {
            count: sorted.len() as u64,
            p50: rank(0.5),
            p90: rank(0.9),
            p99: rank(0.99),
            max: sorted.last().copied().unwrap_or(f64::NAN),
            mean,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// P(X ≥ x) and P(X ≤ x) for X ~ Binomial(n, p), by direct summation in logs.
    fn binomial_tails(x: u64, n: u64, p: f64) -> (f64, f64) {
        let pmf = |k: u64| {
            let (k, n) = (k as f64, n as f64);
            (ln_gamma(n + 1.0) - ln_gamma(k + 1.0) - ln_gamma(n - k + 1.0) + k * p.ln() + (n - k) * (1.0 - p).ln())
                .exp()
        };
        ((x..=n).map(pmf).sum(), (0..=x).map(pmf).sum())
    }

    /// The interval's ends are where the binomial tails are α/2, its definition; 0/10 and 10/10 in closed form
    /// (1 − 0.025^(1/10) and 0.025^(1/10)).
    #[test]
    fn clopper_pearson_ends_are_where_the_tails_are_alpha_over_two() {
        for (x, n) in [(3, 10), (5, 1000), (1, 7), (40, 41), (17, 100_000)] {
            let (lower, upper) = clopper_pearson(x, n, 0.05);
            let (upper_tail, _) = binomial_tails(x, n, lower);
            let (_, lower_tail) = binomial_tails(x, n, upper);
            assert!((upper_tail - 0.025).abs() < 1e-9 && (lower_tail - 0.025).abs() < 1e-9, "{x}/{n}");
        }
        let edge = 0.025f64.powf(0.1);
        assert!((clopper_pearson(0, 10, 0.05).1 - (1.0 - edge)).abs() < 1e-12);
        assert!((clopper_pearson(10, 10, 0.05).0 - edge).abs() < 1e-12);
    }

    #[test]
    fn ln_gamma_and_the_beta_function_agree_with_closed_forms() {
        assert!((ln_gamma(10.0) - 362_880f64.ln()).abs() < 1e-12);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-12);
        // I_z(1, b) = 1 − (1 − z)^b; I_z(a, 1) = z^a.
        assert!((regularized_beta(0.3, 1.0, 4.0) - (1.0 - 0.7f64.powi(4))).abs() < 1e-14);
        assert!((regularized_beta(0.3, 5.0, 1.0) - 0.3f64.powi(5)).abs() < 1e-14);
    }

    #[test]
    fn nearest_rank_percentiles() {
        let values: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = Percentiles::of(&values);
        assert_eq!((p.p50, p.p90, p.p99, p.max, p.mean), (50.0, 90.0, 99.0, 100.0, 50.5));
        assert!(Percentiles::of(&[]).p50.is_nan());
    }
}
