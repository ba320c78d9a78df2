//! Numerical rank and the unobservable combinations of an information matrix (`model.md`, "Observability").
//!
//! The matrix is first scaled to unit diagonal (Jacobi scaling, D = √diag), which removes the 1e8 spread of
//! the raw normal matrix due to units. Its eigenvalues λ then lie in [0, k]; an eigenvalue below
//! `RANK_TOLERANCE`·λ_max is numerically zero. The null space is returned in a canonical form that does not
//! depend on the eigen-solver's choice of basis: reduced row echelon form in column order (f1 first), mapped
//! back to SI units, each combination divided by its smallest non-zero |weight| and signed so that its first
//! weight is positive. For the full set without priors this yields `model.md`'s two combinations,
//! (f1, f4, f7) = (g, 1, −1) and (f5, f7, f8) = (R, 1, R) with f5, f8 in metres.

use model::Param;
use nalgebra::{DMatrix, DVector};

/// Relative eigenvalue threshold of the unit-diagonal information matrix below which a direction counts as
/// unobservable. Measured (all three meters): roundoff puts the two exact null directions of the full set
/// at 3e-16 (1 Hz, 60 s cycle) to 9e-13 (1 Hz, 86400 s) and at 3e-15 at 1 kHz and 10 kHz (the accumulator's
/// compensated sums keep it there: summed row by row, a day at 10 kHz lifts one above the threshold and
/// reports rank 7 of 6); the weakest observable direction sits at 4e-4 (60 s), 3e-2 (600 s) and 4e-2
/// (3600 s). 1e-9 leaves three decades on the roundoff side and five on the other.
pub const RANK_TOLERANCE: f64 = 1e-9;

/// Weights below this in the unit-norm, scaled null vector are roundoff and set to zero.
const WEIGHT_CLEAN: f64 = 1e-7;

/// One direction of parameter space that the measurements cannot see: a change of the parameters by
/// δ·weights leaves every measurement unchanged.
/// `P`: the model's parameter type (the Schuler channel's [`Param`] by default).
#[derive(Debug, Clone, PartialEq)]
pub struct Combination<P = Param> {
    pub weights: Vec<(P, f64)>,
}

impl<P: std::fmt::Display> Combination<P> {
    /// Human form, e.g. `accel_bias_mps2 = 9.80665·δ, initial_tilt_rad = 1·δ, angle_meter_bias_rad = -1·δ`
    /// (weights below 1e-3 in exponent form).
    pub fn describe(&self) -> String {
        let weight = |w: f64| if w != 0.0 && w.abs() < 1e-3 { format!("{w:e}") } else { format!("{w}") };
        self.weights.iter().map(|(p, w)| format!("{p} = {}·δ", weight(*w))).collect::<Vec<_>>().join(", ")
    }
}

/// Rank and null space of a symmetric positive semi-definite matrix over `params` (columns in that order).
#[derive(Debug, Clone, PartialEq)]
pub struct Observability<P = Param> {
    pub rank: usize,
    pub unobservable: Vec<Combination<P>>,
    /// Eigenvalues of the unit-diagonal matrix, ascending.
    pub scaled_eigenvalues: Vec<f64>,
}

/// Analyses `matrix` (k×k, symmetric PSD) whose columns are `params`; `scale` holds the Jacobi scale D used.
pub fn analyse<P: Copy>(matrix: &DMatrix<f64>, params: &[P]) -> Observability<P> {
    let k = params.len();
    let scale = DVector::from_fn(k, |i, _| {
        let d = matrix[(i, i)];
        if d > 0.0 { d.sqrt() } else { 1.0 }
    });
    let scaled = DMatrix::from_fn(k, k, |i, j| matrix[(i, j)] / (scale[i] * scale[j]));
    let eigen = scaled.symmetric_eigen();
    let lambda_max = eigen.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let threshold = RANK_TOLERANCE * lambda_max.max(f64::MIN_POSITIVE);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let null: Vec<usize> = order.iter().copied().filter(|&i| eigen.eigenvalues[i] <= threshold).collect();
    let mut basis = DMatrix::from_fn(null.len(), k, |r, c| eigen.eigenvectors[(c, null[r])]);
    reduce_to_echelon(&mut basis);
    let unobservable =
        (0..basis.nrows()).map(|r| canonical_combination(basis.row(r).iter().copied(), &scale, params)).collect();
    Observability {
        rank: k - null.len(),
        unobservable,
        scaled_eigenvalues: order.iter().map(|&i| eigen.eigenvalues[i]).collect(),
    }
}

