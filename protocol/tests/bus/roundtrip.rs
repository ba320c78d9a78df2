//! Same-process round trips: every payload type through a real publisher/subscriber pair, the
//! history of `estimate` for a late subscriber, and the Waiter's outcomes.

use std::time::Duration;

use model::Mode;
use protocol::payloads::*;
use protocol::{Backpressure, Bus, BusConfig, Payload, ServiceSpec, WaitOutcome, services};

use crate::util::{CAP, assert_no_leftovers, unique_prefix};

/// `k`-th test value: distinct, non-zero and not integral, so a swapped or dropped field shows.
fn v(k: usize) -> f64 {
    k as f64 * 1.25 + 0.125
}

fn array<const N: usize>(base: usize) -> [f64; N] {
    std::array::from_fn(|i| v(base + i))
}

fn raw(seq: u64) -> RawSample {
    RawSample {
        seq,
        t_s: v(1),
        ins_velocity_mps: v(2),
        ins_angle_rad: v(3),
        ins_position_m: v(4),
        meter_velocity_mps: v(5),
        meter_angle_rad: v(6),
        meter_position_m: v(7),
        sigma_velocity_mps: v(8),
        sigma_angle_rad: v(9),
        sigma_position_m: v(10),
        meters_present: METER_VELOCITY | METER_POSITION,
        _pad: [0; 7],
        sensor_instance: 0xdead_beef_0000_0001,
        origin_ns: 11,
        intended_ns: 12,
    }
}

fn truth(seq: u64) -> TruthSample {
    TruthSample {
        seq,
        t_s: v(1),
        error_velocity_mps: v(2),
        error_tilt_rad: v(3),
        error_position_m: v(4),
        vehicle_velocity_mps: v(5),
        vehicle_angle_rad: v(6),
        vehicle_position_m: v(7),
        params: array(8),
        origin_ns: 99,
    }
}

fn estimate(cycle: u64) -> Estimate {
    Estimate {
        cycle,
        mode: Mode::Reduced.wire(),
        active_mask: 0b0001_1100,
        rank: 3,
        n_unobservable: 2,
        solve_status: 2,
        mode_refused: 1,
        prior_reset: 1,
        _pad: [0; 1],
        t0_s: v(1),
        t1_s: v(2),
        n_measurements: 333,
        delta: array(10),
        sigma: array(20),
        covariance: array(100),
        consider_sigma: array(200),
        unobservable: array(300),
        residual_chi2: v(3),
        dof: v(4),
        compensation_origin_s: v(5),
        compensation: array(400),
        compensation_covariance: array(500),
        compensation_id: 77,
        mode_command_seq: 5,
        last_raw_seq: 123_456,
        last_raw_origin_ns: 987_654_321,
        published_ns: 987_654_999,
        meters_in_use: 0b011,
        reformed_dropped_mask: 0b0100_0000,
        meters_degraded: 0,
        _pad_meters: [0; 5],
        meters: [protocol::payloads::MeterReport {
            state: 1,
            event: 2,
            reason: 1,
            rows_used: 3600,
            nu: v(9),
            ..protocol::payloads::MeterReport::zeroed()
        }; 3],
    }
}

fn mode_command(seq: u64) -> ModeCommand {
    ModeCommand {
        seq,
        mode: Mode::Reduced.wire(),
        active_mask: 0b0001_1100,
        forget_prior: 1,
        _pad: [0; 5],
        decided_at_cycle: 42,
        monitored_param: 6,
        reason_code: 3,
        statistic: v(1),
        threshold_low: -v(2),
        threshold_high: v(3),
        decided_ns: 1_000_000_007,
    }
}

fn nav(seq: u64) -> NavSample {
    NavSample {
        seq,
        t_s: v(1),
        velocity_mps: v(2),
        angle_rad: v(3),
        position_m: v(4),
        sigma_velocity_mps: v(5),
        sigma_angle_rad: v(6),
        sigma_position_m: v(7),
        compensation_id: 77,
        degraded: 1,
        meters_mask: 0b101,
        _pad: [0; 6],
        origin_ns: 100,
        received_ns: 200,
        published_ns: 300,
    }
}

/// Sends three values and expects exactly those three back, in order, field for field.
fn round_trip<T: Payload + PartialEq>(bus: &Bus, spec: ServiceSpec<T>, make: fn(u64) -> T) {
    let rx = bus.subscriber(spec).unwrap();
    let tx = bus.publisher(spec, Backpressure::Block).unwrap();
    for i in 1..=3 {
        assert_eq!(tx.send(make(i)).unwrap(), 1, "{}: one subscriber", spec.name);
    }
    let mut got = Vec::new();
    rx.drain(|x| got.push(x)).unwrap();
    assert_eq!(got, vec![make(1), make(2), make(3)], "{}", spec.name);
    assert_eq!(tx.stats().sent, 3);
    assert_eq!(rx.received(), 3);
}

/// Every payload type crosses the bus unchanged, on its real service settings.
#[test]
fn each_payload_type_round_trips_through_the_bus() {
    let prefix = unique_prefix("roundtrip");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "roundtrip").unwrap();
        round_trip(&bus, services::RAW, raw);
        round_trip(&bus, services::TRUTH, truth);
        round_trip(&bus, services::ESTIMATE, estimate);
        round_trip(&bus, services::MODE, mode_command);
        round_trip(&bus, services::NAV, nav);
    }
    assert_no_leftovers(&prefix);
}

