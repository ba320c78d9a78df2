//! Shared helpers of the estimator's tests: noise-free and noisy cycles of the three meters.
#![allow(dead_code)]

use estimator::{Accumulator, Measurement};
use model::{MeasurementKind, PARAM_COUNT, ParamSet, measurement_row};

/// `model.md`'s example meters: σ_v = 0.05 m/s, σ_a = 2.4e-5 rad, σ_p = 30 m.
pub const SIGMAS: [f64; 3] = [0.05, 2.4e-5, 30.0];

/// `model.md`'s example priors in SI: 50 µg, 0.01°/h, 0.5 m/s, 1e-4 rad, 100 m, 0.1 m/s, 5e-5 rad, 50 m.
pub fn example_prior_sigmas() -> [f64; PARAM_COUNT] {
    let ug = 1e-6 * model::GRAVITY_MPS2;
    let deg_per_h = std::f64::consts::PI / 180.0 / 3600.0;
    [50.0 * ug, 0.01 * deg_per_h, 0.5, 1e-4, 100.0, 0.1, 5e-5, 50.0]
}

/// Measurements of every kind at t = origin + k/rate for k in 0..n, values A·F + noise(k).
pub fn cycle(
    origin_s: f64,
    n: usize,
    rate_hz: f64,
    truth: &[f64; PARAM_COUNT],
    mut noise: impl FnMut(usize) -> f64,
) -> Vec<Measurement> {
    let mut out = Vec::with_capacity(3 * n);
    for k in 0..n {
        let t_s = origin_s + k as f64 / rate_hz;
        for kind in MeasurementKind::ALL {
            let row = measurement_row(kind, t_s - origin_s);
            let clean: f64 = row.iter().zip(truth).map(|(a, f)| a * f).sum();
            let sigma = SIGMAS[kind.index()];
            out.push(Measurement { t_s, kind, value: clean + sigma * noise(3 * k + kind.index()), sigma });
        }
    }
    out
}

pub fn accumulate(origin_s: f64, params: ParamSet, measurements: &[Measurement]) -> Accumulator {
    let mut acc = Accumulator::new(origin_s, params);
    for m in measurements {
        acc.add(m).expect("valid measurement");
    }
    acc
}
