//! [`Bus`]: one iceoryx2 node per process, isolated by its prefix, and the factory of
//! [`Sender`]s, [`Receiver`]s and the [`Waiter`].

use std::borrow::Borrow;
use std::cell::{Cell, RefCell};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;

use iceoryx2::config::Config;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::prelude::{
    BackpressureStrategy, MessagingPattern, Node, NodeBuilder, NodeName, ServiceName, WaitSet, WaitSetBuilder,
    ZeroCopySend, ipc,
};
use iceoryx2::service::Service as _;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::{PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::attach::{ACK_BUFFER, AckSender, AttachAck, AttachWait};
use crate::error::{BusError, Iceoryx2Error};
use crate::port::{Backpressure, Payload, Receiver, Sender, Wake, Wakeable, blocking_handler};
use crate::prefix::{self, CleanupReport};
use crate::services::ServiceSpec;
use crate::stop::{self, Stop};
use crate::waiter::Waiter;
use crate::wakeups::Wakeups;

/// How a process joins the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusConfig {
    /// Isolates a pipeline: only processes with the same prefix see each other. ASCII letters,
    /// digits and `-` (see [`validate_prefix`](crate::validate_prefix)).
    pub prefix: String,
    /// Spin on the receivers instead of sleeping in a WaitSet: lowest latency, one core busy.
    pub busy_poll: bool,
    /// Ends this bus's waits and its process loops (see [`Bus::stop_requested`]); a fresh
    /// handle by default, which only SIGINT/SIGTERM or [`request_stop`](crate::request_stop)
    /// set.
    pub stop: Stop,
}

impl BusConfig {
    /// A blocking (not busy-polling) configuration for `prefix`, with a fresh [`Stop`].
    pub fn new(prefix: impl Into<String>) -> Self {
        Self { prefix: prefix.into(), busy_poll: false, stop: Stop::new() }
    }

    /// The prefix from `SELFORG_PREFIX`, else `default_prefix`; blocking.
    pub fn from_env(default_prefix: &str) -> Self {
        Self::new(prefix::prefix_from_env_or(default_prefix))
    }

    /// Sets [`BusConfig::busy_poll`].
    pub fn with_busy_poll(mut self, busy_poll: bool) -> Self {
        self.busy_poll = busy_poll;
        self
    }

    /// Sets [`BusConfig::stop`]: the bus opened with this configuration ends its loops when
    /// `stop` is requested.
    pub fn with_stop(mut self, stop: Stop) -> Self {
        self.stop = stop;
        self
    }
}

impl Default for BusConfig {
    fn default() -> Self {
        Self::new(prefix::DEFAULT_PREFIX)
    }
}

/// A process's connection to the bus: an iceoryx2 node named after the process, under the
/// configured prefix. Drop it (after its ports) to leave the bus cleanly.
pub struct Bus {
    waitset: WaitSet<ipc::Service>,
    waiter_active: Cell<bool>,
    node: Node<ipc::Service>,
    config: Config,
    prefix: String,
    process: String,
    busy_poll: bool,
    stop: Stop,
    cleanup: CleanupReport,
    /// Interval ticks of this process's waiters that found a sample waiting (see
    /// [`Bus::tick_found_data`]).
    pub(crate) tick_found_data: Cell<u64>,
}

impl Bus {
    /// Joins the bus of `cfg.prefix` as `process_name` (e.g. `"estimator"`).
    ///
    /// First removes what dead processes of the prefix left behind (a SIGKILLed publisher
    /// would otherwise keep its single-publisher slot) and logs how many it cleaned; then
    /// installs the SIGINT/SIGTERM handling behind [`stop_requested`](crate::stop_requested)
    /// and creates the node. iceoryx2's own log level is set to `Error`
    /// unless `IOX2_LOG_LEVEL` says otherwise.
    pub fn open(cfg: impl Borrow<BusConfig>, process_name: &str) -> Result<Bus, BusError> {
        let cfg = cfg.borrow();
        let config = prefix::iceoryx2_config(&cfg.prefix)?;
        let name = NodeName::new(process_name)
            .map_err(|e| BusError::InvalidProcessName { value: process_name.to_string(), source: e.into() })?;

        let cleanup = prefix::cleanup_dead_nodes_with(&config, &cfg.prefix)?;
        if cleanup.removed > 0 || cleanup.failed > 0 {
            eprintln!(
                "{process_name}: removed the stale resources of {} dead process(es) under \
                 prefix '{}'{}",
                cleanup.removed,
                cfg.prefix,
                if cleanup.failed > 0 { format!(" ({} could not be cleaned)", cleanup.failed) } else { String::new() }
            );
        }

        // Before the node: a SIGINT during its creation must not leave a half-made node behind.
        stop::install_signal_handler();
        let node = NodeBuilder::new().name(&name).config(&config).create::<ipc::Service>().map_err(|e| {
            BusError::NodeCreation { process: process_name.to_string(), prefix: cfg.prefix.clone(), source: e.into() }
        })?;
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| BusError::WaitSetCreation { process: process_name.to_string(), source: e.into() })?;

