//! One run: start the pipeline's processes, keep them running (restart policy), inject the faults, show
//! progress, and stop everything cleanly at the end or on request.
//!
//! The launcher blocks on one channel of events: a process ended (one thread per child waits for it), a
//! checkpoint or status file changed (inotify, [`crate::watch`]), or a stop was requested (the `stop`
//! receiver given to [`run`]: the binary's SIGINT/SIGTERM, or a test); timers (a respawn's delay, a
//! wall-clock fault, the end of a stall, the shutdown's escalation, the progress line) are the wait's timeout.
//!
//! Readiness and recoveries come from the status files the processes write at their first publication
//! (`runtime::status`): a SIGKILLed process has recovered when its new instance's status appears, and the
//! time to recover is that status's CLOCK_MONOTONIC stamp minus the kill's.
//!
//! Stalls: every process beats (`DIR/status/NAME.beat`, `runtime::heartbeat`) with the timeout the launcher
//! gives it (`SELFORG_HEARTBEAT_TIMEOUT_S`); the launcher reads each instance's file at the moments
//! [`crate::liveness::BeatWatch`] names (last beat + timeout; every period while starting or stalled), which
//! are among the wait's timers. A stall is logged (`selforg: estimator stalled: no heartbeat for 2.00 s …`),
//! recorded (`faults.json` → `stalled`) and, with `on_stall = "restart"`, ended with SIGKILL, so the restart
//! policy respawns the process; its recovery is the next beat (of the same instance, or of the new one).
//!
//! The end: when the process with `ends_run` (the recorder) has finished, or is down for good, every process
//! gets SIGINT (one the launcher stopped gets SIGCONT first, 100 ms before); those still running after the
//! pipeline's `escalation_s` get SIGTERM, then SIGKILL. A stop request does the same at once: the recorder
//! then writes the summary of the incomplete run.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender};
use protocol::ProcessName;
use records::LoopWarnings;
use runtime::status::{Exit, monotonic_ns, read_status};

use crate::child::{self, StartSpec, signal, signal_name};
use crate::config::run_scenario_path;
use crate::liveness::{BeatWatch, Change};
use crate::plan::Plan;
use crate::policy::{Decision, Ending, NoRestart, OnStall, Restarts};
use crate::progress::{self, Progress};
use crate::records::{Injected, Moment, RecordError, Records, Recovery, Restart, Stalled};
use crate::spec::When;

/// Why a run stopped early: the signal (SIGINT, SIGTERM) or `None` for a request from a caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StopRequest {
    pub signal: Option<i32>,
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub run_dir: PathBuf,
    pub prefix: String,
    pub wall_s: f64,
    /// The stop request that ended the run early, if any.
    pub stopped: Option<StopRequest>,
    pub summary_written: bool,
    /// iceoryx2 entries left for the prefix (its global management file excepted, which is kept by design).
    pub shm_left: usize,
    pub restarts: usize,
    /// The process that exited with a configuration error (exit code 2), which ended the run early.
    pub config_error: Option<String>,
    /// `loop_warnings` of the summary (`None` without a summary, or one without the key).
    pub loop_warnings: Option<LoopWarnings>,
}

/// Exit code of a run whose summary was written but whose estimation loop never closed: estimates arrived and
/// none of them was solved, so nothing was compensated (see the crate docs).
pub const LOOP_NOT_CLOSED_CODE: u8 = 3;

impl Outcome {
    /// The launcher's one final line.
    pub fn final_line(&self) -> String {
        let summary = if self.summary_written {
            format!("summary {}", self.run_dir.join("summary.json").display())
        } else {
            format!("no summary.json was written (see {})", self.run_dir.join("logs/recorder.log").display())
        };
        let how = match (&self.config_error, self.stopped) {
            (Some(name), _) => {
                format!(
                    "stopped after {:.3} s: {name} exited with a configuration error (an incomplete run)",
                    self.wall_s
                )
            }
            (None, None) if self.loop_never_closed() => {
                format!("done in {:.3} s, but the loop never closed (no cycle was solved)", self.wall_s)
            }
            (None, None) => format!("done in {:.3} s", self.wall_s),
            (None, Some(StopRequest { signal: Some(s) })) => {
                format!("stopped by {} after {:.3} s (an incomplete run)", signal_name(s), self.wall_s)
            }
            (None, Some(StopRequest { signal: None })) => {
                format!("stopped on request after {:.3} s (an incomplete run)", self.wall_s)
            }
        };
        format!(
            "selforg: {how}; {summary}; run directory {}; shared-memory entries left for prefix {}: {}",
            self.run_dir.display(),
            self.prefix,
            self.shm_left
        )
    }

    /// Whether the summary says that estimates arrived and none was solved.
    pub fn loop_never_closed(&self) -> bool {
        self.loop_warnings.as_ref().is_some_and(LoopWarnings::never_closed)
    }

    /// The loop warnings as the launcher prints them (each after `selforg: `): `the loop did not close: 24 of 24
    /// cycles without a solution, compensation unchanged (first: cycle 0: …)` when no cycle was solved, and a
    /// `loop warning: …` line for every other kind with a count. None for a run whose loop closed every cycle.
    pub fn loop_lines(&self) -> Vec<String> {
        let Some(w) = &self.loop_warnings else { return Vec::new() };
        w.lines()
            .into_iter()
            .enumerate()
            .map(|(k, line)| {
                if k == 0 && w.never_closed() {
                    format!("the loop did not close: {line}")
                } else {
                    format!("loop warning: {line}")
                }
            })
            .collect()
    }

