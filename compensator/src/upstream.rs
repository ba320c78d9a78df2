//! Whether the processes upstream of the compensator are running: the estimator (the source of every
//! compensation) and the supervisor (which keeps the estimator's mode right).
//!
//! While either is down the compensator keeps applying the last compensation it has, but flags every nav
//! sample degraded. "Down" is iceoryx2's view of the process's node: a node whose process died (SIGKILL) is
//! `Dead` until someone removes its resources, one that exited is gone; both count as down as soon as it
//! happened. A stopped (SIGSTOP) or hung process still has a live node: it counts as down (**stalled**) when
//! its heartbeat (`DIR/status/NAME.beat`, [`runtime::heartbeat`]) is older than the timeout written in that
//! same file (the launcher's `heartbeat.timeout_s` for that process, given to it in
//! `SELFORG_HEARTBEAT_TIMEOUT_S`), so the compensator needs no setting of its own; a process that writes no
//! heartbeat, or has not beaten yet since it started, is judged by its node alone. Nav is then flagged
//! degraded within the timeout + [`CHECK_EVERY`] of the stall's start, and counted
//! (`nav_degraded_upstream_stalled` in `DIR/stats/compensator.json`). Independently, a compensation that gets
//! too old flags nav degraded too
//! ([`ActiveCompensation::is_stale_at`](crate::compensate::ActiveCompensation::is_stale_at)).
//!
//! Listing the nodes reads and parses every node's details file (a TOML copy of its configuration) and
//! formats that configuration into an error context on the way: far more than compensating a sample (≈ 1 µs),
//! and, done every [`CHECK_EVERY`], the largest cost of an idle compensator. So it is not done on the data path:
//! a watcher thread looks every [`CHECK_EVERY`] (sleeping in between) and publishes the answer in an atomic the
//! data path reads for free. And it lists the nodes only when it must: each look reads the two heartbeat files
//! (64 bytes each) and, while both name the same pids as at the last listing and both pids are running (not
//! gone, not a zombie: `/proc/PID/stat`), nothing can have died, so the nodes are listed again only after
//! [`LIST_EVERY`]. A pid that changed, stopped running or has no heartbeat file (a process that writes none, one
//! down, or a remote one the bridge stands in for) makes every look a listing, as before. So a death is still
//! seen within [`CHECK_EVERY`], and a node that goes away while its process lives on (a process on its way out)
//! within [`LIST_EVERY`].
//! The thread runs at nice 19 ([`runtime::sched`]): when it shares a CPU with the data path (the compensator
//! pinned beside the sensor), a raw sample arriving preempts the listing, yet under full load it still runs.
//!
//! Start-up: a process not seen yet counts as up for [`STARTUP_GRACE`] after the compensator started (the
//! processes start together, in no guaranteed order), and as down once it was seen and is gone, or when the
//! grace ends without it. (Counting it down at once would flag the first nav samples degraded and, in an
//! as-fast run, skip the wait for the first estimates, making nav depend on which process started first.)
//! Measured (bench, 1 kHz): done inline it put a 0.6–4 ms delay on one nav sample every 50 ms and alone made
//! raw → nav p99.9 2.4 ms.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
use runtime::heartbeat::Beat;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The longest a dead upstream process goes unnoticed.
pub const CHECK_EVERY: Duration = Duration::from_millis(50);

/// How often the nodes are listed while the heartbeat files vouch for both processes (see [`Upstream`]).
pub const LIST_EVERY: Duration = Duration::from_secs(1);

/// How long a watched process that has not been seen yet counts as up after the compensator started.
pub const STARTUP_GRACE: Duration = Duration::from_secs(2);

/// The node names watched (the process names on the bus).
pub const WATCHED: [&str; 2] = ["estimator", "supervisor"];

/// Which of [`WATCHED`] are up: a live node and, if it beats, a heartbeat within its timeout. A stalled one
/// (live node, heartbeat too old) is down and also flagged `*_stalled`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Liveness {
    pub estimator: bool,
    pub supervisor: bool,
    pub estimator_stalled: bool,
    pub supervisor_stalled: bool,
}

impl Liveness {
    /// Both up.
    pub const ALL_UP: Liveness =
        Liveness { estimator: true, supervisor: true, estimator_stalled: false, supervisor_stalled: false };