/// A subscriber that joins after three estimates were published receives the latest one
/// (history 1) once the publisher updates its connections, and is woken for it.
#[test]
fn late_subscriber_gets_the_latest_estimate_from_history() {
    let prefix = unique_prefix("history");
    {
        let publisher_bus = Bus::open(BusConfig::new(&prefix), "estimator").unwrap();
        let tx = publisher_bus.publisher(services::ESTIMATE, Backpressure::Discard).unwrap();
        for cycle in 1..=3 {
            tx.send(estimate(cycle)).unwrap();
        }

        let subscriber_bus = Bus::open(BusConfig::new(&prefix), "supervisor").unwrap();
        let rx = subscriber_bus.subscriber(services::ESTIMATE).unwrap();
        let mut waiter = subscriber_bus.waiter(&[&rx]).unwrap();
        assert_eq!(waiter.wait().unwrap(), WaitOutcome::Ready, "first wait returns at once");
        assert_eq!(
            rx.try_recv().unwrap(),
            None,
            "iceoryx2 0.10 delivers history only when the publisher updates its connections"
        );

        tx.update_connections().unwrap();
        assert_eq!(waiter.wait_timeout(CAP).unwrap(), WaitOutcome::Ready);
        let mut got: Vec<u64> = Vec::new();
        rx.drain(|e| got.push(e.cycle)).unwrap();
        assert_eq!(got, vec![3], "history 1 delivers exactly the latest estimate");
    }
    assert_no_leftovers(&prefix);
}

/// A send from another node notifies the Waiter, which then reports Ready; with nothing sent,
/// a timeout is reported; an interval reports Tick. (Blocking wake-ups across processes are
/// covered in `cross_process`.)
#[test]
fn waiter_wakes_on_send_times_out_and_ticks() {
    let prefix = unique_prefix("waiter");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "waiter").unwrap();
        let sender_bus = Bus::open(BusConfig::new(&prefix), "sender").unwrap();
        let rx = bus.subscriber(services::MODE).unwrap();
        let tx = sender_bus.publisher(services::MODE, Backpressure::Discard).unwrap();

        let mut waiter = bus.waiter(&[&rx]).unwrap();
        assert_eq!(waiter.wait().unwrap(), WaitOutcome::Ready);
        assert_eq!(rx.try_recv().unwrap(), None);
        assert_eq!(waiter.wait_timeout(Duration::from_millis(20)).unwrap(), WaitOutcome::Timeout);

        // The notification is pending in the listener, so the wait returns at once.
        assert_eq!(tx.send(mode_command(1)).unwrap(), 1);
        assert_eq!(waiter.wait_timeout(CAP).unwrap(), WaitOutcome::Ready);
        assert_eq!(rx.try_recv().unwrap(), Some(mode_command(1)));
        assert_eq!(rx.try_recv().unwrap(), None);
        assert_eq!(
            waiter.wait_timeout(Duration::from_millis(20)).unwrap(),
            WaitOutcome::Timeout,
            "the notification was consumed: no second wake-up for the same sample"
        );
        drop(waiter);

        let mut ticking = bus.waiter(&[&rx]).unwrap().with_interval(Duration::from_millis(10)).unwrap();
        assert_eq!(ticking.wait().unwrap(), WaitOutcome::Ready);
        assert_eq!(ticking.wait_timeout(CAP).unwrap(), WaitOutcome::Tick);
    }
    assert_no_leftovers(&prefix);
}

/// A bus hands out one Waiter at a time; a dropped waiter frees the slot.
#[test]
fn one_waiter_per_bus_at_a_time() {
    let prefix = unique_prefix("onewaiter");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "one").unwrap();
        let rx = bus.subscriber(services::NAV).unwrap();
        let first = bus.waiter(&[&rx]).unwrap();
        let err = bus.waiter(&[&rx]).unwrap_err();
        assert!(err.to_string().contains("already has a Waiter"), "{err}");
        drop(first);
        bus.waiter(&[&rx]).unwrap();
    }
    assert_no_leftovers(&prefix);
}

/// CPU time this thread has used (getrusage(RUSAGE_THREAD)).
fn thread_cpu_time() -> Duration {
    // SAFETY: getrusage writes into the zeroed struct we pass.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut usage) };
    assert_eq!(rc, 0);
    let user = Duration::new(usage.ru_utime.tv_sec as u64, usage.ru_utime.tv_usec as u32 * 1000);
    let system = Duration::new(usage.ru_stime.tv_sec as u64, usage.ru_stime.tv_usec as u32 * 1000);
    user + system
}

/// A blocking Waiter with nothing to do sleeps: 300 ms of waiting cost well under 100 ms of CPU
/// (a spinning waiter would burn close to 300 ms).
#[test]
fn idle_blocking_waiter_does_not_spin() {
    let prefix = unique_prefix("idle");
    {
        let bus = Bus::open(BusConfig::new(&prefix), "idle").unwrap();
        let rx = bus.subscriber(services::RAW).unwrap();
        let _tx = bus.publisher(services::RAW, Backpressure::Block).unwrap();
        let mut waiter = bus.waiter(&[&rx]).unwrap();
        assert_eq!(waiter.wait().unwrap(), WaitOutcome::Ready);
        let before = thread_cpu_time();
        assert_eq!(waiter.wait_timeout(Duration::from_millis(300)).unwrap(), WaitOutcome::Timeout);
        let used = thread_cpu_time() - before;
        assert!(used < Duration::from_millis(100), "idle wait used {used:?} of CPU");
    }
    assert_no_leftovers(&prefix);
}
