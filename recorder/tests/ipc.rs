//! `recorder run` over the real bus: the test process publishes raw, truth, nav, estimate and mode samples the
//! way sensor-sim, compensator, estimator and supervisor would, and the real `recorder` binary records them.
//!
//! Each test runs under its own prefix and temporary run directory, and every run of the binary has a hard cap
//! (it is killed and the test fails if it has not exited by then).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use model::Mode;
use protocol::payloads::{Estimate, ModeCommand, NavSample, RawSample, TruthSample};
use protocol::{Backpressure, Bus, BusConfig, Sender, monotonic_ns, services};
use serde_json::Value;

/// Longest a recorder run may take in these tests.
const HARD_CAP: Duration = Duration::from_secs(60);

/// 100 samples at 1 Hz in two 50 s cycles.
const SCENARIO: &str = r#"
[run]
duration_s = 100
rate_hz = 1.0
cycle_s = 50
seed = 3
[noise]
velocity_mps = 0.05
angle_rad = 2.4e-5
position_m = 30.0
[truth]
gyro_drift_radps = 4.8e-8
[prior]
f1 = 4.9e-4
f2 = 4.85e-8
f3 = 0.5
f4 = 1e-4
f5 = 100
f6 = 0.1
f7 = 5e-5
f8 = 50
[[fault]]
at_s = 60
param = "f2"
step = 2.4e-8
"#;

struct Fixture {
    prefix: String,
    dir: PathBuf,
    scenario: PathBuf,
}

