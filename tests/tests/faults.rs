//! Fault injection with real processes and real signals: SIGKILL, SIGSTOP/SIGCONT and drifts injected by
//! `launch.sh` (`--kill`, `--stall`, `--fault`), bad samples from a rogue raw publisher, a second sensor-sim,
//! and a sensor restarted by hand. Each test's doc comment states the outcome it expects.
//!
//! Most runs are `short.toml` (2 h at 1 Hz in 600 s cycles, a gyro drift step at 1 h, so the supervisor
//! switches) paced at 1200 simulated seconds per wall second (6 s of wall time, half a second per cycle), next
//! to the same run without the fault, paced the same way (a paced run takes little CPU, so the two run side by
//! side). Kills are timed in simulated time (`NAME@sim=T`, resolved from sensor-sim's progress checkpoint,
//! written every 100 ms of wall time, so a kill lands up to 120 simulated seconds after T).
//!
//! "Final compensated error" below is the RMS of the compensated position error over the last cycle (the
//! state the run ends in); it must be within 10% of the run without the fault.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use tests::*;

/// Simulated seconds per wall second of the paced runs.
const SPEED: f64 = 1200.0;
/// How late the compensator's liveness watcher may see a process come back [s]: its look every 50 ms
/// (`compensator::upstream::CHECK_EVERY`) runs on a nice-19 thread, which a machine loaded by the parallel tests
/// delays by a few hundred ms. A compensator that never saw the return would flag the rest of the run (thousands).
const WATCHER_LAG_S: f64 = 0.5;
/// Hard cap of one launch.sh run (a paced short run takes 6-9 s).
const CAP: Duration = Duration::from_secs(90);
/// What each process logs after its first publication since it started.
const PUBLISHED_MARK: &str = "first sample published since start";
/// The pipeline's processes other than the recorder.
const PROCESSES: [&str; 4] = ["sensor-sim", "estimator", "compensator", "supervisor"];
/// A subscriber's buffer on the lossless services (`protocol::services`): what a stalled consumer can hold.
const STREAM_BUFFER: f64 = 1024.0;

fn short() -> PathBuf {
    scenario("short.toml")
}

fn cycle_s() -> f64 {
    600.0
}

/// launch.sh with `extra`, which must succeed and leave nothing in shared memory; the summary.
fn launch_ok(run: &Run, scenario: &Path, extra: &[&str]) -> Value {
    let out = run.launch(scenario, extra, CAP);
    check_launch(run, &out)
}

fn check_launch(run: &Run, out: &Output) -> Value {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
    run.summary()
}

