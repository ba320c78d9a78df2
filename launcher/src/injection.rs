//! The injected faults of a run and their recoveries.
//!
//! Drifts and meter faults (`--fault`, `--meter-fault`) are in the run's scenario from the start: they are only
//! listed. Kills and stalls (`--kill`, `--stall`) are [`Trigger`]s, fired when their WHEN comes (wall seconds
//! after sensor-sim's first sample, a simulated time, a cycle end). A kill's recovery is watched until the new
//! instance publishes ([`KillWatch`]); a stall is a SIGSTOP whose SIGCONT is a [`Resume`] due later.
//! Recoveries come from the status files the processes write at their first publication (`runtime::status`):
//! the time to recover is that status's CLOCK_MONOTONIC stamp minus the kill's.

use std::path::Path;
use std::time::{Duration, Instant};

use protocol::ProcessName;
use runtime::status::{monotonic_ns, read_status};

use crate::child::signal;
use crate::plan::Plan;
use crate::processes::Processes;
use crate::progress;
use crate::records::{Injected, Moment, NotInjected, Records, Recovery};
use crate::run::{RunError, say, seconds_since};
use crate::spec::When;
use crate::timers::Timers;

/// How long a killed process may take to publish again before its recovery counts as failed.
pub const RECOVERY_DEADLINE: Duration = Duration::from_secs(60);

/// What a trigger does to its process.
#[derive(Debug, Clone, Copy)]
enum Action {
    /// SIGKILL.
    Kill,
    /// SIGSTOP, and SIGCONT this many wall seconds later.
    Stall { duration_s: f64 },
}

/// A `--kill` or `--stall` waiting for its moment.
struct Trigger {
    /// Its number among the run's injected faults.
    fault: usize,
    slot: usize,
    when: When,
    action: Action,
    fired: bool,
    /// Due while its process was between two instances: logged once, injected once it runs again.
    deferred: bool,
}

/// The new instance after a kill.
#[derive(Debug, Clone, Copy)]
pub struct Respawned {
    pub pid: u32,
    /// The kill → its start [s].
    pub after_s: f64,
}

/// A kill (or a stall ended by SIGKILL) whose recovery is watched.
pub struct KillWatch {
    pub fault: usize,
    pub slot: usize,
    pub old_pid: u32,
    pub kill_mono_ns: u64,
    pub respawned: Option<Respawned>,
    pub deadline: Instant,
}

/// A process stopped by a `--stall`, to be continued.
#[derive(Debug, Clone, Copy)]
pub struct Resume {
    /// When its SIGCONT is due.
    pub due: Instant,
    pub fault: usize,
    pub slot: usize,
    /// The stopped instance.
    pub pid: u32,
    /// The SIGSTOP's stamp [mono ns].
    pub stopped_ns: u64,
}

/// Where the run's progress files are read for the triggers, once per check.
struct Progress<'d> {
    dir: &'d Path,
    sim: Option<Option<f64>>,
    cycle: Option<Option<u64>>,
}

impl Progress<'_> {
    fn sim_s(&mut self) -> Option<f64> {
        let dir = self.dir;
        *self.sim.get_or_insert_with(|| progress::sensor_progress(dir).map(|s| s.next_t_s))
    }

    fn cycle(&mut self) -> Option<u64> {
        let dir = self.dir;
        *self.cycle.get_or_insert_with(|| progress::estimator_progress(dir).map(|s| s.cycle))
    }
}

/// The kills and stalls of a run: their triggers, the stopped processes and the recoveries watched.
pub struct Injections {
    triggers: Vec<Trigger>,
    pub watches: Vec<KillWatch>,
    pub resumes: Vec<Resume>,
    /// sensor-sim's slot, whose first sample starts the wall clock of the faults.
    sensor: Option<usize>,
    /// Wall-clock fault times count from sensor-sim's first sample (from the start, without a sensor-sim).
    first_sample: Option<Instant>,
}

