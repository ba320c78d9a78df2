//! Counting building blocks without IPC: which sequence numbers were seen ([`SeqSet`]) and the RMS / max of an
//! error series ([`ErrorStat`], [`NavErrorStats`]), both kept streaming: their memory does not grow with the run.

use std::collections::BTreeMap;

pub use records::summary::NavErrorReport;

/// The set of sample sequence numbers seen on one stream, as disjoint ranges `[start, end)` (a stream in order
/// is one range whatever its length; memory grows only with the number of gaps), with the counts the summary
/// needs.
#[derive(Debug, Clone, Default)]
pub struct SeqSet {
    /// start → end (exclusive); disjoint, never adjacent (adjacent ranges are merged).
    ranges: BTreeMap<u64, u64>,
    distinct: u64,
    duplicates: u64,
    max: Option<u64>,
}

impl SeqSet {
    /// An empty set.
    pub fn new() -> SeqSet {
        SeqSet::default()
    }

    /// Adds `seq`; returns `false` (and counts a duplicate) when it was already there. O(log ranges); the usual
    /// case, `seq` = end of the last range, extends that range in place.
    pub fn insert(&mut self, seq: u64) -> bool {
        if self.contains(seq) {
            self.duplicates += 1;
            return false;
        }
        // The range ending right before `seq` (if any) and the one starting right after it (if any).
        let before = self.ranges.range(..=seq).next_back().filter(|(_, end)| **end == seq).map(|(s, _)| *s);
        let after = seq.checked_add(1).and_then(|next| self.ranges.remove(&next));
        match (before, after) {
            (Some(start), Some(end)) => {
                self.ranges.insert(start, end);
            }
            (Some(start), None) => {
                self.ranges.insert(start, seq + 1);
            }
            (None, Some(end)) => {
                self.ranges.insert(seq, end);
            }
            (None, None) => {
                self.ranges.insert(seq, seq + 1);
            }
        }
        self.distinct += 1;
        self.max = Some(self.max.map_or(seq, |m| m.max(seq)));
        true
    }

    /// Whether `seq` was seen.
    pub fn contains(&self, seq: u64) -> bool {
        self.ranges.range(..=seq).next_back().is_some_and(|(_, end)| seq < *end)
    }

    /// Number of distinct sequence numbers seen.
    pub fn distinct(&self) -> u64 {
        self.distinct
    }

    /// Number of samples received again with a `seq` already seen (a restarted publisher re-sending).
    pub fn duplicates(&self) -> u64 {
        self.duplicates
    }

    /// The largest `seq` seen, `None` before the first.
    pub fn max(&self) -> Option<u64> {
        self.max
    }

    /// Number of disjoint ranges held (1 for a stream without gaps): what the set's memory grows with.
    pub fn ranges(&self) -> usize {
        self.ranges.len()
    }

    /// Sequence numbers in `0..=max` never seen: the gaps of the stream.
    pub fn gaps(&self) -> u64 {
        self.max.map_or(0, |m| m + 1 - self.distinct)
    }

    /// Whether every `seq` in `0..n` was seen (true for `n` = 0).
    pub fn covers(&self, n: u64) -> bool {
        n == 0 || self.ranges.first_key_value().is_some_and(|(start, end)| *start == 0 && *end >= n)
    }

    /// Number of seen sequence numbers `< n`.
    pub fn count_below(&self, n: u64) -> u64 {
        self.ranges.range(..n).map(|(start, end)| (*end).min(n) - start).sum()
    }

    /// Number of sequence numbers in `self` that are not in `other`: |self| − |self ∩ other|.
    pub fn count_not_in(&self, other: &SeqSet) -> u64 {
        let mut common = 0;
        for (&start, &end) in &self.ranges {
            // Ranges of `other` overlapping [start, end): the one starting at or before `start`, and those
            // starting inside.
            let first = other.ranges.range(..=start).next_back();
            for (&s, &e) in first.into_iter().chain(other.ranges.range(start + 1..end)) {
                let (lo, hi) = (s.max(start), e.min(end));
                if hi > lo {
                    common += hi - lo;
                }
            }
        }
        self.distinct - common
    }
}

/// RMS and largest magnitude of one error series: RMS = √(Σ eᵢ² / n), max = maxᵢ |eᵢ|. Non-finite values are
/// skipped (and not counted).
#[derive(Debug, Clone, Copy, Default)]
pub struct ErrorStat {
    sum_sq: f64,
    max_abs: f64,
    n: u64,
}

impl ErrorStat {
    /// Adds one error value (in the unit of the series).
    pub fn add(&mut self, e: f64) {
        if e.is_finite() {
            self.sum_sq += e * e;
            self.max_abs = self.max_abs.max(e.abs());
            self.n += 1;
        }
    }

