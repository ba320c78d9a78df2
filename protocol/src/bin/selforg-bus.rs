//! `selforg-bus`: small tool around the selforg bus.
//!
//! ```text
//! selforg-bus cleanup [--prefix P]       remove what dead processes of P left behind
//! selforg-bus entries [--prefix P]       list P's files in /dev/shm and /tmp/iceoryx2
//! selforg-bus release [--prefix P]       remove P's node counter if no node of P exists
//! selforg-bus publish-raw --count N [--prefix P] [--discard] [--wait-subscribers K]
//!                                        publish N RawSamples (seq 0..N) as fast as possible
//! selforg-bus hold-raw [--prefix P]      hold the raw publisher until stopped (tests: SIGKILL)
//! selforg-bus wait-raw [--prefix P]      wait on raw until SIGINT/SIGTERM, then exit cleanly
//! ```
//!
//! The prefix defaults to `SELFORG_PREFIX`, else `selforg`. The last three commands are the
//! probe roles the protocol crate's cross-process tests spawn; they print `ready` on stdout
//! once their ports exist. Exit status: 0 success, 1 failure, 2 usage error.

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use protocol::payloads::{METERS_ALL, RawSample};
use protocol::{Backpressure, Bus, BusConfig, BusError, WaitOutcome, monotonic_ns, services};

const USAGE: &str = "usage: selforg-bus <cleanup|entries|release|publish-raw|hold-raw|wait-raw> \
                     [--prefix P] [--count N] [--discard] [--wait-subscribers K]";

/// How long `publish-raw` waits for its subscribers to appear.
const SUBSCRIBER_WAIT: Duration = Duration::from_secs(20);

#[derive(Debug)]
struct Args {
    command: String,
    prefix: String,
    count: u64,
    discard: bool,
    wait_subscribers: usize,
}

fn parse(mut argv: impl Iterator<Item = String>) -> Result<Args, String> {
    let command = argv.next().ok_or("missing command")?;
    let mut args = Args {
        command,
        prefix: protocol::prefix_from_env_or(protocol::DEFAULT_PREFIX),
        count: 0,
        discard: false,
        wait_subscribers: 1,
    };
    while let Some(flag) = argv.next() {
        let mut value = |name: &str| argv.next().ok_or(format!("{name} needs a value"));
        match flag.as_str() {
            "--prefix" => args.prefix = value("--prefix")?,
            "--count" => {
                let v = value("--count")?;
                args.count = v
                    .parse()
                    .map_err(|_| format!("--count {v:?} is not a number"))?;
            }
            "--wait-subscribers" => {
                let v = value("--wait-subscribers")?;
                args.wait_subscribers = v
                    .parse()
                    .map_err(|_| format!("--wait-subscribers {v:?} is not a number"))?;
            }
            "--discard" => args.discard = true,
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    Ok(args)
}

fn main() -> ExitCode {
    let args = match parse(std::env::args().skip(1)) {
        Ok(args) => args,
        Err(e) => {
            eprintln!("selforg-bus: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("selforg-bus {}: {e}", args.command);
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    match args.command.as_str() {
        "cleanup" => {
            let report = protocol::cleanup_dead_nodes(&args.prefix)?;
            println!(
                "prefix {}: removed {} dead node(s), {} could not be cleaned, {} alive",
                args.prefix, report.removed, report.failed, report.alive
            );
        }
        "entries" => {
            protocol::validate_prefix(&args.prefix)?;
            for path in protocol::shm_entries_for_prefix(&args.prefix) {
                println!("{}", path.display());
            }
        }
        "release" => {
            let removed = protocol::release_prefix(&args.prefix)?;
            println!(
                "prefix {}: node counter {}",
                args.prefix,
                if removed {
                    "removed"
                } else {
                    "kept (nodes exist, or none was there)"
                }
            );
        }
        "publish-raw" => publish_raw(args)?,
        "hold-raw" => hold_raw(args)?,
        "wait-raw" => wait_raw(args)?,
        other => return Err(format!("unknown command {other:?}\n{USAGE}").into()),
    }
    Ok(())
}

/// A deterministic, recognisable sample: every field derives from `seq`.
fn probe_sample(seq: u64, sensor_instance: u64) -> RawSample {
    let x = seq as f64;
    let now = monotonic_ns();
    RawSample {
        seq,
        t_s: x * 0.01,
        ins_velocity_mps: x + 0.5,
        ins_angle_rad: -x,
        ins_position_m: 2.0 * x,
        meter_velocity_mps: x + 0.25,
        meter_angle_rad: x * 1e-6,
        meter_position_m: 2.0 * x + 1.0,
        sigma_velocity_mps: 0.1,
        sigma_angle_rad: 1e-5,
        sigma_position_m: 3.0,
        meters_present: METERS_ALL,
        sensor_instance,
        origin_ns: now,
        intended_ns: now,
        ..RawSample::zeroed()
    }
}

fn ready() -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()
}

fn publish_raw(args: &Args) -> Result<(), BusError> {
    let bus = Bus::open(BusConfig::new(&args.prefix), "probe-publisher")?;
    let backpressure = if args.discard {
        Backpressure::Discard
    } else {
        Backpressure::Block
    };
    let raw = bus.publisher(services::RAW, backpressure)?;
    if !raw.wait_for_subscribers(args.wait_subscribers, SUBSCRIBER_WAIT)? {
        eprintln!(
            "selforg-bus publish-raw: only {} of {} subscriber(s) after {SUBSCRIBER_WAIT:?}",
            raw.subscriber_count(),
            args.wait_subscribers
        );
    }
    let instance = u64::from(std::process::id());
    for seq in 0..args.count {
        if bus.stop_requested() {
            break;
        }
        raw.send(probe_sample(seq, instance))?;
    }
    let stats = raw.stats();
    println!(
        "sent {} retries {} undelivered {}",
        stats.sent, stats.retries, stats.undelivered
    );
    Ok(())
}

fn hold_raw(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(&args.prefix), "probe-holder")?;
    let _raw = bus.publisher(services::RAW, Backpressure::Discard)?;
    ready()?;
    while !bus.stop_requested() {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn wait_raw(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(&args.prefix), "probe-waiter")?;
    let raw = bus.subscriber(services::RAW)?;
    let mut waiter = bus.waiter(&[&raw])?;
    ready()?;
    let mut received = 0usize;
    loop {
        match waiter.wait()? {
            WaitOutcome::Stop => break,
            _ => received += raw.drain(|_| {})?,
        }
    }
    println!("stopped received {received}");
    Ok(())
}
