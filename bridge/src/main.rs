//! `bridge run`: forwards services between this host's iceoryx2 prefix and zenoh (see the crate docs);
//! `bridge merge`: adds the other host's records and both bridges' numbers to a run's `summary.json`.
//! Errors are one line on stderr; the exit code is `runtime::status::Exit::for_error`'s (2 for a bad option or zenoh
//! setting, 1 for any other failure).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use anyhow::Context;
use bridge::inbound::{self, End, Event};
use bridge::kind::Kind;
use bridge::link::{self, Keys, LinkConfig};
use bridge::stats::Stats;
use bridge::{Shared, heads::Heads, outbound};
use clap::{Parser, Subcommand};
use protocol::{Bus, BusConfig, WaitOutcome, Wakeable};
use runtime::status::ConfigError;
use zenoh::Wait;
use zenoh::sample::SampleKind;

#[derive(Parser)]
#[command(name = "bridge", about = "Forwards selforg services between this host's iceoryx2 prefix and zenoh")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bridge until stopped (SIGINT/SIGTERM), or until the peer says bye with --exit-on-peer-bye.
    Run(Box<RunArgs>),
    /// Add the bridges' counters and latency, and the other hosts' hops, to DIR/summary.json.
    Merge {
        /// This host's run directory (holds summary.json).
        #[arg(long)]
        run_dir: PathBuf,
        /// Another host's run directory, as NAME=DIR (repeatable); this host is --host.
        #[arg(long = "peer-run-dir", value_parser = parse_named_dir)]
        peers: Vec<(String, PathBuf)>,
        /// This host's name.
        #[arg(long)]
        host: String,
    },
}

#[derive(clap::Args)]
struct RunArgs {
    #[command(flatten)]
    common: runtime::ProcessArgs,
    /// This host's name (letters, digits, '-').
    #[arg(long, env = "SELFORG_BRIDGE_HOST")]
    host: String,
    /// The other host's name.
    #[arg(long, env = "SELFORG_BRIDGE_PEER")]
    peer: String,
    /// Name of the link: both hosts use the same; it keeps separate pairs apart on one zenoh network.
    #[arg(long, env = "SELFORG_BRIDGE_LINK", default_value = "selforg")]
    link: String,
    /// zenoh endpoint to listen on, e.g. tcp/10.0.0.2:7447 (repeatable; the variable takes a comma list).
    #[arg(long, env = "SELFORG_BRIDGE_LISTEN", value_delimiter = ',')]
    listen: Vec<String>,
    /// zenoh endpoint of the peer to connect to, e.g. tcp/10.0.0.2:7447 (repeatable; a comma list).
    #[arg(long, env = "SELFORG_BRIDGE_CONNECT", value_delimiter = ',')]
    connect: Vec<String>,
    /// A service this host sends to the peer: raw, truth, estimate, mode, nav (repeatable).
    #[arg(long, value_parser = parse_kind)]
    export: Vec<Kind>,
    /// A service this host receives from the peer and publishes locally (repeatable).
    #[arg(long = "import", value_parser = parse_kind)]
    imports: Vec<Kind>,
    /// A local process whose liveness the peer should see (repeatable).
    #[arg(long)]
    announce_node: Vec<String>,
    /// A process of the peer to stand for here with an iceoryx2 node of its name while it and the link are
    /// alive (repeatable).
    #[arg(long)]
    mirror_node: Vec<String>,
    /// End (exit 0) when the peer's bridge says bye (its run is over).
    #[arg(long)]
    exit_on_peer_bye: bool,
    /// zenoh link lease [ms]: a link silent this long is dead (keep-alives every lease/4).
    #[arg(long, env = "SELFORG_BRIDGE_LEASE_MS", default_value_t = 1000)]
    lease_ms: u64,
    /// Frames kept per exported service for the peer to fetch again (default: the larger of the service's
    /// subscriber buffer and 1024).
    #[arg(long)]
    replay_depth: Option<usize>,
}

fn parse_kind(s: &str) -> Result<Kind, String> {
    s.parse()
}

fn parse_named_dir(s: &str) -> Result<(String, PathBuf), String> {
    let (name, dir) = s.split_once('=').ok_or_else(|| format!("'{s}': expected NAME=DIR"))?;
    Ok((name.to_string(), PathBuf::from(dir)))
}

