//! [`Waiter`]: block until one of several receivers has data, an interval ticks, or a stop is
//! requested — without spinning (or, with `busy_poll`, spinning on purpose).
//!
//! ```no_run
//! # use protocol::*;
//! # fn main() -> Result<(), BusError> {
//! let bus = Bus::open(BusConfig::from_env("selforg"), "estimator")?;
//! let raw = bus.subscriber(services::RAW)?;
//! let mode = bus.subscriber(services::MODE)?;
//! let estimate_tx = bus.publisher(services::ESTIMATE, Backpressure::Discard)?;
//! let mut waiter = bus.waiter(&[&raw, &mode])?;
//! loop {
//!     match waiter.wait()? {
//!         WaitOutcome::Stop => break,
//!         WaitOutcome::Ready | WaitOutcome::Tick | WaitOutcome::Timeout => {}
//!     }
//!     // The drain-after-wake rule: empty every receiver, not just one sample.
//!     mode.drain(|cmd| { /* apply at the next cycle boundary */ })?;
//!     raw.drain(|sample| { /* accumulate */ })?;
//!     estimate_tx.update_connections()?; // deliver history to late subscribers
//! }
//! # Ok(())
//! # }
//! ```

use std::time::{Duration, Instant};

use iceoryx2::prelude::{CallbackProgression, WaitSet, WaitSetGuard, ipc};
use iceoryx2::waitset::WaitSetRunResult;

use crate::bus::Bus;
use crate::clock::monotonic_ns;
use crate::error::BusError;
use crate::port::Wakeable;
use crate::stop;
use crate::wakeups;

/// Longest single block inside [`Waiter::wait`]: a signal that lands just before the WaitSet
/// blocks is still noticed within this time.
const STOP_POLL: Duration = Duration::from_millis(100);

/// Spins between two checks of the clock and the stop flag in busy-poll mode.
const BUSY_CHECK_EVERY: u32 = 1024;

/// A sample that an interval tick finds pending after it has waited this long since it was sent
/// counts as a lost wake-up ([`Bus::tick_found_data`]). Far above any delay between a send and
/// its notification in a fault-free run (at most [`BATCH_MAX_AGE`](crate::services::BATCH_MAX_AGE)
/// plus scheduling; a virtual machine's own stalls reach tens of milliseconds), and the longest latency
/// the pipeline accepts on any hop.
pub const TICK_FOUND_DATA_AGE: Duration = Duration::from_millis(250);

/// Log the first few ticks that found data, then every this many.
const LOG_TICK_FOUND_DATA_EVERY: u64 = 100;

/// Most `try_wait` calls on one listener in one reset (step 2): each further call is needed only
/// when a notifier raced the previous one.
const MAX_RESETS: u32 = 16;

/// Why [`Waiter::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// At least one receiver may have data: drain all of them until empty. Also returned by the
    /// first call, so samples that arrived before the waiter existed are not missed.
    Ready,
    /// The interval set with [`Waiter::with_interval`] elapsed. Receivers may have data as well:
    /// drain them as after [`WaitOutcome::Ready`]. Under full load a tick is never skipped.
    Tick,
    /// The timeout given to [`Waiter::wait_timeout`] elapsed without data.
    Timeout,
    /// The bus's [`Stop`](crate::Stop) was requested (its own handle, SIGINT/SIGTERM or
    /// [`request_stop`](crate::request_stop)): end the loop and drop the ports.
    Stop,
}

