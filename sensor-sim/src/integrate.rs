//! Numerical integration of the true INS error (`model.md`, "State and dynamics"):
//!
//! ```text
//! δv' = f1(t) − g·φ        φ' = δv/R + ε(t)        δs' = δv
//! ```
//!
//! with classical fourth-order Runge–Kutta at a fixed step of at most [`MAX_STEP_S`]. f1 and ε follow the
//! scenario's faults: between two breakpoints (fault start/end times) they are affine in t, so each span between
//! breakpoints is integrated on its own, with f1(t), ε(t) exact at every RK4 stage. A step fault at at_s is
//! therefore honoured exactly: the integration lands on at_s and continues with the new value.
//!
//! Accuracy: for this linear system RK4's local error is of order (ωh)⁵/120 ≈ 2.5e-17 (relative) at h = 1 s
//! (ω = 1.24e-3 rad/s), so over a day the truth differs from the closed form by rounding only.

use model::{ErrorState, PARAM_COUNT, Param, derivative};
use scenario::Scenario;

/// The largest internal step [s]; longer sample intervals are sub-stepped.
pub const MAX_STEP_S: f64 = 1.0;

/// The accelerometer bias f1 [m/s²] and gyro drift ε [rad/s] at a time, as an affine function of t on one span
/// between breakpoints: value(t) = value(mid) + rate·(t − mid).
#[derive(Debug, Clone, Copy)]
struct Forcing {
    mid_s: f64,
    accel_bias_mps2: f64,
    gyro_drift_radps: f64,
    accel_rate: f64,
    gyro_rate: f64,
}

impl Forcing {
    /// The forcing on the span [a, b], which holds no breakpoint inside: evaluated at its midpoint, where the
    /// parameters' one-sided limits at a and b do not matter.
    fn on_span(scenario: &Scenario, a_s: f64, b_s: f64) -> Forcing {
        let mid_s = 0.5 * (a_s + b_s);
        let params: [f64; PARAM_COUNT] = scenario.true_params_at(mid_s);
        let rates = scenario.true_param_rates_at(mid_s);
        Forcing {
            mid_s,
            accel_bias_mps2: params[Param::AccelBias.index()],
            gyro_drift_radps: params[Param::GyroDrift.index()],
            accel_rate: rates[Param::AccelBias.index()],
            gyro_rate: rates[Param::GyroDrift.index()],
        }
    }

    fn derivative_at(&self, state: &ErrorState, t_s: f64) -> ErrorState {
        let dt = t_s - self.mid_s;
        derivative(state, self.accel_bias_mps2 + self.accel_rate * dt, self.gyro_drift_radps + self.gyro_rate * dt)
    }
}

/// state + h·k, component-wise.
fn add_scaled(state: &ErrorState, h: f64, k: &ErrorState) -> ErrorState {
    ErrorState {
        velocity_mps: state.velocity_mps + h * k.velocity_mps,
        tilt_rad: state.tilt_rad + h * k.tilt_rad,
        position_m: state.position_m + h * k.position_m,
    }
}

/// One classical RK4 step of length `h_s` from (`t_s`, `state`) for the right-hand side `f(state, t)`:
/// x(t + h) = x + h/6·(k1 + 2k2 + 2k3 + k4).
pub fn rk4_step(state: &ErrorState, t_s: f64, h_s: f64, f: impl Fn(&ErrorState, f64) -> ErrorState) -> ErrorState {
    let k1 = f(state, t_s);
    let k2 = f(&add_scaled(state, 0.5 * h_s, &k1), t_s + 0.5 * h_s);
    let k3 = f(&add_scaled(state, 0.5 * h_s, &k2), t_s + 0.5 * h_s);
    let k4 = f(&add_scaled(state, h_s, &k3), t_s + h_s);
    let sum = ErrorState {
        velocity_mps: k1.velocity_mps + 2.0 * k2.velocity_mps + 2.0 * k3.velocity_mps + k4.velocity_mps,
        tilt_rad: k1.tilt_rad + 2.0 * k2.tilt_rad + 2.0 * k3.tilt_rad + k4.tilt_rad,
        position_m: k1.position_m + 2.0 * k2.position_m + 2.0 * k3.position_m + k4.position_m,
    };
    add_scaled(state, h_s / 6.0, &sum)
}

