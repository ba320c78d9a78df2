//! The two ends of a data service: [`Sender`] (publisher + notifier) and [`Receiver`]
//! (subscriber + listener). Both are created by [`Bus`](crate::Bus).

use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::{ZeroCopySend, ipc};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::attach::{AckSender, AttachWait};
use crate::error::{BusError, Iceoryx2Error};
use crate::stamp::Stamped;
use crate::stop::Stop;
use crate::wakeups::{self, Wakeups};

/// What a payload type must be to travel over the bus: the types of
/// [`payloads`](crate::payloads) are.
pub trait Payload: Debug + Copy + ZeroCopySend + 'static {}

impl<T: Debug + Copy + ZeroCopySend + 'static> Payload for T {}

/// What a [`Sender`] does when a subscriber's buffer is full. Only matters on services with safe
/// overflow off (`raw`, `truth`, `nav`); on the others the oldest sample is overwritten.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backpressure {
    /// Wait until the subscriber has made room, so nothing is lost (as-fast-as-possible runs).
    /// The wait yields a few times, then sleeps [`BLOCK_SLEEP`] per retry, so a blocked sender
    /// leaves the CPU to its consumer. A stop request (SIGINT/SIGTERM) ends the wait and drops
    /// the sample for that subscriber.
    Block,
    /// Never wait: a subscriber whose buffer is full misses this sample (real-time pacing).
    Discard,
}

/// How a [`Receiver`] wants to be woken, chosen when it subscribes
/// ([`Bus::subscriber_with`](crate::Bus::subscriber_with)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// On every sample (`<name>/event`): for the latency path (the compensator's `raw`).
    EverySample,
    /// Once per batch of [`ServiceSpec::batch_every`](crate::ServiceSpec::batch_every) samples,
    /// and whenever the sender would otherwise leave a sample waiting longer than
    /// [`BATCH_MAX_AGE`](crate::services::BATCH_MAX_AGE) (`<name>/batch`): for consumers off
    /// the latency path (the estimator's `raw`, the recorder's `raw` and `truth`). On a service without a
    /// batch event (`estimate`, `mode`) it is the same as [`Wake::EverySample`].
    Batch,
}

/// Sleep per retry of a [`Backpressure::Block`] sender after its first [`BLOCK_YIELDS`] retries.
pub const BLOCK_SLEEP: Duration = Duration::from_micros(50);

/// Retries of a [`Backpressure::Block`] sender that only yield the CPU before it starts sleeping.
pub const BLOCK_YIELDS: u64 = 8;

/// A blocked sender wakes every listener of its thread at its first retry and every this many
/// retries after it (≈ 13 ms of [`BLOCK_SLEEP`]s).
const WAKE_EVERY_RETRIES: u64 = 256;

/// Counters of a [`Sender`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SendStats {
    /// Samples sent.
    pub sent: u64,
    /// Times a blocked send retried because a subscriber's buffer was full.
    pub retries: u64,
    /// Samples that reached no subscriber at all (nobody subscribed, or all were full and the
    /// sender discards).
    pub undelivered: u64,
}

/// The sending end of one service: a publisher and the notifiers of the paired event services.
///
/// [`Sender::send`] writes the sample straight into shared memory, delivers it to every
/// subscriber and then wakes their listeners: the per-sample ones every time, the batch ones
/// per batch (see [`Wake`] and `docs/protocol.md`, "Sending and waking").
pub struct Sender<T: Payload> {
    pub(crate) service: &'static str,
    pub(crate) publisher: Publisher<ipc::Service, T, ()>,
    pub(crate) wakeups: Rc<Wakeups>,
    pub(crate) pubsub: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    pub(crate) _event: event::PortFactory<ipc::Service>,
    pub(crate) _batch_event: Option<event::PortFactory<ipc::Service>>,
    pub(crate) history: bool,
    pub(crate) subscribers_seen: Cell<u128>,
    pub(crate) sent: Cell<u64>,
    pub(crate) undelivered: Cell<u64>,
    pub(crate) retries: Arc<AtomicU64>,
    /// The bus's stop: ends the waits for subscribers and attachment.
    pub(crate) stop: Stop,
    /// Blocking senders of lossless services, until the subscribers that predate the publisher
    /// have acknowledged it (see [`attach`](crate::attach)).
    pub(crate) attach: RefCell<Option<AttachWait>>,
    pub(crate) attach_pending: Cell<bool>,
}

