//! Service names and their quality-of-service settings: the only place a service name is spelled.
//!
//! Every data service is an iceoryx2 publish-subscribe service paired with an event service of
//! its own name plus `/event`. The sender publishes a sample, then notifies the event service;
//! a receiver blocks on the event service (through a [`Waiter`](crate::Waiter)) and, once woken,
//! drains the publish-subscribe service until it is empty. [`Bus`](crate::Bus) does the pairing;
//! a process written without this crate must do the same (`docs/protocol.md`).
//!
//! | service | payload | publisher | subscribers | history | buffer | safe overflow |
//! |---|---|---|---|---|---|---|
//! | `selforg/raw` | [`RawSample`] | sensor-sim | estimator, compensator, recorder | 16384 (requested by a resuming estimator only) | 1024 (a resuming estimator 16384) | off |
//! | `selforg/truth` | [`TruthSample`] | sensor-sim | recorder | 0 | 1024 | off |
//! | `selforg/estimate` | [`Estimate`] | estimator | supervisor, compensator, recorder | 1 | 64 | on |
//! | `selforg/mode` | [`ModeCommand`] | supervisor | estimator, recorder | 1 | 16 | on |
//! | `selforg/nav` | [`NavSample`] | compensator | recorder | 0 | 1024 | off |
//!
//! Each service admits exactly one publisher (a second one is refused) and up to
//! [`MAX_SUBSCRIBERS`] subscribers. The lossless services (`raw`, `truth`, `nav`) also have an
//! acknowledgement service `<name>/attached` for the attach handshake ([`attach`](crate::attach))
//! and a second event service `<name>/batch` for receivers that are woken once per batch of
//! samples instead of once per sample ([`Wake::Batch`](crate::Wake::Batch); the rule the sender
//! follows is in `docs/protocol.md`, "Sending and waking").

use core::fmt;
use core::marker::PhantomData;

use crate::ProcessName;
use crate::payloads::{Estimate, ModeCommand, NavSample, RawSample, TruthSample};

/// Subscribers per service: the three consumers of `raw` plus the recorder, tests and tools.
pub const MAX_SUBSCRIBERS: usize = 8;

/// Buffer of the high-rate services (`raw`, `truth`, `nav`): deep enough that an
/// as-fast-as-possible producer rarely has to wait for its consumer.
pub const STREAM_BUFFER: usize = 1024;

/// Samples of `raw` the publisher keeps for a (re)joining subscriber that asks for them: a restarted
/// estimator takes from there the samples of its open cycle published after its last checkpoint
/// ([`RAW_RESUME`]). Bounded by what it costs: the data segment holds
/// `MAX_SUBSCRIBERS · (RAW_HISTORY + 2) + RAW_HISTORY` chunks (iceoryx2 sizes it for every subscriber
/// at the largest buffer), ≈ 20 MB of shared memory, of which only the chunks in use are touched.
pub const RAW_HISTORY: usize = 16384;

/// Name of the raw-sample service.
pub const RAW_NAME: &str = "selforg/raw";
/// Name of the event service paired with [`RAW_NAME`].
pub const RAW_EVENT_NAME: &str = "selforg/raw/event";
/// Name of the truth service.
pub const TRUTH_NAME: &str = "selforg/truth";
/// Name of the event service paired with [`TRUTH_NAME`].
pub const TRUTH_EVENT_NAME: &str = "selforg/truth/event";
/// Name of the estimate service.
pub const ESTIMATE_NAME: &str = "selforg/estimate";
/// Name of the event service paired with [`ESTIMATE_NAME`].
pub const ESTIMATE_EVENT_NAME: &str = "selforg/estimate/event";
/// Name of the mode-command service.
pub const MODE_NAME: &str = "selforg/mode";
/// Name of the event service paired with [`MODE_NAME`].
pub const MODE_EVENT_NAME: &str = "selforg/mode/event";
/// Name of the navigation-solution service.
pub const NAV_NAME: &str = "selforg/nav";
/// Name of the event service paired with [`NAV_NAME`].
pub const NAV_EVENT_NAME: &str = "selforg/nav/event";

/// Name of the batch event service of [`RAW_NAME`] (see [`Wake::Batch`](crate::Wake::Batch)).
pub const RAW_BATCH_NAME: &str = "selforg/raw/batch";
/// Name of the batch event service of [`TRUTH_NAME`].
pub const TRUTH_BATCH_NAME: &str = "selforg/truth/batch";
/// Name of the batch event service of [`NAV_NAME`].
pub const NAV_BATCH_NAME: &str = "selforg/nav/batch";

