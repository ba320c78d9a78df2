//! The measurement rows of A (`model.md`, "Measurements" and "Rows of A"), in SI units.
//!
//! With S = sin ωt, C = cos ωt, t measured from the cycle origin, and the parameters in SI
//! (f1 m/s², f2 = ε rad/s, f3 m/s, f4 rad, f5 m, f6 m/s, f7 rad, f8 m):
//!
//! | row | f1 | f2 (ε) | f3 | f4 | f5 | f6 | f7 | f8 |
//! |---|---|---|---|---|---|---|---|---|
//! | velocity [m/s] | S/ω | R(C − 1) | C | −(g/ω)S | 0 | −1 | 0 | 0 |
//! | angle [rad] | 0 | −t | 0 | −1 | 1/R | 0 | −1 | 0 |
//! | position [m] | (1 − C)/ω² | R(S/ω − t) | S/ω | R(C − 1) | 1 | 0 | 0 | −1 |
//!
//! This is `model.md`'s table (the seed's matrix with the corrected sign of the f4 entry of the velocity row),
//! with the position row multiplied by R, the f2 column by R, and f5, f8 taken in metres.

use crate::constants::{EARTH_RADIUS_M, GRAVITY_MPS2, SCHULER_RADPS};
use crate::params::PARAM_COUNT;
use std::fmt;
use std::str::FromStr;

/// Which external meter a measurement compares the INS with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeasurementKind {
    /// l_v = δv − f6 [m/s].
    Velocity,
    /// l_a = (δs/R − φ) − f7 [rad]: the platform's angle in inertial space minus the angle meter.
    Angle,
    /// l_p = δs − f8 [m].
    Position,
}

impl MeasurementKind {
    pub const ALL: [MeasurementKind; 3] =
        [MeasurementKind::Velocity, MeasurementKind::Angle, MeasurementKind::Position];

    pub fn name(self) -> &'static str {
        match self {
            MeasurementKind::Velocity => "velocity",
            MeasurementKind::Angle => "angle",
            MeasurementKind::Position => "position",
        }
    }

    /// Row index 0, 1, 2 (velocity, angle, position).
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for MeasurementKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for MeasurementKind {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        MeasurementKind::ALL
            .into_iter()
            .find(|k| k.name() == text.trim())
            .ok_or_else(|| format!("unknown measurement kind '{}' (expected velocity, angle or position)", text.trim()))
    }
}

/// The three rows of A at time `t_s` after the cycle origin, indexed `[kind.index()][param.index()]`.
pub fn measurement_rows(t_s: f64) -> [[f64; PARAM_COUNT]; 3] {
    MeasurementKind::ALL.map(|kind| measurement_row(kind, t_s))
}

/// The row of A for one measurement kind at time `t_s` after the cycle origin.
///
/// The angle row needs no trigonometry; the others one `sin_cos`, with 1 − C computed without cancellation
/// near t = 0 ([`one_minus_cos`]). This is the estimator's per-measurement hot path.
#[inline]
pub fn measurement_row(kind: MeasurementKind, t_s: f64) -> [f64; PARAM_COUNT] {
    let w = SCHULER_RADPS;
    let r = EARTH_RADIUS_M;
    match kind {
        MeasurementKind::Angle => [0.0, -t_s, 0.0, -1.0, 1.0 / r, 0.0, -1.0, 0.0],
        MeasurementKind::Velocity => {
            let (s, c) = (w * t_s).sin_cos();
            [s / w, -r * one_minus_cos(s, c), c, -(GRAVITY_MPS2 / w) * s, 0.0, -1.0, 0.0, 0.0]
        }
        MeasurementKind::Position => {
            let (s, c) = (w * t_s).sin_cos();
            let one_minus_c = one_minus_cos(s, c);
            [one_minus_c / (w * w), r * (s / w - t_s), s / w, -r * one_minus_c, 1.0, 0.0, 0.0, -1.0]
        }
    }
}

/// The noise-free measurement a·F of one kind at `t_s` after the origin, for disturbances `params` (SI).
pub fn predicted_measurement(kind: MeasurementKind, t_s: f64, params: &[f64; PARAM_COUNT]) -> f64 {
    measurement_row(kind, t_s).iter().zip(params).map(|(a, f)| a * f).sum()
}

/// 1 − cos x from (sin x, cos x) without cancellation: S²/(1 + C) where C > 0 (near x = 0, where 1 − C would lose
/// digits), 1 − C elsewhere.
#[inline]
pub fn one_minus_cos(s: f64, c: f64) -> f64 {
    if c > 0.0 { s * s / (1.0 + c) } else { 1.0 - c }
}
