//! Gaps in a stream numbered per sender instance: `(instance, seq)` with `seq` 0, 1, 2, … within one instance
//! (a restarted sender draws a new instance and may start its `seq` anew).

/// The last `(instance, seq)` seen of a stream, and what the next one says about what was missed.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<(u64, u64)>,
}

/// What one item says about the stream before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Seen {
    /// Items of the same instance skipped before this one: `seq − last_seq − 1` when positive, else 0 (a
    /// repeated or older `seq` misses nothing).
    pub missed: u64,
    /// The first item of the stream, or the first of another instance than the last one (nothing is counted
    /// as missed across instances).
    pub new_instance: bool,
}

impl SeqTracker {
    /// A tracker that last saw `last` (a restart's checkpoint), or nothing yet.
    pub fn resume(last: Option<(u64, u64)>) -> SeqTracker {
        SeqTracker { last }
    }

    /// The last `(instance, seq)` seen.
    pub fn last(&self) -> Option<(u64, u64)> {
        self.last
    }

    /// Takes the next item; it becomes the last one seen.
    #[inline]
    pub fn next(&mut self, instance: u64, seq: u64) -> Seen {
        let seen = match self.last {
            Some((last_instance, last_seq)) if last_instance == instance => {
                Seen { missed: seq.saturating_sub(last_seq).saturating_sub(1), new_instance: false }
            }
            _ => Seen { missed: 0, new_instance: true },
        };
        self.last = Some((instance, seq));
        seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_what_one_instance_skipped() {
        let mut t = SeqTracker::default();
        assert_eq!(t.next(1, 5), Seen { missed: 0, new_instance: true });
        assert_eq!(t.next(1, 6), Seen { missed: 0, new_instance: false });
        assert_eq!(t.next(1, 10), Seen { missed: 3, new_instance: false });
        // A duplicate or an older seq misses nothing, and the stream goes on from it.
        assert_eq!(t.next(1, 10).missed, 0);
        assert_eq!(t.next(1, 2).missed, 0);
        assert_eq!(t.next(1, 4).missed, 1);
        // Another instance: nothing missed across it.
        assert_eq!(t.next(2, 100), Seen { missed: 0, new_instance: true });
        assert_eq!(t.last(), Some((2, 100)));
        assert_eq!(SeqTracker::resume(Some((2, 100))).next(2, 102).missed, 1);
    }
}
