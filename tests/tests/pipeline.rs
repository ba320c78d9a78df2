//! The process pipeline end to end: `launch.sh` starts the five real binaries under an isolated prefix and
//! run directory; the tests assert on what they wrote.

use scenario::RunKey;
use std::process::Command;
use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(120);

fn assert_clean(run: &Run) {
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
}

/// Every raw sample produces a nav sample, none is lost, each cycle's estimate is published, the first (full)
/// cycle's estimates agree with the scenario's truth within 4σ, every cycle is solved and answered (no loop
/// warning), and nothing is left in /dev/shm.
#[test]
fn short_run_delivers_every_sample_and_estimates_the_truth() {
    let run = Run::new("short_run");
    let scenario = scenario("short.toml");
    let out = run.launch(&scenario, &[], CAP);
    assert!(out.status.success(), "launch.sh failed: {}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let s = run.summary();
    assert_eq!(s["complete"], true, "{}", run.logs());
    let parsed = scenario::Scenario::from_file(&scenario).unwrap();
    let n = parsed.sample_count();
    assert_eq!(s["samples"]["raw"].as_u64(), Some(n));
    assert_eq!(s["samples"]["nav"].as_u64(), Some(n), "every raw sample gives a nav sample");
    assert_eq!(s["samples"]["lost"].as_u64(), Some(0));
    let cycles = s["cycles"].as_array().unwrap();
    assert_eq!(cycles.len() as u64, parsed.cycle_count());
    // Cycle 0 is full, relative to a zero compensation: its ΔF is the truth itself (f3..f5 at t = 0).
    let first = &cycles[0];
    assert_eq!(first["mode"], "full");
    let truth = parsed.truth();
    for p in model::Param::ALL {
        let (e, sigma) = (first["estimate"][p.name()].as_f64().unwrap(), first["sigma"][p.name()].as_f64().unwrap());
        assert!((e - truth[p.index()]).abs() < 4.0 * sigma, "{p}: estimate {e} ± {sigma}, truth {}", truth[p.index()]);
    }
    for c in cycles {
        let rank = c["rank"].as_u64().unwrap();
        assert_eq!(rank, if c["mode"] == "full" { 6 } else { 3 }, "cycle {}", c["index"]);
    }
    assert!(run.dir.join("position_error.svg").exists() && run.dir.join("sprt.svg").exists());
    run.assert_loop_closed(parsed.cycle_count());
    assert_clean(&run);
}

/// The main job: the default scenario (24 h at 1 Hz, 1 h cycles, a gyro drift step at 12 h) compensates the
/// position error at least ten times below the uncompensated one, with every cycle solved and answered (no loop
/// warning, `warnings: 0` in the report). (Its wall time is reported, not asserted.)
#[test]
fn default_scenario_compensates_ten_times_better() {
    let run = Run::new("default_run");
    let out = run.launch(&scenario("default.toml"), &[], CAP);
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let s = run.summary();
    assert_eq!(s["samples"]["nav"].as_u64(), Some(86_400));
    assert_eq!(s["samples"]["lost"].as_u64(), Some(0));
    // Truth follows each raw sample; the recorder waits for the last ones rather than write nav without truth.
    assert_eq!(s["samples"]["nav_without_truth"].as_u64(), Some(0), "{:#}", s["samples"]);
    let un = s["nav_error"]["uncompensated"]["position_rms_m"].as_f64().unwrap();
    let comp = s["nav_error"]["compensated"]["position_rms_m"].as_f64().unwrap();
    assert!(comp * 10.0 <= un, "compensated {comp} m vs uncompensated {un} m");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("compensated"), "the launcher prints a summary: {stdout}");
    run.assert_loop_closed(24);
    assert!(stdout.lines().any(|l| l.starts_with("restarts: ") && l.ends_with("; warnings: 0")), "{stdout}");
    assert_clean(&run);
}

fn launch_expect_error(test: &str, scenario_text: &str, expected: &str) {
    let run = Run::new(test);
    let path = write_scenario(&run.dir, "bad.toml", scenario_text);
    let out = run.launch(&path, &[], CAP);
    assert!(!out.status.success(), "{test}: launch.sh accepted a bad scenario");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(expected), "{test}: expected '{expected}' in: {err}");
    assert!(!run.dir.join("summary.json").exists());
    assert_clean(&run);
}

fn short_text() -> String {
    std::fs::read_to_string(scenario("short.toml")).unwrap()
}

