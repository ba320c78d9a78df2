//! A process replaced by another implementation that speaks only the documented protocol: the same scenario
//! through the launcher once with the default pipeline and once with `examples/python/pipeline.toml`, whose
//! compensator is `examples/python/compensator.py` (iceoryx2's Python package, ctypes payloads with the Rust
//! type names). Every nav sample must equal the Rust compensator's: seq, compensation_id and degraded exactly,
//! every float that is not a stamp to 1e-9 relative.
//!
//! Python is `.venv/bin/python3` at the repository root when it exists (`.ci/run` creates it), else
//! `python3` from PATH; without the iceoryx2 package the test fails with a message saying how to install it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use protocol::payloads::NavSample;
use tests::{Run, bin_dir, root, run_capped, scenario};

/// The repository's virtual environment, or python3 from PATH.
fn python() -> PathBuf {
    let venv = root().join(".venv/bin/python3");
    if venv.exists() { venv } else { PathBuf::from("python3") }
}

/// Fails (never skips) when the Python side cannot run: names the interpreter and how to install the package.
fn require_iceoryx2(python: &Path) {
    let out = Command::new(python)
        .args(["-c", "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))"])
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {}: {e}; install Python 3.11+ (the Python compensator needs it)", python.display())
        });
    let version = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(
        out.status.success(),
        "the Python package iceoryx2 is not importable by {}: {}\ninstall it with `python3 -m venv .venv && .venv/bin/pip install iceoryx2==0.10.0` at the repository root (what .ci/run does)",
        python.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    assert_eq!(version, "0.10.0", "{} has iceoryx2 {version}; the protocol is built on 0.10.0", python.display());
}

/// `launch.sh --no-build --scenario S --out DIR --prefix P [--pipeline F]`, with `python`'s directory first in
/// PATH (so the pipeline's `python3` is that interpreter); returns the wall time.
fn launch(run: &Run, pipeline: Option<&Path>, python: &Path) -> Duration {
    let mut cmd = Command::new(root().join("launch.sh"));
    cmd.args(["--no-build", "--progress", "never", "--scenario"]).arg(scenario("short.toml"));
    cmd.arg("--out").arg(&run.dir).args(["--prefix", &run.prefix]);
    if let Some(p) = pipeline {
        cmd.arg("--pipeline").arg(p);
    }
    cmd.env("SELFORG_BIN_DIR", bin_dir());
    if let Some(dir) = python.parent().filter(|d| !d.as_os_str().is_empty()) {
        let path = std::env::var_os("PATH").unwrap_or_default();
        let joined =
            std::env::join_paths(std::iter::once(dir.to_path_buf()).chain(std::env::split_paths(&path))).expect("PATH");
        cmd.env("PATH", joined);
    }
    let start = Instant::now();
    let out = run_capped(cmd, Duration::from_secs(180));
    let wall = start.elapsed();
    assert!(
        out.status.success(),
        "launch ({}) failed: {:?}\nstderr: {}\n{}",
        pipeline.map_or("default pipeline".into(), |p| p.display().to_string()),
        out.status,
        String::from_utf8_lossy(&out.stderr),
        run.logs()
    );
    wall
}

/// A subscriber of the live nav stream under `prefix` (the record has no `meters_mask` and no stamps): every
/// sample received until `stop` is set, by seq.
fn probe_nav(prefix: &str) -> (std::thread::JoinHandle<Vec<NavSample>>, Arc<AtomicBool>) {
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let (prefix, flag) = (prefix.to_string(), stop.clone());
    let probe = std::thread::spawn(move || {
        let bus = protocol::Bus::open(protocol::BusConfig::new(prefix), "nav-probe").expect("probe bus");
        let nav = bus.subscriber(protocol::services::NAV).expect("probe nav subscriber");
        let mut waiter = bus.waiter(&[&nav]).expect("probe waiter");
        ready_tx.send(()).expect("ready");
        let mut seen = Vec::new();
        while !flag.load(Ordering::Relaxed) {
            waiter.wait_timeout(Duration::from_millis(100)).expect("probe wait");
            nav.drain(|n| seen.push(n)).expect("probe drain");
        }
        seen.sort_by_key(|n| n.seq);
        seen
    });
    ready_rx.recv_timeout(Duration::from_secs(20)).expect("the nav probe subscribed");
    (probe, stop)
}

fn nav_of(run: &Run) -> Vec<NavSample> {
    let rows = records::nav_rows(&run.dir.join("records")).unwrap_or_else(|e| panic!("{e}\n{}", run.logs()));
    rows.into_iter().map(|r| r.nav).collect()
}

