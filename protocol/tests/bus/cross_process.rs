//! Across processes: a child `selforg-bus publish-raw` publishes as fast as it can with
//! backpressure while this process receives through a Waiter.

use std::time::Duration;

use protocol::{Bus, BusConfig, WaitOutcome, services};

use crate::util::{CAP, Probe, assert_no_leftovers, unique_prefix};

/// Receives until `count` samples arrived; checks order and content; returns how many wake-ups
/// it took. `stall_first` sleeps before the first drain so the 1024-deep buffer fills and the
/// publisher has to wait.
fn receive_all(bus: &Bus, count: u64, stall_first: Duration) -> u64 {
    let raw = bus.subscriber(services::RAW).unwrap();
    let mut waiter = bus.waiter(&[&raw]).unwrap();
    let mut child = Probe::spawn(&[
        "publish-raw",
        "--prefix",
        bus.prefix(),
        "--count",
        &count.to_string(),
    ]);

    let mut next = 0u64;
    let mut wakeups = 0u64;
    let mut stalled = stall_first.is_zero();
    while next < count {
        match waiter.wait_timeout(CAP).unwrap() {
            WaitOutcome::Ready => wakeups += 1,
            other => panic!("expected data, got {other:?} after {next} samples"),
        }
        if !stalled && raw.has_pending().unwrap() {
            std::thread::sleep(stall_first);
            stalled = true;
        }
        raw.drain(|s| {
            assert_eq!(s.seq, next, "samples arrive in order, none lost");
            assert_eq!(s.ins_position_m, 2.0 * s.seq as f64, "payload intact");
            assert_eq!(s.sensor_instance, u64::from(child_pid(&child)));
            assert!(s.origin_ns > 0);
            next += 1;
        })
        .unwrap();
    }
    assert_eq!(raw.try_recv().unwrap(), None);

    let status = child.wait_exit();
    assert!(status.success(), "publisher exited with {status}");
    let summary = child.line();
    assert!(summary.starts_with(&format!("sent {count} ")), "{summary}");
    assert_eq!(raw.received(), count);
    if !stall_first.is_zero() {
        let retries: u64 = summary.split_whitespace().nth(3).unwrap().parse().unwrap();
        assert!(retries > 0, "the stalled receiver made the publisher wait: {summary}");
    }
    wakeups
}

fn child_pid(child: &Probe) -> u32 {
    child.pid() as u32
}

/// N samples published as fast as possible with `Backpressure::Block` all arrive, exactly
/// once and in order, although the receiver stalls long enough for the buffer to fill.
#[test]
fn child_publishes_n_raw_samples_with_backpressure_none_lost() {
    let prefix = unique_prefix("xproc");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "receiver").unwrap();
        let wakeups = receive_all(&bus, 20_000, Duration::from_millis(100));
        assert!(wakeups >= 1);
    }
    assert_no_leftovers(&prefix);
}

/// The same through a busy-polling receiver (kept short: it occupies a core).
#[test]
fn busy_polling_receiver_gets_every_sample() {
    let prefix = unique_prefix("busy");
    {
        let bus = Bus::open(BusConfig::new(&prefix).with_busy_poll(true), "receiver").unwrap();
        receive_all(&bus, 3_000, Duration::ZERO);
    }
    assert_no_leftovers(&prefix);
}