    /// The exit code of `selforg launch` (crate docs): 2 a configuration error, 128 + N stopped by signal N, 0
    /// the summary was written, [`LOOP_NOT_CLOSED_CODE`] written but no cycle solved, 1 no summary.
    pub fn exit_code(&self) -> u8 {
        match self.stopped {
            _ if self.config_error.is_some() => Exit::Config.code(),
            Some(StopRequest { signal: Some(s) }) => (128 + s) as u8,
            _ if self.summary_written && self.loop_never_closed() => LOOP_NOT_CLOSED_CODE,
            _ if self.summary_written => Exit::Ok.code(),
            _ => Exit::Failure.code(),
        }
    }
}

/// What can go wrong once the run has started.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("cannot prepare the run directory {path}: {source}")]
    RunDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start {process} ({program}): {source}")]
    Start {
        process: String,
        program: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// Says something on stderr, one line.
fn say(message: &str) {
    eprintln!("selforg: {message}");
}

enum Event {
    Ended { slot: usize, pid: u32, status: ExitStatus },
    Files,
}

/// One process of the pipeline.
struct Slot {
    plan: crate::plan::ProcessPlan,
    pid: Option<u32>,
    started: Instant,
    restarts: Restarts,
    /// A respawn waiting for its delay: (due, the previous instance's exit code, restart number, delay).
    respawn: Option<(Instant, i32, u32, Duration)>,
    /// Down for good (finished, or not restarted).
    done: bool,
    /// Why it stays down (for recoveries waiting on it).
    down_why: Option<String>,
    /// The running instance's heartbeat as followed.
    beat: Option<BeatWatch>,
    /// A stall waiting for its recovery: (index in `faults.json` → `stalled`, restarted by the launcher, when it
    /// was reported [mono ns]).
    open_stall: Option<(usize, bool, u64)>,
    /// Why the launcher ended the instance (for the restart's record).
    kill_cause: Option<String>,
}

enum Action {
    Kill,
    Stall(f64),
}

struct Trigger {
    fault: usize,
    slot: usize,
    when: When,
    action: Action,
    fired: bool,
    /// Due while its process was between two instances: logged once, injected once it runs again.
    deferred: bool,
}

/// A kill whose recovery is watched.
struct Watch {
    fault: usize,
    slot: usize,
    old_pid: u32,
    kill_mono_ns: u64,
    /// The new instance and when it was started (after the kill) [s].
    respawned: Option<(u32, f64)>,
    deadline: Instant,
}

/// A stalled process to continue: (due, fault, slot, pid, SIGSTOP's stamp).
struct Resume(Instant, usize, usize, u32, u64);

/// How long a killed process may take to publish again before its recovery counts as failed.
const RECOVERY_DEADLINE: Duration = Duration::from_secs(60);

fn seconds_since(from_mono_ns: u64, to_mono_ns: u64) -> f64 {
    let s = to_mono_ns.saturating_sub(from_mono_ns) as f64 / 1e9;
    (s * 1e6).round() / 1e6
}

/// Prepares the run directory: the sub-directories, an earlier run's files removed (unless resuming), the
/// run's scenario written.
fn prepare_dir(plan: &Plan) -> Result<PathBuf, RunError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RunError::RunDir { path, source }
    };
    let dir = &plan.run_dir;
    for sub in ["pids", "logs", "checkpoints", "latency", "records", "stats", "status"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(io(&dir.join(sub)))?;
    }
    let dir = dir.canonicalize().map_err(io(dir))?;
    let mut clear: Vec<&str> = vec!["status"];
    if !plan.resume {
        clear.extend(["checkpoints", "latency", "records", "stats", "logs"]);
        for name in ["summary.json", "faults.jsonl", "progress.json"] {
            let _ = std::fs::remove_file(dir.join(name));
        }
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.path().extension().is_some_and(|x| x == "svg") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
    for sub in clear {
        let sub = dir.join(sub);
        for e in std::fs::read_dir(&sub).map_err(io(&sub))?.flatten() {
            let p = e.path();
            let removed = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
            removed.map_err(io(&p))?;
        }
    }
    let path = run_scenario_path(&dir);
    std::fs::write(&path, &plan.scenario.text).map_err(io(&path))?;
    write_iceoryx2_config(&dir, &plan.prefix).map_err(io(&dir.join("config")))?;
    Ok(dir)
}

/// `DIR/config/iceoryx2.toml`: the iceoryx2 configuration of the run's prefix (`global.prefix = "<prefix>_"`),
/// where iceoryx2's tools look for a config first (`./config/iceoryx2.toml`), so `cd DIR && iox2 service list`
/// (crate `iceoryx2-cli` 0.10) inspects the live run.
fn write_iceoryx2_config(dir: &Path, prefix: &str) -> std::io::Result<()> {
    let config = protocol::iceoryx2_config(prefix).map_err(std::io::Error::other)?;
    let text = toml::to_string(&config).map_err(std::io::Error::other)?;
    std::fs::create_dir_all(dir.join("config"))?;
    std::fs::write(
        dir.join("config/iceoryx2.toml"),
        format!(
            "# iceoryx2's configuration of this run (prefix {prefix}): `cd` here and run `iox2 …` to inspect it live.\n{text}"
        ),
    )
}

