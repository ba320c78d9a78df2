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
//! selforg-bus stress-publish --count N [--buffer B] [--batch E] [--wait-subscribers K]
//!                            [--idle-every K --idle-us U]
//!                                        publish N samples on a test service `stress/raw` with a
//!                                        subscriber buffer of B (default 16) and batches of E
//!                                        (default 4), blocking on full subscribers; every K
//!                                        samples it pauses U µs (a sender going idle)
//! selforg-bus stress-consume --count N [--buffer B] [--batch E] [--wake sample|batch]
//!                            [--interval-ms T] [--rebuild-every K] [--pause-every K --pause-us U]
//!                                        receive N samples of `stress/raw`, rebuilding its waiter
//!                                        every K samples (a cycle boundary) and pausing U µs
//!                                        every K samples without draining; prints
//!                                        `received R gaps G max_latency_us L tick_found_data F`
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
    /// Stress roles: subscriber buffer, batch size, wake mode, waiter interval.
    buffer: usize,
    batch: usize,
    wake_batch: bool,
    interval_ms: u64,
    /// Stress roles: every this many samples, rebuild the waiter / pause / go idle (0 = never).
    rebuild_every: u64,
    pause_every: u64,
    pause_us: u64,
    idle_every: u64,
    idle_us: u64,
}

fn parse(mut argv: impl Iterator<Item = String>) -> Result<Args, String> {
    let command = argv.next().ok_or("missing command")?;
    let mut args = Args {
        command,
        prefix: protocol::prefix_from_env_or(protocol::DEFAULT_PREFIX),
        count: 0,
        discard: false,
        wait_subscribers: 1,
        buffer: 16,
        batch: 4,
        wake_batch: false,
        interval_ms: 1000,
        rebuild_every: 0,
        pause_every: 0,
        pause_us: 0,
        idle_every: 0,
        idle_us: 0,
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
            "--wake" => match value("--wake")?.as_str() {
                "sample" => args.wake_batch = false,
                "batch" => args.wake_batch = true,
                other => return Err(format!("--wake {other:?}: expected sample or batch")),
            },
            "--buffer" | "--batch" | "--interval-ms" | "--rebuild-every" | "--pause-every"
            | "--pause-us" | "--idle-every" | "--idle-us" => {
                let v = value(&flag)?;
                let n: u64 = v
                    .parse()
                    .map_err(|_| format!("{flag} {v:?} is not a number"))?;
                match flag.as_str() {
                    "--buffer" => args.buffer = n.max(1) as usize,
                    "--batch" => args.batch = n.max(1) as usize,
                    "--interval-ms" => args.interval_ms = n.max(1),
                    "--rebuild-every" => args.rebuild_every = n,
                    "--pause-every" => args.pause_every = n,
                    "--pause-us" => args.pause_us = n,
                    "--idle-every" => args.idle_every = n,
                    _ => args.idle_us = n,
                }
            }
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
        "stress-publish" => stress_publish(args)?,
        "stress-consume" => stress_consume(args)?,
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

/// The test service of the stress roles: like `raw`, with a small buffer and small batches.
fn stress_spec(args: &Args) -> protocol::ServiceSpec<RawSample> {
    let mut spec = protocol::ServiceSpec::new("stress/raw", "stress/raw/event", "stress-publish")
        .safe_overflow(false)
        .attach_handshake("stress/raw/attached")
        .batch_wake("stress/raw/batch", 1);
    spec.subscriber_buffer_size = args.buffer;
    spec.batch_every = args.batch;
    spec
}

fn stress_publish(args: &Args) -> Result<(), BusError> {
    let bus = Bus::open(BusConfig::new(&args.prefix), "stress-publisher")?;
    let raw = bus.publisher(stress_spec(args), Backpressure::Block)?;
    if !raw.wait_for_subscribers(args.wait_subscribers, SUBSCRIBER_WAIT)? {
        eprintln!(
            "selforg-bus stress-publish: only {} of {} subscriber(s) after {SUBSCRIBER_WAIT:?}",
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
        if args.idle_every > 0 && (seq + 1) % args.idle_every == 0 {
            // A pacing sender: notify what would be overdue by the end of the pause, then sleep.
            let pause = Duration::from_micros(args.idle_us);
            protocol::flush_batches_due_by(monotonic_ns() + pause.as_nanos() as u64)?;
            std::thread::sleep(pause);
        }
    }
    let stats = raw.stats();
    println!(
        "sent {} retries {} undelivered {}",
        stats.sent, stats.retries, stats.undelivered
    );
    Ok(())
}

fn stress_consume(args: &Args) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(&args.prefix), "stress-consumer")?;
    let wake = if args.wake_batch {
        protocol::Wake::Batch
    } else {
        protocol::Wake::EverySample
    };
    let raw = bus.subscriber_with(stress_spec(args), wake)?;
    ready()?;
    let interval = Duration::from_millis(args.interval_ms);
    let (mut received, mut gaps, mut max_latency_ns) = (0u64, 0u64, 0u64);
    let mut next_seq = 0u64;
    'run: while received < args.count {
        // One waiter per "cycle": rebuilt every `rebuild_every` samples, as the processes do at
        // their cycle boundaries.
        let mut waiter = bus.waiter(&[&raw])?.with_interval(interval)?;
        let cycle_end = received
            .checked_div(args.rebuild_every)
            .map_or(u64::MAX, |cycles| (cycles + 1) * args.rebuild_every);
        while received < args.count.min(cycle_end) {
            if waiter.wait()? == WaitOutcome::Stop {
                break 'run;
            }
            while received < args.count.min(cycle_end) {
                let Some(sample) = raw.try_recv()? else { break };
                max_latency_ns = max_latency_ns.max(monotonic_ns().saturating_sub(sample.origin_ns));
                gaps += sample.seq.saturating_sub(next_seq);
                next_seq = sample.seq + 1;
                received += 1;
                if args.pause_every > 0 && received % args.pause_every == 0 {
                    // Busy elsewhere: the buffer fills and the sender blocks meanwhile.
                    std::thread::sleep(Duration::from_micros(args.pause_us));
                }
            }
        }
    }
    println!(
        "received {received} gaps {gaps} max_latency_us {} tick_found_data {}",
        max_latency_ns / 1000,
        bus.tick_found_data()
    );
    Ok(())
}
