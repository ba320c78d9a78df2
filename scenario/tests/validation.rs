//! One test per validation rule: each bad value must be rejected with one line that names the file, the line
//! and column, the table, the key and the value.

use model::Mode;
use model::Param;
use scenario::{RunMode, Scenario, ScenarioError, SprtSettings};

const ORIGIN: &str = "scenarios/x.toml";

/// A valid scenario; tests replace one line (`with`) or append tables (`plus`).
const BASE: &str = r#"[run]
duration_s = 7200
rate_hz = 1.0
cycle_s = 600
seed = 3

[noise]
velocity_mps = 0.05
angle_rad = 2.4e-5
position_m = 30.0

[truth]
f1 = 2e-4
gyro_drift_radps = 4.8e-8

[prior]
f1 = 4.9e-4
f2 = 4.85e-8
f3 = 0.5
f4 = 1e-4
f5 = 100.0
f6 = 0.1
f7 = 5e-5
f8 = 50.0
"#;

const FAULT: &str = "\n[[fault]]\nat_s = 3600\nparam = \"f2\"\nstep = 2.4e-8\n";

fn with(old: &str, new: &str) -> String {
    assert!(BASE.contains(old), "BASE has no {old:?}");
    BASE.replacen(old, new, 1)
}

fn plus(extra: &str) -> String {
    format!("{BASE}{extra}")
}

/// The error for `text`, checking that it is one line starting with the file name.
fn error(text: &str) -> (ScenarioError, String) {
    let err = Scenario::from_str(text, ORIGIN).expect_err("scenario should be rejected");
    let line = err.to_string();
    assert!(!line.contains('\n'), "not one line: {line}");
    assert!(line.starts_with(ORIGIN), "does not name the file: {line}");
    (err, line)
}

/// Asserts the error line names `place` (e.g. "x.toml:3:14"), the table, the key and the value as written.
fn assert_names(text: &str, line_col: &str, table: &str, key: &str, value: &str) -> String {
    let (_, line) = error(text);
    for part in [&format!("{ORIGIN}:{line_col}:"), table, key, value] {
        assert!(line.contains(part), "{line:?} does not contain {part:?}");
    }
    line
}

#[test]
fn base_and_fault_parse() {
    let s = Scenario::from_str(&plus(FAULT), ORIGIN).unwrap();
    assert_eq!(s.run().mode, RunMode::Auto);
    assert_eq!(s.run().speed, 0.0);
    assert_eq!(s.truth()[Param::AccelBias.index()], 2e-4);
    assert_eq!(s.truth()[Param::InitialVelocity.index()], 0.0);
    assert_eq!(s.prior_sigma()[7], 50.0);
    assert_eq!(s.sample_count(), 7200);
    assert_eq!(s.cycle_count(), 12);
    assert_eq!(s.faults().len(), 1);
    assert_eq!(s.true_params_at(3599.0)[1], 4.8e-8);
    assert_eq!(s.true_params_at(3600.0)[1], 4.8e-8 + 2.4e-8);
    assert_eq!(*s.sprt(), SprtSettings::default());
    assert_eq!(s.vehicle().velocity_mps, 0.0);
}

#[test]
fn unknown_key_names_place_table_key_and_expected_keys() {
    let (err, line) = error(&with("duration_s = 7200", "durration_s = 7200\nduration_s = 7200"));
    assert!(matches!(err, ScenarioError::UnknownKey { .. }), "{err:?}");
    assert_eq!(
        line,
        "scenarios/x.toml:2:1: unknown key 'durration_s' in [run] (expected duration_s, rate_hz, speed, cycle_s, seed, mode)"
    );
}

