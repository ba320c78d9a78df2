//! The self-organizing loop in the process pipeline: the supervisor switches to the full estimator when a new
//! systematic error appears, the estimator re-estimates it, the compensator re-compensates, and the supervisor
//! returns to the reduced estimator. Each fault scenario runs twice: as shipped, and without its `[[fault]]`
//! (the no-fault twin that gives the level the compensated error must return to).

use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(120);

struct Outcome {
    summary: serde_json::Value,
    errors: Vec<NavError>,
}

fn launch(run: &Run, path: &std::path::Path) -> Outcome {
    let out = run.launch(path, &[], CAP);
    assert!(out.status.success(), "launch.sh failed: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let summary = run.summary();
    assert_eq!(summary["complete"], true, "{}", run.logs());
    assert_eq!(summary["samples"]["lost"].as_u64(), Some(0));
    assert!(run.leftovers().is_empty(), "shared memory left for {}", run.prefix);
    Outcome { summary, errors: nav_errors(&run.dir) }
}

/// Runs a shipped fault scenario and its no-fault twin and checks the loop's whole story:
/// - no reduced → full switch before the fault;
/// - the switch to full within two cycles of the fault's cycle (with d = 3σ the test decides on the fault's
///   cycle itself — Wald's ASN is below one cycle — and the estimator applies the command at the next cycle;
///   one more cycle of slack for a fault that starts late in its cycle);
/// - for a step fault, the first full cycle re-estimates the step within 4σ;
/// - the return to reduced afterwards (for a ramp, only after the ramp has stopped);
/// - the compensated position error over the last two cycles under twice the no-fault twin's over the same
///   window (twice: the window holds only two cycles, and after an accelerometer step the part of f1 that only
///   the prior decides stays prior-limited: measured 33 m against 21 m);
/// - the compensated error over the whole run far below the uncompensated one.
fn fault_story(file: &str) {
    let path = scenario(file);
    let parsed = scenario::Scenario::from_file(&path).unwrap();
    let fault = *parsed.faults().first().expect("a fault scenario has a [[fault]]");
    let cycle_s = parsed.run().cycle_s;
    let fault_cycle = (fault.at_s / cycle_s).floor() as u64;

    let run = Run::new(file);
    let faulty = launch(&run, &path);
    let twin_run = Run::new(&format!("{file}-twin"));
    let twin_path =
        write_scenario(&twin_run.dir, "twin.toml", &without_faults(&std::fs::read_to_string(&path).unwrap()));
    let twin = launch(&twin_run, &twin_path);

    let switches = switches(&faulty.summary);
    let to_full: Vec<u64> = switches.iter().filter(|s| s.1 == "reduced" && s.2 == "full").map(|s| s.0).collect();
    assert!(
        to_full.iter().all(|&c| c > fault_cycle),
        "{file}: switch to full before the fault (cycle {fault_cycle}): {switches:?}"
    );
    let first_full = *to_full.first().unwrap_or_else(|| panic!("{file}: never switched to full: {switches:?}"));
    assert!(
        first_full <= fault_cycle + 2,
        "{file}: fault in cycle {fault_cycle}, switch to full only at {first_full}: {switches:?}"
    );
    let back = switches
        .iter()
        .find(|s| s.0 > first_full && s.1 == "full" && s.2 == "reduced")
        .unwrap_or_else(|| panic!("{file}: never returned to reduced: {switches:?}"));
    if let Some(until_s) = fault.until_s {
        assert!(
            back.0 as f64 * cycle_s > until_s,
            "{file}: returned to reduced at cycle {} before the ramp ended ({until_s} s)",
            back.0
        );
    }

    if fault.ramp_per_s == 0.0 {
        let cycle = &faulty.summary["cycles"][first_full as usize];
        assert_eq!(cycle["mode"], "full");
        let name = fault.param.name();
        let (e, sigma) = (cycle["estimate"][name].as_f64().unwrap(), cycle["sigma"][name].as_f64().unwrap());
        assert!(
            (e - fault.step).abs() < 4.0 * sigma,
            "{file}: re-estimated {name} = {e} ± {sigma}, step {}",
            fault.step
        );
    }

    let end = parsed.cycle_count() as f64 * cycle_s;
    let last = compensated_rms_m(&faulty.errors, end - 2.0 * cycle_s, end);
    let level = compensated_rms_m(&twin.errors, end - 2.0 * cycle_s, end);
    assert!(last <= 2.0 * level, "{file}: compensated RMS of the last two cycles {last:.1} m vs no-fault {level:.1} m");
    let un = faulty.summary["nav_error"]["uncompensated"]["position_rms_m"].as_f64().unwrap();
    let comp = faulty.summary["nav_error"]["compensated"]["position_rms_m"].as_f64().unwrap();
    assert!(comp * 5.0 < un, "{file}: compensated {comp:.1} m vs uncompensated {un:.1} m");
    for (name, svg) in [("sprt", "sprt.svg"), ("position", "position_error.svg")] {
        let text = std::fs::read_to_string(run.dir.join(svg)).unwrap_or_else(|e| panic!("{name} plot: {e}"));
        assert!(text.contains("<svg") && text.len() > 1000, "{svg} looks empty");
    }
}

#[test]
fn gyro_drift_step_is_detected_reestimated_and_compensated() {
    fault_story("gyro_step.toml");
}

#[test]
fn accelerometer_bias_step_is_detected_reestimated_and_compensated() {
    fault_story("accel_step.toml");
}

#[test]
fn gyro_drift_ramp_keeps_full_mode_until_it_stops() {
    fault_story("gyro_ramp.toml");
}

#[test]
fn velocity_meter_bias_step_is_detected_reestimated_and_compensated() {
    fault_story("meter_bias_step.toml");
}

/// 200 fault-free cycles: after the first return to reduced, no reduced → full switch beyond what α allows.
/// With α = 1e-3 and three two-sided tests restarted after each decision, Wald's bound α/(1 − β) per test
/// gives at most about 0.6 expected false switches over 200 cycles (≈ 200 tests of each parameter); more than
/// two would be a 2% event for a correct test (Poisson, mean 0.6). (The closed-loop simulation of `model.md`
/// saw none; so does this run with its seed.)
#[test]
fn two_hundred_fault_free_cycles_make_no_false_switch() {
    let path = scenario("no_fault.toml");
    let parsed = scenario::Scenario::from_file(&path).unwrap();
    assert!(parsed.cycle_count() >= 200);
    let run = Run::new("no_fault");
    let outcome = launch(&run, &path);
    let switches = switches(&outcome.summary);
    let false_alarms = switches.iter().filter(|s| s.1 == "reduced" && s.2 == "full").count();
    assert!(false_alarms <= 2, "false switches to full: {switches:?}");
    let reduced = outcome.summary["cycles"].as_array().unwrap().iter().filter(|c| c["mode"] == "reduced").count();
    assert!(reduced >= 190, "only {reduced} reduced cycles of {}", parsed.cycle_count());
}

/// The default scenario with its form pinned to full (`mode = "full"`: no supervisor declares the gyro step at
/// 12 h, nothing forgets the carried prior but the estimator's own test of it against each cycle's data):
/// the full form re-learns the step by itself. It compensates about as well as `auto` (within 25 %), resets
/// its prior in the step's cycle and nowhere else before it, and no estimate after the step's cycle + 2 lies
/// beyond 10σ (a carried prior kept after the step leaves every later cycle at hundreds of σ).
#[test]
fn pinned_full_form_relearns_a_step_by_itself() {
    let path = scenario("default.toml");
    let parsed = scenario::Scenario::from_file(&path).unwrap();
    let step_cycle = (parsed.faults()[0].at_s / parsed.run().cycle_s).floor() as usize;
    let auto_run = Run::new("pinned-full-auto");
    let auto = launch(&auto_run, &path);
    let mut edit = scenario::ScenarioEdit::new(&std::fs::read_to_string(&path).unwrap(), "default.toml").unwrap();
    edit.set_mode(scenario::RunMode::Fixed(model::Mode::Full)).unwrap();
    let (text, _) = edit.finish(Some("default.toml pinned to full"), "default.toml").unwrap();
    let full_run = Run::new("pinned-full");
    let full = launch(&full_run, &write_scenario(&full_run.dir, "full.toml", &text));

    let rms = |o: &Outcome| o.summary["nav_error"]["compensated"]["position_rms_m"].as_f64().unwrap();
    assert!(rms(&full) <= 1.25 * rms(&auto), "pinned full {:.1} m vs auto {:.1} m", rms(&full), rms(&auto));
    let cycles = full.summary["cycles"].as_array().unwrap();
    for cycle in &cycles[step_cycle + 3..] {
        assert_eq!(cycle["mode"], "full");
        for p in model::Param::ALL {
            let (e, sigma) =
                (cycle["estimate"][p.name()].as_f64().unwrap(), cycle["sigma"][p.name()].as_f64().unwrap());
            assert!(e.abs() <= 10.0 * sigma, "cycle {}: {p} = {e:e} is {:.0}σ", cycle["index"], e / sigma);
        }
    }
    let log = std::fs::read_to_string(full_run.dir.join("logs/estimator.log")).unwrap();
    let resets: Vec<&str> = log.lines().filter(|l| l.contains("the carried prior contradicts")).collect();
    assert!(
        resets.first().is_some_and(|l| l.contains(&format!("cycle {step_cycle}:"))),
        "the first prior reset must be in the step's cycle {step_cycle}: {resets:?}"
    );
}
