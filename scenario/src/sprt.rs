//! The `[sprt]` table: the sequential test's constants and the mode policy's return rule (the test and the
//! policy are crate `supervisor`'s).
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
//! # Validation rules
//! 0 < alpha < 1, 0 < beta < 1, alpha + beta < 1; d_sigma, return_k_sigma and every `d` value finite and > 0;
//! `monitored` names at least one parameter, none twice, each one the reduced form estimates (f3, f4, f5);
//! every `d` key is a monitored parameter, given once (as its SI name or its alias).
//!
//! # Defaults and where they come from
//! - `alpha` = 1e-3, `beta` = 1e-2, `d_sigma` = 3: the values of the closed-loop simulation in `model.md`
//!   ("Closing the loop"), which caught every gyro step ≥ 1e-9 rad/s in its first cycle with no false switch in
//!   200 fault-free cycles. α < β because the test restarts after every decision: in fault-free operation α is
//!   paid again with every test, cycle after cycle, while β is paid only when a bias of 2d is present, and a
//!   miss costs no more than one test's length before the restarted test looks again. With d = 3σ decisions
//!   usually take one cycle; d near 1σ makes the test genuinely sequential (several cycles, per Wald's ASN).
//! - `monitored` = f3, f4, f5: the seed's quality indicators, the initial errors the reduced form estimates.
//! - `return_k_sigma` = 3: the full → reduced rule |f̃| ≤ k·σ (`supervisor::policy`); at 3σ a truly
//!   compensated parameter fails the check with probability 0.27 % per cycle.
//! - `one_sided` = false: the seed's one-sided test misses negative biases (`model.md`).

use std::collections::BTreeMap;

use model::{Param, ParamSet};
use serde::{Deserialize, Serialize};
use toml::Spanned;

use crate::error::ScenarioError;
use crate::file::SprtTable;
use crate::scenario::Checker;

pub const DEFAULT_ALPHA: f64 = 1e-3;
pub const DEFAULT_BETA: f64 = 1e-2;
pub const DEFAULT_D_SIGMA: f64 = 3.0;
pub const DEFAULT_RETURN_K_SIGMA: f64 = 3.0;
/// f3, f4, f5.
pub const DEFAULT_MONITORED: [Param; 3] = [Param::InitialVelocity, Param::InitialTilt, Param::InitialPosition];
/// The parameters a monitored test may watch: those the reduced form estimates.
pub const MONITORABLE: ParamSet = ParamSet::REDUCED_DEFAULT;

/// `[sprt]`, validated (the rules and defaults are in the module doc). Serde, so the supervisor's checkpoint
/// can hold it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SprtSettings {
    /// Error of the first kind of each parameter's whole test (split α/2 per side in the two-sided form).
    pub alpha: f64,
    /// Error of the second kind (per side).
    pub beta: f64,
    /// The parameters with a test, in the order written.
    pub monitored: Vec<Param>,
    /// d in the parameter's SI unit (m/s, rad, m), for the monitored parameters named in the file's `d`.
    pub d_si: BTreeMap<Param, f64>,
    /// d as a multiple of each cycle's σ, for the monitored parameters not in `d_si`.
    pub d_sigma: f64,
    /// k of the full → reduced rule |f̃| ≤ k·σ.
    pub return_k_sigma: f64,
    /// The seed's one-sided test (positive bias only) instead of the two-sided one.
    pub one_sided: bool,
}

impl Default for SprtSettings {
    fn default() -> Self {
        SprtSettings {
            alpha: DEFAULT_ALPHA,
            beta: DEFAULT_BETA,
            monitored: DEFAULT_MONITORED.to_vec(),
            d_si: BTreeMap::new(),
            d_sigma: DEFAULT_D_SIGMA,
            return_k_sigma: DEFAULT_RETURN_K_SIGMA,
            one_sided: false,
        }
    }
}

impl SprtSettings {
    /// d in SI for `param`, if the file gives one (else the test uses `d_sigma`).
    pub fn d_si_of(&self, param: Param) -> Option<f64> {
        self.d_si.get(&param).copied()
    }
}

const TABLE: &str = "[sprt]";
const FINITE_POSITIVE: &str = "must satisfy a finite value > 0";

