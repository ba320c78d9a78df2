//! The cycle's solve at every rate and cycle length a user can configure (1 Hz to 10 kHz, 60 s to 24 h).
//!
//! Millions of rows per cycle make the data's information along the observed directions 10¹⁰–10¹³ times the
//! prior's; the prior must still decide the unobservable combinations, the MAP solve with a prior on every
//! parameter must never fail, the rank of the data must stay that of `model.md` ("Observability": 6 of 8 with
//! all three meters, the combinations (f1, f4, f7) and (f5, f7, f8)), and a carried prior the data agree with
//! must pass its test.
//!
//! The truth is drawn from the prior (seeded), so the MAP error is N(0, Ψ_F̃) and z = (F̃ − F)/σ is standard
//! normal per parameter: |z| < 5.5 fails a correct estimator with probability 4e-8 per value, 3e-6 over the
//! about 80 values checked here.

use estimator::{Accumulator, Measurement, Prior, prior_consistency, solve};
use model::{MeasurementKind, PARAM_COUNT, ParamSet, measurement_rows};
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, StandardNormal};

/// The default scenario's meter noise (velocity, angle, position) and prior σ.
const NOISE: [f64; 3] = [0.05, 2.4e-5, 30.0];
const PRIOR_SIGMA: [f64; PARAM_COUNT] = [4.9e-4, 4.85e-8, 0.5, 1e-4, 100.0, 0.1, 5e-5, 50.0];
const Z_LIMIT: f64 = 5.5;

fn prior() -> Prior {
    Prior::from_sigmas(&PRIOR_SIGMA.map(Some)).unwrap()
}

/// A truth drawn from the prior, and one cycle of the meters in `meters` (bit k = kind k) with white noise.
fn cycle(rate_hz: f64, cycle_s: f64, meters: u8, seed: u64, truth: &[f64; PARAM_COUNT]) -> Accumulator {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut acc = Accumulator::new(0.0, ParamSet::FULL);
    let samples = (rate_hz * cycle_s).round() as u64;
    for i in 0..samples {
        let t_s = i as f64 / rate_hz;
        let rows = measurement_rows(t_s);
        for kind in MeasurementKind::ALL.into_iter().filter(|k| meters & (1 << k.index()) != 0) {
            let row = &rows[kind.index()];
            let sigma = NOISE[kind.index()];
            let noise: f64 = StandardNormal.sample(&mut rng);
            let value = row.iter().zip(truth).map(|(a, f)| a * f).sum::<f64>() + sigma * noise;
            acc.add(&Measurement { t_s, kind, value, sigma }).unwrap();
        }
    }
    acc
}

fn drawn_truth(seed: u64) -> [f64; PARAM_COUNT] {
    let mut rng = StdRng::seed_from_u64(seed ^ 0x5eed);
    std::array::from_fn(|i| {
        let n: f64 = StandardNormal.sample(&mut rng);
        PRIOR_SIGMA[i] * n
    })
}

fn check_z(what: &str, solution: &estimator::Solution, truth: &[f64; PARAM_COUNT]) {
    let sigma = solution.sigma();
    for p in solution.params.iter() {
        let i = p.index();
        assert!(sigma[i].is_finite() && sigma[i] > 0.0, "{what}: σ of {p} is {}", sigma[i]);
        let z = (solution.estimate[i] - truth[i]) / sigma[i];
        assert!(z.abs() < Z_LIMIT, "{what}: {p} error {z:.2}σ (limit {Z_LIMIT})");
    }
}

