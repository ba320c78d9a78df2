//! The test alone on simulated sequences: the empirical operating characteristic and average sample number
//! next to Wald's ([`crate::wald`]). This is what `supervisor oc` prints.
//!
//! Each run draws i.i.d. estimates f̃_j ~ N(level, σ²) (seeded `StdRng`, `rand_distr::Normal`) into a fresh
//! [`Sprt`] until it decides, or until `max_cycles`, when the run is counted as undecided and left out of the
//! rates and the mean. Runs are independent, so `p_accept_h1` has the binomial standard error
//! √(p(1 − p)/n) and `asn` the standard error s/√n of a mean (n: decided runs), both reported.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::sprt::{Form, InvalidValue, Separation, Sprt, SprtSpec, Verdict};
use crate::wald;

/// Default cap on the cycles of one run.
pub const DEFAULT_MAX_CYCLES: u64 = 100_000;

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OcInput {
    pub spec: SprtSpec,
    /// σ of every estimate (SI).
    pub sigma: f64,
    /// The true mean of the estimates, a (SI).
    pub level: f64,
    pub runs: u64,
    pub seed: u64,
    /// Cycles after which a run is abandoned as undecided.
    pub max_cycles: u64,
}

/// The simulation's result next to Wald's approximations, with the inputs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OcReport {
    pub alpha: f64,
    pub beta: f64,
    /// d in SI (for `d_sigma` input: d_sigma·σ).
    pub d: f64,
    /// d/σ.
    pub d_sigma: f64,
    pub sigma: f64,
    pub level: f64,
    pub runs: u64,
    pub seed: u64,
    pub one_sided: bool,
    pub max_cycles: u64,
    /// Fraction of decided runs that accepted H1.
    pub p_accept_h1: f64,
    /// Its binomial standard error.
    pub p_accept_h1_se: f64,
    /// Mean number of cycles to a decision over decided runs.
    pub asn: f64,
    /// Its standard error.
    pub asn_se: f64,
    /// The longest decided run, in cycles.
    pub longest_run: u64,
    pub wald_p_accept_h1: f64,
    pub wald_asn: f64,
    pub accepted_h0: u64,
    pub accepted_h1_positive: u64,
    pub accepted_h1_negative: u64,
    /// Runs that reached `max_cycles` without a decision.
    pub undecided: u64,
}

/// An input the simulation cannot run with, named by its key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OcError {
    #[error(transparent)]
    Spec(#[from] InvalidValue),
    #[error("{key} = {value}: must satisfy {rule}")]
    Input { key: &'static str, value: f64, rule: &'static str },
}

impl OcError {
    /// The key, the value and the rule it broke.
    pub fn parts(&self) -> (&str, f64, &str) {
        match self {
            OcError::Spec(InvalidValue { key, value, rule }) => (key, *value, rule),
            OcError::Input { key, value, rule } => (key, *value, rule),
        }
    }
}

fn check(ok: bool, key: &'static str, value: f64, rule: &'static str) -> Result<(), OcError> {
    if ok { Ok(()) } else { Err(OcError::Input { key, value, rule }) }
}

/// Runs the simulation (see the module doc).
pub fn run_oc(input: &OcInput) -> Result<OcReport, OcError> {
    input.spec.validate()?;
    check(input.sigma > 0.0 && input.sigma.is_finite(), "sigma", input.sigma, "a finite value > 0")?;
    check(input.level.is_finite(), "level", input.level, "a finite value")?;
    check(input.runs > 0, "runs", input.runs as f64, "runs > 0")?;
    check(input.max_cycles > 0, "max_cycles", input.max_cycles as f64, "max_cycles > 0")?;

    let normal = Normal::new(input.level, input.sigma).expect("σ checked above");
    let mut rng = StdRng::seed_from_u64(input.seed);
    let mut sprt = Sprt::new(input.spec)?;
    let (mut h0, mut h1_pos, mut h1_neg, mut undecided) = (0u64, 0u64, 0u64, 0u64);
    let (mut sum, mut sum_sq, mut longest) = (0.0f64, 0.0f64, 0u64);
    for _ in 0..input.runs {
        sprt.restart();
        let mut verdict = Verdict::Continue;
        while verdict == Verdict::Continue && sprt.count() < input.max_cycles {
            verdict = sprt.update(normal.sample(&mut rng), input.sigma).expect("finite normal sample");
        }
        match verdict {
            Verdict::Continue => {
                undecided += 1;
                continue;
            }
            Verdict::AcceptH0 => h0 += 1,
            Verdict::AcceptH1(side) if side.sign() > 0.0 => h1_pos += 1,
            Verdict::AcceptH1(_) => h1_neg += 1,
        }
        let m = sprt.count();
        sum += m as f64;
        sum_sq += (m as f64).powi(2);
        longest = longest.max(m);
    }

    let decided = (h0 + h1_pos + h1_neg) as f64;
    let p = (h1_pos + h1_neg) as f64 / decided;
    let asn = sum / decided;
    let var = (sum_sq / decided - asn * asn).max(0.0) * decided / (decided - 1.0).max(1.0);
    let wald = wald::approximate(&input.spec, input.sigma, input.level);
    let d = input.spec.separation.d_si(input.sigma);
    Ok(OcReport {
        alpha: input.spec.alpha,
        beta: input.spec.beta,
        d,
        d_sigma: d / input.sigma,
        sigma: input.sigma,
        level: input.level,
        runs: input.runs,
        seed: input.seed,
        one_sided: input.spec.form == Form::OneSided,
        max_cycles: input.max_cycles,
        p_accept_h1: p,
        p_accept_h1_se: (p * (1.0 - p) / decided).sqrt(),
        asn,
        asn_se: (var / decided).sqrt(),
        longest_run: longest,
        wald_p_accept_h1: wald.p_accept_h1(),
        wald_asn: wald.asn,
        accepted_h0: h0,
        accepted_h1_positive: h1_pos,
        accepted_h1_negative: h1_neg,
        undecided,
    })
}

/// A spec from the CLI's numbers: `d` in SI, or `d_sigma` if given instead.
pub fn spec_from_cli(alpha: f64, beta: f64, d: Option<f64>, d_sigma: Option<f64>, one_sided: bool) -> SprtSpec {
    let separation = match (d, d_sigma) {
        (Some(d), _) => Separation::Si(d),
        (None, Some(k)) => Separation::Sigma(k),
        (None, None) => Separation::Sigma(scenario::sprt::DEFAULT_D_SIGMA),
    };
    let form = if one_sided { Form::OneSided } else { Form::TwoSided };
    SprtSpec { alpha, beta, separation, form }
}
