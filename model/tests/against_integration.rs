//! The rows of A and the closed-form state agree with a direct RK4 integration of the dynamics of `model.md`.
//!
//! Tolerance: 1e-9 relative to the largest magnitude each quantity reaches over the run. RK4 with a 1 s step on
//! a system whose fastest mode is the Schuler frequency (ω·h ≈ 1.2e-3) has a global error near
//! (ωh)⁴ ≈ 2e-12 relative over 12 h, three orders below the tolerance; a wrong sign or a missing factor in any
//! entry of A is off by O(1).

use model::{EARTH_RADIUS_M, ErrorState, MeasurementKind, PARAM_COUNT, closed_form_state, derivative, measurement_row};
use rand::{Rng, SeedableRng, rngs::StdRng};

fn rk4_step(x: &ErrorState, f1: f64, eps: f64, h: f64) -> ErrorState {
    let add = |a: &ErrorState, k: &ErrorState, s: f64| ErrorState {
        velocity_mps: a.velocity_mps + s * k.velocity_mps,
        tilt_rad: a.tilt_rad + s * k.tilt_rad,
        position_m: a.position_m + s * k.position_m,
    };
    let k1 = derivative(x, f1, eps);
    let k2 = derivative(&add(x, &k1, h / 2.0), f1, eps);
    let k3 = derivative(&add(x, &k2, h / 2.0), f1, eps);
    let k4 = derivative(&add(x, &k3, h), f1, eps);
    let mut out = *x;
    out.velocity_mps += h / 6.0 * (k1.velocity_mps + 2.0 * k2.velocity_mps + 2.0 * k3.velocity_mps + k4.velocity_mps);
    out.tilt_rad += h / 6.0 * (k1.tilt_rad + 2.0 * k2.tilt_rad + 2.0 * k3.tilt_rad + k4.tilt_rad);
    out.position_m += h / 6.0 * (k1.position_m + 2.0 * k2.position_m + 2.0 * k3.position_m + k4.position_m);
    out
}

/// Random navigation-grade-to-poor disturbances, each with a random sign, in SI.
fn random_params(rng: &mut StdRng) -> [f64; PARAM_COUNT] {
    let scales = [5e-4, 1e-7, 0.5, 1e-4, 100.0, 0.1, 5e-5, 50.0];
    scales.map(|s| s * rng.random_range(-1.0..1.0))
}

fn measurements(state: &ErrorState, f: &[f64; PARAM_COUNT]) -> [f64; 3] {
    [state.velocity_mps - f[5], state.position_m / EARTH_RADIUS_M - state.tilt_rad - f[6], state.position_m - f[7]]
}

#[test]
fn closed_form_and_rows_match_rk4_up_to_12_hours() {
    let mut rng = StdRng::seed_from_u64(20261214);
    for trial in 0..6 {
        let f = random_params(&mut rng);
        let initial = ErrorState { velocity_mps: f[2], tilt_rad: f[3], position_m: f[4] };
        let step_s = 1.0;
        let mut x = initial;
        let mut rk4 = Vec::new();
        let mut closed = Vec::new();
        let mut from_rows = Vec::new();
        let mut from_state = Vec::new();
        for k in 1..=43_200u32 {
            x = rk4_step(&x, f[0], f[1], step_s);
            if k % 97 == 0 || k == 43_200 {
                let t = f64::from(k) * step_s;
                rk4.push(x.to_array());
                closed.push(closed_form_state(t, f[0], f[1], &initial).to_array());
                from_state.push(measurements(&x, &f));
                let rows = MeasurementKind::ALL
                    .map(|kind| measurement_row(kind, t).iter().zip(&f).map(|(a, p)| a * p).sum::<f64>());
                from_rows.push(rows);
            }
        }
        assert_close(&rk4, &closed, &format!("trial {trial}: closed-form state"));
        assert_close(&from_state, &from_rows, &format!("trial {trial}: rows of A"));
    }
}

fn assert_close(reference: &[[f64; 3]], candidate: &[[f64; 3]], what: &str) {
    for component in 0..3 {
        let scale = reference.iter().map(|r| r[component].abs()).fold(0.0, f64::max);
        let worst =
            reference.iter().zip(candidate).map(|(r, c)| (r[component] - c[component]).abs()).fold(0.0, f64::max);
        assert!(worst <= 1e-9 * scale, "{what}, component {component}: worst error {worst:e}, scale {scale:e}");
    }
}

/// The seed's printed sign of the f4 entry of the velocity row, +(g/ω)·S, disagrees with the dynamics:
/// the row used here must have the corrected one (`model.md`).
#[test]
fn velocity_row_has_the_corrected_f4_sign() {
    let t = 1000.0;
    let row = measurement_row(MeasurementKind::Velocity, t);
    assert!(row[3] < 0.0, "f4 entry of the velocity row at t = {t} s must be −(g/ω)·sin ωt < 0, got {}", row[3]);
    let x = closed_form_state(t, 0.0, 0.0, &ErrorState { velocity_mps: 0.0, tilt_rad: 2e-5, position_m: 0.0 });
    assert!((row[3] * 2e-5 - x.velocity_mps).abs() < 1e-12);
}
