//! The pipeline split over two hosts (`scripts/two-hosts.sh`: two network namespaces joined by a veth pair,
//! each with its own iceoryx2 prefix and root path, bridged over zenoh by the `bridge` process): the same
//! switches and compensated RMS as on one host with nothing lost; a link down for 3 s and a killed host B
//! mid-run: the run completes, nothing is lost on host A, nav is flagged degraded while the supervisor is
//! unreachable, the decisions resume; afterwards the namespaces and every shared-memory entry are gone.
//!
//! Needs root (network namespaces); without it the tests say so and pass vacuously only if
//! `SELFORG_TESTS_NO_NETNS=1` is set, otherwise they fail.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;
use tests::{Run, bin_dir, root, run_capped, scenario, switches};

/// Whether this machine lets us create network namespaces (root).
fn netns_available() -> bool {
    let root_user = unsafe { libc::geteuid() } == 0;
    if !root_user && std::env::var_os("SELFORG_TESTS_NO_NETNS").is_some_and(|v| v == "1") {
        eprintln!("two_hosts: not root and SELFORG_TESTS_NO_NETNS=1: skipped");
        return false;
    }
    assert!(root_user, "two_hosts needs root for network namespaces (SELFORG_TESTS_NO_NETNS=1 skips it)");
    true
}

/// One split run: its prefixes, its output directory.
struct Split {
    a: Run,
    prefix_b: String,
}

impl Split {
    fn new(test: &str) -> Split {
        let a = Run::new(test);
        let prefix_b = format!("{}-b", a.prefix);
        Split { a, prefix_b }
    }

    fn run(&self, scenario: &Path, extra: &[&str], cap: Duration) -> std::process::Output {
        let mut cmd = Command::new(root().join("scripts/two-hosts.sh"));
        cmd.args(["--no-build", "--scenario"]).arg(scenario).arg("--out").arg(&self.a.dir).args(extra);
        cmd.env("SELFORG_BIN_DIR", bin_dir())
            .env("SELFORG_PREFIX_A", &self.a.prefix)
            .env("SELFORG_PREFIX_B", &self.prefix_b);
        let out = run_capped(cmd, cap);
        assert!(
            out.status.success(),
            "two-hosts.sh failed: {:?}\n{}\n{}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr),
            self.a.logs(),
            host_b_logs(&self.a.dir)
        );
        out
    }

    fn info(&self) -> Value {
        let text = std::fs::read_to_string(self.a.dir.join("two-hosts.json")).expect("two-hosts.json");
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("two-hosts.json: {e}: {text}"))
    }

    /// The namespaces are gone, both hosts left nothing in shared memory.
    fn assert_clean(&self) {
        let info = self.info();
        let ip = if Path::new("/usr/sbin/ip").exists() { "/usr/sbin/ip" } else { "ip" };
        let listed = Command::new(ip).args(["netns", "list"]).output().expect("ip netns list");
        assert!(listed.status.success(), "ip netns list: {listed:?}");
        let listed = String::from_utf8_lossy(&listed.stdout).to_string();
        for ns in info["namespaces"].as_array().expect("namespaces") {
            let ns = ns.as_str().unwrap();
            assert!(
                !listed.lines().any(|l| l.split_whitespace().next() == Some(ns)),
                "namespace {ns} is still there: {listed}"
            );
        }
        assert_eq!(info["shm_left"]["a"], Value::Array(vec![]), "{info}");
        assert_eq!(info["shm_left"]["b"], Value::Array(vec![]), "{info}");
        for prefix in [&self.a.prefix, &self.prefix_b] {
            let shm: Vec<String> = std::fs::read_dir("/dev/shm")
                .map(|d| d.flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect())
                .unwrap_or_default();
            let left: Vec<&String> = shm.iter().filter(|n| n.starts_with(&format!("{prefix}_"))).collect();
            assert!(left.is_empty(), "/dev/shm still holds {left:?}");
        }
        for root in info["iceoryx2_root_paths"].as_object().unwrap().values() {
            assert!(!Path::new(root.as_str().unwrap()).exists(), "per-host root path {root} was not removed");
        }
    }
}