/// A sender notifies `<name>/batch` after this many samples delivered since its last batch
/// notification (well below [`STREAM_BUFFER`], so a batch receiver woken at a full batch still
/// has 7/8 of its buffer free while it drains).
pub const BATCH_EVERY: usize = 128;

/// A sender never leaves a delivered sample un-notified on `<name>/batch` for longer than this:
/// before it sleeps, blocks in a [`Waiter`](crate::Waiter) or retries a full subscriber it
/// notifies every batch that would be older by then (and a waiting process wakes up for it).
pub const BATCH_MAX_AGE: std::time::Duration = std::time::Duration::from_millis(5);

/// Name of the attach-acknowledgement service of [`RAW_NAME`] (see [`attach`](crate::attach)).
pub const RAW_ATTACHED_NAME: &str = "selforg/raw/attached";
/// Name of the attach-acknowledgement service of [`TRUTH_NAME`].
pub const TRUTH_ATTACHED_NAME: &str = "selforg/truth/attached";
/// Name of the attach-acknowledgement service of [`NAV_NAME`].
pub const NAV_ATTACHED_NAME: &str = "selforg/nav/attached";

/// All publish-subscribe service names, in data-flow order.
pub const ALL_NAMES: [&str; 5] = [RAW_NAME, TRUTH_NAME, ESTIMATE_NAME, MODE_NAME, NAV_NAME];

/// `selforg/raw`: INS indications and meter readings, one [`RawSample`] per simulation step.
///
/// - Publisher: sensor-sim (exactly one).
/// - Subscribers: estimator, compensator, recorder.
/// - History [`RAW_HISTORY`], requested only by a restarted estimator ([`RAW_RESUME`]); every other
///   subscriber asks for none: a late joiner starts with the next sample.
/// - Buffer 1024, safe overflow off: the publisher chooses. With
///   [`Backpressure::Block`](crate::Backpressure::Block) (as-fast-as-possible runs) nothing is
///   lost: the publisher waits, yielding then sleeping, while a subscriber's buffer is full.
///   With [`Backpressure::Discard`](crate::Backpressure::Discard) (real-time pacing) a full
///   subscriber misses the newest sample and sees a gap in `seq`.
/// - Attach handshake on `selforg/raw/attached`: a blocking publisher's first send waits until
///   the subscribers that existed before it have connected ([`attach`](crate::attach)).
pub const RAW: ServiceSpec<RawSample> = ServiceSpec::new(RAW_NAME, RAW_EVENT_NAME, ProcessName::SensorSim.as_str())
    .history_size(RAW_HISTORY)
    .history_request(0)
    .subscriber_buffer_size(STREAM_BUFFER)
    .safe_overflow(false)
    .attach_handshake(RAW_ATTACHED_NAME)
    .batch_wake(RAW_BATCH_NAME, BATCH_EVERY);

/// [`RAW`] as a restarted estimator subscribes it: a buffer of [`RAW_HISTORY`] and the whole history
/// requested, so the samples published since its last checkpoint (up to [`RAW_HISTORY`] of the newest)
/// are delivered to it at once. Same service settings as [`RAW`].
pub const RAW_RESUME: ServiceSpec<RawSample> = RAW.subscriber_buffer_size(RAW_HISTORY).history_request(RAW_HISTORY);

/// `selforg/truth`: the true error state and disturbances behind each raw sample.
///
/// - Publisher: sensor-sim (exactly one). Subscribers: recorder only (never an estimator).
/// - Same settings as [`RAW`]: no history, buffer 1024, safe overflow off.
pub const TRUTH: ServiceSpec<TruthSample> =
    ServiceSpec::new(TRUTH_NAME, TRUTH_EVENT_NAME, ProcessName::SensorSim.as_str())
        .history_size(0)
        .subscriber_buffer_size(STREAM_BUFFER)
        .safe_overflow(false)
        .attach_handshake(TRUTH_ATTACHED_NAME)
        .batch_wake(TRUTH_BATCH_NAME, BATCH_EVERY);

