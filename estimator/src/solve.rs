//! The once-per-cycle solve (seed: "Maximum likelihood"; `model.md`, "Observability" and "Closing the loop").
//!
//! With N = Aᵀ Ψ⁻¹ A and b = Aᵀ Ψ⁻¹ L from the [`Accumulator`], the prior information P0⁻¹ and mean m:
//!
//! ```text
//! F̃   = (N + P0⁻¹)⁻¹ (b + P0⁻¹ m)          (the seed's F̃ = (AᵀΨ⁻¹A)⁻¹AᵀΨ⁻¹L when there is no prior)
//! Ψ_F̃ = (N + P0⁻¹)⁻¹
//! χ²  = Lᵀ Ψ⁻¹ L − 2 F̃ᵀ b + F̃ᵀ N F̃       (Σ (l − a·F̃)²/σ², the measurements' residual)
//! ```
//!
//! Columns are scaled to unit diagonal before factorizing (the raw N has a condition number near 1e8).
//! The rank of N alone (before the prior) is always reported with its null space; without a prior a
//! rank-deficient request is refused.
//!
//! Consider covariance (`model.md`, "Closing the loop"): when the solved set r leaves out accumulated
//! parameters c whose remaining error has covariance P_c, the estimate of r moves by K·δc with
//! K = M_rr⁻¹ N_rc (model.md writes −M_rr⁻¹ N_rc for the error of the estimate), so its total covariance is
//! Ψ_F̃ + K P_c Kᵀ. The consider set may include solved parameters: their own compensation error enters their
//! estimate with gain 1 (see [`Consider`]).

use crate::accumulator::Accumulator;
use crate::observability::{Combination, Observability, analyse};
use crate::prior::Prior;
use model::{MeasurementKind, PARAM_COUNT, Param, ParamSet, measurement_row};
use nalgebra::{DMatrix, DVector};

/// A symmetric 8×8 matrix by parameter index.
pub type Matrix8 = [[f64; PARAM_COUNT]; PARAM_COUNT];

/// Covariance P_c of the compensation's errors over a set of accumulated parameters (their error is
/// "considered"). Members left out of the solve move the estimates by M_rr⁻¹ N_rc δc; members that are solved
/// enter their own estimate with gain 1 — include them to get the spread of an estimate around zero when the
/// compensation itself is uncertain (what a test of "no systematic error" must use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consider {
    pub params: ParamSet,
    pub covariance: Matrix8,
}

/// Why a cycle could not be solved. Nothing is returned that is not a genuine estimate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("no measurements in the cycle")]
    NoMeasurements,
    #[error("parameters {requested:?} were not all accumulated (accumulated: {accumulated:?})")]
    ParamsNotAccumulated { requested: Vec<&'static str>, accumulated: Vec<&'static str> },
    #[error("too few measurements for {need} parameters: have {have}")]
    TooFewMeasurements { need: usize, have: u64 },
    #[error("{}", describe_unobservable(*.rank, *.need, .combinations))]
    Unobservable { rank: usize, need: usize, combinations: Vec<Combination> },
    #[error("consider parameters {0:?} were not all accumulated")]
    BadConsiderSet(Vec<&'static str>),
    #[error("the meters in use ({meters:?}) determine none of {requested:?}: no estimate, the compensation is kept")]
    NothingObservable { requested: Vec<&'static str>, meters: Vec<&'static str> },
}

fn describe_unobservable(rank: usize, need: usize, combinations: &[Combination]) -> String {
    let list: Vec<String> = combinations.iter().map(|c| format!("({})", c.describe())).collect();
    format!(
        "the measurements determine only {rank} of {need} parameters; unobservable combinations (add a prior or drop a parameter): {}",
        list.join("; ")
    )
}

