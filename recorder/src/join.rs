//! The nav/truth join: pairs each [`NavSample`] with the [`TruthSample`] of the same `seq` into a [`NavRow`]
//! (the nav record's row, crate `records`).
//!
//! Both streams arrive in `seq` order, but either may come first for a given `seq` (sensor-sim publishes truth
//! next to raw, the compensator publishes nav after it has seen raw). So the join parks whichever side is early,
//! in a bounded map:
//!
//! - a truth sample waits for its nav; it is dropped (counted in [`Join::unmatched_truth`]) when a nav of a
//!   later `seq` arrives or when more than `capacity` truth samples are waiting;
//! - a nav sample waits for its truth only while no truth of the same or a later `seq` has been seen; otherwise,
//!   when more than `capacity` navs are waiting, or at [`Join::finish`], it is emitted without truth (counted in
//!   [`Join::nav_without_truth`]).

use std::collections::BTreeMap;

use protocol::payloads::{NavSample, TruthSample};
use records::NavRow;

/// Default number of samples either side may wait for the other (a few seconds at any sensible rate; far more
/// than the 1024-sample buffers of the streams).
pub const DEFAULT_JOIN_CAPACITY: usize = 8192;

/// The bounded nav/truth join (see the module docs).
#[derive(Debug, Clone)]
pub struct Join {
    pending_truth: BTreeMap<u64, TruthSample>,
    pending_nav: BTreeMap<u64, (NavSample, f64)>,
    max_truth_seq: Option<u64>,
    capacity: usize,
    unmatched_truth: u64,
    nav_without_truth: u64,
}

impl Default for Join {
    fn default() -> Self {
        Join::new(DEFAULT_JOIN_CAPACITY)
    }
}

impl Join {
    /// A join where at most `capacity` (≥ 1) samples of each side wait for the other.
    pub fn new(capacity: usize) -> Join {
        Join {
            pending_truth: BTreeMap::new(),
            pending_nav: BTreeMap::new(),
            max_truth_seq: None,
            capacity: capacity.max(1),
            unmatched_truth: 0,
            nav_without_truth: 0,
        }
    }

    /// Takes a truth sample; calls `out` for every row it completes or gives up on.
    pub fn truth(&mut self, truth: TruthSample, out: &mut impl FnMut(NavRow)) {
        self.max_truth_seq = Some(self.max_truth_seq.map_or(truth.seq, |m| m.max(truth.seq)));
        // Navs older than this truth will never see theirs (truth arrives in seq order).
        while let Some(entry) = self.pending_nav.first_entry() {
            if *entry.key() >= truth.seq {
                break;
            }
            let (nav, latency_us) = entry.remove();
            self.emit_without_truth(nav, latency_us, out);
        }
        if let Some((nav, latency_us)) = self.pending_nav.remove(&truth.seq) {
            out(NavRow { nav, truth: Some(truth), latency_us });
            return;
        }
        self.pending_truth.insert(truth.seq, truth);
        if self.pending_truth.len() > self.capacity {
            self.pending_truth.pop_first();
            self.unmatched_truth += 1;
        }
    }

    /// Takes a nav sample with its raw → nav latency \[µs\]; calls `out` for every row it completes.
    pub fn nav(&mut self, nav: NavSample, latency_us: f64, out: &mut impl FnMut(NavRow)) {
        // Truth samples older than this nav will never see theirs (nav arrives in seq order).
        while let Some(entry) = self.pending_truth.first_entry() {
            if *entry.key() >= nav.seq {
                break;
            }
            entry.remove();
            self.unmatched_truth += 1;
        }
        if let Some(truth) = self.pending_truth.remove(&nav.seq) {
            out(NavRow { nav, truth: Some(truth), latency_us });
        } else if self.max_truth_seq.is_some_and(|m| m >= nav.seq) {
            self.emit_without_truth(nav, latency_us, out);
        } else {
            self.pending_nav.insert(nav.seq, (nav, latency_us));
            if self.pending_nav.len() > self.capacity
                && let Some((_, (nav, latency_us))) = self.pending_nav.pop_first()
            {
                self.emit_without_truth(nav, latency_us, out);
            }
        }
    }

