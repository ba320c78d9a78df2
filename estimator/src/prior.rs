//! A priori knowledge of the disturbances (`model.md`, "Observability": the full problem needs priors).
//!
//! In information form the prior adds P0⁻¹ to Aᵀ Ψ⁻¹ A and P0⁻¹·m to Aᵀ Ψ⁻¹ L (MAP estimate).

use model::{PARAM_COUNT, Param};
use nalgebra::SMatrix;

type Matrix8 = SMatrix<f64, PARAM_COUNT, PARAM_COUNT>;

/// Prior information P0⁻¹ and mean m over the eight disturbances (SI, by parameter index).
/// A parameter with zero information has no prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    pub information: [[f64; PARAM_COUNT]; PARAM_COUNT],
    pub mean: [f64; PARAM_COUNT],
}

/// A prior σ that is not finite and positive.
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
        Prior { information: [[0.0; PARAM_COUNT]; PARAM_COUNT], mean: [0.0; PARAM_COUNT] }
    }

    /// Independent zero-mean priors with the given 1σ (SI); `None` leaves a parameter without prior.
    pub fn from_sigmas(sigmas: &[Option<f64>; PARAM_COUNT]) -> Result<Prior, PriorError> {
        let mut prior = Prior::none();
        for (i, sigma) in sigmas.iter().enumerate() {
            if let Some(sigma) = *sigma {
                if !(sigma.is_finite() && sigma > 0.0) {
                    return Err(PriorError::BadSigma { param: Param::ALL[i], sigma });
                }
                prior.information[i][i] = 1.0 / (sigma * sigma);
            }
        }
        Ok(prior)
    }

    /// A prior with mean `mean` and full covariance `covariance` restricted to `indices` (others get none).
    pub fn from_covariance(
        indices: &[usize],
        covariance: &[[f64; PARAM_COUNT]; PARAM_COUNT],
        mean: [f64; PARAM_COUNT],
    ) -> Result<Prior, PriorError> {
        let k = indices.len();
        let sub = nalgebra::DMatrix::from_fn(k, k, |a, b| covariance[indices[a]][indices[b]]);
        let inverse = sub.cholesky().ok_or(PriorError::NotPositiveDefinite)?.inverse();
        let mut prior = Prior::none();
        prior.mean = mean;
        for a in 0..k {
            for b in 0..k {
                prior.information[indices[a]][indices[b]] = inverse[(a, b)];
            }
        }
        Ok(prior)
    }

    /// Whether parameter index `i` has any prior information.
    pub fn covers(&self, i: usize) -> bool {
        self.information[i][i] > 0.0
    }

    pub fn is_none(&self) -> bool {
        (0..PARAM_COUNT).all(|i| !self.covers(i))
    }

    pub(crate) fn information_matrix(&self) -> Matrix8 {
        Matrix8::from_fn(|i, j| self.information[i][j])
    }
}