fn cleanup_prefix(prefix: &str) {
    let _ = protocol::cleanup_dead_nodes(prefix);
    // The prefix's global management file is kept by iceoryx2 by design; release it.
    let _ = protocol::release_prefix(prefix);
}

/// Runs `plan` until the run ends or a stop request arrives on `stop`.
pub fn run(plan: &Plan, stop: Receiver<StopRequest>) -> Result<Outcome, RunError> {
    let started = Instant::now();
    let dir = prepare_dir(plan)?;
    let mut records = Records::create(&dir)?;
    cleanup_prefix(&plan.prefix);
    let scenario = &plan.scenario.scenario;
    say(&format!(
        "run directory {}, prefix {}, scenario {}, pipeline {}",
        dir.display(),
        plan.prefix,
        plan.scenario_file.display(),
        plan.pipeline_origin
    ));
    let pinned: Vec<String> = plan
        .processes
        .iter()
        .filter_map(|p| p.cpus.as_ref().map(|c| format!("{} on CPU {c:?}", p.spec.name)))
        .collect();
    if !pinned.is_empty() {
        say(&format!("pinned: {}", pinned.join(", ")));
    }

    let (tx, events) = crossbeam_channel::unbounded::<Event>();
    let files_tx = tx.clone();
    let _watcher = crate::watch::watch(&[&dir.join("checkpoints"), &dir.join("status")], move || {
        let _ = files_tx.send(Event::Files);
    })
    .map_err(|source| RunError::RunDir { path: dir.join("checkpoints"), source })?;

    let mut env = vec![
        ("SELFORG_PREFIX".to_string(), plan.prefix.clone()),
        ("SELFORG_RUN_DIR".to_string(), dir.display().to_string()),
        ("SELFORG_SCENARIO".to_string(), run_scenario_path(&dir).display().to_string()),
    ];
    if plan.busy_poll {
        env.push(("SELFORG_BUSY_POLL".to_string(), "true".to_string()));
    }

    // Drifts and meter faults are in the scenario from the start; listed as injected now.
    let mut fault = 0;
    for d in &plan.drifts {
        records.add_injected(Injected::Drift {
            fault,
            time: runtime::log::utc_now(),
            param: d.param.clone(),
            at_s: d.at_s,
            step: d.step,
            ramp_per_s: d.ramp_per_s.unwrap_or(0.0),
            until_s: d.until_s,
            spec: d.text.clone(),
        })?;
        fault += 1;
    }
    for m in &plan.meter_faults {
        records.add_injected(Injected::Meter {
            fault,
            time: runtime::log::utc_now(),
            meter: m.meter.clone(),
            meter_fault: m.kind.clone(),
            at_s: m.at_s,
            factor: m.factor,
            until_s: m.until_s,
            rate: m.rate,
            spec: m.text.clone(),
        })?;
        fault += 1;
    }
    let slot_of = |name: &str| plan.processes.iter().position(|p| p.spec.name == name).expect("checked by Plan::new");
    let mut triggers: Vec<Trigger> = Vec::new();
    for k in &plan.kills {
        triggers.push(Trigger {
            fault,
            slot: slot_of(&k.process),
            when: k.when,
            action: Action::Kill,
            fired: false,
            deferred: false,
        });
        fault += 1;
    }
    for s in &plan.stalls {
        triggers.push(Trigger {
            fault,
            slot: slot_of(&s.process),
            when: s.when,
            action: Action::Stall(s.duration_s),
            fired: false,
            deferred: false,
        });
        fault += 1;
    }

    let mut slots: Vec<Slot> = plan
        .processes
        .iter()
        .map(|p| Slot {
            plan: p.clone(),
            pid: None,
            started,
            restarts: Restarts::default(),
            respawn: None,
            done: false,
            down_why: None,
            beat: None,
            open_stall: None,
            kill_cause: None,
        })
        .collect();
    let mut sup = Supervisor { dir: dir.clone(), env, tx: tx.clone(), records, config_error: None };
    for k in 0..slots.len() {
        sup.start(&mut slots, k, None)?;
    }

    let ends_run = slots.iter().position(|s| s.plan.spec.ends_run).expect("one process ends the run");
    let sensor = slots.iter().position(|s| s.plan.spec.name == ProcessName::SensorSim);
    // Wall-clock fault times count from sensor-sim's first sample (from now, without a sensor-sim).
    let mut first_sample: Option<Instant> = if sensor.is_none() { Some(Instant::now()) } else { None };
    let mut watches: Vec<Watch> = Vec::new();
    let mut resumes: Vec<Resume> = Vec::new();
    let terminal = unsafe { libc::isatty(2) } == 1;
    let mut progress =
        plan.progress.then(|| Progress::new(&dir, scenario.sample_count(), scenario.run().duration_s, terminal));
    let mut stopped: Option<StopRequest> = None;
    // Shutdown: the signal sent last and when to escalate.
    let mut shutdown: Option<(i32, Instant)> = None;

    loop {
        let now = Instant::now();
        // --- the end of the run, or of the shutdown
        if shutdown.is_none() && (stopped.is_some() || slots[ends_run].done || sup.config_error.is_some()) {
            if let Some(p) = progress.as_mut() {
                p.finish();
            }
            progress = None;
            if let Some(StopRequest { signal: s }) = stopped {
                say(&format!("{}: stopping all processes", s.map_or("stop requested", signal_name)));
            } else if let Some(name) = &sup.config_error
                && !slots[ends_run].done
            {
                say(&format!("{name} cannot run (a configuration error): stopping all processes"));
            }
            for s in slots.iter_mut() {
                s.respawn = None;
            }
            // A process the launcher stopped is continued first, and its SIGINT comes a moment later (see below:
            // a SIGCONT delivered after the SIGINT would overwrite it).
            let continued = !resumes.is_empty();
            for r in resumes.drain(..) {
                let _ = signal(r.3, libc::SIGCONT);
            }
            shutdown = Some((0, if continued { now + Duration::from_millis(100) } else { now }));
        }
        if let Some((sent, at)) = shutdown {
            let alive: Vec<usize> = (0..slots.len()).filter(|&k| slots[k].pid.is_some()).collect();
            if alive.is_empty() {
                break;
            }
            if now >= at {
                let next = match sent {
                    0 => libc::SIGINT,
                    libc::SIGINT => libc::SIGTERM,
                    _ => libc::SIGKILL,
                };
                let names: Vec<&str> = alive.iter().map(|&k| slots[k].plan.spec.name.as_str()).collect();
                if sent != 0 {
                    say(&format!(
                        "still running after {}: {}; sending {}",
                        signal_name(sent),
                        names.join(" "),
                        signal_name(next)
                    ));
                }
                // No SIGCONT beside the SIGINT (the processes the launcher stopped got theirs above): iceoryx2
                // keeps only the last signal a process caught, and two pending signals are delivered lowest
                // number first, so a SIGCONT that lands with the SIGINT overwrites it and the stop is lost (seen
                // under load: the compensator ran on until the SIGTERM). A process stopped by someone else is
                // still ended by the SIGKILL.
                for &k in &alive {
                    signal(slots[k].pid.expect("alive"), next);
                }
                shutdown = Some((
                    next,
                    if next == libc::SIGKILL { now + Duration::from_secs(3600) } else { now + plan.escalation },
                ));
            }
        }

        // --- due timers (not while shutting down)
        if shutdown.is_none() {
            for k in 0..slots.len() {
                if let Some((due, code, restart, delay)) = slots[k].respawn
                    && now >= due
                {
                    slots[k].respawn = None;
                    let pid = sup.start(&mut slots, k, Some((code, restart, delay)))?;
                    for w in watches.iter_mut().filter(|w| w.slot == k && w.respawned.is_none()) {
                        w.respawned = Some((pid, seconds_since(w.kill_mono_ns, monotonic_ns())));
                    }
                }
            }
            sup.check_triggers(&mut slots, &mut triggers, first_sample, &mut watches, &mut resumes, false)?;
            let mut k = 0;
            while k < resumes.len() {
                if now >= resumes[k].0 {
                    let Resume(_, fault, slot, pid, stop_ns) = resumes.remove(k);
                    signal(pid, libc::SIGCONT);
                    let name = &slots[slot].plan.spec.name;
                    say(&format!("fault {fault}: SIGCONT {name} (pid {pid})"));
                    sup.records.add_recovery(Recovery {
                        pid: Some(pid),
                        recovered: true,
                        resumed_after_s: Some(seconds_since(stop_ns, monotonic_ns())),
                        why: None,
                        ..Recovery::failed(fault, name, None, String::new())
                    })?;
                } else {
                    k += 1;
                }
            }
            sup.check_recoveries(&slots, &mut watches)?;
            sup.check_beats(&mut slots, &mut resumes, &mut watches)?;
            if let Some(p) = progress.as_mut() {
                p.tick(now);
            }
        }

        // --- wait for the next event or timer
        let mut due: Vec<Instant> = Vec::new();
        if let Some((_, at)) = shutdown {
            due.push(at);
        } else {
            due.extend(slots.iter().filter_map(|s| s.respawn.map(|r| r.0)));
            due.extend(resumes.iter().map(|r| r.0));
            due.extend(watches.iter().map(|w| w.deadline));
            let now_ns = monotonic_ns();
            let beats_due = slots.iter().filter(|s| s.pid.is_some()).filter_map(|s| s.beat.as_ref()?.next_ns());
            due.extend(beats_due.map(|t| Instant::now() + Duration::from_nanos(t.saturating_sub(now_ns))));
            if let Some(start) = first_sample {
                due.extend(triggers.iter().filter(|t| !t.fired).filter_map(|t| match t.when {
                    When::WallS(s) => Some(start + Duration::from_secs_f64(s)),
                    _ => None,
                }));
            }
            due.extend(progress.as_ref().map(Progress::due));
        }
        let timeout =
            due.into_iter().min().map_or(Duration::from_secs(3600), |d| d.saturating_duration_since(Instant::now()));
        let mut files_changed = false;
        crossbeam_channel::select! {
            recv(events) -> e => match e.expect("the launcher holds a sender") {
                Event::Ended { slot, pid, status } => sup.ended(&mut slots, slot, pid, status, shutdown.is_some(), &mut watches)?,
                Event::Files => files_changed = true,
            },
            recv(stop) -> s => {
                if stopped.is_none() && shutdown.is_none() {
                    stopped = Some(s.unwrap_or(StopRequest { signal: None }));
                }
            },
            default(timeout) => {},
        }
        // Drain whatever else is queued, so one wake-up handles a burst.
        while let Ok(e) = events.try_recv() {
            match e {
                Event::Ended { slot, pid, status } => {
                    sup.ended(&mut slots, slot, pid, status, shutdown.is_some(), &mut watches)?
                }
                Event::Files => files_changed = true,
            }
        }
        // A stall whose process ended before its SIGCONT (a kill, a failure): nothing to continue.
        if shutdown.is_none() {
            let mut i = 0;
            while i < resumes.len() {
                let Resume(_, fault, slot, pid, _) = resumes[i];
                if slots[slot].pid == Some(pid) {
                    i += 1;
                    continue;
                }
                resumes.remove(i);
                let name = slots[slot].plan.spec.name.clone();
                sup.records.add_recovery(Recovery::failed(
                    fault,
                    &name,
                    Some(pid),
                    "ended while stopped, before its SIGCONT".into(),
                ))?;
            }
        }
        if files_changed && shutdown.is_none() {
            if first_sample.is_none() && sensor.is_some_and(|k| read_status(&dir, &slots[k].plan.spec.name).is_some()) {
                first_sample = Some(Instant::now());
            }
            sup.check_triggers(&mut slots, &mut triggers, first_sample, &mut watches, &mut resumes, true)?;
            sup.check_recoveries(&slots, &mut watches)?;
        }
    }

    // Recoveries still open when the run ended.
    for slot in slots.iter_mut() {
        if let Some((index, _, _)) = slot.open_stall.take() {
            sup.records.update_stalled(index, |s| s.why = Some("the run ended before it beat again".into()))?;
        }
    }
    for w in watches.drain(..) {
        let why = if w.respawned.is_some() {
            "respawned, but published nothing before the run ended"
        } else {
            "not respawned before the run ended"
        };
        let name = slots[w.slot].plan.spec.name.clone();
        sup.records.add_recovery(Recovery::failed(w.fault, &name, w.respawned.map(|r| r.0), why.into()))?;
    }
    drop(_watcher);
    cleanup_prefix(&plan.prefix);
    let shm_left = protocol::shm_entries_for_prefix(&plan.prefix)
        .iter()
        .filter(|p| !p.to_string_lossy().contains("global_mgmt"))
        .count();
    let summary_written = dir.join("summary.json").exists();
    let loop_warnings = if summary_written { loop_warnings_of(&dir) } else { None };
    Ok(Outcome {
        run_dir: dir.clone(),
        prefix: plan.prefix.clone(),
        wall_s: started.elapsed().as_secs_f64(),
        stopped,
        summary_written,
        shm_left,
        restarts: sup.records.restarts.len(),
        config_error: sup.config_error.clone(),
        loop_warnings,
    })
}