/// A scenario that does not parse, names an unknown key, or has a negative rate is refused before any process
/// starts, with one line naming the file and what is wrong.
#[test]
fn bad_scenarios_are_refused_with_a_clear_error() {
    launch_expect_error(
        "unknown_key",
        &short_text().replace("duration_s = 7200", "durration_s = 7200"),
        "unknown key 'durration_s'",
    );
    launch_expect_error("negative_rate", &short_text().replace("rate_hz = 1.0", "rate_hz = -1.0"), "rate_hz");
    launch_expect_error("not_toml", "[run\nduration_s = ", "bad.toml");
}

/// A second sensor-sim on a prefix whose raw service already has its publisher is refused with a clear error
/// and a non-zero exit; the first publisher is unharmed.
#[test]
fn a_second_raw_publisher_is_refused() {
    let run = Run::new("second_sensor");
    let holder = Command::new(bin("selforg-bus-probe"))
        .args(["hold-raw", "--prefix", &run.prefix])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn holder");
    // Wait until the holder has its publisher (it prints a line when ready).
    let mut holder = holder;
    {
        use std::io::BufRead;
        let mut line = String::new();
        std::io::BufReader::new(holder.stdout.as_mut().unwrap()).read_line(&mut line).unwrap();
    }
    let out = run_capped(
        {
            let mut c = Command::new(bin("sensor-sim"));
            c.args(["run", "--prefix", &run.prefix, "--scenario"])
                .arg(scenario("short.toml"))
                .arg("--run-dir")
                .arg(&run.dir);
            c
        },
        Duration::from_secs(30),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("already exists"), "{err}");
    assert!(holder.try_wait().unwrap().is_none(), "the first publisher must be unharmed");
    unsafe { libc::kill(holder.id() as i32, libc::SIGINT) };
    assert!(holder.wait().unwrap().success());
    assert_clean(&run);
}

/// A duration that is not a whole number of cycles: the last, shorter cycle is estimated too, on the run's
/// last sample, and the run is complete.
#[test]
fn a_last_partial_cycle_is_estimated() {
    let run = Run::new("partial_cycle");
    let path =
        write_scenario(&run.dir, "partial.toml", &scenario_with_run("short.toml", &[(RunKey::DurationS, 6900.0)]));
    let out = run.launch(&path, &[], CAP);
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let s = run.summary();
    assert_eq!(s["complete"], true, "{}", run.logs());
    assert_eq!(s["cycles"].as_array().unwrap().len(), 12);
    assert_eq!(s["samples"]["nav"].as_u64(), Some(6900));
    assert_clean(&run);
}

/// Cycles much shorter than a raw subscriber buffer (100 samples, the buffer 1 024) let the estimator run
/// several cycles ahead of the compensator in an as-fast run. Each nav sample must still carry the
/// compensation of the latest cycle that ended at or before its time (none before the first cycle's end), as
/// in real time, whatever the processes' timing (the compensator is stalled for 0.5 s in cycle 0).
#[test]
fn each_nav_sample_gets_the_compensation_of_its_time_with_short_cycles() {
    let run = Run::new("short_cycles");
    let text = scenario_with_run("short.toml", &[(RunKey::CycleS, 100.0)]);
    let path = write_scenario(&run.dir, "short_cycles.toml", &text);
    // A stall of the compensator early in cycle 0 lets the estimator run up to its whole buffer ahead.
    let out = run.launch(&path, &["--stall", "compensator@sim=50:0.5"], CAP);
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    assert_eq!(run.summary()["complete"], true, "{}", run.logs());
    let records = run.dir.join("records");
    let estimates = records::estimate::read_estimates(&records.join(records::estimate::ESTIMATES_JSONL)).unwrap();
    assert_eq!(estimates.len(), 72, "one estimate per cycle");
    let nav = records::nav_rows(&records).unwrap();
    assert_eq!(nav.len(), 7200);
    let mut wrong = Vec::new();
    for row in &nav {
        let in_force = estimates.iter().rev().find(|e| row.nav.t_s >= e.t1_s);
        let expected = in_force.map_or(0, |e| e.compensation_id);
        if row.nav.compensation_id != expected {
            wrong.push((row.nav.seq, row.nav.compensation_id, expected));
        }
    }
    assert!(
        wrong.is_empty(),
        "{} nav samples with another compensation (seq, got, expected): {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(10)]
    );
    assert_clean(&run);
}
