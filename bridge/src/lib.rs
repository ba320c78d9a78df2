//! `bridge`: the same selforg pipeline on two hosts. Forwards chosen services between this host's iceoryx2
//! prefix and zenoh (peer mode, TCP, multicast scouting off), both directions as configured, and makes the
//! other host's liveness visible here as the liveness of the processes it runs.
//!
//! | module | what |
//! |---|---|
//! | [`wire`] | the versioned frame: header, payload type name, payload bytes; refusal of another type or layout |
//! | [`kind`] | the forwardable services and the local settings the bridge follows |
//! | [`ring`] | the replay ring per exported service (the bounded retry) |
//! | [`heads`] | the once-a-second newest sequence numbers (the safety net for frames no live put delivered) |
//! | [`link`] | the zenoh session and key expressions |
//! | [`outbound`] | iceoryx2 → zenoh |
//! | [`inbound`] | zenoh → iceoryx2, the peer's liveliness, the mirrored process nodes |
//! | [`announce`] | this host's processes as liveliness tokens |
//! | [`process`] | `bridge run`: the options, the link, the subscriptions, the threads, the outbound loop, the end |
//! | [`stats`] | counters and latency histograms |
//! | [`merge`] | `bridge merge`: where the bridge keeps its histograms, for `analysis::merge` (the other host's records and the bridges' numbers into `summary.json`) |

pub mod announce;
pub mod heads;
pub mod inbound;
pub mod kind;
pub mod link;
pub mod merge;
pub mod outbound;
pub mod process;
pub mod ring;
pub mod stats;
pub mod wire;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

/// The bridge's name: its node, its log prefix, its files in the run directory.
pub const PROCESS: &str = protocol::ProcessName::Bridge.as_str();

/// What the bridge's threads share: the stop flag and whether the peer host is present.
#[derive(Debug, Default)]
pub struct Shared {
    stop: AtomicBool,
    peer_present: Mutex<bool>,
    changed: Condvar,
}

impl Shared {
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::Acquire) || protocol::stop_requested()
    }

    /// Stops every thread of the bridge (the outbound waiter too, through `protocol::request_stop`).
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::Release);
        protocol::request_stop();
        self.changed.notify_all();
    }

    pub fn set_peer_present(&self, present: bool) {
        *self.peer_present.lock().expect("presence lock") = present;
        self.changed.notify_all();
    }

    pub fn peer_present(&self) -> bool {
        *self.peer_present.lock().expect("presence lock")
    }

    /// Blocks until the peer is present, a stop is requested, or `timeout` passed; returns whether present.
    pub fn wait_for_peer(&self, timeout: Duration) -> bool {
        let guard = self.peer_present.lock().expect("presence lock");
        let (guard, _) = self
            .changed
            .wait_timeout_while(guard, timeout, |present| !*present && !self.stop.load(Ordering::Acquire))
            .expect("presence lock");
        *guard
    }
}

/// `CLOCK_REALTIME` [ns] (one-way latency between machines whose clocks are synchronised).
pub fn realtime_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// A hash of this machine's boot id: two bridges with the same value share one `CLOCK_MONOTONIC`.
pub fn clock_domain() -> u64 {
    let id = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap_or_default();
    // FNV-1a: stable across builds (unlike std's hasher).
    id.trim().bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// A random 64-bit id for this bridge's start.
pub fn new_instance() -> u64 {
    let mut bytes = [0u8; 8];
    if std::fs::File::open("/dev/urandom").and_then(|mut f| std::io::Read::read_exact(&mut f, &mut bytes)).is_err() {
        bytes = (realtime_ns() ^ u64::from(std::process::id()).rotate_left(32)).to_le_bytes();
    }
    u64::from_le_bytes(bytes).max(1)
}