    pub fn all_up(&self) -> bool {
        self.estimator && self.supervisor
    }

    /// One of them is down because it is stalled.
    pub fn any_stalled(&self) -> bool {
        self.estimator_stalled || self.supervisor_stalled
    }

    /// The names of those down, for log lines (`estimator (stalled)` for a stalled one).
    pub fn down(&self) -> Vec<&'static str> {
        let name = |up: bool, stalled: bool, plain: &'static str, flagged: &'static str| {
            (!up).then_some(if stalled { flagged } else { plain })
        };
        [
            name(self.estimator, self.estimator_stalled, WATCHED[0], "estimator (stalled: no heartbeat)"),
            name(self.supervisor, self.supervisor_stalled, WATCHED[1], "supervisor (stalled: no heartbeat)"),
        ]
        .into_iter()
        .flatten()
        .collect()
    }

    fn to_bits(self) -> u8 {
        u8::from(self.estimator)
            | u8::from(self.supervisor) << 1
            | u8::from(self.estimator_stalled) << 2
            | u8::from(self.supervisor_stalled) << 3
    }

    fn from_bits(bits: u8) -> Liveness {
        Liveness {
            estimator: bits & 1 != 0,
            supervisor: bits & 2 != 0,
            estimator_stalled: bits & 4 != 0,
            supervisor_stalled: bits & 8 != 0,
        }
    }
}

/// The heartbeat file at `path` (`None` without a file, or when it cannot be read: then its node alone
/// decides). A file that cannot be read is logged once per `warned` flag.
fn read_beat(path: &Path, warned: &mut bool) -> Option<Beat> {
    match runtime::heartbeat::read_beat_file(path) {
        Ok(beat) => beat,
        Err(e) => {
            if !std::mem::replace(warned, true) {
                runtime::log!("compensator", "warning: {e}; judging that process by its node alone");
            }
            None
        }
    }
}

/// Whether the heartbeat says stalled at `now_mono_ns` (`false` without one, or before its first beat).
fn stalled(beat: Option<&Beat>, now_mono_ns: u64) -> bool {
    beat.is_some_and(|b| b.is_stalled_at(now_mono_ns))
}

/// Lists the nodes under `config`'s prefix once. `None` when listing failed (that says nothing about the
/// processes).
fn list(config: &iceoryx2::config::Config) -> Option<Liveness> {
    let mut seen =
        Liveness { estimator: false, supervisor: false, estimator_stalled: false, supervisor_stalled: false };
    Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
        {
            match details.name().as_str() {
                "estimator" => seen.estimator = true,
                "supervisor" => seen.supervisor = true,
                _ => {}
            }
        }
        CallbackProgression::Continue
    })
    .ok()
    .map(|_| seen)
}

/// What the watcher thread and the data path share.
struct Shared {
    liveness_bits: AtomicU8,
    stop: AtomicBool,
}

/// The liveness of the upstream processes under one prefix, kept current by a watcher thread (stopped and
/// joined on drop).
pub struct Upstream {
    shared: Arc<Shared>,
    watcher: Option<JoinHandle<()>>,
}

