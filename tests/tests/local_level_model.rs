//! `sensor-sim ins-errors` against pyins (PyPI `python-ins` 1.0.1), the independent implementation of the
//! local-level error model (`docs/local-level.md`, "How it is checked"): for each of the 12 INS disturbances
//! alone, at rest at six latitudes (0°, ±30°, 55°, ±80°) and on a 10 m/s course heading 045° from 40° N, one
//! hour at 1 Hz. `tests/python/pyins_reference.py` builds pyins's F, B_gyro, B_accel and output matrix along
//! the same trajectory and integrates them; every sample of every column must agree to 1e-6 of the largest
//! error of its quantity (position, velocity, attitude) in that case.
//!
//! Python is `$SELFORG_PYTHON` when set, else `.venv/bin/python3` at the repository root when it exists
//! (`.ci/run` creates it with pyins), else `python3` from PATH; without pyins the test fails with a message
//! saying how to install it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use tests::{bin, root, run_capped, temp_dir, write_scenario};

/// The 12 INS disturbances and the size of each in its case.
const DISTURBANCES: [(&str, f64); 12] = [
    ("gyro_drift_x_radps", 1e-7),
    ("gyro_drift_y_radps", 1e-7),
    ("gyro_drift_z_radps", 1e-7),
    ("accel_bias_x_mps2", 1e-4),
    ("accel_bias_y_mps2", 1e-4),
    ("initial_position_n_m", 100.0),
    ("initial_position_e_m", 100.0),
    ("initial_velocity_n_mps", 0.1),
    ("initial_velocity_e_mps", 0.1),
    ("initial_tilt_n_rad", 1e-4),
    ("initial_tilt_e_rad", 1e-4),
    ("initial_azimuth_rad", 1e-3),
];

/// (name, latitude, longitude, v_N, v_E) of each reference motion.
const MOTIONS: [(&str, f64, f64, f64, f64); 7] = [
    ("rest_equator", 0.0, 0.0, 0.0, 0.0),
    ("rest_30n", 30.0, 10.0, 0.0, 0.0),
    ("rest_30s", -30.0, 10.0, 0.0, 0.0),
    ("rest_55n", 55.0, 37.6, 0.0, 0.0),
    ("rest_80n", 80.0, -20.0, 0.0, 0.0),
    ("rest_80s", -80.0, 160.0, 0.0, 0.0),
    ("course_10mps", 40.0, -30.0, 7.071_067_811_865_475, 7.071_067_811_865_475),
];

const DURATION_S: f64 = 3600.0;
const RATE_HZ: f64 = 1.0;

/// The interpreter: `$SELFORG_PYTHON`, the repository's virtual environment, or python3 from PATH.
fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("SELFORG_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = root().join(".venv/bin/python3");
    if venv.exists() { venv } else { PathBuf::from("python3") }
}

/// Fails (never skips) when pyins is not importable: names the interpreter and how to install it.
fn require_pyins(python: &Path) {
    let out = Command::new(python)
        .args(["-c", "import importlib.metadata as m, pyins, scipy, pandas; print(m.version('python-ins'))"])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {}: {e}; install Python 3.11+ (the pyins check needs it)", python.display())
        });
    assert!(
        out.status.success(),
        "pyins is not importable by {}: {}\ninstall it with `.venv/bin/pip install python-ins==1.0.1` at the repository root (what .ci/run does)",
        python.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    let version = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert_eq!(version, "1.0.1", "{} has python-ins {version}; the reference is 1.0.1", python.display());
}

/// A local-level scenario of one motion with one disturbance.
fn scenario_text(motion: &(&str, f64, f64, f64, f64), key: &str, value: f64) -> String {
    let (_, lat, lon, vn, ve) = motion;
    let priors: String = DISTURBANCE_KEYS.iter().map(|k| format!("{k} = 1.0\n")).collect();
    format!(
        "[run]\nduration_s = {DURATION_S}\nrate_hz = {RATE_HZ}\ncycle_s = {DURATION_S}\nseed = 1\n\
         [model]\nkind = \"local-level\"\nlatitude_deg = {lat:?}\nlongitude_deg = {lon:?}\n\
         velocity_n_mps = {vn:?}\nvelocity_e_mps = {ve:?}\n\
         [noise]\nvelocity_mps = 0.05\nattitude_rad = 2e-5\nheading_rad = 1e-4\nposition_m = 20.0\n\
         [truth]\n{key} = {value:e}\n[prior]\n{priors}"
    )
}

