//! The `estimator offline` command, run as a real binary on real files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn estimator(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_estimator")).args(args).output().expect("run estimator")
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// A unique temp file per test (tests run in parallel).
fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("selforg-offline-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("input.csv");
    std::fs::write(&path, text).unwrap();
    path
}

fn json(output: &Output) -> serde_json::Value {
    assert!(output.status.success(), "stderr: {}", String::from_utf8_lossy(&output.stderr));
    serde_json::from_slice(&output.stdout).expect("one JSON object")
}

/// The example cycle (truth in its header) is estimated within 4σ for every parameter with the example prior.
#[test]
fn example_file_estimates_the_truth_within_four_sigma() {
    let input = examples().join("cycle_600s.csv");
    let prior = examples().join("prior.toml");
    let out = json(&estimator(&["offline", "--input", input.to_str().unwrap(), "--prior", prior.to_str().unwrap()]));
    let truth = [2e-4, 4.8e-8, 0.2, 5e-5, 50.0, 0.02, 1e-5, 10.0];
    assert_eq!(out["params"].as_array().unwrap().len(), 8);
    assert_eq!(out["rank"], 6);
    assert_eq!(out["unobservable"].as_array().unwrap().len(), 2);
    assert_eq!(out["n"], 1800);
    for i in 0..8 {
        let (e, s) = (out["estimate"][i].as_f64().unwrap(), out["sigma"][i].as_f64().unwrap());
        assert!((e - truth[i]).abs() < 4.0 * s, "{}: {e} ± {s} vs truth {}", out["params"][i], truth[i]);
    }
    let (chi2, dof) = (out["residual_chi2"].as_f64().unwrap(), out["dof"].as_f64().unwrap());
    assert!((chi2 - dof).abs() < 5.0 * (2.0 * dof).sqrt(), "χ² {chi2} vs dof {dof}");
    assert_eq!(out["covariance"].as_array().unwrap().len(), 8);
}

#[test]
fn full_set_without_prior_is_refused_with_the_combinations() {
    let input = examples().join("cycle_600s.csv");
    let out = estimator(&["offline", "--input", input.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(3));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("angle_meter_bias_rad") && err.contains("6 of 8"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn reduced_and_named_sets_are_accepted() {
    let input = examples().join("cycle_600s.csv");
    let out = json(&estimator(&["offline", "--input", input.to_str().unwrap(), "--params", "reduced"]));
    assert_eq!(out["rank"], 3);
    let out =
        json(&estimator(&["offline", "--input", input.to_str().unwrap(), "--params", "f2,f3,velocity_meter_bias_mps"]));
    assert_eq!(
        out["params"],
        serde_json::json!(["gyro_drift_radps", "initial_velocity_mps", "velocity_meter_bias_mps"])
    );
}

/// Each malformed line gets a one-line error naming file, line and column, exit code 2.
#[test]
fn malformed_lines_name_file_line_and_column() {
    let header = "t_s,kind,value,sigma\n";
    let cases = [
        ("0,velocity,0.1,0.05\n1,speed,0.1,0.05\n", 3, 3, "unknown measurement kind 'speed'"),
        ("0,velocity,abc,0.05\n", 2, 12, "value 'abc' is not a number"),
        ("0,velocity,NaN,0.05\n", 2, 12, "not finite"),
        ("0,velocity,0.1,inf\n", 2, 16, "not finite"),
        ("0,velocity,0.1,-0.05\n", 2, 16, "must be > 0"),
        ("0,velocity,0.1,0\n", 2, 16, "must be > 0"),
        ("5,velocity,0.1,0.05\n4,angle,0.0,1e-5\n", 3, 1, "earlier than the previous"),
        ("0,velocity,0.1\n", 2, 1, "expected 4 fields"),
    ];
    for (i, (body, line, column, message)) in cases.iter().enumerate() {
        let path = temp_file(&format!("bad{i}"), &format!("{header}{body}"));
        let out = estimator(&["offline", "--input", path.to_str().unwrap(), "--params", "reduced"]);
        assert_eq!(out.status.code(), Some(2), "case {i}");
        let err = String::from_utf8_lossy(&out.stderr);
        let prefix = format!("{}:{line}:{column}:", path.display());
        assert!(err.contains(&prefix) && err.contains(message), "case {i}: want '{prefix} … {message}', got {err}");
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    }
    let path = temp_file("header", "time,kind,value,sigma\n");
    let out = estimator(&["offline", "--input", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(":1:1: expected header"));
}

#[test]
fn skip_invalid_skips_and_counts() {
    let mut text = String::from("t_s,kind,value,sigma\n");
    for k in 0..50 {
        text.push_str(&format!("{k},velocity,0.01,0.05\n{k},position,1.0,30\n{k},angle,0.0,2.4e-5\n"));
    }
    text.push_str("50,velocity,NaN,0.05\n51,angle,0,0\n10,velocity,0.1,0.05\n52,wind,1,1\n");
    let path = temp_file("skip", &text);
    let out =
        json(&estimator(&["offline", "--input", path.to_str().unwrap(), "--params", "reduced", "--skip-invalid"]));
    assert_eq!(out["skipped"], 4);
    assert_eq!(out["n"], 150);
}

#[test]
fn bad_prior_files_are_refused_naming_the_key() {
    let input = examples().join("cycle_600s.csv");
    let dir = std::env::temp_dir().join(format!("selforg-offline-{}-prior", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (i, (text, message)) in [
        ("[prior]\ngyro = 1e-8\n", "unknown parameter 'gyro'"),
        ("[prior]\nf2 = -1e-8\n", "must be finite and > 0"),
        ("[priors]\nf2 = 1e-8\n", "unknown table or key 'priors'"),
        ("[prior]\nf2 = \"small\"\n", "expected a number"),
    ]
    .iter()
    .enumerate()
    {
        let path = dir.join(format!("p{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let out = estimator(&["offline", "--input", input.to_str().unwrap(), "--prior", path.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(path.to_str().unwrap()) && err.contains(message), "case {i}: {err}");
    }
}