/// `loop_warnings` of the run's `summary.json`; `None` (with a line saying why) when it cannot be read.
fn loop_warnings_of(dir: &Path) -> Option<LoopWarnings> {
    records::read_loop_warnings(&dir.join("summary.json")).unwrap_or_else(|e| {
        say(&format!("cannot read the loop warnings: {e}"));
        None
    })
}

/// What the event handlers share.
struct Supervisor {
    dir: PathBuf,
    env: Vec<(String, String)>,
    tx: Sender<Event>,
    records: Records,
    /// The first process that exited with a configuration error: the run cannot go on without it.
    config_error: Option<String>,
}

impl Supervisor {
    /// Starts slot `k` (a restart if `restart` = (previous exit code, restart number, delay)); returns its pid.
    fn start(&mut self, slots: &mut [Slot], k: usize, restart: Option<(i32, u32, Duration)>) -> Result<u32, RunError> {
        let slot = &mut slots[k];
        let name = slot.plan.spec.name.clone();
        let mut env = self.env.clone();
        env.push((
            runtime::heartbeat::TIMEOUT_ENV.to_string(),
            slot.plan.spec.heartbeat.timeout.as_secs_f64().to_string(),
        ));
        let spec = StartSpec {
            program: slot.plan.program.clone(),
            args: slot.plan.spec.args.clone(),
            env,
            log: self.dir.join("logs").join(format!("{name}.log")),
            cpus: slot.plan.cpus.clone(),
        };
        let mut child = child::start(&spec).map_err(|source| RunError::Start {
            process: name.clone(),
            program: spec.program.clone(),
            source,
        })?;
        let pid = child.id();
        slot.pid = Some(pid);
        slot.started = Instant::now();
        slot.beat = Some(BeatWatch::new(pid, monotonic_ns(), &slot.plan.spec.heartbeat));
        let pid_file = self.dir.join("pids").join(format!("{name}.pid"));
        std::fs::write(&pid_file, format!("{pid}\n")).map_err(|source| RunError::RunDir { path: pid_file, source })?;
        let tx = self.tx.clone();
        std::thread::Builder::new()
            .name(format!("wait-{name}"))
            .spawn(move || {
                let status = child.wait().expect("wait for a child of this launcher");
                let _ = tx.send(Event::Ended { slot: k, pid, status });
            })
            .map_err(|source| RunError::Start { process: name.clone(), program: spec.program.clone(), source })?;
        if let Some((exit_code, restart, delay)) = restart {
            self.records.add_restart(Restart {
                time: runtime::log::utc_now(),
                process: name,
                exit_code,
                restart,
                delay_s: delay.as_secs_f64(),
                pid,
                cause: slot.kill_cause.take(),
            })?;
        }
        Ok(pid)
    }