#[test]
fn unknown_keys_in_other_tables_and_at_top_level() {
    let line = assert_names(&with("angle_rad", "angel_rad"), "9:1", "[noise]", "'angel_rad'", "velocity_mps");
    assert!(line.contains("unknown key"), "{line}");
    let line = assert_names(&plus("\n[vehicel]\nvelocity_mps = 1\n"), "26:2", "the file", "'vehicel'", "vehicle");
    assert!(line.contains("unknown key"), "{line}");
    let text = plus(&format!("{FAULT}{}", FAULT.replace("step", "stepp")));
    assert_names(&text, "34:1", "[[fault]] #2", "'stepp'", "ramp_per_s");
    assert_names(&plus("\n[vehicle]\nspeed_mps = 3\n"), "27:1", "[vehicle]", "'speed_mps'", "velocity_mps");
}

#[test]
fn unknown_parameter_names_are_unknown_keys() {
    let line = assert_names(&with("f1 = 2e-4", "f9 = 2e-4"), "13:1", "[truth]", "'f9'", "gyro_drift_radps");
    assert!(line.contains("unknown key"), "{line}");
    assert_names(&with("f8 = 50.0", "position_bias = 50.0"), "24:1", "[prior]", "'position_bias'", "f1..f8");
}

#[test]
fn a_parameter_given_twice_is_rejected() {
    let line = assert_names(
        &with("f1 = 2e-4", "f1 = 2e-4\naccel_bias_mps2 = 3e-4"),
        "14:19",
        "[truth]",
        "accel_bias_mps2",
        "3e-4",
    );
    assert!(line.contains("already given as 'f1'"), "{line}");
}

#[test]
fn missing_keys_and_tables_are_named() {
    let (err, line) = error(&with("seed = 3\n", ""));
    assert!(matches!(err, ScenarioError::MissingKey { .. }), "{err:?}");
    assert_eq!(line, "scenarios/x.toml:1:1: missing key 'seed' in [run]");
    let (_, line) = error(&with("position_m = 30.0\n", ""));
    assert!(line.contains("missing key 'position_m' in [noise]"), "{line}");
    let (_, line) = error(&with("f5 = 100.0\n", ""));
    assert!(line.contains("missing key 'initial_position_m (or f5)' in [prior]"), "{line}");
    let (_, line) = error(&BASE.replace("[noise]\nvelocity_mps = 0.05\nangle_rad = 2.4e-5\nposition_m = 30.0\n", ""));
    assert!(line.contains("missing key 'noise'"), "{line}");
    let (_, line) = error(&plus("\n[[fault]]\nparam = \"f2\"\n"));
    assert!(line.contains("missing key 'at_s' in [[fault]] #1"), "{line}");
}

#[test]
fn wrong_types_and_bad_toml_name_the_place() {
    let (err, line) = error(&with("rate_hz = 1.0", "rate_hz = \"fast\""));
    assert!(matches!(err, ScenarioError::Syntax { .. }), "{err:?}");
    assert!(line.starts_with("scenarios/x.toml:3:11: [run] rate_hz: invalid type"), "{line}");
    let (_, line) = error(&with("seed = 3", "seed = -3"));
    assert!(line.starts_with("scenarios/x.toml:5:8: [run] seed:"), "{line}");
    let (_, line) = error(&with("[noise]", "[noise"));
    assert!(line.starts_with("scenarios/x.toml:7:"), "{line}");
}

#[test]
fn duration_must_be_positive() {
    assert_names(&with("duration_s = 7200", "duration_s = 0"), "2:14", "[run]", "duration_s", "= 0: must be > 0");
    assert_names(&with("duration_s = 7200", "duration_s = -5"), "2:14", "[run]", "duration_s", "-5");
    assert_names(&with("duration_s = 7200", "duration_s = inf"), "2:14", "[run]", "duration_s", "inf");
}

#[test]
fn rate_must_be_positive_and_finite() {
    assert_names(&with("rate_hz = 1.0", "rate_hz = 0.0"), "3:11", "[run]", "rate_hz", "0.0");
    assert_names(&with("rate_hz = 1.0", "rate_hz = nan"), "3:11", "[run]", "rate_hz", "nan");
    let line = assert_names(&with("rate_hz = 1.0", "rate_hz = 1e-5"), "3:11", "[run]", "rate_hz", "1e-5");
    assert!(line.contains("holds no sample"), "{line}");
}

