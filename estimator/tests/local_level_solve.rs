//! The local-level cycle solve (`estimator::model_solve`) against an independent GLS on the same problem:
//! one 3600 s cycle at 1 Hz of `scenarios/moored_ship_60n.toml` (at rest at 60° N), the truth integrated by
//! sensor-sim's RK4 of the error ODE, white meter noise. The reference builds A densely from the
//! random-access rows (one matrix exponential from the origin per sample, not the per-sample stepping the
//! estimator uses) and solves (AᵀΨ⁻¹A + P0⁻¹) x = AᵀΨ⁻¹L by Cholesky.

use estimator::model_solve::{LocalLevelCycle, ModelPrior, Reading};
use model::local_level::{Channel, DISTURBANCE_COUNT, Disturbance, DisturbanceSet, LocalLevel, rows_at};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use scenario::Scenario;

const CYCLE_S: u64 = 3600;

/// The moored ship's first cycle: (t, INS − meter readings per channel) with noise, and the scenario.
fn first_cycle() -> (Scenario, Vec<(f64, [f64; 7])>) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/moored_ship_60n.toml");
    let scenario = Scenario::from_file(&path).unwrap();
    let ll = scenario.model().local_level().unwrap().clone();
    let truth = ll.truth();
    let sigmas = ll.noise.sigmas();
    let mut integrator = sensor_sim::ins_errors::TruthIntegrator::new(&scenario);
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let samples = (0..CYCLE_S)
        .map(|k| {
            let t = k as f64;
            integrator.advance_to(t);
            let errors = integrator.ins_errors();
            let readings = std::array::from_fn(|c| {
                let noise: f64 = StandardNormal.sample(&mut rng);
                errors[c] - truth[Channel::ALL[c].meter_bias().index()] + sigmas[c] * noise
            });
            (t, readings)
        })
        .collect();
    (scenario, samples)
}

#[test]
fn the_local_level_solve_equals_an_independent_gls_and_names_rank_14() {
    let (scenario, samples) = first_cycle();
    let ll = scenario.model().local_level().unwrap().clone();
    let (sigmas, truth) = (ll.noise.sigmas(), ll.truth());
    let model = LocalLevel::new(ll.trajectory());
    let prior = ModelPrior::from_sigmas(&ll.prior_sigma().map(Some)).unwrap();

    let mut cycle = LocalLevelCycle::new(&model, 0.0, 1.0, DisturbanceSet::FULL);
    for (t, values) in &samples {
        let readings = std::array::from_fn(|c| Some(Reading { value: values[c], sigma: sigmas[c] }));
        cycle.add_sample(*t, &readings).unwrap();
    }
    let solution = cycle.solve(DisturbanceSet::FULL, &prior).unwrap();

    // The reference: dense A, normal equations with the prior information, Cholesky.
    let mut a = DMatrix::zeros(samples.len() * 7, DISTURBANCE_COUNT);
    let mut l = DVector::zeros(samples.len() * 7);
    for (k, (t, values)) in samples.iter().enumerate() {
        let rows = rows_at(&model.trajectory, 0.0, *t);
        for c in 0..7 {
            for j in 0..DISTURBANCE_COUNT {
                a[(7 * k + c, j)] = rows[c][j] / sigmas[c];
            }
            l[7 * k + c] = values[c] / sigmas[c];
        }
    }
    let prior_information =
        DMatrix::from_fn(
            DISTURBANCE_COUNT,
            DISTURBANCE_COUNT,
            |i, j| {
                if i == j { 1.0 / prior.covariance[i][i] } else { 0.0 }
            },
        );
    let normal = a.transpose() * &a + prior_information;
    let covariance = normal.clone().cholesky().expect("positive definite with the prior").inverse();
    let reference = &covariance * (a.transpose() * &l);

    let sigma = solution.sigma();
    let mut worst = (0.0f64, 0.0f64);
    for d in Disturbance::ALL {
        let i = d.index();
        let reference_sigma = covariance[(i, i)].sqrt();
        let estimate_off = (solution.estimate[i] - reference[i]).abs() / reference_sigma;
        let sigma_off = (sigma[i] / reference_sigma - 1.0).abs();
        worst = (worst.0.max(estimate_off), worst.1.max(sigma_off));
        assert!(
            estimate_off < 1e-6,
            "{d}: estimate {:e}, GLS {:e} (σ {reference_sigma:e})",
            solution.estimate[i],
            reference[i]
        );
        assert!(sigma_off < 1e-6, "{d}: σ {:e}, GLS {reference_sigma:e}", sigma[i]);
        let z = (solution.estimate[i] - truth[i]) / sigma[i];
        assert!(z.abs() < 4.5, "{d}: estimate {:e} ± {:e}, truth {:e}", solution.estimate[i], sigma[i], truth[i]);
    }
    eprintln!("against the GLS: estimates within {:.1e} σ, σ within {:.1e} relative", worst.0, worst.1);

    // Rank 14 of 19 and model.md's five combinations, pivoted on the initial errors.
    let o = &solution.observability;
    assert_eq!(o.rank, 14, "{:?}", o.scaled_eigenvalues);
    let described: Vec<String> = o.unobservable.iter().map(|c| c.describe()).collect();
    eprintln!("unobservable: {described:#?}");
    let pivots: Vec<Disturbance> = o
        .unobservable
        .iter()
        .map(|c| c.weights.iter().find(|(_, w)| *w == 1.0).map(|(d, _)| *d).expect("a pivot of weight 1"))
        .collect();
    use Disturbance::*;
    assert_eq!(pivots, [InitialPositionN, InitialPositionE, InitialTiltN, InitialTiltE, InitialAzimuth]);
    let weight =
        |k: usize, d: Disturbance| o.unobservable[k].weights.iter().find(|(x, _)| *x == d).map_or(0.0, |w| w.1);
    let g = model::local_level::earth::gravity_mps2(60f64.to_radians());
    assert!((weight(0, PositionMeterBiasN) - 1.0).abs() < 1e-6, "{}", described[0]);
    assert!((weight(1, PositionMeterBiasE) - 1.0).abs() < 1e-6, "{}", described[1]);
    assert!((weight(2, AccelBiasY) / g - 1.0).abs() < 1e-4 && (weight(2, AttitudeMeterBiasRoll) + 1.0).abs() < 1e-6);
    assert!((weight(3, AccelBiasX) / -g - 1.0).abs() < 1e-4 && (weight(3, AttitudeMeterBiasPitch) + 1.0).abs() < 1e-6);
    assert!((weight(4, AttitudeMeterBiasHeading) + 1.0).abs() < 1e-6, "{}", described[4]);
}

