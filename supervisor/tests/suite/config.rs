//! The scenario's `[sprt]` settings (parsed and validated by crate `scenario`, whose tests cover the table's
//! rules) as the constants of each parameter's test.

use model::Param;
use scenario::{Scenario, SprtSettings};
use supervisor::sprt::{Form, Separation, SprtSpec};

/// The defaults: α = 1e-3, β = 1e-2, d = 3σ, two-sided, for every monitored parameter.
#[test]
fn default_settings_give_the_documented_test() {
    let spec = SprtSpec::for_param(&SprtSettings::default(), Param::InitialTilt);
    assert_eq!(spec, SprtSpec { alpha: 1e-3, beta: 1e-2, separation: Separation::Sigma(3.0), form: Form::TwoSided });
    spec.validate().unwrap();
}

/// `d` in SI overrides `d_sigma` for the parameters it names (by name or alias); `one_sided` picks the form.
#[test]
fn si_d_applies_to_the_parameters_it_names() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/short.toml")).unwrap();
    let (head, _) = text.split_once("[sprt]").expect("short.toml has [sprt]");
    let table =
        "[sprt]\nmonitored = [\"f3\", \"initial_tilt_rad\"]\nd = { f3 = 0.01 }\nd_sigma = 2.0\none_sided = true\n";
    let scenario = Scenario::from_str(&format!("{head}{table}"), "s.toml").unwrap();
    let settings = scenario.sprt();
    assert_eq!(SprtSpec::for_param(settings, Param::InitialVelocity).separation, Separation::Si(0.01));
    assert_eq!(SprtSpec::for_param(settings, Param::InitialTilt).separation, Separation::Sigma(2.0));
    assert_eq!(SprtSpec::for_param(settings, Param::InitialTilt).form, Form::OneSided);
    // Written back (the supervisor's checkpoint) with SI names.
    let json = serde_json::to_string(settings).unwrap();
    assert!(json.contains(r#""monitored":["initial_velocity_mps","initial_tilt_rad"]"#), "{json}");
    assert_eq!(serde_json::from_str::<SprtSettings>(&json).unwrap(), *settings);
}