/// Waits on the receivers given to [`Bus::waiter`]. Blocking (default) uses an iceoryx2
/// `WaitSet` on their listeners and uses no CPU while idle; with
/// [`BusConfig::busy_poll`](crate::BusConfig::busy_poll) it spins on the receivers instead, for
/// the lowest latency on a machine with a core to spare.
///
/// # Before it blocks (the lost wake-up of iceoryx2 0.10, and batches)
///
/// iceoryx2's `ipc` event (`iceoryx2-cal-0.10.0/src/event/common.rs`, a Unix datagram socket
/// behind a shared IDLE / PENDING / NOTIFIED state) loses a wake-up when a notify races the
/// listener's `try_wait`: the listener swaps NOTIFIED → IDLE; the notifier then sees IDLE, goes
/// PENDING, sends a datagram and sets NOTIFIED; the listener's `empty_buffer()` then reads that
/// datagram. The state is left NOTIFIED with an empty socket: every later notify returns early
/// (no datagram) and the listener's file descriptor never becomes readable again, so a WaitSet
/// on it sleeps until its next timeout. Every `try_wait` can race like this
/// (`protocol/tests/bus/iceoryx2_race.rs` shows it without this crate). Checking the receivers
/// for samples after the `try_wait` is not enough: the racing notification may be for a sample
/// the process has already taken (or a wake-up without a sample: a backpressure retry, a batch
/// flush), so nothing is pending and the listener stays dead. But the racing notifier set its
/// event bit before it swapped IDLE → PENDING, so the `try_wait` that lost the race also
/// drained that bit and reports at least one notification. So, before every block, this waiter
///
/// 1. notifies this thread's batches that are due ([`BATCH_MAX_AGE`](crate::services::BATCH_MAX_AGE));
/// 2. calls `try_wait` on every listener that fired (on all before the first block and after a
///    wake-up on which none fired) **until it reports no notification**: a call that lost the
///    race reported one, and the next call swaps the stale NOTIFIED back to IDLE;
/// 3. checks every receiver for pending samples and returns [`WaitOutcome::Ready`] instead of
///    blocking if one has any (a notification consumed in step 2 may belong to a sample that
///    arrived after the caller's last drain).
///
/// It blocks only when every receiver is empty, at most until the interval's next tick, the
/// caller's deadline, the next due batch or [`STOP_POLL`]. A tick on which no listener fired
/// but a receiver holds a sample older than [`TICK_FOUND_DATA_AGE`] is counted
/// ([`Bus::tick_found_data`]); the listeners are reset after such a wake-up, so even a race
/// step 2 cannot see (a notifier preempted between setting its bit and swapping the state,
/// across a whole `try_wait`) costs one tick, not the rest of the run.
pub struct Waiter<'a> {
    bus: &'a Bus,
    receivers: Vec<&'a dyn Wakeable>,
    mode: Mode<'a>,
    interval: Option<Duration>,
    next_tick: Option<Instant>,
    first: bool,
    /// Per receiver: `try_wait` is due before the next block (it fired, or the waiter is new).
    needs_reset: Vec<bool>,
}

enum Mode<'a> {
    Blocking { waitset: &'a WaitSet<ipc::Service>, guards: Vec<WaitSetGuard<'a, 'a, ipc::Service>> },
    BusyPoll,
}

impl<'a> Waiter<'a> {
    pub(crate) fn new(
        bus: &'a Bus,
        waitset: &'a WaitSet<ipc::Service>,
        receivers: &[&'a dyn Wakeable],
    ) -> Result<Self, BusError> {
        let mode = if bus.busy_poll() {
            Mode::BusyPoll
        } else {
            let mut guards = Vec::with_capacity(receivers.len());
            for receiver in receivers {
                let guard = waitset
                    .attach_notification(receiver.wake_listener())
                    .map_err(|e| BusError::Attach { service: receiver.wake_service().to_string(), source: e.into() })?;
                guards.push(guard);
            }
            Mode::Blocking { waitset, guards }
        };
        Ok(Self {
            bus,
            receivers: receivers.to_vec(),
            mode,
            interval: None,
            next_tick: None,
            first: true,
            needs_reset: vec![true; receivers.len()],
        })
    }

    /// Also wake up every `interval` with [`WaitOutcome::Tick`] (checkpoints, periodic
    /// `update_connections`, status output).
    pub fn with_interval(mut self, interval: Duration) -> Result<Self, BusError> {
        self.interval = Some(interval);
        self.next_tick = Some(Instant::now() + interval);
        Ok(self)
    }

    /// Blocks until a receiver may have data, the interval ticks, or a stop is requested.
    pub fn wait(&mut self) -> Result<WaitOutcome, BusError> {
        self.wait_until(None)
    }

    /// Like [`Waiter::wait`], but returns [`WaitOutcome::Timeout`] after `timeout` without data.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Result<WaitOutcome, BusError> {
        self.wait_until(Some(Instant::now() + timeout))
    }