/// The run with the fault options `extra` and the same run without them, both paced at [`SPEED`], side by
/// side. Returns (baseline run, its summary, fault run, its summary).
fn with_baseline(test: &str, scenario: &Path, extra: &[&str]) -> (Run, Value, Run, Value) {
    let base = Run::new(&format!("{test}-base"));
    let run = Run::new(test);
    let speed = SPEED.to_string();
    let mut args = vec!["--speed", speed.as_str()];
    args.extend_from_slice(extra);
    let (b, f) = std::thread::scope(|s| {
        let b = s.spawn(|| launch_ok(&base, scenario, &["--speed", speed.as_str()]));
        let f = launch_ok(&run, scenario, &args);
        (b.join().expect("baseline thread"), f)
    });
    (base, b, run, f)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// DIR/stats/NAME.json.
fn stats(run: &Run, name: &str) -> Value {
    read_json(&run.dir.join("stats").join(format!("{name}.json")))
}

fn log(run: &Run, name: &str) -> String {
    std::fs::read_to_string(run.dir.join("logs").join(format!("{name}.log"))).unwrap_or_default()
}

/// How many times NAME started and published (one per process instance).
fn starts(run: &Run, name: &str) -> usize {
    log(run, name).lines().filter(|l| l.contains(PUBLISHED_MARK)).count()
}

fn count(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// One row of the nav record.
#[derive(Debug, Clone, Copy)]
struct NavRow {
    seq: u64,
    t_s: f64,
    degraded: bool,
    compensation_id: u64,
    compensated_position_m: f64,
}

/// The nav rows of a run by `seq`, through the typed reader of the nav record (`records::nav_rows`).
fn nav_rows(run: &Run) -> Vec<NavRow> {
    let records = run.dir.join("records");
    let rows = records::nav_rows(&records).unwrap_or_else(|e| panic!("{}: {e}", records.display()));
    rows.iter()
        .map(|r| NavRow {
            seq: r.nav.seq,
            t_s: r.nav.t_s,
            degraded: r.nav.degraded != 0,
            compensation_id: r.nav.compensation_id,
            compensated_position_m: r.compensated_error_position_m(),
        })
        .collect()
}

/// RMS of the compensated position error over the last cycle of the run.
fn final_error_m(run: &Run) -> f64 {
    let rows = nav_rows(run);
    let end = rows.last().expect("nav rows").t_s + 1.0;
    let window: Vec<f64> = rows
        .iter()
        .filter(|r| r.t_s >= end - cycle_s() && r.compensated_position_m.is_finite())
        .map(|r| r.compensated_position_m)
        .collect();
    assert!(window.len() > 100, "only {} nav rows in the last cycle", window.len());
    (window.iter().map(|x| x * x).sum::<f64>() / window.len() as f64).sqrt()
}

/// The final compensated error of `run` within 10% of the baseline's.
fn assert_final_error_close(base: &Run, run: &Run) {
    assert_final_error_within(base, run, 0.10);
}

/// The final compensated error of `run` within `tolerance` (relative) of the baseline's.
fn assert_final_error_within(base: &Run, run: &Run, tolerance: f64) {
    let (b, f) = (final_error_m(base), final_error_m(run));
    eprintln!("final compensated position RMS: {f:.2} m with the fault, {b:.2} m without");
    assert!(
        (f - b).abs() <= tolerance * b,
        "final compensated position RMS {f:.2} m vs {b:.2} m without the fault (more than {:.0}% apart)",
        tolerance * 100.0
    );
}

/// Each cycle's (index, estimate, sigma, compensation, compensation_id) from a summary.
fn cycles(summary: &Value) -> Vec<(u64, Value, Value, Value, u64)> {
    summary["cycles"]
        .as_array()
        .expect("cycles")
        .iter()
        .map(|c| {
            (
                count(&c["index"]),
                c["estimate"].clone(),
                c["sigma"].clone(),
                c["compensation"].clone(),
                count(&c["compensation_id"]),
            )
        })
        .collect()
}

/// The estimates of cycles `range` are the same (bit for bit: JSON numbers are written round-trip) in both.
fn assert_same_estimates(base: &Value, run: &Value, range: std::ops::Range<usize>, why: &str) {
    let (b, f) = (cycles(base), cycles(run));
    assert_eq!(b.len(), f.len(), "cycle counts differ");
    for k in range {
        assert_eq!(b[k].1, f[k].1, "cycle {k}: estimate differs from the run without the fault ({why})");
        assert_eq!(b[k].2, f[k].2, "cycle {k}: sigma differs ({why})");
        assert_eq!(b[k].3, f[k].3, "cycle {k}: compensation differs ({why})");
    }
}

/// The run is complete and no nav sample is missing.
fn assert_complete_nav(summary: &Value, run: &Run) {
    let s = &summary["samples"];
    assert_eq!(summary["complete"], true, "{}", run.logs());
    assert_eq!(count(&s["nav_missing"]), 0, "nav missing: {s}");
    assert_eq!(count(&s["lost"]), 0, "samples lost: {s}");
    assert_eq!(count(&s["raw_gaps"]), 0, "raw gaps at the recorder: {s}");
}

/// Only `name` was restarted (`n` times) and every other process ran as one instance all along.
fn assert_only_restarted(run: &Run, summary: &Value, name: &str, n: usize) {
    let restarts = summary["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), n, "restarts: {restarts:?}");
    assert!(restarts.iter().all(|r| r["process"] == name), "restarts: {restarts:?}");
    for other in PROCESSES {
        let expected = if other == name { n + 1 } else { 1 };
        assert_eq!(starts(run, other), expected, "{other} started {} times\n{}", starts(run, other), log(run, other));
    }
    assert_eq!(count(&summary["recorder_starts"]), 1);
}

/// The injected faults and recoveries of a run (`summary.json` → `faults`).
fn faults(summary: &Value) -> (Vec<Value>, Vec<Value>) {
    let f = &summary["faults"];
    (
        f["injected"].as_array().expect("faults.injected").clone(),
        f["recoveries"].as_array().expect("faults.recoveries").clone(),
    )
}

/// The recovery of fault `index`, which must have recovered.
fn recovery(summary: &Value, index: u64) -> Value {
    let (_, recoveries) = faults(summary);
    let r = recoveries
        .iter()
        .find(|r| r["fault"] == index)
        .unwrap_or_else(|| panic!("no recovery of fault {index}: {recoveries:?}"));
    assert_eq!(r["recovered"], true, "{r}");
    r.clone()
}

fn rejected(stats: &Value, reason: &str) -> u64 {
    stats["rejected"][reason].as_u64().unwrap_or(0)
}

/// SIGKILL sensor-sim mid-run (t = 2700 s): the launcher respawns it and it resumes at the simulated time it
/// had reached (its last checkpoint, at most 100 ms of wall time = 120 samples back, plus scheduling slack:
/// at most 300 samples are published again, not 2700), and the samples published again are rejected as
/// duplicates by the estimator and the compensator (their counters equal the recorder's duplicate count), so
/// the estimator sees exactly the samples of an undisturbed run: the estimates are bit for bit those of the
/// run without the kill. Nothing is lost, nav is complete, the others never stopped, no shared memory is left,
/// the final compensated error is within 10%.
#[test]
fn sigkill_sensor_sim_resumes_where_it_was() {
    let (base, base_summary, run, summary) = with_baseline("kill_sensor", &short(), &["--kill", "sensor-sim@sim=2700"]);
    assert_only_restarted(&run, &summary, "sensor-sim", 1);
    recovery(&summary, 0);
    assert_complete_nav(&summary, &run);
    let replayed = count(&summary["samples"]["raw_duplicates"]);
    assert!(replayed <= 300, "{replayed} samples published again after the restart");
    assert_eq!(count(&summary["samples"]["nav_duplicates"]), 0);
    assert_eq!(rejected(&stats(&run, "estimator"), "out_of_order_or_duplicate"), replayed);
    assert_eq!(rejected(&stats(&run, "compensator"), "out_of_order_or_duplicate"), replayed);
    let second = log(&run, "sensor-sim")
        .lines()
        .filter(|l| l.contains(" publishing "))
        .nth(1)
        .expect("second start")
        .to_string();
    let t: f64 =
        second.split("(t = ").nth(1).and_then(|s| s.split(' ').next()).and_then(|s| s.parse().ok()).expect(&second);
    assert!(t >= 2700.0 - 300.0, "resumed at t = {t} s: {second}");
    assert_same_estimates(&base_summary, &summary, 0..12, "the estimator saw the same samples");
    assert_final_error_close(&base, &run);
}

/// SIGKILL the estimator mid-cycle (t = 2700 s, cycle 4, reduced mode): the respawned estimator restores
/// cycle, mode and cumulative compensation from its checkpoint and publishes its last estimate again (the
/// recorder sees the same estimate, the supervisor an estimate already seen); the open cycle resumes from
/// its mid-cycle checkpoint with the samples after it from raw's history. The compensator never stops: nav is
/// complete, flagged degraded while the estimator is down (no more of those samples than its downtime holds,
/// plus the liveness watcher's lag; possibly none, as the launcher respawns at once).
/// Every cycle, the killed one included, is identical to the undisturbed run; the compensation id never
/// repeats with other values; the final compensated error is within 10%.
#[test]
fn sigkill_estimator_keeps_compensation_and_mode() {
    let (base, base_summary, run, summary) =
        with_baseline("kill_estimator", &short(), &["--kill", "estimator@sim=2700"]);
    assert_only_restarted(&run, &summary, "estimator", 1);
    let r = recovery(&summary, 0);
    assert_complete_nav(&summary, &run);
    let est_log = log(&run, "estimator");
    assert!(est_log.contains("restored from") && est_log.contains("cycle 4, mode"), "{est_log}");
    assert!(est_log.contains("published the estimate of cycle 3"), "{est_log}");
    // The open cycle resumes from the mid-cycle checkpoint and raw's history (tests/tests/estimator_resume.rs):
    // every cycle, the killed one included, is the undisturbed run's.
    assert_same_estimates(&base_summary, &summary, 0..12, "the open cycle resumed without a lost sample");
    assert_eq!(count(&stats(&run, "estimator")["raw_lost_at_restart"]), 0);
    assert_compensation_chain(&summary);
    let degraded = count(&stats(&run, "compensator")["nav_degraded_upstream_down"]);
    let down_s = num(&r["publishing_again_after_s"]);
    // At most its downtime's worth (+ the watcher's lag); none when the respawned instance's node is up before
    // the check noticed the old one gone (the launcher respawns at once).
    assert!(degraded as f64 <= (down_s + WATCHER_LAG_S) * SPEED, "{degraded} nav samples flagged for {down_s} s down");
    assert_final_error_close(&base, &run);
}

/// Every cycle has one estimate; its compensation id is the previous one or the next (no solution keeps it),
/// and one id never stands for two different compensations.
fn assert_compensation_chain(summary: &Value) {
    let c = cycles(summary);
    let mut by_id: BTreeMap<u64, Value> = BTreeMap::new();
    for (k, cycle) in c.iter().enumerate() {
        assert_eq!(cycle.0, k as u64, "cycles out of order");
        if k > 0 {
            let (prev, id) = (c[k - 1].4, cycle.4);
            assert!(id == prev || id == prev + 1, "cycle {k}: compensation id {id} after {prev}");
            if id == prev {
                assert_eq!(cycle.3, c[k - 1].3, "cycle {k}: same id {id}, other compensation");
            }
        }
        if let Some(seen) = by_id.insert(cycle.4, cycle.3.clone()) {
            assert_eq!(seen, cycle.3, "compensation id {} stands for two compensations", cycle.4);
        }
    }
}

/// SIGKILL the supervisor just before a cycle end (t = 2950 s; cycle 4 ends at 3000 s while it is down): the
/// estimator waits at the boundary (it queues raw samples meanwhile), the respawned supervisor restores its
/// test sums, gets the estimate from the service's history and answers it, so the lockstep holds: the switches
/// and every estimate are bit for bit those of the undisturbed run. Nav never stops (flagged degraded, if the liveness check sees it, while
/// the supervisor is down), the others never stopped, the final compensated error is within 10%.
#[test]
fn sigkill_supervisor_keeps_its_tests() {
    let (base, base_summary, run, summary) =
        with_baseline("kill_supervisor", &short(), &["--kill", "supervisor@sim=2950"]);
    assert_only_restarted(&run, &summary, "supervisor", 1);
    let r = recovery(&summary, 0);
    assert_complete_nav(&summary, &run);
    assert!(log(&run, "supervisor").contains("restored from"), "{}", log(&run, "supervisor"));
    assert!(!log(&run, "estimator").contains("no decision on cycle"), "{}", log(&run, "estimator"));
    assert_eq!(switches(&summary), switches(&base_summary));
    assert_same_estimates(&base_summary, &summary, 0..12, "the supervisor's decisions were the same");
    // Flagged degraded for at most its downtime's worth (+ the watcher's lag); none when the respawned
    // instance's node is up before the check noticed the old one gone (the launcher respawns at once).
    let degraded = count(&stats(&run, "compensator")["nav_degraded_upstream_down"]);
    let down_s = num(&r["publishing_again_after_s"]);
    assert!(degraded as f64 <= (down_s + WATCHER_LAG_S) * SPEED, "{degraded} nav samples flagged for {down_s} s down");
    assert_eq!(count(&stats(&run, "estimator")["raw_gaps"]), 0);
    assert_final_error_close(&base, &run);
}

/// SIGKILL the compensator (t = 2700 s): the respawned compensator picks up the latest compensation from the
/// estimate service's history before its first nav sample (so its first samples are compensated with the
/// compensation in force, not degraded). The recorder got every raw sample; the nav samples missing are one
/// contiguous block at the kill, no longer than what the sensor produced between the SIGKILL and the respawned
/// compensator publishing again (+60 samples of slack for the samples it held when killed), and not empty
/// (the launcher respawns at once, but a start takes time). The estimates are bit for bit those of the undisturbed run;
/// the final compensated error is within 10%.
#[test]
fn sigkill_compensator_loses_only_its_downtime() {
    let (base, base_summary, run, summary) =
        with_baseline("kill_compensator", &short(), &["--kill", "compensator@sim=2700"]);
    assert_only_restarted(&run, &summary, "compensator", 1);
    let r = recovery(&summary, 0);
    let s = &summary["samples"];
    assert_eq!(count(&s["raw_gaps"]), 0, "{s}");
    assert_eq!(count(&s["raw_without_nav"]), count(&s["nav_missing"]), "{s}");
    let rows = nav_rows(&run);
    let seqs: BTreeSet<u64> = rows.iter().map(|r| r.seq).collect();
    let missing: Vec<u64> = (0..7200).filter(|k| !seqs.contains(k)).collect();
    assert_eq!(missing.len() as u64, count(&s["nav_missing"]));
    let (first, last) = (*missing.first().expect("some nav missing"), *missing.last().unwrap());
    assert_eq!(
        last - first + 1,
        missing.len() as u64,
        "missing nav not one block: {first}..={last}, {} samples",
        missing.len()
    );
    assert!((2700..2700 + 300).contains(&first), "nav stops at seq {first}, the kill was at t = 2700 s");
    let down_s = num(&r["publishing_again_after_s"]);
    let n = missing.len() as f64;
    assert!(n <= down_s * SPEED + 60.0, "{n} nav samples missing for {down_s} s down");
    assert!(n >= 1.0, "{n} nav samples missing: none, though the compensator was down");
    let before = rows.iter().rev().find(|r| r.seq < first).unwrap();
    let after = rows.iter().find(|r| r.seq > last).unwrap();
    assert!(
        after.compensation_id >= before.compensation_id && !after.degraded,
        "after the restart: {after:?}, before: {before:?}"
    );
    assert_same_estimates(&base_summary, &summary, 0..12, "the estimator never stopped");
    assert_final_error_close(&base, &run);
}

/// SIGKILL the estimator twice in one run (t = 2100 s and 4500 s): two respawns, the first at once, the
/// second after the first backoff step (0 s, then 0.2 s: the first instance ran less than --stable-s), two
/// recoveries; the compensation
/// chain stays consistent, nav complete. Each restart resumes its open cycle from the mid-cycle checkpoint
/// and raw's history, so every estimate is the undisturbed run's and the final compensated error within 10%.
#[test]
fn sigkill_estimator_twice_in_one_run() {
    let (base, base_summary, run, summary) = with_baseline(
        "kill_estimator_twice",
        &short(),
        &["--kill", "estimator@sim=2100", "--kill", "estimator@sim=4500"],
    );
    assert_only_restarted(&run, &summary, "estimator", 2);
    let delays: Vec<f64> = summary["restarts"].as_array().unwrap().iter().map(|r| num(&r["delay_s"])).collect();
    assert_eq!(delays, vec![0.0, 0.2]);
    recovery(&summary, 0);
    recovery(&summary, 1);
    assert_complete_nav(&summary, &run);
    assert_eq!(log(&run, "estimator").matches("restored from").count(), 2);
    assert_compensation_chain(&summary);
    // Each restart resumes its open cycle: nothing of either cycle is lost, every estimate is the undisturbed
    // run's (before mid-cycle checkpoints each kill cost the part of its cycle before it: 24.2 m vs 20.0 m).
    assert_same_estimates(&base_summary, &summary, 0..12, "both open cycles resumed");
    assert_final_error_close(&base, &run);
}

/// SIGKILL the estimator right at a cycle end (as soon as its checkpoint says cycle 4 closed): the checkpoint
/// is written before the estimate is published, so whether the kill fell before or after the publication the
/// restarted estimator has the estimate of cycle 4 and publishes it again. Cycle 4 appears once in the
/// records (the recorder sees the same estimate again), every estimate is the undisturbed run's,
/// one compensation id never means two compensations, and the final compensated error is within 10%.
#[test]
fn sigkill_estimator_exactly_at_a_cycle_end() {
    let (base, base_summary, run, summary) =
        with_baseline("kill_estimator_cycle_end", &short(), &["--kill", "estimator@cycle-end=4"]);
    assert_only_restarted(&run, &summary, "estimator", 1);
    recovery(&summary, 0);
    assert_complete_nav(&summary, &run);
    let (injected, _) = faults(&summary);
    // sensor-sim's progress checkpoint lags up to 100 ms (120 simulated seconds) behind.
    assert!((num(&injected[0]["sim_t_s"]) - 3000.0).abs() <= 150.0, "killed at {}", injected[0]);
    let est_log = log(&run, "estimator");
    assert!(est_log.contains("restored from") && est_log.contains("cycle 5, mode"), "{est_log}");
    assert!(est_log.contains("published the estimate of cycle 4"), "{est_log}");
    let cycles_csv = std::fs::read_to_string(run.dir.join("records/cycles.csv")).unwrap();
    assert_eq!(cycles_csv.lines().filter(|l| l.starts_with("4,")).count(), 1, "{cycles_csv}");
    assert_same_estimates(&base_summary, &summary, 0..12, "the restart resumed at the cycle end");
    assert_compensation_chain(&summary);
    assert_final_error_close(&base, &run);
}

/// SIGSTOP the estimator for 0.6 s at t = 2700 s: 720 samples, 1.2 cycles, fewer than a subscriber's buffer
/// (1024) holds (the margin, 300 samples, is 250 ms of lateness of the SIGCONT). It is not respawned (a stopped process is not dead); after SIGCONT it drains its buffer and
/// catches up, so it loses nothing: no raw gaps, every estimate bit for bit the undisturbed run's, nav
/// complete, the final compensated error within 10%.
#[test]
fn stall_estimator_longer_than_a_cycle_loses_nothing() {
    let (base, base_summary, run, summary) =
        with_baseline("stall_estimator", &short(), &["--stall", "estimator@sim=2700:0.6"]);
    assert_only_restarted(&run, &summary, "estimator", 0);
    let r = recovery(&summary, 0);
    assert!(num(&r["resumed_after_s"]) * SPEED > cycle_s(), "{r}");
    assert_complete_nav(&summary, &run);
    assert_eq!(count(&stats(&run, "estimator")["raw_gaps"]), 0);
    assert_same_estimates(&base_summary, &summary, 0..12, "nothing was lost");
    assert_final_error_close(&base, &run);
}

/// SIGSTOP the estimator for 1.5 s at t = 2700 s (1800 samples, three cycles): the compensator never stops
/// (nav complete) and flags as degraded every nav sample two cycles past the end of the cycle of the last
/// estimate it has (3600 s onward) until the estimator has caught up; the estimator's buffer holds 1024
/// samples, the rest it never sees and counts as gaps: (stall × speed − 1024) ± 120 (0.1 s of wall time
/// for the stall's timing and the sensor's pacing). Every cycle still has an estimate, nothing restarts (the
/// heartbeat timeout is raised to 3 s: this test is about a stall the liveness watch does not act on).
#[test]
fn stall_estimator_three_cycles_flags_nav_degraded_and_counts_the_loss() {
    let run = Run::new("stall_estimator_long");
    let summary = launch_ok(
        &run,
        &short(),
        &["--speed", &SPEED.to_string(), "--stall", "estimator@sim=2700:1.5", "--heartbeat-timeout-s", "3"],
    );
    assert_only_restarted(&run, &summary, "estimator", 0);
    let r = recovery(&summary, 0);
    let (injected, _) = faults(&summary);
    let stalled_at = num(&injected[0]["sim_t_s"]);
    let stall_s = num(&r["resumed_after_s"]);
    assert_complete_nav(&summary, &run);
    assert_eq!(summary["cycles"].as_array().unwrap().len(), 12);
    let gaps = count(&stats(&run, "estimator")["raw_gaps"]) as f64;
    let expected = stall_s * SPEED - STREAM_BUFFER;
    assert!((gaps - expected).abs() <= 120.0, "estimator gaps {gaps}, expected {expected:.0} for a {stall_s} s stall");
    // The last estimate before the stall ends cycle 3 (t1 = 2400 s): stale from 3600 s until the stall ends.
    let stale_from = ((stalled_at / cycle_s()).floor() + 2.0) * cycle_s();
    let resumed_t = stalled_at + stall_s * SPEED;
    let rows = nav_rows(&run);
    let window: Vec<&NavRow> = rows.iter().filter(|r| r.t_s >= stale_from && r.t_s < resumed_t - 120.0).collect();
    assert!(window.len() > 300, "{} nav rows in [{stale_from}, {resumed_t})", window.len());
    assert!(window.iter().all(|r| r.degraded), "nav not flagged degraded while the compensation was two cycles old");
    assert!(
        rows.iter().filter(|r| r.t_s >= 6000.0).all(|r| !r.degraded),
        "still degraded after the estimator caught up"
    );
}

/// `--fault gyro_drift_radps@3600:5e-8` on the no-fault twin of short.toml is the same run as short.toml
/// itself (whose [[fault]] is that step): the estimates are bit for bit equal, the injected drift is listed in summary.json under faults, and the loop handles it
/// as in the supervisor tests: switch to full within two cycles of the fault's cycle, the step re-estimated
/// within 4σ in the first full cycle, back to reduced, the last two cycles' compensated error under twice the
/// fault-free level, the whole run's far under the uncompensated error.
#[test]
fn drift_injected_by_launch_sh_is_detected_and_compensated() {
    let twin_run = Run::new("drift_twin");
    let twin_path =
        write_scenario(&twin_run.dir, "twin.toml", &without_faults(&std::fs::read_to_string(short()).unwrap()));
    let drift_run = Run::new("drift_tool");
    let shipped_run = Run::new("drift_shipped");
    let speed = SPEED.to_string();
    let (twin, drift, shipped) = std::thread::scope(|s| {
        let t = s.spawn(|| launch_ok(&twin_run, &twin_path, &["--speed", &speed]));
        let d = s
            .spawn(|| launch_ok(&drift_run, &twin_path, &["--speed", &speed, "--fault", "gyro_drift_radps@3600:5e-8"]));
        let sh = launch_ok(&shipped_run, &short(), &["--speed", &speed]);
        (t.join().unwrap(), d.join().unwrap(), sh)
    });
    let (injected, _) = faults(&drift);
    assert_eq!(injected.len(), 1, "{injected:?}");
    assert_eq!(
        (injected[0]["kind"].as_str(), injected[0]["param"].as_str(), num(&injected[0]["step"])),
        (Some("drift"), Some("gyro_drift_radps"), 5e-8)
    );
    assert_eq!(drift["scenario_faults"][0]["param"], "gyro_drift_radps");
    assert_same_estimates(&shipped, &drift, 0..12, "the tool's drift is the scenario's [[fault]]");

    let fault_cycle = 6; // 3600 s / 600 s
    let sw = switches(&drift);
    let to_full: Vec<u64> = sw.iter().filter(|s| s.1 == "reduced" && s.2 == "full").map(|s| s.0).collect();
    assert!(to_full.iter().all(|&c| c >= fault_cycle), "switch to full before the drift: {sw:?}");
    let first_full = *to_full.first().unwrap_or_else(|| panic!("never switched to full: {sw:?}"));
    assert!(first_full <= fault_cycle + 2, "drift in cycle {fault_cycle}, full only at {first_full}: {sw:?}");
    assert!(sw.iter().any(|s| s.0 > first_full && s.1 == "full" && s.2 == "reduced"), "never back to reduced: {sw:?}");
    let cycle = &drift["cycles"][first_full as usize];
    let (e, sigma) = (num(&cycle["estimate"]["gyro_drift_radps"]), num(&cycle["sigma"]["gyro_drift_radps"]));
    assert!((e - 5e-8).abs() < 4.0 * sigma, "re-estimated drift step {e} ± {sigma}, injected 5e-8");
    let end = 7200.0;
    let last = compensated_rms_m(&nav_errors(&drift_run.dir), end - 2.0 * cycle_s(), end);
    let level = compensated_rms_m(&nav_errors(&twin_run.dir), end - 2.0 * cycle_s(), end);
    assert!(last <= 2.0 * level, "last two cycles {last:.1} m vs fault-free {level:.1} m");
    let un = num(&drift["nav_error"]["uncompensated"]["position_rms_m"]);
    let comp = num(&drift["nav_error"]["compensated"]["position_rms_m"]);
    assert!(comp * 5.0 < un, "compensated {comp:.1} m vs uncompensated {un:.1} m");
    let _ = twin;
}

/// Spawns `NAME run` for the run directly (no launcher), stderr appended to DIR/logs/NAME.log.
fn spawn_process(run: &Run, name: &str, scenario: &Path, extra: &[&str]) -> Child {
    std::fs::create_dir_all(run.dir.join("logs")).unwrap();
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run.dir.join("logs").join(format!("{name}.log")))
        .unwrap();
    Command::new(bin(name))
        .arg("run")
        .args(extra)
        .env("SELFORG_PREFIX", &run.prefix)
        .env("SELFORG_RUN_DIR", &run.dir)
        .env("SELFORG_SCENARIO", scenario)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {name}: {e}"))
}

/// Waits for `child` at most `cap`; kills it and fails past that.
fn wait_capped(child: &mut Child, name: &str, cap: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > cap {
            let _ = child.kill();
            panic!("{name} exceeded its cap of {cap:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Recorder, estimator, compensator and supervisor for `run`, fed by a `rogue-sensor --every EVERY` instead
/// of sensor-sim; returns the summary and the rogue's report.
fn rogue_pipeline(run: &Run, scenario: &Path, every: u64) -> (Value, Value) {
    let mut consumers: Vec<(&str, Child)> = ["recorder", "estimator", "compensator", "supervisor"]
        .into_iter()
        .map(|n| (n, spawn_process(run, n, scenario, &[])))
        .collect();
    let mut rogue = Command::new(bin("rogue-sensor"));
    rogue.args(["--prefix", &run.prefix, "--every", &every.to_string(), "--scenario"]).arg(scenario);
    let out = run_capped(rogue, Duration::from_secs(60));
    assert!(out.status.success(), "rogue-sensor: {}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_slice(&out.stdout).expect("rogue report");
    let status = wait_capped(&mut consumers[0].1, "recorder", Duration::from_secs(30));
    assert!(status.success(), "recorder: {status}\n{}", run.logs());
    for (name, child) in consumers.iter_mut().skip(1) {
        unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
        let status = wait_capped(child, name, Duration::from_secs(20));
        assert!(status.success(), "{name}: {status}\n{}", run.logs());
    }
    let _ = Command::new(bin("selforg-bus")).args(["release", "--prefix", &run.prefix]).output();
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left: {left:?}");
    (run.summary(), report)
}

/// A rogue raw publisher (the only one: `raw` admits a single publisher, so a rogue can only publish while
/// sensor-sim does not; the test gives it the scenario's samples so the pipeline runs) sends, after every 97th
/// valid sample, a bad one: NaN time, infinite INS indication, NaN meter reading, infinite σ, zero σ, an exact
/// duplicate, an old sample, the last seq again with a later time. The estimator rejects each one, counted
/// under its reason (so many NaN-time, so many non-finite values, …, as the rogue sent) and logged; the
/// compensator publishes no nav for any of them; and every estimate is bit for bit that of the same rogue
/// run without bad samples.
#[test]
fn rogue_raw_publisher_bad_samples_are_rejected_one_by_one_and_change_nothing() {
    let clean_run = Run::new("rogue_clean");
    let bad_run = Run::new("rogue_bad");
    let (clean, bad_summary, report) = std::thread::scope(|s| {
        let c = s.spawn(|| rogue_pipeline(&clean_run, &short(), 0).0);
        let (b, r) = rogue_pipeline(&bad_run, &short(), 97);
        (c.join().unwrap(), b, r)
    });
    let sent = |kind: &str| report["bad"][kind].as_u64().unwrap_or(0);
    let total: u64 = report["bad"].as_object().unwrap().values().map(count).sum();
    assert!(total >= 70 && report["bad"].as_object().unwrap().len() == 8, "{report}");
    assert_eq!(count(&report["valid"]), 7200);

    let est = stats(&bad_run, "estimator");
    assert_eq!(rejected(&est, "non_finite_time"), sent("nan_time"), "{est}");
    assert_eq!(rejected(&est, "non_finite_value"), sent("inf_ins") + sent("nan_meter"), "{est}");
    assert_eq!(rejected(&est, "non_finite_sigma"), sent("inf_sigma"), "{est}");
    assert_eq!(rejected(&est, "non_positive_sigma"), sent("zero_sigma"), "{est}");
    assert_eq!(
        rejected(&est, "out_of_order_or_duplicate"),
        sent("duplicate") + sent("old") + sent("same_seq_later_time"),
        "{est}"
    );
    assert_eq!(count(&est["epochs_accepted"]), 7200, "{est}");
    let est_log = log(&bad_run, "estimator");
    for reason in
        ["non_finite_time", "non_finite_value", "non_finite_sigma", "non_positive_sigma", "out_of_order_or_duplicate"]
    {
        assert!(
            est_log.contains(&format!("rejected sample ({reason}, 1 so far): sample seq ")),
            "no log line for {reason}:\n{est_log}"
        );
    }
    let comp = stats(&bad_run, "compensator");
    let comp_rejected: u64 = comp["rejected"].as_object().unwrap().values().map(count).sum();
    assert_eq!(comp_rejected, total, "{comp}");
    assert_eq!(count(&comp["nav_published"]), 7200, "{comp}");
    assert_eq!(count(&bad_summary["samples"]["nav_duplicates"]), 0);
    assert_eq!(count(&bad_summary["samples"]["raw_duplicates"]), total);
    assert_eq!(bad_summary["complete"], true);
    assert_same_estimates(&clean, &bad_summary, 0..12, "bad samples must not change the estimate");
}

fn wait_for(what: &str, cap: Duration, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < cap, "{what} within {cap:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Starts launch.sh in the background (its own process group); `finish` waits for it with a cap.
struct Background {
    child: Child,
}

impl Background {
    fn launch(run: &Run, scenario: &Path, extra: &[&str]) -> Background {
        Background::launch_with(run, scenario, extra, bin_dir())
    }

    /// With the binaries of `bins` (`SELFORG_BIN_DIR`).
    fn launch_with(run: &Run, scenario: &Path, extra: &[&str], bins: &Path) -> Background {
        use std::os::unix::process::CommandExt;
        bin_dir();
        let mut cmd = Command::new(root().join("launch.sh"));
        cmd.args(["--no-build", "--scenario"])
            .arg(scenario)
            .arg("--out")
            .arg(&run.dir)
            .args(["--prefix", &run.prefix])
            .args(extra);
        cmd.env("SELFORG_BIN_DIR", bins).process_group(0).stdout(Stdio::piped()).stderr(Stdio::piped());
        Background { child: cmd.spawn().expect("spawn launch.sh") }
    }

    fn finish(self, cap: Duration) -> Output {
        let pid = self.child.id() as i32;
        let (tx, rx) = std::sync::mpsc::channel();
        let child = self.child;
        std::thread::spawn(move || {
            let _ = tx.send(child.wait_with_output());
        });
        match rx.recv_timeout(cap) {
            Ok(out) => out.expect("wait launch.sh"),
            Err(_) => {
                unsafe { libc::kill(-pid, libc::SIGINT) };
                std::thread::sleep(Duration::from_secs(12));
                unsafe { libc::kill(-pid, libc::SIGKILL) };
                panic!("launch.sh exceeded its cap of {cap:?}");
            }
        }
    }
}

/// A second sensor-sim started by mistake under the same prefix and run directory, while the pipeline runs,
/// is refused: it exits with code 2 and an error naming the raw service and sensor-sim, publishes nothing
/// and writes nothing. The run is unaffected: one sensor instance, no duplicates, complete.
#[test]
fn a_second_sensor_sim_is_refused_not_mixed_in() {
    let run = Run::new("second_sensor_sim");
    let launched = Background::launch(&run, &short(), &["--speed", &SPEED.to_string()]);
    wait_for("sensor-sim publishing", Duration::from_secs(30), || log(&run, "sensor-sim").contains(PUBLISHED_MARK));
    std::thread::sleep(Duration::from_millis(500));
    let mut second = Command::new(bin("sensor-sim"));
    second
        .arg("run")
        .env("SELFORG_PREFIX", &run.prefix)
        .env("SELFORG_RUN_DIR", &run.dir)
        .env("SELFORG_SCENARIO", run.dir.join("scenario.toml"));
    let out = run_capped(second, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("a publisher for 'selforg/raw' already exists") && err.contains("sensor-sim"), "{err}");
    assert!(!err.contains(PUBLISHED_MARK), "{err}");
    let summary = check_launch(&run, &launched.finish(CAP));
    assert_complete_nav(&summary, &run);
    assert_eq!(count(&summary["samples"]["raw_duplicates"]), 0);
    assert_eq!(count(&stats(&run, "estimator")["sensor_instances"]), 1);
    assert_only_restarted(&run, &summary, "sensor-sim", 0);
}

/// CPU time (user + system) of a process so far, in seconds.
fn cpu_s(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("stat");
    let after = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = after.split(' ').collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap(); // utime, stime
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

/// With respawning off, SIGKILL sensor-sim at t = 2400 s and leave it down for 1.5 s: meanwhile estimator,
/// compensator, supervisor and recorder block (each under 5% of a core: they only wake for their periodic
/// ticks; a spinning process would take 100%), and none of them exits. Then sensor-sim is started again by
/// hand with the same run directory: it cleans up what the killed one left in shared memory, resumes from its
/// checkpoint (not from zero), the others resume, and the run completes with every nav sample.
#[test]
fn with_the_sensor_down_the_others_wait_without_spinning_and_resume() {
    let run = Run::new("sensor_down");
    let launched = Background::launch(
        &run,
        &short(),
        &["--speed", &SPEED.to_string(), "--no-respawn", "--kill", "sensor-sim@sim=2400"],
    );
    wait_for("the kill", Duration::from_secs(40), || {
        std::fs::read_to_string(run.dir.join("faults.jsonl")).unwrap_or_default().contains("\"kill\"")
    });
    std::thread::sleep(Duration::from_millis(200));
    let pids: Vec<(&str, u32)> = ["estimator", "compensator", "supervisor", "recorder"]
        .into_iter()
        .map(|n| (n, std::fs::read_to_string(run.dir.join(format!("pids/{n}.pid"))).unwrap().trim().parse().unwrap()))
        .collect();
    let before: Vec<f64> = pids.iter().map(|&(_, p)| cpu_s(p)).collect();
    let window = Duration::from_millis(1500);
    std::thread::sleep(window);
    for (k, &(name, pid)) in pids.iter().enumerate() {
        let used = cpu_s(pid) - before[k];
        assert!(
            used < 0.05 * window.as_secs_f64(),
            "{name} used {used:.3} s of CPU in {window:?} while the sensor was down"
        );
    }
    assert!(!run.dir.join("pids/sensor-sim.pid").exists(), "respawned despite --no-respawn");
    let mut sensor =
        spawn_process(&run, "sensor-sim", &run.dir.join("scenario.toml"), &["--speed", &SPEED.to_string()]);
    let status = wait_capped(&mut sensor, "sensor-sim", Duration::from_secs(60));
    assert!(status.success(), "hand-started sensor-sim: {status}\n{}", log(&run, "sensor-sim"));
    let summary = check_launch(&run, &launched.finish(CAP));
    assert_complete_nav(&summary, &run);
    let sensor_log = log(&run, "sensor-sim");
    assert!(sensor_log.contains("removed the stale resources of 1 dead process"), "{sensor_log}");
    let resumed = sensor_log.lines().filter(|l| l.contains(" publishing ")).nth(1).expect("second start").to_string();
    assert!(!resumed.contains("from seq 0 "), "{resumed}");
    for name in ["estimator", "compensator", "supervisor"] {
        assert_eq!(starts(&run, name), 1, "{name} restarted");
    }
    let (_, recoveries) = faults(&summary);
    assert_eq!(recoveries[0]["recovered"], false, "{recoveries:?}");
}

/// `--max-restarts 1` and two SIGKILLs of the compensator (t = 2400 s and 4800 s): the first is respawned and
/// recovers, the second is not (launch.sh says why, the recovery says "not respawned"); the run still ends
/// (the recorder gives up on the missing nav after its grace period), with one restart listed, nav missing
/// from the second kill on, and nothing left in shared memory (launch.sh cleans up after the dead process).
#[test]
fn respawn_stops_at_max_restarts() {
    let run = Run::new("max_restarts");
    let speed = SPEED.to_string();
    let out = run.launch(
        &short(),
        &["--speed", &speed, "--max-restarts", "1", "--kill", "compensator@sim=2400", "--kill", "compensator@sim=4800"],
        CAP,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    let summary = check_launch(&run, &out);
    assert!(
        stderr.contains("compensator exited with code 137; not respawned: 1 restarts already (--max-restarts 1)"),
        "{stderr}"
    );
    assert_eq!(summary["restarts"].as_array().unwrap().len(), 1);
    recovery(&summary, 0);
    let (_, recoveries) = faults(&summary);
    let second = recoveries.iter().find(|r| r["fault"] == 1).expect("recovery entry of the second kill");
    assert_eq!(second["recovered"], false, "{second}");
    assert!(second["why"].as_str().unwrap().contains("--max-restarts 1"), "{second}");
    assert_eq!(summary["complete"], false);
    let missing = count(&summary["samples"]["nav_missing"]);
    assert!((7200 - 4800 - 150..7200 - 4800 + 600).contains(&missing), "{missing} nav samples missing");
}

/// A process that ignores SIGINT and SIGTERM (a stand-in supervisor: a shell loop with both signals ignored)
/// does not hang the launcher: at the end of the run it sends SIGINT to every process, then SIGTERM to those
/// still running 5 s later, then SIGKILL 5 s after that; the stand-in is gone, the real processes exited on
/// SIGINT (they log "stopped"), and nothing is left in shared memory. (Without a supervisor the estimator waits 2 s for the first
/// decision, then goes on without waiting, so the run itself completes.)
#[test]
fn shutdown_escalates_int_term_kill() {
    let run = Run::new("escalation");
    let bins = run.dir.join("bin");
    std::fs::create_dir_all(&bins).unwrap();
    for name in ["recorder", "estimator", "compensator", "sensor-sim", "selforg-bus"] {
        std::os::unix::fs::symlink(bin(name), bins.join(name)).unwrap();
    }
    let stubborn = bins.join("supervisor");
    std::fs::write(&stubborn, "#!/bin/sh\ntrap '' INT TERM\nwhile :; do sleep 0.2; done\n").unwrap();
    std::fs::set_permissions(&stubborn, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let out_dir = run.dir.join("out");
    let inner = Run { prefix: run.prefix.clone(), dir: out_dir.clone() };
    let launched = Background::launch_with(&inner, &short(), &[], &bins);
    let pid_file = out_dir.join("pids/supervisor.pid");
    wait_for("the stand-in supervisor", Duration::from_secs(30), || pid_file.exists());
    let pid: u32 = std::fs::read_to_string(&pid_file).unwrap().trim().parse().unwrap();
    let started = Instant::now();
    let out = launched.finish(CAP);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let summary = check_launch(&inner, &out);
    assert_eq!(summary["complete"], true);
    assert!(stderr.contains("still running after SIGINT: supervisor; sending SIGTERM"), "{stderr}");
    assert!(stderr.contains("still running after SIGTERM: supervisor; sending SIGKILL"), "{stderr}");
    assert!(started.elapsed() >= Duration::from_secs(10), "escalated after {:?}", started.elapsed());
    assert!(!Path::new(&format!("/proc/{pid}")).exists(), "the stand-in (pid {pid}) survived");
    // (The recorder ended by itself: the run was complete.)
    for name in ["estimator", "compensator"] {
        assert!(log(&inner, name).contains("stopped"), "{name} did not stop on SIGINT:\n{}", log(&inner, name));
    }
}

/// The recorder killed twice: each kill injected and its recovery timed (the recorder's status file says when
/// it records again), and a kill whose time never comes is said and listed in `faults.json` `not_injected`.
#[test]
fn sigkill_recorder_twice_each_recovered_and_a_kill_never_due_is_listed() {
    let run = Run::new("kill_recorder_twice");
    let speed = SPEED.to_string();
    let out = run.launch(
        &short(),
        &[
            "--speed",
            &speed,
            "--kill",
            "recorder@sim=1800",
            "--kill",
            "recorder@sim=4800",
            "--kill",
            "estimator@sim=99999",
        ],
        CAP,
    );
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    let faults = records::launcher::read_faults(&run.dir.join(records::launcher::FAULTS_JSON)).unwrap();
    let recorder: Vec<_> = faults.recoveries.iter().filter(|r| r.process == "recorder").collect();
    assert_eq!(recorder.len(), 2, "{:?}", faults.recoveries);
    assert!(recorder.iter().all(|r| r.recovered && r.publishing_again_after_s.is_some()), "{recorder:?}");
    assert_eq!(faults.not_injected.len(), 1, "{:?}", faults.not_injected);
    let never = &faults.not_injected[0];
    assert_eq!((never.process.as_str(), never.kind.as_str(), never.at.as_str()), ("estimator", "kill", "sim=99999"));
    assert!(stderr.contains("was never injected: the run ended before its time came"), "{stderr}");
    assert!(run.leftovers().is_empty());
}