/// One cycle's estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// The solved set.
    pub params: ParamSet,
    /// The cycle origin t0 the initial errors refer to [s].
    pub origin_s: f64,
    /// F̃ by parameter index (zero outside `params`), SI.
    pub estimate: [f64; PARAM_COUNT],
    /// Ψ_F̃ by parameter index (zero outside `params`).
    pub covariance: Matrix8,
    /// K P_c Kᵀ by parameter index (zero without a consider set).
    pub consider_covariance: Matrix8,
    /// Rank and null space of N alone (before the prior): what only the prior decides.
    pub observability: Observability,
    /// Whether a prior entered the solve.
    pub prior_used: bool,
    pub residual_chi2: f64,
    /// Degrees of freedom of χ²: measurements − rank of N.
    pub dof: f64,
    pub n_measurements: u64,
}

impl Solution {
    /// Per-parameter 1σ by index (zero outside `params`).
    pub fn sigma(&self) -> [f64; PARAM_COUNT] {
        std::array::from_fn(|i| self.covariance[i][i].max(0.0).sqrt())
    }

    /// Per-parameter 1σ including the consider covariance.
    pub fn total_sigma(&self) -> [f64; PARAM_COUNT] {
        std::array::from_fn(|i| (self.covariance[i][i] + self.consider_covariance[i][i]).max(0.0).sqrt())
    }

    pub fn estimate_of(&self, param: Param) -> f64 {
        self.estimate[param.index()]
    }

    /// The seed's L̃ = A F̃ for one kind at absolute time `t_s`, with its σ = √(a Ψ_F̃ aᵀ).
    pub fn predict(&self, kind: MeasurementKind, t_s: f64) -> (f64, f64) {
        let row = measurement_row(kind, t_s - self.origin_s);
        let value = row.iter().zip(&self.estimate).map(|(a, f)| a * f).sum();
        let mut variance = 0.0;
        for i in 0..PARAM_COUNT {
            for j in 0..PARAM_COUNT {
                variance += row[i] * self.covariance[i][j] * row[j];
            }
        }
        (value, variance.max(0.0).sqrt())
    }
}

/// Solves the cycle for `params` (a subset of the accumulated set) with `prior`.
pub fn solve(accumulator: &Accumulator, params: ParamSet, prior: &Prior) -> Result<Solution, SolveError> {
    solve_with_consider(accumulator, params, prior, None)
}

