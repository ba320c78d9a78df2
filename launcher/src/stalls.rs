//! Stalls seen in the heartbeats: every process beats (`DIR/status/NAME.beat`, `runtime::heartbeat`) with the
//! timeout the launcher gives it (`SELFORG_HEARTBEAT_TIMEOUT_S`); the launcher reads each instance's file at
//! the moments [`crate::liveness::BeatWatch`] names, which are among the run loop's timers. A stall is logged
//! (`selforg: estimator stalled: no heartbeat for 2.00 s …`), recorded (`faults.json` → `stalled`) and, with
//! `on_stall = "restart"`, ended with SIGKILL, so the restart policy respawns the process; its recovery is the
//! next beat (of the same instance, or of the new one).

use std::path::Path;
use std::time::{Duration, Instant};

use runtime::status::monotonic_ns;

use crate::child::signal;
use crate::injection::{Injections, KillWatch, RECOVERY_DEADLINE};
use crate::liveness::Change;
use crate::policy::OnStall;
use crate::processes::{OpenStall, Processes};
use crate::records::Stalled;
use crate::run::{RunError, say, seconds_since};
use crate::timers::Timers;

/// The moments a running instance's heartbeat file is to be read.
pub fn add_timers(processes: &Processes, timers: &mut Timers) {
    let now_ns = monotonic_ns();
    let due = processes.slots.iter().filter(|s| s.pid.is_some()).filter_map(|s| s.beat.as_ref()?.next_ns());
    timers.extend(due.map(|t| Instant::now() + Duration::from_nanos(t.saturating_sub(now_ns))));
}

/// Reads the heartbeats that are due ([`crate::liveness::BeatWatch::next_ns`]) and acts on what changed: a
/// stall is logged, recorded and, by policy, ended with SIGKILL (the restart policy respawns it); a beat after
/// a stall is its recovery.
pub fn check_beats(dir: &Path, processes: &mut Processes, injections: &mut Injections) -> Result<(), RunError> {
    let now_ns = monotonic_ns();
    for k in 0..processes.slots.len() {
        let slot = &mut processes.slots[k];
        let (Some(pid), Some(watch)) = (slot.pid, slot.beat.as_mut()) else { continue };
        if watch.next_ns().is_none_or(|t| t > now_ns) {
            continue;
        }
        let name = slot.plan.spec.name.clone();
        let beat = runtime::heartbeat::read_beat(dir, &name).unwrap_or_else(|e| {
            say(&format!("warning: {e}"));
            None
        });
        let Some(change) = watch.observe(beat, now_ns) else { continue };
        let instance = Instance { k, pid, name: &name, now_ns };
        match change {
            Change::FirstBeat { at_ns } => first_beat(&instance, at_ns, processes)?,
            Change::BeatingAgain { beat_ns, reported_ns, last_beat_ns } => {
                beating_again(&instance, beat_ns, reported_ns, last_beat_ns, processes)?
            }
            Change::Unwatched => say(&format!(
                "{name} (pid {pid}) wrote no heartbeat ({}) within {} s of its start: not watched for stalls",
                runtime::heartbeat::beat_path(dir, &name).display(),
                processes.slots[k].plan.spec.heartbeat.startup.as_secs_f64()
            )),
            Change::Stalled { beats, last_beat_ns: _, no_beat_for_ns } => {
                stalled(&instance, beats, no_beat_for_ns, processes, injections)?
            }
        }
    }
    Ok(())
}

/// The instance a heartbeat reading is about.
struct Instance<'a> {
    /// Its slot.
    k: usize,
    pid: u32,
    name: &'a str,
    /// When the reading was taken [mono ns].
    now_ns: u64,
}

/// The first beat of an instance: the recovery of a stall the launcher ended with SIGKILL.
fn first_beat(i: &Instance<'_>, at_ns: u64, processes: &mut Processes) -> Result<(), RunError> {
    let slot = &mut processes.slots[i.k];
    let Some(stall) = slot.open_stall.filter(|s| s.restarted) else { return Ok(()) };
    slot.open_stall = None;
    let after = seconds_since(stall.reported_ns, at_ns);
    say(&format!("{} beating again (pid {}, respawned) {after:.3} s after its stall was reported", i.name, i.pid));
    processes.records.update_stalled(stall.index, |s| {
        (s.recovered, s.beating_again_after_s, s.beating_pid) = (true, Some(after), Some(i.pid));
    });
    Ok(())
}