impl<T: Payload> Sender<T> {
    /// Publishes `value` and notifies the listeners. Returns how many subscribers received it.
    ///
    /// With [`Backpressure::Block`] this waits while a subscriber's buffer is full, and the
    /// first send on a lossless service first waits (up to
    /// [`ATTACH_TIMEOUT`](crate::ATTACH_TIMEOUT)) until the subscribers that existed before
    /// this sender have connected, so that none of them can lose the start of the stream.
    pub fn send(&self, value: T) -> Result<usize, BusError> {
        crate::alive::alive();
        if self.attach_pending.get() {
            self.await_attachment(AttachWait::deadline())?;
        }
        let sample = self.publisher.loan_uninit().map_err(|e| self.send_error(e))?;
        let sample = sample.write_payload(value);
        let delivered = sample.send().map_err(|e| self.send_error(e))?;
        self.sent.set(self.sent.get() + 1);
        if delivered == 0 {
            self.undelivered.set(self.undelivered.get() + 1);
        } else {
            // Costs a system call only when a listener has drained its previous notification;
            // while the consumer is still busy, iceoryx2 coalesces notifications.
            self.wakeups.delivered()?;
        }
        Ok(delivered)
    }

    /// Notifies the batch listeners now if a sample is still un-notified. [`Waiter`]s and
    /// [`flush_batches_due_by`](crate::flush_batches_due_by) do this when it is due; call it
    /// before a pause the bus cannot see.
    ///
    /// [`Waiter`]: crate::Waiter
    pub fn flush(&self) -> Result<(), BusError> {
        self.wakeups.flush()
    }

    /// Connects subscribers that joined since the last send and, on services with history,
    /// delivers the history to them and wakes them. Call it on every loop turn of a process
    /// that publishes rarely (`estimate`, `mode`): iceoryx2 otherwise connects late subscribers
    /// only at the next send (upstream issue #1641). Cheap when nothing changed.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher.update_connections().map_err(|e| self.send_error(e))?;
        if self.history {
            let fingerprint = self.subscriber_fingerprint();
            if fingerprint != self.subscribers_seen.replace(fingerprint) {
                self.wakeups.notify_all()?;
            }
        }
        Ok(())
    }

    /// Waits until at least `n` subscribers are connected (and, on lossless services with
    /// [`Backpressure::Block`], those that predate this sender have acknowledged it), or until
    /// `timeout` or a stop request. Returns whether `n` subscribers were reached. Use it before
    /// an as-fast-as-possible run so that no consumer misses the start.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<bool, BusError> {
        let deadline = Instant::now() + timeout;
        while self.subscriber_count() < n {
            if self.stop.is_requested() || Instant::now() >= deadline {
                return Ok(false);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if self.attach_pending.get() {
            self.await_attachment(deadline)?;
        }
        Ok(true)
    }

    /// The attach handshake, sender side: wake the subscribers that predate this publisher and
    /// wait until each has acknowledged (or left), the deadline passed, or a stop was requested.
    fn await_attachment(&self, deadline: Instant) -> Result<(), BusError> {
        self.attach_pending.set(false);
        let Some(mut wait) = self.attach.borrow_mut().take() else {
            return Ok(());
        };
        let publisher_id = self.publisher.id().value();
        loop {
            self.publisher.update_connections().map_err(|e| self.send_error(e))?;
            if wait.poll(publisher_id, &self.subscriber_ids()) || self.stop.is_requested() {
                return Ok(());
            }
            if Instant::now() >= deadline {
                eprintln!(
                    "{}: {} subscriber(s) that existed before this publisher did not connect \
                     in time; they may miss samples once their buffer is full",
                    self.service,
                    wait.pending.len()
                );
                return Ok(());
            }
            // Wake idle receivers: their drain connects them and sends the acknowledgement.
            self.wakeups.notify_all()?;
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn subscriber_ids(&self) -> Vec<u128> {
        use iceoryx2::service::port_factory::PortFactory as _;
        let mut ids = Vec::new();
        self.pubsub.dynamic_config().list_subscribers(|details| {
            ids.push(details.subscriber_id.value());
            iceoryx2::prelude::CallbackProgression::Continue
        });
        ids
    }

    /// Sent / retried / undelivered counts so far.
    pub fn stats(&self) -> SendStats {
        SendStats {
            sent: self.sent.get(),
            retries: self.retries.load(Ordering::Relaxed),
            undelivered: self.undelivered.get(),
        }
    }

    /// Number of subscribers currently connected to the service.
    pub fn subscriber_count(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.pubsub.dynamic_config().number_of_subscribers()
    }

    /// Name of the service this sender publishes on.
    pub fn service_name(&self) -> &'static str {
        self.service
    }

    fn subscriber_fingerprint(&self) -> u128 {
        self.subscriber_ids().iter().fold(0u128, |acc, id| acc.wrapping_mul(31).wrapping_add(*id))
    }

    fn send_error(&self, e: impl Into<Iceoryx2Error>) -> BusError {
        BusError::Send { service: self.service.to_string(), source: e.into() }
    }
}

impl<T: Payload> Drop for Sender<T> {
    fn drop(&mut self) {
        // Before the publisher goes: a stopping sender leaves no delivered sample un-notified.
        let _ = self.wakeups.flush();
    }
}

impl<T: Payload> Debug for Sender<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sender").field("service", &self.service).field("stats", &self.stats()).finish_non_exhaustive()
    }
}

