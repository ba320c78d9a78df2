//! Crashes and stops: a SIGKILLed publisher is cleaned up by the next `Bus::open`; SIGTERM and
//! SIGINT end a waiting process cleanly.

use protocol::{Backpressure, Bus, BusConfig, BusError, services};

use crate::util::{Probe, assert_no_leftovers, unique_prefix};

/// A process killed with SIGKILL while holding the raw publisher leaves its slot taken; the
/// next `Bus::open` under the prefix removes the dead node, after which the publisher can be
/// created again and nothing is left once it is dropped.
#[test]
fn sigkilled_publisher_is_cleaned_up_by_the_next_open() {
    let prefix = unique_prefix("sigkill");
    {
        let mut holder = Probe::spawn(&["hold-raw", "--prefix", &prefix]);
        holder.wait_ready();

        let bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        let err = bus.publisher(services::RAW, Backpressure::Block).unwrap_err();
        assert!(matches!(err, BusError::PublisherExists { .. }), "{err}");
        drop(bus);

        holder.signal(libc::SIGKILL);
        let status = holder.wait_exit();
        assert!(!status.success(), "killed, not exited: {status}");
        assert!(
            !protocol::shm_entries_for_prefix(&prefix).is_empty(),
            "a SIGKILLed process leaves its resources behind"
        );

        let bus = Bus::open(BusConfig::new(&prefix), "sensor-sim").unwrap();
        assert_eq!(bus.cleanup_report().removed, 1, "{:?}", bus.cleanup_report());
        let _raw = bus.publisher(services::RAW, Backpressure::Block).unwrap();
    }
    assert_no_leftovers(&prefix);
}

/// `selforg-bus cleanup` removes a dead node's resources from the outside (for launch.sh).
#[test]
fn cleanup_command_removes_a_dead_nodes_resources() {
    let prefix = unique_prefix("cleanup");
    let mut holder = Probe::spawn(&["hold-raw", "--prefix", &prefix]);
    holder.wait_ready();
    holder.signal(libc::SIGKILL);
    holder.wait_exit();
    assert!(!protocol::shm_entries_for_prefix(&prefix).is_empty());

    let mut cleanup = Probe::tool(&["cleanup", "--prefix", &prefix]);
    assert!(cleanup.wait_exit().success());
    assert!(cleanup.line().contains("removed 1 dead node(s)"));
    assert_no_leftovers(&prefix);
}

/// SIGTERM and SIGINT make a process blocked in `Waiter::wait` return `Stop`, drop its ports
/// and exit with status 0, leaving nothing behind.
#[test]
fn sigterm_and_sigint_stop_a_waiting_process_cleanly() {
    for signal in [libc::SIGTERM, libc::SIGINT] {
        let prefix = unique_prefix("stop");
        let mut waiter = Probe::spawn(&["wait-raw", "--prefix", &prefix]);
        waiter.wait_ready();
        waiter.signal(signal);
        let status = waiter.wait_exit();
        assert!(status.success(), "signal {signal}: exited with {status}");
        assert_eq!(waiter.line(), "stopped received 0");
        assert_no_leftovers(&prefix);
    }
}
