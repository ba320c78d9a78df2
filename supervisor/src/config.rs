//! The scenario's `[sprt]` settings ([`scenario::SprtSettings`], parsed and validated by crate `scenario`,
//! where its keys, rules and defaults are documented) turned into the constants of each parameter's test.

use model::Param;
use scenario::SprtSettings;

use crate::sprt::{Form, InvalidValue, Separation, SprtSpec};

/// Settings the policy cannot use; each variant names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("[sprt] {0}")]
    Value(#[from] InvalidValue),
    #[error("[sprt] monitored: {param} is not estimated by the reduced form ({reduced})")]
    NotInReduced { param: Param, reduced: String },
}

impl SprtSpec {
    /// The test constants for `param` under `settings`: d in SI if `[sprt] d` names it, else `d_sigma`.
    pub fn for_param(settings: &SprtSettings, param: Param) -> SprtSpec {
        let separation = settings.d_si_of(param).map_or(Separation::Sigma(settings.d_sigma), Separation::Si);
        let form = if settings.one_sided { Form::OneSided } else { Form::TwoSided };
        SprtSpec { alpha: settings.alpha, beta: settings.beta, separation, form }
    }
}