/// The backpressure handler of a [`Backpressure::Block`] publisher: called by iceoryx2 on every
/// retry while a subscriber's buffer is full.
pub(crate) fn blocking_handler(
    retries: Arc<AtomicU64>,
    stop: Stop,
) -> impl Fn(&BackpressureInfo) -> BackpressureAction + Send + 'static {
    move |info: &BackpressureInfo| {
        retries.fetch_add(1, Ordering::Relaxed);
        crate::alive::alive();
        if stop.is_requested() {
            return BackpressureAction::DiscardData;
        }
        // The full subscriber must be woken even if it waits for a batch, and the subscribers
        // that already hold this sample's predecessors too (their notification comes only after
        // the send returns): at the first retry, then now and then in case a wake-up got lost.
        if info.retries.is_multiple_of(WAKE_EVERY_RETRIES) {
            wakeups::wake_all_on_this_thread();
        }
        if info.retries < BLOCK_YIELDS {
            std::thread::yield_now();
        } else {
            std::thread::sleep(BLOCK_SLEEP);
        }
        BackpressureAction::Retry
    }
}

/// The receiving end of one service: a subscriber and the listener of the paired event service
/// (`<name>/event`, or `<name>/batch` with [`Wake::Batch`]).
///
/// After every wake-up of a [`Waiter`](crate::Waiter), drain it: call [`Receiver::try_recv`]
/// until it returns `Ok(None)` (or use [`Receiver::drain`]).
pub struct Receiver<T: Payload> {
    pub(crate) service: &'static str,
    pub(crate) subscriber: Subscriber<ipc::Service, T, ()>,
    pub(crate) listener: Listener<ipc::Service>,
    pub(crate) wake: Wake,
    pub(crate) pubsub: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    pub(crate) _event: event::PortFactory<ipc::Service>,
    pub(crate) received: Cell<u64>,
    /// A sample taken out of shared memory by [`Wakeable::wake_oldest_sent_ns`], returned first
    /// by the next [`Receiver::try_recv`].
    pub(crate) peeked: Cell<Option<T>>,
    /// Lossless services: acknowledges new publishers (see [`attach`](crate::attach)).
    pub(crate) ack: Option<AckSender>,
}