impl Upstream {
    /// Starts the watcher thread, which lists the nodes and reads the heartbeats in `run_dir/status/` at once,
    /// then looks every [`CHECK_EVERY`] (listing the nodes again only as the module says).
    pub fn start(prefix: &str, run_dir: &Path) -> Result<Upstream, protocol::BusError> {
        let config = protocol::iceoryx2_config(prefix)?;
        let shared =
            Arc::new(Shared { liveness_bits: AtomicU8::new(Liveness::ALL_UP.to_bits()), stop: AtomicBool::new(false) });
        let started = std::time::Instant::now();
        let watched = Arc::clone(&shared);
        let beats: [PathBuf; 2] = WATCHED.map(|name| runtime::heartbeat::beat_path(run_dir, name));
        let watcher = std::thread::Builder::new()
            .name("upstream-liveness".into())
            .spawn(move || {
                if let Err(e) = runtime::sched::make_current_thread_low_priority() {
                    runtime::log!("compensator", "warning: the upstream-liveness thread stays at normal priority: {e}");
                }
                let mut seen = Liveness {
                    estimator: false,
                    supervisor: false,
                    estimator_stalled: false,
                    supervisor_stalled: false,
                };
                let mut warned = [false; 2];
                let mut listed = Liveness { estimator: false, ..seen };
                let mut listed_pids: [Option<u32>; 2] = [None; 2];
                let mut listed_at: Option<std::time::Instant> = None;
                while !watched.stop.load(Ordering::Acquire) {
                    let [estimator_warned, supervisor_warned] = &mut warned;
                    let beat = [read_beat(&beats[0], estimator_warned), read_beat(&beats[1], supervisor_warned)];
                    let pids = beat.map(|b| b.map(|b| b.pid));
                    let vouched =
                        pids == listed_pids && pids.iter().all(|pid| pid.is_some_and(runtime::resources::running));
                    if (!vouched || listed_at.is_none_or(|at| at.elapsed() >= LIST_EVERY))
                        && let Some(now) = list(&config)
                    {
                        listed = now;
                        listed_pids = [pids[0].filter(|_| now.estimator), pids[1].filter(|_| now.supervisor)];
                        listed_at = Some(std::time::Instant::now());
                    }
                    if listed_at.is_some() {
                        seen.estimator |= listed.estimator;
                        seen.supervisor |= listed.supervisor;
                        let grace = started.elapsed() < STARTUP_GRACE;
                        let now_ns = runtime::status::monotonic_ns();
                        let estimator_stalled = listed.estimator && stalled(beat[0].as_ref(), now_ns);
                        let supervisor_stalled = listed.supervisor && stalled(beat[1].as_ref(), now_ns);
                        let now = Liveness {
                            estimator: (listed.estimator || (grace && !seen.estimator)) && !estimator_stalled,
                            supervisor: (listed.supervisor || (grace && !seen.supervisor)) && !supervisor_stalled,
                            estimator_stalled,
                            supervisor_stalled,
                        };
                        watched.liveness_bits.store(now.to_bits(), Ordering::Release);
                    }
                    std::thread::park_timeout(CHECK_EVERY);
                }
            })
            .expect("spawning the upstream-liveness thread");
        Ok(Upstream { shared, watcher: Some(watcher) })
    }

    /// The latest listed liveness (at most [`CHECK_EVERY`] plus one listing old). Costs one atomic load.
    pub fn liveness(&self) -> Liveness {
        Liveness::from_bits(self.shared.liveness_bits.load(Ordering::Acquire))
    }
}

impl Drop for Upstream {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(watcher) = self.watcher.take() {
            watcher.thread().unpark();
            let _ = watcher.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn liveness_bits_round_trip() {
        for bits in 0..16u8 {
            assert_eq!(Liveness::from_bits(bits).to_bits(), bits);
        }
        assert!(Liveness::ALL_UP.all_up() && !Liveness::ALL_UP.any_stalled());
        let l = Liveness { estimator: false, estimator_stalled: true, ..Liveness::ALL_UP };
        assert_eq!(l.down(), vec!["estimator (stalled: no heartbeat)"]);
        assert!(l.any_stalled() && !l.all_up());
    }

    /// A heartbeat older than the timeout in its own file is a stall; none, or not beaten yet, is not.
    #[test]
    fn stalled_by_the_heartbeat_file() {
        let dir = std::env::temp_dir().join(format!("selforg-upstream-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = runtime::heartbeat::beat_path(&dir, "estimator");
        let mut warned = false;
        let stalled_at = |at_ns: u64, warned: &mut bool| stalled(read_beat(&path, warned).as_ref(), at_ns);
        assert!(!stalled_at(runtime::status::monotonic_ns(), &mut warned), "no file");
        let hb =
            runtime::heartbeat::Heartbeat::start(&path, "estimator", std::time::Duration::from_millis(500)).unwrap();
        let far = runtime::status::monotonic_ns() + 10_000_000_000;
        assert!(!stalled_at(far, &mut warned), "not beaten yet");
        // Beat until the writer has written one (a look delayed by a loaded machine credits nothing: beat again).
        while hb.beats_written() == 0 {
            hb.beat();
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let now = runtime::status::monotonic_ns();
        assert!(!stalled_at(now, &mut warned));
        assert!(stalled_at(now + 600_000_000, &mut warned));
        std::fs::write(&path, b"garbage").unwrap();
        assert!(!stalled_at(far, &mut warned) && warned, "unreadable: judged by the node alone, logged once");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