impl Injections {
    /// Lists the drifts and meter faults as injected (they are in the scenario from the start) and arms the
    /// kills and stalls, numbered after them.
    pub fn new(plan: &Plan, processes: &mut Processes) -> Injections {
        let mut fault = record_scenario_faults(plan, &mut processes.records);
        let mut triggers = Vec::new();
        let mut arm = |process: &str, when: When, action: Action| {
            triggers.push(Trigger {
                fault,
                slot: processes.slot_of(process),
                when,
                action,
                fired: false,
                deferred: false,
            });
            fault += 1;
        };
        for k in &plan.kills {
            arm(&k.process, k.when, Action::Kill);
        }
        for s in &plan.stalls {
            arm(&s.process, s.when, Action::Stall { duration_s: s.duration_s });
        }
        let sensor = processes.slots.iter().position(|s| s.plan.spec.name == ProcessName::SensorSim);
        Injections { triggers, watches: Vec::new(), resumes: Vec::new(), sensor, first_sample: None }
    }

    /// Starts the wall clock now if the pipeline has no sensor-sim (call once all processes are started).
    pub fn started(&mut self) {
        if self.sensor.is_none() {
            self.first_sample = Some(Instant::now());
        }
    }

    /// Slot `k` was started again as `pid`: the kills watched on it learn of their new instance.
    pub fn respawned(&mut self, k: usize, pid: u32) {
        for w in self.watches.iter_mut().filter(|w| w.slot == k && w.respawned.is_none()) {
            w.respawned = Some(Respawned { pid, after_s: seconds_since(w.kill_mono_ns, monotonic_ns()) });
        }
    }

    /// Slot `k` (`name`) stays down for `reason`: the kills watched on it that wait for a new instance fail.
    pub fn stays_down(&mut self, k: usize, name: &str, reason: &str, records: &mut Records) -> Result<(), RunError> {
        let mut i = 0;
        while i < self.watches.len() {
            if self.watches[i].slot == k && self.watches[i].respawned.is_none() {
                let w = self.watches.remove(i);
                records.add_recovery(Recovery::failed(w.fault, name, None, reason.to_string()));
            } else {
                i += 1;
            }
        }
        Ok(())
    }

    /// Notes sensor-sim's first sample (its status file), which starts the wall clock of the faults.
    pub fn notice_first_sample(&mut self, dir: &Path, processes: &Processes) {
        if self.first_sample.is_none()
            && self.sensor.is_some_and(|k| read_status(dir, processes.slots[k].name()).is_some())
        {
            self.first_sample = Some(Instant::now());
        }
    }

    /// The moments something of this is due: the SIGCONTs, the recoveries' deadlines, the wall-clock triggers.
    pub fn add_timers(&self, timers: &mut Timers) {
        timers.extend(self.resumes.iter().map(|r| r.due));
        timers.extend(self.watches.iter().map(|w| w.deadline));
        if let Some(start) = self.first_sample {
            timers.extend(self.triggers.iter().filter(|t| !t.fired).filter_map(|t| match t.when {
                When::WallS(s) => Some(start + Duration::from_secs_f64(s)),
                _ => None,
            }));
        }
    }

    /// Fires the kills and stalls whose time has come. `files`: the checkpoints may have changed (read them).
    pub fn check_triggers(&mut self, dir: &Path, processes: &mut Processes, files: bool) -> Result<(), RunError> {
        if self.triggers.iter().all(|t| t.fired) {
            return Ok(());
        }
        let now = Instant::now();
        let mut progress = Progress { dir, sim: None, cycle: None };
        for i in 0..self.triggers.len() {
            let t = &self.triggers[i];
            if t.fired {
                continue;
            }
            let due = match t.when {
                When::WallS(s) => self.first_sample.is_some_and(|f| now >= f + Duration::from_secs_f64(s)),
                When::SimS(x) => files && progress.sim_s().is_some_and(|t| t >= x),
                When::CycleEnd(n) => files && progress.cycle().is_some_and(|c| c > n),
            };
            if due && !self.defer(i, processes) {
                self.fire(i, dir, now, processes)?;
            }
        }
        Ok(())
    }

