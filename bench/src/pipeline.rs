//! Pipeline runs: a scenario file per load, one `launch.sh` run per setting, and what each run measured (the
//! per-hop histograms every process saved in `DIR/latency/`, the losses, the publishing rate).
//!
//! - Load: open loop at a fixed rate (the scenario's `rate_hz` with `speed = 1`; sensor-sim sends sample k at
//!   its intended time and never waits for a consumer, a full buffer loses samples), or as fast as possible
//!   (`speed = 0`: every sender blocks while a buffer is full, nothing is lost, queues fill up).
//! - Wait: [`WaitSetting`] — everyone blocks (scheduled freely, or pinned with `launch.sh --pin`: the raw → nav
//!   path on one CPU, the estimator and the supervisor on the other), the processes on the raw → nav path spin
//!   (compensator, recorder), or all five spin (`launch.sh --busy-poll`). Per-process busy-poll goes through `SELFORG_BIN_DIR`: a
//!   directory of two-line wrapper scripts that add `--busy-poll` to `run` of the chosen processes, so
//!   `launch.sh` itself runs unchanged.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use protocol::ProcessName;
use runtime::LatencyHistogram;
use scenario::{RunKey, ScenarioEdit};
use serde::Serialize;

/// The five processes of the pipeline, as `launch.sh` starts them.
pub const PROCESSES: [&str; 5] = ["recorder", "estimator", "compensator", "supervisor", "sensor-sim"];

/// Who spins in a pipeline run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum WaitSetting {
    /// Every process blocks in a WaitSet, wherever the scheduler puts it.
    Blocking,
    /// Every process blocks, pinned by `launch.sh --pin`: sensor-sim, compensator and recorder (the raw → nav
    /// path) on CPU 0, estimator and supervisor on the other CPUs.
    BlockingPinned,
    /// The compensator and the recorder (both ends of the raw → nav path) spin; the others block.
    BusyPollPath,
    /// All five processes spin (`launch.sh --busy-poll`).
    BusyPollAll,
}

impl WaitSetting {
    /// All, in report order.
    pub const ALL: [WaitSetting; 4] =
        [WaitSetting::Blocking, WaitSetting::BlockingPinned, WaitSetting::BusyPollPath, WaitSetting::BusyPollAll];

    /// Name on the command line and in `latency.json`.
    pub fn name(self) -> &'static str {
        match self {
            WaitSetting::Blocking => "blocking",
            WaitSetting::BlockingPinned => "blocking-pinned",
            WaitSetting::BusyPollPath => "busy-poll-path",
            WaitSetting::BusyPollAll => "busy-poll-all",
        }
    }

    /// The setting called `name`.
    pub fn from_name(name: &str) -> Option<WaitSetting> {
        WaitSetting::ALL.into_iter().find(|w| w.name() == name)
    }

    /// The processes that spin.
    pub fn busy_processes(self) -> &'static [&'static str] {
        match self {
            WaitSetting::Blocking | WaitSetting::BlockingPinned => &[],
            WaitSetting::BusyPollPath => &["compensator", "recorder"],
            WaitSetting::BusyPollAll => &PROCESSES,
        }
    }

    /// Whether the receivers of the raw → nav path (compensator, recorder) spin.
    pub fn path_spins(self) -> bool {
        !self.blocks()
    }

    /// Whether every process blocks (pinned or not).
    pub fn blocks(self) -> bool {
        matches!(self, WaitSetting::Blocking | WaitSetting::BlockingPinned)
    }
}

/// One pipeline run to make.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub wait: WaitSetting,
    /// Open loop at this rate \[samples per wall second\]; `None`: as fast as possible.
    pub rate_hz: Option<f64>,
    /// Samples in the run.
    pub samples: u64,
    /// Samples at the start left out of [`STEADY_RAW_TO_NAV`] (processes connect, pages fault in, first-time
    /// code paths run).
    pub warmup_samples: u64,
}

/// Stem of the raw → nav histogram after the warm-up ([`RunSpec::warmup_samples`]), built from the recorder's
/// `records/nav.csv` (its `latency_us` column is the same measurement as `raw_to_nav`, per sample).
pub const STEADY_RAW_TO_NAV: &str = "raw_to_nav_steady";

