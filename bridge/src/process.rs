//! `bridge run`: the bridge process. [`run`] reads as its steps: the zenoh link ([`open_link`]), the
//! subscriptions to the peer ([`Subscriptions`]), the inbound thread ([`crate::inbound`]), the exported
//! services ([`crate::outbound`]), this host's liveliness token and announcer, then the outbound loop
//! ([`OutboundLoop`]) until a stop, and the end ([`Running::shut_down`]): bye to the peer, the threads joined,
//! the last stats file.
//!
//! Its heartbeat (`DIR/status/bridge.beat`, started by `runtime::entry`) is beaten by the outbound loop's
//! waits and by each turn of that loop; the end is marked finishing (`runtime::heartbeat::finishing`).

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use protocol::{Bus, BusConfig, WaitOutcome, Wakeable};
use records::summary::BridgeIdentity;
use runtime::status::ConfigError;
use zenoh::Wait;
use zenoh::sample::SampleKind;

use crate::heads::Heads;
use crate::inbound::{self, End, Event};
use crate::kind::Kind;
use crate::link::{self, Keys, LinkConfig};
use crate::outbound::{self, Outlet};
use crate::stats::Stats;
use crate::{PROCESS, Shared};

/// What `bridge run` is told beyond the common options.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// This host's name (letters, digits, '-').
    pub host: String,
    /// The other host's name.
    pub peer: String,
    /// Name of the link: both hosts use the same.
    pub link: String,
    /// zenoh endpoints to listen on and to connect to (`tcp/ADDRESS:PORT`; empty strings are no endpoint).
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Services this host sends to the peer, and those it receives from the peer and publishes locally.
    pub export: Vec<Kind>,
    pub imports: Vec<Kind>,
    /// Local processes whose liveness the peer should see.
    pub announce_node: Vec<String>,
    /// Processes of the peer to stand for here with an iceoryx2 node of their name.
    pub mirror_node: Vec<String>,
    /// End when the peer's bridge says bye.
    pub exit_on_peer_bye: bool,
    /// zenoh link lease \[ms\].
    pub lease_ms: u64,
    /// Frames kept per exported service for the peer to fetch again (default: the larger of the service's
    /// subscriber buffer and 1024).
    pub replay_depth: Option<usize>,
}

impl BridgeConfig {
    /// Drops the empty endpoints (an empty variable is none) and checks what clap cannot.
    pub fn checked(mut self) -> Result<BridgeConfig, ConfigError> {
        self.listen.retain(|e| !e.is_empty());
        self.connect.retain(|e| !e.is_empty());
        for (what, value) in [("--host", &self.host), ("--peer", &self.peer), ("--link", &self.link)] {
            link::check_name("name", value).map_err(|e| ConfigError::Option(format!("{what}: {e}")))?;
        }
        if self.host == self.peer {
            return Err(ConfigError::Option(format!("--host and --peer are both '{}'", self.host)));
        }
        if let Some(k) = self.export.iter().find(|k| self.imports.contains(k)) {
            return Err(ConfigError::Option(format!(
                "--export {k} and --import {k}: a service has one publisher, on one host"
            )));
        }
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(ConfigError::Option("give --listen or --connect (or both): the peer must be reachable".into()));
        }
        if let Some(e) = self.listen.iter().chain(&self.connect).find(|e| !e.starts_with("tcp/")) {
            return Err(ConfigError::Option(format!("endpoint '{e}': this build speaks tcp only (tcp/ADDRESS:PORT)")));
        }
        if self.lease_ms < 100 {
            return Err(ConfigError::Option(format!("--lease-ms {}: at least 100", self.lease_ms)));
        }
        Ok(self)
    }
}

/// Who this bridge start is: what its frames, heads and token carry.
#[derive(Debug, Clone, Copy)]
struct Identity {
    instance: u64,
    clock_domain: u64,
    /// UTC ms.
    started_ms: u64,
}