/// `selforg/estimate`: one [`Estimate`] per estimator cycle (ΔF, covariance, cumulative
/// compensation).
///
/// - Publisher: estimator (exactly one).
/// - Subscribers: supervisor, compensator, recorder.
/// - History 1: a subscriber that (re)joins receives the latest estimate, so a restarted
///   compensator knows the current compensation at once. Delivery of the history happens when
///   the publisher updates its connections: the estimator calls
///   [`Sender::update_connections`](crate::Sender::update_connections) on every loop turn.
/// - Buffer 64, safe overflow on: the estimator never blocks on a stuck consumer; a consumer
///   more than 64 cycles behind loses the oldest estimates, never the newest.
pub const ESTIMATE: ServiceSpec<Estimate> =
    ServiceSpec::new(ESTIMATE_NAME, ESTIMATE_EVENT_NAME, ProcessName::Estimator.as_str())
        .history_size(1)
        .subscriber_buffer_size(64)
        .safe_overflow(true);

/// `selforg/mode`: [`ModeCommand`]s of the supervisor.
///
/// - Publisher: supervisor (exactly one).
/// - Subscribers: estimator, recorder.
/// - History 1: a restarted estimator receives the latest command.
/// - Buffer 16, safe overflow on (commands are rare; the newest is the one that counts).
pub const MODE: ServiceSpec<ModeCommand> =
    ServiceSpec::new(MODE_NAME, MODE_EVENT_NAME, ProcessName::Supervisor.as_str())
        .history_size(1)
        .subscriber_buffer_size(16)
        .safe_overflow(true);

/// `selforg/nav`: the compensated solution, one [`NavSample`] per raw sample.
///
/// - Publisher: compensator (exactly one). Subscribers: recorder, tools.
/// - Same settings as [`RAW`]: no history, buffer 1024, safe overflow off, so an
///   as-fast-as-possible run is lossless end to end when every publisher blocks.
pub const NAV: ServiceSpec<NavSample> = ServiceSpec::new(NAV_NAME, NAV_EVENT_NAME, ProcessName::Compensator.as_str())
    .history_size(0)
    .subscriber_buffer_size(STREAM_BUFFER)
    .safe_overflow(false)
    .attach_handshake(NAV_ATTACHED_NAME)
    .batch_wake(NAV_BATCH_NAME, BATCH_EVERY);

/// Everything needed to open one data service and its paired event service, typed by its
/// payload so that `bus.publisher(RAW, ..)` can only ever send [`RawSample`]s.
///
/// The settings are requirements when a service already exists: every process must use the
/// same spec (take it from this module), or opening fails with an incompatibility error.
pub struct ServiceSpec<T> {
    /// Name of the publish-subscribe service, e.g. `selforg/raw`.
    pub name: &'static str,
    /// Name of the paired event service, e.g. `selforg/raw/event`.
    pub event_name: &'static str,
    /// The process expected to publish (used in error messages only).
    pub publisher_process: &'static str,
    /// Samples the service keeps for subscribers that join later.
    pub history_size: usize,
    /// How many of them a subscriber opened with this spec asks for (≤ `history_size` and ≤ its
    /// buffer; [`ServiceSpec::history_size`] sets it to the whole history).
    pub history_request: usize,
    /// Capacity of the receive buffer of a subscriber opened with this spec. The service's
    /// maximum is [`ServiceSpec::subscriber_max_buffer_size`].
    pub subscriber_buffer_size: usize,
    /// Publishers allowed at once; 1 means a second publisher is refused.
    pub max_publishers: usize,
    /// Subscribers allowed at once.
    pub max_subscribers: usize,
    /// On: a full subscriber buffer drops its oldest sample. Off: the publisher decides
    /// (block until there is room, or drop the new sample for that subscriber).
    pub safe_overflow: bool,
    /// Name of the attach-acknowledgement service (lossless services only): a blocking sender
    /// waits, before its first sample, until the subscribers that predate it have connected.
    pub attached_name: Option<&'static str>,
    /// Name of the batch event service (lossless services only): receivers that subscribe with
    /// [`Wake::Batch`](crate::Wake::Batch) listen there and are woken every
    /// [`ServiceSpec::batch_every`] samples (or sooner, see [`BATCH_MAX_AGE`]).
    pub batch_event_name: Option<&'static str>,
    /// Samples per batch notification (0 when the service has no batch event).
    pub batch_every: usize,
    _payload: PhantomData<fn() -> T>,
}