    /// √(Σ e² / n); `NaN` (null in JSON) when empty.
    pub fn rms(&self) -> f64 {
        if self.n == 0 { f64::NAN } else { (self.sum_sq / self.n as f64).sqrt() }
    }

    /// max |e|; `NaN` (null in JSON) when empty.
    pub fn max_abs(&self) -> f64 {
        if self.n == 0 { f64::NAN } else { self.max_abs }
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }
}

/// Position and velocity error of one navigation solution against the truth.
#[derive(Debug, Clone, Copy, Default)]
pub struct NavErrorStats {
    /// Position error \[m\].
    pub position_m: ErrorStat,
    /// Velocity error \[m/s\].
    pub velocity_mps: ErrorStat,
}

impl NavErrorStats {
    /// Adds one sample's errors: position \[m\], velocity \[m/s\].
    pub fn add(&mut self, position_m: f64, velocity_mps: f64) {
        self.position_m.add(position_m);
        self.velocity_mps.add(velocity_mps);
    }

    /// The `nav_error.*` object of `summary.json`.
    pub fn report(&self) -> NavErrorReport {
        NavErrorReport {
            position_rms_m: self.position_m.rms(),
            // One horizontal channel (north): δr_E = 0.
            horizontal_position_rms_m: self.position_m.rms(),
            position_max_m: self.position_m.max_abs(),
            velocity_rms_mps: self.velocity_mps.rms(),
            velocity_max_mps: self.velocity_mps.max_abs(),
            samples: self.position_m.count(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seq_set_counts_gaps_duplicates_and_coverage() {
        let mut s = SeqSet::new();
        assert_eq!(s.gaps(), 0);
        assert!(s.covers(0));
        assert!(!s.covers(1));
        for seq in [0, 1, 2, 5, 6, 64, 65, 200] {
            assert!(s.insert(seq));
        }
        assert!(!s.insert(5));
        assert_eq!(s.duplicates(), 1);
        assert_eq!(s.distinct(), 8);
        assert_eq!(s.max(), Some(200));
        assert_eq!(s.gaps(), 201 - 8);
        assert!(s.covers(3));
        assert!(!s.covers(4));
        assert_eq!(s.count_below(64), 5);
        assert_eq!(s.count_below(66), 7);
        assert!(s.contains(65) && !s.contains(66) && !s.contains(10_000));

        let mut t = SeqSet::new();
        for seq in [0, 2, 64] {
            t.insert(seq);
        }
        assert_eq!(s.count_not_in(&t), 5);
        assert_eq!(t.count_not_in(&s), 0);
    }

    /// The ranges answer as a plain set of every seq would, on a random mix of runs, gaps and duplicates.
    #[test]
    fn seq_set_equals_a_plain_set() {
        let mut state = 0x2545_f491_4f6c_dd1du64; // xorshift, seeded
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut a, mut b) = (SeqSet::new(), SeqSet::new());
        let (mut plain_a, mut plain_b) = (std::collections::BTreeSet::new(), std::collections::BTreeSet::new());
        for _ in 0..5000 {
            let seq = next() % 3000;
            assert_eq!(a.insert(seq), plain_a.insert(seq));
            if next() % 3 != 0 {
                assert_eq!(b.insert(seq), plain_b.insert(seq));
            }
        }
        assert_eq!(a.distinct(), plain_a.len() as u64);
        for n in [0, 1, 17, 1500, 2999, 3000, 5000] {
            assert_eq!(a.count_below(n), plain_a.range(..n).count() as u64, "count_below({n})");
        }
        assert_eq!(a.count_not_in(&b), plain_a.difference(&plain_b).count() as u64);
        assert_eq!(b.count_not_in(&a), plain_b.difference(&plain_a).count() as u64);
        assert!((0..3000).all(|s| a.contains(s) == plain_a.contains(&s)));
        let mut in_order = SeqSet::new();
        for seq in 0..1_000_000 {
            in_order.insert(seq);
        }
        assert_eq!((in_order.ranges(), in_order.covers(1_000_000), in_order.covers(1_000_001)), (1, true, false));
    }

    #[test]
    fn rms_and_max() {
        let mut e = ErrorStat::default();
        assert!(e.rms().is_nan() && e.max_abs().is_nan());
        for v in [3.0, -4.0, f64::NAN, 0.0, 5.0] {
            e.add(v);
        }
        // (9 + 16 + 0 + 25) / 4 = 12.5
        assert_eq!(e.count(), 4);
        assert!((e.rms() - 12.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(e.max_abs(), 5.0);
    }
}