/// All 19 keys (every prior is required).
const DISTURBANCE_KEYS: [&str; 19] = [
    "gyro_drift_x_radps",
    "gyro_drift_y_radps",
    "gyro_drift_z_radps",
    "accel_bias_x_mps2",
    "accel_bias_y_mps2",
    "initial_position_n_m",
    "initial_position_e_m",
    "initial_velocity_n_mps",
    "initial_velocity_e_mps",
    "initial_tilt_n_rad",
    "initial_tilt_e_rad",
    "initial_azimuth_rad",
    "velocity_meter_bias_n_mps",
    "velocity_meter_bias_e_mps",
    "attitude_meter_bias_roll_rad",
    "attitude_meter_bias_pitch_rad",
    "attitude_meter_bias_heading_rad",
    "position_meter_bias_n_m",
    "position_meter_bias_e_m",
];

/// The CSV's header and its rows of numbers.
fn read_csv(text: &str, what: &str) -> Vec<Vec<f64>> {
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t_s,position_n_m,position_e_m,velocity_n_mps,velocity_e_mps,roll_rad,pitch_rad,heading_rad"),
        "{what}: header"
    );
    lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or_else(|e| panic!("{what}: {v}: {e}"))).collect()).collect()
}

/// The columns of each quantity (position, velocity, attitude) and the smallest "largest error" it is measured
/// against: a quantity a disturbance does not reach (e.g. velocity for an east position error, which only
/// renames the longitude) is rounding noise in both, and is compared with these instead (1 µm, 1 nm/s, 1 prad:
/// far below any meter).
const QUANTITIES: [(&str, &[usize], f64); 3] =
    [("position", &[1, 2], 1e-6), ("velocity", &[3, 4], 1e-9), ("attitude", &[5, 6, 7], 1e-12)];

/// The largest difference of each quantity relative to the largest reference error of that quantity (at least
/// its floor).
fn compare(case: &str, ours: &[Vec<f64>], reference: &[Vec<f64>]) -> f64 {
    assert_eq!(ours.len(), reference.len(), "{case}: row count");
    let mut worst: f64 = 0.0;
    for (quantity, columns, floor) in QUANTITIES {
        let scale = reference.iter().flat_map(|r| columns.iter().map(|&c| r[c].abs())).fold(floor, f64::max);
        for (k, (a, b)) in ours.iter().zip(reference).enumerate() {
            assert_eq!(a[0], b[0], "{case}: time of row {k}");
            for &c in columns {
                let relative = (a[c] - b[c]).abs() / scale;
                assert!(
                    relative <= 1e-6,
                    "{case}: {quantity} column {c} at t = {} s: sensor-sim {} vs pyins {} (largest {quantity} error {scale})",
                    a[0],
                    a[c],
                    b[c]
                );
                worst = worst.max(relative);
            }
        }
    }
    worst
}

#[test]
fn ins_errors_agree_with_pyins_for_every_disturbance_at_rest_and_on_a_course() {
    let python = python();
    require_pyins(&python);
    let dir = temp_dir("local-level-pyins");
    let mut cases = Vec::new();
    let mut ours = Vec::new();
    for motion in &MOTIONS {
        for (key, value) in DISTURBANCES {
            let name = format!("{}-{key}", motion.0);
            let path = write_scenario(&dir, &format!("{name}.toml"), &scenario_text(motion, key, value));
            let mut cmd = Command::new(bin("sensor-sim"));
            cmd.args(["ins-errors", "--scenario"]).arg(&path);
            let out = run_capped(cmd, Duration::from_secs(30));
            assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
            ours.push((name.clone(), read_csv(&String::from_utf8_lossy(&out.stdout), &name)));
            cases.push(serde_json::json!({
                "name": name, "latitude_deg": motion.1, "longitude_deg": motion.2,
                "velocity_n_mps": motion.3, "velocity_e_mps": motion.4,
                "disturbance": key, "value": value, "rate_hz": RATE_HZ, "duration_s": DURATION_S,
            }));
        }
    }
    let spec = dir.join("spec.json");
    std::fs::write(&spec, serde_json::to_string(&cases).unwrap()).unwrap();
    let mut cmd = Command::new(&python);
    cmd.arg(root().join("tests/python/pyins_reference.py")).arg(&spec).arg(&dir);
    let out = run_capped(cmd, Duration::from_secs(120));
    assert!(out.status.success(), "pyins_reference.py: {}", String::from_utf8_lossy(&out.stderr));
    let mut worst: f64 = 0.0;
    for (name, rows) in &ours {
        let reference = std::fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap();
        worst = worst.max(compare(name, rows, &read_csv(&reference, name)));
    }
    eprintln!("{} cases, largest difference {worst:e} of the largest error", ours.len());
}