/// Bridges under `prefix` until stopped (SIGINT/SIGTERM), or until the peer says bye with
/// `exit_on_peer_bye`; counters and histograms go to `run_dir`.
pub fn run(config: BridgeConfig, prefix: &str, run_dir: &Path) -> anyhow::Result<()> {
    let config = config.checked()?;
    let identity = Identity {
        started_ms: crate::realtime_ns() / 1_000_000,
        instance: crate::new_instance(),
        clock_domain: crate::clock_domain(),
    };
    let keys = Keys { link: config.link.clone() };
    let stats = Arc::new(Stats::new());
    let shared = Arc::new(Shared::default());
    // The node first: it installs the SIGINT/SIGTERM handling.
    let bus = Bus::open(BusConfig::new(prefix), PROCESS)?;
    let session = open_link(&config)?;
    runtime::log!(
        PROCESS,
        "host {} (instance {:016x}), peer {}, link {}: listen {:?}, connect {:?}, export {:?}, import {:?}",
        config.host,
        identity.instance,
        config.peer,
        config.link,
        config.listen,
        config.connect,
        config.export.iter().map(|k| k.short()).collect::<Vec<_>>(),
        config.imports.iter().map(|k| k.short()).collect::<Vec<_>>()
    );
    // Subscriptions before this host's token: when the peer sees the token, it may send.
    let (tx, rx) = mpsc::channel::<Event>();
    let subscriptions = Subscriptions::declare(&session, &keys, &config, tx)?;
    let inbound_cfg = inbound::InboundConfig {
        prefix: prefix.to_string(),
        run_dir: run_dir.to_path_buf(),
        keys: keys.clone(),
        peer: config.peer.clone(),
        imports: config.imports.clone(),
        mirror_nodes: config.mirror_node.clone(),
        exit_on_peer_bye: config.exit_on_peer_bye,
        clock_domain: identity.clock_domain,
        started_ms: identity.started_ms,
    };
    let inbound = spawn_inbound(inbound_cfg, session.clone(), rx, Arc::clone(&stats), Arc::clone(&shared))?;
    let origin = outbound::Origin { instance: identity.instance, clock_domain: identity.clock_domain };
    let outlets: Vec<Box<dyn Outlet>> = config
        .export
        .iter()
        .map(|&k| {
            let depth = config.replay_depth.unwrap_or(k.buffer().max(1024));
            outbound::open(&bus, &session, &keys, &config.host, k, depth, origin, Arc::clone(&stats))
        })
        .collect::<anyhow::Result<_>>()?;
    let token = session
        .liveliness()
        .declare_token(keys.alive(&config.host, identity.instance, identity.started_ms))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh liveliness token: {e}"))?;
    let announcer = crate::announce::start(
        prefix,
        config.announce_node.clone(),
        session.clone(),
        keys.clone(),
        config.host.clone(),
        Arc::clone(&shared),
    )?;
    // Ready: the two-host script starts the other host once this file exists.
    runtime::status::first_publication();
    let running = Running {
        stats_file: StatsFile { path: run_dir.join("stats").join("bridge.json"), identity },
        config,
        identity,
        keys,
        stats,
        shared,
        bus,
        session,
        subscriptions,
        inbound,
        outlets,
        token,
        announcer,
    };
    let outcome = OutboundLoop::new(&running).and_then(|mut l| l.run());
    running.shut_down(outcome)
}

/// The zenoh session of `config` (a bad endpoint or name is a configuration error).
fn open_link(config: &BridgeConfig) -> anyhow::Result<zenoh::Session> {
    link::open(&LinkConfig {
        listen: config.listen.clone(),
        connect: config.connect.clone(),
        lease_ms: config.lease_ms,
        retry_init_ms: 100,
        retry_max_ms: 500,
    })
    .map_err(|e| match e {
        link::LinkError::Config { .. } | link::LinkError::BadName { .. } => anyhow::Error::new(ConfigError::invalid(e)),
        e => e.into(),
    })
}

/// The subscriptions to the peer: its imported services, heads and bye, and its liveliness tokens; each
/// callback only pushes an [`Event`] to the inbound thread.
struct Subscriptions {
    data: Vec<zenoh::pubsub::Subscriber<()>>,
    liveliness: zenoh::pubsub::Subscriber<()>,
}

