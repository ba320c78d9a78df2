//! `[model] kind = "local-level"`: its keys, its per-axis noise, the 19 disturbance keys, and the errors for
//! what does not belong (`scenario::model_kind`).

use model::local_level::Disturbance;
use scenario::{ModelSpec, Scenario};

fn text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/moored_ship_60n.toml")).unwrap()
}

fn error(text: &str) -> String {
    Scenario::from_str(text, "ll.toml").unwrap_err().to_string()
}

#[test]
fn the_moored_ship_parses_to_its_model() {
    let s = Scenario::from_str(&text(), "ll.toml").unwrap();
    let ll = s.model().local_level().expect("local-level");
    assert_eq!((ll.latitude_deg, ll.longitude_deg, ll.velocity_n_mps, ll.velocity_e_mps), (60.0, 5.3, 0.0, 0.0));
    assert_eq!(ll.noise.sigmas(), [20.0, 20.0, 0.05, 0.05, 2e-5, 2e-5, 1e-4]);
    assert_eq!(ll.truth()[Disturbance::InitialAzimuth.index()], 5e-4);
    assert_eq!(ll.prior_sigma()[Disturbance::PositionMeterBiasE.index()], 50.0);
    assert_eq!(ll.faults().len(), 1);
    assert_eq!(ll.faults()[0].param, Disturbance::GyroDriftZ);
    assert_eq!(s.error_model().param_count(), 19);
    assert!(s.faults().is_empty() && s.truth() == [0.0; 8], "the Schuler channel's tables are unused");
    assert!(ll.trajectory().is_at_rest());
}

#[test]
fn an_absent_model_table_or_kind_schuler_is_the_seed_channel() {
    let seed = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/default.toml")).unwrap();
    let plain = Scenario::from_str(&seed, "d.toml").unwrap();
    assert_eq!(plain.model(), &ModelSpec::Schuler);
    let explicit = Scenario::from_str(&format!("{seed}\n[model]\nkind = \"schuler\"\n"), "d.toml").unwrap();
    assert_eq!(explicit, plain);
    let e = error(&format!("{seed}\n[model]\nkind = \"schuler\"\nlatitude_deg = 10\n"));
    assert!(e.contains("[model] latitude_deg = 10: has no meaning for kind \"schuler\""), "{e}");
    let e = error(&seed.replace("angle_rad = 2.4e-5", "attitude_rad = 2e-5"));
    assert!(e.contains("[noise] attitude_rad = 2e-5: is a local-level key"), "{e}");
}

#[test]
fn bad_local_level_input_names_file_key_and_value() {
    let t = text();
    let cases = [
        (t.replace("kind = \"local-level\"", "kind = \"strapdown\""), "[model] kind = \"strapdown\": must be"),
        (t.replace("latitude_deg = 60.0", "latitude_deg = 90.0"), "[model] latitude_deg = 90.0: must be within"),
        (t.replace("latitude_deg = 60.0\n", ""), "missing key 'latitude_deg' in [model]"),
        (t.replace("heading_rad = 1e-4 ", "angle_rad = 1e-4 "), "[noise] angle_rad = 1e-4: is the Schuler"),
        (t.replace("heading_rad = 1e-4 ", ""), "missing key 'heading_rad' in [noise]"),
        (
            t.replace("gyro_drift_x_radps = 5e-8", "gyro_drift_radps = 5e-8"),
            "unknown key 'gyro_drift_radps' in [truth]",
        ),
        (t.replace("position_meter_bias_e_m = 50.0\n", ""), "missing key 'position_meter_bias_e_m' in [prior]"),
        (t.replace("param = \"gyro_drift_z_radps\"", "param = \"initial_azimuth_rad\""), "is an initial error"),
        (
            t.replace("param = \"gyro_drift_z_radps\"", "param = \"f2\""),
            "[[fault]] #1 param = \"f2\": unknown parameter",
        ),
        (
            format!("{t}\n[vehicle]\nvelocity_mps = 3.0\n"),
            "[vehicle] velocity_mps = 3.0: is the Schuler channel's motion",
        ),
    ];
    for (text, expected) in cases {
        let e = error(&text);
        assert!(e.starts_with("ll.toml:") && e.contains(expected), "expected '{expected}' in: {e}");
    }
}

#[test]
fn a_course_that_would_reach_the_pole_is_refused() {
    let t = text().replace("# at rest:", "velocity_n_mps = 100.0\n#");
    let e = error(&t);
    assert!(e.contains("[model] velocity_n_mps = 100.0: the course reaches latitude"), "{e}");
}