    fn wait_until(&mut self, deadline: Option<Instant>) -> Result<WaitOutcome, BusError> {
        crate::alive::alive();
        if self.bus.stop_requested() {
            return Ok(WaitOutcome::Stop);
        }
        if std::mem::take(&mut self.first) && !self.receivers.is_empty() {
            return Ok(WaitOutcome::Ready);
        }
        if self.receivers.is_empty() && self.interval.is_none() && deadline.is_none() {
            return Err(BusError::NothingToWaitFor);
        }
        match self.mode {
            Mode::Blocking { .. } => self.wait_blocking(deadline),
            Mode::BusyPoll => self.wait_busy(deadline),
        }
    }

    /// Takes the tick if it is due at `now`.
    fn take_tick(&mut self, now: Instant) -> bool {
        match (self.next_tick, self.interval) {
            (Some(next), Some(interval)) if now >= next => {
                // Never a burst of ticks after a long pause: the next one is an interval away.
                self.next_tick = Some(now + interval);
                true
            }
            _ => false,
        }
    }

    /// [`WaitOutcome::Tick`] if the tick is due, else [`WaitOutcome::Ready`].
    fn data_outcome(&mut self) -> WaitOutcome {
        if self.take_tick(Instant::now()) { WaitOutcome::Tick } else { WaitOutcome::Ready }
    }

    fn wait_blocking(&mut self, deadline: Option<Instant>) -> Result<WaitOutcome, BusError> {
        loop {
            // Steps 1-3 of the type's docs: due batches, listener reset, pending check.
            wakeups::flush_batches_due_by(monotonic_ns())?;
            self.reset_listeners()?;
            if self.any_pending()? {
                return Ok(self.data_outcome());
            }
            let now = Instant::now();
            if deadline.is_some_and(|d| d <= now) {
                return Ok(WaitOutcome::Timeout);
            }
            if self.take_tick(now) {
                return Ok(WaitOutcome::Tick);
            }
            let mut timeout = STOP_POLL;
            for until in [deadline, self.next_tick].into_iter().flatten() {
                timeout = timeout.min(until.saturating_duration_since(now));
            }
            if let Some(due_ns) = wakeups::earliest_batch_due_ns() {
                timeout = timeout.min(Duration::from_nanos(due_ns.saturating_sub(monotonic_ns())));
            }
            let fired = self.block_once(timeout)?;
            crate::alive::alive();
            let Some(fired) = fired else {
                return Ok(WaitOutcome::Stop);
            };
            self.housekeeping()?;
            if self.bus.stop_requested() {
                return Ok(WaitOutcome::Stop);
            }
            if fired {
                return Ok(self.data_outcome());
            }
            if self.take_tick(Instant::now()) {
                self.check_tick_found_data()?;
                return Ok(WaitOutcome::Tick);
            }
        }
    }

    /// One pass of the WaitSet (or a sleep when there is no listener). `None` on a termination
    /// request; else whether any listener fired (those are marked for reset).
    fn block_once(&mut self, timeout: Duration) -> Result<Option<bool>, BusError> {
        let Mode::Blocking { waitset, guards } = &self.mode else {
            unreachable!("block_once is only called in blocking mode");
        };
        if guards.is_empty() {
            // Only a timeout or a tick to wait for: the WaitSet refuses to wait on nothing.
            std::thread::sleep(timeout);
            return Ok(Some(false));
        }
        let mut fired = Vec::new();
        let result = waitset.wait_and_process_once_with_timeout(
            |id| {
                for (i, guard) in guards.iter().enumerate() {
                    if id.has_event_from(guard) {
                        fired.push(i);
                    }
                }
                CallbackProgression::Continue
            },
            timeout,
        );
        match result {
            Ok(WaitSetRunResult::TerminationRequest) => {
                stop::note_termination_request();
                return Ok(None);
            }
            // A signal interrupted the wait; it is a stop if it was SIGINT/SIGTERM.
            Ok(WaitSetRunResult::Interrupt) => {}
            Ok(WaitSetRunResult::AllEventsHandled | WaitSetRunResult::StopRequest) => {}
            Err(e) => {
                return Err(BusError::Wait { source: e.into() });
            }
        }
        if fired.is_empty() {
            // A timeout: reset every listener before the next block (see the type's docs).
            self.needs_reset.iter_mut().for_each(|r| *r = true);
        }
        for &i in &fired {
            self.needs_reset[i] = true;
        }
        Ok(Some(!fired.is_empty()))
    }