impl RunSpec {
    /// `100hz`, `1000hz`, …, or `afap`.
    pub fn load_name(&self) -> String {
        match self.rate_hz {
            Some(r) => format!("{}hz", r.round() as u64),
            None => "afap".to_string(),
        }
    }
}

/// Where the pipeline comes from and where runs go.
#[derive(Debug, Clone)]
pub struct Env {
    /// The repository root (`launch.sh`, `scenarios/default.toml`).
    pub root: PathBuf,
    /// The directory of the pipeline's binaries (`SELFORG_BIN_DIR` of `launch.sh`).
    pub bin_dir: PathBuf,
    /// Scratch space: scenario files, wrapper scripts, run directories.
    pub work: PathBuf,
}

/// Estimator cycles per open-loop run: few, so that the lockstep wait at each boundary is rare.
pub const OPEN_LOOP_CYCLES: f64 = 4.0;

/// Cycle length of an as-fast-as-possible run \[simulated s\], as in the reference scenario (1 Hz samples).
pub const AFAP_CYCLE_S: f64 = 3600.0;

/// `samples` rounded up to whole cycles of [`AFAP_CYCLE_S`] (when longer than one): the estimator closes a
/// cycle only when it is full, so a partial last cycle would never bring its estimate and the recorder would
/// end the run incomplete, by its grace timeout.
pub fn afap_samples(samples: u64) -> u64 {
    let per_cycle = AFAP_CYCLE_S as u64;
    if samples > per_cycle { samples.div_ceil(per_cycle) * per_cycle } else { samples }
}

/// The scenario of `spec`: `base` (the reference scenario's text) with its `[run]` clock replaced and its
/// faults removed. Open loop: `rate_hz` = the rate, `speed = 1`, [`OPEN_LOOP_CYCLES`] cycles. As fast as
/// possible: 1 Hz samples, `speed = 0`, cycles of [`AFAP_CYCLE_S`].
pub fn scenario_toml(base: &str, spec: &RunSpec) -> Result<String, scenario::EditError> {
    let (rate_hz, speed, duration_s, cycle_s) = match spec.rate_hz {
        Some(r) => {
            let duration = spec.samples as f64 / r;
            (r, 1.0, duration, duration / OPEN_LOOP_CYCLES)
        }
        None => {
            let duration = spec.samples as f64;
            (1.0, 0.0, duration, AFAP_CYCLE_S.min(duration))
        }
    };
    let mut edit = ScenarioEdit::new(base, "scenarios/default.toml")?;
    edit.set_run(RunKey::DurationS, duration_s)?
        .set_run(RunKey::RateHz, rate_hz)?
        .set_run(RunKey::Speed, speed)?
        .set_run(RunKey::CycleS, cycle_s)?
        .retain_faults(|_| false);
    let header = format!(
        "Generated by selforg-bench from scenarios/default.toml: {} samples, {}, faults removed.",
        spec.samples,
        match spec.rate_hz {
            Some(r) => format!("open loop at {r} Hz"),
            None => "as fast as possible".to_string(),
        }
    );
    edit.text(Some(&header))
}

/// Samples the pipeline did not deliver, from every process that counts them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Loss {
    /// The recorder's `samples.lost` (raw gaps + raw samples without nav).
    pub recorder_lost: u64,
    /// Samples of the scenario without a nav sample at the recorder.
    pub nav_missing: u64,
    /// Raw samples the estimator never saw.
    pub estimator_raw_gaps: u64,
    /// Raw samples the compensator never saw.
    pub compensator_raw_gaps: u64,
}

impl Loss {
    /// Nothing lost anywhere.
    pub fn is_zero(&self) -> bool {
        *self == Loss::default()
    }
}

