//! Information-form accumulation of one cycle (seed: "Maximum likelihood"; `architecture.md`, "Cycles and
//! compensation").
//!
//! Each measurement l at time t with noise σ adds its weighted row a = A(t − t0) to
//!
//! ```text
//! N = Σ aᵀ a / σ²        (Aᵀ Ψ⁻¹ A)
//! b = Σ aᵀ l / σ²        (Aᵀ Ψ⁻¹ L)
//! q = Σ l² / σ²          (Lᵀ Ψ⁻¹ L, for the residual χ²)
//! ```
//!
//! Memory is O(n²) in the number of parameters whatever the cycle length; nothing is solved here.

use crate::measurement::{Measurement, MeasurementError};
use model::{PARAM_COUNT, ParamSet, measurement_row};
use serde::{Deserialize, Serialize};

/// Rows summed into [`Accumulator`]'s open chunk before it is folded into the cycle's total.
///
/// Summing millions of rows one by one into N loses about √n·ε of its relative precision, and the
/// unobservable directions of N (exact zeros of the data) then carry that roundoff times the largest
/// eigenvalue: at 10 kHz over a day (8.6·10⁸ rows) it exceeds the prior information along them. Rows go into
/// a chunk of at most `CHUNK_ROWS` (its roundoff relative to the chunk, which is a small part of the total),
/// and each chunk is folded into the total with compensated (Neumaier) summation, so N, b and q keep a
/// relative error of a few ε at any count, for one extra fold per `CHUNK_ROWS` rows.
pub const CHUNK_ROWS: u32 = 1024;

/// The information-form sums N (upper triangle, by parameter index), b and q, over `N` parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "[f64; N]: Serialize, [[f64; N]; N]: Serialize",
    deserialize = "[f64; N]: Deserialize<'de>, [[f64; N]; N]: Deserialize<'de>"
))]
struct Sums<const N: usize> {
    upper: [[f64; N]; N],
    rhs: [f64; N],
    square: f64,
}

impl<const N: usize> Sums<N> {
    const ZERO: Sums<N> = Sums { upper: [[0.0; N]; N], rhs: [0.0; N], square: 0.0 };

    /// Applies `f` to every pair of corresponding sums of `self` and `other` (upper triangle only).
    fn zip_mut(&mut self, other: &Sums<N>, mut f: impl FnMut(&mut f64, f64)) {
        for i in 0..N {
            f(&mut self.rhs[i], other.rhs[i]);
            for j in i..N {
                f(&mut self.upper[i][j], other.upper[i][j]);
            }
        }
        f(&mut self.square, other.square);
    }
}

/// total + carry += v, keeping in `carry` the low-order part that rounding drops from `total` (Neumaier).
#[inline]
fn neumaier(total: &mut f64, carry: &mut f64, v: f64) {
    let sum = *total + v;
    *carry += if total.abs() >= v.abs() { (*total - sum) + v } else { (v - sum) + *total };
    *total = sum;
}

/// A compensated sum: `total + carry` with the carry holding what rounding dropped from `total`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "[f64; N]: Serialize, [[f64; N]; N]: Serialize",
    deserialize = "[f64; N]: Deserialize<'de>, [[f64; N]; N]: Deserialize<'de>"
))]
struct CompensatedSums<const N: usize> {
    total: Sums<N>,
    carry: Sums<N>,
}

impl<const N: usize> CompensatedSums<N> {
    const ZERO: CompensatedSums<N> = CompensatedSums { total: Sums::ZERO, carry: Sums::ZERO };

    /// total + carry += scale·x, entry by entry with Neumaier's compensated summation.
    fn add(&mut self, x: &Sums<N>, scale: f64) {
        let (total, carry) = (&mut self.total, &mut self.carry);
        for i in 0..N {
            neumaier(&mut total.rhs[i], &mut carry.rhs[i], scale * x.rhs[i]);
            for j in i..N {
                neumaier(&mut total.upper[i][j], &mut carry.upper[i][j], scale * x.upper[i][j]);
            }
        }
        neumaier(&mut total.square, &mut carry.square, scale * x.square);
    }

