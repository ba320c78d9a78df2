//! Heartbeats and stall detection with the real binaries through the launcher (`launch.sh`): a SIGSTOP
//! (`--stall`) longer than the heartbeat timeout is reported within the timeout, nav is flagged degraded while
//! the stalled estimator is down, and by policy the process is restarted (default) or only reported and its
//! recovery recorded; a SIGSTOP shorter than the timeout is not reported.
//!
//! Runs: `short.toml` (2 h at 1 Hz, 600 s cycles) paced at 600 simulated seconds per wall second (12 s of wall
//! time, a cycle per second), the heartbeat timeout 1 s for every process (`--heartbeat-timeout-s 1`: its
//! writer looks every 50 ms). The stall starts right after the estimator closed cycle 3 (t = 2400 s), so the last
//! estimate it published ends at 2400 s and the compensation becomes two cycles old — which flags nav
//! degraded by itself — only at 3600 s, 2 s of wall time after the stop: nav flagged degraded between the
//! report (≤ 1 s after the stop) and 3600 s is the heartbeat's doing alone.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tests::*;

/// Simulated seconds per wall second.
const SPEED: f64 = 600.0;
/// The heartbeat timeout given to every process [s].
const TIMEOUT_S: f64 = 1.0;
/// How late the launcher may report a stall beyond the timeout: its timer's wake-up on this loaded 2-vCPU
/// VM (measured: a few ms; the bound leaves room for a machine stall).
const GRANULARITY_S: f64 = 0.1;
/// How often a process's heartbeat writer looks at its loop (`runtime::heartbeat::look_every`) [s].
const LOOK_S: f64 = 0.05;
/// The longest a waiting loop goes between two beats (a `protocol::Waiter` block) [s].
const GAP_S: f64 = 0.2;
/// The compensator's upstream check period (`compensator::upstream::CHECK_EVERY`) [s].
const CHECK_EVERY_S: f64 = 0.05;
/// The cycle whose end starts the stall, and when that cycle ends [s].
const STALL_AFTER_CYCLE: u64 = 3;
const CYCLE_S: f64 = 600.0;
const CAP: Duration = Duration::from_secs(120);

