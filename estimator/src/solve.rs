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
//! The solve runs in prior-whitened coordinates ([`Posterior`]), so that a prior is never lost beside the
//! data's information however many rows a cycle has, and a solve with a prior on every parameter cannot fail.
//! The rank of N alone (before the prior) is always reported with its null space; a parameter without a
//! prior that the data do not determine makes the request unobservable.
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
    #[error("the prior covariance is not positive definite")]
    PriorNotPositiveDefinite,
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
    let b = DVector::from_fn(k, |a, _| rhs[idx[a]]);
    let posterior =
        Posterior::new(&normal, &b, &ChosenPrior::of(prior, &idx), &chosen).map_err(|e| e.into_solve_error(k))?;
    let (x, cov) = (posterior.estimate(), posterior.covariance());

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

/// The MAP solve of one cycle in transformed coordinates (`model.md`, "Observability").
///
/// With the chosen set split into the parameters with a prior (c, prior covariance P_c = L Lᵀ) and those
/// without (u), the coordinates z = T⁻¹ x with T = diag(L, D_u⁻¹), D_u = √diag N_uu, turn the posterior
/// information N + P0⁻¹ into
///
/// ```text
/// M_z = Tᵀ N T + diag(I_c, 0)        x̂ = T M_z⁻¹ (Tᵀ b + [L⁻¹ m_c; 0])        Ψ_x̂ = T M_z⁻¹ Tᵀ
/// ```
///
/// M_z is inverted through its eigen-decomposition. With a prior on every parameter its eigenvalues are
/// 1 + λ(Lᵀ N L) ≥ 1 whatever the data's scale (the prior is never lost beside millions of rows, as it is
/// when P0⁻¹ is added to N in SI units), so the solve cannot fail; eigenvalues below 1 are roundoff and
/// are raised to 1. Parameters without a prior must be determined by the data: M_z is positive definite
/// exactly when N_uu is ([`SolveError::Unobservable`] names its null space otherwise).
pub(crate) struct Posterior {
    /// T as a matrix over the chosen set.
    transform: DMatrix<f64>,
    eigenvectors: DMatrix<f64>,
    eigenvalues: DVector<f64>,
    /// Tᵀ b + [L⁻¹ m_c; 0].
    rhs_z: DVector<f64>,
}

/// The prior over a chosen set of parameters, in the chosen set's order: which have one, its covariance
/// (zero rows and columns where none) and mean.
pub(crate) struct ChosenPrior {
    pub covers: Vec<bool>,
    pub covariance: DMatrix<f64>,
    pub mean: DVector<f64>,
}

impl ChosenPrior {
    /// The Schuler channel's [`Prior`] over the parameter indices `idx`.
    fn of(prior: &Prior, idx: &[usize]) -> ChosenPrior {
        let k = idx.len();
        ChosenPrior {
            covers: idx.iter().map(|&i| prior.covers(i)).collect(),
            covariance: DMatrix::from_fn(k, k, |a, c| prior.covariance[idx[a]][idx[c]]),
            mean: DVector::from_fn(k, |a, _| prior.mean[idx[a]]),
        }
    }
}

/// Why [`Posterior::new`] has no posterior: the data and prior leave a direction undetermined, or the
/// prior's covariance is not positive definite.
pub(crate) enum PosteriorError<P> {
    Unobservable { rank: usize, combinations: Vec<Combination<P>> },
    PriorNotPositiveDefinite,
}

impl PosteriorError<Param> {
    fn into_solve_error(self, need: usize) -> SolveError {
        match self {
            PosteriorError::Unobservable { rank, combinations } => {
                SolveError::Unobservable { rank, need, combinations }
            }
            PosteriorError::PriorNotPositiveDefinite => SolveError::PriorNotPositiveDefinite,
        }
    }
}

impl Posterior {
    /// The posterior of the chosen set `chosen` (N and b over it) with `prior` over it.
    pub(crate) fn new<P: Copy>(
        normal: &DMatrix<f64>,
        b: &DVector<f64>,
        prior: &ChosenPrior,
        chosen: &[P],
    ) -> Result<Posterior, PosteriorError<P>> {
        let k = chosen.len();
        let covered: Vec<usize> = (0..k).filter(|&a| prior.covers[a]).collect();
        let free: Vec<usize> = (0..k).filter(|&a| !prior.covers[a]).collect();
        if !free.is_empty() {
            let n_uu = DMatrix::from_fn(free.len(), free.len(), |a, c| normal[(free[a], free[c])]);
            let free_params: Vec<P> = free.iter().map(|&a| chosen[a]).collect();
            let check = analyse(&n_uu, &free_params);
            if check.rank < free.len() {
                return Err(PosteriorError::Unobservable { rank: check.rank, combinations: check.unobservable });
            }
        }
        let p_cc = DMatrix::from_fn(covered.len(), covered.len(), |a, c| prior.covariance[(covered[a], covered[c])]);
        // A prior's covariance is positive definite by construction (Prior::from_sigmas / from_covariance).
        let l = p_cc.cholesky().ok_or(PosteriorError::PriorNotPositiveDefinite)?.l();
        let mut transform = DMatrix::zeros(k, k);
        for (a, &i) in covered.iter().enumerate() {
            for (c, &j) in covered.iter().enumerate() {
                transform[(i, j)] = l[(a, c)];
            }
        }
        for &i in &free {
            let d = normal[(i, i)];
            transform[(i, i)] = if d > 0.0 { 1.0 / d.sqrt() } else { 1.0 };
        }
        let mut m_z = transform.transpose() * normal * &transform;
        for &i in &covered {
            m_z[(i, i)] += 1.0;
        }
        let m_z = (&m_z + m_z.transpose()) * 0.5;
        let mean_c = DVector::from_fn(covered.len(), |a, _| prior.mean[covered[a]]);
        let whitened_mean = l.solve_lower_triangular(&mean_c).unwrap_or_else(|| DVector::zeros(covered.len()));
        let mut rhs_z = transform.transpose() * b;
        for (a, &i) in covered.iter().enumerate() {
            rhs_z[i] += whitened_mean[a];
        }
        let eigen = m_z.symmetric_eigen();
        let floor = if free.is_empty() { 1.0 } else { 0.0 };
        let eigenvalues = eigen.eigenvalues.map(|v| v.max(floor));
        if eigenvalues.iter().any(|&v| v <= 0.0) {
            let check = analyse(normal, chosen);
            return Err(PosteriorError::Unobservable { rank: check.rank.min(k - 1), combinations: check.unobservable });
        }
        Ok(Posterior { transform, eigenvectors: eigen.eigenvectors, eigenvalues, rhs_z })
    }