/// What one run measured.
pub struct RunResult {
    pub spec: RunSpec,
    /// The run directory.
    pub dir: PathBuf,
    /// The recorder saw the run complete.
    pub complete: bool,
    pub loss: Loss,
    /// Samples sensor-sim published and the wall time it took (from its log).
    pub published: u64,
    pub published_s: f64,
    /// Every `DIR/latency/STEM.hdr`, by stem (ns).
    pub hops: BTreeMap<String, LatencyHistogram>,
    /// Wall time of the whole `launch.sh` run \[s\].
    pub wall_s: f64,
    /// The machine's 1-minute load average just before the run (other work adds noise).
    pub load_before: f64,
    /// How late a bench thread's [`PROBE_PERIOD`] timer woke up while the run went on (ns): the stalls of the
    /// machine itself (host scheduling of the vCPUs, the kernel), which hit the pipeline's samples too.
    pub machine_lateness: LatencyHistogram,
    /// CPU time of each process of the run (user + kernel, from its `DIR/stats/NAME.json`) \[s\], in
    /// [`CPU_PROCESSES`] order; a process without a stats file is left out.
    pub cpu_s: Vec<(String, f64)>,
}

/// The processes whose CPU time a run reports.
pub const CPU_PROCESSES: [ProcessName; 5] = [
    ProcessName::SensorSim,
    ProcessName::Estimator,
    ProcessName::Supervisor,
    ProcessName::Compensator,
    ProcessName::Recorder,
];

/// CPU time of each process of the run in `dir` ([`RunResult::cpu_s`]).
fn cpu_of_processes(dir: &Path) -> Vec<(String, f64)> {
    let run_dir = runtime::RunDir::new(dir);
    CPU_PROCESSES
        .iter()
        .filter_map(|p| {
            let figures = runtime::ProcessFigures::read(&run_dir, p.as_str()).ok().flatten()?;
            Some((p.as_str().to_string(), figures.cpu_s()))
        })
        .collect()
}

/// Period of the machine-stall probe: long enough not to load the machine, short enough that every stall of
/// a few ms overlaps a wake-up.
pub const PROBE_PERIOD: Duration = Duration::from_millis(5);

/// A thread that sleeps [`PROBE_PERIOD`] at a time and records how late it woke up, until `stop`.
fn machine_probe(stop: std::sync::Arc<std::sync::atomic::AtomicBool>) -> std::thread::JoinHandle<LatencyHistogram> {
    std::thread::spawn(move || {
        let mut lateness = LatencyHistogram::new();
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let due_ns = protocol::monotonic_ns() + PROBE_PERIOD.as_nanos() as u64;
            std::thread::sleep(PROBE_PERIOD);
            lateness.record_since(due_ns, protocol::monotonic_ns());
        }
        lateness
    })
}

impl RunResult {
    /// Samples per wall second sensor-sim published (0 when unknown).
    pub fn published_rate_hz(&self) -> f64 {
        if self.published_s > 0.0 { self.published as f64 / self.published_s } else { 0.0 }
    }
}

