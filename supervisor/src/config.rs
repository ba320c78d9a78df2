//! The `[sprt]` table of a scenario: the sequential test's constants and the mode policy's return rule.
//!
//! ```toml
//! [sprt]
//! alpha = 0.001                      # error of the first kind of each parameter's test
//! beta = 0.01                        # error of the second kind
//! monitored = ["f3", "initial_tilt_rad", "f5"]
//! d_sigma = 3.0                      # d = 3σ_j for every monitored parameter without an SI entry in `d`
//! d = { initial_velocity_mps = 0.01 }   # d in SI for the parameters named here
//! return_k_sigma = 3.0               # full → reduced when every dropped estimate is within 3σ of zero
//! one_sided = false                  # true: the seed's test for positive bias only
//! ```
//!
//! # Defaults and where they come from
//! - `alpha` = 1e-3, `beta` = 1e-2, `d_sigma` = 3: the values of the closed-loop simulation in `model.md`
//!   ("Closing the loop"), which caught every gyro step ≥ 1e-9 rad/s in its first cycle with no false switch in
//!   200 fault-free cycles. α < β because the test restarts after every decision: in fault-free operation α is
//!   paid again with every test, cycle after cycle, while β is paid only when a bias of 2d is present, and a
//!   miss costs no more than one test's length before the restarted test looks again. With d = 3σ decisions
//!   usually take one cycle; d near 1σ makes the test genuinely sequential (several cycles, per Wald's ASN).
//! - `monitored` = f3, f4, f5: the seed's quality indicators, the initial errors the reduced form estimates.
//! - `return_k_sigma` = 3: see [`crate::policy`] for the rule; at 3σ a truly compensated parameter fails the
//!   check with probability 0.27 % per cycle.
//! - `one_sided` = false: the seed's one-sided test misses negative biases (`model.md`).

use std::collections::BTreeMap;

use model::{Param, ParamParseError};
use serde::{Deserialize, Serialize};

use crate::sprt::{Form, InvalidValue, Separation, SprtSpec};

pub const DEFAULT_ALPHA: f64 = 1e-3;
pub const DEFAULT_BETA: f64 = 1e-2;
pub const DEFAULT_D_SIGMA: f64 = 3.0;
pub const DEFAULT_RETURN_K_SIGMA: f64 = 3.0;
/// f3, f4, f5.
pub const DEFAULT_MONITORED: [Param; 3] = [Param::InitialVelocity, Param::InitialTilt, Param::InitialPosition];

/// The `[sprt]` table (see the module doc). Build with `Default` or deserialize, then [`SprtConfig::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SprtConfig {
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// The parameters with a test, by SI name or alias.
    #[serde(default = "default_monitored")]
    pub monitored: Vec<Param>,
    /// d in SI for some monitored parameters, keyed by SI name or alias; the others use `d_sigma`.
    #[serde(default)]
    pub d: BTreeMap<String, f64>,
    /// d as a multiple of each cycle's σ, for the monitored parameters not in `d`.
    #[serde(default = "default_d_sigma")]
    pub d_sigma: f64,
    /// k of the full → reduced rule |f̃| ≤ k·σ.
    #[serde(default = "default_return_k_sigma")]
    pub return_k_sigma: f64,
    /// The seed's one-sided test (positive bias only) instead of the two-sided one.
    #[serde(default)]
    pub one_sided: bool,
}

fn default_alpha() -> f64 {
    DEFAULT_ALPHA
}
fn default_beta() -> f64 {
    DEFAULT_BETA
}
fn default_monitored() -> Vec<Param> {
    DEFAULT_MONITORED.to_vec()
}
fn default_d_sigma() -> f64 {
    DEFAULT_D_SIGMA
}
fn default_return_k_sigma() -> f64 {
    DEFAULT_RETURN_K_SIGMA
}

impl Default for SprtConfig {
    fn default() -> Self {
        SprtConfig {
            alpha: DEFAULT_ALPHA,
            beta: DEFAULT_BETA,
            monitored: default_monitored(),
            d: BTreeMap::new(),
            d_sigma: DEFAULT_D_SIGMA,
            return_k_sigma: DEFAULT_RETURN_K_SIGMA,
            one_sided: false,
        }
    }
}

/// A `[sprt]` value that cannot be used; each variant names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("[sprt] {0}")]
    Value(#[from] InvalidValue),
    #[error("[sprt] {key}: {source}")]
    UnknownParam { key: String, source: ParamParseError },
    #[error("[sprt] {key}: {param} is given twice")]
    Duplicate { key: String, param: Param },
    #[error("[sprt] monitored: must name at least one parameter")]
    NoneMonitored,
    #[error("[sprt] d.{name}: {param} is not in monitored ({monitored})")]
    NotMonitored { name: String, param: Param, monitored: String },
    #[error("[sprt] monitored: {param} is not estimated by the reduced form ({reduced})")]
    NotInReduced { param: Param, reduced: String },
}

impl SprtConfig {
    /// Checks every key: 0 < α < 1, 0 < β < 1, α + β < 1, d_sigma > 0, every `d` value > 0, return_k_sigma > 0
    /// (all finite), monitored non-empty without repeats, every `d` key a monitored parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        SprtSpec { separation: Separation::Sigma(self.d_sigma), ..self.base_spec() }.validate()?;
        if !(self.return_k_sigma > 0.0 && self.return_k_sigma.is_finite()) {
            let rule = "a finite value > 0";
            return Err(InvalidValue { key: "return_k_sigma".into(), value: self.return_k_sigma, rule }.into());
        }
        if self.monitored.is_empty() {
            return Err(ConfigError::NoneMonitored);
        }
        for (i, p) in self.monitored.iter().enumerate() {
            if self.monitored[..i].contains(p) {
                return Err(ConfigError::Duplicate { key: "monitored".into(), param: *p });
            }
        }
        let mut seen = Vec::new();
        for (name, &value) in &self.d {
            let key = format!("d.{name}");
            let param: Param = name.parse().map_err(|source| ConfigError::UnknownParam { key: key.clone(), source })?;
            if seen.contains(&param) {
                return Err(ConfigError::Duplicate { key, param });
            }
            seen.push(param);
            if !self.monitored.contains(&param) {
                let monitored = self.monitored.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ");
                return Err(ConfigError::NotMonitored { name: name.clone(), param, monitored });
            }
            SprtSpec { separation: Separation::Si(value), ..self.base_spec() }
                .validate()
                .map_err(|e| InvalidValue { key, ..e })?;
        }
        Ok(())
    }

    fn base_spec(&self) -> SprtSpec {
        let form = if self.one_sided { Form::OneSided } else { Form::TwoSided };
        SprtSpec { alpha: self.alpha, beta: self.beta, separation: Separation::Sigma(self.d_sigma), form }
    }

    /// d for one parameter: its SI entry in `d` if any, else `d_sigma`.
    pub fn separation(&self, param: Param) -> Separation {
        self.d
            .iter()
            .find(|(name, _)| name.parse::<Param>() == Ok(param))
            .map_or(Separation::Sigma(self.d_sigma), |(_, &d)| Separation::Si(d))
    }

    /// The test constants for one parameter (assumes a validated config).
    pub fn spec(&self, param: Param) -> SprtSpec {
        SprtSpec { separation: self.separation(param), ..self.base_spec() }
    }
}
