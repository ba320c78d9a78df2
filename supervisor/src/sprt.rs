//! Wald's sequential probability ratio test on per-cycle estimates (`model.md`, "The sequential test"; seed,
//! "Sequential analysis").
//!
//! # One side
//! For the estimate f̃_j of one disturbance in cycle j, with its own standard deviation σ_j, the hypotheses are
//! a0 = 0 ("no systematic error worth compensating") and a1 = s·2d with s = +1 or −1 (d: the largest systematic
//! error that may be neglected). The log-likelihood-ratio increment of N(a1, σ_j²) against N(a0, σ_j²) is
//!
//! ```text
//! z_j = (a1 − a0)/σ_j² · (f̃_j − (a0 + a1)/2)            Λ_M = Σ_{j=1..M} z_j
//! accept a1 when Λ_M ≥ ln A = ln((1 − β)/α)
//! accept a0 when Λ_M ≤ ln B = ln(β/(1 − α))            otherwise continue.
//! ```
//!
//! The seed prints the criterion as A < L_M < B with the two names swapped; here `ln_upper` = ln((1 − β)/α) and
//! `ln_lower` = ln(β/(1 − α)), always ln_lower < 0 < ln_upper when α + β < 1. For a constant σ the criterion is
//! the seed's inequality on the sum of the estimates, σ²/(2d)·ln B + M·d < Σ f̃_j < σ²/(2d)·ln A + M·d
//! ([`seed_sum_bounds`]); σ may differ from cycle to cycle here, and Λ stays the exact log likelihood ratio of
//! the M independent estimates, so Wald's bounds α' ≤ α/(1 − β), β' ≤ β/(1 − α) still hold.
//!
//! # d in SI or in units of σ ([`Separation`])
//! With `Separation::Si(d)`, a1 = ±2d in the parameter's SI unit for every cycle. With `Separation::Sigma(k)`,
//! a1 = ±2k·σ_j in cycle j, so z_j = ±2k·(f̃_j/σ_j ∓ k): the test then runs on the standardized estimates
//! u_j = f̃_j/σ_j and asks "is the bias 0, or 2k of each cycle's own σ?". For a constant σ the two are the same
//! test (d = k·σ). When σ varies, the neglectable level follows the precision of each cycle: a bias of fixed SI
//! size b is 2k σ_j-units in some cycles and less in others, so Wald's OC in terms of b holds only cycle by cycle;
//! α' ≤ α/(1 − β) still holds (H0 is simple), and β' ≤ β/(1 − α) holds for the alternative "bias 2k·σ_j".
//!
//! # Two-sided form ([`Form::TwoSided`])
//! Two one-sided tests run on the same estimates, one for a1 = +2d and one for a1 = −2d, each at α/2 and β,
//! i.e. each side has ln A₂ = ln((1 − β)/(α/2)) and ln B₂ = ln(β/(1 − α/2)). A side that accepts a0 stops (its
//! verdict is kept until the test restarts). The combined test accepts H1 ("bias of either sign") as soon as
//! either side accepts its a1, and accepts H0 when both sides have accepted a0.
//!
//! The two sides cannot both accept a1: z⁺_j + z⁻_j = −4d²/σ_j² < 0 (or −4k² with d in σ units), so
//! Λ⁺ + Λ⁻ < 0; when one side reaches ln A₂ the other is below −ln A₂ ≤ ln B₂ and has accepted a0 (at that
//! cycle or before). That needs ln A₂ ≥ −ln B₂, i.e. β(1 − β) ≥ (α/2)(1 − α/2), true whenever α/2 ≤ β ≤ 1/2
//! (all the defaults). Hence, with P±(a) the probability that each side, run alone, accepts a0 at true level a,
//!
//! ```text
//! P(accept H0 | a) = P⁺(a) + P⁻(a) − 1            (exact, from the exclusivity above)
//! α' = P(accept H1 | 0) = (1 − P⁺(0)) + (1 − P⁻(0)) ≤ 2·(α/2)/(1 − β) = α/(1 − β)
//! β' = P(accept H0 | ±2d) ≤ P^±(±2d) ≤ β/(1 − α/2)   (a little tighter than the one-sided β/(1 − α))
//! ```
//!
//! so the two-sided test keeps the one-sided guarantees for α (split over both signs) and for β (at +2d and at
//! −2d). Its decision takes M = max(M⁺, M⁻) cycles: the side that accepts a1 stops the test, and by then the
//! other has accepted a0. [`crate::wald`] gives the corresponding approximations.
//!
//! # Continuous monitoring
//! After a decision the test holds its verdict; the next [`Sprt::update`] (or [`Sprt::restart`]) starts a new
//! test from Λ = 0, M = 0. Every field is serde so the state can be checkpointed and logged.
//!
//! # Independence
//! Wald's results assume the per-cycle estimates are independent given the true level. The supervisor uses
//! whatever σ_j the estimator reports (for the reduced form, the consider σ that includes the propagated
//! uncertainty of the dropped, already compensated disturbances, `model.md` "Closing the loop"). A compensation
//! residue common to successive cycles is not independent from cycle to cycle; summed over many cycles it
//! weighs more than this test assumes, so long runs of undecided cycles see a somewhat higher α' than stated.

