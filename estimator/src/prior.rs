//! A priori knowledge of the disturbances (`model.md`, "Observability": the full problem needs priors).
//!
//! The prior is kept as its covariance P0 over the parameters it covers and its mean m. The MAP estimate adds
//! P0⁻¹ to Aᵀ Ψ⁻¹ A and P0⁻¹·m to Aᵀ Ψ⁻¹ L; [`crate::solve`] does so in prior-whitened coordinates, where
//! P0 never has to be inverted.

use model::{PARAM_COUNT, Param, ParamSet};
use nalgebra::DMatrix;

/// Prior covariance P0 and mean m over the eight disturbances (SI, by parameter index). Parameters outside
/// `covered` have no prior (their rows and columns of `covariance` are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    pub covered: ParamSet,
    pub covariance: [[f64; PARAM_COUNT]; PARAM_COUNT],
    pub mean: [f64; PARAM_COUNT],
}

/// A prior σ that is not finite and positive, or a covariance that is not positive definite.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PriorError {
    #[error("prior sigma of {param} is {sigma}: it must be finite and > 0")]
    BadSigma { param: Param, sigma: f64 },
    #[error("prior covariance is not positive definite")]
    NotPositiveDefinite,
}

impl Default for Prior {
    fn default() -> Self {
        Prior::none()
    }
}

impl Prior {
    /// No prior on any parameter.
    pub fn none() -> Prior {
        Prior { covered: ParamSet::EMPTY, covariance: [[0.0; PARAM_COUNT]; PARAM_COUNT], mean: [0.0; PARAM_COUNT] }
    }

    /// Independent zero-mean priors with the given 1σ (SI); `None` leaves a parameter without prior.
    pub fn from_sigmas(sigmas: &[Option<f64>; PARAM_COUNT]) -> Result<Prior, PriorError> {
        let mut prior = Prior::none();
        for (i, sigma) in sigmas.iter().enumerate() {
            if let Some(sigma) = *sigma {
                if !(sigma.is_finite() && sigma > 0.0) {
                    return Err(PriorError::BadSigma { param: Param::ALL[i], sigma });
                }
                prior.covariance[i][i] = sigma * sigma;
                prior.covered = prior.covered.with(Param::ALL[i]);
            }
        }
        Ok(prior)
    }

    /// A prior with mean `mean` and covariance `covariance` restricted to `indices` (others get none).
    pub fn from_covariance(
        indices: &[usize],
        covariance: &[[f64; PARAM_COUNT]; PARAM_COUNT],
        mean: [f64; PARAM_COUNT],
    ) -> Result<Prior, PriorError> {
        let k = indices.len();
        let sub = DMatrix::from_fn(k, k, |a, b| covariance[indices[a]][indices[b]]);
        if sub.iter().any(|x| !x.is_finite()) || sub.cholesky().is_none() {
            return Err(PriorError::NotPositiveDefinite);
        }
        let mut prior = Prior { mean, ..Prior::none() };
        for &i in indices {
            prior.covered = prior.covered.with(Param::ALL[i]);
            for &j in indices {
                prior.covariance[i][j] = covariance[i][j];
            }
        }
        Ok(prior)
    }

    /// Whether parameter index `i` has a prior.
    pub fn covers(&self, i: usize) -> bool {
        self.covered.contains(Param::ALL[i])
    }

    pub fn is_none(&self) -> bool {
        self.covered.is_empty()
    }
}
