//! The lost wake-up of iceoryx2 0.10's `ipc` event, shown without this crate: a notifier thread
//! notifies as fast as it can while a listener thread waits in a WaitSet and consumes with
//! `try_wait`, as `protocol::Waiter` did before it guarded against it. The race (described in
//! `protocol/src/waiter.rs`) leaves the listener's state NOTIFIED with an empty socket: the
//! WaitSet then times out although the notifier keeps notifying.
//!
//! Ignored by default (it documents an upstream bug and may need many millions of notifications
//! to hit it): `cargo nextest run --release -p protocol --test bus --run-ignored all iceoryx2_race`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use crate::util::{assert_no_leftovers, unique_prefix};

const RUN: Duration = Duration::from_secs(60);

#[test]
#[ignore = "documents an upstream race; long"]
fn iceoryx2_event_loses_a_wake_up_under_racing_try_wait() {
    let prefix = unique_prefix("race");
    let config = protocol::iceoryx2_config(&prefix).unwrap();
    let notified = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let name = ServiceName::new("race/event").unwrap();
    let listener_node = NodeBuilder::new().config(&config).create::<ipc::Service>().unwrap();
    let event = listener_node.service_builder(&name).event().open_or_create().unwrap();
    let listener = event.listener_builder().create().unwrap();
    let notifier_thread = {
        let (config, notified, done, name) = (config.clone(), notified.clone(), done.clone(), name);
        std::thread::spawn(move || {
            let node = NodeBuilder::new().config(&config).create::<ipc::Service>().unwrap();
            let event = node.service_builder(&name).event().open_or_create().unwrap();
            let notifier = event.notifier_builder().create().unwrap();
            while !done.load(Ordering::Relaxed) {
                notifier.notify().unwrap();
                notified.fetch_add(1, Ordering::SeqCst);
                std::hint::spin_loop();
            }
        })
    };
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
    let guard = waitset.attach_notification(&listener).unwrap();
    let start = Instant::now();
    let (mut wakes, mut lost) = (0u64, None);
    while start.elapsed() < RUN {
        let before = notified.load(Ordering::SeqCst);
        let mut fired = false;
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    fired |= id.has_event_from(&guard);
                    CallbackProgression::Continue
                },
                Duration::from_millis(100),
            )
            .unwrap();
        if fired {
            wakes += 1;
            listener.try_wait(|_| {}).unwrap();
        } else if notified.load(Ordering::SeqCst) > before {
            // 100 ms of notifications and no wake-up.
            lost = Some((wakes, notified.load(Ordering::SeqCst)));
            break;
        }
    }
    done.store(true, Ordering::Relaxed);
    notifier_thread.join().unwrap();
    drop(guard);
    drop(waitset);
    drop(listener);
    drop(event);
    drop(listener_node);
    assert_no_leftovers(&prefix);
    let (wakes, notifications) = lost.expect("no lost wake-up within the run (the race is rare)");
    eprintln!("lost wake-up after {wakes} wake-ups and {notifications} notifications");
}