use serde::{Deserialize, Serialize};

/// Which alternative a one-sided test looks for: a1 = +2d or a1 = −2d.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Positive,
    Negative,
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Side::Positive => "positive",
            Side::Negative => "negative",
        })
    }
}

impl Side {
    /// +1 or −1.
    pub fn sign(self) -> f64 {
        match self {
            Side::Positive => 1.0,
            Side::Negative => -1.0,
        }
    }
}

/// One-sided (the seed's a1 = +2d only) or two-sided (±2d, see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    OneSided,
    TwoSided,
}

/// Half the distance between the hypotheses: a1 = ±2d.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Separation {
    /// d in the parameter's SI unit (m/s, rad, m …).
    Si(f64),
    /// d = k·σ_j, a multiple of each cycle's own standard deviation.
    Sigma(f64),
}

impl Separation {
    /// d in SI for a cycle whose estimate has standard deviation `sigma`.
    pub fn d_si(self, sigma: f64) -> f64 {
        match self {
            Separation::Si(d) => d,
            Separation::Sigma(k) => k * sigma,
        }
    }
}

/// The two decision thresholds of one side, on Λ (natural log of the likelihood ratio).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// ln B = ln(β/(1 − α)): accept a0 at or below.
    pub ln_lower: f64,
    /// ln A = ln((1 − β)/α): accept a1 at or above.
    pub ln_upper: f64,
}

impl Thresholds {
    /// Wald's thresholds for error rates α, β of one side.
    pub fn from_error_rates(alpha: f64, beta: f64) -> Thresholds {
        Thresholds { ln_lower: (beta / (1.0 - alpha)).ln(), ln_upper: ((1.0 - beta) / alpha).ln() }
    }
}

/// The outcome of a test (or of one side) so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Between the thresholds: take another cycle.
    Continue,
    /// a0 accepted: no systematic error above d (both sides, for the two-sided form).
    AcceptH0,
    /// a1 accepted on this side: a systematic error of about 2d with this sign.
    AcceptH1(Side),
}

/// A value outside its admissible range, named by its key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: must satisfy {rule}")]
pub struct InvalidValue {
    pub key: String,
    pub value: f64,
    pub rule: &'static str,
}

/// The constants of one test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SprtSpec {
    /// Error of the first kind of the whole test (split α/2 per side in the two-sided form).
    pub alpha: f64,
    /// Error of the second kind (per side).
    pub beta: f64,
    pub separation: Separation,
    pub form: Form,
}

