//! A paced run whose last raw samples never reach a consumer still ends: once the source says it has sent the
//! run to its end (`runtime::SensorStatus::finished`), the estimator closes the final cycle with the samples
//! it has and the recorder stops waiting for samples that will not come; the loss is counted.
//!
//! `short.toml` (2 h at 1 Hz in 600 s cycles, 7200 samples) paced at 1200 simulated seconds per wall second;
//! the estimator (or the recorder) is SIGSTOPped at t ≈ 5700 s for 1.5 s of wall time (1800 simulated seconds: past the run's
//! end). Its raw buffer holds 1024 samples; a paced sensor drops what does not fit, so the estimator gets the
//! samples up to t ≈ 6724–6844 s and never the run's last 350–480 (the SIGSTOP lands up to 120 simulated
//! seconds after T). The heartbeat timeout is raised to 3 s so that the stall is not acted on.

use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};
use tests::*;

const SPEED: &str = "1200";
/// Hard cap of the run (a paced short run takes 6–9 s; a run that does not end waits for the caps).
const CAP: Duration = Duration::from_secs(60);
/// The run must end within this wall time, well below the recorder's idle timeout (120 s).
const ENDS_WITHIN: Duration = Duration::from_secs(40);
const SAMPLES: u64 = 7200;
const CYCLES: usize = 12;

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn count(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// The estimator's log line about the missing tail: (last seq of the run, samples missing, last seq seen).
fn tail_line(log: &str) -> Option<(u64, u64, u64)> {
    let line = log.lines().find(|l| l.contains("never arrived"))?;
    let after = |key: &str| -> Option<u64> {
        let rest = &line[line.find(key)? + key.len()..];
        rest.chars().take_while(char::is_ascii_digit).collect::<String>().parse().ok()
    };
    Some((after("(seq ")?, after("end and ")?, after("samples after seq ")?))
}

/// The run ends normally (exit 0, `complete`, every cycle estimated, the last one solved); the estimator's
/// `raw_gaps` is exactly the samples it did not receive, the run's last ones among them, as its log line says;
/// the recorder, which got everything, counts nothing lost.
#[test]
fn last_samples_lost_by_the_estimator_still_end_the_run() {
    let run = Run::new("tail_loss");
    let started = Instant::now();
    let out = run.launch(
        &scenario("short.toml"),
        &["--speed", SPEED, "--stall", "estimator@sim=5700:1.5", "--heartbeat-timeout-s", "3"],
        CAP,
    );
    let wall = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    assert!(wall < ENDS_WITHIN, "the run took {wall:?}\n{}", run.logs());
    run.assert_no_leftovers();

    let summary = run.typed_summary();
    assert!(summary.complete, "end {:?}\n{}", summary.end, run.logs());
    assert_eq!(summary.cycles.len(), CYCLES, "{}", run.logs());
    let last = summary.cycles.last().unwrap();
    assert_eq!(last.index, CYCLES as u64 - 1);
    assert!(last.rank > 0 && last.n_measurements > 0, "the last cycle was solved with what arrived: {last:?}");
    assert!(summary.restarts.is_empty(), "nothing restarts: {:?}", summary.restarts);

    let estimator = read_json(&run.dir.join("stats/estimator.json"));
    let (received, gaps) = (count(&estimator["raw_received"]), count(&estimator["raw_gaps"]));
    assert!(gaps > 0, "the stall lost samples to the estimator: {estimator}");
    assert_eq!(received + gaps, SAMPLES, "raw_gaps counts exactly what it did not receive: {estimator}");
    let log = std::fs::read_to_string(run.dir.join("logs/estimator.log")).unwrap_or_default();
    let (run_last, missing, last_seen) =
        tail_line(&log).unwrap_or_else(|| panic!("no log line about the missing tail\n{log}"));
    assert_eq!(run_last, SAMPLES - 1);
    assert_eq!(missing, SAMPLES - 1 - last_seen, "{log}");
    assert!(missing > 0 && missing <= gaps, "missing {missing} of gaps {gaps}");

    let samples = serde_json::to_value(summary.samples).unwrap();
    assert_eq!(count(&samples["raw"]), SAMPLES, "the recorder got every raw sample: {samples}");
    assert_eq!(count(&samples["lost"]), 0, "{samples}");
    assert_eq!(count(&samples["nav_missing"]), 0, "{samples}");
}

/// The same stall on the recorder: its raw and nav buffers lose the run's last samples, so it never sees the
/// last `seq`. It learns from the source's status that the run was sent to its end and ends after its grace
/// period (not its idle timeout of 120 s), with a summary that says what it missed: not complete, the
/// samples it never got as `nav_missing`, every cycle estimated (the estimator saw everything).
#[test]
fn last_samples_lost_by_the_recorder_end_the_run_at_its_grace_period() {
    let run = Run::new("tail_loss_recorder");
    let started = Instant::now();
    let out = run.launch(
        &scenario("short.toml"),
        &["--speed", SPEED, "--stall", "recorder@sim=5700:1.5", "--heartbeat-timeout-s", "3"],
        CAP,
    );
    let wall = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "launch.sh failed: {stderr}\n{}", run.logs());
    assert!(wall < ENDS_WITHIN, "the run took {wall:?}\n{}", run.logs());
    run.assert_no_leftovers();

    let summary = run.typed_summary();
    assert!(!summary.complete);
    assert_eq!(summary.end, records::summary::EndReason::GraceTimeout, "{}", run.logs());
    assert_eq!(summary.cycles.len(), CYCLES, "{}", run.logs());
    let samples = serde_json::to_value(summary.samples).unwrap();
    let nav_missing = count(&samples["nav_missing"]);
    assert!(nav_missing > 0, "{samples}");
    assert_eq!(count(&samples["nav"]) - count(&samples["nav_duplicates"]) + nav_missing, SAMPLES, "{samples}");
    let log = std::fs::read_to_string(run.dir.join("logs/recorder.log")).unwrap_or_default();
    assert!(log.contains("the source has sent the run to its end"), "{log}");
}
