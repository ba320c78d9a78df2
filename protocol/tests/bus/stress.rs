//! Stress of the bus and the waiter across processes: one `selforg-bus-probe stress-publish` sends
//! millions of samples, blocking on full subscribers, to three `stress-consume` processes with
//! small buffers (16) and small batches (4) — one woken per sample, two per batch — that rebuild
//! their waiters every few thousand samples (cycle boundaries) and pause now and then without
//! draining (a busy consumer), while the publisher goes idle every so often (pacing). Every
//! waiter ticks every 250 ms.
//!
//! What must hold: every sample arrives, in order; no tick finds a sample that waited
//! [`protocol::TICK_FOUND_DATA_AGE`] without a wake-up (`tick_found_data` 0); and no sample waits
//! anywhere near a tick (the worst latency is judged generously, 200 ms: scheduling on a loaded
//! 2-CPU machine, never a lost wake-up). Before the waiter's guard, iceoryx2's lost wake-up
//! (`protocol/src/waiter.rs`) stalled a consumer until its tick; `iceoryx2_race.rs` shows the
//! race itself.
//!
//! Stops at boundaries: a consumer stopped with SIGTERM while its publisher is blocked on it
//! exits cleanly within 2 s, and so does the publisher blocked on a full subscriber.

use std::time::{Duration, Instant};

use crate::util::{Probe, assert_no_leftovers, unique_prefix};

/// Samples per stress run: with buffers of 16 and batches of 4 that is ≈ 1 M wake-ups per
/// consumer (2–4 M notifications in all).
const SAMPLES: u64 = 1_500_000;

/// The worst latency a sample may see: far below a tick's worth (250 ms ticks here, 1 s in the
/// processes).
const WORST_LATENCY: Duration = Duration::from_millis(200);

struct Report {
    received: u64,
    gaps: u64,
    max_latency: Duration,
    tick_found_data: u64,
}

fn parse(line: &str) -> Report {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let field = |name: &str| -> u64 {
        let i = fields.iter().position(|f| *f == name).unwrap_or_else(|| panic!("{name} in {line:?}"));
        fields[i + 1].parse().unwrap()
    };
    Report {
        received: field("received"),
        gaps: field("gaps"),
        max_latency: Duration::from_micros(field("max_latency_us")),
        tick_found_data: field("tick_found_data"),
    }
}

fn consumer(prefix: &str, extra: &[&str]) -> Probe {
    let count = SAMPLES.to_string();
    let mut args = vec!["stress-consume", "--prefix", prefix, "--count", &count, "--interval-ms", "250"];
    args.extend_from_slice(extra);
    let probe = Probe::spawn(&args);
    probe.wait_ready();
    probe
}

#[test]
fn millions_of_notifications_lose_no_wake_up() {
    let prefix = unique_prefix("stress");
    let mut consumers = vec![
        consumer(
            &prefix,
            &["--wake", "sample", "--rebuild-every", "10000", "--pause-every", "50000", "--pause-us", "1000"],
        ),
        consumer(&prefix, &["--wake", "batch", "--rebuild-every", "7001"]),
        consumer(&prefix, &["--wake", "batch", "--pause-every", "30011", "--pause-us", "2000"]),
    ];
    let count = SAMPLES.to_string();
    let mut publisher = Probe::spawn(&[
        "stress-publish",
        "--prefix",
        &prefix,
        "--count",
        &count,
        "--wait-subscribers",
        "3",
        "--idle-every",
        "100003",
        "--idle-us",
        "3000",
    ]);
    let status = publisher.wait_exit();
    assert!(status.success(), "publisher: {status}");
    let sent = publisher.line();
    assert!(sent.starts_with(&format!("sent {SAMPLES} ")), "{sent}");
    for (i, consumer) in consumers.iter_mut().enumerate() {
        let status = consumer.wait_exit();
        assert!(status.success(), "consumer {i}: {status}");
        let report = parse(&consumer.line());
        assert_eq!((report.received, report.gaps), (SAMPLES, 0), "consumer {i}: every sample, in order");
        assert_eq!(report.tick_found_data, 0, "consumer {i}: a tick found data waiting (lost wake-up)");
        assert!(report.max_latency < WORST_LATENCY, "consumer {i}: a sample waited {:?}", report.max_latency);
    }
    drop(consumers);
    assert_no_leftovers(&prefix);
}

/// SIGTERM to a publisher blocked on a full subscriber (the consumer is stopped with SIGSTOP), then
/// to the consumer: both exit cleanly, each within 2 s.
#[test]
fn stops_under_backpressure_within_two_seconds() {
    let prefix = unique_prefix("stress-stop");
    let mut consumer = consumer(&prefix, &["--wake", "batch"]);
    let mut publisher = Probe::spawn(&["stress-publish", "--prefix", &prefix, "--count", "100000000"]);
    // Let samples flow, then freeze the consumer: its 16-deep buffer fills and the publisher blocks.
    std::thread::sleep(Duration::from_millis(500));
    consumer.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    let stop = Instant::now();
    publisher.signal(libc::SIGTERM);
    let status = publisher.wait_exit();
    assert!(stop.elapsed() < Duration::from_secs(2), "publisher took {:?} to stop", stop.elapsed());
    assert!(status.success(), "publisher: {status}");
    let sent = publisher.line();
    let retries: u64 = sent.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!(retries > 0, "the publisher was blocked: {sent}");
    consumer.signal(libc::SIGCONT);
    let stop = Instant::now();
    consumer.signal(libc::SIGTERM);
    let status = consumer.wait_exit();
    assert!(stop.elapsed() < Duration::from_secs(2), "consumer took {:?} to stop", stop.elapsed());
    assert!(status.success(), "consumer: {status}");
    let report = parse(&consumer.line());
    assert!(report.received > 0 && report.gaps == 0, "consumer got an unbroken prefix of the stream");
    // At most the first tick after SIGCONT: the consumer was stopped with its buffer full, so that tick can
    // come before the pending wake-up is taken and find samples older than 250 ms (not a lost wake-up; the
    // millions test above holds tick_found_data at 0 where nothing is stopped).
    assert!(report.tick_found_data <= 1, "tick_found_data {}", report.tick_found_data);
    drop((consumer, publisher));
    assert_no_leftovers(&prefix);
}
