//! `selforg-pingpong`: the bare transport limit. `ping` spawns its own `pong` (echo) process, measures
//! `--samples` round trips and prints the one-way (RTT/2), forward, back and round-trip percentiles as JSON;
//! `--out DIR` also saves the HDR histograms there. Errors are one line on stderr and exit code 2.

use std::path::PathBuf;
use std::process::ExitCode;

use bench::pingpong::{self, PingConfig, Placement, Transport, Wait};
use bench::stats::quantiles;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "selforg-pingpong",
    about = "Cross-process ping-pong over iceoryx2, the protocol bus or a Unix socket"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure: spawn the echo process, then send round trips one at a time.
    Ping {
        #[arg(long, value_enum, default_value = "iceoryx2")]
        transport: Transport,
        #[arg(long, value_enum, default_value = "blocking")]
        wait: Wait,
        /// Measured round trips.
        #[arg(long, default_value_t = 100_000)]
        samples: u64,
        /// Unmeasured round trips first.
        #[arg(long, default_value_t = 1_000)]
        warmup: u64,
        /// Start one round trip per period at this rate instead of back to back.
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Subscribers of the ping service: the pong plus FANOUT − 1 sinks that drop every ping (iceoryx2, bus).
        #[arg(long, default_value_t = 1)]
        fanout: usize,
        /// Run the ping on this CPU (with --pong-cpu).
        #[arg(long, requires = "pong_cpu")]
        ping_cpu: Option<usize>,
        /// Run the pong on this CPU (with --ping-cpu; the same CPU for both is allowed).
        #[arg(long, requires = "ping_cpu")]
        pong_cpu: Option<usize>,
        /// Save one_way.hdr, forward.hdr, back.hdr and rtt.hdr here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Echo every message back (started by `ping`).
    Pong {
        #[arg(long, value_enum)]
        transport: Transport,
        #[arg(long, value_enum)]
        wait: Wait,
        /// The iceoryx2 prefix, or the socket path.
        #[arg(long)]
        id: String,
        /// The CPU to run on, or "any".
        #[arg(long, default_value = "any")]
        cpu: String,
    },
    /// Receive every ping and drop it (started by `ping --fanout`).
    Sink {
        #[arg(long, value_enum)]
        transport: Transport,
        #[arg(long, value_enum)]
        wait: Wait,
        /// The iceoryx2 prefix.
        #[arg(long)]
        id: String,
        /// The CPU to run on, or "any".
        #[arg(long, default_value = "any")]
        cpu: String,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("selforg-pingpong: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// `--cpu N` or `any`.
fn pin(cpu: &str) -> anyhow::Result<()> {
    let cpu = match cpu {
        "any" => None,
        n => Some(n.parse().map_err(|_| anyhow::anyhow!("--cpu '{n}': expected a CPU number or 'any'"))?),
    };
    pingpong::pin_to(cpu).map(|_| ())
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Ping { transport, wait, samples, warmup, rate_hz, fanout, ping_cpu, pong_cpu, out } => {
            let placement = match (ping_cpu, pong_cpu) {
                (Some(a), Some(b)) if a == b => Placement::SameCore(a),
                (Some(a), Some(b)) => Placement::CrossCore(a, b),
                _ => Placement::Free,
            };
            let pong_exe = std::env::current_exe()?;
            let config = PingConfig { transport, wait, samples, warmup, rate_hz, fanout, placement, pong_exe };
            let result = pingpong::ping(&config)?;
            if let Some(dir) = out {
                result.save(&dir)?;
            }
            let json = serde_json::json!({
                "transport": transport.name(),
                "wait": wait.name(),
                "rate_hz": rate_hz,
                "fanout": fanout,
                "placement": placement.name(),
                "payload_bytes": size_of::<protocol::payloads::RawSample>(),
                "one_way_us": quantiles(&result.one_way),
                "forward_us": quantiles(&result.forward),
                "back_us": quantiles(&result.back),
                "rtt_us": quantiles(&result.rtt),
                "wall_s": result.wall_s,
            });
            println!("{}", serde_json::to_string_pretty(&json)?);
            Ok(())
        }
        Command::Pong { transport, wait, id, cpu } => {
            pin(&cpu)?;
            pingpong::pong(transport, wait, &id)
        }
        Command::Sink { transport, wait, id, cpu } => {
            pin(&cpu)?;
            pingpong::sink(transport, wait, &id)
        }
    }
}
