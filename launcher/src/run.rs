//! One run: start the pipeline's processes, keep them running (restart policy), inject the faults, show
//! progress, and stop everything cleanly at the end or on request.
//!
//! The launcher blocks on one channel of events: a process ended (one thread per child waits for it), a
//! checkpoint or status file changed (inotify, [`crate::watch`]), or a stop was requested (the `stop`
//! receiver given to [`run`]: the binary's SIGINT/SIGTERM, or a test); timers (a respawn's delay, a
//! wall-clock fault, the end of a stall, the shutdown's escalation, the progress line) are the wait's timeout.
//!
//! The loop ([`RunLoop::turn`]) reads as its steps: the shutdown when the run is over, else the timers that
//! are due (respawns in [`crate::processes`], kills, stalls and recoveries in [`crate::injection`], heartbeats
//! in [`crate::stalls`], the progress line), then the wait ([`crate::timers`]) and the events it brought.
//!
//! The end ([`crate::shutdown`]): when the process with `ends_run` (the recorder) has finished, or is down for
//! good, every process gets SIGINT (one the launcher stopped gets SIGCONT first, 100 ms before); those still
//! running after the pipeline's `escalation_s` get SIGTERM, then SIGKILL. A stop request does the same at once:
//! the recorder then writes the summary of the incomplete run.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Instant;

use crossbeam_channel::Receiver;
use records::LoopWarnings;
use runtime::status::Exit;

use crate::child::signal_name;
use crate::config::run_scenario_path;
use crate::injection::Injections;
use crate::plan::Plan;
use crate::processes::Processes;
use crate::progress::Progress;
use crate::records::Records;
use crate::shutdown::Shutdown;
use crate::stalls;
use crate::timers::Timers;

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
    /// The error that ended the run early (the processes were stopped first), if any.
    pub failure: Option<String>,
    /// The launcher's own files it could not write during the run (`PATH: ERROR`).
    pub write_failures: Vec<String>,
    /// What was wrong with the environment at the end of a run without a summary or a failed one
    /// ([`crate::environment`]).
    pub environment: Option<String>,
}

/// Exit code of a run whose summary was written but whose estimation loop never closed: estimates arrived and
/// none of them was solved, so nothing was compensated (see the crate docs).
pub const LOOP_NOT_CLOSED_CODE: u8 = 3;

