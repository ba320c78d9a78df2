//! zenoh → iceoryx2: the imported services, the peer's liveliness, the mirrored processes.
//!
//! One thread owns the local publishers. zenoh's callbacks only push [`Event`]s into a channel; the thread
//! blocks on it (and every [`TICK`] updates the publishers' connections, so that a subscriber that joins
//! late gets the history, and saves its counters).
//!
//! Per imported service the thread remembers the peer bridge's instance and the last sequence number it
//! published. A frame at or below it is a duplicate (dropped, counted); a frame beyond the next one means the
//! link lost some: the thread asks the peer's replay ring for the missing ones (`after=last;before=seq`),
//! publishes them in order, then the frame; what the ring no longer had is counted `lost`. When the peer's
//! liveliness token appears again after an outage, the thread asks for everything after its last one. A new
//! peer instance (or this bridge's first contact) starts with the service's history (the latest sample of
//! `estimate` and `mode`), as a late joiner on one host would.
//!
//! Mirrored processes: for each `--mirror-node NAME`, the thread holds an iceoryx2 node named NAME while the
//! peer host's token and the peer's `node/NAME` token both exist. Local processes that watch NAME's node (the
//! compensator watches `supervisor`) then see a dead link, a dead peer host or a dead remote process as a
//! dead upstream process.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{Node, NodeBuilder, NodeName, ipc};
use protocol::{Backpressure, Bus, Payload, Sender, Stamped, monotonic_ns};
use runtime::latency::LatencyHistogram;
use zenoh::Wait;
use zenoh::query::ConsolidationMode;

use crate::kind::Kind;
use crate::link::{Keys, REPLAY_TIMEOUT, Token};
use crate::ring::Range;
use crate::stats::{self, Stats};
use crate::wire;

/// How often the thread wakes up without events.
pub const TICK: Duration = Duration::from_millis(50);

/// What zenoh's callbacks hand to the thread.
#[derive(Debug)]
pub enum Event {
    Frame {
        kind: Kind,
        bytes: Vec<u8>,
    },
    Token {
        token: Token,
        alive: bool,
    },
    /// The peer's newest sequence number per service (every second; see [`crate::heads`]).
    Heads(crate::heads::Heads),
    Bye,
}

/// Everything the thread needs besides its channel.
pub struct InboundConfig {
    pub prefix: String,
    pub run_dir: std::path::PathBuf,
    pub keys: Keys,
    pub peer: String,
    pub imports: Vec<Kind>,
    pub mirror_nodes: Vec<String>,
    pub exit_on_peer_bye: bool,
    pub clock_domain: u64,
    /// This bridge's start, UTC ms.
    pub started_ms: u64,
}

/// Why the thread ended.
#[derive(Debug, PartialEq, Eq)]
pub enum End {
    Stopped,
    PeerSaidBye,
}

trait Inlet {
    fn kind(&self) -> Kind;
    fn instance(&self) -> Option<u64>;
    fn last(&self) -> u64;
    /// Handles one frame; `live` frames may trigger a replay query for a gap.
    fn on_frame(&mut self, bytes: &[u8], live: bool, cx: &Cx<'_>);
    fn update_connections(&self) -> anyhow::Result<()>;
    fn save_latency(&self, run_dir: &std::path::Path);
}

struct Cx<'a> {
    session: &'a zenoh::Session,
    keys: &'a Keys,
    peer: &'a str,
    stats: &'a Stats,
    clock_domain: u64,
    /// This bridge's start and the peer instance's (UTC ms, from its token or heads): a peer that started
    /// after this bridge sent nothing this bridge could have missed by joining late, so all of it is fetched.
    started_ms: u64,
    peer_started_ms: std::cell::Cell<Option<(u64, u64)>>,
}

impl Cx<'_> {
    /// Whether this bridge was there before the peer `instance` started (then it wants all the peer sent).
    fn was_first(&self, instance: u64) -> bool {
        self.peer_started_ms.get().is_some_and(|(i, ms)| i == instance && ms >= self.started_ms)
    }

    /// The catch-up on first contact with `instance`: everything if this bridge was first, else the history.
    fn join_range(&self, kind: Kind, instance: u64) -> Range {
        if self.was_first(instance) {
            Range::default()
        } else {
            Range { after: 0, before: None, latest: Some(kind.history()) }
        }
    }
}

struct Typed<T: Payload + Stamped> {
    kind: Kind,
    tx: Sender<T>,
    instance: Option<u64>,
    last: u64,
    link: LatencyHistogram,
    origin: LatencyHistogram,
}

impl<T: Payload + Stamped> Typed<T> {
    /// Asks the peer's ring for `range` and handles each reply in order.
    fn fetch(&mut self, range: Range, cx: &Cx<'_>) {
        for frame in fetch_frames(self.kind, range, cx) {
            self.on_frame(&frame, false, cx);
        }
    }

