//! `selforg-bus-probe`: the probe roles the cross-process tests spawn (`protocol`'s bus tests and the
//! pipeline test's second raw publisher). A test tool: no process of the pipeline runs it.
//!
//! ```text
//! selforg-bus-probe publish-raw --count N [--prefix P] [--discard] [--wait-subscribers K]
//!                                        publish N RawSamples (seq 0..N) as fast as possible
//! selforg-bus-probe hold-raw [--prefix P]      hold the raw publisher until stopped (tests: SIGKILL)
//! selforg-bus-probe wait-raw [--prefix P]      wait on raw until SIGINT/SIGTERM, then exit cleanly
//! selforg-bus-probe stress-publish --count N [--buffer B] [--batch E] [--wait-subscribers K]
//!                                  [--idle-every K --idle-us U]
//!                                        publish N samples on a test service `stress/raw` with a
//!                                        subscriber buffer of B (default 16) and batches of E
//!                                        (default 4), blocking on full subscribers; every K
//!                                        samples it pauses U µs (a sender going idle)
//! selforg-bus-probe stress-consume --count N [--buffer B] [--batch E] [--wake sample|batch]
//!                                  [--interval-ms T] [--rebuild-every K] [--pause-every K --pause-us U]
//!                                        receive N samples of `stress/raw`, rebuilding its waiter
//!                                        every K samples (a cycle boundary) and pausing U µs
//!                                        every K samples without draining; prints
//!                                        `received R gaps G max_latency_us L tick_found_data F`
//! ```
//!
//! The prefix defaults to `SELFORG_PREFIX`, else `selforg`. The roles that wait print `ready` on stdout once
//! their ports exist. Exit status: 0 success, 1 failure, 2 usage error (clap's).

use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Args, Subcommand, ValueEnum};
use protocol::payloads::{METERS_ALL, RawSample};
use protocol::{Backpressure, Bus, BusConfig, BusError, ServiceSpec, WaitOutcome, monotonic_ns, services};

/// How long `publish-raw` and `stress-publish` wait for their subscribers to appear.
const SUBSCRIBER_WAIT: Duration = Duration::from_secs(20);

#[derive(Subcommand)]
enum Command {
    /// Publish --count RawSamples (seq 0..N) as fast as possible.
    PublishRaw {
        #[command(flatten)]
        publish: Publish,
        /// Drop samples for full subscribers instead of blocking.
        #[arg(long)]
        discard: bool,
    },
    /// Hold the raw publisher until stopped (tests: SIGKILL).
    HoldRaw,
    /// Wait on raw until SIGINT/SIGTERM, then exit cleanly.
    WaitRaw,
    /// Publish --count samples on the test service `stress/raw`, blocking on full subscribers.
    StressPublish {
        #[command(flatten)]
        publish: Publish,
        #[command(flatten)]
        stress: Stress,
        /// Every this many samples, pause --idle-us (a sender going idle; 0 = never).
        #[arg(long, default_value_t = 0)]
        idle_every: u64,
        #[arg(long, default_value_t = 0)]
        idle_us: u64,
    },
    /// Receive --count samples of `stress/raw`; prints `received R gaps G max_latency_us L tick_found_data F`.
    StressConsume {
        #[arg(long, default_value_t = 0)]
        count: u64,
        #[command(flatten)]
        stress: Stress,
        /// Wake on every sample or once per batch.
        #[arg(long, value_enum, default_value_t = WakeOn::Sample)]
        wake: WakeOn,
        /// The waiter's interval [ms] (at least 1).
        #[arg(long, default_value_t = 1000)]
        interval_ms: u64,
        /// Rebuild the waiter every this many samples (a cycle boundary; 0 = never).
        #[arg(long, default_value_t = 0)]
        rebuild_every: u64,
        /// Every this many samples, pause --pause-us without draining (0 = never).
        #[arg(long, default_value_t = 0)]
        pause_every: u64,
        #[arg(long, default_value_t = 0)]
        pause_us: u64,
    },
}

/// What a publishing role sends, and to how many subscribers.
#[derive(Args)]
struct Publish {
    /// Samples to send.
    #[arg(long, default_value_t = 0)]
    count: u64,
    /// Subscribers to wait for (up to 20 s) before sending.
    #[arg(long, default_value_t = 1)]
    wait_subscribers: usize,
}

/// The settings of the test service `stress/raw`.
#[derive(Args)]
struct Stress {
    /// Subscriber buffer (at least 1).
    #[arg(long, default_value_t = 16)]
    buffer: u64,
    /// Samples per batch wake-up (at least 1).
    #[arg(long, default_value_t = 4)]
    batch: u64,
}

#[derive(Clone, Copy, ValueEnum)]
enum WakeOn {
    Sample,
    Batch,
}

fn main() -> ExitCode {
    protocol::tool::tool_main(
        "selforg-bus-probe",
        "The probe roles of the bus tests (a test tool, not part of the pipeline)",
        run,
    )
}

