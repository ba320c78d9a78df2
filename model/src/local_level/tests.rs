//! The design rows against an independent integration of the error ODE, and the observability facts of
//! `model.md` ("Beyond the seed: a local-level INS") at L = 55°, 1 Hz, 3600 s.

use super::earth::{EARTH_RATE_RADPS, Radii, gravity_mps2};
use super::*;
use nalgebra::DMatrix;

/// The outputs minus the meter biases at `t0 + duration` for one unit disturbance, by RK4 on
/// x' = F x + B u at a step of `h` (the latitude integrated beside the state).
fn integrated_rows(trajectory: &Trajectory, t0: f64, disturbance: Disturbance, times: &[f64]) -> Vec<[f64; 7]> {
    let mut x = [0.0; STATE_COUNT];
    let mut u = [0.0; SENSOR_COUNT];
    if let Some(i) = Disturbance::INITIAL.iter().position(|&d| d == disturbance) {
        x[i] = 1.0;
    }
    if let Some(i) = Disturbance::SENSORS.iter().position(|&d| d == disturbance) {
        u[i] = 1.0;
    }
    let h = 0.25;
    let (mut t, mut point) = (t0, trajectory.point_at(t0));
    let mut out = Vec::new();
    for &target in times {
        while t < target - 1e-9 {
            let mid = trajectory::advance(&point, 0.5 * h);
            let end = trajectory::advance(&mid, 0.5 * h);
            let add =
                |a: &ErrorVector, k: &ErrorVector, s: f64| -> ErrorVector { std::array::from_fn(|i| a[i] + s * k[i]) };
            let k1 = error_rate(&point, &x, &u);
            let k2 = error_rate(&mid, &add(&x, &k1, 0.5 * h), &u);
            let k3 = error_rate(&mid, &add(&x, &k2, 0.5 * h), &u);
            let k4 = error_rate(&end, &add(&x, &k3, h), &u);
            x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
            (t, point) = (t + h, end);
        }
        let mut y = outputs(&point, &x);
        if let Some(channel) = disturbance.meter_channel() {
            y[channel.index()] -= 1.0;
        }
        out.push(y);
    }
    out
}

fn check_rows_against_integration(trajectory: Trajectory) {
    let (t0, dt) = (1000.0, 1.0);
    let times: Vec<f64> = (0..=36).map(|k| t0 + 100.0 * k as f64).collect();
    let mut stepper = RowStepper::new(&trajectory, t0, dt);
    let mut design = Vec::new();
    for k in 0..=3600 {
        if k % 100 == 0 {
            design.push(stepper.rows());
        }
        stepper.step();
    }
    for d in Disturbance::ALL {
        let truth = integrated_rows(&trajectory, t0, d, &times);
        let scale = truth.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for (k, (rows, y)) in design.iter().zip(&truth).enumerate() {
            for c in Channel::ALL {
                let (a, b) = (rows[c.index()][d.index()], y[c.index()]);
                assert!(
                    (a - b).abs() <= 1e-9 * scale,
                    "{d} {c:?} at {} s: rows {a} vs RK4 {b} (scale {scale})",
                    k * 100
                );
            }
        }
    }
}

#[test]
fn rows_at_rest_equal_an_integration_of_the_error_ode() {
    check_rows_against_integration(Trajectory::at_rest(55f64.to_radians(), 0.3));
}

#[test]
fn rows_on_a_course_equal_an_integration_of_the_error_ode() {
    check_rows_against_integration(Trajectory::course(-30f64.to_radians(), 1.0, 7.0, -7.0));
}

#[test]
fn random_access_rows_equal_stepped_rows() {
    let trajectory = Trajectory::at_rest(0.9, 0.0);
    let mut stepper = RowStepper::new(&trajectory, 50.0, 0.5);
    for _ in 0..600 {
        stepper.step();
    }
    let (a, b) = (stepper.rows(), rows_at(&trajectory, 50.0, 350.0));
    for (ra, rb) in a.iter().zip(&b) {
        for (x, y) in ra.iter().zip(rb) {
            assert!((x - y).abs() <= 1e-9 * x.abs().max(1.0), "{x} vs {y}");
        }
    }
}

/// 1σ of each channel's noise (position 20 m, velocity 0.05 m/s, roll/pitch 2e-5 rad, heading 1e-4 rad).
const NOISE: [f64; 7] = [20.0, 20.0, 0.05, 0.05, 2e-5, 2e-5, 1e-4];

/// Prior 1σ of the 19 disturbances (model.md's figures).
const PRIOR: [f64; DISTURBANCE_COUNT] = [
    1.5e-7, 1.5e-7, 1.5e-7, 5e-4, 5e-4, 100.0, 100.0, 0.5, 0.5, 1e-4, 1e-4, 1e-3, 0.1, 0.1, 5e-5, 5e-5, 5e-4, 50.0,
    50.0,
];

