//! Across processes: a child `selforg-bus-probe publish-raw` publishes as fast as it can with
//! backpressure while this process receives through a Waiter.

use std::time::Duration;

use protocol::{Bus, BusConfig, WaitOutcome, services};

use crate::util::{CAP, Probe, assert_no_leftovers, unique_prefix};

/// Receives until `count` samples arrived; checks order and content; returns how many wake-ups
/// it took. `late_start` sleeps before the receiver does anything at all (a consumer the
/// scheduler runs late after the publisher appeared); `stall_first` sleeps once data is
/// pending, so the 1024-deep buffer fills and the publisher has to wait.
fn receive_all(bus: &Bus, count: u64, late_start: Duration, stall_first: Duration) -> u64 {
    let raw = bus.subscriber(services::RAW).unwrap();
    let mut waiter = bus.waiter(&[&raw]).unwrap();
    let mut child = Probe::spawn(&["publish-raw", "--prefix", bus.prefix(), "--count", &count.to_string()]);

    std::thread::sleep(late_start);
    let mut next = 0u64;
    let mut wakeups = 0u64;
    let mut stalled = stall_first.is_zero();
    let started = std::time::Instant::now();
    while next < count {
        match waiter.wait_timeout(Duration::from_secs(1)).unwrap() {
            WaitOutcome::Ready => wakeups += 1,
            WaitOutcome::Timeout => {
                assert!(started.elapsed() < CAP, "only {next} of {count} samples within {CAP:?}");
                if child.has_exited() {
                    assert!(
                        raw.has_pending().unwrap(),
                        "the publisher finished but only {next} of {count} samples arrived"
                    );
                }
            }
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
        let wakeups = receive_all(&bus, 20_000, Duration::ZERO, Duration::from_millis(100));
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
        receive_all(&bus, 3_000, Duration::ZERO, Duration::ZERO);
    }
    assert_no_leftovers(&prefix);
}

/// A receiver that existed before the publisher and is scheduled late (does nothing for 300 ms
/// after the child starts) still gets every sample: the publisher's first send waits for the
/// attach handshake instead of filling an unconnected buffer and dropping the rest.
#[test]
fn late_running_receiver_misses_nothing_thanks_to_the_attach_handshake() {
    let prefix = unique_prefix("late");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "receiver").unwrap();
        receive_all(&bus, 20_000, Duration::from_millis(300), Duration::ZERO);
    }
    assert_no_leftovers(&prefix);
}