impl Fixture {
    fn new(name: &str) -> Fixture {
        let prefix = format!("rec-{name}-{}", std::process::id());
        let dir = std::env::temp_dir().join(format!("recorder-ipc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("records")).unwrap();
        let scenario = dir.join("scenario.toml");
        std::fs::write(&scenario, SCENARIO).unwrap();
        Fixture { prefix, dir, scenario }
    }

    fn start(&self, extra: &[&str]) -> Child {
        Command::new(env!("CARGO_BIN_EXE_recorder"))
            .args(["run", "--prefix", &self.prefix, "--run-dir"])
            .arg(&self.dir)
            .arg("--scenario")
            .arg(&self.scenario)
            .args(extra)
            .env_remove("SELFORG_PREFIX")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the recorder binary starts")
    }

    fn summary(&self) -> Value {
        let path = self.dir.join("summary.json");
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_slice(&bytes).unwrap()
    }

    /// Rows of the nav record (any format), through the crate's typed reader.
    fn nav_rows(&self) -> usize {
        records::nav_rows(&self.dir.join("records")).unwrap().len()
    }

    fn json(&self, file: &str) -> Value {
        serde_json::from_slice(&std::fs::read(self.dir.join(file)).unwrap()).unwrap()
    }

    fn lines(&self, file: &str) -> Vec<String> {
        let text = std::fs::read_to_string(self.dir.join("records").join(file)).unwrap();
        text.lines().map(str::to_string).collect()
    }
}

impl Drop for Fixture {
    fn drop(&mut self) {
        // iceoryx2 keeps one global management file per prefix by design; this prefix is the test's own.
        let _ = protocol::release_prefix(&self.prefix);
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The upstream processes, played by the test.
struct Upstream {
    raw: Sender<RawSample>,
    truth: Sender<TruthSample>,
    nav: Sender<NavSample>,
    estimate: Sender<Estimate>,
    mode: Sender<ModeCommand>,
    _bus: Bus,
}

impl Upstream {
    fn open(prefix: &str) -> Upstream {
        let bus = Bus::open(BusConfig::new(prefix), "test-upstream").unwrap();
        Upstream {
            raw: bus.publisher(services::RAW, Backpressure::Block).unwrap(),
            truth: bus.publisher(services::TRUTH, Backpressure::Block).unwrap(),
            nav: bus.publisher(services::NAV, Backpressure::Block).unwrap(),
            estimate: bus.publisher(services::ESTIMATE, Backpressure::Block).unwrap(),
            mode: bus.publisher(services::MODE, Backpressure::Block).unwrap(),
            _bus: bus,
        }
    }

    /// Waits until the recorder subscribes to all five services.
    fn wait_for_recorder(&self, recorder: &mut Child) {
        let start = Instant::now();
        loop {
            let counts = [
                self.raw.subscriber_count(),
                self.truth.subscriber_count(),
                self.nav.subscriber_count(),
                self.estimate.subscriber_count(),
                self.mode.subscriber_count(),
            ];
            if counts.iter().all(|&c| c >= 1) {
                return;
            }
            if let Some(status) = recorder.try_wait().unwrap() {
                panic!("the recorder exited before subscribing: {status}");
            }
            assert!(start.elapsed() < HARD_CAP, "the recorder did not subscribe: {counts:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Publishes sample `seq`: raw and truth (unless skipped), then nav. INS error 100 m + seq, compensated
    /// error 2 m.
    fn sample(&self, seq: u64, send_raw: bool, send_nav: bool) {
        let t_s = seq as f64;
        let origin_ns = monotonic_ns();
        if send_raw {
            self.raw.send(RawSample { seq, t_s, origin_ns, intended_ns: origin_ns, ..RawSample::zeroed() }).unwrap();
        }
        self.truth
            .send(TruthSample {
                seq,
                t_s,
                error_position_m: 100.0 + t_s,
                error_velocity_mps: 0.5,
                vehicle_position_m: 10.0 * t_s,
                vehicle_velocity_mps: 10.0,
                origin_ns,
                ..TruthSample::zeroed()
            })
            .unwrap();
        if send_nav {
            let now = monotonic_ns();
            self.nav
                .send(NavSample {
                    seq,
                    t_s,
                    position_m: 10.0 * t_s + 2.0,
                    velocity_mps: 10.0,
                    sigma_position_m: 5.0,
                    compensation_id: u64::from(seq >= 50),
                    degraded: u8::from(seq < 50),
                    origin_ns,
                    received_ns: now,
                    published_ns: now,
                    ..NavSample::zeroed()
                })
                .unwrap();
        }
    }

    fn estimate(&self, cycle: u64, mode: Mode, mode_command_seq: u64) {
        self.estimate
            .send(Estimate {
                cycle,
                mode: mode.wire(),
                active_mask: if mode == Mode::Full { 0xff } else { 0b0001_1100 },
                rank: if mode == Mode::Full { 8 } else { 3 },
                t0_s: 50.0 * cycle as f64,
                t1_s: 50.0 * (cycle + 1) as f64,
                n_measurements: 150,
                residual_chi2: 140.0,
                dof: 142.0,
                compensation_id: cycle + 1,
                mode_command_seq,
                published_ns: monotonic_ns(),
                ..Estimate::zeroed()
            })
            .unwrap();
    }

    fn command(&self, seq: u64, mode: Mode, decided_at_cycle: u64) {
        self.mode
            .send(ModeCommand {
                seq,
                mode: mode.wire(),
                active_mask: 0b0001_1100,
                decided_at_cycle,
                monitored_param: -1,
                statistic: 1.2,
                threshold_low: -3.0,
                threshold_high: 3.0,
                decided_ns: monotonic_ns(),
                ..ModeCommand::default()
            })
            .unwrap();
    }
}

/// Waits for `child` to exit within [`HARD_CAP`]; kills it and fails otherwise. Returns status and stderr.
fn finish(mut child: Child) -> (ExitStatus, String) {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            return (status, err);
        }
        if start.elapsed() > HARD_CAP {
            let _ = child.kill();
            panic!("the recorder did not exit within {HARD_CAP:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn exists(dir: &Path, file: &str) -> bool {
    dir.join(file).is_file()
}

/// A complete run: the recorder ends by itself as soon as nav for all 100 samples and both estimates arrived,
/// exits 0, and its summary, records, latency files and pictures say what was sent.
#[test]
fn complete_run_ends_by_itself_with_a_full_summary() {
    let fx = Fixture::new("complete");
    let mut recorder = fx.start(&["--grace-s", "30"]);
    let up = Upstream::open(&fx.prefix);
    up.wait_for_recorder(&mut recorder);
    for seq in 0..50 {
        up.sample(seq, true, true);
    }
    up.estimate(0, Mode::Full, 0);
    up.command(1, Mode::Reduced, 0);
    for seq in 50..100 {
        up.sample(seq, true, true);
    }
    let started = Instant::now();
    up.estimate(1, Mode::Reduced, 1);
    let (status, stderr) = finish(recorder);
    assert!(status.success(), "{status}: {stderr}");
    assert!(started.elapsed() < Duration::from_secs(20), "ended on completion, not on the 30 s grace period");

    let s = fx.summary();
    assert_eq!(s["complete"], true, "{s:#}");
    assert_eq!(s["end"], "complete");
    assert_eq!(s["samples"]["raw"], 100);
    assert_eq!(s["samples"]["truth"], 100);
    assert_eq!(s["samples"]["nav"], 100);
    assert_eq!(s["samples"]["lost"], 0);
    assert_eq!(s["samples"]["degraded"], 50);
    assert_eq!(s["samples"]["nav_without_truth"], 0);
    assert_eq!(s["samples"]["estimates"], 2);
    assert_eq!(s["samples"]["mode_commands"], 1);
    assert_eq!(s["cycles"].as_array().unwrap().len(), 2);
    assert_eq!(s["switches"][0]["from"], "full");
    assert_eq!(s["switches"][0]["to"], "reduced");
    assert_eq!(s["switches"][0]["cycle"], 1);
    assert!(s["switches"][0]["reason"].as_str().unwrap().starts_with("mode command 1 decided at cycle 0"));
    let comp = &s["nav_error"]["compensated"];
    assert!((comp["position_rms_m"].as_f64().unwrap() - 2.0).abs() < 1e-9, "{comp}");
    assert_eq!(s["nav_error"]["uncompensated"]["position_max_m"], 199.0);
    for hop in ["raw_to_nav", "raw_to_recorder", "nav_to_recorder"] {
        assert_eq!(s["latency_us"][hop]["count"], 100, "{hop}");
        assert_eq!(s["latency_us"][hop]["expected_count"], 100, "{hop}");
    }
    assert_eq!(s["latency_us"]["raw_to_estimator"]["count"], 0);
    assert_eq!(s["scenario_faults"][0]["at_s"], 60.0);

    // The default record: one Arrow file with a footer, every sample.
    assert!(exists(&fx.dir, "records/nav-000.arrow") && !exists(&fx.dir, "records/nav.csv"));
    assert_eq!(fx.nav_rows(), 100);
    assert!(exists(&fx.dir, "records/decimation.json"));
    let progress = fx.json("progress.json");
    assert_eq!((progress["finished"].as_bool(), progress["samples"].as_u64()), (Some(true), Some(100)));
    assert_eq!((progress["cycles"].as_u64(), progress["mode"].as_str()), (Some(2), Some("reduced")));
    let stats = fx.json("stats/recorder.json");
    assert!(stats["max_rss_kib"].as_u64().unwrap() > 1000, "{stats}");
    assert_eq!(stats["nav_rows_written"], 100);
    assert_eq!(fx.lines("cycles.csv").len(), 3);
    let estimates = records::read_estimates(&fx.dir.join("records/estimates.jsonl")).unwrap();
    assert_eq!(estimates.iter().map(|e| e.cycle).collect::<Vec<_>>(), [0, 1], "the same estimates as cycles.csv");
    assert_eq!(fx.lines("modes.csv").len(), 2);
    assert!(exists(&fx.dir, "latency/raw_to_nav.hdr"));
    assert!(exists(&fx.dir, "latency/raw_to_recorder.hdr"));
    assert!(exists(&fx.dir, "position_error.svg"));
    assert!(exists(&fx.dir, "sprt.svg"));
}

/// The last sample arrives but the final estimate never does: after the grace period without new data the
/// recorder summarizes an incomplete run, counting a raw sample it missed and a nav sample that never came.
#[test]
fn missing_final_estimate_ends_after_the_grace_period() {
    let fx = Fixture::new("grace");
    let mut recorder = fx.start(&["--grace-s", "0.5", "--no-plots"]);
    let up = Upstream::open(&fx.prefix);
    up.wait_for_recorder(&mut recorder);
    for seq in 0..100 {
        up.sample(seq, seq != 10, seq != 20);
    }
    up.estimate(0, Mode::Full, 0);
    let (status, stderr) = finish(recorder);
    assert!(status.success(), "{status}: {stderr}");
    let s = fx.summary();
    assert_eq!(s["complete"], false);
    assert_eq!(s["end"], "grace_timeout");
    assert_eq!(s["samples"]["raw_gaps"], 1, "raw 10");
    assert_eq!(s["samples"]["raw_without_nav"], 1, "raw 20");
    assert_eq!(s["samples"]["lost"], 2);
    assert_eq!(s["samples"]["nav_missing"], 1);
    assert_eq!(s["samples"]["truth_without_nav"], 1);
    assert_eq!(fx.nav_rows(), 99);
    assert!(!exists(&fx.dir, "position_error.svg"), "--no-plots");
}

/// SIGTERM in the middle of a run: the recorder stops waiting, writes its summary (not complete, end
/// "stopped") and the records so far, and exits 0.
#[test]
fn sigterm_writes_the_summary_and_exits_zero() {
    let fx = Fixture::new("stop");
    let mut recorder = fx.start(&["--no-plots"]);
    let up = Upstream::open(&fx.prefix);
    up.wait_for_recorder(&mut recorder);
    for seq in 0..30 {
        up.sample(seq, true, true);
    }
    // Wait until the recorder has the samples (its progress file is rewritten at least every second).
    let start = Instant::now();
    let recorded = || {
        std::fs::read(fx.dir.join("progress.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
            .and_then(|p| p["samples"].as_u64())
    };
    while recorded() != Some(30) {
        assert!(start.elapsed() < HARD_CAP, "the recorder did not record the samples");
        std::thread::sleep(Duration::from_millis(50));
    }
    let killed = Command::new("kill").args(["-TERM", &recorder.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let (status, stderr) = finish(recorder);
    assert!(status.success(), "{status}: {stderr}");
    let s = fx.summary();
    assert_eq!(s["end"], "stopped");
    assert_eq!(s["complete"], false);
    assert_eq!(s["samples"]["nav"], 30);
    assert_eq!(s["samples"]["lost"], 0);
    assert_eq!(fx.nav_rows(), 30, "the Arrow record is closed validly (read with its footer)");
    assert_eq!(fx.json("progress.json")["finished"], true);
}

/// The recorder is SIGKILLed half-way and started again in the same run (as launch.sh respawns it): the new one
/// reads the records back, appends to them, and ends complete with the counts of an uninterrupted run. `format`:
/// the record format given on the command line.
fn a_killed_recorder_continues_its_run_when_restarted(format: &str) {
    let fx = Fixture::new(&format!("restart-{format}"));
    let options = ["--no-plots", "--record-format", format];
    let mut recorder = fx.start(&options);
    let up = Upstream::open(&fx.prefix);
    up.wait_for_recorder(&mut recorder);
    for seq in 0..50 {
        up.sample(seq, true, true);
    }
    up.estimate(0, Mode::Full, 0);
    up.command(1, Mode::Reduced, 0);
    let start = Instant::now();
    let lines =
        |file: &str| std::fs::read_to_string(fx.dir.join("records").join(file)).map_or(0, |t| t.lines().count());
    // The estimate (a cycle end) writes the nav rows out; the command reaches modes.csv at the next 1 s flush.
    let nav_rows = || records::read_nav(&fx.dir.join("records"), |_| {}).map_or(0, |r| r.rows);
    while nav_rows() < 50 || lines("cycles.csv") < 2 || lines("modes.csv") < 2 {
        assert!(start.elapsed() < HARD_CAP, "the recorder did not record the first half");
        std::thread::sleep(Duration::from_millis(50));
    }
    recorder.kill().unwrap();
    recorder.wait().unwrap();
    // Remove the dead recorder's ports now, so that waiting for the new one's subscribers means something.
    protocol::cleanup_dead_nodes(&fx.prefix).unwrap();
    while up.raw.subscriber_count() > 0 || up.nav.subscriber_count() > 0 {
        assert!(start.elapsed() < HARD_CAP, "the dead recorder's subscribers were not removed");
        std::thread::sleep(Duration::from_millis(20));
    }

    let mut recorder = fx.start(&options);
    up.wait_for_recorder(&mut recorder);
    for seq in 50..100 {
        up.sample(seq, true, true);
    }
    up.estimate(1, Mode::Reduced, 1);
    let (status, stderr) = finish(recorder);
    assert!(status.success(), "{status}: {stderr}");
    assert!(stderr.contains("restarted (start 2)"), "{stderr}");
    let s = fx.summary();
    assert_eq!(s["complete"], true, "{s:#}");
    assert_eq!(s["recorder_starts"], 2);
    assert_eq!(s["samples"]["nav"], 100);
    assert_eq!(s["samples"]["lost"], 0);
    assert!(s["samples"]["mode_commands"].as_u64().unwrap() >= 1);
    assert_eq!(s["switches"][0]["cycle"], 1);
    assert_eq!(fx.nav_rows(), 100);
    if format == "csv" {
        assert_eq!(fx.lines("nav.csv").len(), 101);
    } else {
        assert!(
            stderr.contains("no footer (its recorder was killed): rewritten with its 50 complete rows"),
            "{stderr}"
        );
        assert!(exists(&fx.dir, "records/nav-001.arrow"), "one file per recorder start");
    }
    assert_eq!(fx.lines("cycles.csv").len(), 3);
    assert_eq!(
        fx.lines("estimates.jsonl").len(),
        2,
        "the estimate delivered again by the history is not written twice"
    );
    assert_eq!(fx.lines("modes.csv").len(), 2, "the command delivered again by the history is not written twice");
}

#[test]
fn a_killed_recorder_continues_its_arrow_record() {
    a_killed_recorder_continues_its_run_when_restarted("arrow");
}

#[test]
fn a_killed_recorder_continues_its_csv_record() {
    a_killed_recorder_continues_its_run_when_restarted("csv");
}

/// Nothing ever arrives: after the idle timeout the recorder summarizes an empty, incomplete run and exits 0.
#[test]
fn idle_timeout_ends_a_run_without_data() {
    let fx = Fixture::new("idle");
    let (status, stderr) = finish(fx.start(&["--idle-timeout-s", "0.5", "--no-plots"]));
    assert!(status.success(), "{status}: {stderr}");
    let s = fx.summary();
    assert_eq!(s["end"], "idle_timeout");
    assert_eq!(s["complete"], false);
    assert_eq!(s["samples"]["raw"], 0);
    assert_eq!(s["cycles"], serde_json::json!([]));
}

/// A bad option value is one line on stderr and exit code 2.
#[test]
fn bad_option_is_exit_code_2() {
    let fx = Fixture::new("badopt");
    let (status, stderr) = finish(fx.start(&["--grace-s=-1"]));
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim(), "recorder: --grace-s -1: must be finite and >= 0");
}

/// A bad scenario is one line on stderr naming the file, and exit code 2.
#[test]
fn bad_scenario_is_exit_code_2() {
    let fx = Fixture::new("bad");
    std::fs::write(&fx.scenario, "[run]\nduration_s = -1\n").unwrap();
    let (status, stderr) = finish(fx.start(&[]));
    assert_eq!(status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("scenario.toml"), "{stderr}");
}