impl<T> ServiceSpec<T> {
    /// A spec with one publisher, [`MAX_SUBSCRIBERS`] subscribers, no history, a buffer of 16
    /// and safe overflow on; adjust with the `const` setters.
    pub const fn new(name: &'static str, event_name: &'static str, publisher_process: &'static str) -> Self {
        Self {
            name,
            event_name,
            publisher_process,
            history_size: 0,
            history_request: 0,
            subscriber_buffer_size: 16,
            max_publishers: 1,
            max_subscribers: MAX_SUBSCRIBERS,
            safe_overflow: true,
            attached_name: None,
            batch_event_name: None,
            batch_every: 0,
            _payload: PhantomData,
        }
    }

    /// Sets [`ServiceSpec::history_size`] and requests all of it ([`ServiceSpec::history_request`]).
    pub const fn history_size(mut self, value: usize) -> Self {
        self.history_size = value;
        self.history_request = value;
        self
    }

    /// Sets [`ServiceSpec::history_request`].
    pub const fn history_request(mut self, value: usize) -> Self {
        self.history_request = value;
        self
    }

    /// The service's largest subscriber buffer: this spec's buffer, at least the history (iceoryx2
    /// requires it to hold the history).
    pub const fn subscriber_max_buffer_size(&self) -> usize {
        if self.subscriber_buffer_size > self.history_size { self.subscriber_buffer_size } else { self.history_size }
    }

    /// The history a subscriber opened with this spec receives: its request, at most its buffer.
    pub const fn subscriber_history_request(&self) -> usize {
        let r = if self.history_request < self.history_size { self.history_request } else { self.history_size };
        if r < self.subscriber_buffer_size { r } else { self.subscriber_buffer_size }
    }

    /// Sets [`ServiceSpec::subscriber_buffer_size`].
    pub const fn subscriber_buffer_size(mut self, value: usize) -> Self {
        self.subscriber_buffer_size = value;
        self
    }

    /// Sets [`ServiceSpec::max_publishers`].
    pub const fn max_publishers(mut self, value: usize) -> Self {
        self.max_publishers = value;
        self
    }

    /// Sets [`ServiceSpec::max_subscribers`].
    pub const fn max_subscribers(mut self, value: usize) -> Self {
        self.max_subscribers = value;
        self
    }

    /// Sets [`ServiceSpec::safe_overflow`].
    pub const fn safe_overflow(mut self, value: bool) -> Self {
        self.safe_overflow = value;
        self
    }

    /// Sets [`ServiceSpec::attached_name`].
    pub const fn attach_handshake(mut self, attached_name: &'static str) -> Self {
        self.attached_name = Some(attached_name);
        self
    }

    /// Sets [`ServiceSpec::batch_event_name`] and [`ServiceSpec::batch_every`] (≥ 1).
    pub const fn batch_wake(mut self, batch_event_name: &'static str, every: usize) -> Self {
        assert!(every >= 1, "a batch has at least one sample");
        self.batch_event_name = Some(batch_event_name);
        self.batch_every = every;
        self
    }

    /// The same settings for another payload type (tests use it to provoke a type mismatch).
    pub const fn with_payload<U>(self) -> ServiceSpec<U> {
        ServiceSpec {
            name: self.name,
            event_name: self.event_name,
            publisher_process: self.publisher_process,
            history_size: self.history_size,
            history_request: self.history_request,
            subscriber_buffer_size: self.subscriber_buffer_size,
            max_publishers: self.max_publishers,
            max_subscribers: self.max_subscribers,
            safe_overflow: self.safe_overflow,
            attached_name: self.attached_name,
            batch_event_name: self.batch_event_name,
            batch_every: self.batch_every,
            _payload: PhantomData,
        }
    }
}

impl<T> Clone for ServiceSpec<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for ServiceSpec<T> {}

impl<T> fmt::Debug for ServiceSpec<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ServiceSpec")
            .field("name", &self.name)
            .field("event_name", &self.event_name)
            .field("payload", &core::any::type_name::<T>())
            .field("publisher_process", &self.publisher_process)
            .field("history_size", &self.history_size)
            .field("history_request", &self.history_request)
            .field("subscriber_buffer_size", &self.subscriber_buffer_size)
            .field("max_publishers", &self.max_publishers)
            .field("max_subscribers", &self.max_subscribers)
            .field("safe_overflow", &self.safe_overflow)
            .field("attached_name", &self.attached_name)
            .field("batch_event_name", &self.batch_event_name)
            .field("batch_every", &self.batch_every)
            .finish()
    }
}
