//! The error type of the bus API. Every variant names the prefix, service or process it is
//! about, and carries iceoryx2's own error (as text) where there is one.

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
    #[error("invalid process name {value:?} for an iceoryx2 node: {cause}")]
    InvalidProcessName {
        /// The rejected name.
        value: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node '{process}' under prefix '{prefix}': {cause}")]
    NodeCreation {
        /// Process (node) name.
        process: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// The nodes of the prefix could not be listed (to find dead ones).
    #[error("cannot list the iceoryx2 nodes under prefix '{prefix}': {cause}")]
    NodeList {
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// A service name in a [`ServiceSpec`](crate::ServiceSpec) is not a valid iceoryx2 name.
    #[error("invalid service name '{service}': {cause}")]
    InvalidServiceName {
        /// The rejected name.
        service: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// The service exists with another payload type name, size or alignment: the two processes
    /// were built against different versions of the contract.
    #[error(
        "service '{service}' exists with an incompatible payload type (expected {expected}; \
         found {found}): {cause}"
    )]
    IncompatiblePayload {
        /// Service name.
        service: String,
        /// Type name and size this process uses, e.g. `selforg.RawSample.v1, 120 bytes`.
        expected: String,
        /// What the existing service carries, as far as it could be read.
        found: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// The service exists with settings (history, buffer, overflow, port limits) that do not
    /// satisfy this process's [`ServiceSpec`](crate::ServiceSpec).
    #[error(
        "service '{service}' exists under prefix '{prefix}' with settings incompatible with \
         this process's ({requested}): {cause}"
    )]
    IncompatibleSettings {
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// The settings this process asked for.
        requested: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// Any other failure to open or create a service.
    #[error("cannot open or create service '{service}' under prefix '{prefix}': {cause}")]
    OpenService {
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        cause: String,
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
    #[error("cannot create a {port} for '{service}' under prefix '{prefix}': {cause}")]
    CreatePort {
        /// "publisher", "subscriber", "notifier" or "listener".
        port: &'static str,
        /// Service name.
        service: String,
        /// Bus prefix.
        prefix: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// Loaning or sending a sample, or notifying the listeners, failed.
    #[error("cannot send on '{service}': {cause}")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        cause: String,
    },

    /// Receiving a sample or consuming notifications failed.
    #[error("cannot receive from '{service}': {cause}")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        cause: String,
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

    /// The iceoryx2 WaitSet failed.
    #[error("waiting for notifications failed: {cause}")]
    Wait {
        /// iceoryx2's error.
        cause: String,
    },
}
