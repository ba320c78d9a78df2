//! The once-per-cycle solve for an error model of any size (`model.md`, "Beyond the seed: a local-level INS"):
//! the same MAP estimate with priors as [`crate::solve`] (its prior-whitened [`Posterior`]), over `N` columns of
//! A named by the model's parameter type `P`, from a [`RowAccumulator`] of the model's rows.
//!
//! ```text
//! F̃   = (N + P0⁻¹)⁻¹ (b + P0⁻¹ m)        Ψ_F̃ = (N + P0⁻¹)⁻¹        χ² = Lᵀ Ψ⁻¹ L − 2 F̃ᵀ b + F̃ᵀ N F̃
//! ```
//!
//! The rank of N alone is reported with its null space, pivoted on the model's initial errors so that the
//! combinations read as in `model.md` (local-level: rank 14 of 19, five combinations). [`LocalLevelCycle`]
//! accumulates one cycle of the local-level model sample by sample (the rows from [`RowStepper`]).

use crate::accumulator::RowAccumulator;
use crate::observability::{Combination, Observability, analyse_pivoted};
use crate::solve::{ChosenPrior, Posterior, PosteriorError};
use model::local_level::{Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceSet, LocalLevel, RowStepper};
use nalgebra::{DMatrix, DVector};
use std::fmt;

/// A priori covariance P0 and mean m over a model's `N` parameters (SI, by column); columns outside `covered`
/// (bit mask) have none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelPrior<const N: usize> {
    pub covered: u32,
    pub covariance: [[f64; N]; N],
    pub mean: [f64; N],
}

/// A prior σ that is not finite and positive, by column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("prior sigma of column {column} is {sigma}: it must be finite and > 0")]
pub struct ModelPriorError {
    pub column: usize,
    pub sigma: f64,
}

impl<const N: usize> ModelPrior<N> {
    /// No prior on any parameter.
    pub fn none() -> ModelPrior<N> {
        ModelPrior { covered: 0, covariance: [[0.0; N]; N], mean: [0.0; N] }
    }

    /// Independent zero-mean priors with the given 1σ (SI); `None` leaves a parameter without prior.
    pub fn from_sigmas(sigmas: &[Option<f64>; N]) -> Result<ModelPrior<N>, ModelPriorError> {
        let mut prior = ModelPrior::none();
        for (column, sigma) in sigmas.iter().enumerate() {
            if let Some(sigma) = *sigma {
                if !(sigma.is_finite() && sigma > 0.0) {
                    return Err(ModelPriorError { column, sigma });
                }
                prior.covariance[column][column] = sigma * sigma;
                prior.covered |= 1 << column;
            }
        }
        Ok(prior)
    }

    /// The prior over the columns `idx`, in that order.
    fn chosen(&self, idx: &[usize]) -> ChosenPrior {
        let k = idx.len();
        ChosenPrior {
            covers: idx.iter().map(|&i| self.covered & (1 << i) != 0).collect(),
            covariance: DMatrix::from_fn(k, k, |a, c| self.covariance[idx[a]][idx[c]]),
            mean: DVector::from_fn(k, |a, _| self.mean[idx[a]]),
        }
    }
}

/// Why a cycle of a model could not be solved.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelSolveError<P> {
    NoMeasurements,
    /// The requested columns (mask) were not all accumulated (mask).
    NotAccumulated {
        requested: u32,
        accumulated: u32,
    },
    Unobservable {
        rank: usize,
        need: usize,
        combinations: Vec<Combination<P>>,
    },
    PriorNotPositiveDefinite,
}

impl<P: fmt::Display + fmt::Debug> std::error::Error for ModelSolveError<P> {}

impl<P: fmt::Display> fmt::Display for ModelSolveError<P> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelSolveError::NoMeasurements => write!(f, "no measurements in the cycle"),
            ModelSolveError::NotAccumulated { requested, accumulated } => {
                write!(f, "columns {requested:#b} were not all accumulated (accumulated: {accumulated:#b})")
            }
            ModelSolveError::Unobservable { rank, need, combinations } => {
                let list: Vec<String> = combinations.iter().map(|c| format!("({})", c.describe())).collect();
                write!(
                    f,
                    "the measurements determine only {rank} of {need} parameters; unobservable combinations (add a prior or drop a parameter): {}",
                    list.join("; ")
                )
            }
            ModelSolveError::PriorNotPositiveDefinite => write!(f, "the prior covariance is not positive definite"),
        }
    }
}