    fn publish(&mut self, value: T, meta: &wire::Meta, cx: &Cx<'_>) {
        if let Err(e) = self.tx.send(value) {
            runtime::log!(crate::PROCESS, "error: publishing {} locally: {e}", self.kind.service());
            return;
        }
        let now_mono = monotonic_ns();
        if meta.clock_domain == cx.clock_domain {
            self.link.record_since(meta.sent_mono_ns, now_mono);
            self.origin.record_since(value.sent_ns(), now_mono);
        } else {
            self.link.record_since(meta.sent_real_ns, crate::realtime_ns());
        }
        cx.stats.of(self.kind).published.fetch_add(1, Ordering::Relaxed);
        self.last = meta.seq;
    }
}

impl<T: Payload + Stamped> Inlet for Typed<T> {
    fn kind(&self) -> Kind {
        self.kind
    }

    fn instance(&self) -> Option<u64> {
        self.instance
    }

    fn last(&self) -> u64 {
        self.last
    }

    fn on_frame(&mut self, bytes: &[u8], live: bool, cx: &Cx<'_>) {
        let counters = cx.stats.of(self.kind);
        counters.received.fetch_add(1, Ordering::Relaxed);
        let decoded = wire::decode(bytes).map_err(|e| e.to_string()).and_then(|frame| {
            wire::payload::<T>(&frame, self.kind.service()).map(|v| (v, frame.meta)).map_err(|e| e.to_string())
        });
        let (value, meta) = match decoded {
            Ok(ok) => ok,
            Err(message) => {
                let n = counters.refused.load(Ordering::Relaxed);
                if n < 5 || n.is_multiple_of(1000) {
                    runtime::log!(
                        crate::PROCESS,
                        "error: frame from host {} on {} refused: {message}",
                        cx.peer,
                        self.kind.service()
                    );
                }
                cx.stats.refused(self.kind, message);
                return;
            }
        };
        if self.instance != Some(meta.instance) {
            if let Some(old) = self.instance {
                runtime::log!(
                    crate::PROCESS,
                    "{}: the bridge of host {} restarted (instance {old:016x} -> {:016x})",
                    self.kind.service(),
                    cx.peer,
                    meta.instance
                );
            }
            self.instance = Some(meta.instance);
            // Joining an instance that sent before: a live frame brings its history first (fetched as a gap
            // below), as a late joiner on one host gets; a replayed one is itself that history. What came
            // before is counted, not fetched.
            let history = if !live {
                0
            } else if cx.was_first(meta.instance) {
                u64::MAX
            } else {
                self.kind.history() as u64
            };
            self.last = (meta.seq - 1).saturating_sub(history);
            counters.skipped_at_join.fetch_add(self.last, Ordering::Relaxed);
        }
        if meta.seq <= self.last {
            counters.duplicates.fetch_add(1, Ordering::Relaxed);
            return;
        }
        if live && meta.seq > self.last + 1 {
            self.fetch(Range { after: self.last, before: Some(meta.seq), latest: None }, cx);
            if meta.seq <= self.last {
                counters.duplicates.fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        if meta.seq > self.last + 1 {
            let missing = meta.seq - self.last - 1;
            counters.lost.fetch_add(missing, Ordering::Relaxed);
            runtime::log!(
                crate::PROCESS,
                "error: {} samples of {} (seq {}..{}) are lost: the peer's replay ring no longer has them",
                missing,
                self.kind.service(),
                self.last + 1,
                meta.seq - 1
            );
        }
        self.publish(value, &meta, cx);
    }

    fn update_connections(&self) -> anyhow::Result<()> {
        Ok(self.tx.update_connections()?)
    }

    fn save_latency(&self, run_dir: &std::path::Path) {
        for (hist, path) in
            [(&self.link, stats::link_hdr(run_dir, self.kind)), (&self.origin, stats::origin_hdr(run_dir, self.kind))]
        {
            if hist.count() > 0
                && let Err(e) = std::fs::create_dir_all(stats::latency_dir(run_dir)).and_then(|()| hist.save(&path))
            {
                runtime::log!(crate::PROCESS, "warning: {}: {e}", path.display());
            }
        }
    }
}

fn open_inlet(bus: &Bus, kind: Kind) -> anyhow::Result<Box<dyn Inlet>> {
    crate::with_kind!(kind, |spec: T| {
        let tx = bus.publisher(spec, Backpressure::Block)?;
        Ok(Box::new(Typed::<T> {
            kind,
            tx,
            instance: None,
            last: 0,
            link: LatencyHistogram::new(),
            origin: LatencyHistogram::new(),
        }) as Box<dyn Inlet>)
    })
}

/// The peer's presence as the thread sees it, and the mirrored nodes it implies.
#[derive(Default)]
struct Presence {
    peer_instance: Option<u64>,
    absent_since: Option<Instant>,
    nodes: BTreeSet<String>,
    mirrored: BTreeMap<String, Node<ipc::Service>>,
}

/// Runs the inbound side until a stop request (or the peer's bye, with `exit_on_peer_bye`).
pub fn run(
    cfg: InboundConfig,
    session: zenoh::Session,
    events: mpsc::Receiver<Event>,
    stats: Arc<Stats>,
    shared: Arc<crate::Shared>,
) -> anyhow::Result<End> {
    let bus = Bus::open(protocol::BusConfig::new(cfg.prefix.clone()), crate::PROCESS)?;
    let iox_config = protocol::iceoryx2_config(&cfg.prefix)?;
    let inlets: Vec<Box<dyn Inlet>> =
        cfg.imports.iter().map(|k| open_inlet(&bus, *k)).collect::<anyhow::Result<_>>()?;
    let cx = Cx {
        session: &session,
        keys: &cfg.keys,
        peer: &cfg.peer,
        stats: &stats,
        clock_domain: cfg.clock_domain,
        started_ms: cfg.started_ms,
        peer_started_ms: std::cell::Cell::new(None),
    };
    let mut inbound =
        Inbound { cfg: &cfg, cx, shared: &shared, iox_config: &iox_config, inlets, presence: Presence::default() };
    let mut last_save = Instant::now();
    let end = loop {
        if shared.stop_requested() || bus.stop_requested() {
            break End::Stopped;
        }
        match events.recv_timeout(TICK) {
            Ok(event) => {
                if let Some(end) = inbound.on_event(event) {
                    break end;
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break End::Stopped,
        }
        for inlet in &inbound.inlets {
            inlet.update_connections()?;
        }
        if last_save.elapsed() >= Duration::from_secs(1) {
            last_save = Instant::now();
            inbound.save_latency();
        }
    };
    inbound.finish();
    Ok(end)
}

/// The inbound thread's state: the local publishers of the imported services and the peer's presence.
struct Inbound<'a> {
    cfg: &'a InboundConfig,
    cx: Cx<'a>,
    shared: &'a crate::Shared,
    iox_config: &'a iceoryx2::config::Config,
    inlets: Vec<Box<dyn Inlet>>,
    presence: Presence,
}

impl Inbound<'_> {
    /// Handles one event; `Some` when the thread ends.
    fn on_event(&mut self, event: Event) -> Option<End> {
        match event {
            Event::Frame { kind, bytes } => {
                if let Some(inlet) = self.inlets.iter_mut().find(|i| i.kind() == kind) {
                    inlet.on_frame(&bytes, true, &self.cx);
                }
            }
            Event::Token { token: Token::Alive { instance, started_ms }, alive } => {
                if alive {
                    self.peer_up(instance, started_ms);
                } else if self.presence.peer_instance == Some(instance) {
                    self.peer_gone();
                }
                self.update_mirrors();
            }
            Event::Token { token: Token::Node(name), alive } => {
                if alive {
                    self.presence.nodes.insert(name);
                } else {
                    self.presence.nodes.remove(&name);
                }
                self.update_mirrors();
            }
            Event::Heads(heads) => self.on_heads(&heads),
            Event::Bye => {
                runtime::log!(crate::PROCESS, "host {} said bye (its run ended)", self.cfg.peer);
                if self.cfg.exit_on_peer_bye {
                    return Some(End::PeerSaidBye);
                }
            }
        }
        None
    }

    /// The peer bridge `instance`'s token appeared: present, and every inlet catches up (after an outage
    /// everything since its last frame; from a new instance its history).
    fn peer_up(&mut self, instance: u64, started_ms: u64) {
        let cx = &self.cx;
        cx.peer_started_ms.set(Some((instance, started_ms)));
        cx.stats.peer_up.fetch_add(1, Ordering::Relaxed);
        if let Some(since) = self.presence.absent_since.take() {
            cx.stats.peer_absent_ns.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
        }
        runtime::log!(crate::PROCESS, "host {} is up (bridge instance {instance:016x})", self.cfg.peer);
        self.presence.peer_instance = Some(instance);
        self.shared.set_peer_present(true);
        for inlet in self.inlets.iter_mut() {
            let range = if inlet.instance() == Some(instance) {
                Range { after: inlet.last(), ..Range::default() }
            } else {
                cx.join_range(inlet.kind(), instance)
            };
            if range.latest != Some(0) {
                fetch_dyn(inlet.as_mut(), range, cx);
            }
        }
    }

    /// The present peer's token disappeared: the link is down or the host dead.
    fn peer_gone(&mut self) {
        self.cx.stats.peer_down.fetch_add(1, Ordering::Relaxed);
        runtime::log!(
            crate::PROCESS,
            "host {} is gone (its liveliness token disappeared: link down or host dead)",
            self.cfg.peer
        );
        self.presence.peer_instance = None;
        self.presence.absent_since = Some(Instant::now());
        self.shared.set_peer_present(false);
    }

    /// The safety net: whatever a live put did not bring (a put before this bridge's subscription was known to
    /// the peer, a frame lost as the session dropped) is fetched within a second of the peer's heads.
    fn on_heads(&mut self, heads: &crate::heads::Heads) {
        let cx = &self.cx;
        if cx.peer_started_ms.get().is_none_or(|(i, _)| i != heads.instance) {
            cx.peer_started_ms.set(Some((heads.instance, heads.started_ms)));
        }
        for (kind, newest) in &heads.newest {
            let Some(inlet) = self.inlets.iter_mut().find(|i| i.kind() == *kind) else { continue };
            let range = if inlet.instance() == Some(heads.instance) {
                (*newest > inlet.last()).then(|| Range { after: inlet.last(), ..Range::default() })
            } else {
                (*newest > 0).then(|| cx.join_range(*kind, heads.instance))
            };
            if let Some(range) = range.filter(|r| r.latest != Some(0)) {
                fetch_dyn(inlet.as_mut(), range, cx);
            }
        }
    }

    fn save_latency(&self) {
        for inlet in &self.inlets {
            inlet.save_latency(&self.cfg.run_dir);
        }
    }

    /// The thread's end: the last latency files, the absence so far, the mirrored nodes dropped.
    fn finish(mut self) {
        self.save_latency();
        if let Some(since) = self.presence.absent_since.take() {
            self.cx.stats.peer_absent_ns.fetch_add(since.elapsed().as_nanos() as u64, Ordering::Relaxed);
        }
        self.presence.mirrored.clear();
    }

    /// Holds a node per `--mirror-node` NAME while the peer host and its NAME are both alive.
    fn update_mirrors(&mut self) {
        let (cfg, presence) = (self.cfg, &mut self.presence);
        for name in &cfg.mirror_nodes {
            let wanted = presence.peer_instance.is_some() && presence.nodes.contains(name);
            let held = presence.mirrored.contains_key(name);
            if wanted && !held {
                let node = NodeName::new(name).map_err(|e| format!("{e:?}")).and_then(|n| {
                    NodeBuilder::new()
                        .name(&n)
                        .config(self.iox_config)
                        .create::<ipc::Service>()
                        .map_err(|e| format!("{e:?}"))
                });
                match node {
                    Ok(node) => {
                        runtime::log!(crate::PROCESS, "{name} of host {} is up: holding its node here", cfg.peer);
                        presence.mirrored.insert(name.clone(), node);
                    }
                    Err(e) => runtime::log!(
                        crate::PROCESS,
                        "error: cannot create the node '{name}' standing for host {}'s: {e}",
                        cfg.peer
                    ),
                }
            } else if !wanted && held {
                runtime::log!(
                    crate::PROCESS,
                    "{name} of host {} is down or unreachable: its node here is dropped",
                    cfg.peer
                );
                presence.mirrored.remove(name);
            }
        }
    }
}

/// The frames of `range` from the peer's replay ring of `kind`, in sequence order (empty if the query fails:
/// then the gap stays and is counted as lost).
fn fetch_frames(kind: Kind, range: Range, cx: &Cx<'_>) -> Vec<Vec<u8>> {
    let selector = format!("{}?{}", cx.keys.replay(cx.peer, kind.short()), range.to_parameters());
    let replies = match cx.session.get(&selector).consolidation(ConsolidationMode::None).timeout(REPLAY_TIMEOUT).wait()
    {
        Ok(r) => r,
        Err(e) => {
            runtime::log!(crate::PROCESS, "warning: replay query {selector}: {e}");
            return Vec::new();
        }
    };
    let mut frames: Vec<(u64, Vec<u8>)> = Vec::new();
    while let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes().into_owned();
                let seq = wire::decode(&bytes).map_or(0, |f| f.meta.seq);
                frames.push((seq, bytes));
            }
            Err(e) => {
                runtime::log!(
                    crate::PROCESS,
                    "warning: replay query {selector} answered: {:?}",
                    e.payload().try_to_string()
                )
            }
        }
    }
    frames.sort_by_key(|(s, _)| *s);
    cx.stats.of(kind).replayed_from_peer.fetch_add(frames.len() as u64, Ordering::Relaxed);
    frames.into_iter().map(|(_, f)| f).collect()
}

/// A catch-up through the trait object.
fn fetch_dyn(inlet: &mut dyn Inlet, range: Range, cx: &Cx<'_>) {
    for frame in fetch_frames(inlet.kind(), range, cx) {
        inlet.on_frame(&frame, false, cx);
    }
}
