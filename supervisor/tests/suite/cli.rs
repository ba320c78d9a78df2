//! `supervisor oc` as a user runs it: one JSON object on stdout, exit code 2 and a one-line message on bad input.

use std::process::Command;

fn supervisor(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_supervisor")).args(args).output().expect("run supervisor")
}

/// The command prints one JSON object with the empirical and Wald's OC and ASN, and echoes its inputs.
#[test]
fn oc_prints_one_json_object() {
    let args = [
        "oc", "--alpha", "0.05", "--beta", "0.1", "--d", "0.5", "--sigma", "1", "--level", "-1", "--runs", "2000",
        "--seed", "7",
    ];
    let out = supervisor(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in ["p_accept_h1", "asn", "wald_p_accept_h1", "wald_asn", "undecided", "alpha", "beta", "d", "sigma"] {
        assert!(json.get(key).is_some(), "no {key} in {json}");
    }
    assert_eq!(
        (json["runs"].as_u64(), json["seed"].as_u64(), json["level"].as_f64()),
        (Some(2000), Some(7), Some(-1.0))
    );
    assert_eq!(json["one_sided"], false);
    assert_eq!(json["undecided"], 0);
    // At −2d the two-sided test declares the (negative) bias in about 90 % of the runs (Wald: 1 − β).
    let p = json["p_accept_h1"].as_f64().unwrap();
    assert!((0.85..=0.99).contains(&p), "{json}");
    assert!(json["accepted_h1_negative"].as_u64().unwrap() > 0);
    // Same seed, same output.
    assert_eq!(String::from_utf8(supervisor(&args).stdout).unwrap(), text);
}

/// The one-sided form and d in units of σ from the command line; runs that hit the cap are counted undecided.
#[test]
fn oc_one_sided_with_d_sigma_and_a_cycle_cap() {
    let out = supervisor(&[
        "oc",
        "--alpha",
        "0.05",
        "--beta",
        "0.1",
        "--d-sigma",
        "0.1",
        "--sigma",
        "2",
        "--level",
        "0.2",
        "--runs",
        "200",
        "--seed",
        "1",
        "--one-sided",
        "--max-cycles",
        "3",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((json["one_sided"].as_bool(), json["d"].as_f64()), (Some(true), Some(0.2)));
    // Λ moves by about 0.4 (one s.d.) per cycle here, against thresholds −2.25 and +2.89: few runs decide in 3.
    let decided = json["accepted_h0"].as_u64().unwrap() + json["accepted_h1_positive"].as_u64().unwrap();
    assert_eq!(decided + json["undecided"].as_u64().unwrap(), 200);
    assert!(json["undecided"].as_u64().unwrap() > 150, "{json}");
}

/// Bad input: exit code 2 and one line naming the flag and the value.
#[test]
fn oc_rejects_bad_input_with_exit_code_2_naming_the_flag() {
    let base = ["oc", "--beta", "0.1", "--d", "0.5", "--sigma", "1", "--level", "0", "--runs", "10", "--seed", "1"];
    let out = supervisor(&[&base[..], &["--alpha", "1.5"]].concat());
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--alpha = 1.5"), "{err}");
    let out = supervisor(&[
        "oc", "--alpha", "0.05", "--beta", "0.1", "--d", "0.5", "--sigma", "-1", "--level", "0", "--runs", "10",
        "--seed", "1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--sigma = -1"));
}