impl Checker<'_> {
    /// `[sprt]` against the rules of the module doc; an absent key keeps its default.
    pub(crate) fn sprt(&self, raw: &Spanned<SprtTable>) -> Result<SprtSettings, ScenarioError> {
        let table = raw.get_ref();
        let mut s = SprtSettings::default();
        let open_unit = |v: f64| v > 0.0 && v < 1.0;
        if let Some(v) = &table.alpha {
            s.alpha = self.check(TABLE, "alpha", v, open_unit(*v.get_ref()), "must satisfy 0 < alpha < 1")?;
        }
        if let Some(v) = &table.beta {
            s.beta = self.check(TABLE, "beta", v, open_unit(*v.get_ref()), "must satisfy 0 < beta < 1")?;
        }
        if s.alpha + s.beta >= 1.0 {
            let (key, at) = match (&table.beta, &table.alpha) {
                (Some(b), _) => ("beta", b),
                (None, Some(a)) => ("alpha", a),
                (None, None) => unreachable!("the defaults satisfy alpha + beta < 1"),
            };
            let rule = format!("must satisfy alpha + beta < 1 (alpha + beta = {})", s.alpha + s.beta);
            return Err(self.invalid(TABLE, key, at, &rule));
        }
        let finite_positive = |v: &Spanned<f64>| v.get_ref().is_finite() && *v.get_ref() > 0.0;
        if let Some(v) = &table.d_sigma {
            s.d_sigma = self.check(TABLE, "d_sigma", v, finite_positive(v), FINITE_POSITIVE)?;
        }
        if let Some(v) = &table.return_k_sigma {
            s.return_k_sigma = self.check(TABLE, "return_k_sigma", v, finite_positive(v), FINITE_POSITIVE)?;
        }
        if let Some(v) = &table.one_sided {
            s.one_sided = *v.get_ref();
        }
        if let Some(names) = &table.monitored {
            s.monitored = self.monitored(names)?;
        }
        if let Some(d) = &table.d {
            s.d_si = self.d_si(d.get_ref(), &s.monitored)?;
        }
        Ok(s)
    }

    /// `monitored`: parameter names, at least one, none twice, each estimated by the reduced form.
    fn monitored(&self, names: &Spanned<Vec<Spanned<String>>>) -> Result<Vec<Param>, ScenarioError> {
        if names.get_ref().is_empty() {
            return Err(self.invalid(TABLE, "monitored", names, "must name at least one parameter"));
        }
        let mut params = Vec::new();
        for name in names.get_ref() {
            let param: Param = name
                .get_ref()
                .parse()
                .map_err(|e: model::ParamParseError| self.invalid(TABLE, "monitored", name, &e.to_string()))?;
            if params.contains(&param) {
                return Err(self.invalid(TABLE, "monitored", name, &format!("{param} is given twice")));
            }
            if !MONITORABLE.contains(param) {
                let rule = format!("{param} is not estimated by the reduced form ({})", MONITORABLE.names().join(", "));
                return Err(self.invalid(TABLE, "monitored", name, &rule));
            }
            params.push(param);
        }
        Ok(params)
    }

    /// `d`: d in SI by parameter name, each a monitored parameter given once, each value finite and > 0.
    fn d_si(
        &self,
        entries: &BTreeMap<Spanned<String>, Spanned<f64>>,
        monitored: &[Param],
    ) -> Result<BTreeMap<Param, f64>, ScenarioError> {
        let mut in_file_order: Vec<_> = entries.iter().collect();
        in_file_order.sort_by_key(|(name, _)| name.span().start);
        let mut d_si = BTreeMap::new();
        for (name, value) in in_file_order {
            let key = format!("d.{}", name.get_ref());
            let param: Param = name
                .get_ref()
                .parse()
                .map_err(|e: model::ParamParseError| self.invalid(TABLE, &key, value, &e.to_string()))?;
            if d_si.contains_key(&param) {
                return Err(self.invalid(TABLE, &key, value, &format!("{param} is given twice")));
            }
            if !monitored.contains(&param) {
                let monitored = monitored.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ");
                return Err(self.invalid(TABLE, &key, value, &format!("{param} is not in monitored ({monitored})")));
            }
            let finite_positive = value.get_ref().is_finite() && *value.get_ref() > 0.0;
            d_si.insert(param, self.check(TABLE, &key, value, finite_positive, FINITE_POSITIVE)?);
        }
        Ok(d_si)
    }
}
