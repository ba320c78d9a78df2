//! The `[sprt]` table: defaults, parsing (through serde_json here; the scenario crate reads the same struct from
//! TOML) and validation errors that name the key.

use model::Param;
use supervisor::config::{ConfigError, SprtConfig};
use supervisor::sprt::{Form, Separation};

fn parse(json: &str) -> Result<SprtConfig, String> {
    serde_json::from_str::<SprtConfig>(json).map_err(|e| e.to_string())
}

fn invalid(json: &str) -> String {
    let config = parse(json).unwrap();
    config.validate().unwrap_err().to_string()
}

/// An empty table is the documented defaults: α = 1e-3, β = 1e-2, f3..f5, d = 3σ, k = 3, two-sided.
#[test]
fn empty_table_gives_the_documented_defaults() {
    let config = parse("{}").unwrap();
    assert_eq!(config, SprtConfig::default());
    assert_eq!((config.alpha, config.beta, config.d_sigma, config.return_k_sigma), (1e-3, 1e-2, 3.0, 3.0));
    assert_eq!(config.monitored, [Param::InitialVelocity, Param::InitialTilt, Param::InitialPosition]);
    assert!(!config.one_sided);
    config.validate().unwrap();
    assert_eq!(config.spec(Param::InitialTilt).form, Form::TwoSided);
}

/// Names and aliases both work; `d` in SI overrides `d_sigma` for the parameters it names.
#[test]
fn the_example_table_parses_with_aliases_and_si_d() {
    let config = parse(
        r#"{"alpha": 0.001, "beta": 0.01, "monitored": ["f3", "initial_tilt_rad"],
            "d": {"initial_velocity_mps": 0.01}, "d_sigma": 2.0, "one_sided": true}"#,
    )
    .unwrap();
    config.validate().unwrap();
    assert_eq!(config.monitored, [Param::InitialVelocity, Param::InitialTilt]);
    assert_eq!(config.separation(Param::InitialVelocity), Separation::Si(0.01));
    assert_eq!(config.separation(Param::InitialTilt), Separation::Sigma(2.0));
    assert_eq!(config.spec(Param::InitialVelocity).form, Form::OneSided);
    let aliased = parse(r#"{"monitored": ["f3"], "d": {"f3": 0.02}}"#).unwrap();
    aliased.validate().unwrap();
    assert_eq!(aliased.separation(Param::InitialVelocity), Separation::Si(0.02));
    // Written back with SI names.
    let text = serde_json::to_string(&config).unwrap();
    assert!(text.contains(r#""monitored":["initial_velocity_mps","initial_tilt_rad"]"#), "{text}");
}

/// Unknown keys and unknown parameter names are parse errors that name them.
#[test]
fn unknown_keys_and_names_are_rejected_by_name() {
    let err = parse(r#"{"alfa": 0.01}"#).unwrap_err();
    assert!(err.contains("alfa"), "{err}");
    let err = parse(r#"{"monitored": ["f3", "f9"]}"#).unwrap_err();
    assert!(err.contains("'f9'"), "{err}");
}

/// Each rule names its key and the offending value.
#[test]
fn validation_errors_name_the_key_and_value() {
    let cases = [
        (r#"{"alpha": 0.0}"#, "[sprt] alpha = 0: must satisfy 0 < alpha < 1"),
        (r#"{"alpha": 1.0}"#, "[sprt] alpha = 1"),
        (r#"{"beta": 1.5}"#, "[sprt] beta = 1.5: must satisfy 0 < beta < 1"),
        (r#"{"alpha": 0.6, "beta": 0.5}"#, "[sprt] alpha + beta = 1.1"),
        (r#"{"d_sigma": -1.0}"#, "[sprt] d_sigma = -1"),
        (r#"{"d_sigma": 0.0}"#, "[sprt] d_sigma = 0"),
        (r#"{"return_k_sigma": 0.0}"#, "[sprt] return_k_sigma = 0"),
        (r#"{"d": {"f3": 0.0}}"#, "[sprt] d.f3 = 0: must satisfy a finite value > 0"),
        (r#"{"d": {"f9": 1.0}}"#, "[sprt] d.f9: unknown parameter 'f9'"),
        (r#"{"d": {"f2": 1.0}}"#, "[sprt] d.f2: gyro_drift_radps is not in monitored"),
        (r#"{"d": {"f3": 1.0, "initial_velocity_mps": 2.0}}"#, "is given twice"),
        (r#"{"monitored": ["f3", "initial_velocity_mps"]}"#, "[sprt] monitored: initial_velocity_mps is given twice"),
        (r#"{"monitored": []}"#, "[sprt] monitored: must name at least one parameter"),
    ];
    for (json, expected) in cases {
        let message = invalid(json);
        assert!(message.contains(expected), "{json}: got '{message}', expected '{expected}'");
    }
    assert!(matches!(parse(r#"{"monitored": []}"#).unwrap().validate(), Err(ConfigError::NoneMonitored)));
}
