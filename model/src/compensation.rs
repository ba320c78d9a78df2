//! The cumulative compensation state (`shared/design/architecture.md`, "Cycles and compensation").
//!
//! The compensation is the model's current belief about the eight disturbances, expressed relative to an
//! origin time t_c: the constants (f1, ε, f6, f7, f8) and the error state (f3, f4, f5) = (δv, φ, δs)(t_c).
//! Its predicted INS error at any time t is the closed form propagated from t_c, and its predicted
//! measurement is A(t − t_c)·C.
//!
//! Applying a correction ΔF estimated relative to a cycle origin t0 first moves the origin to t0 (propagating
//! the state in closed form, which changes no prediction) and then adds ΔF. By linearity (`model.md`, "Rows of
//! A") the prediction at every t then changes by exactly A(t − t0)·ΔF.

use crate::measurement::{MeasurementKind, predicted_measurement};
use crate::params::{PARAM_COUNT, Param};
use crate::state::{ErrorState, closed_form_state};

/// Cumulative compensation: parameter values (SI, column order) relative to `origin_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compensation {
    /// Time t_c [s] at which the initial-error entries (f3, f4, f5) hold.
    pub origin_s: f64,
    /// f1..f8 in SI; f3..f5 are the predicted error state at `origin_s`.
    pub values: [f64; PARAM_COUNT],
}

impl Default for Compensation {
    fn default() -> Self {
        Compensation::zero(0.0)
    }
}

impl Compensation {
    /// No compensation, with origin `origin_s`.
    pub fn zero(origin_s: f64) -> Compensation {
        Compensation { origin_s, values: [0.0; PARAM_COUNT] }
    }

    pub fn value(&self, param: Param) -> f64 {
        self.values[param.index()]
    }

    /// The predicted INS error state at `t_s` (closed form from the origin).
    pub fn predicted_error(&self, t_s: f64) -> ErrorState {
        let v = &self.values;
        let initial = ErrorState { velocity_mps: v[2], tilt_rad: v[3], position_m: v[4] };
        closed_form_state(t_s - self.origin_s, v[0], v[1], &initial)
    }

    /// The predicted measurement (INS − meter) of one kind at `t_s`: A(t − t_c)·C.
    pub fn predicted_measurement(&self, kind: MeasurementKind, t_s: f64) -> f64 {
        predicted_measurement(kind, t_s - self.origin_s, &self.values)
    }

    /// The same compensation expressed relative to a new origin `origin_s` (no prediction changes).
    pub fn rebased(&self, origin_s: f64) -> Compensation {
        let state = self.predicted_error(origin_s);
        let mut values = self.values;
        values[2] = state.velocity_mps;
        values[3] = state.tilt_rad;
        values[4] = state.position_m;
        Compensation { origin_s, values }
    }

    /// The compensation after adding `delta` (ΔF, SI, column order) estimated relative to the cycle origin `t0_s`.
    pub fn applied(&self, delta: &[f64; PARAM_COUNT], t0_s: f64) -> Compensation {
        let mut next = self.rebased(t0_s);
        for (value, d) in next.values.iter_mut().zip(delta) {
            *value += d;
        }
        next
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measurement::measurement_row;

    fn sample_values() -> [f64; PARAM_COUNT] {
        [4.9e-4, 4.8e-8, 0.3, 5e-5, 80.0, 0.05, 2e-5, 25.0]
    }

    #[test]
    fn rebasing_changes_no_prediction() {
        let c = Compensation { origin_s: 100.0, values: sample_values() };
        let moved = c.rebased(5000.0);
        for t in [0.0, 700.0, 5000.0, 20_000.0] {
            for kind in MeasurementKind::ALL {
                let (a, b) = (c.predicted_measurement(kind, t), moved.predicted_measurement(kind, t));
                assert!((a - b).abs() <= 1e-9 * a.abs().max(1.0), "{kind} at {t}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn applying_delta_changes_prediction_by_a_times_delta() {
        let c = Compensation { origin_s: 0.0, values: sample_values() };
        let delta = [1e-5, -2e-9, 0.01, -3e-6, 5.0, 0.002, 1e-6, -3.0];
        let t0 = 3600.0;
        let next = c.applied(&delta, t0);
        for t in [3600.0, 4000.0, 7200.0, 40_000.0] {
            for kind in MeasurementKind::ALL {
                let row = measurement_row(kind, t - t0);
                let change: f64 = row.iter().zip(&delta).map(|(a, d)| a * d).sum();
                let got = next.predicted_measurement(kind, t) - c.predicted_measurement(kind, t);
                assert!((got - change).abs() <= 1e-9 * change.abs().max(1e-6), "{kind} at {t}: {got} vs {change}");
            }
        }
    }
}
