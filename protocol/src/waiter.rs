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
use crate::error::BusError;
use crate::port::Wakeable;
use crate::stop;

/// Longest single block inside [`Waiter::wait`]: a signal that lands just before the WaitSet
/// blocks is still noticed within this time.
const STOP_POLL: Duration = Duration::from_millis(200);

/// Spins between two checks of the clock and the stop flag in busy-poll mode.
const BUSY_CHECK_EVERY: u32 = 1024;

/// Why [`Waiter::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// At least one receiver may have data: drain all of them until empty. Also returned by the
    /// first call, so samples that arrived before the waiter existed are not missed.
    Ready,
    /// The interval set with [`Waiter::with_interval`] elapsed.
    Tick,
    /// The timeout given to [`Waiter::wait_timeout`] elapsed without data.
    Timeout,
    /// SIGINT/SIGTERM was received or [`request_stop`](crate::request_stop) was called: end the
    /// loop and drop the ports.
    Stop,
}

/// Waits on the receivers given to [`Bus::waiter`]. Blocking (default) uses an iceoryx2
/// `WaitSet` on their listeners and uses no CPU while idle; with
/// [`BusConfig::busy_poll`](crate::BusConfig::busy_poll) it spins on the receivers instead, for
/// the lowest latency on a machine with a core to spare.
pub struct Waiter<'a> {
    bus: &'a Bus,
    receivers: Vec<&'a dyn Wakeable>,
    mode: Mode<'a>,
    interval: Option<Duration>,
    next_tick: Option<Instant>,
    first: bool,
}

enum Mode<'a> {
    Blocking {
        waitset: &'a WaitSet<ipc::Service>,
        guards: Vec<WaitSetGuard<'a, 'a, ipc::Service>>,
        tick: Option<WaitSetGuard<'a, 'static, ipc::Service>>,
    },
    BusyPoll,
}

/// What one pass of the WaitSet saw.
#[derive(Default)]
struct Fired {
    receivers: Vec<usize>,
    tick: bool,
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
                    .map_err(|e| BusError::Wait {
                        cause: format!(
                            "cannot attach the listener of '{}': {e:?}",
                            receiver.wake_service()
                        ),
                    })?;
                guards.push(guard);
            }
            Mode::Blocking {
                waitset,
                guards,
                tick: None,
            }
        };
        Ok(Self {
            bus,
            receivers: receivers.to_vec(),
            mode,
            interval: None,
            next_tick: None,
            first: true,
        })
    }

    /// Also wake up every `interval` with [`WaitOutcome::Tick`] (checkpoints, periodic
    /// `update_connections`, status output).
    pub fn with_interval(mut self, interval: Duration) -> Result<Self, BusError> {
        if let Mode::Blocking { waitset, tick, .. } = &mut self.mode {
            *tick = Some(
                waitset
                    .attach_interval(interval)
                    .map_err(|e| BusError::Wait {
                        cause: format!("cannot attach an interval of {interval:?}: {e:?}"),
                    })?,
            );
        }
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
        if stop::stop_requested() {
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

    fn wait_blocking(&mut self, deadline: Option<Instant>) -> Result<WaitOutcome, BusError> {
        let Mode::Blocking {
            waitset,
            guards,
            tick,
        } = &self.mode
        else {
            unreachable!("wait_blocking is only called in blocking mode");
        };
        loop {
            let now = Instant::now();
            let remaining = match deadline {
                Some(d) if d <= now => return Ok(WaitOutcome::Timeout),
                Some(d) => d - now,
                None => Duration::MAX,
            };
            let mut fired = Fired::default();
            let result = if guards.is_empty() && tick.is_none() {
                // Only a timeout to wait for: the WaitSet refuses to wait on nothing.
                std::thread::sleep(remaining.min(STOP_POLL));
                Ok(WaitSetRunResult::AllEventsHandled)
            } else {
                waitset.wait_and_process_once_with_timeout(
                    |id| {
                        for (i, guard) in guards.iter().enumerate() {
                            if id.has_event_from(guard) {
                                fired.receivers.push(i);
                            }
                        }
                        if tick.as_ref().is_some_and(|t| id.has_event_from(t)) {
                            fired.tick = true;
                        }
                        CallbackProgression::Continue
                    },
                    remaining.min(STOP_POLL),
                )
            };
            match result {
                Ok(WaitSetRunResult::TerminationRequest) => {
                    stop::note_termination_request();
                    return Ok(WaitOutcome::Stop);
                }
                // A signal interrupted the wait; it is a stop if it was SIGINT/SIGTERM.
                Ok(WaitSetRunResult::Interrupt) => {}
                Ok(WaitSetRunResult::AllEventsHandled | WaitSetRunResult::StopRequest) => {}
                Err(e) => {
                    return Err(BusError::Wait {
                        cause: format!("{e:?}"),
                    });
                }
            }
            // Consume the notifications so the WaitSet blocks again next time; the caller
            // then drains the subscribers (in this order, no wake-up is lost).
            for &i in &fired.receivers {
                let receiver = self.receivers[i];
                receiver
                    .wake_listener()
                    .try_wait(|_| {})
                    .map_err(|e| BusError::Receive {
                        service: receiver.wake_service().to_string(),
                        cause: format!("cannot consume notifications: {e:?}"),
                    })?;
            }
            self.housekeeping()?;
            if stop::stop_requested() {
                return Ok(WaitOutcome::Stop);
            }
            if !fired.receivers.is_empty() {
                return Ok(WaitOutcome::Ready);
            }
            if fired.tick {
                return Ok(WaitOutcome::Tick);
            }
        }
    }

    fn wait_busy(&mut self, deadline: Option<Instant>) -> Result<WaitOutcome, BusError> {
        // Listeners are left undrained on purpose: while a notification is pending, iceoryx2
        // makes further notifies of the sender free (no system call).
        let mut spins: u32 = 0;
        loop {
            for receiver in &self.receivers {
                if receiver.wake_pending()? {
                    return Ok(WaitOutcome::Ready);
                }
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(BUSY_CHECK_EVERY) {
                self.housekeeping()?;
                if stop::stop_requested() {
                    return Ok(WaitOutcome::Stop);
                }
                let now = Instant::now();
                if let (Some(next), Some(interval)) = (self.next_tick, self.interval)
                    && now >= next
                {
                    self.next_tick = Some(now + interval);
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
        self.receivers
            .iter()
            .try_for_each(|receiver| receiver.wake_housekeeping())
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
