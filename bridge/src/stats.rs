//! The bridge's counters (`DIR/stats/bridge.json`) and per-service latency histograms (`DIR/bridge/*.hdr`).
//!
//! Nothing is dropped silently: every frame refused, every duplicate, every sequence number a peer could not
//! replay any more and every wait of a lossless service for an absent peer is counted here.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use records::summary::{BridgeIdentity, BridgeStats, ServiceCounts};

use crate::kind::{ALL, Kind};

/// Counters of one service on one bridge.
#[derive(Debug, Default)]
pub struct ServiceCounters {
    /// Exported: samples taken from iceoryx2 and put on zenoh.
    pub sent: AtomicU64,
    /// Exported: frames served again to a peer's replay query.
    pub replayed_to_peer: AtomicU64,
    /// Exported: waits of a lossless service for an absent peer (the local publisher is held back meanwhile).
    pub held_back: AtomicU64,
    /// Imported: frames received (live and replayed).
    pub received: AtomicU64,
    /// Imported: frames received through a replay query.
    pub replayed_from_peer: AtomicU64,
    /// Imported: samples published into iceoryx2.
    pub published: AtomicU64,
    /// Imported: frames already published (a replay overlapping the live stream), dropped.
    pub duplicates: AtomicU64,
    /// Imported: sequence numbers the peer no longer had when asked (beyond its replay ring): lost.
    pub lost: AtomicU64,
    /// Imported: samples skipped when joining a peer instance that had sent more than the history before.
    pub skipped_at_join: AtomicU64,
    /// Imported: frames refused (bad frame, other wire version, other payload type or layout).
    pub refused: AtomicU64,
}

impl ServiceCounters {
    /// The counts now.
    pub fn snapshot(&self) -> ServiceCounts {
        let get = |v: &AtomicU64| v.load(Ordering::Relaxed);
        ServiceCounts {
            sent: get(&self.sent),
            replayed_to_peer: get(&self.replayed_to_peer),
            held_back: get(&self.held_back),
            received: get(&self.received),
            replayed_from_peer: get(&self.replayed_from_peer),
            published: get(&self.published),
            duplicates: get(&self.duplicates),
            lost: get(&self.lost),
            skipped_at_join: get(&self.skipped_at_join),
            refused: get(&self.refused),
        }
    }
}

/// All counters of a bridge, shared by its threads.
#[derive(Debug, Default)]
pub struct Stats {
    pub services: BTreeMap<Kind, ServiceCounters>,
    /// Times the peer host's liveliness token appeared / disappeared.
    pub peer_up: AtomicU64,
    pub peer_down: AtomicU64,
    /// Wall time the peer was absent after it was first seen [ns].
    pub peer_absent_ns: AtomicU64,
    /// The first refusal's message (the rest are counted).
    pub first_refusal: Mutex<Option<String>>,
}

impl Stats {
    pub fn new() -> Stats {
        Stats { services: ALL.into_iter().map(|k| (k, ServiceCounters::default())).collect(), ..Stats::default() }
    }

    pub fn of(&self, kind: Kind) -> &ServiceCounters {
        &self.services[&kind]
    }

    /// `stats/bridge.json` now (services with any traffic only), written by the bridge `identity`.
    pub fn file(&self, identity: BridgeIdentity) -> BridgeStats {
        let services = self
            .services
            .iter()
            .map(|(kind, c)| (kind.short().to_string(), c.snapshot()))
            .filter(|(_, counts)| *counts != ServiceCounts::default())
            .collect();
        BridgeStats {
            services,
            peer_up: self.peer_up.load(Ordering::Relaxed),
            peer_down: self.peer_down.load(Ordering::Relaxed),
            peer_absent_s: self.peer_absent_ns.load(Ordering::Relaxed) as f64 / 1e9,
            first_refusal: self.first_refusal.lock().expect("stats lock").clone(),
            max_rss_kib: runtime::resources::max_rss_kib(),
            identity,
        }
    }

    pub fn refused(&self, kind: Kind, message: String) {
        self.of(kind).refused.fetch_add(1, Ordering::Relaxed);
        let mut first = self.first_refusal.lock().expect("stats lock");
        if first.is_none() {
            *first = Some(message);
        }
    }
}

/// Where the bridge keeps its histograms: `DIR/bridge/`.
pub fn latency_dir(run_dir: &Path) -> PathBuf {
    run_dir.join(crate::PROCESS)
}

/// `DIR/bridge/link_<service>.hdr`: sending bridge took the sample from iceoryx2 → receiving bridge published
/// it into iceoryx2 (the zenoh hop, both bridges included).
pub fn link_hdr(run_dir: &Path, kind: Kind) -> PathBuf {
    latency_dir(run_dir).join(format!("link_{}.hdr", kind.short()))
}

/// `DIR/bridge/origin_<service>.hdr`: the payload's own send stamp on the other host → published here (the
/// remote local hop, the link and both bridges).
pub fn origin_hdr(run_dir: &Path, kind: Kind) -> PathBuf {
    latency_dir(run_dir).join(format!("origin_{}.hdr", kind.short()))
}
