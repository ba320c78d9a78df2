//! The simulator against the closed form of `model.md`, at fault times, and across restarts.

use model::{MeasurementKind, Param, closed_form_state, measurement_row};
use scenario::Scenario;
use sensor_sim::noise::meter_noise;
use sensor_sim::{SimSample, Simulator};

/// A day at 1 Hz with every disturbance non-zero, a moving vehicle and no fault; `extra` appends tables.
fn day(extra: &str) -> Scenario {
    let text = format!(
        r#"
[run]
duration_s = 86400
rate_hz = 1
cycle_s = 3600
seed = 1966
[noise]
velocity_mps = 0.05
angle_rad = 2.4e-5
position_m = 30
[truth]
f1 = 2e-4
f2 = 4.8e-8
f3 = 0.2
f4 = 5e-5
f5 = 50
f6 = 0.02
f7 = 1e-5
f8 = 10
[prior]
f1 = 4.9e-4
f2 = 4.85e-8
f3 = 0.5
f4 = 1e-4
f5 = 100
f6 = 0.1
f7 = 5e-5
f8 = 50
[vehicle]
velocity_mps = 10
{extra}
"#
    );
    Scenario::from_str(&text, "day.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// INS − meter with this sample's (known, reproducible) noise removed: l_v, l_a, l_p exactly.
fn noise_free_measurement(scenario: &Scenario, sample: &SimSample) -> [f64; 3] {
    let noise = meter_noise(scenario.run().seed, sample.seq, sample.sigma);
    let m = sample.measurement();
    [0, 1, 2].map(|i| m[i] + noise[i])
}

/// The simulator-vs-closed-form cross-check: RK4 truth, INS and meter readings, minus the known noise, equal
/// A(t)·F (`model::measurement_row`) at every sample of a fault-free day, to 1e-9 of each measurement's
/// largest magnitude over the day (the measurements cross zero, so a per-sample relative error is undefined).
#[test]
fn measurements_match_the_closed_form_rows_without_faults() {
    let s = day("");
    let f = s.truth();
    let samples: Vec<SimSample> = Simulator::new(&s).collect();
    assert_eq!(samples.len(), 86_400);
    for kind in MeasurementKind::ALL {
        let i = kind.index();
        let predicted: Vec<f64> =
            samples.iter().map(|x| measurement_row(kind, x.t_s).iter().zip(&f).map(|(a, f)| a * f).sum()).collect();
        let scale = predicted.iter().fold(0.0f64, |m, p| m.max(p.abs()));
        let worst = samples
            .iter()
            .zip(&predicted)
            .map(|(x, p)| (noise_free_measurement(&s, x)[i] - p).abs())
            .fold(0.0f64, f64::max);
        eprintln!("{kind}: worst |simulated − A·F| = {worst:e}, largest |A·F| = {scale:e}, ratio {:e}", worst / scale);
        assert!(worst <= 1e-9 * scale, "{kind}: worst error {worst:e} vs scale {scale:e}");
    }
}

/// The noise that is left, INS − meter − A·F, has each meter's σ (86 400 samples: the sample σ is within
/// 1 % with ≈ 4 standard errors to spare).
#[test]
fn residual_noise_has_the_scenario_sigma() {
    let s = day("");
    let f = s.truth();
    let mut sum_sq = [0.0; 3];
    let mut n = 0.0;
    for x in Simulator::new(&s) {
        for kind in MeasurementKind::ALL {
            let p: f64 = measurement_row(kind, x.t_s).iter().zip(&f).map(|(a, f)| a * f).sum();
            let r = x.measurement()[kind.index()] - p;
            sum_sq[kind.index()] += r * r;
        }
        n += 1.0;
    }
    for (i, sigma) in s.noise().sigmas().iter().enumerate() {
        let sd = (sum_sq[i] / n).sqrt();
        assert!((sd / sigma - 1.0).abs() < 0.01, "meter {i}: {sd} vs {sigma}");
    }
}

/// The truth error state itself equals `model::closed_form_state` at every sample (same tolerance).
#[test]
fn truth_state_matches_the_closed_form_state() {
    let s = day("");
    let f = s.truth();
    let mut worst = [0.0f64; 3];
    let mut scale = [0.0f64; 3];
    for x in Simulator::new(&s) {
        let want = closed_form_state(x.t_s, f[0], f[1], &s.initial_state()).to_array();
        let got = x.truth_error.to_array();
        for i in 0..3 {
            worst[i] = worst[i].max((got[i] - want[i]).abs());
            scale[i] = scale[i].max(want[i].abs());
        }
    }
    for i in 0..3 {
        assert!(worst[i] <= 1e-9 * scale[i], "component {i}: {:e} vs {:e}", worst[i], scale[i]);
    }
}

/// A gyro step at at_s leaves every sample up to and including at_s unchanged (the state is continuous; only
/// its derivative jumps) and changes every sample after it; after it the truth is the closed form restarted at
/// at_s with the new drift.
#[test]
fn a_gyro_step_changes_the_trajectory_from_exactly_at_s() {
    let plain = day("");
    let faulty = day("[[fault]]\nat_s = 43200\nparam = \"f2\"\nstep = 2.4e-8\n");
    let a: Vec<SimSample> = Simulator::new(&plain).collect();
    let b: Vec<SimSample> = Simulator::new(&faulty).collect();
    for k in 0..=43_200 {
        assert_eq!(a[k].truth_error, b[k].truth_error, "sample {k} changed before the fault");
        assert_eq!(a[k].meter, b[k].meter, "sample {k}");
    }
    assert_eq!(a[43_200].true_params[1], 4.8e-8);
    assert_eq!(b[43_200].true_params[1], 4.8e-8 + 2.4e-8);
    for k in 43_201..86_400 {
        assert_ne!(a[k].truth_error.tilt_rad, b[k].truth_error.tilt_rad, "sample {k} unchanged after the fault");
    }
    let f = faulty.truth();
    let at_fault = closed_form_state(43_200.0, f[0], f[1], &faulty.initial_state());
    for k in [43_201, 50_000, 86_399] {
        let want = closed_form_state(k as f64 - 43_200.0, f[0], f[1] + 2.4e-8, &at_fault);
        let got = b[k].truth_error;
        assert!((got.position_m - want.position_m).abs() <= 1e-9 * want.position_m.abs(), "{k}: {got:?} vs {want:?}");
        assert!((got.tilt_rad - want.tilt_rad).abs() <= 1e-9 * 1e-4, "{k}: {got:?} vs {want:?}");
        assert!((got.velocity_mps - want.velocity_mps).abs() <= 1e-9, "{k}: {got:?} vs {want:?}");
    }
}

/// A step between two samples (at_s = 100.5 s at 1 Hz) is honoured exactly: the integrator splits the
/// interval there. Checked against the piecewise closed form.
#[test]
fn a_step_between_samples_splits_the_integration_step() {
    let s = day("[[fault]]\nat_s = 100.5\nparam = \"accel_bias_mps2\"\nstep = 1e-3\n");
    let f = s.truth();
    let at_fault = closed_form_state(100.5, f[0], f[1], &s.initial_state());
    let sample = Simulator::resume_at(&s, 2000).next_sample().unwrap();
    let want = closed_form_state(2000.0 - 100.5, f[0] + 1e-3, f[1], &at_fault);
    let got = sample.truth_error;
    assert!((got.velocity_mps - want.velocity_mps).abs() <= 1e-9 * want.velocity_mps.abs(), "{got:?} vs {want:?}");
    assert!((got.position_m - want.position_m).abs() <= 1e-9 * want.position_m.abs(), "{got:?} vs {want:?}");
    // The same fault moved to a sample time (100 s or 101 s) gives a different truth: the half second matters.
    for moved in ["100", "101"] {
        let other = day(&format!("[[fault]]\nat_s = {moved}\nparam = \"f1\"\nstep = 1e-3\n"));
        let x = Simulator::resume_at(&other, 2000).next_sample().unwrap().truth_error;
        assert!((x.position_m - got.position_m).abs() > 1e-3, "at_s = {moved}");
    }
}

/// A meter-bias step shows in the meter reading from sample at_s on, and never in the INS.
#[test]
fn a_meter_bias_step_changes_the_meter_not_the_ins() {
    let plain = day("");
    let faulty = day("[[fault]]\nat_s = 600\nparam = \"f6\"\nstep = 0.1\n");
    let a = Simulator::resume_at(&plain, 599).take(3).collect::<Vec<_>>();
    let b = Simulator::resume_at(&faulty, 599).take(3).collect::<Vec<_>>();
    assert_eq!(a[0].meter, b[0].meter);
    for k in 1..3 {
        assert!((b[k].meter[0] - a[k].meter[0] - 0.1).abs() < 1e-12, "sample {}", b[k].seq);
        assert_eq!(a[k].ins, b[k].ins);
    }
}

/// Sample rates below 1 Hz are sub-stepped (internal step ≤ 1 s) and still match the closed form.
#[test]
fn slow_sample_rates_are_sub_stepped() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/no_fault.toml")).unwrap();
    let s = Scenario::from_str(&text.replace("rate_hz = 1.0", "rate_hz = 0.01"), "slow.toml").unwrap();
    assert_eq!(s.sample_count(), 1200);
    let f = s.truth();
    let last = Simulator::resume_at(&s, 1199).next_sample().unwrap();
    assert_eq!(last.t_s, 119_900.0);
    let want = closed_form_state(last.t_s, f[0], f[1], &s.initial_state());
    let got = last.truth_error;
    assert!((got.position_m - want.position_m).abs() <= 1e-9 * want.position_m.abs(), "{got:?} vs {want:?}");
    assert!((got.tilt_rad - want.tilt_rad).abs() <= 1e-9 * want.tilt_rad.abs(), "{got:?} vs {want:?}");
}

fn bits(x: &SimSample) -> Vec<u64> {
    let e = x.truth_error.to_array();
    let t = [x.t_s];
    let floats =
        t.iter().chain(&x.ins).chain(&x.meter).chain(&x.sigma).chain(&e).chain(&x.true_params).chain(&x.vehicle);
    std::iter::once(x.seq).chain(floats.map(|v| v.to_bits())).collect()
}

/// A simulator resumed at k produces, from k on, exactly the bits an uninterrupted run produces — including
/// around a step fault and a ramp that ends (the scenario `short.toml` plus a ramp).
#[test]
fn resume_at_k_is_bit_identical_to_an_uninterrupted_run() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/short.toml")).unwrap();
    let text = format!("{text}\n[[fault]]\nat_s = 1000.25\nparam = \"f1\"\nramp_per_s = 1e-8\nuntil_s = 2500.75\n");
    let s = Scenario::from_str(&text, "short+ramp.toml").unwrap();
    let whole: Vec<Vec<u64>> = Simulator::new(&s).map(|x| bits(&x)).collect();
    assert_eq!(whole.len(), 7200);
    for k in [0u64, 1, 999, 1000, 1001, 2500, 2501, 3599, 3600, 3601, 7199] {
        let resumed: Vec<Vec<u64>> = Simulator::resume_at(&s, k).map(|x| bits(&x)).collect();
        assert_eq!(resumed.len() as u64, 7200 - k, "resume at {k}");
        assert!(resumed == whole[k as usize..], "resume at {k} differs");
    }
}

/// Every shipped scenario simulates to its end with finite values.
#[test]
fn every_shipped_scenario_simulates() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios");
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let s = Scenario::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
        if s.model().local_level().is_some() {
            // The simulator runs the Schuler channel; a local-level scenario's truth is tests/ins_errors.rs's.
            continue;
        }
        let mut count = 0;
        for x in Simulator::new(&s) {
            assert!(
                bits(&x).iter().skip(1).all(|b| f64::from_bits(*b).is_finite()),
                "{}: sample {}",
                path.display(),
                x.seq
            );
            count += 1;
        }
        assert_eq!(count, s.sample_count(), "{}", path.display());
        assert!(s.true_params_at(s.run().duration_s)[Param::InitialVelocity.index()] == s.truth()[2]);
    }
}