#[test]
fn speed_must_not_be_negative() {
    let text = with("seed = 3", "seed = 3\nspeed = -1");
    assert_names(&text, "6:9", "[run]", "speed", "-1");
    assert!(Scenario::from_str(&with("seed = 3", "seed = 3\nspeed = 60"), ORIGIN).unwrap().run().speed == 60.0);
}

#[test]
fn cycle_must_be_positive_and_within_the_run() {
    assert_names(&with("cycle_s = 600", "cycle_s = 0"), "4:11", "[run]", "cycle_s", "0");
    let line = assert_names(&with("cycle_s = 600", "cycle_s = 9000"), "4:11", "[run]", "cycle_s", "9000");
    assert!(line.contains("≤ duration_s = 7200"), "{line}");
    let line = assert_names(&with("cycle_s = 600", "cycle_s = 0.5"), "4:11", "[run]", "cycle_s", "0.5");
    assert!(line.contains("holds no sample"), "{line}");
}

#[test]
fn mode_must_be_auto_full_or_reduced() {
    for (name, mode) in
        [("auto", RunMode::Auto), ("full", RunMode::Fixed(Mode::Full)), ("reduced", RunMode::Fixed(Mode::Reduced))]
    {
        let s = Scenario::from_str(&with("seed = 3", &format!("seed = 3\nmode = \"{name}\"")), ORIGIN).unwrap();
        assert_eq!(s.run().mode, mode);
    }
    assert_names(&with("seed = 3", "seed = 3\nmode = \"fast\""), "6:8", "[run]", "mode", "\"fast\"");
}

#[test]
fn noise_sigmas_must_be_positive_and_finite() {
    assert_names(&with("velocity_mps = 0.05", "velocity_mps = 0"), "8:16", "[noise]", "velocity_mps", "0");
    assert_names(&with("angle_rad = 2.4e-5", "angle_rad = -2.4e-5"), "9:13", "[noise]", "angle_rad", "-2.4e-5");
    assert_names(&with("position_m = 30.0", "position_m = inf"), "10:14", "[noise]", "position_m", "inf");
}

#[test]
fn truth_values_must_be_finite() {
    assert_names(&with("f1 = 2e-4", "f1 = nan"), "13:6", "[truth]", "f1", "nan");
}

#[test]
fn prior_sigmas_must_be_positive() {
    assert_names(&with("f3 = 0.5", "f3 = 0"), "19:6", "[prior]", "f3", "0");
    assert_names(&with("f4 = 1e-4", "f4 = -1e-4"), "20:6", "[prior]", "f4", "-1e-4");
}

#[test]
fn fault_time_must_be_within_the_run() {
    let t = plus(&FAULT.replace("at_s = 3600", "at_s = 7201"));
    let line = assert_names(&t, "27:8", "[[fault]] #1", "at_s", "7201");
    assert!(line.contains("[0, duration_s = 7200]"), "{line}");
    assert_names(&plus(&FAULT.replace("at_s = 3600", "at_s = -1")), "27:8", "[[fault]] #1", "at_s", "-1");
    assert!(Scenario::from_str(&plus(&FAULT.replace("at_s = 3600", "at_s = 7200")), ORIGIN).is_ok());
}

#[test]
fn fault_until_must_follow_at() {
    let t = plus(&format!("{FAULT}until_s = 3600\n"));
    let line = assert_names(&t, "30:11", "[[fault]] #1", "until_s", "3600");
    assert!(line.contains("> at_s = 3600"), "{line}");
}