impl SprtSpec {
    /// Checks 0 < α < 1, 0 < β < 1, α + β < 1 and d > 0 (all finite). Keys: `alpha`, `beta`, `alpha + beta`,
    /// `d` or `d_sigma`.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        let bad = |key: &str, value: f64, rule| Err(InvalidValue { key: key.to_string(), value, rule });
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return bad("alpha", self.alpha, "0 < alpha < 1");
        }
        if !(self.beta > 0.0 && self.beta < 1.0) {
            return bad("beta", self.beta, "0 < beta < 1");
        }
        if self.alpha + self.beta >= 1.0 {
            return bad("alpha + beta", self.alpha + self.beta, "alpha + beta < 1");
        }
        let (key, value) = match self.separation {
            Separation::Si(d) => ("d", d),
            Separation::Sigma(k) => ("d_sigma", k),
        };
        if !(value > 0.0 && value.is_finite()) {
            return bad(key, value, "a finite value > 0");
        }
        Ok(())
    }

    /// α of one side: α, or α/2 in the two-sided form.
    pub fn side_alpha(&self) -> f64 {
        match self.form {
            Form::OneSided => self.alpha,
            Form::TwoSided => self.alpha / 2.0,
        }
    }

    /// The thresholds every side uses.
    pub fn thresholds(&self) -> Thresholds {
        Thresholds::from_error_rates(self.side_alpha(), self.beta)
    }
}

/// Log-likelihood-ratio increment of one estimate, z = (a1 − a0)/σ² · (f̃ − (a0 + a1)/2) (`model.md`,
/// "The sequential test").
pub fn llr_increment(estimate: f64, sigma: f64, a0: f64, a1: f64) -> f64 {
    (a1 - a0) / (sigma * sigma) * (estimate - 0.5 * (a0 + a1))
}

/// The seed's bounds on Σ_{j=1..M} f̃_j for constant σ, a0 = 0, a1 = 2d (seed, "Sequential analysis"):
/// (σ²/(2d)·ln B + M·d, σ²/(2d)·ln A + M·d). Accept a1 at or above the upper, a0 at or below the lower.
pub fn seed_sum_bounds(sigma: f64, d: f64, cycles: u64, thresholds: Thresholds) -> (f64, f64) {
    let scale = sigma * sigma / (2.0 * d);
    let drift = cycles as f64 * d;
    (scale * thresholds.ln_lower + drift, scale * thresholds.ln_upper + drift)
}

/// The state of one side: its Λ and its verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SideState {
    pub side: Side,
    /// Λ = Σ z_j over the cycles this side has taken.
    pub llr: f64,
    /// Continue, or the side's own decision (kept until the test restarts).
    pub verdict: Verdict,
}

impl SideState {
    fn new(side: Side) -> SideState {
        SideState { side, llr: 0.0, verdict: Verdict::Continue }
    }

    fn update(&mut self, estimate: f64, sigma: f64, separation: Separation, thresholds: Thresholds) {
        if self.verdict != Verdict::Continue {
            return;
        }
        let a1 = self.side.sign() * 2.0 * separation.d_si(sigma);
        self.llr += llr_increment(estimate, sigma, 0.0, a1);
        if self.llr >= thresholds.ln_upper {
            self.verdict = Verdict::AcceptH1(self.side);
        } else if self.llr <= thresholds.ln_lower {
            self.verdict = Verdict::AcceptH0;
        }
    }
}

/// An estimate or σ that cannot enter the statistic (it would poison Λ for the rest of the test).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("estimate {estimate} with sigma {sigma}: need a finite estimate and a finite sigma > 0")]
pub struct BadSample {
    pub estimate: f64,
    pub sigma: f64,
}

/// One sequential test, one- or two-sided (see the module doc), with its full state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sprt {
    spec: SprtSpec,
    thresholds: Thresholds,
    positive: SideState,
    negative: Option<SideState>,
    /// M: cycles taken by the current test.
    count: u64,
    verdict: Verdict,
    /// Decisions reached since construction (tests completed by continuous monitoring).
    completed: u64,
}