    /// An instance ended: the restart policy decides (nothing is restarted while shutting down).
    fn ended(
        &mut self,
        slots: &mut [Slot],
        k: usize,
        pid: u32,
        status: ExitStatus,
        shutting_down: bool,
        watches: &mut Vec<Watch>,
    ) -> Result<(), RunError> {
        let slot = &mut slots[k];
        if slot.pid != Some(pid) {
            return Ok(());
        }
        slot.pid = None;
        slot.beat = None;
        let name = slot.plan.spec.name.clone();
        let _ = std::fs::remove_file(self.dir.join("pids").join(format!("{name}.pid")));
        let ending = Ending::of(status);
        let code = ending.code();
        if shutting_down {
            slot.done = true;
            return Ok(());
        }
        // A stall only reported ends with its instance; one the launcher restarts waits for the next instance.
        if let Some((index, false, _)) = slot.open_stall {
            slot.open_stall = None;
            self.records.update_stalled(index, |s| s.why = Some(format!("exited with code {code} while stalled")))?;
        }
        match slot.restarts.on_end(&slot.plan.spec.restart, ending, slot.started.elapsed()) {
            Decision::Respawn { delay, restart } => {
                say(&format!(
                    "{name} exited with code {code}; respawning in {}s (restart {restart})",
                    delay.as_secs_f64()
                ));
                slot.respawn = Some((Instant::now() + delay, code, restart, delay));
            }
            Decision::Stay(why) => {
                slot.done = true;
                let text = match &why {
                    NoRestart::Finished => None,
                    NoRestart::ConfigError => {
                        self.config_error.get_or_insert_with(|| name.clone());
                        Some(format!("{name} exited with code {code} (a configuration error); not respawned"))
                    }
                    NoRestart::Disabled => {
                        Some(format!("{name} exited with code {code}; not respawned (--no-respawn)"))
                    }
                    NoRestart::MaxRestarts(max) => Some(format!(
                        "{name} exited with code {code}; not respawned: {} restarts already (--max-restarts {max})",
                        slot.restarts.count
                    )),
                };
                if let Some(t) = &text {
                    say(t);
                }
                let reason = match why {
                    NoRestart::MaxRestarts(max) => format!("not respawned (--max-restarts {max} reached)"),
                    other => format!("not respawned ({other})"),
                };
                slot.down_why = Some(reason.clone());
                if let Some((index, _, _)) = slot.open_stall.take() {
                    self.records.update_stalled(index, |s| s.why = Some(reason.clone()))?;
                }
                let mut i = 0;
                while i < watches.len() {
                    if watches[i].slot == k && watches[i].respawned.is_none() {
                        let w = watches.remove(i);
                        self.records.add_recovery(Recovery::failed(w.fault, &name, None, reason.clone()))?;
                    } else {
                        i += 1;
                    }
                }
            }
        }
        Ok(())
    }

