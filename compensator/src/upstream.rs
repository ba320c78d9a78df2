//! Whether the processes upstream of the compensator are running: the estimator (the source of every
//! compensation) and the supervisor (which keeps the estimator's mode right).
//!
//! While either is down the compensator keeps applying the last compensation it has, but flags every nav
//! sample degraded. "Down" is iceoryx2's view of the process's node: a node whose process died (SIGKILL) is
//! `Dead` until someone removes its resources, one that exited is gone; both count as down as soon as it
//! happened. A stopped (SIGSTOP) process still has a live node: a stall shows up instead as a compensation
//! that gets too old ([`ActiveCompensation::is_stale_at`](crate::compensate::ActiveCompensation::is_stale_at)).
//!
//! Listing the nodes costs a few file operations per node, so it is done at most every [`CHECK_EVERY`].

use iceoryx2::node::NodeView;
use iceoryx2::prelude::{CallbackProgression, Node, NodeState, ipc};
use std::time::{Duration, Instant};

/// The longest a dead upstream process goes unnoticed.
pub const CHECK_EVERY: Duration = Duration::from_millis(50);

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
}

/// Rate-limited liveness of the upstream processes under one prefix.
pub struct Upstream {
    config: iceoryx2::config::Config,
    checked: Option<Instant>,
    last: Liveness,
}

impl Upstream {
    pub fn new(prefix: &str) -> Result<Upstream, protocol::BusError> {
        Ok(Upstream { config: protocol::iceoryx2_config(prefix)?, checked: None, last: Liveness { estimator: true, supervisor: true } })
    }

    /// The liveness, listed again if the last look is older than [`CHECK_EVERY`]. A failure to list keeps the
    /// previous answer (it says nothing about the processes).
    pub fn liveness(&mut self) -> Liveness {
        if self.checked.is_some_and(|t| t.elapsed() < CHECK_EVERY) {
            return self.last;
        }
        self.checked = Some(Instant::now());
        let mut seen = Liveness { estimator: false, supervisor: false };
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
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
        });
        if listed.is_ok() {
            self.last = seen;
        }
        self.last
    }
}