/// As [`analyse`], with the null space's echelon form pivoting on the columns in `priority` order first (then
/// the rest in column order), each combination scaled so that its pivot's weight is 1 in SI units: a model
/// whose natural names of its null directions start from the initial errors (the local-level model's five,
/// `model.md`) gets them in that form. Weights are listed in column order.
pub fn analyse_pivoted<P: Copy>(matrix: &DMatrix<f64>, params: &[P], priority: &[usize]) -> Observability<P> {
    let k = params.len();
    let mut order: Vec<usize> = priority.iter().copied().filter(|&i| i < k).collect();
    order.extend((0..k).filter(|i| !priority.contains(i)));
    let permuted = DMatrix::from_fn(k, k, |i, j| matrix[(order[i], order[j])]);
    let permuted_params: Vec<usize> = order.clone();
    let found = analyse(&permuted, &permuted_params);
    let unobservable = found
        .unobservable
        .into_iter()
        .map(|c| {
            let pivot = c.weights.first().map_or(1.0, |&(_, w)| w);
            let mut weights: Vec<(usize, f64)> =
                c.weights.into_iter().map(|(i, w)| (i, round_sig(w / pivot))).collect();
            weights.sort_by_key(|&(i, _)| i);
            Combination { weights: weights.into_iter().map(|(i, w)| (params[i], w)).collect() }
        })
        .collect();
    Observability { rank: found.rank, unobservable, scaled_eigenvalues: found.scaled_eigenvalues }
}

/// Gauss-Jordan elimination of the rows, pivoting in column order (largest |entry| among remaining rows).
fn reduce_to_echelon(rows: &mut DMatrix<f64>) {
    let (m, k) = rows.shape();
    let mut pivot_row = 0;
    for col in 0..k {
        if pivot_row == m {
            break;
        }
        let best = (pivot_row..m).max_by(|&a, &b| rows[(a, col)].abs().total_cmp(&rows[(b, col)].abs()));
        let Some(best) = best else { break };
        if rows[(best, col)].abs() < WEIGHT_CLEAN {
            continue;
        }
        rows.swap_rows(pivot_row, best);
        let pivot = rows[(pivot_row, col)];
        for c in 0..k {
            rows[(pivot_row, c)] /= pivot;
        }
        for r in 0..m {
            if r != pivot_row {
                let factor = rows[(r, col)];
                for c in 0..k {
                    rows[(r, c)] -= factor * rows[(pivot_row, c)];
                }
            }
        }
        pivot_row += 1;
    }
}

/// Maps a scaled null vector back to SI units and normalizes it (see the module doc).
fn canonical_combination<P: Copy>(
    scaled: impl Iterator<Item = f64>,
    scale: &DVector<f64>,
    params: &[P],
) -> Combination<P> {
    let scaled: Vec<f64> = scaled.collect();
    let norm = scaled.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
    let si: Vec<(P, f64)> = scaled
        .iter()
        .enumerate()
        .filter(|(_, x)| x.abs() / norm > WEIGHT_CLEAN)
        .map(|(i, x)| (params[i], x / scale[i]))
        .collect();
    let smallest = si.iter().map(|(_, w)| w.abs()).fold(f64::INFINITY, f64::min);
    let sign = si.first().map(|(_, w)| w.signum()).unwrap_or(1.0);
    Combination { weights: si.into_iter().map(|(p, w)| (p, round_sig(sign * w / smallest))).collect() }
}

/// Rounds to 9 significant digits: the weights come from a numerical null space and carry roundoff beyond that.
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let digits = 9 - 1 - x.abs().log10().floor() as i32;
    let factor = 10f64.powi(digits);
    (x * factor).round() / factor
}
