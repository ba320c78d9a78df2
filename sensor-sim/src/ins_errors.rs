//! `sensor-sim ins-errors`: the scenario's true INS errors without meter noise, one CSV row per sample — a
//! reference generator, and the hook for checking the error model from outside (`docs/local-level.md`).
//!
//! The truth is integrated numerically from the error ODE of the scenario's model
//! (`model::ErrorModel::truth_derivative`: x' = F(t) x + B u(t), the latitude carried beside the state), with
//! classical RK4 at steps of at most [`MAX_STEP_S`]; never from the rows of A, so the two check each other.
//! The true parameters follow the scenario's faults: between two breakpoints they are affine in t, each span is
//! integrated on its own and the forcing is exact at every stage, so a step lands exactly at its at_s.
//!
//! Columns: [`HEADER`]. For the Schuler channel north is the channel (δs, δv), `pitch_rad` its angle indication
//! error θ − φ (what its angle meter compares), the other columns 0.

use model::ErrorModel;
use model::error_model::{InsErrors, MAX_PARAMS, TRUTH_STATE_LEN, TruthState};
use scenario::Scenario;
use std::io::{self, Write};

/// The largest RK4 step [s]; longer sample intervals are sub-stepped.
pub const MAX_STEP_S: f64 = 1.0;

/// The CSV header.
pub const HEADER: &str = "t_s,position_n_m,position_e_m,velocity_n_mps,velocity_e_mps,roll_rad,pitch_rad,heading_rad";

/// The true parameters on one span between breakpoints, affine in t: value(t) = value(mid) + rate·(t − mid).
struct Forcing {
    mid_s: f64,
    values: [f64; MAX_PARAMS],
    rates: [f64; MAX_PARAMS],
}

impl Forcing {
    /// The forcing on [a, b], which holds no breakpoint inside (evaluated at its midpoint).
    fn on_span(scenario: &Scenario, a_s: f64, b_s: f64) -> Forcing {
        let mid_s = 0.5 * (a_s + b_s);
        Forcing { mid_s, values: scenario.model_params_at(mid_s), rates: scenario.model_param_rates_at(mid_s) }
    }

    fn at(&self, t_s: f64) -> [f64; MAX_PARAMS] {
        let dt = t_s - self.mid_s;
        std::array::from_fn(|i| self.values[i] + self.rates[i] * dt)
    }
}

/// The truth state integrated forward in time through the scenario's breakpoints.
pub struct TruthIntegrator<'a> {
    scenario: &'a Scenario,
    model: ErrorModel,
    breakpoints_s: Vec<f64>,
    t_s: f64,
    state: TruthState,
}

impl<'a> TruthIntegrator<'a> {
    /// The truth at t = 0: the scenario's initial errors.
    pub fn new(scenario: &'a Scenario) -> TruthIntegrator<'a> {
        let model = scenario.error_model();
        let state = model.initial_truth(&scenario.model_params_at(0.0));
        TruthIntegrator { scenario, model, breakpoints_s: scenario.model_breakpoints_s(), t_s: 0.0, state }
    }

    /// The INS errors at the current time.
    pub fn ins_errors(&self) -> InsErrors {
        self.model.ins_errors(&self.state)
    }

    /// Moves the truth on to `to_s` (≥ the current time), cut at every breakpoint inside.
    pub fn advance_to(&mut self, to_s: f64) {
        let inside: Vec<f64> = self.breakpoints_s.iter().copied().filter(|&b| b > self.t_s && b < to_s).collect();
        for b_s in inside.into_iter().chain(std::iter::once(to_s)) {
            self.span(b_s);
        }
    }

    /// RK4 over [t, b], a span with no breakpoint inside, in equal steps of at most [`MAX_STEP_S`].
    fn span(&mut self, b_s: f64) {
        let a_s = self.t_s;
        if b_s <= a_s {
            return;
        }
        let forcing = Forcing::on_span(self.scenario, a_s, b_s);
        let steps = ((b_s - a_s) / MAX_STEP_S).ceil().max(1.0) as u64;
        let h = (b_s - a_s) / steps as f64;
        for i in 0..steps {
            self.state = rk4_step(&self.model, &forcing, &self.state, a_s + i as f64 * h, h);
        }
        self.t_s = b_s;
    }
}

/// One classical RK4 step of `h` from (`t_s`, `x`).
fn rk4_step(model: &ErrorModel, forcing: &Forcing, x: &TruthState, t_s: f64, h: f64) -> TruthState {
    let f = |x: &TruthState, t: f64| model.truth_derivative(x, &forcing.at(t));
    let add = |x: &TruthState, k: &TruthState, s: f64| -> TruthState { std::array::from_fn(|i| x[i] + s * k[i]) };
    let k1 = f(x, t_s);
    let k2 = f(&add(x, &k1, 0.5 * h), t_s + 0.5 * h);
    let k3 = f(&add(x, &k2, 0.5 * h), t_s + 0.5 * h);
    let k4 = f(&add(x, &k3, h), t_s + h);
    std::array::from_fn::<_, TRUTH_STATE_LEN, _>(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Writes [`HEADER`] and one row per sample of the scenario (t_k = k / rate_hz); returns the row count.
/// Numbers are Rust's shortest round-trip form.
pub fn write_ins_errors(scenario: &Scenario, out: &mut impl Write) -> io::Result<u64> {
    writeln!(out, "{HEADER}")?;
    let mut truth = TruthIntegrator::new(scenario);
    for seq in 0..scenario.sample_count() {
        let t_s = scenario.sample_time_s(seq);
        truth.advance_to(t_s);
        let errors = truth.ins_errors();
        write!(out, "{t_s:?}")?;
        for e in errors {
            write!(out, ",{e:?}")?;
        }
        writeln!(out)?;
    }
    Ok(scenario.sample_count())
}