fn host_b_logs(dir: &Path) -> String {
    let mut out = String::new();
    for name in ["bridge", "supervisor", "launcher"] {
        let p = dir.join("hosts/b/logs").join(format!("{name}.log"));
        let text = std::fs::read_to_string(&p).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(30).collect();
        out.push_str(&format!("--- host b {name}.log\n"));
        for l in tail.iter().rev() {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn rms(summary: &Value) -> f64 {
    summary["nav_error"]["compensated"]["position_rms_m"].as_f64().expect("compensated RMS")
}

/// Nothing lost anywhere on host A, nothing lost or refused by either bridge.
fn assert_nothing_lost(s: &Value) {
    assert_eq!(s["complete"], Value::Bool(true), "incomplete run: {}", s["end"]);
    assert_eq!(s["samples"]["lost"].as_u64(), Some(0), "samples lost on host A: {}", s["samples"]);
    assert_eq!(s["samples"]["nav"].as_u64(), s["expected"]["samples"].as_u64(), "{}", s["samples"]);
    assert_eq!(s["bridge"]["lost"].as_u64(), Some(0), "{}", s["bridge"]);
    assert_eq!(s["bridge"]["refused"].as_u64(), Some(0), "{}", s["bridge"]);
}

/// The estimates sent by A = received and published on B; the mode commands sent by B = published on A.
fn assert_forwarded(s: &Value, cycles: u64) {
    let a = &s["bridge"]["hosts"]["a"]["services"];
    let b = &s["bridge"]["hosts"]["b"]["services"];
    assert_eq!(a["estimate"]["sent"].as_u64(), Some(cycles), "{}", s["bridge"]);
    assert_eq!(b["estimate"]["published"].as_u64(), Some(cycles), "{}", s["bridge"]);
    assert_eq!(b["mode"]["sent"].as_u64(), a["mode"]["published"].as_u64(), "{}", s["bridge"]);
}

#[test]
fn split_over_two_hosts_gives_the_one_host_run() {
    if !netns_available() {
        return;
    }
    let scenario = scenario("default.toml");
    let one = Run::new("two-hosts-one");
    let out = one.launch(&scenario, &["--progress", "never"], Duration::from_secs(120));
    assert!(out.status.success(), "one-host run: {}\n{}", String::from_utf8_lossy(&out.stderr), one.logs());
    let reference = one.summary();

    let split = Split::new("two-hosts-split");
    split.run(&scenario, &[], Duration::from_secs(180));
    let s = summary(&split.a.dir);
    assert_nothing_lost(&s);
    assert_eq!(switches(&s), switches(&reference), "switches differ from the one-host run");
    assert!(!switches(&s).is_empty());
    let (r2, r1) = (rms(&s), rms(&reference));
    assert!((r2 - r1).abs() <= 0.01 * r1, "compensated RMS {r2} m on two hosts vs {r1} m on one");
    let cycles = s["expected"]["cycles"].as_u64().unwrap();
    assert_forwarded(&s, cycles);
    // The bridge's latency per service and direction, and the supervisor's hop from host B.
    for key in ["estimate a->b", "mode b->a"] {
        let link = &s["bridge"]["latency_us"][key]["link"];
        assert!(link["p50"].as_f64().is_some_and(|p| p > 0.0), "{key}: {}", s["bridge"]["latency_us"]);
    }
    assert_eq!(s["latency_us"]["estimate_to_supervisor"]["host"], "b", "{}", s["latency_us"]);
    assert_eq!(s["latency_us"]["estimate_to_supervisor"]["count"].as_u64(), Some(cycles));
    // The two hosts really were apart: different prefixes and root paths, and host B's supervisor wrote its
    // records on B (copied back), not into A's run directory during the run.
    let info = split.info();
    assert_ne!(info["prefixes"]["a"], info["prefixes"]["b"]);
    assert!(split.a.dir.join("hosts/b/records/decisions.jsonl").exists());
    split.assert_clean();
}

/// A paced day (24 one-hour cycles in about 12 s) so that faults land mid-run.
fn paced() -> (std::path::PathBuf, &'static [&'static str]) {
    (scenario("default.toml"), &["--speed", "7200"])
}

#[test]
fn link_down_three_seconds_mid_run() {
    if !netns_available() {
        return;
    }
    let (scenario, speed) = paced();
    let split = Split::new("two-hosts-linkdown");
    let mut args: Vec<&str> = speed.to_vec();
    args.extend(["--link-down", "4:3"]);
    split.run(&scenario, &args, Duration::from_secs(120));
    let s = summary(&split.a.dir);
    assert_nothing_lost(&s);
    let cycles = s["expected"]["cycles"].as_u64().unwrap();
    assert_forwarded(&s, cycles);
    let events: Vec<String> =
        split.info()["events"].as_array().unwrap().iter().map(|e| e["event"].as_str().unwrap().to_string()).collect();
    assert_eq!(events, ["link-down", "link-up"], "{}", split.info());
    // Host A saw the supervisor go (nav flagged degraded) and come back; the decisions resumed: B decided on
    // the last cycle and A received it.
    let a = &s["bridge"]["hosts"]["a"];
    assert!(a["peer_down"].as_u64() >= Some(1), "{a}");
    assert!(a["peer_up"].as_u64() >= Some(2), "{a}");
    assert!(s["samples"]["degraded"].as_u64() > Some(0), "no nav sample flagged degraded: {}", s["samples"]);
    let decisions = std::fs::read_to_string(split.a.dir.join("hosts/b/records/decisions.jsonl")).unwrap();
    let last: Value = serde_json::from_str(decisions.lines().last().unwrap()).unwrap();
    assert_eq!(last["cycle"].as_u64(), Some(cycles - 1), "the supervisor's decisions did not resume: {last}");
    split.assert_clean();
}

#[test]
fn host_b_killed_and_back() {
    if !netns_available() {
        return;
    }
    let (scenario, speed) = paced();
    let split = Split::new("two-hosts-killb");
    let mut args: Vec<&str> = speed.to_vec();
    args.extend(["--kill-b", "4:2"]);
    split.run(&scenario, &args, Duration::from_secs(120));
    let s = summary(&split.a.dir);
    // Host A ran on: complete, nothing lost, nav flagged degraded while B was dead.
    assert_eq!(s["complete"], Value::Bool(true), "{}", s["end"]);
    assert_eq!(s["samples"]["lost"].as_u64(), Some(0), "{}", s["samples"]);
    assert!(s["samples"]["degraded"].as_u64() > Some(0), "{}", s["samples"]);
    assert_eq!(s["bridge"]["refused"].as_u64(), Some(0), "{}", s["bridge"]);
    let a = &s["bridge"]["hosts"]["a"];
    assert!(a["peer_down"].as_u64() >= Some(1) && a["peer_up"].as_u64() >= Some(2), "{a}");
    // The restarted supervisor decided again, up to the last cycle.
    let cycles = s["expected"]["cycles"].as_u64().unwrap();
    let decisions = std::fs::read_to_string(split.a.dir.join("hosts/b/records/decisions.jsonl")).unwrap();
    let last: Value = serde_json::from_str(decisions.lines().last().unwrap()).unwrap();
    assert_eq!(last["cycle"].as_u64(), Some(cycles - 1), "{last}");
    split.assert_clean();
}
