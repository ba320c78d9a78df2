//! One scalar measurement (INS − external meter) and its validation.

use model::MeasurementKind;

/// One difference between the INS indication and an external meter, with the meter's 1σ noise.
///
/// `value` is l_v [m/s], l_a [rad] or l_p [m] of `model.md` ("Measurements"); Ψ is diagonal with σ².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Simulated time of the measurement [s] (absolute; the cycle origin is subtracted when accumulating).
    pub t_s: f64,
    pub kind: MeasurementKind,
    /// INS − meter, SI units of the kind.
    pub value: f64,
    /// 1σ of the meter's white noise, SI units of the kind; must be finite and > 0.
    pub sigma: f64,
}

/// Why a measurement was rejected. The accumulator is unchanged by a rejected measurement.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MeasurementError {
    #[error("time {t_s} s is not finite")]
    NonFiniteTime { t_s: f64 },
    #[error(
        "time {t_s} s is earlier than the previous measurement's {previous_t_s} s (time must not decrease within a cycle)"
    )]
    TimeWentBackwards { t_s: f64, previous_t_s: f64 },
    #[error("{kind} value {value} is not finite")]
    NonFiniteValue { kind: MeasurementKind, value: f64 },
    #[error("{kind} sigma {sigma} is not finite")]
    NonFiniteSigma { kind: MeasurementKind, sigma: f64 },
    #[error("{kind} sigma {sigma} must be > 0")]
    NonPositiveSigma { kind: MeasurementKind, sigma: f64 },
}

impl Measurement {
    /// Checks the fields that do not depend on the accumulator's state.
    pub fn validate(&self) -> Result<(), MeasurementError> {
        let kind = self.kind;
        if !self.t_s.is_finite() {
            return Err(MeasurementError::NonFiniteTime { t_s: self.t_s });
        }
        if !self.value.is_finite() {
            return Err(MeasurementError::NonFiniteValue { kind, value: self.value });
        }
        if !self.sigma.is_finite() {
            return Err(MeasurementError::NonFiniteSigma { kind, sigma: self.sigma });
        }
        if self.sigma <= 0.0 {
            return Err(MeasurementError::NonPositiveSigma { kind, sigma: self.sigma });
        }
        Ok(())
    }
}
