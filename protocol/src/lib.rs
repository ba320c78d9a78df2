//! The IPC contract of selforg: what the processes sensor-sim, estimator, supervisor,
//! compensator and recorder exchange over iceoryx2 0.10, and a small safe API to do it.
//!
//! # Layout
//!
//! | module | what lives there |
//! |---|---|
//! | [`payloads`] | the five `#[repr(C)]` payload types, their bit constants (the `mode` byte is `model::Mode::wire`), layout checks |
//! | [`services`] | the service names (the only place they are spelled) and each one's settings |
//! | [`process_name`] | [`ProcessName`]: the processes' names (node, publisher, log prefix, run-directory files) |
//! | [`screen`] | the screening of a raw sample before use, and the rejection reasons counted in the stats |
//! | `bus` | [`Bus`]/[`BusConfig`]: one iceoryx2 node per process under a prefix; port factory |
//! | `port` | [`Sender`] (publisher + notifiers), [`Receiver`] (subscriber + listener), [`Wake`], [`Backpressure`] |
//! | `wakeups` | the sender side of waking: per-sample and batch notifications, [`flush_batches_due_by`] |
//! | `waiter` | [`Waiter`]: block on several receivers (WaitSet) or busy-poll; the lost wake-up guard; stop handling |
//! | `stamp` | [`Stamped`]: each payload's send stamp |
//! | [`attach`] | the attach handshake of the lossless services and its [`AttachAck`](attach::AttachAck) |
//! | `stop` | [`Stop`] (per bus), [`stop_requested`] / [`request_stop`]: SIGINT, SIGTERM |
//! | `alive` | [`set_alive_hook`]: what waits call to prove the loop turns (a process's heartbeat) |
//! | `prefix` | prefix validation, [`prefix_from_env_or`], dead-node cleanup, [`shm_entries_for_prefix`] |
//! | `clock` | [`monotonic_ns`] |
//! | `error` | [`BusError`] |
//! | [`tool`] | what both bus tools share: the command line with `--prefix`, the error line, the exit status |
//! | `bin/selforg-bus` | a tool: `cleanup`, `entries`, `release` |
//! | `bin/selforg-bus-probe` | the probe roles the cross-process tests spawn (not part of the pipeline) |
//!
//! # Using it from a process
//!
//! ```no_run
//! use protocol::{Backpressure, Bus, BusConfig, WaitOutcome, services};
//! # fn main() -> Result<(), protocol::BusError> {
//! let bus = Bus::open(BusConfig::from_env("selforg"), "compensator")?;
//! let raw = bus.subscriber(services::RAW)?;
//! let estimates = bus.subscriber(services::ESTIMATE)?;
//! let nav = bus.publisher(services::NAV, Backpressure::Block)?;
//! let mut waiter = bus.waiter(&[&raw, &estimates])?;
//! while waiter.wait()? != WaitOutcome::Stop {
//!     estimates.drain(|e| { /* take e.compensation */ })?;
//!     while let Some(sample) = raw.try_recv()? {
//!         let mut out = protocol::payloads::NavSample::zeroed();
//!         out.seq = sample.seq;
//!         out.origin_ns = sample.origin_ns;
//!         out.published_ns = protocol::monotonic_ns();
//!         nav.send(out)?;
//!     }
//! }
//! # Ok(())
//! # }
//! ```
//!
//! Dropping the ports and the bus at the end of the loop leaves nothing behind in shared memory.
//!
//! # The protocol, for a process written without this crate
//!
//! The whole contract — the prefix, every service and its settings, the attach handshake ([`attach`]), the
//! rules of sending and waking that lose no wake-up ([`Waiter`]), the payload layouts field by field, stopping
//! and crashing — is `docs/protocol.md` at the repository root. In code, [`services`] (names and settings) and
//! [`payloads`] (layouts, checked at compile time) are its source of truth.

pub mod payloads;
pub mod process_name;
pub mod screen;
pub mod services;
pub mod tool;

mod alive;
pub mod attach;
mod bus;
mod clock;
mod error;
mod port;
mod prefix;
mod stamp;
mod stop;
mod waiter;
mod wakeups;

pub use alive::set_alive_hook;
pub use attach::ATTACH_TIMEOUT;
pub use bus::{Bus, BusConfig};
pub use clock::monotonic_ns;
pub use error::BusError;
pub use port::{BLOCK_SLEEP, BLOCK_YIELDS, Backpressure, Payload, Receiver, SendStats, Sender, Wake, Wakeable};
pub use prefix::{
    CleanupReport, DEFAULT_PREFIX, MAX_PREFIX_LEN, PREFIX_ENV, cleanup_dead_nodes, iceoryx2_config, prefix_from_env_or,
    release_prefix, shm_entries_for_prefix, validate_prefix,
};
pub use process_name::{ProcessName, UnknownProcess};
pub use services::ServiceSpec;
pub use stamp::Stamped;
pub use stop::{Stop, install_signal_handler, request_stop, stop_requested};
pub use waiter::{TICK_FOUND_DATA_AGE, WaitOutcome, Waiter};
pub use wakeups::flush_batches_due_by;
