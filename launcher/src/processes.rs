//! The pipeline's processes during a run: one [`Slot`] per process (its running instance, its restarts, its
//! heartbeat), starting an instance, and what follows its end (the restart policy, [`crate::policy`]).

use protocol::ProcessName;
use std::path::PathBuf;
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;
use runtime::status::monotonic_ns;

use crate::child::{self, StartSpec};
use crate::injection::Injections;
use crate::liveness::BeatWatch;
use crate::plan::{Plan, ProcessPlan};
use crate::policy::{Decision, Ending, NoRestart, Restarts};
use crate::records::{Records, Restart};
use crate::run::{Event, RunError, say};

/// A respawn waiting for its delay.
#[derive(Debug, Clone, Copy)]
pub struct Respawn {
    pub due: Instant,
    /// How the previous instance ended (its exit code, or 128 + the signal).
    pub exit_code: i32,
    /// The restart's number in the run (1-based).
    pub restart: u32,
    pub delay: Duration,
}

/// A reported stall waiting for its recovery.
#[derive(Debug, Clone, Copy)]
pub struct OpenStall {
    /// Its index in `faults.json` → `stalled`.
    pub index: usize,
    /// The launcher SIGKILLed it (`on_stall = "restart"`): its recovery is the next instance's first beat.
    pub restarted: bool,
    /// When it was reported [mono ns].
    pub reported_ns: u64,
}

/// One process of the pipeline.
pub struct Slot {
    pub plan: ProcessPlan,
    pub pid: Option<u32>,
    pub started: Instant,
    pub restarts: Restarts,
    pub respawn: Option<Respawn>,
    /// Down for good (finished, or not restarted).
    pub done: bool,
    /// Why it stays down (for recoveries waiting on it).
    pub down_why: Option<String>,
    /// The running instance's heartbeat as followed.
    pub beat: Option<BeatWatch>,
    pub open_stall: Option<OpenStall>,
    /// Why the launcher ended the instance (for the restart's record).
    pub kill_cause: Option<String>,
}

impl Slot {
    fn new(plan: &ProcessPlan, started: Instant) -> Slot {
        Slot {
            plan: plan.clone(),
            pid: None,
            started,
            restarts: Restarts::default(),
            respawn: None,
            done: false,
            down_why: None,
            beat: None,
            open_stall: None,
            kill_cause: None,
        }
    }

    pub fn name(&self) -> &str {
        self.plan.spec.name.as_str()
    }
}

/// The processes and what their handlers share: the run directory, the environment every instance gets, the
/// event channel its waiting thread reports to, and the launcher's records.
pub struct Processes {
    pub slots: Vec<Slot>,
    dir: PathBuf,
    /// The run directory as prepared: no instance starts once it is removed.
    pub run_directory: crate::environment::RunDirectory,
    env: Vec<(String, String)>,
    tx: Sender<Event>,
    pub records: Records,
    /// The first process that exited with a configuration error: the run cannot go on without it.
    pub config_error: Option<String>,
    /// Whether an instance was killed by SIGBUS (its shared memory could not be backed: `/dev/shm` full).
    pub sigbus_seen: bool,
    /// The source of the run (sensor-sim) is down for good after its restarts: nothing more can come, so the
    /// run cannot go on (`sensor-sim is down for good: …`).
    pub source_gone: Option<String>,
}

impl Processes {
    /// The slots of `plan`'s processes, none started yet.
    pub fn new(plan: &Plan, dir: PathBuf, tx: Sender<Event>, records: Records, started: Instant) -> Processes {
        let mut env = vec![
            ("SELFORG_PREFIX".to_string(), plan.prefix.clone()),
            ("SELFORG_RUN_DIR".to_string(), dir.display().to_string()),
            ("SELFORG_SCENARIO".to_string(), crate::config::run_scenario_path(&dir).display().to_string()),
        ];
        if plan.busy_poll {
            env.push(("SELFORG_BUSY_POLL".to_string(), "true".to_string()));
        }
        let slots = plan.processes.iter().map(|p| Slot::new(p, started)).collect();
        let run_directory = crate::environment::RunDirectory::at(&dir);
        Processes {
            slots,
            dir,
            run_directory,
            env,
            tx,
            records,
            config_error: None,
            sigbus_seen: false,
            source_gone: None,
        }
    }

    /// The slot of the process named `name` (the plan has checked that it exists).
    pub fn slot_of(&self, name: &str) -> usize {
        self.slots.iter().position(|s| s.plan.spec.name == name).expect("checked by Plan::new")
    }