    /// Fires the kills and stalls whose time has come. `files`: the checkpoints may have changed (read them).
    fn check_triggers(
        &mut self,
        slots: &mut [Slot],
        triggers: &mut [Trigger],
        first_sample: Option<Instant>,
        watches: &mut Vec<Watch>,
        resumes: &mut Vec<Resume>,
        files: bool,
    ) -> Result<(), RunError> {
        if triggers.iter().all(|t| t.fired) {
            return Ok(());
        }
        let now = Instant::now();
        let mut sim: Option<Option<(u64, f64)>> = None;
        let mut cycle: Option<Option<(u64, bool)>> = None;
        for t in triggers.iter_mut().filter(|t| !t.fired) {
            let due = match t.when {
                When::WallS(s) => first_sample.is_some_and(|f| now >= f + Duration::from_secs_f64(s)),
                When::SimS(x) => {
                    files
                        && sim.get_or_insert_with(|| progress::sensor_progress(&self.dir)).is_some_and(|(_, t)| t >= x)
                }
                When::CycleEnd(n) => {
                    files
                        && cycle.get_or_insert_with(|| progress::estimator_cycle(&self.dir)).is_some_and(|(c, _)| c > n)
                }
            };
            if !due {
                continue;
            }
            let name = slots[t.slot].plan.spec.name.clone();
            let slot = &slots[t.slot];
            // Between two instances (killed by an earlier fault and not publishing again yet, or exited and not yet
            // respawned or reaped): the fault waits for the next instance, so two kills close together are two
            // kills of two instances.
            let between = !slot.done
                && (watches.iter().any(|w| w.slot == t.slot)
                    || slot.respawn.is_some()
                    || slot.pid.is_some_and(|pid| !runtime::resources::running(pid)));
            if between {
                if !std::mem::replace(&mut t.deferred, true) {
                    say(&format!(
                        "fault {}: {name} is between two instances at {}; injected once it runs again",
                        t.fault, t.when
                    ));
                }
                continue;
            }
            t.fired = true;
            let Some(pid) = slots[t.slot].pid else {
                say(&format!("fault {}: {name} is not running at {}; nothing injected", t.fault, t.when));
                continue;
            };
            // The signal first (a kill at a cycle end must not wait for the bookkeeping).
            let sig = if matches!(t.action, Action::Kill) { libc::SIGKILL } else { libc::SIGSTOP };
            let at_ns = monotonic_ns();
            if !signal(pid, sig) {
                say(&format!("fault {}: {name} (pid {pid}) was gone already", t.fault));
                continue;
            }
            let moment =
                Moment { at: t.when.to_string(), sim_t_s: progress::sensor_progress(&self.dir).map(|(_, t)| t) };
            let time = runtime::log::utc_now();
            match t.action {
                Action::Kill => {
                    say(&format!("fault {}: SIGKILL {name} (pid {pid}) at {}", t.fault, t.when));
                    self.records.add_injected(Injected::Kill {
                        fault: t.fault,
                        time,
                        process: name.clone(),
                        pid,
                        moment,
                    })?;
                    watches.push(Watch {
                        fault: t.fault,
                        slot: t.slot,
                        old_pid: pid,
                        kill_mono_ns: at_ns,
                        respawned: None,
                        deadline: now + RECOVERY_DEADLINE,
                    });
                }
                Action::Stall(duration_s) => {
                    say(&format!("fault {}: SIGSTOP {name} (pid {pid}) at {} for {duration_s}s", t.fault, t.when));
                    self.records.add_injected(Injected::Stall {
                        fault: t.fault,
                        time,
                        process: name.clone(),
                        pid,
                        moment,
                        duration_s,
                    })?;
                    resumes.push(Resume(now + Duration::from_secs_f64(duration_s), t.fault, t.slot, pid, at_ns));
                }
            }
        }
        Ok(())
    }

