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
//! The end: when the process with `ends_run` (the recorder) has finished, or is down for good, every process
//! gets SIGCONT (a stalled one could not act on a signal), then SIGINT; those still running after the
//! pipeline's `escalation_s` get SIGTERM, then SIGKILL. A stop request does the same at once: the recorder
//! then writes the summary of the incomplete run.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender};
use runtime::status::{monotonic_ns, read_status};

use crate::child::{self, StartSpec, signal, signal_name};
use crate::config::run_scenario_path;
use crate::plan::Plan;
use crate::policy::{Decision, Ending, NoRestart, Restarts};
use crate::progress::{self, Progress};
use crate::records::{Injected, Moment, RecordError, Records, Recovery, Restart};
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
}

impl Outcome {
    /// The launcher's one final line.
    pub fn final_line(&self) -> String {
        let summary = if self.summary_written {
            format!("summary {}", self.run_dir.join("summary.json").display())
        } else {
            format!("no summary.json was written (see {})", self.run_dir.join("logs/recorder.log").display())
        };
        let how = match self.stopped {
            None => format!("done in {:.3} s", self.wall_s),
            Some(StopRequest { signal: Some(s) }) => format!("stopped by {} after {:.3} s (an incomplete run)", signal_name(s), self.wall_s),
            Some(StopRequest { signal: None }) => format!("stopped on request after {:.3} s (an incomplete run)", self.wall_s),
        };
        format!(
            "selforg: {how}; {summary}; run directory {}; shared-memory entries left for prefix {}: {}",
            self.run_dir.display(),
            self.prefix,
            self.shm_left
        )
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
        format!("# iceoryx2's configuration of this run (prefix {prefix}): `cd` here and run `iox2 …` to inspect it live.\n{text}"),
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
    let pinned: Vec<String> =
        plan.processes.iter().filter_map(|p| p.cpus.as_ref().map(|c| format!("{} on CPU {c:?}", p.spec.name))).collect();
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
            spec: m.text.clone(),
        })?;
        fault += 1;
    }
    let slot_of = |name: &str| plan.processes.iter().position(|p| p.spec.name == name).expect("checked by Plan::new");
    let mut triggers: Vec<Trigger> = Vec::new();
    for k in &plan.kills {
        triggers.push(Trigger { fault, slot: slot_of(&k.process), when: k.when, action: Action::Kill, fired: false });
        fault += 1;
    }
    for s in &plan.stalls {
        triggers.push(Trigger { fault, slot: slot_of(&s.process), when: s.when, action: Action::Stall(s.duration_s), fired: false });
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
        })
        .collect();
    let mut sup = Supervisor { dir: dir.clone(), env, tx: tx.clone(), records };
    for k in 0..slots.len() {
        sup.start(&mut slots, k, None)?;
    }

    let ends_run = slots.iter().position(|s| s.plan.spec.ends_run).expect("one process ends the run");
    let sensor = slots.iter().position(|s| s.plan.spec.name == "sensor-sim");
    // Wall-clock fault times count from sensor-sim's first sample (from now, without a sensor-sim).
    let mut first_sample: Option<Instant> = if sensor.is_none() { Some(Instant::now()) } else { None };
    let mut watches: Vec<Watch> = Vec::new();
    let mut resumes: Vec<Resume> = Vec::new();
    let terminal = unsafe { libc::isatty(2) } == 1;
    let mut progress = plan.progress.then(|| Progress::new(&dir, scenario.sample_count(), scenario.run().duration_s, terminal));
    let mut stopped: Option<StopRequest> = None;
    // Shutdown: the signal sent last and when to escalate.
    let mut shutdown: Option<(i32, Instant)> = None;

    loop {
        let now = Instant::now();
        // --- the end of the run, or of the shutdown
        if shutdown.is_none() && (stopped.is_some() || slots[ends_run].done) {
            if let Some(p) = progress.as_mut() {
                p.finish();
            }
            progress = None;
            if let Some(StopRequest { signal: s }) = stopped {
                say(&format!("{}: stopping all processes", s.map_or("stop requested", signal_name)));
            }
            for s in slots.iter_mut() {
                s.respawn = None;
            }
            for r in resumes.drain(..) {
                let _ = signal(r.3, libc::SIGCONT);
            }
            shutdown = Some((0, now));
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
                    say(&format!("still running after {}: {}; sending {}", signal_name(sent), names.join(" "), signal_name(next)));
                }
                for &k in &alive {
                    let pid = slots[k].pid.expect("alive");
                    if sent == 0 {
                        signal(pid, libc::SIGCONT);
                    }
                    signal(pid, next);
                }
                shutdown = Some((next, if next == libc::SIGKILL { now + Duration::from_secs(3600) } else { now + plan.escalation }));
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
            if let Some(start) = first_sample {
                due.extend(triggers.iter().filter(|t| !t.fired).filter_map(|t| match t.when {
                    When::WallS(s) => Some(start + Duration::from_secs_f64(s)),
                    _ => None,
                }));
            }
            due.extend(progress.as_ref().map(Progress::due));
        }
        let timeout = due.into_iter().min().map_or(Duration::from_secs(3600), |d| d.saturating_duration_since(Instant::now()));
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
                Event::Ended { slot, pid, status } => sup.ended(&mut slots, slot, pid, status, shutdown.is_some(), &mut watches)?,
                Event::Files => files_changed = true,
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
    for w in watches.drain(..) {
        let why = if w.respawned.is_some() { "respawned, but published nothing before the run ended" } else { "not respawned before the run ended" };
        let name = slots[w.slot].plan.spec.name.clone();
        sup.records.add_recovery(Recovery::failed(w.fault, &name, w.respawned.map(|r| r.0), why.into()))?;
    }
    drop(_watcher);
    cleanup_prefix(&plan.prefix);
    let shm_left = protocol::shm_entries_for_prefix(&plan.prefix).iter().filter(|p| !p.to_string_lossy().contains("global_mgmt")).count();
    Ok(Outcome {
        run_dir: dir.clone(),
        prefix: plan.prefix.clone(),
        wall_s: started.elapsed().as_secs_f64(),
        stopped,
        summary_written: dir.join("summary.json").exists(),
        shm_left,
        restarts: sup.records.restarts.len(),
    })
}