/// One cycle's estimate of a model with `N` parameters of type `P`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSolution<P, const N: usize> {
    /// The solved columns (bit mask).
    pub mask: u32,
    /// The cycle origin t0 the initial errors refer to [s].
    pub origin_s: f64,
    /// F̃ by column (zero outside `mask`), SI.
    pub estimate: [f64; N],
    /// Ψ_F̃ by column (zero outside `mask`).
    pub covariance: [[f64; N]; N],
    /// Rank and null space of N alone (before the prior).
    pub observability: Observability<P>,
    pub prior_used: bool,
    pub residual_chi2: f64,
    /// Degrees of freedom of χ²: measurements − rank of N.
    pub dof: f64,
    pub n_measurements: u64,
}

impl<P, const N: usize> ModelSolution<P, N> {
    /// Per-parameter 1σ by column (zero outside `mask`).
    pub fn sigma(&self) -> [f64; N] {
        std::array::from_fn(|i| self.covariance[i][i].max(0.0).sqrt())
    }
}

/// Solves the columns `mask` (accumulated in `sums`) of a model whose parameters are `params` (by column),
/// with `prior`; the null space of N pivots on `priority` first ([`analyse_pivoted`]).
pub fn solve_model<P: Copy, const N: usize>(
    sums: &RowAccumulator<N>,
    mask: u32,
    params: &[P; N],
    priority: &[usize],
    prior: &ModelPrior<N>,
) -> Result<ModelSolution<P, N>, ModelSolveError<P>> {
    if mask == 0 || mask & !sums.mask() != 0 {
        return Err(ModelSolveError::NotAccumulated { requested: mask, accumulated: sums.mask() });
    }
    let n = sums.count();
    if n == 0 {
        return Err(ModelSolveError::NoMeasurements);
    }
    let idx: Vec<usize> = (0..N).filter(|&i| mask & (1 << i) != 0).collect();
    let k = idx.len();
    let chosen: Vec<P> = idx.iter().map(|&i| params[i]).collect();
    let chosen_priority: Vec<usize> = priority.iter().filter_map(|p| idx.iter().position(|i| i == p)).collect();
    let (info, rhs) = (sums.information(), sums.rhs());
    let normal = DMatrix::from_fn(k, k, |a, b| info[idx[a]][idx[b]]);
    let observability = analyse_pivoted(&normal, &chosen, &chosen_priority);
    let prior_view = prior.chosen(&idx);
    let prior_used = prior_view.covers.iter().any(|&c| c);
    if !prior_used && observability.rank < k {
        return Err(ModelSolveError::Unobservable {
            rank: observability.rank,
            need: k,
            combinations: observability.unobservable,
        });
    }
    let b = DVector::from_fn(k, |a, _| rhs[idx[a]]);
    let posterior = Posterior::new(&normal, &b, &prior_view, &chosen).map_err(|e| match e {
        PosteriorError::Unobservable { rank, combinations } => {
            ModelSolveError::Unobservable { rank, need: k, combinations }
        }
        PosteriorError::PriorNotPositiveDefinite => ModelSolveError::PriorNotPositiveDefinite,
    })?;
    let (x, cov) = (posterior.estimate(), posterior.covariance());
    let mut estimate = [0.0; N];
    let mut covariance = [[0.0; N]; N];
    for a in 0..k {
        estimate[idx[a]] = x[a];
        for c in 0..k {
            covariance[idx[a]][idx[c]] = cov[(a, c)];
        }
    }
    let x_rhs: f64 = (0..k).map(|a| x[a] * rhs[idx[a]]).sum();
    let residual_chi2 = (sums.weighted_square_sum() - 2.0 * x_rhs + (&normal * &x).dot(&x)).max(0.0);
    Ok(ModelSolution {
        mask,
        origin_s: sums.origin_s(),
        estimate,
        covariance,
        dof: n as f64 - observability.rank as f64,
        observability,
        prior_used,
        residual_chi2,
        n_measurements: n,
    })
}