/// Runs `spec` through `launch.sh` under `prefix` into `env.work/runs/NAME`, capped at `cap`.
pub fn run(env: &Env, spec: &RunSpec, prefix: &str, cap: Duration) -> anyhow::Result<RunResult> {
    let name = format!("{}-{}", spec.wait.name(), spec.load_name());
    let scenario_path = env.work.join("scenarios").join(format!("{}.toml", spec.load_name()));
    let base_path = env.root.join("scenarios/default.toml");
    let base = std::fs::read_to_string(&base_path).with_context(|| format!("cannot read {}", base_path.display()))?;
    write(&scenario_path, &scenario_toml(&base, spec)?)?;
    let dir = env.work.join("runs").join(&name);

    let mut cmd = Command::new(env.root.join("launch.sh"));
    cmd.arg("--no-build").arg("--scenario").arg(&scenario_path).arg("--out").arg(&dir).args(["--prefix", prefix]);
    let bin_dir = match spec.wait {
        WaitSetting::Blocking => env.bin_dir.clone(),
        WaitSetting::BlockingPinned => {
            cmd.arg("--pin");
            env.bin_dir.clone()
        }
        WaitSetting::BusyPollAll => {
            cmd.arg("--busy-poll");
            env.bin_dir.clone()
        }
        WaitSetting::BusyPollPath => wrapper_dir(env, spec.wait)?,
    };
    cmd.env("SELFORG_BIN_DIR", &bin_dir);
    let load_before = crate::machine::loadavg()[0];
    let started = Instant::now();
    let stop_probe = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let probe = machine_probe(stop_probe.clone());
    let output = run_capped(cmd, cap).with_context(|| format!("launch.sh for {name}"));
    stop_probe.store(true, std::sync::atomic::Ordering::Relaxed);
    let machine_lateness = probe.join().unwrap_or_default();
    stop_leftovers(&dir, prefix);
    let output = output?;
    let wall_s = started.elapsed().as_secs_f64();
    let summary_path = records::summary::summary_path(&dir);
    if !summary_path.exists() {
        bail!("{name}: no {}; launch.sh said:\n{}", summary_path.display(), String::from_utf8_lossy(&output.stderr));
    }
    let summary = records::read_summary(&dir)?;
    let loss = Loss {
        recorder_lost: summary.samples.lost,
        nav_missing: summary.samples.nav_missing,
        estimator_raw_gaps: raw_gaps(&dir, "estimator"),
        compensator_raw_gaps: raw_gaps(&dir, "compensator"),
    };
    let (published, published_s) = published(&dir.join("logs/sensor-sim.log")).unwrap_or((0, 0.0));
    let mut hops = load_hops(&dir.join("latency"))?;
    if spec.rate_hz.is_some() {
        hops.insert(STEADY_RAW_TO_NAV.to_string(), steady_raw_to_nav(&dir.join("records"), spec.warmup_samples)?);
    }
    let cpu_s = cpu_of_processes(&dir);
    Ok(RunResult {
        spec: spec.clone(),
        complete: summary.complete,
        loss,
        published,
        published_s,
        hops,
        dir,
        wall_s,
        load_before,
        machine_lateness,
        cpu_s,
    })
}