#[test]
fn fault_param_must_be_a_constant() {
    assert_names(&plus(&FAULT.replace("\"f2\"", "\"gyro\"")), "28:9", "[[fault]] #1", "param", "\"gyro\"");
    for initial in ["f3", "f4", "initial_position_m"] {
        let line = assert_names(&plus(&FAULT.replace("f2", initial)), "28:9", "[[fault]] #1", "param", initial);
        assert!(line.contains("initial error"), "{line}");
    }
    for constant in ["f1", "f2", "f6", "f7", "position_meter_bias_m"] {
        assert!(Scenario::from_str(&plus(&FAULT.replace("f2", constant)), ORIGIN).is_ok(), "{constant}");
    }
}

#[test]
fn fault_step_and_ramp_must_be_finite() {
    assert_names(&plus(&FAULT.replace("2.4e-8", "inf")), "29:8", "[[fault]] #1", "step", "inf");
    assert_names(&plus(&format!("{FAULT}ramp_per_s = nan\n")), "30:14", "[[fault]] #1", "ramp_per_s", "nan");
}

#[test]
fn vehicle_velocity_must_be_finite() {
    assert_names(&plus("\n[vehicle]\nvelocity_mps = inf\n"), "27:16", "[vehicle]", "velocity_mps", "inf");
    let s = Scenario::from_str(&plus("\n[vehicle]\nvelocity_mps = 12.5\n"), ORIGIN).unwrap();
    assert_eq!(s.vehicle().velocity_mps, 12.5);
}

#[test]
fn ramps_and_steps_add_up_and_stop_at_until() {
    let text = plus(&format!(
        "{FAULT}\n[[fault]]\nat_s = 1000\nparam = \"f2\"\nramp_per_s = 1e-11\nuntil_s = 2000\n\n[[fault]]\nat_s = 0\nparam = \"f7\"\nstep = 1e-6\n"
    ));
    let s = Scenario::from_str(&text, ORIGIN).unwrap();
    let f2 = |t: f64| s.true_params_at(t)[Param::GyroDrift.index()];
    assert_eq!(f2(999.0), 4.8e-8);
    assert!((f2(1500.0) - (4.8e-8 + 500.0 * 1e-11)).abs() < 1e-20);
    assert!((f2(5000.0) - (4.8e-8 + 1000.0 * 1e-11 + 2.4e-8)).abs() < 1e-20);
    assert_eq!(s.true_params_at(0.0)[Param::AngleMeterBias.index()], 1e-6);
    assert_eq!(s.true_param_rates_at(1500.0)[1], 1e-11);
    assert_eq!(s.true_param_rates_at(2000.0)[1], 0.0);
    assert_eq!(s.breakpoints_s(), [0.0, 1000.0, 2000.0, 3600.0]);
}

/// An empty `[sprt]` is the documented defaults: α = 1e-3, β = 1e-2, f3..f5, d = 3σ, k = 3, two-sided.
#[test]
fn empty_sprt_table_gives_the_documented_defaults() {
    let s = Scenario::from_str(&plus("\n[sprt]\n"), ORIGIN).unwrap();
    let sprt = s.sprt();
    assert_eq!(*sprt, SprtSettings::default());
    assert_eq!((sprt.alpha, sprt.beta, sprt.d_sigma, sprt.return_k_sigma), (1e-3, 1e-2, 3.0, 3.0));
    assert_eq!(sprt.monitored, [Param::InitialVelocity, Param::InitialTilt, Param::InitialPosition]);
    assert!(!sprt.one_sided && sprt.d_si.is_empty());
}