        Ok(Bus {
            waitset,
            waiter_active: Cell::new(false),
            node,
            config,
            prefix: cfg.prefix.clone(),
            process: process_name.to_string(),
            busy_poll: cfg.busy_poll,
            stop: cfg.stop.clone(),
            cleanup,
            tick_found_data: Cell::new(0),
        })
    }

    /// Creates the sending end of `spec`: its publisher and the notifier of its event service.
    ///
    /// Fails with [`BusError::PublisherExists`] if the service already has its one publisher,
    /// and with [`BusError::IncompatiblePayload`] if the service exists with another payload
    /// type or layout.
    pub fn publisher<T: Payload>(
        &self,
        spec: ServiceSpec<T>,
        backpressure: Backpressure,
    ) -> Result<Sender<T>, BusError> {
        let pubsub = self.open_pubsub(&spec)?;
        // The acknowledgement subscriber must exist before the data publisher, so that no
        // acknowledgement of the new publisher can be sent before anyone listens for it.
        let attach = match (backpressure, spec.attached_name) {
            (Backpressure::Block, Some(attached_name)) => {
                let factory = self.open_ack_service(&spec, attached_name)?;
                let acks = factory.subscriber_builder().buffer_size(ACK_BUFFER).create().map_err(|e| match e {
                    SubscriberCreateError::ExceedsMaxSupportedSubscribers => self.publisher_exists(&spec),
                    e => self.port_error("subscriber", attached_name, e),
                })?;
                Some(AttachWait { acks, _factory: factory, pending: Vec::new() })
            }
            _ => None,
        };

        let retries = Arc::new(AtomicU64::new(0));
        let builder = pubsub.publisher_builder();
        let builder = match backpressure {
            Backpressure::Block => builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(blocking_handler(retries.clone(), self.stop.clone())),
            Backpressure::Discard => builder.backpressure_strategy(BackpressureStrategy::DiscardData),
        };
        let publisher = builder.create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => self.publisher_exists(&spec),
            e => self.port_error("publisher", spec.name, e),
        })?;

        let event = self.open_event(&spec, spec.event_name)?;
        let notifier = event.notifier_builder().create().map_err(|e| match e {
            NotifierCreateError::ExceedsMaxSupportedNotifiers => self.publisher_exists(&spec),
            e => self.port_error("notifier", spec.event_name, e),
        })?;
        let batch_event = match spec.batch_event_name {
            Some(name) => Some(self.open_event(&spec, name)?),
            None => None,
        };
        let batch = match &batch_event {
            Some(factory) => {
                let name = spec.batch_event_name.unwrap_or(spec.event_name);
                let batch_notifier = factory.notifier_builder().create().map_err(|e| match e {
                    NotifierCreateError::ExceedsMaxSupportedNotifiers => self.publisher_exists(&spec),
                    e => self.port_error("notifier", name, e),
                })?;
                Some((batch_notifier, spec.batch_every))
            }
            None => None,
        };

        // Subscribers that registered before the publisher may not have opened their end of
        // the connection; they are the ones the first send waits for. Those of this very node
        // are left out: they may live in the same thread and could never answer.
        let attach = attach.map(|mut wait| {
            use iceoryx2::service::port_factory::PortFactory as _;
            let own_node = *self.node.id();
            pubsub.dynamic_config().list_subscribers(|details| {
                if details.node_id != own_node {
                    wait.pending.push(details.subscriber_id.value());
                }
                iceoryx2::prelude::CallbackProgression::Continue
            });
            wait
        });

        Ok(Sender {
            attach_pending: Cell::new(attach.is_some()),
            attach: RefCell::new(attach),
            service: spec.name,
            publisher,
            wakeups: Wakeups::new(spec.name, notifier, batch),
            pubsub,
            _event: event,
            _batch_event: batch_event,
            history: spec.history_size > 0,
            subscribers_seen: Cell::new(0),
            sent: Cell::new(0),
            undelivered: Cell::new(0),
            retries,
            stop: self.stop.clone(),
        })
    }

    /// Creates the receiving end of `spec`, woken on every sample: its subscriber (buffer and
    /// history as in the spec) and the listener of its event service.
    pub fn subscriber<T: Payload>(&self, spec: ServiceSpec<T>) -> Result<Receiver<T>, BusError> {
        self.subscriber_with(spec, Wake::EverySample)
    }

    /// Creates the receiving end of `spec`, woken as `wake` says: on every sample (the listener
    /// of `<name>/event`) or once per batch (the listener of `<name>/batch`; services without a
    /// batch event fall back to every sample).
    pub fn subscriber_with<T: Payload>(&self, spec: ServiceSpec<T>, wake: Wake) -> Result<Receiver<T>, BusError> {
        let pubsub = self.open_pubsub(&spec)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(spec.subscriber_buffer_size)
            .history_request(spec.subscriber_history_request())
            .create()
            .map_err(|e| match e {
                SubscriberCreateError::ExceedsMaxSupportedSubscribers => BusError::TooManySubscribers {
                    service: spec.name.to_string(),
                    prefix: self.prefix.clone(),
                    max: spec.max_subscribers,
                },
                e => self.port_error("subscriber", spec.name, e),
            })?;

        let (wake, event_name) = match (wake, spec.batch_event_name) {
            (Wake::Batch, Some(batch_name)) => (Wake::Batch, batch_name),
            _ => (Wake::EverySample, spec.event_name),
        };
        let event = self.open_event(&spec, event_name)?;
        let listener = event.listener_builder().create().map_err(|e| match e {
            ListenerCreateError::ExceedsMaxSupportedListeners => BusError::TooManySubscribers {
                service: event_name.to_string(),
                prefix: self.prefix.clone(),
                max: spec.max_subscribers,
            },
            e => self.port_error("listener", event_name, e),
        })?;

        let ack = match spec.attached_name {
            Some(attached_name) => {
                let factory = self.open_ack_service(&spec, attached_name)?;
                let publisher = factory.publisher_builder().create().map_err(|e| match e {
                    PublisherCreateError::ExceedsMaxSupportedPublishers => BusError::TooManySubscribers {
                        service: spec.name.to_string(),
                        prefix: self.prefix.clone(),
                        max: spec.max_subscribers,
                    },
                    e => self.port_error("publisher", attached_name, e),
                })?;
                Some(AckSender { publisher, _factory: factory, publishers_seen: Cell::new(0) })
            }
            None => None,
        };

        Ok(Receiver {
            ack,
            service: spec.name,
            subscriber,
            listener,
            wake,
            pubsub,
            _event: event,
            received: Cell::new(0),
            peeked: Cell::new(None),
        })
    }

    /// A [`Waiter`] on `receivers`. One waiter may exist per bus at a time.
    pub fn waiter<'a>(&'a self, receivers: &[&'a dyn Wakeable]) -> Result<Waiter<'a>, BusError> {
        if self.waiter_active.replace(true) {
            return Err(BusError::WaiterInUse { process: self.process.clone() });
        }
        Waiter::new(self, &self.waitset, receivers).inspect_err(|_| self.release_waiter())
    }

    pub(crate) fn release_waiter(&self) {
        self.waiter_active.set(false);
    }

    /// The prefix this bus runs under.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The process (node) name given to [`Bus::open`].
    pub fn process_name(&self) -> &str {
        &self.process
    }

    /// Whether waiters spin instead of blocking.
    pub fn busy_poll(&self) -> bool {
        self.busy_poll
    }

    /// How often an interval tick of this process's waiters found a sample that had been waiting
    /// longer than [`TICK_FOUND_DATA_AGE`](crate::TICK_FOUND_DATA_AGE) without a wake-up: a lost
    /// wake-up. 0 in a fault-free run (a stopped or killed sender can leave a batch un-notified).
    /// Every process writes it as `tick_found_data` into `DIR/stats/NAME.json`.
    pub fn tick_found_data(&self) -> u64 {
        self.tick_found_data.get()
    }

    /// What [`Bus::open`] cleaned up after dead processes of the prefix.
    pub fn cleanup_report(&self) -> CleanupReport {
        self.cleanup
    }

    /// True once this bus's [`Stop`] was requested or the process got SIGINT/SIGTERM (or
    /// [`request_stop`](crate::request_stop)): [`Stop::is_requested`].
    pub fn stop_requested(&self) -> bool {
        self.stop.is_requested()
    }

    /// This bus's stop handle (the one of its [`BusConfig`]).
    pub fn stop(&self) -> &Stop {
        &self.stop
    }

    fn open_pubsub<T: Payload>(
        &self,
        spec: &ServiceSpec<T>,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, T, ()>, BusError> {
        let name = self.service_name(spec.name)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .history_size(spec.history_size)
            .subscriber_max_buffer_size(spec.subscriber_max_buffer_size())
            .enable_safe_overflow(spec.safe_overflow)
            .max_publishers(spec.max_publishers)
            .max_subscribers(spec.max_subscribers)
            .open_or_create()
            .map_err(|e| self.pubsub_error(spec, &name, e))
    }

    /// The acknowledgement service of a lossless service: many receivers publish, the one
    /// blocking sender subscribes.
    fn open_ack_service<T>(
        &self,
        spec: &ServiceSpec<T>,
        attached_name: &'static str,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, AttachAck, ()>, BusError> {
        let name = self.service_name(attached_name)?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<AttachAck>()
            .history_size(0)
            .subscriber_max_buffer_size(ACK_BUFFER)
            .enable_safe_overflow(true)
            .max_publishers(spec.max_subscribers)
            .max_subscribers(spec.max_publishers)
            .open_or_create()
            .map_err(|e| BusError::OpenService {
                service: attached_name.to_string(),
                prefix: self.prefix.clone(),
                source: e.into(),
            })
    }

    fn open_event<T>(
        &self,
        spec: &ServiceSpec<T>,
        event_name: &'static str,
    ) -> Result<event::PortFactory<ipc::Service>, BusError> {
        let name = self.service_name(event_name)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(spec.max_publishers)
            .max_listeners(spec.max_subscribers)
            .open_or_create()
            .map_err(|e| match e {
                EventOpenOrCreateError::EventOpenError(open) => self.settings_error(spec, event_name, open),
                e => BusError::OpenService {
                    service: event_name.to_string(),
                    prefix: self.prefix.clone(),
                    source: e.into(),
                },
            })
    }

    fn service_name(&self, name: &str) -> Result<ServiceName, BusError> {
        ServiceName::new(name).map_err(|e| BusError::InvalidServiceName { service: name.to_string(), source: e.into() })
    }

    fn pubsub_error<T: Payload>(
        &self,
        spec: &ServiceSpec<T>,
        name: &ServiceName,
        e: PublishSubscribeOpenOrCreateError,
    ) -> BusError {
        use PublishSubscribeOpenError as Open;
        match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(Open::IncompatibleTypes) => {
                BusError::IncompatiblePayload {
                    service: spec.name.to_string(),
                    // SAFETY: `type_name` is unsafe to implement, not to call.
                    expected: format!("{}, {} bytes", unsafe { <T as ZeroCopySend>::type_name() }, size_of::<T>()),
                    found: self.existing_payload(name),
                    source: e.into(),
                }
            }
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                Open::IncompatibleOverflowBehavior
                | Open::IncompatibleAttributes
                | Open::DoesNotSupportRequestedMinBufferSize
                | Open::DoesNotSupportRequestedMinHistorySize
                | Open::DoesNotSupportRequestedMinSubscriberBorrowedSamples
                | Open::DoesNotSupportRequestedAmountOfPublishers
                | Open::DoesNotSupportRequestedAmountOfSubscribers
                | Open::DoesNotSupportRequestedAmountOfNodes,
            ) => self.settings_error(spec, spec.name, e),
            e => {
                BusError::OpenService { service: spec.name.to_string(), prefix: self.prefix.clone(), source: e.into() }
            }
        }
    }

    /// The payload type of an existing publish-subscribe service, read from its static config.
    fn existing_payload(&self, name: &ServiceName) -> String {
        match ipc::Service::details(name, &self.config, MessagingPattern::PublishSubscribe) {
            Ok(Some(details)) => {
                let payload = &details.static_details.publish_subscribe().message_type_details().payload;
                format!("{}, {} bytes, alignment {}", payload.type_name(), payload.size(), payload.alignment())
            }
            Ok(None) => "a service that has disappeared since".to_string(),
            Err(e) => format!("a type that cannot be read ({e:?})"),
        }
    }

    fn settings_error<T>(&self, spec: &ServiceSpec<T>, service: &str, e: impl Into<Iceoryx2Error>) -> BusError {
        BusError::IncompatibleSettings {
            service: service.to_string(),
            prefix: self.prefix.clone(),
            requested: format!(
                "history {}, buffer {}, safe overflow {}, {} publisher(s), {} subscriber(s)",
                spec.history_size,
                spec.subscriber_buffer_size,
                if spec.safe_overflow { "on" } else { "off" },
                spec.max_publishers,
                spec.max_subscribers
            ),
            source: e.into(),
        }
    }

    fn publisher_exists<T>(&self, spec: &ServiceSpec<T>) -> BusError {
        BusError::PublisherExists {
            service: spec.name.to_string(),
            process: spec.publisher_process.to_string(),
            prefix: self.prefix.clone(),
        }
    }

    fn port_error(&self, port: &'static str, service: &str, e: impl Into<Iceoryx2Error>) -> BusError {
        BusError::CreatePort { port, service: service.to_string(), prefix: self.prefix.clone(), source: e.into() }
    }
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("prefix", &self.prefix)
            .field("process", &self.process)
            .field("busy_poll", &self.busy_poll)
            .field("cleanup", &self.cleanup)
            .finish_non_exhaustive()
    }
}
