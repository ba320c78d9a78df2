//! The self-organizing loop on the local-level model (`montecarlo::local_level`), in one thread: the moored
//! ship at 60° N (`scenarios/moored_ship_60n.toml`, 24 h at 1 Hz, 1 h cycles, an azimuth-gyro step of 1e-8 rad/s
//! at 12 h) and fault-free days of 600 s cycles.

use model::Mode;
use montecarlo::local_level::{LocalLevelDay, run_day};
use scenario::Scenario;

fn scenario_file(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name)
}

fn modes(day: &LocalLevelDay) -> String {
    day.cycles.iter().map(|c| if c.mode == Mode::Full { 'F' } else { 'r' }).collect()
}

/// Compensated horizontal position RMS at most 5 % of the uncompensated; the step at 12 h (the start of cycle
/// 12) switches to full in cycle 12 or 13, and the loop is back to reduced within three cycles after that.
#[test]
fn the_moored_ship_compensates_and_catches_the_azimuth_gyro_step() {
    let scenario = Scenario::from_file(scenario_file("moored_ship_60n.toml")).unwrap();
    for seed in [1966, 7] {
        let day = run_day(&scenario, seed).unwrap();
        let ratio = day.compensated_horizontal_rms_m / day.uncompensated_horizontal_rms_m;
        let m = modes(&day);
        eprintln!(
            "seed {seed}: modes {m}; horizontal RMS {:.1} m uncompensated, {:.2} m compensated ({:.2} %)",
            day.uncompensated_horizontal_rms_m,
            day.compensated_horizontal_rms_m,
            100.0 * ratio
        );
        let z = model::local_level::Disturbance::GyroDriftZ.index();
        let truth_z = scenario.model().local_level().unwrap().true_params_at(86_400.0)[z];
        eprintln!("gyro z: compensated {:e}, true {truth_z:e}", day.final_compensation[z]);
        assert!(ratio <= 0.05, "seed {seed}: compensated/uncompensated {ratio:.3}");
        assert!(m[2..12].chars().all(|c| c == 'r'), "seed {seed}: reduced from cycle 2 until the step: {m}");
        let to_full = m[12..].find('F').map(|k| k + 12).expect("the step is caught");
        assert!(to_full <= 13, "seed {seed}: switched to full in cycle {to_full}: {m}");
        let back = m[to_full..].find('r').map(|k| k + to_full).expect("back to reduced");
        assert!(back - to_full <= 3, "seed {seed}: back to reduced in cycle {back}: {m}");
        assert!(m[back..].chars().all(|c| c == 'r'), "seed {seed}: no further switch: {m}");
    }
}

/// At least 200 fault-free 600 s cycles in reduced mode (four days of 53 cycles, other seeds): once the start-up's
/// full cycles are over, no switch.
#[test]
fn two_hundred_fault_free_cycles_make_no_false_switch() {
    let text = std::fs::read_to_string(scenario_file("moored_ship_60n.toml")).unwrap();
    let faults = text.find("[[fault]]").unwrap();
    let sprt = text.find("[sprt]").unwrap();
    let quiet = format!("{}{}", &text[..faults], &text[sprt..])
        .replace("duration_s = 86400", "duration_s = 31800")
        .replace("cycle_s = 3600", "cycle_s = 600");
    let scenario = Scenario::from_str(&quiet, "moored_ship_60n.toml without its fault, 600 s cycles").unwrap();
    let mut cycles = 0;
    for seed in 1..=4 {
        let day = run_day(&scenario, seed).unwrap();
        let m = modes(&day);
        eprintln!("seed {seed}: {m}");
        let first = m.find('r').expect("reduced after the start-up");
        assert!(first <= 3 && m[first..].chars().all(|c| c == 'r'), "seed {seed}: a switch without a fault: {m}");
        let worst = day.cycles[first..]
            .iter()
            .flat_map(|c| c.initial_estimates.iter().zip(&c.initial_sigmas).map(|(e, s)| (e / s).abs()))
            .fold(0.0, f64::max);
        eprintln!("seed {seed}: largest |estimate/σ| of the reduced cycles {worst:.2}");
        cycles += m.len() - first;
    }
    assert!(cycles >= 200, "{cycles} reduced cycles");
}