fn short() -> PathBuf {
    scenario("short.toml")
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// launch.sh paced at [`SPEED`] with the heartbeat timeout [`TIMEOUT_S`] and `extra`; it must succeed, leave
/// nothing in shared memory and complete the run. Returns (summary, the launcher's stderr, DIR/faults.json,
/// the final one: stalls recovered after the recorder wrote the summary are there).
fn launch(run: &Run, extra: &[&str]) -> (Value, String, Value) {
    let (speed, timeout) = (SPEED.to_string(), TIMEOUT_S.to_string());
    let mut args = vec!["--speed", speed.as_str(), "--heartbeat-timeout-s", timeout.as_str(), "--progress", "never"];
    args.extend_from_slice(extra);
    let out = run.launch(&short(), &args, CAP);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
    let summary = run.summary();
    assert_eq!(summary["complete"], true, "{stderr}\n{}", run.logs());
    assert_eq!(summary["cycles"].as_array().expect("cycles").len(), 12, "every cycle has an estimate");
    (summary, stderr, read_json(&run.dir.join("faults.json")))
}

fn stalls(faults: &Value) -> Vec<Value> {
    faults["stalled"].as_array().expect("faults.json has 'stalled'").clone()
}

fn stats(run: &Run, name: &str) -> Value {
    read_json(&run.dir.join("stats").join(format!("{name}.json")))
}

/// The one stall reported, which must be the estimator's injected one (fault 0), reported within the
/// timeout of the SIGSTOP, and after at least the timeout without a beat.
fn the_estimator_stall(faults: &Value, stderr: &str) -> Value {
    let all = stalls(faults);
    assert_eq!(all.len(), 1, "exactly one stall reported: {all:#?}\n{stderr}");
    let s = all[0].clone();
    assert_eq!((s["process"].as_str(), s["fault"].as_u64()), (Some("estimator"), Some(0)), "{s}");
    let delay = num(&s["stopped_to_reported_s"]);
    // The file's last beat before the SIGSTOP is a lower bound at most a Waiter block + two looks old
    // (`runtime::heartbeat`).
    assert!(
        (TIMEOUT_S - GAP_S - 2.0 * LOOK_S - 0.05..=TIMEOUT_S + GRANULARITY_S).contains(&delay),
        "SIGSTOP → reported {delay} s, timeout {TIMEOUT_S} s: {s}"
    );
    let silent = num(&s["no_heartbeat_s"]);
    assert!(
        (TIMEOUT_S..=TIMEOUT_S + GRANULARITY_S).contains(&silent),
        "no heartbeat for {silent} s at the report: {s}"
    );
    assert_eq!(num(&s["timeout_s"]), TIMEOUT_S);
    assert!(s["beats"].as_u64().unwrap() > 0, "{s}");
    assert!(stderr.contains("selforg: estimator stalled: no heartbeat for 1.0"), "{stderr}");
    s
}

/// `--on-stall report`, a 2.5 s SIGSTOP of the estimator: reported within the timeout, not restarted; nav
/// flagged degraded from the report (+ the compensator's 50 ms check) on — before the compensation is two
/// cycles old — and counted as degraded for a stall; recovered when it beats again after the SIGCONT.
#[test]
fn stall_longer_than_the_timeout_reported_nav_degraded_recovered() {
    let run = Run::new("liveness_report");
    let stall = format!("estimator@cycle-end={STALL_AFTER_CYCLE}:2.5");
    let (summary, stderr, faults) = launch(&run, &["--on-stall", "report", "--stall", &stall]);
    let s = the_estimator_stall(&faults, &stderr);
    assert_eq!(s["action"], "report", "{s}");
    assert!(summary["restarts"].as_array().unwrap().is_empty(), "nothing restarted: {}", summary["restarts"]);
    // Recovered: the same instance beats again after the SIGCONT.
    assert_eq!(s["recovered"], true, "{s}");
    assert_eq!(s["beating_pid"], s["pid"], "{s}");
    let (delay, stall_s) = (num(&s["stopped_to_reported_s"]), 2.5);
    let again = num(&s["beating_again_after_s"]);
    assert!(
        (again - (stall_s - delay)).abs() < 0.35,
        "beating again {again} s after the report, {delay} s after a {stall_s} s stall: {s}"
    );
    let silent = num(&s["stalled_s"]);
    assert!(
        (stall_s - 0.1..=stall_s + 2.0 * GAP_S + 3.0 * LOOK_S + 0.1).contains(&silent),
        "{silent} s without a heartbeat for a {stall_s} s SIGSTOP: {s}"
    );
    let resumed = faults["recoveries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["fault"] == 0)
        .cloned()
        .expect("the SIGCONT's recovery");
    assert!((num(&resumed["resumed_after_s"]) - stall_s).abs() < 0.2, "{resumed}");
    // The summary (written at the end of the run) has the stall too.
    assert_eq!(summary["faults"]["stalled"][0]["process"], "estimator", "{}", summary["faults"]);

    // Nav: degraded from the report on, where the compensation alone would not flag it yet.
    let injected = &faults["injected"][0];
    let stopped_t = num(&injected["sim_t_s"]);
    let stale_from = (STALL_AFTER_CYCLE + 3) as f64 * CYCLE_S;
    assert!(
        stopped_t >= (STALL_AFTER_CYCLE + 1) as f64 * CYCLE_S - 1.0 && stopped_t < stale_from - 700.0,
        "stopped at t = {stopped_t} s"
    );
    // sensor-sim's progress (sim_t_s) lags up to 100 ms of wall time behind.
    let flagged_from = stopped_t + 0.1 * SPEED + (delay + CHECK_EVERY_S + 0.05) * SPEED;
    let rows = records::nav_rows(&run.dir.join("records")).expect("nav record");
    let window: Vec<_> = rows.iter().filter(|r| r.nav.t_s >= flagged_from && r.nav.t_s < stale_from).collect();
    assert!(window.len() > 150, "{} nav rows in [{flagged_from}, {stale_from})", window.len());
    let clean: Vec<f64> = window.iter().filter(|r| r.nav.degraded == 0).map(|r| r.nav.t_s).collect();
    assert!(
        clean.is_empty(),
        "nav not flagged degraded while the estimator was stalled: t = {:?}…",
        &clean[..clean.len().min(5)]
    );
    let before: Vec<_> = rows.iter().filter(|r| r.nav.t_s > 700.0 && r.nav.t_s < stopped_t).collect();
    assert!(before.iter().all(|r| r.nav.degraded == 0), "degraded before the stall");
    // Counted: the stall's share of the degraded nav, from the report (+ the compensator's check) to the
    // first beat after the SIGCONT that the file shows (the writer credits beats again one or two periods
    // after its process continues: `runtime::heartbeat`).
    let c = stats(&run, "compensator");
    let by_stall = c["nav_degraded_upstream_stalled"].as_u64().expect("nav_degraded_upstream_stalled") as f64;
    let (low, high) = (
        (stall_s - delay - CHECK_EVERY_S - 0.1) * SPEED,
        (stall_s - delay + GAP_S + 2.0 * LOOK_S + CHECK_EVERY_S + 0.1) * SPEED,
    );
    assert!(
        (low..=high).contains(&by_stall),
        "nav degraded for a stall: {by_stall}, expected {low:.0}..{high:.0}: {c}"
    );
}

/// The default policy (`on_stall = "restart"`), a 3 s SIGSTOP: reported within the timeout, SIGKILLed and
/// respawned at once by the restart policy (the restart's cause says why); the stall's recovery is the new
/// instance beating (and, as for a kill, publishing) again; the run completes with every cycle.
#[test]
fn stall_longer_than_the_timeout_restarted_by_default() {
    let run = Run::new("liveness_restart");
    let stall = format!("estimator@cycle-end={STALL_AFTER_CYCLE}:3");
    let (summary, stderr, faults) = launch(&run, &["--stall", &stall]);
    let s = the_estimator_stall(&faults, &stderr);
    assert_eq!(s["action"], "restart", "{s}");
    assert_eq!(s["recovered"], true, "{s}");
    assert_ne!(s["beating_pid"], s["pid"], "a new instance beats: {s}");
    assert!(num(&s["beating_again_after_s"]) < 2.0, "{s}");
    let restarts = summary["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert_eq!(
        (restarts[0]["process"].as_str(), restarts[0]["exit_code"].as_i64()),
        (Some("estimator"), Some(137)),
        "{restarts:?}"
    );
    assert!(
        restarts[0]["cause"].as_str().is_some_and(|c| c.starts_with("stalled: no heartbeat for 1.0")),
        "{restarts:?}"
    );
    let r = faults["recoveries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["fault"] == 0)
        .cloned()
        .expect("the stall's recovery");
    assert_eq!(r["recovered"], true, "{r}");
    assert!(r.get("resumed_after_s").is_none(), "no SIGCONT to a killed process: {r}");
    assert!(num(&r["publishing_again_after_s"]) < 2.0, "{r}");
    assert!(stderr.contains("SIGKILL, to be respawned (on_stall = restart)"), "{stderr}");
}

/// A 0.3 s SIGSTOP, under the 1 s timeout by more than the heartbeat's worst-case slack (2 Waiter blocks + 3
/// looks = 0.55 s): no stall reported, nothing restarted, the SIGCONT recorded.
#[test]
fn stall_shorter_than_the_timeout_not_reported() {
    let run = Run::new("liveness_short");
    let stall = format!("estimator@cycle-end={STALL_AFTER_CYCLE}:0.3");
    let (summary, stderr, faults) = launch(&run, &["--stall", &stall]);
    assert!(stalls(&faults).is_empty(), "{:#?}\n{stderr}", stalls(&faults));
    assert!(summary["restarts"].as_array().unwrap().is_empty(), "{}", summary["restarts"]);
    let r = faults["recoveries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["fault"] == 0)
        .cloned()
        .expect("the SIGCONT's recovery");
    assert!((num(&r["resumed_after_s"]) - 0.3).abs() < 0.2, "{r}");
    assert!(!stderr.contains("stalled"), "{stderr}");
    assert_eq!(stats(&run, "compensator")["nav_degraded_upstream_stalled"], 0);
}