/// The true error state at `to_s`, from `state` at `from_s` (`from_s ≤ to_s`), under the scenario's true f1(t)
/// and ε(t). The interval is cut at every breakpoint strictly inside it, and each span into equal steps of at
/// most [`MAX_STEP_S`]. The result depends only on (state, from_s, to_s), so integrating sample interval by
/// sample interval always reproduces the same bits.
pub fn propagate(scenario: &Scenario, breakpoints_s: &[f64], state: &ErrorState, from_s: f64, to_s: f64) -> ErrorState {
    let mut state = *state;
    let mut a_s = from_s;
    let inside = breakpoints_s.iter().copied().filter(|&b| b > from_s && b < to_s);
    for b_s in inside.chain(std::iter::once(to_s)) {
        state = propagate_span(scenario, &state, a_s, b_s);
        a_s = b_s;
    }
    state
}

/// RK4 over [a, b], a span with no breakpoint inside, in ⌈(b − a)/MAX_STEP_S⌉ equal steps.
fn propagate_span(scenario: &Scenario, state: &ErrorState, a_s: f64, b_s: f64) -> ErrorState {
    if b_s <= a_s {
        return *state;
    }
    let forcing = Forcing::on_span(scenario, a_s, b_s);
    let steps = ((b_s - a_s) / MAX_STEP_S).ceil().max(1.0) as u64;
    let h_s = (b_s - a_s) / steps as f64;
    let mut state = *state;
    for i in 0..steps {
        let t_s = a_s + i as f64 * h_s;
        state = rk4_step(&state, t_s, h_s, |x, t| forcing.derivative_at(x, t));
    }
    state
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::closed_form_state;

    /// 20 000 s at 1 Hz, constant biases, no fault.
    static NO_FAULT: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
        let run = "[run]\nduration_s = 20000\nrate_hz = 1\ncycle_s = 1000\nseed = 1\n";
        let truth = "[truth]\nf1 = 2e-4\nf2 = 4.8e-8\nf3 = 0.2\nf4 = 5e-5\nf5 = 50\n";
        format!("{run}{truth}{}", crate::simulate::TEST_NOISE_AND_PRIOR)
    });

    fn close(a: f64, b: f64, scale: f64) -> bool {
        (a - b).abs() <= 1e-9 * scale
    }

    #[test]
    fn one_long_interval_matches_the_closed_form() {
        let s = Scenario::from_str(&NO_FAULT, "test").unwrap();
        let x0 = s.initial_state();
        let got = propagate(&s, &[], &x0, 0.0, 20_000.0);
        let want = closed_form_state(20_000.0, 2e-4, 4.8e-8, &x0);
        assert!(close(got.velocity_mps, want.velocity_mps, 1.0), "{got:?} vs {want:?}");
        assert!(close(got.tilt_rad, want.tilt_rad, 1e-4), "{got:?} vs {want:?}");
        assert!(close(got.position_m, want.position_m, want.position_m.abs()), "{got:?} vs {want:?}");
    }

    #[test]
    fn a_ramp_in_gyro_drift_is_integrated_exactly_enough() {
        // ε(t) = ε0 + r·t has no closed form in `model`, but by linearity its effect is the integral of the
        // closed-form response to a drift step: compare with a 0.1 s-step integration instead.
        let text = format!("{}\n[[fault]]\nat_s = 0\nparam = \"f2\"\nramp_per_s = 1e-12\n", *NO_FAULT);
        let s = Scenario::from_str(&text, "test").unwrap();
        let x0 = s.initial_state();
        let coarse = propagate(&s, &s.breakpoints_s(), &x0, 0.0, 5000.0);
        let mut fine = x0;
        let forcing = Forcing::on_span(&s, 0.0, 5000.0);
        for i in 0..50_000 {
            fine = rk4_step(&fine, i as f64 * 0.1, 0.1, |x, t| forcing.derivative_at(x, t));
        }
        assert!(close(coarse.position_m, fine.position_m, fine.position_m.abs()), "{coarse:?} vs {fine:?}");
        assert!(close(coarse.tilt_rad, fine.tilt_rad, fine.tilt_rad.abs()), "{coarse:?} vs {fine:?}");
    }
}