fn run(prefix: &str, command: Command) -> Result<(), Box<dyn std::error::Error>> {
    match command {
        Command::PublishRaw { publish: p, discard } => {
            let backpressure = if discard { Backpressure::Discard } else { Backpressure::Block };
            let bus = Bus::open(BusConfig::new(prefix), "probe-publisher")?;
            publish(&bus, "publish-raw", services::RAW, backpressure, &p, Idle::never())?;
        }
        Command::HoldRaw => hold_raw(prefix)?,
        Command::WaitRaw => wait_raw(prefix)?,
        Command::StressPublish { publish: p, stress, idle_every, idle_us } => {
            let bus = Bus::open(BusConfig::new(prefix), "stress-publisher")?;
            let idle = Idle { every: idle_every, pause: Duration::from_micros(idle_us) };
            publish(&bus, "stress-publish", stress_spec(&stress), Backpressure::Block, &p, idle)?;
        }
        Command::StressConsume { count, stress, wake, interval_ms, rebuild_every, pause_every, pause_us } => {
            let consume = Consume {
                count,
                wake: match wake {
                    WakeOn::Sample => protocol::Wake::EverySample,
                    WakeOn::Batch => protocol::Wake::Batch,
                },
                interval: Duration::from_millis(interval_ms.max(1)),
                rebuild_every,
                pause_every,
                pause: Duration::from_micros(pause_us),
            };
            stress_consume(prefix, &stress, &consume)?;
        }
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

fn hold_raw(prefix: &str) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(prefix), "probe-holder")?;
    let _raw = bus.publisher(services::RAW, Backpressure::Discard)?;
    ready()?;
    while !bus.stop_requested() {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}

fn wait_raw(prefix: &str) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(prefix), "probe-waiter")?;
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

/// A publisher's pauses: every `every` samples (0 = never) it sleeps `pause`.
struct Idle {
    every: u64,
    pause: Duration,
}

impl Idle {
    fn never() -> Idle {
        Idle { every: 0, pause: Duration::ZERO }
    }
}

/// Sends `p.count` probe samples on `spec` once `p.wait_subscribers` subscribers are there (or 20 s passed),
/// pausing as `idle` says, then prints `sent S retries R undelivered U`.
fn publish(
    bus: &Bus,
    role: &str,
    spec: ServiceSpec<RawSample>,
    backpressure: Backpressure,
    p: &Publish,
    idle: Idle,
) -> Result<(), BusError> {
    let raw = bus.publisher(spec, backpressure)?;
    if !raw.wait_for_subscribers(p.wait_subscribers, SUBSCRIBER_WAIT)? {
        eprintln!(
            "selforg-bus {role}: only {} of {} subscriber(s) after {SUBSCRIBER_WAIT:?}",
            raw.subscriber_count(),
            p.wait_subscribers
        );
    }
    let instance = u64::from(std::process::id());
    for seq in 0..p.count {
        if bus.stop_requested() {
            break;
        }
        raw.send(probe_sample(seq, instance))?;
        if idle.every > 0 && (seq + 1) % idle.every == 0 {
            // A pacing sender: notify what would be overdue by the end of the pause, then sleep.
            protocol::flush_batches_due_by(monotonic_ns() + idle.pause.as_nanos() as u64)?;
            std::thread::sleep(idle.pause);
        }
    }
    let stats = raw.stats();
    println!("sent {} retries {} undelivered {}", stats.sent, stats.retries, stats.undelivered);
    Ok(())
}

/// The test service of the stress roles: like `raw`, with a small buffer and small batches.
fn stress_spec(stress: &Stress) -> ServiceSpec<RawSample> {
    let mut spec = ServiceSpec::new("stress/raw", "stress/raw/event", "stress-publish")
        .safe_overflow(false)
        .attach_handshake("stress/raw/attached")
        .batch_wake("stress/raw/batch", 1);
    spec.subscriber_buffer_size = stress.buffer.max(1) as usize;
    spec.batch_every = stress.batch.max(1) as usize;
    spec
}

/// What `stress-consume` receives and how it behaves meanwhile.
struct Consume {
    count: u64,
    wake: protocol::Wake,
    interval: Duration,
    /// Rebuild the waiter / pause every this many samples (0 = never).
    rebuild_every: u64,
    pause_every: u64,
    pause: Duration,
}

fn stress_consume(prefix: &str, stress: &Stress, args: &Consume) -> Result<(), Box<dyn std::error::Error>> {
    let bus = Bus::open(BusConfig::new(prefix), "stress-consumer")?;
    let raw = bus.subscriber_with(stress_spec(stress), args.wake)?;
    ready()?;
    let interval = args.interval;
    let (mut received, mut gaps, mut max_latency_ns) = (0u64, 0u64, 0u64);
    let mut next_seq = 0u64;
    'run: while received < args.count {
        // One waiter per "cycle": rebuilt every `rebuild_every` samples, as the processes do at
        // their cycle boundaries.
        let mut waiter = bus.waiter(&[&raw])?.with_interval(interval)?;
        let cycle_end =
            received.checked_div(args.rebuild_every).map_or(u64::MAX, |cycles| (cycles + 1) * args.rebuild_every);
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
                    std::thread::sleep(args.pause);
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
