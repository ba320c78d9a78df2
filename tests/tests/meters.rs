//! Meter failures and unstable operation through the real pipeline (docs/estimator.md, "Meters"): each shipped
//! `scenarios/meter_*.toml` (and variants written here with other times and sizes) runs through `launch.sh`
//! under its own prefix and run directory, capped at [`CAP`], and the summary's `meter_events`, `cycles[].meters`
//! and `samples.gated` must tell the story the scenario's header promises.

use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(120);

fn launch(run: &Run, path: &std::path::Path) -> serde_json::Value {
    let out = run.launch(path, &[], CAP);
    assert!(out.status.success(), "launch.sh failed: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let summary = run.summary();
    assert_eq!(summary["complete"], true, "{}", run.logs());
    assert_eq!(summary["samples"]["lost"].as_u64(), Some(0));
    assert!(run.leftovers().is_empty(), "shared memory left for {}", run.prefix);
    summary
}

/// (cycle, meter, event, reason, sigma_estimated) of each meter event.
fn events(summary: &serde_json::Value) -> Vec<(u64, String, String, String, f64)> {
    summary["meter_events"]
        .as_array()
        .expect("meter_events")
        .iter()
        .map(|e| {
            (
                e["cycle"].as_u64().unwrap(),
                e["meter"].as_str().unwrap().to_string(),
                e["event"].as_str().unwrap().to_string(),
                e["reason"].as_str().unwrap().to_string(),
                e["sigma_estimated"].as_f64().unwrap_or(f64::NAN),
            )
        })
        .collect()
}

fn reduced_to_full(summary: &serde_json::Value) -> Vec<u64> {
    switches(summary).into_iter().filter(|s| s.1 == "reduced" && s.2 == "full").map(|s| s.0).collect()
}

/// A shipped meter scenario with its first `[[meter_fault]]`'s numbers replaced (other times, sizes, seeds).
fn variant(run: &Run, file: &str, replace: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = std::fs::read_to_string(scenario(file)).unwrap();
    for (from, to) in replace {
        assert!(text.contains(from), "{file} has no '{from}'");
        text = text.replacen(from, to, 1);
    }
    write_scenario(&run.dir, file, &text)
}

/// Noise × factor from at_s to until_s: "reweighted" within 2 cycles of the fault's cycle with σ̂ within 10 % of
/// factor·σ, no reduced → full switch at all (the scenario has no systematic fault), "readmitted" within 3
/// cycles after until_s, and no other event.
fn noise_story(run: &Run, path: &std::path::Path) {
    let parsed = scenario::Scenario::from_file(path).unwrap();
    let fault = parsed.meter_faults()[0];
    let cycle_s = parsed.run().cycle_s;
    let (at_cycle, until_cycle) =
        ((fault.at_s / cycle_s).floor() as u64, (fault.until_s.unwrap() / cycle_s).floor() as u64);
    let summary = launch(run, path);
    let ev = events(&summary);
    let true_sigma = fault.factor * parsed.noise().velocity_mps;
    let reweighted = ev.iter().find(|e| e.2 == "reweighted").unwrap_or_else(|| panic!("never reweighted: {ev:?}"));
    assert_eq!((reweighted.1.as_str(), reweighted.3.as_str()), ("velocity", "noise"), "{ev:?}");
    assert!(
        reweighted.0 >= at_cycle && reweighted.0 <= at_cycle + 2,
        "fault in cycle {at_cycle}, reweighted at {}: {ev:?}",
        reweighted.0
    );
    assert!((reweighted.4 / true_sigma - 1.0).abs() < 0.10, "σ̂ {} vs true {true_sigma}", reweighted.4);
    let readmitted = ev.iter().find(|e| e.2 == "readmitted").unwrap_or_else(|| panic!("never readmitted: {ev:?}"));
    assert!(
        readmitted.0 > until_cycle && readmitted.0 <= until_cycle + 3,
        "recovered in cycle {until_cycle}, readmitted at {}",
        readmitted.0
    );
    assert_eq!(ev.len(), 2, "{ev:?}");
    assert!(reduced_to_full(&summary).is_empty(), "a switch to full caused by a noisy meter: {:?}", switches(&summary));
    // While re-weighted, the cycles say so and use the estimated σ.
    let during = &summary["cycles"][(reweighted.0 + 1) as usize]["meters"]["velocity"];
    assert_eq!(during["state"], "reweighted", "{during}");
    assert!((during["sigma_used"].as_f64().unwrap() / true_sigma - 1.0).abs() < 0.10, "{during}");
}

/// The shipped scenario: velocity noise × 5 from 12 h to 18 h, on cycle boundaries.
#[test]
fn noisy_velocity_meter_is_reweighted_and_readmitted() {
    let run = Run::new("meter_noise");
    noise_story(&run, &scenario("meter_velocity_noise.toml"));
}

/// The same inside cycles (noise × 4 from 9.3 h to 15.6 h, another seed): σ̂ comes from the part of the cycle
/// after the change, not diluted by the part before it.
#[test]
fn noise_starting_inside_a_cycle_is_estimated_from_after_the_change() {
    let run = Run::new("meter_noise_mid");
    let path = variant(
        &run,
        "meter_velocity_noise.toml",
        &[
            ("at_s = 43200", "at_s = 33480"),
            ("until_s = 64800", "until_s = 56160"),
            ("factor = 5.0", "factor = 4.0"),
            ("seed = 1966", "seed = 7"),
        ],
    );
    noise_story(&run, &path);
}

/// A dead angle meter: "excluded" (dead) in the cycle its readings stop; every nav sample is still published;
/// the later cycles rest on velocity and position only, report their rank, and leave f7 out.
#[test]
fn dead_angle_meter_is_excluded_in_the_cycle_it_stops() {
    let run = Run::new("meter_dead");
    let path = scenario("meter_angle_dead.toml");
    let parsed = scenario::Scenario::from_file(&path).unwrap();
    let fault_cycle = (parsed.meter_faults()[0].at_s / parsed.run().cycle_s).floor() as u64;
    let summary = launch(&run, &path);
    let ev = events(&summary);
    assert_eq!(ev.len(), 1, "{ev:?}");
    assert_eq!(
        (ev[0].0, ev[0].1.as_str(), ev[0].2.as_str(), ev[0].3.as_str()),
        (fault_cycle, "angle", "excluded", "dead")
    );
    assert_eq!(summary["samples"]["nav"].as_u64(), Some(parsed.sample_count()), "every nav sample published");
    for cycle in summary["cycles"].as_array().unwrap().iter().skip(fault_cycle as usize + 1) {
        let in_use: Vec<&str> =
            cycle["meters"]["in_use"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        assert_eq!(in_use, ["velocity", "position"], "cycle {}", cycle["index"]);
        assert!(cycle["rank"].as_u64().unwrap() >= 3, "cycle {}: rank {}", cycle["index"], cycle["rank"]);
        assert!(
            cycle["estimate"].get("angle_meter_bias_rad").is_none(),
            "f7 estimated without its meter: {}",
            cycle["estimate"]
        );
    }
}

/// A stuck position meter (shipped: at 8 h; variant: at 13.4 h, another seed): "excluded" (collapse) within 2
/// cycles.
#[test]
fn stuck_position_meter_is_excluded_within_two_cycles() {
    for (name, replace) in [
        ("meter_stuck", vec![]),
        ("meter_stuck_mid", vec![("at_s = 28800", "at_s = 48240"), ("seed = 1966", "seed = 11")]),
    ] {
        let run = Run::new(name);
        let path = variant(&run, "meter_position_stuck.toml", &replace);
        let parsed = scenario::Scenario::from_file(&path).unwrap();
        let fault_cycle = (parsed.meter_faults()[0].at_s / parsed.run().cycle_s).floor() as u64;
        let summary = launch(&run, &path);
        let ev = events(&summary);
        assert_eq!(ev.len(), 1, "{name}: {ev:?}");
        assert_eq!(
            (ev[0].1.as_str(), ev[0].2.as_str(), ev[0].3.as_str()),
            ("position", "excluded", "collapse"),
            "{name}"
        );
        assert!(
            ev[0].0 >= fault_cycle && ev[0].0 <= fault_cycle + 1,
            "{name}: stuck in cycle {fault_cycle}, excluded at {}",
            ev[0].0
        );
    }
}

/// Velocity outliers (2 % at 20σ from 6 h): the gate rejects at least 95 % as many readings as were hit and at
/// most 0.1 % of the clean ones on top (hits counted from the simulator itself, which is what sensor-sim
/// publishes); no meter event; the compensated position RMS within 1.2 × the same run without outliers.
#[test]
fn velocity_outliers_are_gated_and_do_not_hurt_the_navigation() {
    let run = Run::new("meter_outliers");
    let path = scenario("meter_velocity_outliers.toml");
    let parsed = scenario::Scenario::from_file(&path).unwrap();
    let hits = sensor_sim::Simulator::new(&parsed).filter(|s| s.outliers & 1 != 0).count() as f64;
    let clean = parsed.sample_count() as f64 - hits;
    let summary = launch(&run, &path);
    let gated = summary["samples"]["gated"]["velocity"].as_f64().unwrap();
    assert!(gated >= 0.95 * hits, "gated {gated} of {hits} hit readings");
    assert!(
        gated <= hits + 0.001 * clean,
        "gated {gated}: more than 0.1 % of {clean} clean readings on top of {hits} hits"
    );
    assert_eq!(summary["samples"]["gated"]["angle"], 0);
    assert_eq!(summary["samples"]["gated"]["position"], 0);
    assert!(events(&summary).is_empty(), "{:?}", events(&summary));

    let twin_run = Run::new("meter_outliers_twin");
    let text = std::fs::read_to_string(&path).unwrap();
    let twin_text = &text[..text.find("[[meter_fault]]").unwrap()];
    let twin_summary = launch(&twin_run, &write_scenario(&twin_run.dir, "twin.toml", twin_text));
    let rms = |s: &serde_json::Value| s["nav_error"]["compensated"]["position_rms_m"].as_f64().unwrap();
    assert!(
        rms(&summary) <= 1.2 * rms(&twin_summary),
        "compensated RMS {} m vs {} m without outliers",
        rms(&summary),
        rms(&twin_summary)
    );
}

/// 200 fault-free cycles (and the shipped systematic-fault scenarios, whose errors are the mean test's job):
/// no meter event at all. Each cycle's variance tests accept H0 at α = 1e-3 per test, so with k ≈ 300 000 /
/// 600 s cycles the expected number of false events is far below one.
#[test]
fn fault_free_and_systematic_fault_runs_make_no_meter_event() {
    for file in ["no_fault.toml", "gyro_step.toml", "meter_bias_step.toml"] {
        let run = Run::new(&format!("meters-{file}"));
        let summary = launch(&run, &scenario(file));
        assert!(events(&summary).is_empty(), "{file}: {:?}", events(&summary));
        let gated = &summary["samples"]["gated"];
        let total: u64 = ["velocity", "angle", "position"].iter().map(|m| gated[m].as_u64().unwrap()).sum();
        let samples = 3 * summary["expected"]["samples"].as_u64().unwrap();
        assert!((total as f64) <= 1e-3 * samples as f64 + 10.0, "{file}: {total} readings gated of {samples}");
    }
}
