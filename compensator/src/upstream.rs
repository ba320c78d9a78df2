//! Whether the processes upstream of the compensator are running: the estimator (the source of every
//! compensation) and the supervisor (which keeps the estimator's mode right).
//!
//! While either is down the compensator keeps applying the last compensation it has, but flags every nav
//! sample degraded. "Down" is iceoryx2's view of the process's node: a node whose process died (SIGKILL) is
//! `Dead` until someone removes its resources, one that exited is gone; both count as down as soon as it
//! happened. A stopped (SIGSTOP) process still has a live node: a stall shows up instead as a compensation
//! that gets too old ([`ActiveCompensation::is_stale_at`](crate::compensate::ActiveCompensation::is_stale_at)).
//!
//! Listing the nodes costs a few file operations per node (0.6–0.9 ms on the 2-vCPU VM), far more than
//! compensating a sample (≈ 1 µs). So it is not done on the data path: a watcher thread lists them every
//! [`CHECK_EVERY`] (sleeping in between) and publishes the answer in an atomic the data path reads for free.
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
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The longest a dead upstream process goes unnoticed.
pub const CHECK_EVERY: Duration = Duration::from_millis(50);

/// How long a watched process that has not been seen yet counts as up after the compensator started.
pub const STARTUP_GRACE: Duration = Duration::from_secs(2);

/// The node names watched (the process names on the bus).
pub const WATCHED: [&str; 2] = ["estimator", "supervisor"];

/// Which of [`WATCHED`] have a live node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Liveness {
    pub estimator: bool,
    pub supervisor: bool,
}

impl Liveness {
    pub fn all_up(&self) -> bool {
        self.estimator && self.supervisor
    }

    /// The names of those down, for log lines.
    pub fn down(&self) -> Vec<&'static str> {
        [(self.estimator, WATCHED[0]), (self.supervisor, WATCHED[1])].into_iter().filter(|(up, _)| !up).map(|(_, n)| n).collect()
    }

    fn to_bits(self) -> u8 {
        u8::from(self.estimator) | u8::from(self.supervisor) << 1
    }

    fn from_bits(bits: u8) -> Liveness {
        Liveness { estimator: bits & 1 != 0, supervisor: bits & 2 != 0 }
    }
}

/// Lists the nodes under `config`'s prefix once. `None` when listing failed (that says nothing about the
/// processes).
fn list(config: &iceoryx2::config::Config) -> Option<Liveness> {
    let mut seen = Liveness { estimator: false, supervisor: false };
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
    /// Starts the watcher thread, which lists the nodes at once and then every [`CHECK_EVERY`].
    pub fn start(prefix: &str) -> Result<Upstream, protocol::BusError> {
        let config = protocol::iceoryx2_config(prefix)?;
        let all_up = Liveness { estimator: true, supervisor: true };
        let shared = Arc::new(Shared { liveness_bits: AtomicU8::new(all_up.to_bits()), stop: AtomicBool::new(false) });
        let started = std::time::Instant::now();
        let watched = Arc::clone(&shared);
        let watcher = std::thread::Builder::new()
            .name("upstream-liveness".into())
            .spawn(move || {
                if let Err(e) = runtime::sched::make_current_thread_low_priority() {
                    runtime::log!("compensator", "warning: the upstream-liveness thread stays at normal priority: {e}");
                }
                let mut seen = Liveness { estimator: false, supervisor: false };
                while !watched.stop.load(Ordering::Acquire) {
                    if let Some(listed) = list(&config) {
                        seen.estimator |= listed.estimator;
                        seen.supervisor |= listed.supervisor;
                        let grace = started.elapsed() < STARTUP_GRACE;
                        let now = Liveness {
                            estimator: listed.estimator || (grace && !seen.estimator),
                            supervisor: listed.supervisor || (grace && !seen.supervisor),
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
        for estimator in [false, true] {
            for supervisor in [false, true] {
                let l = Liveness { estimator, supervisor };
                assert_eq!(Liveness::from_bits(l.to_bits()), l);
            }
        }
    }
}
