//! The launcher (`selforg launch`, through `launch.sh`) with the real binaries: configuration errors are
//! refused before anything starts and never respawned, a background launch stops cleanly on SIGTERM under
//! load, a SIGKILLed process is respawned at once, and `launcher::run` runs in-process with its stop signal
//! passed in. Each test's doc comment states the outcome it expects.

use scenario::RunKey;
use serde_json::Value;
use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tests::*;

const CAP: Duration = Duration::from_secs(90);

fn short_text() -> String {
    std::fs::read_to_string(scenario("short.toml")).unwrap()
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn wait_for(what: &str, cap: Duration, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        assert!(start.elapsed() < cap, "{what} within {cap:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A misspelt key in `[sprt]` (`alpah`), which only the supervisor reads, is refused by the launcher before
/// any process starts: exit code 2, within 5 s, one line naming the file, the line and the key; no process
/// log, no summary, nothing in shared memory.
#[test]
fn an_unknown_sprt_key_is_refused_before_anything_starts() {
    let run = Run::new("sprt_typo");
    let text = short_text();
    let line = text.lines().position(|l| l.starts_with("alpha")).expect("short.toml sets [sprt] alpha") + 1;
    let path = write_scenario(&run.dir, "typo.toml", &text.replacen("alpha", "alpah", 1));
    let out_dir = run.dir.join("out");
    let inner = Run { prefix: run.prefix.clone(), dir: out_dir.clone() };
    let started = Instant::now();
    let out = inner.launch(&path, &[], CAP);
    let elapsed = started.elapsed();
    std::mem::forget(inner); // `run` cleans up the directory
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(elapsed < Duration::from_secs(5), "refused after {elapsed:?}");
    assert!(err.contains(&format!("typo.toml:{line}:1:")) && err.contains("alpah"), "{err}");
    assert!(!out_dir.join("logs").exists() && !out_dir.join("summary.json").exists(), "something started");
    run.assert_no_leftovers();
}

/// A bad `--kill` target and a broken pipeline file are configuration errors too (exit code 2, the option or
/// the file, line and key named).
#[test]
fn bad_options_and_pipeline_files_are_configuration_errors() {
    let run = Run::new("bad_options");
    let out = run.launch(&scenario("short.toml"), &["--kill", "estimater@sim=10"], CAP);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--kill 'estimater@sim=10': 'estimater' is not a process"), "{err}");
    let pipeline = run.dir.join("p.toml");
    std::fs::write(&pipeline, "[[process]]\nname = \"recorder\"\ncommand = [\"recorder\", \"run\"]\nend_run = true\n")
        .unwrap();
    let out = run.launch(&scenario("short.toml"), &["--pipeline", pipeline.to_str().unwrap()], CAP);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("p.toml:4:1:") && err.contains("end_run"), "{err}");
}

/// A process that exits with code 2 (here: the supervisor given an option it does not know, through a
/// pipeline file) is a configuration error: it is not respawned (no restart listed, one start in its log),
/// the launcher says so and stops the run at once (a pipeline missing one of its processes cannot give the
/// run it was asked for): exit code 2 and a final line naming the process (and the summary of the incomplete
/// run, if the recorder had begun recording).
#[test]
fn a_process_exiting_with_a_configuration_error_is_not_respawned_and_stops_the_run() {
    let run = Run::new("config_exit");
    let default = std::fs::read_to_string(root().join("pipelines/default.toml")).unwrap();
    let pipeline = run.dir.join("bad-supervisor.toml");
    std::fs::write(
        &pipeline,
        default.replace("[\"supervisor\", \"run\"]", "[\"supervisor\", \"run\", \"--no-such-option\"]"),
    )
    .unwrap();
    let out = run.launch(&scenario("short.toml"), &["--pipeline", pipeline.to_str().unwrap()], CAP);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}\n{}", run.logs());
    assert!(err.contains("supervisor exited with code 2 (a configuration error); not respawned"), "{err}");
    assert!(err.contains("supervisor exited with a configuration error (an incomplete run)"), "{err}");
    // The error comes at start-up, usually before the recorder records anything (then there is no summary).
    if run.dir.join("summary.json").exists() {
        let summary = run.summary();
        assert_eq!(summary["complete"], false, "{}", summary["samples"]);
        assert_eq!(summary["restarts"].as_array().unwrap().len(), 0, "{}", summary["restarts"]);
    }
    let log = std::fs::read_to_string(run.dir.join("logs/supervisor.log")).unwrap();
    assert_eq!(log.matches("--no-such-option").count(), 1, "started more than once:\n{log}");
    run.assert_no_leftovers();
}

/// SIGKILL of the estimator mid-run: the restart policy respawns it at once (delay 0: the first failure),
/// its status file says when the new instance published again, and that is the recovery's
/// `publishing_again_after_s` (between the respawn and the kill's 60 s deadline). (How fast, measured over
/// many kills: `scripts/restart_times.sh`, docs/running.md.)
#[test]
fn a_killed_process_is_respawned_at_once_and_its_recovery_timed_from_its_status() {
    let run = Run::new("respawn_at_once");
    let out = run.launch(&scenario("short.toml"), &["--speed", "1200", "--kill", "estimator@sim=2700"], CAP);
    assert!(out.status.success(), "{}\n{}", String::from_utf8_lossy(&out.stderr), run.logs());
    let summary = run.summary();
    let restarts = summary["restarts"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{restarts:?}");
    assert_eq!(
        (restarts[0]["process"].as_str(), restarts[0]["exit_code"].as_i64(), restarts[0]["delay_s"].as_f64()),
        (Some("estimator"), Some(137), Some(0.0))
    );
    let recovery = &summary["faults"]["recoveries"][0];
    assert_eq!(recovery["recovered"], true, "{recovery}");
    let (respawned, publishing) =
        (recovery["respawned_after_s"].as_f64().unwrap(), recovery["publishing_again_after_s"].as_f64().unwrap());
    assert!(0.0 < respawned && respawned <= publishing && publishing < 60.0, "{recovery}");
    let status = read_json(&run.dir.join("status/estimator.json"));
    assert_eq!(status["pid"], recovery["pid"], "the status is the new instance's");
    // The run's iceoryx2 config for `iox2` (docs/running.md): the prefix's file-name prefix.
    let iox2 = std::fs::read_to_string(run.dir.join("config/iceoryx2.toml")).unwrap();
    assert!(iox2.contains(&format!("prefix = \"{}_\"", run.prefix)), "{iox2}");
    run.assert_no_leftovers();
}

/// `launch.sh` in the background of a script (where SIGINT is ignored by inheritance) running an as-fast
/// 2.16-million-sample day gets SIGTERM once the sensor publishes: every process is gone within a few
/// seconds (the processes reset SIGINT to its default, so they act on the launcher's SIGINT), the recorder
/// writes the summary of the incomplete run, the launcher exits with 143 and prints exactly one final line,
/// and nothing is left in shared memory.
#[test]
fn sigterm_to_a_background_launch_under_load_stops_everything_with_one_final_line() {
    let run = Run::new("sigterm_background");
    let text = scenario_with_run("default.toml", &[(RunKey::RateHz, 25.0)]);
    let path = write_scenario(&run.dir, "day25.toml", &text);
    bin_dir();
    let script = format!(
        "'{}' --no-build --scenario '{}' --out '{}' --prefix {} & echo $!; wait $!",
        root().join("launch.sh").display(),
        path.display(),
        run.dir.join("out").display(),
        run.prefix
    );
    let mut shell = Command::new("bash");
    shell.args(["-c", &script]).env("SELFORG_BIN_DIR", bin_dir()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut shell = shell.spawn().expect("bash");
    let mut stdout = std::io::BufReader::new(shell.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    let launcher: i32 = line.trim().parse().expect("the launcher's pid");
    let out_dir = run.dir.join("out");
    wait_for("sensor-sim publishing", Duration::from_secs(30), || out_dir.join("status/sensor-sim.json").exists());
    std::thread::sleep(Duration::from_millis(500));
    let pids: Vec<i32> = std::fs::read_dir(out_dir.join("pids"))
        .unwrap()
        .flatten()
        .map(|e| std::fs::read_to_string(e.path()).unwrap().trim().parse().unwrap())
        .collect();
    assert_eq!(pids.len(), 5, "five processes running");
    let signalled = Instant::now();
    unsafe { libc::kill(launcher, libc::SIGTERM) };
    wait_for("every process gone", Duration::from_secs(10), || {
        pids.iter().all(|p| !Path::new(&format!("/proc/{p}")).exists())
    });
    let gone_after = signalled.elapsed();
    let status = {
        let start = Instant::now();
        loop {
            if let Some(s) = shell.try_wait().unwrap() {
                break s;
            }
            assert!(start.elapsed() < Duration::from_secs(20), "the launcher did not exit");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut shell.stderr.take().unwrap(), &mut err).unwrap();
    eprintln!("all processes gone {gone_after:?} after SIGTERM");
    assert_eq!(status.code(), Some(143), "{err}");
    assert!(gone_after < Duration::from_secs(5), "processes gone only after {gone_after:?}");
    let finals: Vec<&str> =
        err.lines().filter(|l| l.contains("run directory") && l.contains("shared-memory entries left")).collect();
    assert_eq!(finals.len(), 1, "{err}");
    assert!(finals[0].contains("stopped by SIGTERM"), "{err}");
    assert!(!err.contains("Bad file descriptor"), "{err}");
    let summary = read_json(&out_dir.join("summary.json"));
    assert_eq!(summary["complete"], false);
    assert!(summary["samples"]["nav"].as_u64().unwrap() > 0, "{}", summary["samples"]);
    let recorder_log = std::fs::read_to_string(out_dir.join("logs/recorder.log")).unwrap();
    assert!(recorder_log.contains("stop requested"), "{recorder_log}");
    assert!(run.leftovers().is_empty(), "{:?}", run.leftovers());
}

/// `launcher::run(plan, stop)` in-process: a stop sent once the sensor publishes ends a paced run early;
/// the outcome says so, and the recorder wrote the summary of the incomplete run.
#[test]
fn run_in_process_with_its_stop_signal_passed_in() {
    let run = Run::new("in_process");
    let args = launcher::LaunchArgs {
        scenario: Some(scenario("short.toml")),
        out: Some(run.dir.join("out")),
        prefix: Some(run.prefix.clone()),
        speed: Some(600.0),
        progress: "never".into(),
        ..launcher::LaunchArgs::default()
    };
    let at = launcher::Locations { root: root(), bin_dir: bin_dir().to_path_buf() };
    let plan = launcher::Plan::new(&args, &at).expect("a valid plan");
    let (stop, stop_rx) = crossbeam_channel::bounded(1);
    let status = run.dir.join("out/status/sensor-sim.json");
    let stopper = std::thread::spawn(move || {
        wait_for("sensor-sim publishing", Duration::from_secs(30), || status.exists());
        std::thread::sleep(Duration::from_millis(500));
        stop.send(launcher::StopRequest { signal: None }).unwrap();
    });
    let outcome = launcher::run(&plan, stop_rx).expect("the run");
    stopper.join().unwrap();
    assert_eq!(outcome.stopped, Some(launcher::StopRequest { signal: None }));
    assert!(outcome.summary_written && outcome.shm_left == 0, "{outcome:?}");
    assert_eq!(read_json(&run.dir.join("out/summary.json"))["complete"], false);
}