/// Full form with the scenario's prior, all three meters: solves, reports the data's rank 6 with
/// model.md's two combinations, z in bounds, and the prior passes its test against the data.
fn full_form(rate_hz: f64, cycle_s: f64, seed: u64) {
    let what = format!("full form at {rate_hz} Hz, {cycle_s} s cycles");
    let truth = drawn_truth(seed);
    let acc = cycle(rate_hz, cycle_s, 0b111, seed, &truth);
    let solution = solve(&acc, ParamSet::FULL, &prior()).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(solution.observability.rank, 6, "{what}: rank of the data");
    let combinations: Vec<String> = solution.observability.unobservable.iter().map(|c| c.describe()).collect();
    assert_eq!(combinations.len(), 2, "{what}: {combinations:?}");
    assert!(combinations[0].starts_with("accel_bias_mps2 = 9.80665·δ"), "{what}: {combinations:?}");
    check_z(&what, &solution, &truth);
    let test = prior_consistency(&acc, ParamSet::FULL, &prior()).expect("a prior on every parameter");
    assert!(!test.contradicted(), "{what}: a prior the truth was drawn from fails its test: {test:?}");
}

#[test]
fn full_form_solves_from_1_hz_to_10_khz() {
    for (rate_hz, cycle_s, seed) in [
        (1.0, 60.0, 1),
        (1.0, 3600.0, 2),
        (1.0, 86_400.0, 3),
        (100.0, 3600.0, 4),
        (1000.0, 3600.0, 5),
        (10_000.0, 600.0, 6),
    ] {
        full_form(rate_hz, cycle_s, seed);
    }
}

/// A day at 10 kHz (8.6·10⁸ samples, minutes): `cargo nextest run --release -E 'test(day_at_10_khz)' --run-ignored all`.
#[test]
#[ignore = "minutes of accumulation; run by hand"]
fn full_form_solves_a_day_at_10_khz() {
    full_form(10_000.0, 86_400.0, 7);
}

/// Reduced form (f3, f4, f5, no prior) with the other parameters compensated exactly, all meters and with the
/// angle meter excluded; full form without the angle meter (the prior decides more): all solve at 1 kHz.
#[test]
fn reduced_form_and_excluded_meters_solve_at_1_khz() {
    let reduced = ParamSet::from_mask(0b0001_1100);
    for (meters, seed) in [(0b111u8, 11), (0b101, 12)] {
        let what = format!("reduced form at 1 kHz, meters {meters:03b}");
        let mut truth = drawn_truth(seed);
        for p in ParamSet::FULL.minus(reduced).iter() {
            truth[p.index()] = 0.0;
        }
        let acc = cycle(1000.0, 3600.0, meters, seed, &truth);
        let solution = solve(&acc, reduced, &Prior::none()).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_eq!(solution.observability.rank, 3, "{what}");
        check_z(&what, &solution, &truth);
    }
    let what = "full form at 1 kHz without the angle meter";
    let truth = drawn_truth(13);
    let acc = cycle(1000.0, 3600.0, 0b101, 13, &truth);
    let solution = solve(&acc, ParamSet::FULL, &prior()).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(solution.observability.rank < 6, "{what}: rank {}", solution.observability.rank);
    check_z(what, &solution, &truth);
}

/// A carried prior that the disturbances have left (the gyro drift moved by 20 of its prior σ's worth of
/// the posterior: a step) fails its test; the same prior around the truth passes.
#[test]
fn a_prior_the_data_contradict_fails_its_test() {
    let truth = drawn_truth(21);
    let acc = cycle(10.0, 3600.0, 0b111, 21, &truth);
    let posterior = solve(&acc, ParamSet::FULL, &prior()).unwrap();
    let around_truth = Prior {
        mean: truth,
        ..Prior::from_covariance(&[0, 1, 2, 3, 4, 5, 6, 7], &posterior.covariance, truth).unwrap()
    };
    let fresh = cycle(10.0, 3600.0, 0b111, 22, &truth);
    let passed = prior_consistency(&fresh, ParamSet::FULL, &around_truth).unwrap();
    assert!(!passed.contradicted(), "{passed:?}");
    let mut moved = truth;
    moved[1] += 20.0 * posterior.sigma()[1];
    let stepped = cycle(10.0, 3600.0, 0b111, 23, &moved);
    let failed = prior_consistency(&stepped, ParamSet::FULL, &around_truth).unwrap();
    assert!(failed.contradicted(), "{failed:?}");
    assert_eq!(failed.dof, 6);
}