impl Sprt {
    /// A fresh test; the spec must be valid ([`SprtSpec::validate`]).
    pub fn new(spec: SprtSpec) -> Result<Sprt, InvalidValue> {
        spec.validate()?;
        let negative = (spec.form == Form::TwoSided).then(|| SideState::new(Side::Negative));
        Ok(Sprt {
            spec,
            thresholds: spec.thresholds(),
            positive: SideState::new(Side::Positive),
            negative,
            count: 0,
            verdict: Verdict::Continue,
            completed: 0,
        })
    }

    /// Takes one cycle's estimate f̃_j (SI) with its σ_j (SI). If the previous update decided, a new test
    /// starts with this estimate (continuous monitoring).
    pub fn update(&mut self, estimate: f64, sigma: f64) -> Result<Verdict, BadSample> {
        if !(estimate.is_finite() && sigma.is_finite() && sigma > 0.0) {
            return Err(BadSample { estimate, sigma });
        }
        if self.verdict != Verdict::Continue {
            self.restart();
        }
        self.count += 1;
        let (separation, thresholds) = (self.spec.separation, self.thresholds);
        self.positive.update(estimate, sigma, separation, thresholds);
        if let Some(negative) = &mut self.negative {
            negative.update(estimate, sigma, separation, thresholds);
        }
        self.verdict = self.combined();
        if self.verdict != Verdict::Continue {
            self.completed += 1;
        }
        Ok(self.verdict)
    }

    /// H1 if either side accepted a1; H0 if every side accepted a0; else continue.
    fn combined(&self) -> Verdict {
        let mut sides = std::iter::once(&self.positive).chain(self.negative.as_ref());
        if let Some(h1) = sides.clone().find(|s| matches!(s.verdict, Verdict::AcceptH1(_))) {
            h1.verdict
        } else if sides.all(|s| s.verdict == Verdict::AcceptH0) {
            Verdict::AcceptH0
        } else {
            Verdict::Continue
        }
    }

    /// Starts a new test: Λ = 0 on every side, M = 0, verdict Continue.
    pub fn restart(&mut self) {
        self.positive = SideState::new(Side::Positive);
        if let Some(negative) = &mut self.negative {
            *negative = SideState::new(Side::Negative);
        }
        self.count = 0;
        self.verdict = Verdict::Continue;
    }

    pub fn spec(&self) -> &SprtSpec {
        &self.spec
    }

    /// The thresholds of each side (ln B, ln A at the side's α).
    pub fn thresholds(&self) -> Thresholds {
        self.thresholds
    }

    /// The sides: positive first, then negative in the two-sided form.
    pub fn sides(&self) -> Vec<SideState> {
        std::iter::once(self.positive).chain(self.negative).collect()
    }

    /// Λ of one side (None for the negative side of a one-sided test).
    pub fn llr(&self, side: Side) -> Option<f64> {
        match side {
            Side::Positive => Some(self.positive.llr),
            Side::Negative => self.negative.map(|s| s.llr),
        }
    }

    /// The side to report: the one that decided H1, else the one with the larger Λ (closest to accepting a1).
    pub fn leading_side(&self) -> SideState {
        match (self.verdict, self.negative) {
            (Verdict::AcceptH1(Side::Negative), Some(negative)) => negative,
            (Verdict::AcceptH1(_), _) | (_, None) => self.positive,
            (_, Some(negative)) if negative.llr > self.positive.llr => negative,
            _ => self.positive,
        }
    }

    /// M: the number of cycles in the current test.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The current verdict (Continue while undecided).
    pub fn verdict(&self) -> Verdict {
        self.verdict
    }

    /// The number of decisions reached since construction.
    pub fn completed(&self) -> u64 {
        self.completed
    }
}