impl<T: Payload> Receiver<T> {
    /// The oldest pending sample, copied out of shared memory, or `None` when the buffer is
    /// empty. On `None` it also connects to publishers that appeared since the last time and
    /// acknowledges them (the attach handshake of the lossless services).
    pub fn try_recv(&self) -> Result<Option<T>, BusError> {
        if let Some(value) = self.peeked.take() {
            self.received.set(self.received.get() + 1);
            return Ok(Some(value));
        }
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                self.received.set(self.received.get() + 1);
                Ok(Some(*sample.payload()))
            }
            Ok(None) => {
                self.acknowledge_publishers()?;
                Ok(None)
            }
            Err(e) => Err(self.receive_error(e)),
        }
    }

    /// Connects to new publishers and acknowledges them (lossless services; no-op otherwise).
    fn acknowledge_publishers(&self) -> Result<(), BusError> {
        match &self.ack {
            Some(ack) => ack.acknowledge(&self.subscriber, &self.pubsub).map_err(|cause| self.receive_error(cause)),
            None => Ok(()),
        }
    }

    /// Calls `f` for every pending sample, oldest first, until the buffer is empty; returns how
    /// many there were.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, BusError> {
        let mut n = 0;
        while let Some(value) = self.try_recv()? {
            f(value);
            n += 1;
        }
        Ok(n)
    }

    /// Whether a sample is pending (without taking it).
    pub fn has_pending(&self) -> Result<bool, BusError> {
        if self.peeked.get().is_some() {
            return Ok(true);
        }
        self.subscriber.has_samples().map_err(|e| self.receive_error(e))
    }

    /// How this receiver is woken.
    pub fn wake(&self) -> Wake {
        self.wake
    }

    /// Samples received so far.
    pub fn received(&self) -> u64 {
        self.received.get()
    }

    /// Name of the service this receiver subscribes to.
    pub fn service_name(&self) -> &'static str {
        self.service
    }

    fn receive_error(&self, e: impl Into<Iceoryx2Error>) -> BusError {
        BusError::Receive { service: self.service.to_string(), source: e.into() }
    }
}

impl<T: Payload> Debug for Receiver<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Receiver")
            .field("service", &self.service)
            .field("received", &self.received.get())
            .finish_non_exhaustive()
    }
}

/// Anything a [`Waiter`](crate::Waiter) can wait on: every [`Receiver`], whatever its payload.
/// Sealed: only this crate implements it.
pub trait Wakeable: private::Sealed {
    /// Name of the service, for error messages.
    #[doc(hidden)]
    fn wake_service(&self) -> &'static str;
    /// The listener to attach to a WaitSet.
    #[doc(hidden)]
    fn wake_listener(&self) -> &Listener<ipc::Service>;
    /// Whether a sample is pending (for busy polling).
    #[doc(hidden)]
    fn wake_pending(&self) -> Result<bool, BusError>;
    /// The send stamp of the oldest pending sample, if any (it stays pending).
    #[doc(hidden)]
    fn wake_oldest_sent_ns(&self) -> Result<Option<u64>, BusError>;
    /// Connect to and acknowledge new publishers (called by the Waiter on every wake-up).
    #[doc(hidden)]
    fn wake_housekeeping(&self) -> Result<(), BusError>;
}

impl<T: Payload + Stamped> Wakeable for Receiver<T> {
    fn wake_service(&self) -> &'static str {
        self.service
    }

    fn wake_listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    fn wake_pending(&self) -> Result<bool, BusError> {
        self.has_pending()
    }

    fn wake_oldest_sent_ns(&self) -> Result<Option<u64>, BusError> {
        let peeked = match self.peeked.take() {
            Some(value) => Some(value),
            None => match self.subscriber.receive() {
                Ok(sample) => sample.map(|s| *s.payload()),
                Err(e) => return Err(self.receive_error(e)),
            },
        };
        let stamp = peeked.as_ref().map(Stamped::sent_ns);
        self.peeked.set(peeked);
        Ok(stamp)
    }

    fn wake_housekeeping(&self) -> Result<(), BusError> {
        self.acknowledge_publishers()
    }
}

mod private {
    pub trait Sealed {}
    impl<T: super::Payload + super::Stamped> Sealed for super::Receiver<T> {}
}