    /// Starts slot `k` (a restart when `restart` is given); returns its pid.
    pub fn start(&mut self, k: usize, restart: Option<Respawn>) -> Result<u32, RunError> {
        if self.run_directory.removed() {
            return Err(RunError::RunDirRemoved { path: self.run_directory.path.clone() });
        }
        let slot = &mut self.slots[k];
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
        let start_error = |source| RunError::Start { process: name.to_string(), program: spec.program.clone(), source };
        let child = child::start(&spec).map_err(start_error)?;
        let pid = child.id();
        slot.pid = Some(pid);
        slot.started = Instant::now();
        slot.beat = Some(BeatWatch::new(pid, monotonic_ns(), &slot.plan.spec.heartbeat));
        let tx = self.tx.clone();
        let waiter = std::sync::Arc::new(std::sync::Mutex::new(Some(child)));
        let waited = waiter.clone();
        let spawned = std::thread::Builder::new().name(format!("wait-{name}")).spawn(move || {
            let mut child = waited.lock().expect("the child").take().expect("one waiter");
            let status = child.wait().expect("wait for a child of this launcher");
            let _ = tx.send(Event::Ended { slot: k, pid, status });
        });
        if let Err(source) = spawned {
            // Nobody would ever wait for it: the instance goes before the error is reported.
            if let Some(mut child) = waiter.lock().expect("the child").take() {
                let _ = child.kill();
                let _ = child.wait();
            }
            slot.pid = None;
            return Err(start_error(child::StartError::Spawn(source)));
        }
        let pid_file = self.dir.join("pids").join(format!("{name}.pid"));
        if let Err(source) = std::fs::write(&pid_file, format!("{pid}\n")) {
            self.records.failed(crate::records::RecordError { path: pid_file, source });
        }
        if let Some(r) = restart {
            self.records.add_restart(Restart {
                time: runtime::log::utc_now(),
                process: name.to_string(),
                exit_code: r.exit_code,
                restart: r.restart,
                delay_s: r.delay.as_secs_f64(),
                pid,
                cause: slot.kill_cause.take(),
            });
        }
        Ok(pid)
    }

    /// Starts the respawns whose delay is over; a kill's recovery watch learns of its new instance.
    pub fn respawn_due(&mut self, now: Instant, injections: &mut Injections) -> Result<(), RunError> {
        for k in 0..self.slots.len() {
            if let Some(respawn) = self.slots[k].respawn
                && now >= respawn.due
            {
                self.slots[k].respawn = None;
                let pid = self.start(k, Some(respawn))?;
                injections.respawned(k, pid);
            }
        }
        Ok(())
    }

    /// Instance `pid` of slot `k` ended: the restart policy decides (nothing is restarted while shutting down).
    pub fn ended(
        &mut self,
        k: usize,
        pid: u32,
        status: ExitStatus,
        shutting_down: bool,
        injections: &mut Injections,
    ) -> Result<(), RunError> {
        let slot = &mut self.slots[k];
        if slot.pid != Some(pid) {
            return Ok(());
        }
        slot.pid = None;
        slot.beat = None;
        let _ = std::fs::remove_file(self.dir.join("pids").join(format!("{}.pid", slot.name())));
        let ending = Ending::of(status);
        let code = ending.code();
        self.sigbus_seen |= code == 128 + libc::SIGBUS;
        if shutting_down {
            slot.done = true;
            return Ok(());
        }
        // A stall only reported ends with its instance; one the launcher restarts waits for the next instance.
        if let Some(stall) = slot.open_stall.filter(|s| !s.restarted) {
            slot.open_stall = None;
            self.records
                .update_stalled(stall.index, |s| s.why = Some(format!("exited with code {code} while stalled")));
        }
        match slot.restarts.on_end(&slot.plan.spec.restart, ending, slot.started.elapsed()) {
            Decision::Respawn { delay, restart } => {
                say(&format!(
                    "{} exited with code {code}; respawning in {}s (restart {restart})",
                    slot.name(),
                    delay.as_secs_f64()
                ));
                slot.respawn = Some(Respawn { due: Instant::now() + delay, exit_code: code, restart, delay });
                Ok(())
            }
            Decision::Stay(why) => self.stays_down(k, code, why, injections),
        }
    }

    /// Slot `k` stays down (its instance ended with `code` and is not restarted, for `why`): said, and the
    /// stall and kill recoveries waiting on it fail with the reason.
    fn stays_down(&mut self, k: usize, code: i32, why: NoRestart, injections: &mut Injections) -> Result<(), RunError> {
        let slot = &mut self.slots[k];
        slot.done = true;
        let name = slot.plan.spec.name.to_string();
        let text = match &why {
            NoRestart::Finished => None,
            NoRestart::ConfigError => {
                self.config_error.get_or_insert_with(|| name.clone());
                Some(format!("{name} exited with code {code} (a configuration error); not respawned"))
            }
            NoRestart::Disabled => Some(format!("{name} exited with code {code}; not respawned (--no-respawn)")),
            NoRestart::MaxRestarts(max) => Some(format!(
                "{name} exited with code {code}; not respawned: {} restarts already (--max-restarts {max})",
                slot.restarts.count
            )),
        };
        if let Some(t) = &text {
            say(t);
        }
        let gave_up = matches!(why, NoRestart::MaxRestarts(_));
        let reason = match why {
            NoRestart::MaxRestarts(max) => format!("not respawned (--max-restarts {max} reached)"),
            other => format!("not respawned ({other})"),
        };
        if gave_up && slot.plan.spec.name == ProcessName::SensorSim {
            self.source_gone = Some(format!("{name} is down for good ({reason})"));
        }
        slot.down_why = Some(reason.clone());
        if let Some(stall) = slot.open_stall.take() {
            self.records.update_stalled(stall.index, |s| s.why = Some(reason.clone()));
        }
        injections.stays_down(k, &name, &reason, &mut self.records)
    }

    /// The processes running now (for the shutdown).
    pub fn alive(&self) -> Vec<crate::shutdown::Alive<'_>> {
        self.slots.iter().filter_map(|s| Some(crate::shutdown::Alive { name: s.name(), pid: s.pid? })).collect()
    }
}