    /// T V Λ⁻¹ Vᵀ y.
    fn apply_inverse(&self, y: &DVector<f64>) -> DVector<f64> {
        let vt_y = self.eigenvectors.transpose() * y;
        let scaled = vt_y.component_div(&self.eigenvalues);
        &self.transform * (&self.eigenvectors * scaled)
    }

    /// x̂.
    pub(crate) fn estimate(&self) -> DVector<f64> {
        self.apply_inverse(&self.rhs_z)
    }

    /// Ψ_x̂ = T V Λ⁻¹ Vᵀ Tᵀ.
    pub(crate) fn covariance(&self) -> DMatrix<f64> {
        let tv = &self.transform * &self.eigenvectors;
        let scaled = DMatrix::from_fn(tv.nrows(), tv.ncols(), |a, c| tv[(a, c)] / self.eigenvalues[c]);
        let cov = &scaled * tv.transpose();
        (&cov + cov.transpose()) * 0.5
    }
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

/// Tail probability under which [`prior_consistency`] declares a prior contradicted by a cycle's data.
pub const PRIOR_TEST_TAIL: f64 = 1e-6;

/// The standard normal quantile of 1 − [`PRIOR_TEST_TAIL`].
const PRIOR_TEST_Z: f64 = 4.753_424_308_822_899;

/// The test of a prior against one cycle's data (`model.md`, "Closing the loop": a carried prior that the
/// disturbances have left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PriorConsistency {
    /// χ² of the data's information vector against what the prior predicts for it.
    pub statistic: f64,
    /// Its degrees of freedom: the rank of N.
    pub dof: usize,
    /// The χ²(dof) quantile of 1 − [`PRIOR_TEST_TAIL`] (Wilson–Hilferty).
    pub threshold: f64,
}

impl PriorConsistency {
    /// Whether the data contradict the prior.
    pub fn contradicted(&self) -> bool {
        self.statistic > self.threshold
    }
}

/// Whether the cycle's data agree with `prior` over `params` (every one of which must have a prior; `None`
/// otherwise, or without measurements).
///
/// Under the prior, δx ~ N(m, P) with P = L Lᵀ, the data's information vector is b = N δx + w with
/// w ~ N(0, N). In whitened coordinates, with S = Lᵀ N L = V Λ Vᵀ and y = Vᵀ Lᵀ (b − N m), each component
/// y_i ~ N(0, λ_i (1 + λ_i)), so
///
/// ```text
/// χ² = Σ_{i ≤ rank N} y_i² / (λ_i (1 + λ_i))  ~  χ²(rank N)
/// ```
///
/// over the rank N largest λ (the others are the data's null space, where the data say nothing).
pub fn prior_consistency(accumulator: &Accumulator, params: ParamSet, prior: &Prior) -> Option<PriorConsistency> {
    let idx: Vec<usize> = params.iter().map(Param::index).collect();
    let k = idx.len();
    if k == 0 || accumulator.count() == 0 || !idx.iter().all(|&i| prior.covers(i)) {
        return None;
    }
    let info = accumulator.information();
    let rhs = accumulator.rhs();
    let chosen: Vec<Param> = params.iter().collect();
    let normal = DMatrix::from_fn(k, k, |a, b| info[idx[a]][idx[b]]);
    let rank = analyse(&normal, &chosen).rank;
    let p = DMatrix::from_fn(k, k, |a, b| prior.covariance[idx[a]][idx[b]]);
    let l = p.cholesky()?.l();
    let mean = DVector::from_fn(k, |a, _| prior.mean[idx[a]]);
    let b = DVector::from_fn(k, |a, _| rhs[idx[a]]);
    let innovation = l.transpose() * (b - &normal * mean);
    let s = l.transpose() * &normal * &l;
    let eigen = ((&s + s.transpose()) * 0.5).symmetric_eigen();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &c| eigen.eigenvalues[c].total_cmp(&eigen.eigenvalues[a]));
    let statistic = order
        .iter()
        .take(rank)
        .map(|&i| {
            let lambda = eigen.eigenvalues[i].max(f64::MIN_POSITIVE);
            let y = eigen.eigenvectors.column(i).dot(&innovation);
            y * y / (lambda * (1.0 + lambda))
        })
        .sum();
    Some(PriorConsistency { statistic, dof: rank, threshold: chi2_upper_quantile(rank) })
}

/// The χ²(dof) quantile of 1 − [`PRIOR_TEST_TAIL`] by Wilson–Hilferty: dof·(1 − 2/(9 dof) + z·√(2/(9 dof)))³.
fn chi2_upper_quantile(dof: usize) -> f64 {
    let d = dof.max(1) as f64;
    let h = 2.0 / (9.0 * d);
    d * (1.0 - h + PRIOR_TEST_Z * h.sqrt()).powi(3)
}