    /// Consumes the notifications of every listener that needs it until none is left (step 2).
    fn reset_listeners(&mut self) -> Result<(), BusError> {
        for (receiver, needs_reset) in self.receivers.iter().zip(self.needs_reset.iter_mut()) {
            if !std::mem::take(needs_reset) {
                continue;
            }
            let mut calls = 0;
            loop {
                let notifications = receiver.wake_listener().try_wait(|_| {}).map_err(|e| {
                    BusError::ConsumeNotifications { service: receiver.wake_service().to_string(), source: e.into() }
                })?;
                calls += 1;
                if notifications == 0 {
                    break;
                }
                if calls == MAX_RESETS {
                    // Notifications keep coming: the listener is alive; look again next time.
                    *needs_reset = true;
                    break;
                }
            }
        }
        Ok(())
    }

    /// Whether a receiver has a sample pending. That receiver's notification may still be
    /// unconsumed: it is reset before the next block, so the sample does not wake the waiter twice.
    fn any_pending(&mut self) -> Result<bool, BusError> {
        for (receiver, needs_reset) in self.receivers.iter().zip(self.needs_reset.iter_mut()) {
            if receiver.wake_pending()? {
                *needs_reset = true;
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// A tick on which no listener fired, after a block that began with every receiver empty: a
    /// sample pending now that was sent long before was never notified (a lost wake-up).
    fn check_tick_found_data(&self) -> Result<(), BusError> {
        let now_ns = monotonic_ns();
        for receiver in &self.receivers {
            let Some(sent_ns) = receiver.wake_oldest_sent_ns()? else {
                continue;
            };
            let waited = Duration::from_nanos(now_ns.saturating_sub(sent_ns));
            if waited >= TICK_FOUND_DATA_AGE {
                let count = self.bus.tick_found_data.get() + 1;
                self.bus.tick_found_data.set(count);
                if count <= 5 || count.is_multiple_of(LOG_TICK_FOUND_DATA_EVERY) {
                    eprintln!(
                        "{}: an interval tick found a sample of '{}' waiting for {:.1} ms without \
                         a wake-up ({count} so far: a lost wake-up, or a sender stopped \
                         between its send and its notification)",
                        self.bus.process_name(),
                        receiver.wake_service(),
                        waited.as_secs_f64() * 1e3
                    );
                }
            }
        }
        Ok(())
    }

    fn wait_busy(&mut self, deadline: Option<Instant>) -> Result<WaitOutcome, BusError> {
        // Listeners are left undrained on purpose: while a notification is pending, iceoryx2
        // makes further notifies of the sender free (no system call).
        let mut spins: u32 = 0;
        loop {
            if self.any_pending()? {
                return Ok(self.data_outcome());
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(BUSY_CHECK_EVERY) {
                crate::alive::alive();
                wakeups::flush_batches_due_by(monotonic_ns())?;
                self.housekeeping()?;
                if self.bus.stop_requested() {
                    return Ok(WaitOutcome::Stop);
                }
                let now = Instant::now();
                if self.take_tick(now) {
                    return Ok(WaitOutcome::Tick);
                }
                if deadline.is_some_and(|d| now >= d) {
                    return Ok(WaitOutcome::Timeout);
                }
            }
            std::hint::spin_loop();
        }
    }

    /// Lets every receiver connect to and acknowledge publishers that appeared meanwhile (the
    /// attach handshake), even if no sample has reached it yet.
    fn housekeeping(&self) -> Result<(), BusError> {
        self.receivers.iter().try_for_each(|receiver| receiver.wake_housekeeping())
    }

    /// The bus this waiter belongs to.
    pub fn bus(&self) -> &Bus {
        self.bus
    }
}

impl Drop for Waiter<'_> {
    fn drop(&mut self) {
        // Detach everything (the guards drop with `mode`) before the bus may hand the WaitSet
        // to the next waiter.
        self.mode = Mode::BusyPoll;
        self.bus.release_waiter();
    }
}

impl std::fmt::Debug for Waiter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let services: Vec<_> = self.receivers.iter().map(|r| r.wake_service()).collect();
        f.debug_struct("Waiter")
            .field("receivers", &services)
            .field("busy_poll", &matches!(self.mode, Mode::BusyPoll))
            .field("interval", &self.interval)
            .finish_non_exhaustive()
    }
}