impl Subscriptions {
    fn declare(
        session: &zenoh::Session,
        keys: &Keys,
        config: &BridgeConfig,
        tx: mpsc::Sender<Event>,
    ) -> anyhow::Result<Subscriptions> {
        let mut data = Vec::new();
        for &kind in &config.imports {
            let tx = tx.clone();
            let key = keys.data(&config.peer, kind.short());
            data.push(
                session
                    .declare_subscriber(key.clone())
                    .callback(move |sample| {
                        let _ = tx.send(Event::Frame { kind, bytes: sample.payload().to_bytes().into_owned() });
                    })
                    .wait()
                    .map_err(|e| anyhow::anyhow!("zenoh subscriber {key}: {e}"))?,
            );
        }
        let heads_tx = tx.clone();
        data.push(
            session
                .declare_subscriber(keys.heads(&config.peer))
                .callback(move |sample| match Heads::decode(&sample.payload().try_to_string().unwrap_or_default()) {
                    Ok(heads) => {
                        let _ = heads_tx.send(Event::Heads(heads));
                    }
                    Err(e) => runtime::log!(PROCESS, "warning: {e}"),
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh subscriber heads: {e}"))?,
        );
        let bye_tx = tx.clone();
        data.push(
            session
                .declare_subscriber(keys.bye(&config.peer))
                .callback(move |_| {
                    let _ = bye_tx.send(Event::Bye);
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh subscriber bye: {e}"))?,
        );
        let (token_keys, peer) = (keys.clone(), config.peer.clone());
        let liveliness = session
            .liveliness()
            .declare_subscriber(keys.liveliness_of(&config.peer))
            .history(true)
            .callback(move |sample| {
                if let Some(token) = token_keys.parse_token(&peer, sample.key_expr().as_str()) {
                    let _ = tx.send(Event::Token { token, alive: sample.kind() == SampleKind::Put });
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh liveliness subscriber: {e}"))?;
        Ok(Subscriptions { data, liveliness })
    }
}

/// The inbound thread ([`inbound::run`]); a stop of the whole bridge when it ends.
fn spawn_inbound(
    cfg: inbound::InboundConfig,
    session: zenoh::Session,
    events: mpsc::Receiver<Event>,
    stats: Arc<Stats>,
    shared: Arc<Shared>,
) -> std::io::Result<JoinHandle<anyhow::Result<End>>> {
    std::thread::Builder::new().name("inbound".into()).spawn(move || {
        let end = inbound::run(cfg, session, events, stats, Arc::clone(&shared));
        shared.request_stop();
        end
    })
}

/// `DIR/stats/bridge.json`: the counters, and who wrote them.
struct StatsFile {
    path: PathBuf,
    identity: Identity,
}

impl StatsFile {
    /// Rewrites the file (a failure is logged: the bridge goes on).
    fn write(&self, stats: &Stats, config: &BridgeConfig, bus: &Bus) {
        let identity = BridgeIdentity {
            host: config.host.clone(),
            peer: config.peer.clone(),
            instance: format!("{:016x}", self.identity.instance),
            tick_found_data: bus.tick_found_data(),
        };
        if let Err(e) = std::fs::create_dir_all(self.path.parent().expect("stats dir"))
            .and_then(|()| runtime::save_checkpoint(&self.path, &stats.file(identity)).map_err(std::io::Error::other))
        {
            runtime::log!(PROCESS, "warning: {}: {e}", self.path.display());
        }
    }
}

/// Everything a running bridge holds, dropped in order by [`Running::shut_down`].
struct Running {
    config: BridgeConfig,
    identity: Identity,
    keys: Keys,
    stats: Arc<Stats>,
    shared: Arc<Shared>,
    stats_file: StatsFile,
    bus: Bus,
    session: zenoh::Session,
    subscriptions: Subscriptions,
    inbound: JoinHandle<anyhow::Result<End>>,
    outlets: Vec<Box<dyn Outlet>>,
    token: zenoh::liveliness::LivelinessToken,
    announcer: Option<JoinHandle<()>>,
}

impl Running {
    /// The end after the outbound loop's `outcome`: stops the threads, says bye (so a peer waiting for this
    /// host's run, `--exit-on-peer-bye`, ends too), joins them, writes the last stats, closes the session.
    fn shut_down(self, outcome: anyhow::Result<()>) -> anyhow::Result<()> {
        // Bounded end work from here: no stall for the beats it does not make.
        runtime::heartbeat::finishing();
        self.shared.request_stop();
        if let Err(e) = self.session.put(self.keys.bye(&self.config.host), "").wait() {
            runtime::log!(PROCESS, "warning: bye: {e}");
        }
        let end = self.inbound.join().map_err(|_| anyhow::anyhow!("the inbound thread panicked"))?;
        if let Some(a) = self.announcer {
            a.thread().unpark();
            let _ = a.join();
        }
        self.stats_file.write(&self.stats, &self.config, &self.bus);
        drop(self.token);
        drop(self.subscriptions.liveliness);
        drop(self.subscriptions.data);
        drop(self.outlets);
        let _ = self.session.close().wait();
        outcome?;
        match end? {
            End::PeerSaidBye => runtime::log!(PROCESS, "done: host {} ended its run", self.config.peer),
            End::Stopped => runtime::log!(PROCESS, "stopped"),
        }
        Ok(())
    }
}

/// The outbound side: drains the exported services into zenoh while the peer may take them, holds the
/// lossless ones back while it is absent, and every second puts the heads and rewrites the stats file.
struct OutboundLoop<'a> {
    running: &'a Running,
    waiter: protocol::Waiter<'a>,
    last_heads: Option<Instant>,
}

impl<'a> OutboundLoop<'a> {
    fn new(running: &'a Running) -> anyhow::Result<OutboundLoop<'a>> {
        let refs: Vec<&dyn Wakeable> = running.outlets.iter().map(|o| o.wakeable()).collect();
        let waiter = running.bus.waiter(&refs)?.with_interval(Duration::from_millis(250))?;
        Ok(OutboundLoop { running, waiter, last_heads: None })
    }

    /// Until a stop request.
    fn run(&mut self) -> anyhow::Result<()> {
        loop {
            runtime::heartbeat::beat();
            if self.running.shared.stop_requested() {
                return Ok(());
            }
            let held = self.drain()?;
            if self.last_heads.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                self.last_heads = Some(Instant::now());
                self.put_heads();
                let r = self.running;
                r.stats_file.write(&r.stats, &r.config, &r.bus);
            }
            if held {
                self.hold_back();
                continue;
            }
            if self.waiter.wait()? == WaitOutcome::Stop {
                return Ok(());
            }
        }
    }

    /// Drains every outlet the peer may take now; whether a lossless one holds samples for an absent peer.
    fn drain(&self) -> anyhow::Result<bool> {
        let present = self.running.shared.peer_present();
        let mut held = false;
        for outlet in &self.running.outlets {
            if outlet.kind().lossless() && !present {
                held |= outlet.has_pending()?;
                continue;
            }
            outlet.drain()?;
        }
        Ok(held)
    }

    /// The newest sequence number of every exported service, for the peer's safety net.
    fn put_heads(&self) {
        let r = self.running;
        let heads = Heads {
            instance: r.identity.instance,
            started_ms: r.identity.started_ms,
            newest: r.outlets.iter().map(|o| (o.kind(), o.newest())).collect(),
        };
        if let Err(e) = r.session.put(r.keys.heads(&r.config.host), heads.encode()).wait() {
            runtime::log!(PROCESS, "warning: heads: {e}");
        }
    }

    /// Counts a hold-back of every lossless outlet and waits (up to 100 ms) for the peer.
    fn hold_back(&self) {
        let r = self.running;
        for outlet in r.outlets.iter().filter(|o| o.kind().lossless()) {
            r.stats.of(outlet.kind()).held_back.fetch_add(1, Ordering::Relaxed);
        }
        r.shared.wait_for_peer(Duration::from_millis(100));
    }
}