/// A local-level cycle's solution.
pub type LocalLevelSolution = ModelSolution<Disturbance, DISTURBANCE_COUNT>;

/// One reading of a channel: INS − meter [SI] and the meter's 1σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub value: f64,
    pub sigma: f64,
}

/// A reading the local-level cycle cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadingError {
    #[error("{channel}: value {value} or sigma {sigma} is not finite, or sigma is not > 0")]
    Invalid { channel: &'static str, value: f64, sigma: f64 },
    #[error("t {t_s} s is not on the cycle's sample grid after {last_s} s (origin {origin_s} s, interval {dt_s} s)")]
    OffGrid { t_s: f64, last_s: f64, origin_s: f64, dt_s: f64 },
}

/// One cycle of the local-level model, sample by sample: the rows of A from the cycle origin by the model's
/// [`RowStepper`] (one step per sample interval), each present channel's reading added to the sums.
#[derive(Debug, Clone)]
pub struct LocalLevelCycle {
    stepper: RowStepper,
    sums: RowAccumulator<DISTURBANCE_COUNT>,
    origin_s: f64,
    dt_s: f64,
    /// Sample index (from the origin) the stepper stands at.
    at_index: u64,
}

impl LocalLevelCycle {
    /// A cycle of `model` from `origin_s` with samples every `dt_s`, accumulating the disturbances `set`.
    pub fn new(model: &LocalLevel, origin_s: f64, dt_s: f64, set: DisturbanceSet) -> LocalLevelCycle {
        LocalLevelCycle {
            stepper: model.row_stepper(origin_s, dt_s),
            sums: RowAccumulator::new(origin_s, set.mask()),
            origin_s,
            dt_s,
            at_index: 0,
        }
    }

    /// Adds the readings of one sample at `t_s` = origin + k·dt (k not below the last sample's; `None`: the
    /// channel has no reading). Nothing is added when any reading is invalid.
    pub fn add_sample(&mut self, t_s: f64, readings: &[Option<Reading>; 7]) -> Result<(), ReadingError> {
        for (channel, reading) in Channel::ALL.iter().zip(readings) {
            if let Some(r) = reading
                && !(r.value.is_finite() && r.sigma.is_finite() && r.sigma > 0.0)
            {
                return Err(ReadingError::Invalid { channel: channel.name(), value: r.value, sigma: r.sigma });
            }
        }
        let k = ((t_s - self.origin_s) / self.dt_s).round();
        let on_grid =
            k >= self.at_index as f64 && (self.origin_s + k * self.dt_s - t_s).abs() <= 1e-9 * self.dt_s.max(1.0);
        if !on_grid {
            let last_s = self.origin_s + self.at_index as f64 * self.dt_s;
            return Err(ReadingError::OffGrid { t_s, last_s, origin_s: self.origin_s, dt_s: self.dt_s });
        }
        while self.at_index < k as u64 {
            self.stepper.step();
            self.at_index += 1;
        }
        let rows = self.stepper.rows();
        for (channel, reading) in Channel::ALL.iter().zip(readings) {
            if let Some(r) = reading {
                self.sums.add_row(&rows[channel.index()], r.value, r.sigma, t_s);
            }
        }
        Ok(())
    }

    /// The cycle's sums.
    pub fn sums(&self) -> &RowAccumulator<DISTURBANCE_COUNT> {
        &self.sums
    }

    /// Solves the disturbances `set` with `prior`; the null space is named from the initial errors on.
    pub fn solve(
        &self,
        set: DisturbanceSet,
        prior: &ModelPrior<DISTURBANCE_COUNT>,
    ) -> Result<LocalLevelSolution, ModelSolveError<Disturbance>> {
        let priority: Vec<usize> = Disturbance::INITIAL.iter().map(|d| d.index()).collect();
        solve_model(&self.sums, set.mask(), &Disturbance::ALL, &priority, prior)
    }
}
