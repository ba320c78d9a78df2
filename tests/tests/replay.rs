//! A recorded raw stream as the source: a short run records every raw sample (`[record] raw = "all"`), then
//! `pipelines/replay.toml` (no sensor-sim: `sensor-sim replay` publishes the record, no truth; the recorder runs
//! with `--no-truth`) runs the estimator, supervisor, compensator and recorder on it through the launcher. The
//! replayed run must compute the original's estimates, σ, compensations, switches and nav solution (to 1e-9
//! relative), lose nothing, and summarize without errors against truth; so must a replay killed (SIGKILL) and
//! respawned in the middle.

use scenario::RunKey;
use std::path::Path;
use std::process::Command;
use std::time::Duration;
use tests::*;

const CAP: Duration = Duration::from_secs(120);

fn assert_clean(run: &Run) {
    let left = run.leftovers();
    assert!(left.is_empty(), "shared memory left for prefix {}: {left:?}", run.prefix);
}

/// `a` and `b` equal to 1e-9 relative (of the larger magnitude; exact zeros equal).
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// Every number of two JSON objects of numbers (estimate, sigma, compensation by name) equal to 1e-9 relative.
fn assert_numbers_close(what: &str, a: &serde_json::Value, b: &serde_json::Value) {
    let (a, b) = (a.as_object().expect(what), b.as_object().expect(what));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "{what}: the same parameters");
    for (name, x) in a {
        let (x, y) = (x.as_f64().unwrap(), b[name].as_f64().unwrap());
        assert!(close(x, y), "{what}.{name}: original {x:e}, replayed {y:e}");
    }
}

/// `launch.sh --pipeline pipelines/replay.toml` plus `extra`, with the record given by SELFORG_REPLAY_RECORD.
fn launch_replay(run: &Run, scenario: &Path, records: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = Command::new(root().join("launch.sh"));
    cmd.args(["--no-build", "--pipeline"]).arg(root().join("pipelines/replay.toml"));
    cmd.arg("--scenario").arg(scenario).arg("--out").arg(&run.dir).args(["--prefix", &run.prefix]).args(extra);
    cmd.env("SELFORG_BIN_DIR", bin_dir()).env("SELFORG_REPLAY_RECORD", records);
    run_capped(cmd, CAP)
}