/// Stops the processes of this run that `launch.sh` left behind (a run that hit its cap, or a launcher that
/// died): those in `DIR/pids/*.pid` whose environment names this run's prefix. SIGINT, then SIGKILL after 5 s.
fn stop_leftovers(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir.join("pids")) else { return };
    let marker = format!("SELFORG_PREFIX={prefix}");
    let ours = |pid: i32| {
        std::fs::read(format!("/proc/{pid}/environ"))
            .is_ok_and(|env| env.split(|b| *b == 0).any(|kv| kv == marker.as_bytes()))
    };
    let pids: Vec<i32> = entries
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path()).ok()?.trim().parse().ok())
        .filter(|pid| ours(*pid))
        .collect();
    if pids.is_empty() {
        return;
    }
    eprintln!("selforg-bench: stopping processes launch.sh left running: {pids:?}");
    let _ = std::fs::write(dir.join(".stopping"), "");
    for signal in [libc::SIGINT, libc::SIGKILL] {
        for &pid in &pids {
            // SAFETY: signalling a process of this run (checked by its prefix above).
            unsafe { libc::kill(pid, signal) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while pids.iter().any(|p| ours(*p)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

/// `raw_gaps` of `DIR/stats/PROCESS.json`; 0 when absent or unreadable.
fn raw_gaps(dir: &Path, process: &str) -> u64 {
    #[derive(serde::Deserialize)]
    struct RawGaps {
        #[serde(default)]
        raw_gaps: u64,
    }
    std::fs::read(dir.join("stats").join(format!("{process}.json")))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<RawGaps>(&bytes).ok())
        .map_or(0, |s| s.raw_gaps)
}
/// `(samples, seconds)` of sensor-sim's last "finished after N samples in X s" log line. X is printed with
/// 10 ms resolution, so the time is taken from the millisecond stamps of that line and of the "publishing …"
/// line before it when both are there (X otherwise).
pub fn published(log: &Path) -> Option<(u64, f64)> {
    let text = std::fs::read_to_string(log).ok()?;
    let lines: Vec<&str> = text.lines().collect();
    let end = lines.iter().rposition(|l| l.contains(" after ") && l.contains(" samples in "))?;
    let line = lines[end];
    let after = line.split(" after ").nth(1)?;
    let n: u64 = after.split_whitespace().next()?.parse().ok()?;
    let printed: f64 = after.split(" samples in ").nth(1)?.split_whitespace().next()?.parse().ok()?;
    let start = lines[..end].iter().rposition(|l| l.contains(": publishing "));
    let stamped = start.and_then(|start| {
        let d = stamp_s(line)? - stamp_s(lines[start])?;
        Some(if d < 0.0 { d + 86_400.0 } else { d })
    });
    // The stamps bracket the loop (plus a checkpoint), so they may only exceed the printed time a little.
    let seconds = match stamped {
        Some(d) if d > 0.0 && (d - printed).abs() <= 0.02 + 0.01 * printed => d,
        _ => printed,
    };
    Some((n, seconds))
}

/// Seconds of the day of a log line's `YYYY-MM-DDTHH:MM:SS.mmmZ` stamp.
fn stamp_s(line: &str) -> Option<f64> {
    let time = line.get(11..23)?;
    let mut parts = time.split(':');
    let h: f64 = parts.next()?.parse().ok()?;
    let m: f64 = parts.next()?.parse().ok()?;
    let s: f64 = parts.next()?.parse().ok()?;
    Some(h * 3600.0 + m * 60.0 + s)
}

/// raw → nav of the samples with `seq ≥ warmup_samples`, from the `latency_us` column of a recorder's nav record
/// in `records` (Arrow or CSV, read through `records::read_nav`).
pub fn steady_raw_to_nav(records: &Path, warmup_samples: u64) -> anyhow::Result<LatencyHistogram> {
    let mut histogram = LatencyHistogram::new();
    records::read_nav(records, |row| {
        if row.nav.seq >= warmup_samples && row.latency_us.is_finite() {
            histogram.record_since(0, (row.latency_us * 1000.0).round() as u64);
        }
    })
    .with_context(|| format!("the nav record in {}", records.display()))?;
    Ok(histogram)
}

/// Every `STEM.hdr` of `dir`.
pub fn load_hops(dir: &Path) -> anyhow::Result<BTreeMap<String, LatencyHistogram>> {
    let mut hops = BTreeMap::new();
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(hops),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", dir.display())),
    };
    for entry in entries {
        let path = entry?.path();
        if path.extension().is_some_and(|x| x == "hdr")
            && let Some(stem) = path.file_stem().and_then(|s| s.to_str())
            && let Some(h) = LatencyHistogram::load(&path)?
        {
            hops.insert(stem.to_string(), h);
        }
    }
    Ok(hops)
}

/// A directory of wrappers around `env.bin_dir`'s binaries that add `--busy-poll` to `run` of the processes
/// of `wait` (and pass everything else through).
fn wrapper_dir(env: &Env, wait: WaitSetting) -> anyhow::Result<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    let dir = env.work.join(format!("bin-{}", wait.name()));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let real = std::fs::canonicalize(&env.bin_dir).with_context(|| format!("{}", env.bin_dir.display()))?;
    for name in PROCESSES.iter().copied().chain(["selforg-bus"]) {
        let exe = real.join(name);
        let script = if wait.busy_processes().contains(&name) {
            format!(
                "#!/bin/sh\n# selforg-bench: {name} with --busy-poll\nif [ \"$1\" = run ]; then exec '{}' \"$@\" --busy-poll; fi\nexec '{}' \"$@\"\n",
                exe.display(),
                exe.display()
            )
        } else {
            format!("#!/bin/sh\nexec '{}' \"$@\"\n", exe.display())
        };
        let path = dir.join(name);
        write(&path, &script)?;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))?;
    }
    Ok(dir)
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("cannot create {}", parent.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `cmd` in its own process group with its output captured; after `cap` the group gets SIGINT (so
/// `launch.sh` stops its processes), then SIGKILL 15 s later, and the run fails ([`runtime::capped`]).
pub fn run_capped(mut cmd: Command, cap: Duration) -> anyhow::Result<std::process::Output> {
    let run = runtime::capped::run_capped(&mut cmd, cap, Duration::from_secs(15)).context("cannot start")?;
    let output = run.output;
    if run.exceeded {
        bail!("stopped after the time cap of {cap:?}:\n{}", String::from_utf8_lossy(&output.stderr));
    }
    if !output.status.success() {
        bail!("failed ({}):\n{}", output.status, String::from_utf8_lossy(&output.stderr));
    }
    Ok(output)
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "# comment\n[run]\nduration_s = 86400      # 24 h\nrate_hz = 1.0\nspeed = 0\ncycle_s = 3600\nseed = 1966\n\n[noise]\nvelocity_mps = 0.05\n\n[[fault]]               # gyro\nat_s = 43200\nparam = \"gyro_drift_radps\"\nstep = 2.4e-8\n\n[sprt]\nalpha = 1e-3\n";

    #[test]
    fn scenario_clock_is_replaced_and_faults_removed() {
        let spec = RunSpec { wait: WaitSetting::Blocking, rate_hz: Some(1000.0), samples: 20_000, warmup_samples: 250 };
        let text = scenario_toml(BASE, &spec).unwrap();
        let doc: toml::Table = text.parse().unwrap();
        let run = |key: &str| doc["run"][key].as_float();
        assert_eq!(
            (run("duration_s"), run("rate_hz"), run("speed"), run("cycle_s")),
            (Some(20.0), Some(1000.0), Some(1.0), Some(5.0))
        );
        assert_eq!(doc["run"]["seed"].as_integer(), Some(1966));
        assert!(doc["fault"].as_array().unwrap().is_empty(), "{text}");
        assert_eq!(doc["sprt"]["alpha"].as_float(), Some(1e-3));

        let afap = scenario_toml(BASE, &RunSpec { rate_hz: None, samples: 500, ..spec }).unwrap();
        assert!(afap.contains("duration_s = 500.0\n") && afap.contains("speed = 0.0\n"));
        assert!(afap.contains("cycle_s = 500.0\n"), "{afap}");
    }

    #[test]
    fn steady_state_leaves_out_the_warm_up_and_names_bad_lines() {
        let dir = std::env::temp_dir().join(format!("selforg-bench-nav-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("nav.csv");
        let mut text = records::nav_csv::nav_header() + "\n";
        for (seq, latency_us) in [(0, 5000.0), (1, 40.0), (2, 60.0), (3, f64::NAN)] {
            let nav = protocol::payloads::NavSample { seq, t_s: seq as f64 * 1e-3, ..Default::default() };
            records::nav_csv::write_nav_line(&mut text, &records::NavRow { nav, truth: None, latency_us });
            text.push('\n');
        }
        std::fs::write(&csv, &text).unwrap();
        let h = steady_raw_to_nav(&dir, 1).unwrap();
        assert_eq!(h.count(), 2, "seq 0 is warm-up, seq 3 has no latency");
        assert!(h.histogram().max() < 61_000, "the 5 ms warm-up sample is left out");
        let bad: Vec<&str> = text.lines().take(2).collect();
        std::fs::write(&csv, bad.join("\n").replace(",5000", ",abc") + "\n").unwrap();
        let err = format!("{:#}", steady_raw_to_nav(&dir, 0).err().expect("a bad latency is an error"));
        assert!(err.contains("nav.csv:2") && err.contains("abc"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn published_line_is_parsed() {
        let dir = std::env::temp_dir().join(format!("selforg-bench-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("sensor-sim.log");
        std::fs::write(
            &log,
            "2026-12-14T03:25:24.384Z sensor-sim: publishing 20000 samples\n2026-12-14T03:25:44.387Z sensor-sim: finished after 20000 samples in 20.00 s (next seq 20000); raw sender: SendStats { sent: 20000 }\n",
        )
        .unwrap();
        // The stamps (20.003 s apart) are finer than the printed 20.00 s.
        let (n, s) = published(&log).unwrap();
        assert_eq!(n, 20000);
        assert!((s - 20.003).abs() < 1e-9, "{s}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