    /// Reads the heartbeats that are due ([`BeatWatch::next_ns`]) and acts on what changed: a stall is logged,
    /// recorded and, by policy, ended with SIGKILL (the restart policy respawns it); a beat after a stall is
    /// its recovery.
    fn check_beats(
        &mut self,
        slots: &mut [Slot],
        resumes: &mut Vec<Resume>,
        watches: &mut Vec<Watch>,
    ) -> Result<(), RunError> {
        let now_ns = monotonic_ns();
        for (k, slot) in slots.iter_mut().enumerate() {
            let (Some(pid), Some(watch)) = (slot.pid, slot.beat.as_mut()) else { continue };
            if watch.next_ns().is_none_or(|t| t > now_ns) {
                continue;
            }
            let name = slot.plan.spec.name.clone();
            let beat = runtime::heartbeat::read_beat(&self.dir, &name).unwrap_or_else(|e| {
                say(&format!("warning: {e}"));
                None
            });
            let Some(change) = watch.observe(beat, now_ns) else { continue };
            let policy = slot.plan.spec.heartbeat.clone();
            match change {
                Change::FirstBeat { at_ns } => {
                    if let Some((index, true, reported_ns)) = slot.open_stall {
                        slot.open_stall = None;
                        let after = seconds_since(reported_ns, at_ns);
                        say(&format!(
                            "{name} beating again (pid {pid}, respawned) {after:.3} s after its stall was reported"
                        ));
                        self.records.update_stalled(index, |s| {
                            (s.recovered, s.beating_again_after_s, s.beating_pid) = (true, Some(after), Some(pid));
                        })?;
                    }
                }
                Change::BeatingAgain { beat_ns, reported_ns, last_beat_ns } => {
                    let (after, stalled_s) =
                        (seconds_since(reported_ns, beat_ns), seconds_since(last_beat_ns, beat_ns));
                    say(&format!("{name} beating again (pid {pid}) after {stalled_s:.3} s without a heartbeat"));
                    if let Some((index, false, _)) = slot.open_stall {
                        slot.open_stall = None;
                        self.records.update_stalled(index, |s| {
                            (s.recovered, s.beating_again_after_s, s.stalled_s, s.beating_pid) =
                                (true, Some(after), Some(stalled_s), Some(pid));
                        })?;
                    }
                }
                Change::Unwatched => say(&format!(
                    "{name} (pid {pid}) wrote no heartbeat ({}) within {} s of its start: not watched for stalls",
                    runtime::heartbeat::beat_path(&self.dir, &name).display(),
                    policy.startup.as_secs_f64()
                )),
                Change::Stalled { beats, last_beat_ns: _, no_beat_for_ns } => {
                    let no_beat_s = no_beat_for_ns as f64 / 1e9;
                    let injected = resumes.iter().position(|r| r.2 == k && r.3 == pid);
                    let (fault, stopped_to_reported_s) =
                        injected.map(|i| (resumes[i].1, seconds_since(resumes[i].4, now_ns))).unzip();
                    let not_restarted = match policy.on_stall {
                        OnStall::Restart => slot
                            .restarts
                            .would_respawn(&slot.plan.spec.restart)
                            .map(|why| format!("not respawned ({why})")),
                        OnStall::Report => None,
                    };
                    let restart = policy.on_stall == OnStall::Restart && not_restarted.is_none();
                    let action = match (&not_restarted, restart) {
                        (_, true) => "SIGKILL, to be respawned (on_stall = restart)".to_string(),
                        (Some(why), _) => format!("reported only: {why}"),
                        (None, false) => "reported only (on_stall = report)".to_string(),
                    };
                    let since = if beats == 0 { " since its start" } else { "" };
                    say(&format!(
                        "{name} stalled: no heartbeat for {no_beat_s:.2} s{since} (pid {pid}, timeout {:.2} s); {action}",
                        policy.timeout.as_secs_f64()
                    ));
                    let index = self.records.add_stalled(Stalled {
                        process: name.clone(),
                        pid,
                        time: runtime::log::utc_now(),
                        timeout_s: policy.timeout.as_secs_f64(),
                        no_heartbeat_s: (no_beat_s * 1e6).round() / 1e6,
                        beats,
                        fault,
                        stopped_to_reported_s,
                        action: if restart { OnStall::Restart } else { OnStall::Report },
                        not_restarted,
                        recovered: false,
                        beating_again_after_s: None,
                        stalled_s: None,
                        beating_pid: None,
                        why: None,
                    })?;
                    slot.open_stall = Some((index, restart, now_ns));
                    if restart {
                        // An injected stall ends here: its recovery is the new instance publishing, as after a kill.
                        if let Some(i) = injected {
                            let Resume(_, fault, _, _, _) = resumes.remove(i);
                            watches.push(Watch {
                                fault,
                                slot: k,
                                old_pid: pid,
                                kill_mono_ns: now_ns,
                                respawned: None,
                                deadline: Instant::now() + RECOVERY_DEADLINE,
                            });
                        }
                        slot.kill_cause = Some(format!("stalled: no heartbeat for {no_beat_s:.2} s"));
                        signal(pid, libc::SIGKILL);
                    }
                }
            }
        }
        Ok(())
    }

