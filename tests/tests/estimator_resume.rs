//! A killed estimator loses no sample of its open cycle: SIGKILL of the estimator
//! mid-cycle, twice in one cycle, right after a cycle end, and in an as-fast run leaves every cycle's estimate,
//! σ, compensation, mode and meter decisions exactly those of the same run without the kill, and the
//! estimator's stats count every raw sample once and none lost.
//!
//! How (docs/architecture.md): the estimator checkpoints its whole state — runner, open cycle's per-meter sums and
//! gates, the last raw seq it used, its counters — at every cycle end and mid-cycle (every 100 ms of wall
//! time or 8192 samples); a restarted estimator resumes from it and takes the samples after that seq from
//! raw's history (16384 samples), delivered when it subscribes again.
//!
//! Runs: `short.toml` (2 h at 1 Hz, 600 s cycles, a gyro drift step at 1 h, so the supervisor switches and
//! mode commands cross the restarts), paced at 1200 simulated seconds per wall second through `launch.sh`,
//! each next to the same run without the kill (paced runs take little CPU, so they run side by side); and
//! the same scenario at 10 Hz (72 000 samples) as fast as possible.

use scenario::RunKey;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tests::*;

/// Simulated seconds per wall second of the paced runs.
const SPEED: &str = "1200";
/// Hard cap of one launch.sh run.
const CAP: Duration = Duration::from_secs(120);

fn short() -> PathBuf {
    scenario("short.toml")
}

