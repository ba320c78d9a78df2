//! Shared helpers of the integration tests: the real binaries, a unique prefix and run directory per test,
//! `launch.sh` runs with a hard time cap, and the run directory's files.
//!
//! Every test gets its own iceoryx2 prefix (pid + counter + test name) and its own temporary run directory,
//! so tests run in parallel; [`Run`] checks on drop that nothing is left in /dev/shm for its prefix.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// The directory of the binaries of the profile these tests were built with; built once per test process
/// (`cargo build --workspace --bins --examples`, a no-op when they are up to date), so the tests never run
/// stale binaries. `SELFORG_TESTS_PREBUILT=1` skips the build (the binaries are already built, and the tree
/// may change while the tests run).
///
/// `--examples` is there for the features, not for the examples: examples may use dev-dependencies, so cargo
/// resolves the features with them, as it does for the test binaries. A plain `--bins` resolves them without
/// (criterion's regex is missing then) and compiles a second zenoh and bridge beside the test build's. With it,
/// this build is a subset of `.ci/run`'s (`--bins --tests --examples`): a no-op there.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let release = !cfg!(debug_assertions);
        let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| root().join("target"));
        if std::env::var_os("SELFORG_TESTS_PREBUILT").is_some_and(|v| v == "1") {
            return target.join(if release { "release" } else { "debug" });
        }
        let mut cargo = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        cargo.current_dir(root()).args(["build", "--quiet", "--workspace", "--bins", "--examples"]);
        if release {
            cargo.arg("--release");
        }
        let status = cargo.status().expect("run cargo build");
        assert!(status.success(), "cargo build --workspace --bins --examples failed");
        std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root().join("target"))
            .join(if release { "release" } else { "debug" })
    })
}

pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A prefix no other test uses: letters, digits and '-'.
pub fn unique_prefix(test: &str) -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name: String = test.chars().filter(|c| c.is_ascii_alphanumeric()).take(20).collect();
    format!("t{}-{n}-{name}", std::process::id())
}

/// A fresh, empty run directory under the system temp dir.
pub fn temp_dir(prefix: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("selforg-tests").join(prefix);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}

/// One pipeline run's identity.
pub struct Run {
    pub prefix: String,
    pub dir: PathBuf,
}

impl Run {
    pub fn new(test: &str) -> Run {
        let prefix = unique_prefix(test);
        let dir = temp_dir(&prefix);
        Run { prefix, dir }
    }

    /// `launch.sh --no-build --scenario S --out DIR --prefix P` plus `extra`, capped at `cap`; returns its output.
    pub fn launch(&self, scenario: &Path, extra: &[&str], cap: Duration) -> Output {
        bin_dir();
        let mut cmd = Command::new(root().join("launch.sh"));
        cmd.args(["--no-build", "--scenario"])
            .arg(scenario)
            .arg("--out")
            .arg(&self.dir)
            .args(["--prefix", &self.prefix]);
        cmd.args(extra);
        cmd.env("SELFORG_BIN_DIR", bin_dir());
        run_capped(cmd, cap)
    }

    /// The run's `summary.json`, read through its type (`records::read_summary`).
    pub fn typed_summary(&self) -> records::Summary {
        records::read_summary(&self.dir).unwrap_or_else(|e| panic!("{e}\n{}", self.logs()))
    }

