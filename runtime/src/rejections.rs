//! Input a process did not use, counted by reason, with a log line for the first few of each reason and then
//! one every [`LOG_EVERY`]: a flood of bad samples neither floods the log nor hides how many there were.

use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fmt::Display;

/// The first this many rejections of each reason are logged …
pub const LOG_FIRST: u64 = 5;
/// … then every this many-th.
pub const LOG_EVERY: u64 = 1000;

/// Rejections by reason (`non_finite_time`, `out_of_order_or_duplicate`, …). Serializes as the map
/// `{"reason": count}` in the order of the reasons' names, holding only the reasons met (the `rejected` object
/// of a stats file); deserializes from it (a checkpoint carries it across a restart).
///
/// Counting a reason met before allocates nothing: the key of a new reason is the `&'static str` itself.
#[derive(Debug, Default, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rejections(BTreeMap<Cow<'static, str>, u64>);

impl Rejections {
    /// Counts one rejection for `reason`; the count so far when this one is to be logged (the first
    /// [`LOG_FIRST`] of the reason and then every [`LOG_EVERY`]-th), else `None`.
    pub fn count(&mut self, reason: &'static str) -> Option<u64> {
        let count = match self.0.get_mut(reason) {
            Some(count) => count,
            None => self.0.entry(Cow::Borrowed(reason)).or_default(),
        };
        *count += 1;
        (*count <= LOG_FIRST || count.is_multiple_of(LOG_EVERY)).then_some(*count)
    }

    /// Counts one rejected sample and logs it when it is due (see [`count`](Self::count)):
    /// `rejected sample (REASON, N so far): WHAT`.
    pub fn reject_sample(&mut self, process: &str, reason: &'static str, what: impl Display) {
        if let Some(count) = self.count(reason) {
            crate::log!(process, "rejected sample ({reason}, {count} so far): {what}");
        }
    }

    /// Rejections of `reason` so far.
    pub fn get(&self, reason: &str) -> u64 {
        self.0.get(reason).copied().unwrap_or(0)
    }

    /// Rejections of every reason so far.
    pub fn total(&self) -> u64 {
        self.0.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Logged: 1..=5, then 1000, 2000, …; the counts are exact whatever is logged.
    #[test]
    fn logs_the_first_five_then_every_thousandth() {
        let mut r = Rejections::default();
        let logged: Vec<u64> = (0..3000).filter_map(|_| r.count("non_finite_time")).collect();
        assert_eq!(logged, [1, 2, 3, 4, 5, 1000, 2000, 3000]);
        assert_eq!(r.count("out_of_order_or_duplicate"), Some(1), "each reason has its own throttle");
        assert_eq!((r.get("non_finite_time"), r.get("out_of_order_or_duplicate"), r.get("other")), (3000, 1, 0));
        assert_eq!(r.total(), 3001);
    }

    /// The stats files' `rejected` map, keys in name order, only the reasons met; round-trips.
    #[test]
    fn serializes_as_the_rejected_map() {
        let mut r = Rejections::default();
        assert_eq!(serde_json::to_string(&r).unwrap(), "{}");
        r.count("out_of_order_or_duplicate");
        r.count("non_finite_time");
        r.count("non_finite_time");
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(text, r#"{"non_finite_time":2,"out_of_order_or_duplicate":1}"#);
        let mut back: Rejections = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.count("non_finite_time"), Some(3), "a restored count goes on");
    }
}
