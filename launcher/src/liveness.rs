//! Stall detection: the launcher's view of one process instance's heartbeat (`DIR/status/NAME.beat`,
//! `runtime::heartbeat`), as a small state machine the run loop feeds with readings at the times it asks for.
//!
//! ```text
//! Starting ──first beat──▶ Beating ──no beat for timeout──▶ Stalled ──beats again──▶ Beating
//!    │  └─ a file of its own, no beat, for `startup` ──▶ Stalled (beats = 0)
//!    └─ no file of its own for `startup` ──▶ Unwatched (a process that writes no heartbeat)
//! Starting, Beating ──the file says "finishing"──▶ Finishing ──still running `startup` later──▶ Stalled
//! ```
//!
//! Finishing: the process's main loop is over and it does its bounded end work (the recorder's summary and
//! pictures; `runtime::heartbeat::finishing`); it has the start-up grace to exit.
//!
//! When to read the file again ([`BeatWatch::next_ns`]): while Beating, exactly at last beat + timeout, so a
//! stall is reported when its timeout has run out since the last beat the file shows (a lower bound of the
//! loop's, at most 100 ms + two of its writer's looks before a SIGSTOP: `runtime::heartbeat`), i.e. between
//! timeout − 0.2 s − 2 looks and the timeout after the stop, plus the launcher's wake-up (~1 ms); while
//! Starting or Stalled, every timeout / 4, to see the first beat or the beat after the stall. No reading is
//! ever due while nothing can change, and the run loop blocks on its channel with these times among its
//! timers: no polling thread.
//!
//! A file written by another instance (an earlier one of the same process) counts as none.

use std::time::Duration;

use runtime::heartbeat::Beat;

use crate::policy::HeartbeatPolicy;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Starting,
    Beating { beats: u64, last_ns: u64 },
    Stalled { beats: u64, last_ns: u64, reported_ns: u64 },
    Finishing { beats: u64, since_ns: u64 },
    Unwatched,
}

/// What a reading changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// The instance's first beat since its start, at `at_ns`.
    FirstBeat { at_ns: u64 },
    /// No beat for the timeout (or, with `beats` = 0, none at all within the start-up grace).
    Stalled {
        /// Beats before the stall (0: none since the start).
        beats: u64,
        /// The last beat (the start for `beats` = 0) [mono ns].
        last_beat_ns: u64,
        /// The last beat → now [ns].
        no_beat_for_ns: u64,
    },
    /// A beat after a stall: at `beat_ns`, the stall was reported at `reported_ns`, the last beat before it was
    /// at `last_beat_ns`.
    BeatingAgain { beat_ns: u64, reported_ns: u64, last_beat_ns: u64 },
    /// No heartbeat file of this instance within the start-up grace: it is not watched.
    Unwatched,
}

/// One instance's heartbeat as the launcher follows it.
#[derive(Debug, Clone)]
pub struct BeatWatch {
    pid: u32,
    started_ns: u64,
    timeout_ns: u64,
    startup_ns: u64,
    period_ns: u64,
    state: State,
    next_ns: Option<u64>,
}

fn ns(d: Duration) -> u64 {
    d.as_nanos().min(u128::from(u64::MAX)) as u64
}

impl BeatWatch {
    /// The instance `pid`, started at `started_ns` (CLOCK_MONOTONIC).
    pub fn new(pid: u32, started_ns: u64, policy: &HeartbeatPolicy) -> BeatWatch {
        let timeout_ns = ns(policy.timeout);
        let period_ns = (timeout_ns / 4).max(1);
        BeatWatch {
            pid,
            started_ns,
            timeout_ns,
            startup_ns: ns(policy.startup),
            period_ns,
            state: State::Starting,
            next_ns: Some(started_ns + period_ns.min(ns(policy.startup))),
        }
    }

    pub fn pid(&self) -> u32 {
        self.pid
    }

    /// When the file should be read again [mono ns]; `None`: never (unwatched).
    pub fn next_ns(&self) -> Option<u64> {
        self.next_ns
    }

    pub fn is_stalled(&self) -> bool {
        matches!(self.state, State::Stalled { .. })
    }

