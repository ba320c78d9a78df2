//! The INS error state of one channel (`model.md`, "State and dynamics"), in SI units.
//!
//! Dynamics, with position error δs = R·θ [m] and gyro drift ε [rad/s]:
//!
//! ```text
//! δv' = f1 − g·φ        φ' = δv/R + ε        δs' = δv
//! ```
//!
//! Closed form from the origin state (f3, f4, f5) = (δv, φ, δs)(0), with S = sin ωt, C = cos ωt:
//!
//! ```text
//! δv(t) = f1·S/ω + R·ε·(C − 1) + f3·C − f4·(g/ω)·S
//! φ(t)  = f1·(1 − C)/g + ε·S/ω + f3·S/(ωR) + f4·C
//! δs(t) = f1·(1 − C)/ω² + R·ε·(S/ω − t) + f3·S/ω + f4·R·(C − 1) + f5
//! ```

use crate::constants::{EARTH_RADIUS_M, GRAVITY_MPS2, SCHULER_RADPS};
use crate::measurement::one_minus_cos;

/// The INS error (δv, φ, δs) at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorState {
    /// Velocity error δv [m/s].
    pub velocity_mps: f64,
    /// Platform tilt φ [rad].
    pub tilt_rad: f64,
    /// Position error δs = R·θ [m].
    pub position_m: f64,
}

impl ErrorState {
    /// Error of the INS angle indication, θ − φ = δs/R − φ [rad] (the platform's angle in inertial space).
    pub fn angle_error_rad(&self) -> f64 {
        self.position_m / EARTH_RADIUS_M - self.tilt_rad
    }

    /// As an array (δv, φ, δs), for integrators.
    pub fn to_array(self) -> [f64; 3] {
        [self.velocity_mps, self.tilt_rad, self.position_m]
    }
}

/// The right-hand side of the error dynamics: d(δv, φ, δs)/dt for accelerometer bias `accel_bias_mps2` and
/// gyro drift `gyro_drift_radps`.
pub fn derivative(state: &ErrorState, accel_bias_mps2: f64, gyro_drift_radps: f64) -> ErrorState {
    ErrorState {
        velocity_mps: accel_bias_mps2 - GRAVITY_MPS2 * state.tilt_rad,
        tilt_rad: state.velocity_mps / EARTH_RADIUS_M + gyro_drift_radps,
        position_m: state.velocity_mps,
    }
}

/// The closed-form error state at `t_s` after the origin, from the constant disturbances (f1, ε) and the origin
/// state `initial` = (f3, f4, f5).
pub fn closed_form_state(t_s: f64, accel_bias_mps2: f64, gyro_drift_radps: f64, initial: &ErrorState) -> ErrorState {
    let w = SCHULER_RADPS;
    let r = EARTH_RADIUS_M;
    let g = GRAVITY_MPS2;
    let (s, c) = (w * t_s).sin_cos();
    let one_minus_c = one_minus_cos(s, c);
    let (f1, eps) = (accel_bias_mps2, gyro_drift_radps);
    let (f3, f4, f5) = (initial.velocity_mps, initial.tilt_rad, initial.position_m);
    ErrorState {
        velocity_mps: f1 * s / w - r * eps * one_minus_c + f3 * c - f4 * (g / w) * s,
        tilt_rad: f1 * one_minus_c / g + eps * s / w + f3 * s / (w * r) + f4 * c,
        position_m: f1 * one_minus_c / (w * w) + r * eps * (s / w - t_s) + f3 * s / w - f4 * r * one_minus_c + f5,
    }
}
