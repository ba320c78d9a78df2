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

/// Running sums of one cycle over a set of accumulated parameters. Serializable exactly (every field is
/// finite: only validated measurements are added), so an open cycle can be checkpointed mid-cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    origin_s: f64,
    #[serde(with = "param_mask")]
    params: ParamSet,
    indices: [usize; PARAM_COUNT],
    len: usize,
    /// Aᵀ Ψ⁻¹ A, full 8×8 by parameter index; only the upper triangle of the accumulated set is summed,
    /// [`Accumulator::information`] mirrors it.
    upper: [[f64; PARAM_COUNT]; PARAM_COUNT],
    rhs: [f64; PARAM_COUNT],
    weighted_square_sum: f64,
    count: u64,
    count_by_kind: [u64; 3],
    last_t_s: Option<f64>,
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
        let mut indices = [0; PARAM_COUNT];
        let mut len = 0;
        for p in params.iter() {
            indices[len] = p.index();
            len += 1;
        }
        Accumulator {
            origin_s,
            params,
            indices,
            len,
            upper: [[0.0; PARAM_COUNT]; PARAM_COUNT],
            rhs: [0.0; PARAM_COUNT],
            weighted_square_sum: 0.0,
            count: 0,
            count_by_kind: [0; 3],
            last_t_s: None,
        }
    }

    /// Adds one measurement, or rejects it and leaves every sum unchanged.
    #[inline]
    pub fn add(&mut self, m: &Measurement) -> Result<(), MeasurementError> {
        m.validate()?;
        if let Some(previous_t_s) = self.last_t_s
            && m.t_s < previous_t_s
        {
            return Err(MeasurementError::TimeWentBackwards { t_s: m.t_s, previous_t_s });
        }
        let row = measurement_row(m.kind, m.t_s - self.origin_s);
        let weight = 1.0 / (m.sigma * m.sigma);
        let active = &self.indices[..self.len];
        for (a, &i) in active.iter().enumerate() {
            let wi = weight * row[i];
            if wi == 0.0 {
                continue;
            }
            self.rhs[i] += wi * m.value;
            for &j in &active[a..] {
                self.upper[i][j] += wi * row[j];
            }
        }
        self.weighted_square_sum += weight * m.value * m.value;
        self.count += 1;
        self.count_by_kind[m.kind.index()] += 1;
        self.last_t_s = Some(m.t_s);
        Ok(())
    }

    /// Adds `other`'s sums scaled by `scale` (a re-weighting of all its rows by σ²/σ'² = `scale`), with its
    /// counts: the per-meter sums of `crate::meters` combine into the cycle's this way, so excluding a meter is
    /// leaving its sums out and re-weighting it is a scaling, with no measurement read again. Both must have
    /// the same origin and parameter set.
    pub fn add_scaled(&mut self, other: &Accumulator, scale: f64) {
        debug_assert!(self.origin_s == other.origin_s && self.params == other.params);
        for i in 0..PARAM_COUNT {
            self.rhs[i] += scale * other.rhs[i];
            for j in i..PARAM_COUNT {
                self.upper[i][j] += scale * other.upper[i][j];
            }
        }
        self.weighted_square_sum += scale * other.weighted_square_sum;
        self.count += other.count;
        for k in 0..3 {
            self.count_by_kind[k] += other.count_by_kind[k];
        }
        self.last_t_s = match (self.last_t_s, other.last_t_s) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
    }

    /// The cycle origin t0 [s].
    pub fn origin_s(&self) -> f64 {
        self.origin_s
    }

    /// The accumulated parameter set.
    pub fn params(&self) -> ParamSet {
        self.params
    }

    /// Number of accepted measurements.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Accepted measurements per kind (velocity, angle, position).
    pub fn count_by_kind(&self) -> [u64; 3] {
        self.count_by_kind
    }

    /// Time of the last accepted measurement.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// N = Aᵀ Ψ⁻¹ A as a symmetric 8×8 matrix by parameter index (zero outside the accumulated set).
    pub fn information(&self) -> [[f64; PARAM_COUNT]; PARAM_COUNT] {
        let mut full = self.upper;
        for (i, row) in full.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate().take(i) {
                *cell = self.upper[j][i];
            }
        }
        full
    }

    /// b = Aᵀ Ψ⁻¹ L by parameter index.
    pub fn rhs(&self) -> [f64; PARAM_COUNT] {
        self.rhs
    }

    /// Lᵀ Ψ⁻¹ L.
    pub fn weighted_square_sum(&self) -> f64 {
        self.weighted_square_sum
    }
}
