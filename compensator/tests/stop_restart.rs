//! The compensator's loop in a thread of this test, on the real iceoryx2 bus under its own prefix, ended by its
//! own [`protocol::Stop`] (no signal, so no other loop of the test binary stops), then run again on the same run
//! directory and prefix: the restart path of `compensator::process` (the latest estimate comes from the service's
//! history, the histograms go on).

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use protocol::payloads::{Estimate, NavSample, RawSample};
use protocol::{Backpressure, Bus, BusConfig, Receiver, Sender, Stop, monotonic_ns, services};
use runtime::{LatencyHistogram, RunDir};
use scenario::Scenario;

/// Sensor instance of the test's raw samples.
const INSTANCE: u64 = 7;
/// The test's compensation id (an estimate of cycle 0, ending at the first cycle boundary).
const COMPENSATION_ID: u64 = 41;
/// How long the loop may take to return after its stop was requested.
const STOP_WITHIN: Duration = Duration::from_secs(1);

fn scenario_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/short.toml")
}

/// Starts `compensator::process::run` in a thread, stopped by `stop`.
fn start(prefix: &str, run_dir: &Path, stop: &Stop) -> JoinHandle<anyhow::Result<()>> {
    let config = BusConfig::new(prefix).with_stop(stop.clone());
    let run_dir = RunDir::new(run_dir);
    std::thread::spawn(move || {
        let scenario = Scenario::from_file(scenario_path())?;
        compensator::process::run(&scenario, config, &run_dir)
    })
}

/// Requests the stop and checks that the loop returns `Ok` within [`STOP_WITHIN`].
fn stop_and_join(stop: &Stop, handle: JoinHandle<anyhow::Result<()>>) {
    stop.request();
    let requested = Instant::now();
    while !handle.is_finished() {
        assert!(requested.elapsed() < STOP_WITHIN, "the loop did not return within {STOP_WITHIN:?} of its stop");
        std::thread::sleep(Duration::from_millis(5));
    }
    handle.join().expect("the loop panicked").expect("the loop failed");
}

/// Waits until `sender` has a subscriber (the compensator's) and connects to it; a publisher with history
/// delivers it then.
fn connect<T: protocol::Payload>(sender: &Sender<T>) {
    assert!(
        sender.wait_for_subscribers(1, Duration::from_secs(5)).unwrap(),
        "no subscriber on {}",
        sender.service_name()
    );
    sender.update_connections().unwrap();
}

fn raw(seq: u64) -> RawSample {
    let mut sample = RawSample::zeroed();
    sample.seq = seq;
    // After the first cycle boundary, where the test's estimate applies.
    sample.t_s = 600.0 + seq as f64;
    sample.sensor_instance = INSTANCE;
    sample.meters_present = 0b111;
    sample.origin_ns = monotonic_ns();
    sample.intended_ns = sample.origin_ns;
    sample
}

fn estimate() -> Estimate {
    let mut e = Estimate::zeroed();
    e.cycle = 0;
    e.t0_s = 0.0;
    e.t1_s = 600.0;
    e.compensation_id = COMPENSATION_ID;
    e.published_ns = monotonic_ns();
    e
}

/// The next `n` nav samples, within a few seconds.
fn receive(nav: &Receiver<NavSample>, n: usize) -> Vec<NavSample> {
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut got = Vec::new();
    while got.len() < n {
        assert!(Instant::now() < deadline, "only {} of {n} nav samples arrived", got.len());
        match nav.try_recv().unwrap() {
            Some(sample) => got.push(sample),
            None => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    got
}

#[test]
fn stops_on_its_own_stop_and_resumes_after_a_restart() {
    let prefix = format!("compensator-stop-{}", std::process::id());
    let run_dir = std::env::temp_dir().join(&prefix);
    let _ = std::fs::remove_dir_all(&run_dir);
    {
        let bus = Bus::open(BusConfig::new(&prefix), "test-feeder").unwrap();
        let raw_tx = bus.publisher(services::RAW, Backpressure::Discard).unwrap();
        let estimate_tx = bus.publisher(services::ESTIMATE, Backpressure::Discard).unwrap();
        let nav_rx = bus.subscriber(services::NAV).unwrap();

        // First run: the estimate, then raw samples 0..5; every nav sample uses the estimate's compensation.
        let first = Stop::new();
        let handle = start(&prefix, &run_dir, &first);
        connect(&estimate_tx);
        estimate_tx.send(estimate()).unwrap();
        connect(&raw_tx);
        // The estimate first: the compensator takes the newest estimate before the raw samples of a wake-up.
        std::thread::sleep(Duration::from_millis(200));
        for seq in 0..5 {
            raw_tx.send(raw(seq)).unwrap();
        }
        let nav = receive(&nav_rx, 5);
        assert_eq!(nav.iter().map(|n| n.seq).collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
        assert!(nav.iter().all(|n| n.compensation_id == COMPENSATION_ID), "{nav:?}");
        stop_and_join(&first, handle);
        assert!(!bus.stop_requested(), "the loop's stop stopped the test's bus too");

        // Restart on the same run directory and prefix: no new estimate is sent, the compensator gets it from
        // the estimate service's history; samples 5..10 follow.
        let second = Stop::new();
        let handle = start(&prefix, &run_dir, &second);
        connect(&estimate_tx);
        connect(&raw_tx);
        std::thread::sleep(Duration::from_millis(200));
        for seq in 5..10 {
            raw_tx.send(raw(seq)).unwrap();
        }
        let nav = receive(&nav_rx, 5);
        assert_eq!(nav.iter().map(|n| n.seq).collect::<Vec<_>>(), [5, 6, 7, 8, 9]);
        assert!(nav.iter().all(|n| n.compensation_id == COMPENSATION_ID), "{nav:?}");
        stop_and_join(&second, handle);

        // The restarted compensator continued the first run's histogram: it counts the samples of both runs.
        let raw_hop = LatencyHistogram::load(&RunDir::new(&run_dir).latency("raw_to_compensator")).unwrap();
        assert_eq!(raw_hop.map(|h| h.count()), Some(10));
    }
    let left = protocol::shm_entries_for_prefix(&prefix);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    // And iceoryx2's node counter of the throwaway prefix, which outlives every node by design.
    assert!(protocol::release_prefix(&prefix).unwrap(), "no node counter to release for {prefix}");
    std::fs::remove_dir_all(&run_dir).unwrap();
}