/// A whitened by the noise (rows) for one 3600 s cycle at 1 Hz at rest at 55° N.
fn whitened_design() -> DMatrix<f64> {
    let trajectory = Trajectory::at_rest(55f64.to_radians(), 0.0);
    let mut stepper = RowStepper::new(&trajectory, 0.0, 1.0);
    let mut a = DMatrix::zeros(3600 * 7, DISTURBANCE_COUNT);
    for k in 0..3600 {
        stepper.step();
        let rows = stepper.rows();
        for c in 0..7 {
            for j in 0..DISTURBANCE_COUNT {
                a[(7 * k + c, j)] = rows[c][j] / NOISE[c];
            }
        }
    }
    a
}

/// The five combinations of `model.md` in parameter units (at rest at latitude L, heading 0).
fn named_null_combinations(latitude_rad: f64) -> [(&'static str, Vec<(Disturbance, f64)>); 5] {
    use Disturbance::*;
    let (s, c) = latitude_rad.sin_cos();
    let (w, g, r_n) = (EARTH_RATE_RADPS, gravity_mps2(latitude_rad), Radii::at(latitude_rad).meridian_m);
    [
        ("δr_E = b_pE", vec![(InitialPositionE, 1.0), (PositionMeterBiasE, 1.0)]),
        (
            "δr_N = b_pN (+ the latitude error's Earth rate on ε_x, ε_z)",
            vec![
                (InitialPositionN, 1.0),
                (PositionMeterBiasN, 1.0),
                (GyroDriftX, -w * s / r_n),
                (GyroDriftZ, -w * c / r_n),
            ],
        ),
        (
            "φ_D = −b_heading, ε_y = Ω cos L φ_D",
            vec![(InitialAzimuth, 1.0), (AttitudeMeterBiasHeading, -1.0), (GyroDriftY, w * c)],
        ),
        (
            "∇_y = g φ_N, b_roll = −φ_N, ε_y = Ω sin L φ_N",
            vec![(InitialTiltN, 1.0), (AccelBiasY, g), (AttitudeMeterBiasRoll, -1.0), (GyroDriftY, w * s)],
        ),
        (
            "∇_x = −g φ_E, b_pitch = −φ_E, ε_x = −Ω sin L φ_E, ε_z = −Ω cos L φ_E",
            vec![
                (InitialTiltE, 1.0),
                (AccelBiasX, -g),
                (AttitudeMeterBiasPitch, -1.0),
                (GyroDriftX, -w * s),
                (GyroDriftZ, -w * c),
            ],
        ),
    ]
}

/// Found: the 14th singular value (columns scaled by the prior σ) is 1.3e-2 of the largest, the 15th 2e-15;
/// every named combination leaves |A c| / (|A| |c|) below 4e-14 (exact, rounding only, once its gyro terms are
/// included).
#[test]
fn full_form_has_rank_14_and_the_five_named_null_combinations() {
    let a = whitened_design();
    // Columns scaled by the prior σ: every column dimensionless.
    let scaled = DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)] * PRIOR[j]);
    let r = scaled.clone().qr().r();
    let mut sv: Vec<f64> = r.singular_values().iter().copied().collect();
    sv.sort_by(|x, y| y.total_cmp(x));
    let relative: Vec<f64> = sv.iter().map(|s| s / sv[0]).collect();
    assert!(relative[13] > 1e-6, "14th singular value {:e} (spectrum {relative:?})", relative[13]);
    assert!(relative[14] < 1e-12, "15th singular value {:e} (spectrum {relative:?})", relative[14]);
    eprintln!("singular values / largest: {relative:?}");
    let norm_a = sv[0];
    for (name, terms) in named_null_combinations(55f64.to_radians()) {
        let mut c = nalgebra::DVector::zeros(DISTURBANCE_COUNT);
        for (d, v) in terms {
            c[d.index()] = v;
        }
        let residual =
            (&a * &c).norm() / (norm_a * (c.component_div(&nalgebra::DVector::from_row_slice(&PRIOR))).norm());
        eprintln!("{name}: {residual:e}");
        assert!(residual < 1e-9, "{name}: |A c| / (|A| |c|) = {residual:e}");
    }
}

/// Found: every σ within 0.7 % of model.md's two-digit figures; the tolerance is 2 %.
#[test]
fn reduced_form_has_full_rank_and_model_md_sigmas() {
    let a = whitened_design();
    let columns: Vec<usize> = Disturbance::INITIAL.iter().map(|d| d.index()).collect();
    let reduced = a.select_columns(&columns);
    let normal = reduced.transpose() * &reduced;
    let covariance = normal.clone().try_inverse().expect("the reduced normal matrix is regular");
    let sigma: Vec<f64> = (0..7).map(|i| covariance[(i, i)].sqrt()).collect();
    let expected = [0.74, 0.67, 9.1e-4, 5.9e-4, 6.9e-8, 8.8e-8, 1.4e-6];
    eprintln!("reduced σ: {sigma:?}");
    for ((d, got), want) in Disturbance::INITIAL.iter().zip(&sigma).zip(expected) {
        assert!((got / want - 1.0).abs() < 0.02, "{d}: σ {got:e}, model.md {want:e}");
    }
    assert_eq!(reduced.rank(1e-12 * reduced.norm()), 7);
}