    /// Kills whose new instance has published (its status file), or whose deadline passed.
    fn check_recoveries(&mut self, slots: &[Slot], watches: &mut Vec<Watch>) -> Result<(), RunError> {
        let now = Instant::now();
        let mut i = 0;
        while i < watches.len() {
            let w = &watches[i];
            let name = slots[w.slot].plan.spec.name.clone();
            let published = w
                .respawned
                .and_then(|(pid, _)| read_status(&self.dir, &name).filter(|s| s.pid == pid && pid != w.old_pid));
            if let Some(status) = published {
                let (pid, respawned_after_s) = w.respawned.expect("published implies respawned");
                let after = seconds_since(w.kill_mono_ns, status.first_published_mono_ns);
                say(&format!("recovered: {name} publishing again {after:.3} s after the SIGKILL (pid {pid})"));
                self.records.add_recovery(Recovery {
                    fault: w.fault,
                    process: name,
                    pid: Some(pid),
                    recovered: true,
                    respawned_after_s: Some(respawned_after_s),
                    publishing_again_at: Some(status.first_published_utc),
                    publishing_again_after_s: Some(after),
                    resumed_after_s: None,
                    why: None,
                })?;
                watches.remove(i);
            } else if now >= w.deadline {
                let why = if w.respawned.is_some() { "respawned, but published nothing" } else { "not respawned" };
                self.records.add_recovery(Recovery::failed(w.fault, &name, w.respawned.map(|r| r.0), why.into()))?;
                watches.remove(i);
            } else {
                i += 1;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(loop_warnings: Option<LoopWarnings>) -> Outcome {
        Outcome {
            run_dir: PathBuf::from("/tmp/run"),
            prefix: "p".into(),
            wall_s: 1.5,
            stopped: None,
            summary_written: true,
            shm_left: 0,
            restarts: 0,
            config_error: None,
            loop_warnings,
        }
    }

    fn unsolved(cycles: u64, solved: u64) -> LoopWarnings {
        let mut w = LoopWarnings { cycles, cycles_solved: solved, ..LoopWarnings::default() };
        for cycle in solved..cycles {
            w.without_solution.add(cycle, || "no measurement was accepted in the cycle".into());
        }
        w
    }

    /// Exit 3 only when estimates arrived and none was solved; a run with some cycles solved exits 0 with its
    /// warnings printed; a signal, a configuration error and a missing summary keep their codes.
    #[test]
    fn the_exit_code_fails_a_run_whose_loop_never_closed() {
        let closed = outcome(Some(LoopWarnings { cycles: 24, cycles_solved: 24, ..LoopWarnings::default() }));
        assert_eq!((closed.exit_code(), closed.loop_lines().len()), (0, 0));
        assert_eq!(outcome(None).exit_code(), 0, "a summary without the section (an older recorder)");

        let open = outcome(Some(unsolved(24, 0)));
        assert_eq!(open.exit_code(), LOOP_NOT_CLOSED_CODE);
        assert_eq!(
            open.loop_lines(),
            ["the loop did not close: 24 of 24 cycles without a solution, compensation unchanged (first: cycle 0: \
              no measurement was accepted in the cycle)"]
        );
        assert!(
            open.final_line().starts_with("selforg: done in 1.500 s, but the loop never closed"),
            "{}",
            open.final_line()
        );

        let partly = outcome(Some(unsolved(24, 20)));
        assert_eq!(partly.exit_code(), 0);
        assert_eq!(
            partly.loop_lines(),
            ["loop warning: 4 of 24 cycles without a solution, compensation unchanged (first: cycle 20: no \
              measurement was accepted in the cycle)"]
        );
        assert!(partly.final_line().starts_with("selforg: done in 1.500 s;"), "{}", partly.final_line());

        let signalled =
            Outcome { stopped: Some(StopRequest { signal: Some(libc::SIGTERM) }), ..outcome(Some(unsolved(3, 0))) };
        assert_eq!(signalled.exit_code(), 143);
        let config = Outcome { config_error: Some("supervisor".into()), ..outcome(Some(unsolved(3, 0))) };
        assert_eq!(config.exit_code(), 2);
        assert_eq!(Outcome { summary_written: false, ..outcome(None) }.exit_code(), 1);
    }
}