/// The options clap cannot check.
fn check(args: &RunArgs) -> Result<(), ConfigError> {
    for (what, value) in [("--host", &args.host), ("--peer", &args.peer), ("--link", &args.link)] {
        link::check_name("name", value).map_err(|e| ConfigError::Option(format!("{what}: {e}")))?;
    }
    if args.host == args.peer {
        return Err(ConfigError::Option(format!("--host and --peer are both '{}'", args.host)));
    }
    if let Some(k) = args.export.iter().find(|k| args.imports.contains(k)) {
        return Err(ConfigError::Option(format!(
            "--export {k} and --import {k}: a service has one publisher, on one host"
        )));
    }
    if args.listen.is_empty() && args.connect.is_empty() {
        return Err(ConfigError::Option("give --listen or --connect (or both): the peer must be reachable".into()));
    }
    for e in args.listen.iter().chain(&args.connect) {
        if !e.starts_with("tcp/") {
            return Err(ConfigError::Option(format!("endpoint '{e}': this build speaks tcp only (tcp/ADDRESS:PORT)")));
        }
    }
    if args.lease_ms < 100 {
        return Err(ConfigError::Option(format!("--lease-ms {}: at least 100", args.lease_ms)));
    }
    Ok(())
}

fn run_bridge(mut args: RunArgs) -> anyhow::Result<()> {
    runtime::status::init(&args.common.run_dir, "bridge");
    // An empty variable (SELFORG_BRIDGE_CONNECT="") is no endpoint.
    args.listen.retain(|e| !e.is_empty());
    args.connect.retain(|e| !e.is_empty());
    check(&args)?;
    let started_ms = bridge::realtime_ns() / 1_000_000;
    let instance = bridge::new_instance();
    let clock_domain = bridge::clock_domain();
    let keys = Keys { link: args.link.clone() };
    let stats = Arc::new(Stats::new());
    let shared = Arc::new(Shared::default());
    // The node first: it installs the SIGINT/SIGTERM handling.
    let bus = Bus::open(BusConfig::new(args.common.prefix.clone()), "bridge")?;
    let session = link::open(&LinkConfig {
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        lease_ms: args.lease_ms,
        retry_init_ms: 100,
        retry_max_ms: 500,
    })
    .map_err(|e| match e {
        link::LinkError::Config { .. } | link::LinkError::BadName { .. } => anyhow::Error::new(ConfigError::invalid(e)),
        e => e.into(),
    })?;
    runtime::log!(
        "bridge",
        "host {} (instance {instance:016x}), peer {}, link {}: listen {:?}, connect {:?}, export {:?}, import {:?}",
        args.host,
        args.peer,
        args.link,
        args.listen,
        args.connect,
        args.export.iter().map(|k| k.short()).collect::<Vec<_>>(),
        args.imports.iter().map(|k| k.short()).collect::<Vec<_>>()
    );

    // Subscriptions before this host's token: when the peer sees the token, it may send.
    let (tx, rx) = mpsc::channel::<Event>();
    let mut subscribers = Vec::new();
    for &kind in &args.imports {
        let tx = tx.clone();
        let key = keys.data(&args.peer, kind.short());
        subscribers.push(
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
    subscribers.push(
        session
            .declare_subscriber(keys.heads(&args.peer))
            .callback(move |sample| match Heads::decode(&sample.payload().try_to_string().unwrap_or_default()) {
                Ok(heads) => {
                    let _ = heads_tx.send(Event::Heads(heads));
                }
                Err(e) => runtime::log!("bridge", "warning: {e}"),
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh subscriber heads: {e}"))?,
    );
    let bye_tx = tx.clone();
    subscribers.push(
        session
            .declare_subscriber(keys.bye(&args.peer))
            .callback(move |_| {
                let _ = bye_tx.send(Event::Bye);
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh subscriber bye: {e}"))?,
    );
    let token_keys = keys.clone();
    let peer = args.peer.clone();
    let token_tx = tx;
    let liveliness = session
        .liveliness()
        .declare_subscriber(keys.liveliness_of(&args.peer))
        .history(true)
        .callback(move |sample| {
            if let Some(token) = token_keys.parse_token(&peer, sample.key_expr().as_str()) {
                let _ = token_tx.send(Event::Token { token, alive: sample.kind() == SampleKind::Put });
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh liveliness subscriber: {e}"))?;

    let inbound_cfg = inbound::InboundConfig {
        prefix: args.common.prefix.clone(),
        run_dir: args.common.run_dir.clone(),
        keys: keys.clone(),
        peer: args.peer.clone(),
        imports: args.imports.clone(),
        mirror_nodes: args.mirror_node.clone(),
        exit_on_peer_bye: args.exit_on_peer_bye,
        clock_domain,
        started_ms,
    };
    let inbound_thread = {
        let (session, stats, shared) = (session.clone(), Arc::clone(&stats), Arc::clone(&shared));
        std::thread::Builder::new().name("inbound".into()).spawn(move || {
            let end = inbound::run(inbound_cfg, session, rx, stats, Arc::clone(&shared));
            shared.request_stop();
            end
        })?
    };

    let origin = outbound::Origin { instance, clock_domain };
    let outlets: Vec<Box<dyn outbound::Outlet>> = args
        .export
        .iter()
        .map(|&k| {
            let depth = args.replay_depth.unwrap_or(k.buffer().max(1024));
            outbound::open(&bus, &session, &keys, &args.host, k, depth, origin, Arc::clone(&stats))
        })
        .collect::<anyhow::Result<_>>()?;
    let token = session
        .liveliness()
        .declare_token(keys.alive(&args.host, instance, started_ms))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh liveliness token: {e}"))?;
    let announcer = bridge::announce::start(
        &args.common.prefix,
        args.announce_node.clone(),
        session.clone(),
        keys.clone(),
        args.host.clone(),
        Arc::clone(&shared),
    )?;
    // Ready: the two-host script starts the other host once this file exists.
    runtime::status::first_publication();

    let stats_path = args.common.run_dir.join("stats").join("bridge.json");
    let write_stats = |stats: &Stats| {
        let extra = serde_json::json!({ "host": args.host, "peer": args.peer, "instance": format!("{instance:016x}"),
            "tick_found_data": bus.tick_found_data() });
        let text = serde_json::to_string_pretty(&stats.to_json(extra)).expect("json");
        if let Err(e) = std::fs::create_dir_all(stats_path.parent().expect("stats dir")).and_then(|()| {
            runtime::checkpoint::write_atomic(&stats_path, text.as_bytes()).map_err(std::io::Error::other)
        }) {
            runtime::log!("bridge", "warning: {}: {e}", stats_path.display());
        }
    };

    let outcome = (|| -> anyhow::Result<()> {
        let refs: Vec<&dyn Wakeable> = outlets.iter().map(|o| o.wakeable()).collect();
        let mut waiter = bus.waiter(&refs)?.with_interval(Duration::from_millis(250))?;
        let mut last_heads: Option<Instant> = None;
        loop {
            if shared.stop_requested() {
                return Ok(());
            }
            let present = shared.peer_present();
            let mut held = false;
            for outlet in &outlets {
                if outlet.kind().lossless() && !present {
                    held |= outlet.has_pending()?;
                    continue;
                }
                outlet.drain()?;
            }
            if last_heads.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                last_heads = Some(Instant::now());
                let heads =
                    Heads { instance, started_ms, newest: outlets.iter().map(|o| (o.kind(), o.newest())).collect() };
                if let Err(e) = session.put(keys.heads(&args.host), heads.encode()).wait() {
                    runtime::log!("bridge", "warning: heads: {e}");
                }
                write_stats(&stats);
            }
            if held {
                for outlet in outlets.iter().filter(|o| o.kind().lossless()) {
                    stats.of(outlet.kind()).held_back.fetch_add(1, Ordering::Relaxed);
                }
                shared.wait_for_peer(Duration::from_millis(100));
                continue;
            }
            if waiter.wait()? == WaitOutcome::Stop {
                return Ok(());
            }
        }
    })();
    shared.request_stop();
    // A clean end says bye, so a peer waiting for this host's run (--exit-on-peer-bye) ends too.
    if let Err(e) = session.put(keys.bye(&args.host), "").wait() {
        runtime::log!("bridge", "warning: bye: {e}");
    }
    let end = inbound_thread.join().map_err(|_| anyhow::anyhow!("the inbound thread panicked"))?;
    if let Some(a) = announcer {
        a.thread().unpark();
        let _ = a.join();
    }
    write_stats(&stats);
    drop(token);
    drop(liveliness);
    drop(subscribers);
    drop(outlets);
    let _ = session.close().wait();
    outcome?;
    match end? {
        End::PeerSaidBye => runtime::log!("bridge", "done: host {} ended its run", args.peer),
        End::Stopped => runtime::log!("bridge", "stopped"),
    }
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run(args) => run_bridge(*args),
        Command::Merge { run_dir, peers, host } => {
            let summary = bridge::merge::merge(&run_dir, &host, &peers).context("bridge merge")?;
            println!("{}", summary.display());
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    runtime::entry::finish("bridge", run(Cli::parse()))
}