/// The reduced form (the seven initial errors, the constants compensated) has full rank without a prior.
#[test]
fn the_reduced_local_level_form_has_full_rank_without_a_prior() {
    let (scenario, samples) = first_cycle();
    let ll = scenario.model().local_level().unwrap().clone();
    let sigmas = ll.noise.sigmas();
    let model = LocalLevel::new(ll.trajectory());
    let mut cycle = LocalLevelCycle::new(&model, 0.0, 1.0, DisturbanceSet::REDUCED);
    for (t, values) in &samples {
        let readings = std::array::from_fn(|c| Some(Reading { value: values[c], sigma: sigmas[c] }));
        cycle.add_sample(*t, &readings).unwrap();
    }
    let solution = cycle.solve(DisturbanceSet::REDUCED, &ModelPrior::none()).unwrap();
    assert_eq!((solution.observability.rank, solution.prior_used), (7, false));
    let full = cycle.solve(DisturbanceSet::FULL, &ModelPrior::none());
    assert!(full.is_err(), "the full set was not accumulated");
}

/// `estimator offline --scenario FILE` on the same cycle written as CSV (a user's own INS − meter
/// differences): the in-process solve's estimates and σ (the rows there by random access from the origin),
/// rank 14 with five combinations, and a bad line refused naming file, line and column.
#[test]
fn the_offline_command_solves_a_local_level_csv() {
    let (scenario, samples) = first_cycle();
    let ll = scenario.model().local_level().unwrap().clone();
    let sigmas = ll.noise.sigmas();
    let dir = std::env::temp_dir().join(format!("selforg-offline-ll-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("t_s,kind,value,sigma\n");
    for (t, values) in &samples {
        for c in Channel::ALL {
            csv += &format!("{t:?},{},{:?},{:?}\n", c.name(), values[c.index()], sigmas[c.index()]);
        }
    }
    let input = dir.join("cycle.csv");
    std::fs::write(&input, &csv).unwrap();
    let scenario_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/moored_ship_60n.toml");
    let run = |input: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_estimator"))
            .args(["offline", "--input"])
            .arg(input)
            .arg("--scenario")
            .arg(&scenario_path)
            .output()
            .unwrap()
    };
    let out = run(&input);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((report["rank"].as_u64(), report["n"].as_u64()), (Some(14), Some(3600 * 7)));
    assert_eq!(report["unobservable"].as_array().unwrap().len(), 5);
    assert_eq!(report["n_by_kind"]["heading_rad"].as_u64(), Some(3600));
    let model = LocalLevel::new(ll.trajectory());
    let mut cycle = LocalLevelCycle::new(&model, 0.0, 1.0, DisturbanceSet::FULL);
    for (t, values) in &samples {
        let readings = std::array::from_fn(|c| Some(Reading { value: values[c], sigma: sigmas[c] }));
        cycle.add_sample(*t, &readings).unwrap();
    }
    let prior = ModelPrior::from_sigmas(&ll.prior_sigma().map(Some)).unwrap();
    let solution = cycle.solve(DisturbanceSet::FULL, &prior).unwrap();
    for d in Disturbance::ALL {
        let (i, name) = (d.index(), d.name());
        assert_eq!(report["params"][i], name);
        let (e, s) = (report["estimate"][i].as_f64().unwrap(), report["sigma"][i].as_f64().unwrap());
        assert!(
            (e - solution.estimate[i]).abs() < 1e-6 * s,
            "{name}: offline {e:e}, in process {:e}",
            solution.estimate[i]
        );
        assert!((s / solution.sigma()[i] - 1.0).abs() < 1e-6, "{name}: σ {s:e}");
    }

    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "t_s,kind,value,sigma\n0,position_n_m,1.0,20\n1,altitude_m,1.0,20\n").unwrap();
    let out = run(&bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.csv:3:3: kind 'altitude_m' is not a channel"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Re-forming around the meters left: without the attitude meter (no roll, pitch or heading reading) the
/// cycle still solves with the prior, and the report names what became unobservable — the attitude meter's
/// three biases (no data at all) and, of the model's five combinations, the azimuth's and the tilts' in their
/// forms without that meter (ε_y = Ω cos L·φ_D, the gyrocompass ambiguity; ∇ = ±g·φ).
#[test]
fn without_the_attitude_meter_the_report_names_what_became_unobservable() {
    let (scenario, samples) = first_cycle();
    let ll = scenario.model().local_level().unwrap().clone();
    let sigmas = ll.noise.sigmas();
    let model = LocalLevel::new(ll.trajectory());
    let mut cycle = LocalLevelCycle::new(&model, 0.0, 1.0, DisturbanceSet::FULL);
    for (t, values) in &samples {
        let readings = std::array::from_fn(|c| {
            (Channel::ALL[c].meter() != model::local_level::Meter::Attitude)
                .then_some(Reading { value: values[c], sigma: sigmas[c] })
        });
        cycle.add_sample(*t, &readings).unwrap();
    }
    let prior = ModelPrior::from_sigmas(&ll.prior_sigma().map(Some)).unwrap();
    let solution = cycle.solve(DisturbanceSet::FULL, &prior).unwrap();
    let o = &solution.observability;
    let described: Vec<String> = o.unobservable.iter().map(|c| c.describe()).collect();
    eprintln!("rank {}: {described:#?}", o.rank);
    use Disturbance::*;
    let alone = |d: Disturbance| o.unobservable.iter().any(|c| c.weights == [(d, 1.0)]);
    assert!(alone(AttitudeMeterBiasRoll) && alone(AttitudeMeterBiasPitch) && alone(AttitudeMeterBiasHeading));
    let with = |pivot: Disturbance, other: Disturbance| {
        o.unobservable.iter().any(|c| c.weights.contains(&(pivot, 1.0)) && c.weights.iter().any(|(d, _)| *d == other))
    };
    assert!(with(InitialAzimuth, GyroDriftY), "{described:?}");
    assert!(with(InitialTiltN, AccelBiasY) && with(InitialTiltE, AccelBiasX), "{described:?}");
    assert_eq!(o.rank, 11, "{described:?}");
    let sigma = solution.sigma();
    let ratio = sigma[AttitudeMeterBiasHeading.index()] / ll.prior_sigma()[AttitudeMeterBiasHeading.index()];
    assert!((ratio - 1.0).abs() < 1e-9, "a bias without data keeps its prior σ: {ratio}");
}