fn stats(run: &Run) -> serde_json::Value {
    let path = run.dir.join("stats/compensator.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}\n{}", path.display(), run.logs()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Equal to 1e-9 relative (infinities equal to themselves: the uncompensated first cycle's σ).
fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// A bad scenario is a configuration error: exit code 2 and one line naming the file and the key, nothing started.
#[test]
fn python_compensator_reports_a_bad_scenario_with_exit_code_2() {
    let python = python();
    require_iceoryx2(&python);
    let run = Run::new("pycomp-badscenario");
    let bad = tests::write_scenario(&run.dir, "bad.toml", "[run]\nduration_s = 600\nrate_hz = 1\ncycle_s = -5\n");
    let out = Command::new(&python)
        .arg(root().join("examples/python/compensator.py"))
        .arg("run")
        .arg("--scenario")
        .arg(&bad)
        .arg("--run-dir")
        .arg(&run.dir)
        .args(["--prefix", &run.prefix])
        .output()
        .expect("run compensator.py");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml") && stderr.contains("cycle_s = -5"), "{stderr}");
    assert!(!run.dir.join("status/compensator.json").exists());
}

#[test]
fn python_compensator_equals_the_rust_one() {
    let python = python();
    require_iceoryx2(&python);
    let expected = 7200; // scenarios/short.toml: 2 h at 1 Hz, 12 cycles of 600 s, a gyro step at 1 h

    let rust = Run::new("pycomp-rust");
    let (probe, stop) = probe_nav(&rust.prefix);
    let rust_wall = launch(&rust, None, &python);
    stop.store(true, Ordering::Relaxed);
    let rust_live = probe.join().expect("probe");
    let py = Run::new("pycomp-python");
    let (probe, stop) = probe_nav(&py.prefix);
    let py_wall = launch(&py, Some(&root().join("examples/python/pipeline.toml")), &python);
    stop.store(true, Ordering::Relaxed);
    let py_live = probe.join().expect("probe");

    // The live streams: every sample once, the same meters_mask, stamps in order (origin ≤ received ≤ published).
    assert_eq!((rust_live.len(), py_live.len()), (expected, expected), "live nav samples (Rust, Python)");
    for (r, p) in rust_live.iter().zip(&py_live) {
        assert_eq!(
            (r.seq, r.meters_mask, r.compensation_id, r.degraded),
            (p.seq, p.meters_mask, p.compensation_id, p.degraded),
            "live {r:?}\n{p:?}"
        );
        assert!(p.origin_ns <= p.received_ns && p.received_ns <= p.published_ns, "stamps out of order: {p:?}");
    }
    assert!(py_live[600..].iter().all(|n| n.meters_mask == 0b111), "all three meters in use after the first cycle");

    // The compensator of the second run really was the Python one.
    let py_log = std::fs::read_to_string(py.dir.join("logs/compensator.log")).unwrap_or_default();
    assert!(py_log.contains("Python compensator"), "not the Python compensator:\n{py_log}");
    assert!(py_log.contains("first sample published since start"), "{py_log}");
    let status = runtime::status::read_status(&py.dir, "compensator")
        .expect("DIR/status/compensator.json written at the first nav sample");
    assert!(status.first_published_mono_ns >= status.started_mono_ns, "{status:?}");

    let (a, b) = (nav_of(&rust), nav_of(&py));
    assert_eq!((a.len(), b.len()), (expected, expected), "nav samples recorded (Rust, Python)\n{}", py.logs());
    let mut ids = std::collections::BTreeSet::new();
    let (mut max_relative, mut bit_equal, mut floats) = (0.0f64, 0usize, 0usize);
    for (r, p) in a.iter().zip(&b) {
        let at = format!("seq {}: Rust {r:?}\nPython {p:?}", r.seq);
        assert_eq!(
            (r.seq, r.compensation_id, r.degraded, r.meters_mask),
            (p.seq, p.compensation_id, p.degraded, p.meters_mask),
            "{at}"
        );
        for (name, x, y) in [
            ("t_s", r.t_s, p.t_s),
            ("velocity_mps", r.velocity_mps, p.velocity_mps),
            ("angle_rad", r.angle_rad, p.angle_rad),
            ("position_m", r.position_m, p.position_m),
            ("sigma_velocity_mps", r.sigma_velocity_mps, p.sigma_velocity_mps),
            ("sigma_angle_rad", r.sigma_angle_rad, p.sigma_angle_rad),
            ("sigma_position_m", r.sigma_position_m, p.sigma_position_m),
        ] {
            assert!(
                close(x, y),
                "{name} differs: {x} vs {y} ({:.3e} relative); {at}",
                (x - y).abs() / x.abs().max(y.abs())
            );
            floats += 1;
            if x.to_bits() == y.to_bits() {
                bit_equal += 1;
            } else {
                max_relative = max_relative.max((x - y).abs() / x.abs().max(y.abs()));
            }
        }
        ids.insert(p.compensation_id);
    }
    // The comparison covers what matters: the uncompensated first cycle, compensations changing every cycle.
    assert!(b.iter().take(600).all(|n| n.degraded == 1 && n.compensation_id == 0), "the first cycle is uncompensated");
    assert!(ids.len() >= 10, "compensation ids seen: {ids:?}");

    // The same run otherwise: the decisions (a mode switch after the gyro step), nothing lost, same counters.
    let (sa, sb) = (rust.summary(), py.summary());
    assert_eq!(tests::switches(&sa), tests::switches(&sb));
    assert!(!tests::switches(&sb).is_empty(), "the scenario switches modes");
    assert_eq!(sb["samples"]["lost"], 0, "{}", sb["samples"]);
    assert_eq!(sa["samples"]["nav"], sb["samples"]["nav"]);
    let (ka, kb) = (stats(&rust), stats(&py));
    for key in ["raw_received", "nav_published", "nav_degraded", "estimates_received", "raw_gaps", "tick_found_data"] {
        assert_eq!(ka[key], kb[key], "stats/compensator.json {key}: Rust {ka}\nPython {kb}");
    }
    assert_eq!(kb["rejected"], serde_json::json!({}), "{kb}");
    assert!(py.leftovers().is_empty(), "shared memory left: {:?}", py.leftovers());
    eprintln!(
        "python_compensator: {expected} nav samples equal ({bit_equal} of {floats} floats bit-equal, the others within {max_relative:.1e} relative); launch wall {:.2} s (Rust compensator) vs {:.2} s (Python); Python max RSS {} KiB",
        rust_wall.as_secs_f64(),
        py_wall.as_secs_f64(),
        kb["max_rss_kib"]
    );
}