    /// The run's `summary.json` as JSON, for tests that look at single keys; it is read through its type first,
    /// so every test that reads it checks that it is a [`records::Summary`].
    pub fn summary(&self) -> serde_json::Value {
        let _ = self.typed_summary();
        let path = self.dir.join("summary.json");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}\n{}", path.display(), self.logs()));
        serde_json::from_str(&text).expect("summary.json is JSON")
    }

    /// `loop_warnings` of the run's `summary.json`.
    pub fn loop_warnings(&self) -> records::LoopWarnings {
        self.typed_summary().loop_warnings
    }

    /// Fails the test unless every one of the run's `cycles` estimates was solved and answered: the loop closed
    /// in every cycle (no loop warning at all).
    #[track_caller]
    pub fn assert_loop_closed(&self, cycles: u64) {
        let w = self.loop_warnings();
        assert_eq!((w.cycles, w.cycles_solved), (cycles, cycles), "{w:#?}\n{}", self.logs());
        assert!(!w.any(), "loop warnings in a normal run: {:?}\n{}", w.lines(), self.logs());
    }

    /// All process logs, for failure messages.
    pub fn logs(&self) -> String {
        let mut out = String::new();
        if let Ok(entries) = std::fs::read_dir(self.dir.join("logs")) {
            let mut paths: Vec<_> = entries.flatten().map(|e| e.path()).collect();
            paths.sort();
            for p in paths {
                let text = std::fs::read_to_string(&p).unwrap_or_default();
                let tail: Vec<&str> = text.lines().rev().take(40).collect();
                out.push_str(&format!("--- {} (last lines)\n", p.display()));
                for line in tail.iter().rev() {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
        out
    }

    /// Entries iceoryx2 left in /dev/shm or /tmp/iceoryx2 for this prefix (the global_mgmt file excepted).
    pub fn leftovers(&self) -> Vec<PathBuf> {
        protocol::shm_entries_for_prefix(&self.prefix)
            .into_iter()
            .filter(|p| !p.to_string_lossy().contains("global_mgmt"))
            .collect()
    }

    /// Fails the test, naming what was left and showing the processes' logs, if the run left
    /// anything of its prefix in shared memory ([`Run::leftovers`]).
    #[track_caller]
    pub fn assert_no_leftovers(&self) {
        let left = self.leftovers();
        assert!(left.is_empty(), "shared memory left for {}: {left:?}\n{}", self.prefix, self.logs());
    }
}

impl Drop for Run {
    /// Releases the prefix's global management file (iceoryx2 keeps one per prefix by design) and, when the
    /// test passed, removes the run directory (a failed test keeps it for inspection).
    fn drop(&mut self) {
        let _ = protocol::release_prefix(&self.prefix);
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// Runs `cmd` with its output captured, failing the test if it takes longer than `cap` (its process group gets
/// SIGINT, so launch.sh cleans up, then SIGKILL 20 s later: [`runtime::capped`]).
pub fn run_capped(mut cmd: Command, cap: Duration) -> Output {
    let run = runtime::capped::run_capped(&mut cmd, cap, Duration::from_secs(20)).expect("spawn");
    if run.exceeded {
        panic!(
            "{:?} exceeded its cap of {cap:?} ({:?} elapsed); output: {:?}",
            cmd.get_program(),
            run.elapsed,
            String::from_utf8_lossy(&run.output.stderr)
        );
    }
    run.output
}

/// A scenario file written into the run directory (tests compose small scenarios of their own).
pub fn write_scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write scenario");
    path
}

/// Path of a shipped scenario.
pub fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join(name)
}

/// The text of scenario `text` (named `origin`) with `[run]` keys set, through its typed form
/// ([`scenario::ScenarioEdit`]) and checked as a scenario.
pub fn with_run(text: &str, origin: &str, keys: &[(scenario::RunKey, f64)]) -> String {
    let mut edit = scenario::ScenarioEdit::new(text, origin).unwrap();
    for &(key, value) in keys {
        edit.set_run(key, value).unwrap();
    }
    edit.finish(Some(&format!("{origin}, edited by the test")), origin).unwrap_or_else(|e| panic!("{e}")).0
}

/// [`with_run`] on the file `scenarios/NAME`.
pub fn scenario_with_run(name: &str, keys: &[(scenario::RunKey, f64)]) -> String {
    with_run(&std::fs::read_to_string(scenario(name)).unwrap(), name, keys)
}

/// One row of the nav record (DIR/records/nav-*.arrow or nav.csv): simulated time and the compensated /
/// uncompensated position error [m] (NaN without truth).
#[derive(Debug, Clone, Copy)]
pub struct NavError {
    pub t_s: f64,
    pub compensated_position_m: f64,
    pub uncompensated_position_m: f64,
}

/// The position errors of a run, read through the typed reader of the nav record (`records::nav_rows`), by `seq`.
pub fn nav_errors(dir: &Path) -> Vec<NavError> {
    let records = dir.join("records");
    let rows = records::nav_rows(&records).unwrap_or_else(|e| panic!("{}: {e}", records.display()));
    rows.iter()
        .map(|r| NavError {
            t_s: r.nav.t_s,
            compensated_position_m: r.compensated_error_position_m(),
            uncompensated_position_m: r.uncompensated_error_position_m(),
        })
        .collect()
}

/// RMS of the compensated position error over samples with from_s ≤ t < to_s.
pub fn compensated_rms_m(errors: &[NavError], from_s: f64, to_s: f64) -> f64 {
    let window: Vec<f64> =
        errors.iter().filter(|e| e.t_s >= from_s && e.t_s < to_s).map(|e| e.compensated_position_m).collect();
    assert!(!window.is_empty(), "no nav samples in [{from_s}, {to_s})");
    (window.iter().map(|x| x * x).sum::<f64>() / window.len() as f64).sqrt()
}

/// The scenario text with every `[[fault]]` entry removed (the same run without the fault).
pub fn without_faults(text: &str) -> String {
    let mut out = String::new();
    let mut in_fault = false;
    for line in text.lines() {
        let trimmed = line.trim_start();
        if trimmed.starts_with('[') {
            in_fault = trimmed.starts_with("[[fault]]");
        }
        if !in_fault {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The switches of a summary as (cycle, from, to).
pub fn switches(summary: &serde_json::Value) -> Vec<(u64, String, String)> {
    summary["switches"]
        .as_array()
        .expect("switches")
        .iter()
        .map(|s| {
            (
                s["cycle"].as_u64().unwrap(),
                s["from"].as_str().unwrap().to_string(),
                s["to"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}