/// What the event handlers share.
struct Supervisor {
    dir: PathBuf,
    env: Vec<(String, String)>,
    tx: Sender<Event>,
    records: Records,
}

impl Supervisor {
    /// Starts slot `k` (a restart if `restart` = (previous exit code, restart number, delay)); returns its pid.
    fn start(&mut self, slots: &mut [Slot], k: usize, restart: Option<(i32, u32, Duration)>) -> Result<u32, RunError> {
        let slot = &mut slots[k];
        let name = slot.plan.spec.name.clone();
        let spec = StartSpec {
            program: slot.plan.program.clone(),
            args: slot.plan.spec.args.clone(),
            env: self.env.clone(),
            log: self.dir.join("logs").join(format!("{name}.log")),
            cpus: slot.plan.cpus.clone(),
        };
        let mut child = child::start(&spec).map_err(|source| RunError::Start { process: name.clone(), program: spec.program.clone(), source })?;
        let pid = child.id();
        slot.pid = Some(pid);
        slot.started = Instant::now();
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
        let name = slot.plan.spec.name.clone();
        let _ = std::fs::remove_file(self.dir.join("pids").join(format!("{name}.pid")));
        let ending = Ending::of(status);
        let code = ending.code();
        if shutting_down {
            slot.done = true;
            return Ok(());
        }
        match slot.restarts.on_end(&slot.plan.spec.restart, ending, slot.started.elapsed()) {
            Decision::Respawn { delay, restart } => {
                say(&format!("{name} exited with code {code}; respawning in {}s (restart {restart})", delay.as_secs_f64()));
                slot.respawn = Some((Instant::now() + delay, code, restart, delay));
            }
            Decision::Stay(why) => {
                slot.done = true;
                let text = match &why {
                    NoRestart::Finished => None,
                    NoRestart::ConfigError => Some(format!("{name} exited with code {code} (a configuration error); not respawned")),
                    NoRestart::Disabled => Some(format!("{name} exited with code {code}; not respawned (--no-respawn)")),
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
                When::SimS(x) => files && sim.get_or_insert_with(|| progress::sensor_progress(&self.dir)).is_some_and(|(_, t)| t >= x),
                When::CycleEnd(n) => files && cycle.get_or_insert_with(|| progress::estimator_cycle(&self.dir)).is_some_and(|(c, _)| c > n),
            };
            if !due {
                continue;
            }
            t.fired = true;
            let name = slots[t.slot].plan.spec.name.clone();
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
            let moment = Moment { at: t.when.to_string(), sim_t_s: progress::sensor_progress(&self.dir).map(|(_, t)| t) };
            let time = runtime::log::utc_now();
            match t.action {
                Action::Kill => {
                    say(&format!("fault {}: SIGKILL {name} (pid {pid}) at {}", t.fault, t.when));
                    self.records.add_injected(Injected::Kill { fault: t.fault, time, process: name.clone(), pid, moment })?;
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
                    self.records.add_injected(Injected::Stall { fault: t.fault, time, process: name.clone(), pid, moment, duration_s })?;
                    resumes.push(Resume(now + Duration::from_secs_f64(duration_s), t.fault, t.slot, pid, at_ns));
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
            let published = w.respawned.and_then(|(pid, _)| read_status(&self.dir, &name).filter(|s| s.pid == pid && pid != w.old_pid));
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
