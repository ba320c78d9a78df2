//! The run loop's timers: every moment something may be due (a respawn's delay, a wall-clock fault, the end of
//! a stall, a recovery's deadline, a heartbeat to read, the progress line, the shutdown's escalation) in one
//! min-heap; the loop blocks on its event channel until the earliest of them.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

/// How long the loop waits when no timer is set (it still wakes for every event).
pub const IDLE: Duration = Duration::from_secs(3600);

/// The moments the run loop must wake at, earliest first.
#[derive(Debug, Default)]
pub struct Timers {
    heap: BinaryHeap<Reverse<Instant>>,
}

impl Timers {
    pub fn new() -> Timers {
        Timers::default()
    }

    /// Wake at `at` (at once if it has passed).
    pub fn at(&mut self, at: Instant) {
        self.heap.push(Reverse(at));
    }

    /// Every moment of `moments`.
    pub fn extend(&mut self, moments: impl IntoIterator<Item = Instant>) {
        self.heap.extend(moments.into_iter().map(Reverse));
    }

    /// The earliest moment, if any.
    pub fn next(&self) -> Option<Instant> {
        self.heap.peek().map(|Reverse(at)| *at)
    }

    /// How long to wait from `now` for the earliest moment ([`IDLE`] without one).
    pub fn timeout(&self, now: Instant) -> Duration {
        self.next().map_or(IDLE, |at| at.saturating_duration_since(now))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_earliest_moment_sets_the_timeout() {
        let now = Instant::now();
        let mut timers = Timers::new();
        assert_eq!(timers.timeout(now), IDLE);
        timers.extend([now + Duration::from_secs(5), now + Duration::from_secs(2)]);
        timers.at(now + Duration::from_secs(3));
        assert_eq!(timers.timeout(now), Duration::from_secs(2));
        timers.at(now - Duration::from_secs(1));
        assert_eq!(timers.timeout(now), Duration::ZERO, "a moment passed is due at once");
    }
}