    /// The sums as one value each.
    fn value(&self) -> Sums<N> {
        let mut out = self.total;
        out.zip_mut(&self.carry, |t, c| *t += c);
        out
    }
}

/// Running sums of one cycle over any error model with `N` parameters (columns of A), of which the bits of
/// `mask` are accumulated: rows a with value l and noise σ. Serializable exactly (every field is finite: only
/// validated measurements are added), so an open cycle can be checkpointed mid-cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "[f64; N]: Serialize, [[f64; N]; N]: Serialize, [usize; N]: Serialize",
    deserialize = "[f64; N]: Deserialize<'de>, [[f64; N]; N]: Deserialize<'de>, [usize; N]: Deserialize<'de>"
))]
pub struct RowAccumulator<const N: usize> {
    origin_s: f64,
    mask: u32,
    indices: [usize; N],
    len: usize,
    /// The open chunk: Aᵀ Ψ⁻¹ A (upper triangle of the accumulated set), Aᵀ Ψ⁻¹ L, Lᵀ Ψ⁻¹ L of its rows.
    chunk: Sums<N>,
    chunk_rows: u32,
    /// The folded chunks, compensated.
    folded: CompensatedSums<N>,
    count: u64,
    last_t_s: Option<f64>,
}

impl<const N: usize> RowAccumulator<N> {
    /// An empty cycle starting at `origin_s`, accumulating the columns whose bits `mask` holds.
    pub fn new(origin_s: f64, mask: u32) -> RowAccumulator<N> {
        let mut indices = [0; N];
        let mut len = 0;
        for i in (0..N).filter(|&i| mask & (1 << i) != 0) {
            indices[len] = i;
            len += 1;
        }
        RowAccumulator {
            origin_s,
            mask,
            indices,
            len,
            chunk: Sums::ZERO,
            chunk_rows: 0,
            folded: CompensatedSums::ZERO,
            count: 0,
            last_t_s: None,
        }
    }

    /// The accumulated columns as their bit mask.
    pub fn mask(&self) -> u32 {
        self.mask
    }

    /// Adds one validated row `row` with value `value`, noise `sigma` at `t_s` (not before the last one:
    /// the caller checks).
    #[inline]
    pub fn add_row(&mut self, row: &[f64; N], value: f64, sigma: f64, t_s: f64) {
        let weight = 1.0 / (sigma * sigma);
        let active = &self.indices[..self.len];
        for (a, &i) in active.iter().enumerate() {
            let wi = weight * row[i];
            if wi == 0.0 {
                continue;
            }
            self.chunk.rhs[i] += wi * value;
            for &j in &active[a..] {
                self.chunk.upper[i][j] += wi * row[j];
            }
        }
        self.chunk.square += weight * value * value;
        self.chunk_rows += 1;
        if self.chunk_rows == CHUNK_ROWS {
            self.fold();
        }
        self.count += 1;
        self.last_t_s = Some(t_s);
    }

    /// Adds `other`'s sums scaled by `scale` (a re-weighting of all its rows by σ²/σ'² = `scale`), with its
    /// count. Both must have the same origin and columns.
    pub fn add_scaled(&mut self, other: &RowAccumulator<N>, scale: f64) {
        debug_assert!(self.origin_s == other.origin_s && self.mask == other.mask);
        self.fold();
        self.folded.add(&other.folded.total, scale);
        self.folded.add(&other.folded.carry, scale);
        self.folded.add(&other.chunk, scale);
        self.count += other.count;
        self.last_t_s = match (self.last_t_s, other.last_t_s) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }

    /// The cycle origin t0 [s].
    pub fn origin_s(&self) -> f64 {
        self.origin_s
    }