/// Names and aliases both work; `d` in SI is kept for the parameters it names; integers are numbers.
#[test]
fn sprt_table_parses_with_aliases_and_si_d() {
    let table = "\n[sprt]\nalpha = 0.001\nbeta = 0.01\nmonitored = [\"f3\", \"initial_tilt_rad\"]\n\
                 d = { initial_velocity_mps = 0.01 }\nd_sigma = 2\nreturn_k_sigma = 4\none_sided = true\n";
    let s = Scenario::from_str(&plus(table), ORIGIN).unwrap();
    let sprt = s.sprt();
    assert_eq!(sprt.monitored, [Param::InitialVelocity, Param::InitialTilt]);
    assert_eq!(sprt.d_si_of(Param::InitialVelocity), Some(0.01));
    assert_eq!(sprt.d_si_of(Param::InitialTilt), None);
    assert_eq!((sprt.d_sigma, sprt.return_k_sigma, sprt.one_sided), (2.0, 4.0, true));
    let aliased = Scenario::from_str(&plus("\n[sprt]\nmonitored = [\"f3\"]\nd = { f3 = 0.02 }\n"), ORIGIN).unwrap();
    assert_eq!(aliased.sprt().d_si_of(Param::InitialVelocity), Some(0.02));
}

/// Each `[sprt]` rule names the place, the key and the value as written; unknown keys and bad types too.
#[test]
fn sprt_errors_name_the_place_key_and_value() {
    let at = |line: usize, col: usize| format!("{}:{col}", BASE.lines().count() + 3 + line);
    let cases = [
        ("alfa = 0.01", at(0, 1), "unknown key 'alfa' in [sprt] (expected alpha, beta"),
        ("alpha = \"x\"", at(0, 9), "[sprt] alpha: invalid type"),
        ("alpha = 0.0", at(0, 9), "[sprt] alpha = 0.0: must satisfy 0 < alpha < 1"),
        ("alpha = 1", at(0, 9), "[sprt] alpha = 1: must satisfy 0 < alpha < 1"),
        ("beta = 1.5", at(0, 8), "[sprt] beta = 1.5: must satisfy 0 < beta < 1"),
        ("alpha = 0.6\nbeta = 0.5", at(1, 8), "[sprt] beta = 0.5: must satisfy alpha + beta < 1 (alpha + beta = 1.1)"),
        ("d_sigma = -1.0", at(0, 11), "[sprt] d_sigma = -1.0: must satisfy a finite value > 0"),
        ("d_sigma = 0", at(0, 11), "[sprt] d_sigma = 0"),
        ("return_k_sigma = 0.0", at(0, 18), "[sprt] return_k_sigma = 0.0"),
        ("d = { f3 = 0.0 }", at(0, 12), "[sprt] d.f3 = 0.0: must satisfy a finite value > 0"),
        ("d = { f9 = 1.0 }", at(0, 12), "[sprt] d.f9 = 1.0: unknown parameter 'f9'"),
        ("d = { f2 = 1.0 }", at(0, 12), "[sprt] d.f2 = 1.0: gyro_drift_radps is not in monitored"),
        ("d = { f3 = 1.0, initial_velocity_mps = 2.0 }", at(0, 40), "initial_velocity_mps is given twice"),
        ("monitored = [\"f3\", \"f9\"]", at(0, 20), "[sprt] monitored = \"f9\": unknown parameter 'f9'"),
        (
            "monitored = [\"f3\", \"initial_velocity_mps\"]",
            at(0, 20),
            "[sprt] monitored = \"initial_velocity_mps\": initial_velocity_mps is given twice",
        ),
        ("monitored = []", at(0, 13), "[sprt] monitored = []: must name at least one parameter"),
        ("monitored = [\"f2\"]", at(0, 14), "gyro_drift_radps is not estimated by the reduced form"),
    ];
    for (table, place, expected) in cases {
        let (_, line) = error(&plus(&format!("\n[sprt]\n{table}\n")));
        assert!(line.starts_with(&format!("{ORIGIN}:{place}: ")), "{table}: '{line}' is not at {place}");
        assert!(line.contains(expected), "{table}: got '{line}', expected '{expected}'");
    }
}

#[test]
fn files_that_cannot_be_read_name_their_path() {
    let err = Scenario::from_file("/nonexistent/dir/x.toml").unwrap_err();
    assert!(matches!(err, ScenarioError::Read { .. }));
    assert!(err.to_string().starts_with("/nonexistent/dir/x.toml: cannot read scenario"), "{err}");
}
