//! The sender side of waking receivers: per-sample notifications on `<name>/event` and batched
//! ones on `<name>/batch` ([`Wake`](crate::Wake)).
//!
//! Every [`Sender`](crate::Sender) owns one [`Wakeups`]: after each delivered sample it notifies
//! `<name>/event` (iceoryx2 coalesces: a system call only when that listener has consumed the
//! previous notification) and counts the sample towards the current batch; at
//! [`ServiceSpec::batch_every`](crate::ServiceSpec::batch_every) samples it notifies
//! `<name>/batch`. So that no sample waits for a timer, a batch is also notified
//!
//! - when it would be older than [`BATCH_MAX_AGE`] before the thread gets to send again: the
//!   [`Waiter`](crate::Waiter) notifies due batches before it blocks and wakes up when the next
//!   one becomes due; a pacing sender calls [`flush_batches_due_by`] before it sleeps;
//! - while a send is blocked on a full subscriber (the backpressure handler calls
//!   [`wake_all_on_this_thread`]): the full subscriber may be a batch receiver, or a per-sample
//!   receiver that already holds the blocked sample's predecessors un-notified;
//! - when the sender is dropped (the process stops).
//!
//! The senders of one thread are found through a thread-local registry: iceoryx2's `ipc` ports are
//! not `Send`, and the backpressure handler (which iceoryx2 requires to be `Send`) runs on the
//! thread that called `send`, so it reaches that thread's notifiers there.

use std::cell::{Cell, RefCell};
use std::rc::{Rc, Weak};

use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::ipc;

use crate::clock::monotonic_ns;
use crate::error::BusError;
use crate::services::BATCH_MAX_AGE;

/// The notifiers of one sender and its open batch.
pub(crate) struct Wakeups {
    service: &'static str,
    sample: Notifier<ipc::Service>,
    batch: Option<Batch>,
}

struct Batch {
    notifier: Notifier<ipc::Service>,
    every: usize,
    /// Samples delivered since the last batch notification.
    pending: Cell<usize>,
    /// When the oldest of them was delivered [ns].
    oldest_ns: Cell<u64>,
}

thread_local! {
    static REGISTRY: RefCell<Vec<Weak<Wakeups>>> = const { RefCell::new(Vec::new()) };
}

impl Wakeups {
    /// The wake-ups of one sender, registered with this thread.
    pub(crate) fn new(
        service: &'static str,
        sample: Notifier<ipc::Service>,
        batch: Option<(Notifier<ipc::Service>, usize)>,
    ) -> Rc<Wakeups> {
        let wakeups = Rc::new(Wakeups {
            service,
            sample,
            batch: batch.map(|(notifier, every)| Batch {
                notifier,
                every: every.max(1),
                pending: Cell::new(0),
                oldest_ns: Cell::new(0),
            }),
        });
        REGISTRY.with_borrow_mut(|registry| {
            registry.retain(|w| w.strong_count() > 0);
            registry.push(Rc::downgrade(&wakeups));
        });
        wakeups
    }

    /// After a sample reached at least one subscriber: wake the per-sample listeners, count it
    /// towards the batch and notify the batch listeners when it is full.
    #[inline]
    pub(crate) fn delivered(&self) -> Result<(), BusError> {
        self.sample.notify().map_err(|e| self.error(e))?;
        if let Some(batch) = &self.batch {
            let pending = batch.pending.get() + 1;
            if pending == 1 {
                batch.oldest_ns.set(monotonic_ns());
            }
            batch.pending.set(pending);
            if pending >= batch.every {
                self.flush()?;
            }
        }
        Ok(())
    }

    /// Notifies the batch listeners if any sample is un-notified.
    pub(crate) fn flush(&self) -> Result<(), BusError> {
        if let Some(batch) = &self.batch
            && batch.pending.get() > 0
        {
            batch.pending.set(0);
            batch.notifier.notify().map_err(|e| self.error(e))?;
        }
        Ok(())
    }

    /// Wakes every listener, per-sample and batch (the attach handshake, a new subscriber that
    /// should get the history).
    pub(crate) fn notify_all(&self) -> Result<(), BusError> {
        self.sample.notify().map_err(|e| self.error(e))?;
        if let Some(batch) = &self.batch {
            batch.pending.set(0);
            batch.notifier.notify().map_err(|e| self.error(e))?;
        }
        Ok(())
    }

    /// When the open batch must be notified at the latest [ns], if there is one.
    fn due_ns(&self) -> Option<u64> {
        let batch = self.batch.as_ref()?;
        (batch.pending.get() > 0).then(|| batch.oldest_ns.get() + BATCH_MAX_AGE.as_nanos() as u64)
    }

    fn error(&self, e: impl Into<crate::error::Iceoryx2Error>) -> BusError {
        BusError::Notify { service: self.service.to_string(), source: e.into() }
    }
}

impl Drop for Wakeups {
    fn drop(&mut self) {
        // A stopping sender leaves no sample un-notified.
        let _ = self.flush();
    }
}

fn for_each_on_this_thread(mut f: impl FnMut(&Wakeups) -> Result<(), BusError>) -> Result<(), BusError> {
    // Collect first: a notification never re-enters the registry, but keep the borrow short.
    let live: Vec<Rc<Wakeups>> = REGISTRY.with_borrow(|registry| registry.iter().filter_map(Weak::upgrade).collect());
    live.iter().try_for_each(|w| f(w))
}

/// Notifies every batch of this thread's senders that would be older than
/// [`BATCH_MAX_AGE`](crate::services::BATCH_MAX_AGE) at `until_ns` (`CLOCK_MONOTONIC`). A sender
/// that is about to sleep until `until_ns` (pacing) calls it first.
pub fn flush_batches_due_by(until_ns: u64) -> Result<(), BusError> {
    for_each_on_this_thread(|w| match w.due_ns() {
        Some(due) if due <= until_ns => w.flush(),
        _ => Ok(()),
    })
}

/// The earliest time one of this thread's open batches must be notified [ns].
pub(crate) fn earliest_batch_due_ns() -> Option<u64> {
    REGISTRY.with_borrow(|registry| registry.iter().filter_map(Weak::upgrade).filter_map(|w| w.due_ns()).min())
}

/// Wakes every listener of every sender of this thread whose samples may be waiting: called by
/// the backpressure handler on every retry (coalesced notifications cost no system call while
/// the listener has not consumed the last one). Errors are left to the next regular notify.
pub(crate) fn wake_all_on_this_thread() {
    let _ = for_each_on_this_thread(|w| {
        w.sample.notify().map_err(|e| w.error(e))?;
        w.flush()
    });
}
