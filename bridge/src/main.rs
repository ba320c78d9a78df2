//! `bridge run`: forwards services between this host's iceoryx2 prefix and zenoh (see the crate docs; the
//! process is [`bridge::process::run`], under `runtime::entry` like every pipeline process: status, heartbeat);
//! `bridge merge`: adds the other host's records and both bridges' numbers to a run's `summary.json`.
//! Errors are one line on stderr; the exit code is `runtime::status::Exit::for_error`'s (2 for a bad option or zenoh
//! setting, 1 for any other failure).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use bridge::kind::Kind;
use bridge::process::BridgeConfig;
use clap::{Parser, Subcommand};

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

impl RunArgs {
    fn config(self) -> BridgeConfig {
        BridgeConfig {
            host: self.host,
            peer: self.peer,
            link: self.link,
            listen: self.listen,
            connect: self.connect,
            export: self.export,
            imports: self.imports,
            announce_node: self.announce_node,
            mirror_node: self.mirror_node,
            exit_on_peer_bye: self.exit_on_peer_bye,
            lease_ms: self.lease_ms,
            replay_depth: self.replay_depth,
        }
    }
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Run(args) => {
            let common = args.common.clone();
            runtime::entry::run(bridge::PROCESS, &common, || {
                bridge::process::run(args.config(), &common.prefix, &common.run_dir)
            })
        }
        Command::Merge { run_dir, peers, host } => runtime::entry::finish("bridge", merge(&run_dir, &host, &peers)),
    }
}

fn merge(run_dir: &Path, host: &str, peers: &[(String, PathBuf)]) -> anyhow::Result<()> {
    let summary = bridge::merge::merge(run_dir, host, peers).context("bridge merge")?;
    println!("{}", summary.display());
    Ok(())
}