    /// Ends the join: every nav still waiting is emitted without truth; waiting truth samples are dropped.
    pub fn finish(&mut self, out: &mut impl FnMut(NavRow)) {
        for (_, (nav, latency_us)) in std::mem::take(&mut self.pending_nav) {
            self.emit_without_truth(nav, latency_us, out);
        }
        self.unmatched_truth += self.pending_truth.len() as u64;
        self.pending_truth.clear();
    }

    /// Nav samples emitted without a truth sample so far.
    pub fn nav_without_truth(&self) -> u64 {
        self.nav_without_truth
    }

    /// Truth samples dropped without a nav sample so far (their raw sample got no nav, or a duplicate).
    pub fn unmatched_truth(&self) -> u64 {
        self.unmatched_truth
    }

    /// Samples currently waiting: (truth, nav).
    pub fn waiting(&self) -> (usize, usize) {
        (self.pending_truth.len(), self.pending_nav.len())
    }

    fn emit_without_truth(&mut self, nav: NavSample, latency_us: f64, out: &mut impl FnMut(NavRow)) {
        self.nav_without_truth += 1;
        out(NavRow { nav, truth: None, latency_us });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(seq: u64) -> TruthSample {
        TruthSample {
            seq,
            t_s: seq as f64,
            error_velocity_mps: 0.5,
            error_position_m: 100.0 + seq as f64,
            vehicle_velocity_mps: 10.0,
            vehicle_position_m: 10.0 * seq as f64,
            ..TruthSample::zeroed()
        }
    }

    fn nav(seq: u64) -> NavSample {
        NavSample {
            seq,
            t_s: seq as f64,
            velocity_mps: 10.1,
            position_m: 10.0 * seq as f64 + 2.0,
            ..NavSample::zeroed()
        }
    }

    fn run(events: &[(char, u64)], capacity: usize) -> (Vec<(u64, bool)>, Join) {
        let mut join = Join::new(capacity);
        let mut rows = Vec::new();
        let mut out = |r: NavRow| rows.push((r.nav.seq, r.truth.is_some()));
        for &(side, seq) in events {
            match side {
                't' => join.truth(truth(seq), &mut out),
                _ => join.nav(nav(seq), 1.0, &mut out),
            }
        }
        join.finish(&mut out);
        (rows, join)
    }

    #[test]
    fn joins_whichever_side_comes_first() {
        let (rows, join) = run(&[('t', 0), ('n', 0), ('n', 1), ('t', 1), ('t', 2), ('t', 3), ('n', 2), ('n', 3)], 16);
        assert_eq!(rows, [(0, true), (1, true), (2, true), (3, true)]);
        assert_eq!(join.nav_without_truth(), 0);
        assert_eq!(join.unmatched_truth(), 0);
    }

    #[test]
    fn nav_whose_truth_was_lost_is_emitted_without_truth() {
        // Truth 1 is lost: nav 1 waits, and truth 2 tells it that truth 1 will never come.
        let (rows, join) = run(&[('t', 0), ('n', 0), ('n', 1), ('t', 2), ('n', 2), ('n', 3)], 16);
        assert_eq!(rows, [(0, true), (1, false), (2, true), (3, false)]);
        assert_eq!(join.nav_without_truth(), 2, "nav 1 and nav 3 (still waiting at the end)");
    }

    #[test]
    fn truth_without_nav_is_dropped_and_counted() {
        let (rows, join) = run(&[('t', 0), ('t', 1), ('t', 2), ('n', 0), ('n', 2), ('t', 3)], 16);
        assert_eq!(rows, [(0, true), (2, true)]);
        assert_eq!(join.unmatched_truth(), 2, "truth 1 (nav 2 passed it) and truth 3 (end)");
    }

    #[test]
    fn bounded_on_both_sides() {
        let events: Vec<_> = (0..10).map(|s| ('n', s)).collect();
        let (rows, join) = run(&events, 3);
        assert_eq!(rows.len(), 10);
        assert!(rows.iter().all(|r| !r.1));
        assert_eq!(join.nav_without_truth(), 10);

        let events: Vec<_> = (0..10).map(|s| ('t', s)).collect();
        let (rows, join) = run(&events, 3);
        assert!(rows.is_empty());
        assert_eq!(join.unmatched_truth(), 10);
    }
}