#[test]
fn a_replayed_record_gives_the_original_estimates_without_truth() {
    // The original: scenarios/short.toml (12 cycles, a gyro step at 1 h: switches both ways) with a raw record.
    let original = Run::new("replay_original");
    let text = std::fs::read_to_string(scenario("short.toml")).unwrap() + "\n[record]\nraw = \"all\"\n";
    let path = write_scenario(&original.dir, "original.toml", &text);
    let out = original.launch(&path, &[], CAP);
    assert!(out.status.success(), "original: {}\n{}", String::from_utf8_lossy(&out.stderr), original.logs());
    let a = original.summary();
    assert_eq!(a["complete"], true, "{}", original.logs());
    let n = a["expected"]["samples"].as_u64().unwrap();
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(original.dir.join("stats/recorder.json")).unwrap()).unwrap();
    assert_eq!(stats["raw_rows_written"].as_u64(), Some(n), "every raw sample recorded: {stats:#}");
    let records = original.dir.join("records");
    let raw_file = records.join("raw-000.arrow");
    let bytes = std::fs::metadata(&raw_file).unwrap().len();
    eprintln!("raw record: {n} samples, {bytes} B ({:.1} B per sample)", bytes as f64 / n as f64);

    // The replay: the original's own scenario copy (rate, cycle, prior, [sprt], [meters]).
    let replayed = Run::new("replay_replayed");
    let out = launch_replay(&replayed, &original.dir.join("scenario.toml"), &records, &[]);
    assert!(out.status.success(), "replay: {}\n{}", String::from_utf8_lossy(&out.stderr), replayed.logs());
    let b = replayed.summary();
    assert_eq!(b["complete"], true, "{}", replayed.logs());

    // Nothing lost, no truth expected or counted.
    let s = &b["samples"];
    assert_eq!((s["raw"].as_u64(), s["nav"].as_u64()), (Some(n), Some(n)), "{s:#}");
    assert_eq!(
        (s["lost"].as_u64(), s["truth"].as_u64(), s["nav_without_truth"].as_u64()),
        (Some(0), Some(0), Some(0)),
        "{s:#}"
    );
    assert!(b["nav_error"].is_null(), "{}", b["nav_error"]);
    assert!(b["nav_error_absent"].as_str().is_some_and(|r| r.contains("no truth")), "{}", b["nav_error_absent"]);
    assert_eq!(b["latency_us"]["raw_to_nav"]["count"].as_u64(), Some(n));
    let replay_stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(replayed.dir.join("stats/replay.json")).unwrap()).unwrap();
    assert_eq!(replay_stats["samples_published"].as_u64(), Some(n), "{replay_stats:#}");
    assert_eq!((replay_stats["skipped"].as_u64(), replay_stats["raw_undelivered"].as_u64()), (Some(0), Some(0)));
    assert!(!replayed.dir.join("logs/sensor-sim.log").exists(), "no sensor-sim in a replay");
    assert!(replayed.dir.join("sprt.svg").exists());
    assert!(!replayed.dir.join("position_error.svg").exists(), "no error against truth to draw");

    // The same estimates, σ, compensations and modes, cycle by cycle, and the same switches.
    let (ca, cb) = (a["cycles"].as_array().unwrap(), b["cycles"].as_array().unwrap());
    assert_eq!(ca.len(), cb.len());
    for (x, y) in ca.iter().zip(cb) {
        let c = x["index"].as_u64().unwrap();
        assert_eq!((x["index"].as_u64(), &x["mode"]), (y["index"].as_u64(), &y["mode"]), "cycle {c}");
        for key in ["estimate", "sigma", "compensation"] {
            assert_numbers_close(&format!("cycle {c} {key}"), &x[key], &y[key]);
        }
        assert_eq!(x["rank"], y["rank"], "cycle {c}");
    }
    let switches_a = switches(&a);
    assert!(switches_a.len() >= 2, "the short scenario switches both ways: {switches_a:?}");
    assert_eq!(switches_a, switches(&b));

    // The same nav solution, sample by sample.
    let (na, nb) = (records::nav_rows(&records).unwrap(), records::nav_rows(&replayed.dir.join("records")).unwrap());
    assert_eq!((na.len(), nb.len()), (n as usize, n as usize));
    for (x, y) in na.iter().zip(&nb) {
        assert_eq!(x.nav.seq, y.nav.seq);
        assert!(y.truth.is_none());
        for (name, p, q) in [
            ("position_m", x.nav.position_m, y.nav.position_m),
            ("velocity_mps", x.nav.velocity_mps, y.nav.velocity_mps),
            ("sigma_position_m", x.nav.sigma_position_m, y.nav.sigma_position_m),
        ] {
            assert!(close(p, q), "seq {} {name}: original {p:e}, replayed {q:e}", x.nav.seq);
        }
    }
    assert_clean(&replayed);

    // SIGKILL the replay at a cycle end (paced, so the kill lands while it publishes): it is respawned, goes on
    // from its checkpoint, and the run computes the same estimates (the consumers drop what it sends twice).
    let killed = Run::new("replay_killed");
    let out = launch_replay(
        &killed,
        &original.dir.join("scenario.toml"),
        &records,
        &["--speed", "1200", "--kill", "replay@cycle-end=4"],
    );
    assert!(out.status.success(), "killed replay: {}\n{}", String::from_utf8_lossy(&out.stderr), killed.logs());
    let k = killed.summary();
    assert_eq!((k["complete"].as_bool(), k["samples"]["lost"].as_u64()), (Some(true), Some(0)), "{}", killed.logs());
    let restarts = k["restarts"].as_array().unwrap();
    assert!(restarts.len() == 1 && restarts[0]["process"] == "replay", "{restarts:?}");
    let stats: serde_json::Value =
        serde_json::from_slice(&std::fs::read(killed.dir.join("stats/replay.json")).unwrap()).unwrap();
    assert!(stats["skipped"].as_u64().unwrap() > 0, "the respawned replay skips what was published: {stats:#}");
    for (x, y) in ca.iter().zip(k["cycles"].as_array().unwrap()) {
        assert_eq!(x["mode"], y["mode"], "cycle {}", x["index"]);
        for key in ["estimate", "sigma", "compensation"] {
            assert_numbers_close(&format!("killed: cycle {} {key}", x["index"]), &x[key], &y[key]);
        }
    }
    assert_eq!(switches_a, switches(&k));
    assert_clean(&killed);

    // A record that does not belong to the scenario is refused before anything is published (exit 2), naming
    // the file, the row and the value; so is a path without a record.
    let other = with_run(&text, "short.toml", &[(RunKey::RateHz, 2.0)]);
    let other = write_scenario(&replayed.dir, "other_rate.toml", &other);
    for (record, expected) in [
        (records.clone(), "raw-000.arrow: row 1: seq 1: t_s 1 but the scenario".to_string()),
        (replayed.dir.join("logs"), format!("{}: no raw record", replayed.dir.join("logs").display())),
    ] {
        let mut cmd = Command::new(bin("sensor-sim"));
        cmd.args(["replay", "--record"]).arg(&record).arg("--scenario").arg(&other);
        cmd.env("SELFORG_PREFIX", &replayed.prefix).env("SELFORG_RUN_DIR", replayed.dir.join("bad"));
        let out = run_capped(cmd, Duration::from_secs(30));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(&expected), "expected '{expected}' in: {err}");
    }
    assert_clean(&replayed);
    assert_clean(&original);
}