    /// Whether trigger `i` must wait because its process is between two instances (killed by an earlier fault
    /// and not publishing again yet, or exited and not yet respawned or reaped): so two kills close together
    /// are two kills of two instances. Logged once.
    fn defer(&mut self, i: usize, processes: &Processes) -> bool {
        let t = &self.triggers[i];
        let slot = &processes.slots[t.slot];
        let between = !slot.done
            && (self.watches.iter().any(|w| w.slot == t.slot)
                || slot.respawn.is_some()
                || slot.pid.is_some_and(|pid| !runtime::resources::running(pid)));
        let t = &mut self.triggers[i];
        if between && !std::mem::replace(&mut t.deferred, true) {
            say(&format!(
                "fault {}: {} is between two instances at {}; injected once it runs again",
                t.fault,
                slot.name(),
                t.when
            ));
        }
        between
    }

    /// Fires trigger `i`: the signal first (a kill at a cycle end must not wait for the bookkeeping), then the
    /// record and what watches its recovery.
    fn fire(&mut self, i: usize, dir: &Path, now: Instant, processes: &mut Processes) -> Result<(), RunError> {
        let t = &mut self.triggers[i];
        t.fired = true;
        let (fault, slot, when, action) = (t.fault, t.slot, t.when, t.action);
        let name = processes.slots[slot].name().to_string();
        let Some(pid) = processes.slots[slot].pid else {
            say(&format!("fault {fault}: {name} is not running at {when}; nothing injected"));
            return Ok(());
        };
        let sig = if matches!(action, Action::Kill) { libc::SIGKILL } else { libc::SIGSTOP };
        let at_ns = monotonic_ns();
        if !signal(pid, sig) {
            say(&format!("fault {fault}: {name} (pid {pid}) was gone already"));
            return Ok(());
        }
        let moment = Moment { at: when.to_string(), sim_t_s: progress::sensor_progress(dir).map(|s| s.next_t_s) };
        let time = runtime::log::utc_now();
        let records = &mut processes.records;
        match action {
            Action::Kill => {
                say(&format!("fault {fault}: SIGKILL {name} (pid {pid}) at {when}"));
                records.add_injected(Injected::Kill { fault, time, process: name, pid, moment });
                let deadline = now + RECOVERY_DEADLINE;
                self.watches.push(KillWatch {
                    fault,
                    slot,
                    old_pid: pid,
                    kill_mono_ns: at_ns,
                    respawned: None,
                    deadline,
                });
            }
            Action::Stall { duration_s } => {
                say(&format!("fault {fault}: SIGSTOP {name} (pid {pid}) at {when} for {duration_s}s"));
                records.add_injected(Injected::Stall { fault, time, process: name, pid, moment, duration_s });
                let due = now + Duration::from_secs_f64(duration_s);
                self.resumes.push(Resume { due, fault, slot, pid, stopped_ns: at_ns });
            }
        }
        Ok(())
    }

    /// Sends the SIGCONTs that are due, each recorded as its stall's recovery.
    pub fn resume_due(&mut self, now: Instant, processes: &mut Processes) -> Result<(), RunError> {
        let mut k = 0;
        while k < self.resumes.len() {
            if now < self.resumes[k].due {
                k += 1;
                continue;
            }
            let r = self.resumes.remove(k);
            signal(r.pid, libc::SIGCONT);
            let name = processes.slots[r.slot].name().to_string();
            say(&format!("fault {}: SIGCONT {name} (pid {})", r.fault, r.pid));
            processes.records.add_recovery(Recovery {
                pid: Some(r.pid),
                recovered: true,
                resumed_after_s: Some(seconds_since(r.stopped_ns, monotonic_ns())),
                why: None,
                ..Recovery::failed(r.fault, &name, None, String::new())
            });
        }
        Ok(())
    }