/// A beat of a stalled instance: the recovery of a stall only reported.
fn beating_again(
    i: &Instance<'_>,
    beat_ns: u64,
    reported_ns: u64,
    last_beat_ns: u64,
    processes: &mut Processes,
) -> Result<(), RunError> {
    let (after, stalled_s) = (seconds_since(reported_ns, beat_ns), seconds_since(last_beat_ns, beat_ns));
    say(&format!("{} beating again (pid {}) after {stalled_s:.3} s without a heartbeat", i.name, i.pid));
    let slot = &mut processes.slots[i.k];
    let Some(stall) = slot.open_stall.filter(|s| !s.restarted) else { return Ok(()) };
    slot.open_stall = None;
    processes.records.update_stalled(stall.index, |s| {
        (s.recovered, s.beating_again_after_s, s.stalled_s, s.beating_pid) =
            (true, Some(after), Some(stalled_s), Some(i.pid));
    });
    Ok(())
}

/// What the launcher does about a stall: restart it (SIGKILL), or only report it and why.
struct StallAction {
    restart: bool,
    /// Why it is only reported although `on_stall = "restart"` (the restart policy would not respawn it).
    not_restarted: Option<String>,
}

impl StallAction {
    fn of(processes: &Processes, k: usize) -> StallAction {
        let slot = &processes.slots[k];
        let not_restarted = match slot.plan.spec.heartbeat.on_stall {
            OnStall::Restart => {
                slot.restarts.would_respawn(&slot.plan.spec.restart).map(|why| format!("not respawned ({why})"))
            }
            OnStall::Report => None,
        };
        let restart = slot.plan.spec.heartbeat.on_stall == OnStall::Restart && not_restarted.is_none();
        StallAction { restart, not_restarted }
    }

    /// For the log line.
    fn describe(&self) -> String {
        match (&self.not_restarted, self.restart) {
            (_, true) => "SIGKILL, to be respawned (on_stall = restart)".to_string(),
            (Some(why), _) => format!("reported only: {why}"),
            (None, false) => "reported only (on_stall = report)".to_string(),
        }
    }
}

/// A stall: logged, recorded (with the `--stall` in force, if any) and, by policy, ended with SIGKILL. An
/// injected stall ended that way is over: its recovery is the new instance publishing, as after a kill.
fn stalled(
    i: &Instance<'_>,
    beats: u64,
    no_beat_for_ns: u64,
    processes: &mut Processes,
    injections: &mut Injections,
) -> Result<(), RunError> {
    let no_beat_s = no_beat_for_ns as f64 / 1e9;
    let injected = injections.resumes.iter().position(|r| r.slot == i.k && r.pid == i.pid);
    let (fault, stopped_to_reported_s) = injected
        .map(|r| (injections.resumes[r].fault, seconds_since(injections.resumes[r].stopped_ns, i.now_ns)))
        .unzip();
    let action = StallAction::of(processes, i.k);
    let timeout = processes.slots[i.k].plan.spec.heartbeat.timeout;
    let since = if beats == 0 { " since its start" } else { "" };
    say(&format!(
        "{} stalled: no heartbeat for {no_beat_s:.2} s{since} (pid {}, timeout {:.2} s); {}",
        i.name,
        i.pid,
        timeout.as_secs_f64(),
        action.describe()
    ));
    let index = processes.records.add_stalled(Stalled {
        process: i.name.to_string(),
        pid: i.pid,
        time: runtime::log::utc_now(),
        timeout_s: timeout.as_secs_f64(),
        no_heartbeat_s: (no_beat_s * 1e6).round() / 1e6,
        beats,
        fault,
        stopped_to_reported_s,
        action: if action.restart { OnStall::Restart } else { OnStall::Report },
        not_restarted: action.not_restarted,
        recovered: false,
        beating_again_after_s: None,
        stalled_s: None,
        beating_pid: None,
        why: None,
    });
    let slot = &mut processes.slots[i.k];
    slot.open_stall = Some(OpenStall { index, restarted: action.restart, reported_ns: i.now_ns });
    if action.restart {
        if let Some(r) = injected {
            let resume = injections.resumes.remove(r);
            injections.watches.push(KillWatch {
                fault: resume.fault,
                slot: i.k,
                old_pid: i.pid,
                kill_mono_ns: i.now_ns,
                respawned: None,
                deadline: Instant::now() + RECOVERY_DEADLINE,
            });
        }
        slot.kill_cause = Some(format!("stalled: no heartbeat for {no_beat_s:.2} s"));
        signal(i.pid, libc::SIGKILL);
    }
    Ok(())
}
