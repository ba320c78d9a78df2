//! `sensor-sim ins-errors`'s truth (`sensor_sim::ins_errors`): for the Schuler channel it is the simulator's
//! truth, and every shipped scenario of either model integrates to its end with finite errors.

use model::local_level::DISTURBANCE_COUNT;
use scenario::Scenario;
use sensor_sim::Simulator;
use sensor_sim::ins_errors::{HEADER, write_ins_errors};

fn shipped(name: &str) -> Scenario {
    Scenario::from_file(format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn rows(scenario: &Scenario) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    let n = write_ins_errors(scenario, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len() as u64, n);
    rows
}

/// The default scenario (gyro step at 12 h): north = the simulator's true δs and δv, pitch its angle error,
/// every other column 0, to 1e-9 of each quantity's largest value.
#[test]
fn schuler_ins_errors_are_the_simulators_truth() {
    let s = shipped("default.toml");
    let ours = rows(&s);
    let truth: Vec<_> = Simulator::new(&s).map(|x| x.truth_error).collect();
    assert_eq!(ours.len(), truth.len());
    let scale = |f: &dyn Fn(&model::ErrorState) -> f64| truth.iter().map(|e| f(e).abs()).fold(0.0, f64::max);
    let (sp, sv, sa) = (scale(&|e| e.position_m), scale(&|e| e.velocity_mps), scale(&|e| e.angle_error_rad()));
    for (row, e) in ours.iter().zip(&truth) {
        assert!((row[1] - e.position_m).abs() <= 1e-9 * sp, "t = {}: {} vs {}", row[0], row[1], e.position_m);
        assert!((row[3] - e.velocity_mps).abs() <= 1e-9 * sv, "t = {}", row[0]);
        assert!((row[6] - e.angle_error_rad()).abs() <= 1e-9 * sa, "t = {}", row[0]);
        assert_eq!([row[2], row[4], row[5], row[7]], [0.0; 4], "t = {}", row[0]);
    }
}

/// Both local-level scenarios run to their end with finite errors; the moored ship's azimuth-gyro step is in
/// its true parameters from 12 h on.
#[test]
fn local_level_scenarios_integrate_to_their_end() {
    for name in ["moored_ship_60n.toml", "ship_course_10mps.toml"] {
        let s = shipped(name);
        let rows = rows(&s);
        assert_eq!(rows.len() as u64, s.sample_count(), "{name}");
        assert!(rows.iter().flatten().all(|v| v.is_finite()), "{name}");
        let ll = s.model().local_level().expect("a local-level scenario");
        assert_eq!(ll.truth().len(), DISTURBANCE_COUNT);
    }
    let ship = shipped("moored_ship_60n.toml");
    let ll = ship.model().local_level().unwrap();
    let z = model::local_level::Disturbance::GyroDriftZ.index();
    assert!((ll.true_params_at(43_200.0)[z] - ll.truth()[z] - 1e-8).abs() < 1e-20);
    assert_eq!(ll.true_params_at(43_199.0)[z], ll.truth()[z]);
}