    /// Forgets the stalls whose process ended before its SIGCONT (a kill, a failure): nothing to continue.
    pub fn forget_ended_stops(&mut self, processes: &mut Processes) -> Result<(), RunError> {
        let mut i = 0;
        while i < self.resumes.len() {
            let r = self.resumes[i];
            if processes.slots[r.slot].pid == Some(r.pid) {
                i += 1;
                continue;
            }
            self.resumes.remove(i);
            let name = processes.slots[r.slot].name().to_string();
            let why = "ended while stopped, before its SIGCONT".to_string();
            processes.records.add_recovery(Recovery::failed(r.fault, &name, Some(r.pid), why));
        }
        Ok(())
    }

    /// Continues every process the launcher stopped (the shutdown's first step); whether there was any.
    pub fn continue_all(&mut self) -> bool {
        let continued = !self.resumes.is_empty();
        for r in self.resumes.drain(..) {
            let _ = signal(r.pid, libc::SIGCONT);
        }
        continued
    }

    /// Kills whose new instance has published (its status file), or whose deadline passed.
    pub fn check_recoveries(&mut self, dir: &Path, processes: &mut Processes) -> Result<(), RunError> {
        let now = Instant::now();
        let mut i = 0;
        while i < self.watches.len() {
            let w = &self.watches[i];
            let name = processes.slots[w.slot].name().to_string();
            let published =
                w.respawned.and_then(|r| read_status(dir, &name).filter(|s| s.pid == r.pid && r.pid != w.old_pid));
            if let Some(status) = published {
                let respawned = w.respawned.expect("published implies respawned");
                let after = seconds_since(w.kill_mono_ns, status.first_published_mono_ns);
                say(&format!(
                    "recovered: {name} publishing again {after:.3} s after the SIGKILL (pid {})",
                    respawned.pid
                ));
                processes.records.add_recovery(Recovery {
                    fault: w.fault,
                    process: name,
                    pid: Some(respawned.pid),
                    recovered: true,
                    respawned_after_s: Some(respawned.after_s),
                    publishing_again_at: Some(status.first_published_utc),
                    publishing_again_after_s: Some(after),
                    resumed_after_s: None,
                    why: None,
                });
                self.watches.remove(i);
            } else if now >= w.deadline {
                let why = if w.respawned.is_some() { "respawned, but published nothing" } else { "not respawned" };
                let pid = w.respawned.map(|r| r.pid);
                processes.records.add_recovery(Recovery::failed(w.fault, &name, pid, why.into()));
                self.watches.remove(i);
            } else {
                i += 1;
            }
        }
        Ok(())
    }

    /// The recoveries still open when the run ended: failed, with the reason; the kills and stalls never
    /// injected: said and recorded.
    pub fn finish(&mut self, processes: &mut Processes) {
        for t in self.triggers.iter().filter(|t| !t.fired) {
            let process = processes.slots[t.slot].name().to_string();
            let why = if t.deferred {
                format!("{process} was between two instances from its time on until the run ended")
            } else {
                "the run ended before its time came".to_string()
            };
            let kind = match t.action {
                Action::Kill => "kill",
                Action::Stall { .. } => "stall",
            };
            say(&format!("fault {}: {kind} {process} at {} was never injected: {why}", t.fault, t.when));
            processes.records.add_not_injected(NotInjected {
                fault: t.fault,
                kind: kind.into(),
                process,
                at: t.when.to_string(),
                why,
            });
        }
        for w in self.watches.drain(..) {
            let why = if w.respawned.is_some() {
                "respawned, but published nothing before the run ended"
            } else {
                "not respawned before the run ended"
            };
            let name = processes.slots[w.slot].name().to_string();
            processes.records.add_recovery(Recovery::failed(w.fault, &name, w.respawned.map(|r| r.pid), why.into()));
        }
    }
}

/// Lists `--fault` and `--meter-fault` as injected; returns how many (the next fault's number).
fn record_scenario_faults(plan: &Plan, records: &mut Records) -> usize {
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
        });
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
        });
        fault += 1;
    }
    fault
}