fn launch_ok(run: &Run, scenario: &Path, extra: &[&str]) -> Value {
    let out = run.launch(scenario, extra, CAP);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
    run.summary()
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn log(run: &Run, name: &str) -> String {
    std::fs::read_to_string(run.dir.join("logs").join(format!("{name}.log"))).unwrap_or_default()
}

fn count(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// What a cycle's result is: everything of `summary.json`'s `cycles[k]` but its wall-clock stamps.
fn cycle_result(cycle: &Value) -> Value {
    let mut c = cycle.clone();
    if let Some(map) = c.as_object_mut() {
        map.retain(|key, _| !key.ends_with("_ns") && !key.contains("wall") && !key.contains("latency"));
    }
    c
}

/// Numbers equal to 1e-9 relative (they are written round-trip, so in practice bit for bit), everything
/// else exactly.
fn assert_close(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(x == y || (x - y).abs() <= 1e-9 * x.abs().max(y.abs()), "{at}: {x:e} vs {y:e}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (k, (p, q)) in x.iter().zip(y).enumerate() {
                assert_close(p, q, &format!("{at}[{k}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            let (kx, ky): (Vec<_>, Vec<_>) = (x.keys().collect(), y.keys().collect());
            assert_eq!(kx, ky, "{at}: keys");
            for (key, p) in x {
                assert_close(p, &y[key], &format!("{at}.{key}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// Every cycle (estimate, σ, compensation, mode, meter decisions, …), the switches and the meter events of
/// `run` are those of `base`.
fn assert_same_results(base: &Value, run: &Value, why: &str) {
    let (b, f) = (base["cycles"].as_array().expect("cycles"), run["cycles"].as_array().expect("cycles"));
    assert_eq!(b.len(), f.len(), "cycle counts differ ({why})");
    assert!(!b.is_empty());
    for (k, (x, y)) in b.iter().zip(f).enumerate() {
        assert_close(&cycle_result(x), &cycle_result(y), &format!("cycle {k} ({why})"));
    }
    assert_eq!(switches(base), switches(run), "switches ({why})");
    assert_eq!(base["meter_events"], run["meter_events"], "meter events ({why})");
}

/// The estimator resumed `kills` times, counted every one of the run's `samples` raw samples exactly once
/// (its counters are checkpointed with its state), lost none across the restarts and used all of them.
fn assert_estimator_lost_nothing(run: &Run, kills: u64, samples: u64) -> Value {
    let stats = read_json(&run.dir.join("stats/estimator.json"));
    let est_log = log(run, "estimator");
    assert_eq!(count(&stats["resumes"]), kills, "{stats}\n{est_log}");
    assert_eq!(count(&stats["raw_gaps"]), 0, "{stats}\n{est_log}");
    assert_eq!(count(&stats["raw_lost_at_restart"]), 0, "{stats}\n{est_log}");
    assert_eq!(count(&stats["raw_received"]), samples, "{stats}\n{est_log}");
    assert_eq!(count(&stats["epochs_accepted"]), samples, "{stats}\n{est_log}");
    // One line per instance that resumed from a sample; an instance killed again before its first sample
    // (the second of two kills in a row) says nothing, and the counters above say it lost nothing.
    let resumed = est_log.matches("from raw's history: no sample lost").count() as u64;
    assert!((1..=kills).contains(&resumed), "{resumed} resume lines for {kills} kills\n{est_log}");
    assert!(!est_log.contains("lost to the open cycle"), "{est_log}");
    assert!(!est_log.contains("the open cycle restarts empty"), "{est_log}");
    stats
}

fn restarts(summary: &Value) -> usize {
    summary["restarts"].as_array().expect("restarts").iter().filter(|r| r["process"] == "estimator").count()
}

/// The kill runs of `cases` and one run without a kill, all paced at [`SPEED`], side by side.
fn paced_with_baseline(test: &str, cases: &[(&str, &[&str])]) -> (Value, Vec<(Run, Value)>) {
    let base = Run::new(&format!("{test}-base"));
    let runs: Vec<Run> = cases.iter().map(|(name, _)| Run::new(&format!("{test}-{name}"))).collect();
    let (base_summary, summaries) = std::thread::scope(|s| {
        let b = s.spawn(|| launch_ok(&base, &short(), &["--speed", SPEED]));
        let handles: Vec<_> = runs
            .iter()
            .zip(cases)
            .map(|(run, (_, extra))| {
                s.spawn(move || {
                    let mut args = vec!["--speed", SPEED];
                    args.extend_from_slice(extra);
                    launch_ok(run, &short(), &args)
                })
            })
            .collect();
        let summaries: Vec<Value> = handles.into_iter().map(|h| h.join().expect("run thread")).collect();
        (b.join().expect("baseline thread"), summaries)
    });
    (base_summary, runs.into_iter().zip(summaries).collect())
}

/// Paced: SIGKILL mid-cycle (t = 2700 s, cycle 4 of 600 s), twice in one cycle (t = 3100 s and 3500 s; the
/// launcher holds the second until the first respawn publishes again, should a loaded machine make it later,
/// and the second respawn comes after the 0.2 s backoff) and right after the end of cycle 6 (the checkpoint of the cycle
/// end, a mode command pending): every cycle of each run is the undisturbed run's, and the estimator lost
/// no sample.
#[test]
fn sigkill_mid_cycle_leaves_every_estimate_unchanged() {
    let cases: [(&str, &[&str]); 3] = [
        ("mid", &["--kill", "estimator@sim=2700"]),
        ("twice", &["--kill", "estimator@sim=3100", "--kill", "estimator@sim=3500"]),
        ("cycle_end", &["--kill", "estimator@cycle-end=6"]),
    ];
    let (base, runs) = paced_with_baseline("est_resume", &cases);
    for ((name, extra), (run, summary)) in cases.iter().zip(&runs) {
        let kills = extra.len() as u64 / 2;
        assert_eq!(restarts(summary), kills as usize, "{name}: {}", summary["restarts"]);
        assert_eq!(summary["complete"], true, "{name}: {}", run.logs());
        assert_same_results(&base, summary, name);
        assert_estimator_lost_nothing(run, kills, 7200);
        assert_eq!(count(&summary["samples"]["lost"]), 0, "{name}: {}", summary["samples"]);
    }
}

/// As fast as possible (speed 0; `short.toml` at 10 Hz, 72 000 samples): SIGKILL the estimator at t = 3000 s.
/// The sensor blocks on the dead subscriber's full buffer until the respawned estimator removes it, then
/// waits for the new subscriber before publishing on; the new one gets the samples after its checkpoint from
/// raw's history and moves back to a normal buffer. Every cycle equals the run without the kill.
#[test]
fn sigkill_in_an_as_fast_run_leaves_every_estimate_unchanged() {
    let base = Run::new("est_resume_fast-base");
    let run = Run::new("est_resume_fast");
    let text = scenario_with_run("short.toml", &[(RunKey::RateHz, 10.0)]);
    let scenario_base = write_scenario(&base.dir, "short10.toml", &text);
    let scenario_run = write_scenario(&run.dir, "short10.toml", &text);
    let b = launch_ok(&base, &scenario_base, &[]);
    let f = launch_ok(&run, &scenario_run, &["--kill", "estimator@sim=3000"]);
    // 72 000 samples take ≈ 1 s: the kill at 42 % of the run lands while it runs.
    let killed = restarts(&f);
    assert_eq!(killed, 1, "{}", f["restarts"]);
    assert_eq!(f["complete"], true, "{}", run.logs());
    assert_same_results(&b, &f, "as fast, killed at 3000 s");
    assert_estimator_lost_nothing(&run, killed as u64, 72_000);
    assert_eq!(count(&f["samples"]["lost"]), 0, "{}", f["samples"]);
}

/// `default.toml` as 10 h at 2 Hz in 30 min cycles (72 000 samples, 20 cycles; its gyro step moved to 5 h so
/// that the supervisor switches inside the run), at `speed` (0: as fast as possible).
fn fast_raw_scenario(dir: &Path, speed: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenario("default.toml")).unwrap();
    let moved = text.replacen("at_s = 43200", "at_s = 18000", 1);
    assert_ne!(moved, text, "the gyro step of default.toml is at 12 h");
    let keys = [(RunKey::DurationS, 36_000.0), (RunKey::RateHz, 2.0), (RunKey::CycleS, 1800.0), (RunKey::Speed, speed)];
    let text = with_run(&moved, "default.toml", &keys);
    write_scenario(dir, "fast_raw.toml", &text)
}

/// SIGKILLs early (t = 9100 s), in the middle (13 500 s) and late (17 900 s) in a 30 min cycle.
const KILLS_IN_A_CYCLE: [&str; 6] =
    ["--kill", "estimator@sim=9100", "--kill", "estimator@sim=13500", "--kill", "estimator@sim=17900"];

/// Every estimate of `records/estimates.jsonl` (all fields but the stamps, which the record leaves out)
/// bit for bit that of `base`.
fn assert_same_estimates(base: &Run, run: &Run, why: &str) {
    let read = |r: &Run| records::read_estimates(&r.dir.join("records").join(records::ESTIMATES_JSONL)).unwrap();
    let (b, f) = (read(base), read(run));
    assert_eq!(b.len(), f.len(), "estimate counts differ ({why})");
    for (x, y) in b.iter().zip(&f) {
        assert_eq!(x.to_line(), y.to_line(), "cycle {} ({why})", x.cycle);
    }
}

/// The estimator's handoff counters agree with its log: every sample of the run used once, no seq jump, and the
/// duplicates of each handoff are those its log names.
fn assert_handoffs_consistent(run: &Run, kills: u64, samples: u64) {
    let stats = assert_estimator_lost_nothing(run, kills, samples);
    let est_log = log(run, "estimator");
    let logged: u64 = est_log
        .lines()
        .filter_map(|l| l.split("(its first ").nth(1))
        .map(|rest| rest.split(' ').next().unwrap().parse::<u64>().unwrap())
        .sum();
    assert_eq!(count(&stats["raw_handoff_duplicates"]), logged, "{stats}\n{est_log}");
}

/// A killed estimator at 3000 raw samples/s (paced, 1500 simulated seconds per wall second): killed early, in
/// the middle and late in a cycle, it reads every sample of its open cycle exactly once (its resume subscriber
/// holds raw's history and nothing more, so the normal subscriber, opened first, carries everything after
/// it): every estimate bit-equal to the run without the kills.
#[test]
fn sigkill_at_3000_samples_per_second_loses_no_sample() {
    let base = Run::new("est_resume_3k-base");
    let run = Run::new("est_resume_3k");
    let (sb, sr) = (fast_raw_scenario(&base.dir, 1500.0), fast_raw_scenario(&run.dir, 1500.0));
    let (b, f) = std::thread::scope(|s| {
        let b = s.spawn(|| launch_ok(&base, &sb, &[]));
        let f = launch_ok(&run, &sr, &KILLS_IN_A_CYCLE);
        (b.join().expect("baseline thread"), f)
    });
    assert_eq!(restarts(&f), 3, "{}", f["restarts"]);
    assert_eq!(f["complete"], true, "{}", run.logs());
    assert_same_estimates(&base, &run, "paced at 3000 samples/s");
    assert_same_results(&b, &f, "paced at 3000 samples/s");
    assert_handoffs_consistent(&run, 3, 72_000);
}

/// The same kills in the same run as fast as possible.
#[test]
fn sigkill_as_fast_as_possible_loses_no_sample() {
    let base = Run::new("est_resume_fastest-base");
    let run = Run::new("est_resume_fastest");
    let b = launch_ok(&base, &fast_raw_scenario(&base.dir, 0.0), &[]);
    let f = launch_ok(&run, &fast_raw_scenario(&run.dir, 0.0), &KILLS_IN_A_CYCLE);
    assert_eq!(f["complete"], true, "{}", run.logs());
    let killed = restarts(&f) as u64;
    assert!(killed >= 1, "{}", f["restarts"]);
    assert_same_estimates(&base, &run, "as fast as possible");
    assert_same_results(&b, &f, "as fast as possible");
    assert_handoffs_consistent(&run, killed, 72_000);
}
