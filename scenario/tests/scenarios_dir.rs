//! Every scenario shipped in `scenarios/` parses and validates, and `default.toml` says what the brief says.

use model::Param;
use scenario::Scenario;
use std::path::PathBuf;

fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn every_shipped_scenario_parses() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scenario::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
            // Each states the test's constants rather than leaning on the defaults.
            let text: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
            let sprt = text.get("sprt").and_then(toml::Value::as_table);
            for key in ["alpha", "beta", "d_sigma"] {
                assert!(sprt.is_some_and(|t| t.contains_key(key)), "{}: [sprt] has no {key}", path.display());
            }
            assert!(s.sprt().alpha > 0.0);
            names.push(path.file_stem().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    for expected in ["accel_step", "default", "gyro_ramp", "gyro_step", "meter_bias_step", "no_fault", "short"] {
        assert!(names.iter().any(|n| n == expected), "scenarios/{expected}.toml missing (have {names:?})");
    }
}

#[test]
fn default_scenario_is_one_day_with_a_gyro_step_at_noon() {
    let s = Scenario::from_file(scenarios_dir().join("default.toml")).unwrap();
    assert_eq!(s.sample_count(), 86_400);
    assert_eq!(s.cycle_count(), 24);
    assert_eq!(s.run().speed, 0.0);
    assert_eq!(s.noise().sigmas(), [0.05, 2.4e-5, 30.0]);
    assert_eq!(s.truth(), [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.02, 1e-5, 10.0]);
    assert_eq!(s.prior_sigma(), [4.9e-4, 4.85e-8, 0.5, 1e-4, 100.0, 0.1, 5e-5, 50.0]);
    let fault = s.faults()[0];
    assert_eq!((fault.at_s, fault.param, fault.step), (43_200.0, Param::GyroDrift, 2.4e-8));
}

#[test]
fn no_fault_scenario_has_two_hundred_cycles() {
    let s = Scenario::from_file(scenarios_dir().join("no_fault.toml")).unwrap();
    assert!(s.faults().is_empty());
    assert!(s.cycle_count() >= 200);
}
