//! [`Stamped`]: the send stamp of each payload, so the bus can tell how long a pending sample has
//! been waiting (the [`Waiter`](crate::Waiter)'s `tick_found_data` check).

use crate::payloads::{Estimate, ModeCommand, NavSample, RawSample, TruthSample};

/// A payload that carries the `CLOCK_MONOTONIC` time at which its publisher sent it.
pub trait Stamped {
    /// When the sample was sent [ns, `CLOCK_MONOTONIC`].
    fn sent_ns(&self) -> u64;
}

impl Stamped for RawSample {
    /// `origin_ns`: taken just before publishing.
    fn sent_ns(&self) -> u64 {
        self.origin_ns
    }
}

impl Stamped for TruthSample {
    /// `origin_ns`: taken just before publishing.
    fn sent_ns(&self) -> u64 {
        self.origin_ns
    }
}

impl Stamped for Estimate {
    /// `published_ns`.
    fn sent_ns(&self) -> u64 {
        self.published_ns
    }
}

impl Stamped for ModeCommand {
    /// `decided_ns`: the supervisor publishes right after deciding.
    fn sent_ns(&self) -> u64 {
        self.decided_ns
    }
}

impl Stamped for NavSample {
    /// `published_ns`.
    fn sent_ns(&self) -> u64 {
        self.published_ns
    }
}
