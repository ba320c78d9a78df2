//! Counting building blocks without IPC: which sequence numbers were seen ([`SeqSet`]) and the RMS / max of an
//! error series ([`ErrorStat`], [`NavErrorStats`]).

use serde::Serialize;

/// The set of sample sequence numbers seen on one stream, as a growable bit set (one bit per `seq`, so a day
/// at 1 Hz costs 11 kB), with the counts the summary needs.
#[derive(Debug, Clone, Default)]
pub struct SeqSet {
    bits: Vec<u64>,
    distinct: u64,
    duplicates: u64,
    max: Option<u64>,
}

impl SeqSet {
    /// An empty set.
    pub fn new() -> SeqSet {
        SeqSet::default()
    }

    /// Adds `seq`; returns `false` (and counts a duplicate) when it was already there.
    pub fn insert(&mut self, seq: u64) -> bool {
        let (word, bit) = ((seq / 64) as usize, seq % 64);
        if word >= self.bits.len() {
            self.bits.resize(word + 1, 0);
        }
        let mask = 1u64 << bit;
        if self.bits[word] & mask != 0 {
            self.duplicates += 1;
            return false;
        }
        self.bits[word] |= mask;
        self.distinct += 1;
        self.max = Some(self.max.map_or(seq, |m| m.max(seq)));
        true
    }

    /// Whether `seq` was seen.
    pub fn contains(&self, seq: u64) -> bool {
        self.bits.get((seq / 64) as usize).is_some_and(|w| w & (1u64 << (seq % 64)) != 0)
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

    /// Sequence numbers in `0..=max` never seen: the gaps of the stream.
    pub fn gaps(&self) -> u64 {
        self.max.map_or(0, |m| m + 1 - self.distinct)
    }

    /// Whether every `seq` in `0..n` was seen (true for `n` = 0).
    pub fn covers(&self, n: u64) -> bool {
        n == 0 || (self.max.is_some_and(|m| m + 1 >= n) && self.count_below(n) == n)
    }

    /// Number of seen sequence numbers `< n`.
    pub fn count_below(&self, n: u64) -> u64 {
        let full = (n / 64) as usize;
        let mut count: u64 = self.bits.iter().take(full).map(|w| u64::from(w.count_ones())).sum();
        if let Some(w) = self.bits.get(full) {
            let rest = n % 64;
            if rest > 0 {
                count += u64::from((w & ((1u64 << rest) - 1)).count_ones());
            }
        }
        count
    }

    /// Number of sequence numbers in `self` that are not in `other`.
    pub fn count_not_in(&self, other: &SeqSet) -> u64 {
        self.bits
            .iter()
            .enumerate()
            .map(|(i, w)| u64::from((w & !other.bits.get(i).copied().unwrap_or(0)).count_ones()))
            .sum()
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
            position_max_m: self.position_m.max_abs(),
            velocity_rms_mps: self.velocity_mps.rms(),
            velocity_max_mps: self.velocity_mps.max_abs(),
            samples: self.position_m.count(),
        }
    }
}

/// RMS and max of the position and velocity error over a run, as written to `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NavErrorReport {
    /// √(mean of the squared position error) \[m\].
    pub position_rms_m: f64,
    /// Largest |position error| \[m\].
    pub position_max_m: f64,
    /// √(mean of the squared velocity error) \[m/s\].
    pub velocity_rms_mps: f64,
    /// Largest |velocity error| \[m/s\].
    pub velocity_max_mps: f64,
    /// Samples these are computed over (nav samples with a matching truth sample).
    pub samples: u64,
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