impl Outcome {
    /// The launcher's one final line.
    pub fn final_line(&self) -> String {
        let summary = if self.summary_written {
            let cause = self.environment.as_ref().map_or_else(String::new, |p| format!(" (cause: {p})"));
            format!("summary {}{cause}", self.run_dir.join("summary.json").display())
        } else if let Some(problem) = self.environment.as_ref().filter(|p| self.failure.as_ref() != Some(*p)) {
            format!("no summary.json was written: {problem}")
        } else if self.environment.is_some() {
            "no summary.json was written".to_string()
        } else {
            format!("no summary.json was written (see {})", self.run_dir.join("logs/recorder.log").display())
        };
        let how = match (&self.config_error, self.stopped) {
            _ if self.failure.is_some() => format!(
                "failed after {:.3} s: {} (the processes were stopped; an incomplete run)",
                self.wall_s,
                self.failure.as_deref().unwrap_or_default()
            ),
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
        let unwritten = match self.write_failures.as_slice() {
            [] => String::new(),
            files => format!("; not written: {}", files.join(", ")),
        };
        format!(
            "selforg: {how}; {summary}{unwritten}; run directory {}; shared-memory entries left for prefix {}: {}",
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
            _ if self.failure.is_some() => Exit::Failure.code(),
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
        source: crate::child::StartError,
    },
    #[error("the run directory {path} was removed during the run")]
    RunDirRemoved { path: PathBuf },
}

/// Says something on stderr, one line.
pub(crate) fn say(message: &str) {
    eprintln!("selforg: {message}");
}

/// What wakes the run loop besides its timers and the stop request.
pub enum Event {
    /// Instance `pid` of slot `slot` ended (its waiting thread reports it).
    Ended { slot: usize, pid: u32, status: ExitStatus },
    /// A checkpoint or status file changed.
    Files,
}

/// `to − from` in seconds, rounded to the microsecond.
pub(crate) fn seconds_since(from_mono_ns: u64, to_mono_ns: u64) -> f64 {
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
    remove_stale_pid_files(&dir);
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

/// Removes the pid files whose processes are gone ([`crate::pid_files`]; the plan refused live ones).
fn remove_stale_pid_files(dir: &Path) {
    for stale in crate::pid_files::read(dir).into_iter().filter(|f| !f.is_live()) {
        let pid = stale.pid.map_or_else(|| "no pid".to_string(), |p| format!("pid {p}"));
        match std::fs::remove_file(&stale.path) {
            Ok(()) => say(&format!("removed the stale pid file {} ({pid}: not running)", stale.path.display())),
            Err(e) => say(&format!("cannot remove the stale pid file {}: {e}", stale.path.display())),
        }
    }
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
    let records = Records::create(&dir).map_err(|e| RunError::RunDir { path: e.path, source: e.source })?;
    cleanup_prefix(&plan.prefix);
    announce(plan, &dir);
    let (tx, events) = crossbeam_channel::unbounded::<Event>();
    let files_tx = tx.clone();
    let watcher = crate::watch::watch(&[&dir.join("checkpoints"), &dir.join("status")], move || {
        let _ = files_tx.send(Event::Files);
    })
    .map_err(|source| RunError::RunDir { path: dir.join("checkpoints"), source })?;
    let mut processes = Processes::new(plan, dir.clone(), tx, records, started);
    let injections = Injections::new(plan, &mut processes);
    let mut run = RunLoop::new(plan, dir, processes, injections);
    run.start_all();
    loop {
        match run.turn(&events, &stop) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => run.fail(e),
        }
    }
    drop(watcher);
    Ok(run.finish(started))
}

/// The run's first lines: where it runs, and which processes are pinned.
fn announce(plan: &Plan, dir: &Path) {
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
}

/// The state of a run between its start and its end.
struct RunLoop<'p> {
    plan: &'p Plan,
    dir: PathBuf,
    processes: Processes,
    injections: Injections,
    progress: Option<Progress>,
    /// The slot of the process whose end ends the run (the recorder).
    ends_run: usize,
    /// The stop request that arrived, if any.
    stopped: Option<StopRequest>,
    /// The error that ended the run early ([`RunLoop::fail`]), if any.
    failure: Option<String>,
    shutdown: Option<Shutdown>,
}

impl<'p> RunLoop<'p> {
    /// The loop over processes just started.
    fn new(plan: &'p Plan, dir: PathBuf, processes: Processes, injections: Injections) -> RunLoop<'p> {
        let ends_run = processes.slots.iter().position(|s| s.plan.spec.ends_run).expect("one process ends the run");
        let terminal = unsafe { libc::isatty(2) } == 1;
        let scenario = &plan.scenario.scenario;
        let progress =
            plan.progress.then(|| Progress::new(&dir, scenario.sample_count(), scenario.run().duration_s, terminal));
        RunLoop { plan, dir, processes, injections, progress, ends_run, stopped: None, failure: None, shutdown: None }
    }

    /// Starts every process of the pipeline, in its order; one that cannot start fails the run
    /// ([`RunLoop::fail`]: those already started are stopped).
    fn start_all(&mut self) {
        for k in 0..self.processes.slots.len() {
            if let Err(e) = self.processes.start(k, None) {
                self.fail(e);
                return;
            }
        }
        self.injections.started();
    }

    /// An error the run cannot go on with: said at once, and the run ends as on a stop request (every process
    /// stopped, the recorder writes the summary of the incomplete run), so the launcher never leaves its
    /// processes behind. An error during that shutdown is only said.
    fn fail(&mut self, error: RunError) {
        say(&format!("{error}: stopping all processes"));
        if self.failure.is_none() {
            self.failure = Some(error.to_string());
        }
        if self.shutdown.is_none() {
            self.begin_shutdown(Instant::now());
        }
    }

    /// One turn: the shutdown if the run is over (or its next signal), else the timers that are due; then a
    /// wait for the next event or timer and what the event changed. `false`: every process has ended.
    fn turn(&mut self, events: &Receiver<Event>, stop: &Receiver<StopRequest>) -> Result<bool, RunError> {
        let now = Instant::now();
        if self.shutdown.is_none() && self.is_over() {
            self.begin_shutdown(now);
        }
        if let Some(shutdown) = self.shutdown.as_mut() {
            let alive = self.processes.alive();
            if alive.is_empty() {
                return Ok(false);
            }
            shutdown.escalate(&alive, now, self.plan.escalation);
        } else {
            self.due_timers(now)?;
        }
        let files_changed = self.wait(events, stop)?;
        if self.shutdown.is_none() {
            self.injections.forget_ended_stops(&mut self.processes)?;
            if files_changed {
                self.injections.notice_first_sample(&self.dir, &self.processes);
                self.injections.check_triggers(&self.dir, &mut self.processes, true)?;
                self.injections.check_recoveries(&self.dir, &mut self.processes)?;
            }
        }
        Ok(true)
    }

    /// A stop was requested, the process that ends the run is down for good, or one cannot run; the source
    /// down for good fails the run ([`RunLoop::fail`]).
    fn is_over(&mut self) -> bool {
        if self.failure.is_none()
            && let Some(gone) = self.processes.source_gone.clone()
        {
            say(&format!("{gone}: stopping all processes"));
            self.failure = Some(gone);
        }
        self.stopped.is_some()
            || self.failure.is_some()
            || self.processes.slots[self.ends_run].done
            || self.processes.config_error.is_some()
    }

    /// Ends the progress line, says why the run stops, cancels the respawns and continues the processes the
    /// launcher stopped; their SIGINT comes a moment later ([`crate::shutdown`]).
    fn begin_shutdown(&mut self, now: Instant) {
        if let Some(p) = self.progress.as_mut() {
            p.finish();
        }
        self.progress = None;
        if let Some(StopRequest { signal: s }) = self.stopped {
            say(&format!("{}: stopping all processes", s.map_or("stop requested", signal_name)));
        } else if let Some(name) = &self.processes.config_error
            && !self.processes.slots[self.ends_run].done
        {
            say(&format!("{name} cannot run (a configuration error): stopping all processes"));
        }
        for s in self.processes.slots.iter_mut() {
            s.respawn = None;
        }
        let continued = self.injections.continue_all();
        self.shutdown = Some(Shutdown::begin(now, continued));
    }

    /// What is due at `now` (not while shutting down): respawns, fault triggers, SIGCONTs, recoveries,
    /// heartbeats, the progress line.
    fn due_timers(&mut self, now: Instant) -> Result<(), RunError> {
        self.processes.respawn_due(now, &mut self.injections)?;
        self.injections.check_triggers(&self.dir, &mut self.processes, false)?;
        self.injections.resume_due(now, &mut self.processes)?;
        self.injections.check_recoveries(&self.dir, &mut self.processes)?;
        stalls::check_beats(&self.dir, &mut self.processes, &mut self.injections)?;
        if let Some(p) = self.progress.as_mut() {
            p.tick(now);
        }
        Ok(())
    }

    /// Every moment the loop must wake at.
    fn timers(&self) -> Timers {
        let mut timers = Timers::new();
        if let Some(shutdown) = &self.shutdown {
            timers.at(shutdown.due());
            return timers;
        }
        timers.extend(self.processes.slots.iter().filter_map(|s| s.respawn.map(|r| r.due)));
        self.injections.add_timers(&mut timers);
        stalls::add_timers(&self.processes, &mut timers);
        timers.extend(self.progress.as_ref().map(Progress::due));
        timers
    }

    /// Blocks until an event, a stop request or the next timer, then takes every event queued, so one wake-up
    /// handles a burst. Returns whether a checkpoint or status file changed.
    fn wait(&mut self, events: &Receiver<Event>, stop: &Receiver<StopRequest>) -> Result<bool, RunError> {
        let timeout = self.timers().timeout(Instant::now());
        let mut files_changed = false;
        crossbeam_channel::select! {
            recv(events) -> e => files_changed |= self.handle(e.expect("the launcher holds a sender"))?,
            recv(stop) -> s => {
                if self.stopped.is_none() && self.shutdown.is_none() {
                    self.stopped = Some(s.unwrap_or(StopRequest { signal: None }));
                }
            },
            default(timeout) => {},
        }
        while let Ok(e) = events.try_recv() {
            files_changed |= self.handle(e)?;
        }
        Ok(files_changed)
    }

    /// Takes one event; `true` for a file change (handled after the wait).
    fn handle(&mut self, event: Event) -> Result<bool, RunError> {
        match event {
            Event::Ended { slot, pid, status } => {
                let shutting_down = self.shutdown.is_some();
                self.processes.ended(slot, pid, status, shutting_down, &mut self.injections)?;
                Ok(false)
            }
            Event::Files => Ok(true),
        }
    }

    /// Closes the recoveries still open, releases the prefix and reads what the run left.
    fn finish(mut self, started: Instant) -> Outcome {
        for slot in self.processes.slots.iter_mut() {
            if let Some(stall) = slot.open_stall.take() {
                let why = "the run ended before it beat again";
                self.processes.records.update_stalled(stall.index, |s| s.why = Some(why.into()));
            }
        }
        self.injections.finish(&mut self.processes);
        cleanup_prefix(&self.plan.prefix);
        let shm_left = protocol::shm_entries_for_prefix(&self.plan.prefix)
            .iter()
            .filter(|p| !p.to_string_lossy().contains("global_mgmt"))
            .count();
        let removed = self.processes.run_directory.removed();
        // A summary in a directory made again at the run's path is not the run's.
        let summary_written = !removed && self.dir.join("summary.json").exists();
        let loop_warnings = if summary_written { loop_warnings_of(&self.dir) } else { None };
        let environment = if summary_written && self.failure.is_none() {
            None
        } else {
            crate::environment::problem(&self.processes.run_directory, self.processes.sigbus_seen)
        };
        Outcome {
            run_dir: self.dir.clone(),
            prefix: self.plan.prefix.clone(),
            wall_s: started.elapsed().as_secs_f64(),
            stopped: self.stopped,
            summary_written,
            shm_left,
            restarts: self.processes.records.restarts.len(),
            config_error: self.processes.config_error.clone(),
            loop_warnings,
            failure: self.failure,
            write_failures: self.processes.records.write_failures.iter().map(ToString::to_string).collect(),
            environment,
        }
    }
}

/// `loop_warnings` of the run's `summary.json`; `None` (with a line saying why) when it cannot be read.
fn loop_warnings_of(dir: &Path) -> Option<LoopWarnings> {
    records::read_loop_warnings(&dir.join("summary.json")).unwrap_or_else(|e| {
        say(&format!("cannot read the loop warnings: {e}"));
        None
    })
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
            failure: None,
            write_failures: Vec::new(),
            environment: None,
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