/// As [`solve`], adding the consider covariance of the left-out parameters in `consider`.
pub fn solve_with_consider(
    accumulator: &Accumulator,
    params: ParamSet,
    prior: &Prior,
    consider: Option<&Consider>,
) -> Result<Solution, SolveError> {
    if !params.is_subset_of(accumulator.params()) || params.is_empty() {
        return Err(SolveError::ParamsNotAccumulated {
            requested: params.names(),
            accumulated: accumulator.params().names(),
        });
    }
    let n = accumulator.count();
    if n == 0 {
        return Err(SolveError::NoMeasurements);
    }
    let chosen: Vec<Param> = params.iter().collect();
    let idx: Vec<usize> = chosen.iter().map(|p| p.index()).collect();
    let k = idx.len();
    let prior_used = idx.iter().any(|&i| prior.covers(i));
    if !prior_used && (n as usize) < k {
        return Err(SolveError::TooFewMeasurements { need: k, have: n });
    }

    let info = accumulator.information();
    let rhs = accumulator.rhs();
    let normal = DMatrix::from_fn(k, k, |a, b| info[idx[a]][idx[b]]);
    let observability = analyse(&normal, &chosen);
    if !prior_used && observability.rank < k {
        return Err(SolveError::Unobservable {
            rank: observability.rank,
            need: k,
            combinations: observability.unobservable,
        });
    }

    // Posterior information M = N + P0⁻¹ and right-hand side b + P0⁻¹ m, over the chosen set.
    let prior_info = prior.information_matrix();
    let posterior = DMatrix::from_fn(k, k, |a, b| normal[(a, b)] + prior_info[(idx[a], idx[b])]);
    let prior_rhs: Vec<f64> =
        idx.iter().map(|&i| (0..PARAM_COUNT).map(|j| prior.information[i][j] * prior.mean[j]).sum()).collect();
    let b = DVector::from_fn(k, |a, _| rhs[idx[a]] + prior_rhs[a]);

    let posterior_check = analyse(&posterior, &chosen);
    if posterior_check.rank < k {
        return Err(SolveError::Unobservable {
            rank: posterior_check.rank,
            need: k,
            combinations: posterior_check.unobservable,
        });
    }
    let scale = DVector::from_fn(k, |a, _| posterior[(a, a)].sqrt());
    let scaled = DMatrix::from_fn(k, k, |a, c| posterior[(a, c)] / (scale[a] * scale[c]));
    let cholesky = scaled.cholesky().ok_or_else(|| SolveError::Unobservable {
        rank: posterior_check.rank.saturating_sub(1),
        need: k,
        combinations: posterior_check.unobservable.clone(),
    })?;
    let y = cholesky.solve(&b.component_div(&scale));
    let x = y.component_div(&scale);
    let scaled_inverse = cholesky.inverse();
    let cov = DMatrix::from_fn(k, k, |a, c| scaled_inverse[(a, c)] / (scale[a] * scale[c]));

    let mut estimate = [0.0; PARAM_COUNT];
    let mut covariance = [[0.0; PARAM_COUNT]; PARAM_COUNT];
    for a in 0..k {
        estimate[idx[a]] = x[a];
        for c in 0..k {
            covariance[idx[a]][idx[c]] = cov[(a, c)];
        }
    }

    let x_rhs: f64 = (0..k).map(|a| x[a] * rhs[idx[a]]).sum();
    let x_n_x = (&normal * &x).dot(&x);
    let residual_chi2 = (accumulator.weighted_square_sum() - 2.0 * x_rhs + x_n_x).max(0.0);

    let consider_covariance = match consider {
        Some(c) => consider_term(accumulator, params, &cov, c)?,
        None => [[0.0; PARAM_COUNT]; PARAM_COUNT],
    };

    Ok(Solution {
        params,
        origin_s: accumulator.origin_s(),
        estimate,
        covariance,
        consider_covariance,
        dof: n as f64 - observability.rank as f64,
        observability,
        prior_used,
        residual_chi2,
        n_measurements: n,
    })
}

/// G P_c Gᵀ: the covariance that errors δc of the compensation, with covariance P_c over the consider set c,
/// add to the estimates of the solved set r (`model.md`, "Closing the loop"). The residuals see
/// A_r δx_r + A_c δc, so the estimate of r moves by G δ with G = I on the members of c that are solved
/// (their own compensation error is part of what they estimate) and G = M_rr⁻¹ N_rc on the others (the
/// model.md's K up to its sign convention: how the reduced estimates respond to errors in dropped constants).
fn consider_term(
    accumulator: &Accumulator,
    params: ParamSet,
    posterior_cov_rr: &DMatrix<f64>,
    consider: &Consider,
) -> Result<Matrix8, SolveError> {
    let c_set = consider.params;
    if !c_set.is_subset_of(accumulator.params()) {
        return Err(SolveError::BadConsiderSet(c_set.names()));
    }
    let r: Vec<usize> = params.iter().map(Param::index).collect();
    let c: Vec<usize> = c_set.iter().map(Param::index).collect();
    let info = accumulator.information();
    let n_rc =
        DMatrix::from_fn(
            r.len(),
            c.len(),
            |a, b| if params.contains(Param::ALL[c[b]]) { 0.0 } else { info[r[a]][c[b]] },
        );
    let mut gain = posterior_cov_rr * n_rc;
    for (b, &j) in c.iter().enumerate() {
        if let Some(a) = r.iter().position(|&i| i == j) {
            gain[(a, b)] = 1.0;
        }
    }
    let p_c = DMatrix::from_fn(c.len(), c.len(), |a, b| consider.covariance[c[a]][c[b]]);
    let term = &gain * p_c * gain.transpose();
    let mut out = [[0.0; PARAM_COUNT]; PARAM_COUNT];
    for a in 0..r.len() {
        for b in 0..r.len() {
            out[r[a]][r[b]] = term[(a, b)];
        }
    }
    Ok(out)
}