    /// Takes a reading of the file (`beat`: its content now, `None` when absent or unreadable) at `now_ns`.
    pub fn observe(&mut self, beat: Option<Beat>, now_ns: u64) -> Option<Change> {
        // Only this instance's beats count; beats = 0 is "started, not beaten yet".
        let own = beat.filter(|b| b.pid == self.pid);
        let beaten = own.filter(|b| b.beats > 0);
        if let Some(b) = own.filter(|b| b.finishing)
            && matches!(self.state, State::Starting | State::Beating { .. })
        {
            self.state = State::Finishing { beats: b.beats, since_ns: b.last_beat_mono_ns };
            self.next_ns = Some((b.last_beat_mono_ns + self.startup_ns).max(now_ns + 1));
            return None;
        }
        let (state, change) = match self.state {
            State::Unwatched => (State::Unwatched, None),
            State::Starting => match beaten {
                Some(b) => (
                    State::Beating { beats: b.beats, last_ns: b.last_beat_mono_ns },
                    Some(Change::FirstBeat { at_ns: b.last_beat_mono_ns }),
                ),
                None if now_ns >= self.started_ns + self.startup_ns => {
                    if own.is_some() {
                        let stalled = Change::Stalled {
                            beats: 0,
                            last_beat_ns: self.started_ns,
                            no_beat_for_ns: now_ns - self.started_ns,
                        };
                        (State::Stalled { beats: 0, last_ns: self.started_ns, reported_ns: now_ns }, Some(stalled))
                    } else {
                        (State::Unwatched, Some(Change::Unwatched))
                    }
                }
                None => (State::Starting, None),
            },
            State::Beating { beats, last_ns } => match beaten {
                Some(b) if b.beats > beats => (State::Beating { beats: b.beats, last_ns: b.last_beat_mono_ns }, None),
                _ if now_ns >= last_ns + self.timeout_ns => (
                    State::Stalled { beats, last_ns, reported_ns: now_ns },
                    Some(Change::Stalled { beats, last_beat_ns: last_ns, no_beat_for_ns: now_ns - last_ns }),
                ),
                _ => (State::Beating { beats, last_ns }, None),
            },
            State::Stalled { beats, last_ns, reported_ns } => match beaten {
                Some(b) if b.beats > beats => (
                    State::Beating { beats: b.beats, last_ns: b.last_beat_mono_ns },
                    Some(Change::BeatingAgain { beat_ns: b.last_beat_mono_ns, reported_ns, last_beat_ns: last_ns }),
                ),
                _ => (State::Stalled { beats, last_ns, reported_ns }, None),
            },
            State::Finishing { beats, since_ns } if now_ns >= since_ns + self.startup_ns => (
                State::Stalled { beats, last_ns: since_ns, reported_ns: now_ns },
                Some(Change::Stalled { beats, last_beat_ns: since_ns, no_beat_for_ns: now_ns - since_ns }),
            ),
            State::Finishing { .. } => (self.state, None),
        };
        self.state = state;
        self.next_ns = match state {
            State::Unwatched => None,
            State::Starting => Some((now_ns + self.period_ns).min(self.started_ns + self.startup_ns).max(now_ns + 1)),
            State::Beating { last_ns, .. } => Some((last_ns + self.timeout_ns).max(now_ns + 1)),
            State::Stalled { .. } => Some(now_ns + self.period_ns),
            State::Finishing { since_ns, .. } => Some((since_ns + self.startup_ns).max(now_ns + 1)),
        };
        change
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn policy() -> HeartbeatPolicy {
        HeartbeatPolicy {
            timeout: Duration::from_millis(1000),
            startup: Duration::from_millis(3000),
            ..HeartbeatPolicy::default()
        }
    }

    fn beat(pid: u32, beats: u64, last_ms: u64) -> Option<Beat> {
        Some(Beat {
            pid,
            beats,
            last_beat_mono_ns: last_ms * MS,
            timeout_ns: 1000 * MS,
            period_ns: 250 * MS,
            started_mono_ns: 0,
            finishing: false,
        })
    }

    /// A stall is reported exactly when the timeout has run out since the last beat, then its recovery.
    #[test]
    fn beating_stalled_beating_again() {
        let mut w = BeatWatch::new(7, 0, &policy());
        assert_eq!(w.next_ns(), Some(250 * MS), "starting: read every period");
        assert_eq!(w.observe(beat(7, 0, 0), 250 * MS), None);
        assert_eq!(w.observe(beat(7, 1, 300), 500 * MS), Some(Change::FirstBeat { at_ns: 300 * MS }));
        assert_eq!(w.next_ns(), Some(1300 * MS), "beating: due at last beat + timeout");
        assert_eq!(w.observe(beat(7, 3, 800), 1300 * MS), None);
        assert_eq!(w.next_ns(), Some(1800 * MS));
        // SIGSTOP at 900 ms: no further beat.
        assert_eq!(
            w.observe(beat(7, 3, 800), 1800 * MS),
            Some(Change::Stalled { beats: 3, last_beat_ns: 800 * MS, no_beat_for_ns: 1000 * MS })
        );
        assert!(w.is_stalled());
        assert_eq!(w.next_ns(), Some(2050 * MS), "stalled: read every period for the next beat");
        assert_eq!(w.observe(beat(7, 3, 800), 2050 * MS), None);
        assert_eq!(
            w.observe(beat(7, 4, 2100), 2300 * MS),
            Some(Change::BeatingAgain { beat_ns: 2100 * MS, reported_ns: 1800 * MS, last_beat_ns: 800 * MS })
        );
        assert!(!w.is_stalled());
        assert_eq!(w.next_ns(), Some(3100 * MS));
    }

    /// A reading that comes early (a timer woken a moment before) changes nothing.
    #[test]
    fn no_stall_before_the_timeout() {
        let mut w = BeatWatch::new(7, 0, &policy());
        w.observe(beat(7, 1, 100), 250 * MS);
        assert_eq!(w.observe(beat(7, 1, 100), 1099 * MS), None);
        assert!(!w.is_stalled());
        assert_eq!(w.next_ns(), Some(1100 * MS));
    }

    /// The end: a process that says it is finishing is not stalled for missing beats, but for still running
    /// the start-up grace later.
    #[test]
    fn finishing_gets_the_grace_to_exit() {
        let mut w = BeatWatch::new(7, 0, &policy());
        w.observe(beat(7, 1, 100), 250 * MS);
        let finishing = beat(7, 2, 900).map(|b| Beat { finishing: true, ..b });
        assert_eq!(w.observe(finishing, 1100 * MS), None);
        assert_eq!(w.next_ns(), Some(3900 * MS), "since + startup");
        assert!(!w.is_stalled());
        assert_eq!(
            w.observe(finishing, 3900 * MS),
            Some(Change::Stalled { beats: 2, last_beat_ns: 900 * MS, no_beat_for_ns: 3000 * MS })
        );
    }

    /// Start-up: a file of its own that never beats is a stall after the grace; no file at all, unwatched; an
    /// earlier instance's file counts as none.
    #[test]
    fn start_up_grace() {
        let mut w = BeatWatch::new(7, 0, &policy());
        for t in [250, 500, 2750] {
            assert_eq!(w.observe(beat(7, 0, 0), t * MS), None);
        }
        assert_eq!(w.next_ns(), Some(3000 * MS), "the last reading at the end of the grace");
        assert_eq!(
            w.observe(beat(7, 0, 0), 3000 * MS),
            Some(Change::Stalled { beats: 0, last_beat_ns: 0, no_beat_for_ns: 3000 * MS })
        );

        let mut w = BeatWatch::new(8, 0, &policy());
        assert_eq!(w.observe(beat(7, 99, 2900), 2900 * MS), None, "another instance's beats");
        assert_eq!(w.observe(beat(7, 99, 2900), 3000 * MS), Some(Change::Unwatched));
        assert_eq!(w.next_ns(), None);
        assert_eq!(w.observe(beat(8, 5, 3100), 3200 * MS), None, "unwatched for good");
    }
}
