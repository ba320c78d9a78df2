//! The error type of the bus API. Every variant names the prefix, service or process it is
//! about, and keeps iceoryx2's own error as its [`source`](std::error::Error::source) where
//! there is one (the messages do not repeat it: print the chain, e.g. anyhow's `{:#}`).

/// iceoryx2's error behind a [`BusError`]. iceoryx2 has one error type per call (node
/// creation, each port's creation, loan, send, receive, wait); all implement
/// `std::error::Error`, and no caller acts on which one it was.
pub type Iceoryx2Error = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Everything that can go wrong while opening the bus, creating ports, sending, receiving or
/// waiting.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The prefix given with `--prefix` or `SELFORG_PREFIX` cannot name iceoryx2's files.
    #[error("invalid prefix {value:?}: {reason}")]
    InvalidPrefix {
        /// The rejected prefix.
        value: String,
        /// Why it was rejected.
        reason: &'static str,
    },

    /// The process name cannot be used as an iceoryx2 node name.
    #[error("invalid process name {value:?} for an iceoryx2 node")]
    InvalidProcessName {
        /// The rejected name.
        value: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node '{process}' under prefix '{prefix}'")]
    NodeCreation {
        /// Process (node) name.
        process: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The nodes of the prefix could not be listed (to find dead ones).
    #[error("cannot list the iceoryx2 nodes under prefix '{prefix}'")]
    NodeList {
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The node counter of the prefix could not be removed ([`release_prefix`](crate::release_prefix)).
    #[error("cannot remove the node counter of prefix '{prefix}'")]
    NodeCounter {
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// A service name in a [`ServiceSpec`](crate::ServiceSpec) is not a valid iceoryx2 name.
    #[error("invalid service name '{service}'")]
    InvalidServiceName {
        /// The rejected name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The service exists with another payload type name, size or alignment: the two processes
    /// were built against different versions of the contract.
    #[error(
        "service '{service}' exists with an incompatible payload type (expected {expected}; \
         found {found})"
    )]
    IncompatiblePayload {
        /// Service name.
        service: String,
        /// Type name and size this process uses, e.g. `selforg.RawSample.v1, 120 bytes`.
        expected: String,
        /// What the existing service carries, as far as it could be read.
        found: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The service exists with settings (history, buffer, overflow, port limits) that do not
    /// satisfy this process's [`ServiceSpec`](crate::ServiceSpec).
    #[error(
        "service '{service}' exists under prefix '{prefix}' with settings incompatible with \
         this process's ({requested})"
    )]
    IncompatibleSettings {
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// The settings this process asked for.
        requested: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// Any other failure to open or create a service.
    #[error("cannot open or create service '{service}' under prefix '{prefix}'")]
    OpenService {
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The service already has its one publisher.
    #[error(
        "a publisher for '{service}' already exists (another {process} running under prefix \
         {prefix}?)"
    )]
    PublisherExists {
        /// Service name.
        service: String,
        /// The process expected to publish it.
        process: String,
        /// Bus prefix.
        prefix: String,
    },

    /// The service already has as many subscribers as it admits.
    #[error("service '{service}' under prefix '{prefix}' already has its {max} subscribers")]
    TooManySubscribers {
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// The limit.
        max: usize,
    },

    /// Any other failure to create a port.
    #[error("cannot create a {port} for '{service}' under prefix '{prefix}'")]
    CreatePort {
        /// "publisher", "subscriber", "notifier" or "listener".
        port: &'static str,
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// Loaning or sending a sample, or notifying the listeners, failed.
    #[error("cannot send on '{service}'")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// Notifying the listeners of a service failed.
    #[error("cannot send on '{service}': cannot notify the listeners")]
    Notify {
        /// Event service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// Receiving a sample, or acknowledging a new publisher, failed.
    #[error("cannot receive from '{service}'")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// Consuming the notifications of a listener failed.
    #[error("cannot receive from '{service}': cannot consume notifications")]
    ConsumeNotifications {
        /// Event service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The bus already has a live [`Waiter`](crate::Waiter); drop it before making another.
    #[error("the bus of '{process}' already has a Waiter; only one may exist at a time")]
    WaiterInUse {
        /// Process (node) name.
        process: String,
    },

    /// `wait` was called on a [`Waiter`](crate::Waiter) with no receiver, no interval and no
    /// timeout: it would sleep forever.
    #[error("the Waiter has no receiver, interval or timeout to wait for")]
    NothingToWaitFor,

    /// The iceoryx2 WaitSet of the bus could not be created.
    #[error("waiting for notifications failed: cannot create the WaitSet of '{process}'")]
    WaitSetCreation {
        /// Process (node) name.
        process: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// A listener could not be attached to the WaitSet.
    #[error("waiting for notifications failed: cannot attach the listener of '{service}'")]
    Attach {
        /// Event service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },

    /// The iceoryx2 WaitSet failed while waiting.
    #[error("waiting for notifications failed")]
    Wait {
        /// iceoryx2's error.
        #[source]
        source: Iceoryx2Error,
    },
}