    /// Number of accepted rows.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Time of the last accepted row.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// N = Aᵀ Ψ⁻¹ A as a symmetric matrix by column (zero outside the accumulated set).
    pub fn information(&self) -> [[f64; N]; N] {
        let upper = self.sums().upper;
        let mut full = upper;
        for (i, row) in full.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate().take(i) {
                *cell = upper[j][i];
            }
        }
        full
    }

    /// b = Aᵀ Ψ⁻¹ L by column.
    pub fn rhs(&self) -> [f64; N] {
        self.sums().rhs
    }

    /// Lᵀ Ψ⁻¹ L.
    pub fn weighted_square_sum(&self) -> f64 {
        self.sums().square
    }

    /// The folded chunks plus the open one.
    fn sums(&self) -> Sums<N> {
        let mut all = self.folded;
        all.add(&self.chunk, 1.0);
        all.value()
    }

    /// Moves the open chunk into the compensated total (see [`CHUNK_ROWS`]).
    fn fold(&mut self) {
        if self.chunk_rows > 0 {
            self.folded.add(&self.chunk, 1.0);
            self.chunk = Sums::ZERO;
            self.chunk_rows = 0;
        }
    }
}

/// Running sums of one cycle of the Schuler channel over a set of accumulated parameters, from its
/// measurements ([`Measurement`]: kind, value, σ), with the count per kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    #[serde(with = "param_mask")]
    params: ParamSet,
    rows: RowAccumulator<PARAM_COUNT>,
    count_by_kind: [u64; 3],
}

/// A [`ParamSet`] as its bit mask.
mod param_mask {
    use model::ParamSet;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(set: &ParamSet, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(set.mask())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<ParamSet, D::Error> {
        u8::deserialize(d).map(ParamSet::from_mask)
    }
}

impl Accumulator {
    /// An empty cycle starting at `origin_s`, accumulating the parameters of `params`.
    pub fn new(origin_s: f64, params: ParamSet) -> Accumulator {
        Accumulator { params, rows: RowAccumulator::new(origin_s, u32::from(params.mask())), count_by_kind: [0; 3] }
    }

    /// Adds one measurement, or rejects it and leaves every sum unchanged.
    #[inline]
    pub fn add(&mut self, m: &Measurement) -> Result<(), MeasurementError> {
        m.validate()?;
        if let Some(previous_t_s) = self.rows.last_t_s()
            && m.t_s < previous_t_s
        {
            return Err(MeasurementError::TimeWentBackwards { t_s: m.t_s, previous_t_s });
        }
        let row = measurement_row(m.kind, m.t_s - self.rows.origin_s());
        self.rows.add_row(&row, m.value, m.sigma, m.t_s);
        self.count_by_kind[m.kind.index()] += 1;
        Ok(())
    }

    /// Adds `other`'s sums scaled by `scale` (a re-weighting of all its rows by σ²/σ'² = `scale`), with its
    /// counts: the per-meter sums of `crate::meters` combine into the cycle's this way, so excluding a meter is
    /// leaving its sums out and re-weighting it is a scaling, with no measurement read again. Both must have
    /// the same origin and parameter set.
    pub fn add_scaled(&mut self, other: &Accumulator, scale: f64) {
        debug_assert!(self.params == other.params);
        self.rows.add_scaled(&other.rows, scale);
        for k in 0..3 {
            self.count_by_kind[k] += other.count_by_kind[k];
        }
    }

    /// The cycle origin t0 [s].
    pub fn origin_s(&self) -> f64 {
        self.rows.origin_s()
    }

    /// The accumulated parameter set.
    pub fn params(&self) -> ParamSet {
        self.params
    }

    /// Number of accepted measurements.
    pub fn count(&self) -> u64 {
        self.rows.count()
    }

    /// Accepted measurements per kind (velocity, angle, position).
    pub fn count_by_kind(&self) -> [u64; 3] {
        self.count_by_kind
    }

    /// Time of the last accepted measurement.
    pub fn last_t_s(&self) -> Option<f64> {
        self.rows.last_t_s()
    }

    /// N = Aᵀ Ψ⁻¹ A as a symmetric 8×8 matrix by parameter index (zero outside the accumulated set).
    pub fn information(&self) -> [[f64; PARAM_COUNT]; PARAM_COUNT] {
        self.rows.information()
    }

    /// b = Aᵀ Ψ⁻¹ L by parameter index.
    pub fn rhs(&self) -> [f64; PARAM_COUNT] {
        self.rows.rhs()
    }

    /// Lᵀ Ψ⁻¹ L.
    pub fn weighted_square_sum(&self) -> f64 {
        self.rows.weighted_square_sum()
    }
}
