//! The estimator ↔ supervisor lockstep with the process loops in threads of this test, on the real iceoryx2 bus
//! under the test's own prefix, each ended by its own [`protocol::Stop`] (no signal, so no other loop of the
//! test binary stops): sensor-sim's publisher, the estimator and the supervisor of `scenarios/short.toml`, paced
//! at [`SPEED`] (so the test can act between two cycle boundaries).
//!
//! - Undisturbed: every cycle's estimate is answered by a decision on that cycle, and the estimate of cycle
//!   k + 1 carries the command decided on cycle k (an estimator that went on without waiting would carry an
//!   older one).
//! - The supervisor stopped right after it answered cycle k, and started again on the same run directory only
//!   once the estimate of cycle k + 1 is out: the estimator waits for the decision on k + 1 (queuing the paced
//!   raw samples meanwhile), the restarted supervisor answers it from its checkpoint and the estimate
//!   history, and every estimate and decision equals the undisturbed run's bit for bit.

use std::path::Path;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use protocol::payloads::{Estimate, ModeCommand};
use protocol::{Bus, BusConfig, Receiver, Stop, services};
use runtime::RunDir;
use scenario::Scenario;

/// Simulated seconds per wall second: a 600 s cycle every 0.5 s, the 7200 s run in 6 s.
const SPEED: f64 = 1200.0;
/// How long one whole run may take.
const RUN_WITHIN: Duration = Duration::from_secs(60);
/// How long a loop may take to return after its stop was requested.
const STOP_WITHIN: Duration = Duration::from_secs(2);

fn scenario() -> Scenario {
    Scenario::from_file(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/short.toml")).unwrap()
}

type Loop = JoinHandle<anyhow::Result<()>>;

fn config(prefix: &str, stop: &Stop) -> BusConfig {
    BusConfig::new(prefix).with_stop(stop.clone())
}

fn start_estimator(prefix: &str, run_dir: &Path, stop: &Stop) -> Loop {
    let (config, run_dir) = (config(prefix, stop), RunDir::new(run_dir));
    std::thread::spawn(move || estimator::process::run(&scenario(), config, &run_dir))
}

fn start_supervisor(prefix: &str, run_dir: &Path, stop: &Stop) -> Loop {
    let (config, run_dir) = (config(prefix, stop), RunDir::new(run_dir));
    std::thread::spawn(move || supervisor::process::run(&scenario(), config, &run_dir))
}

fn start_sensor(prefix: &str, run_dir: &Path, stop: &Stop) -> Loop {
    let (config, run_dir) = (config(prefix, stop), RunDir::new(run_dir));
    let options = sensor_sim::publish::PublishOptions {
        wait_subscribers: 1,
        wait_timeout: Duration::from_secs(10),
        speed: Some(SPEED),
    };
    std::thread::spawn(move || sensor_sim::publish::run(&scenario(), config, &run_dir, &options))
}

/// Requests the stop and checks that the loop returns `Ok` within [`STOP_WITHIN`].
fn stop_and_join(name: &str, stop: &Stop, handle: Loop) {
    stop.request();
    let requested = Instant::now();
    while !handle.is_finished() {
        assert!(requested.elapsed() < STOP_WITHIN, "{name} did not return within {STOP_WITHIN:?} of its stop");
        std::thread::sleep(Duration::from_millis(5));
    }
    handle.join().unwrap_or_else(|_| panic!("{name} panicked")).unwrap_or_else(|e| panic!("{name} failed: {e:#}"));
}

/// What the test watches: the estimates and the mode commands, from a subscriber made before any loop starts.
struct Watch {
    estimates: Receiver<Estimate>,
    commands: Receiver<ModeCommand>,
    got_estimates: Vec<Estimate>,
    got_commands: Vec<ModeCommand>,
}

impl Watch {
    fn new(bus: &Bus) -> Watch {
        Watch {
            estimates: bus.subscriber(services::ESTIMATE).unwrap(),
            commands: bus.subscriber(services::MODE).unwrap(),
            got_estimates: Vec::new(),
            got_commands: Vec::new(),
        }
    }

    /// Takes what arrived until `done` holds (or fails after [`RUN_WITHIN`]); `what` names the wait.
    fn until(&mut self, what: &str, done: impl Fn(&Watch) -> bool) {
        let deadline = Instant::now() + RUN_WITHIN;
        while !done(self) {
            assert!(
                Instant::now() < deadline,
                "{what}: not within {RUN_WITHIN:?} ({} estimates, {} commands)",
                self.got_estimates.len(),
                self.got_commands.len()
            );
            while let Some(e) = self.estimates.try_recv().unwrap() {
                self.got_estimates.push(e);
            }
            while let Some(c) = self.commands.try_recv().unwrap() {
                self.got_commands.push(c);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn decided(&self, cycle: u64) -> bool {
        self.got_commands.iter().any(|c| c.decided_at_cycle == cycle)
    }

    /// The commands, each once: a restarted supervisor publishes its last command again, unchanged.
    fn decisions(&self) -> Vec<ModeCommand> {
        let mut once: Vec<ModeCommand> = Vec::new();
        for c in &self.got_commands {
            match once.iter().find(|o| o.seq == c.seq) {
                Some(o) => assert_eq!(format!("{:?}", timeless_command(o)), format!("{:?}", timeless_command(c))),
                None => once.push(*c),
            }
        }
        once
    }

    /// One estimate per cycle, in order (a restarted supervisor may see one twice; the test's subscriber
    /// must not).
    fn estimates_by_cycle(&self) -> Vec<Estimate> {
        let cycles: Vec<u64> = self.got_estimates.iter().map(|e| e.cycle).collect();
        assert_eq!(cycles, (0..cycles.len() as u64).collect::<Vec<_>>(), "estimates out of order or repeated");
        self.got_estimates.clone()
    }
}

/// What of an estimate must not depend on the processes' timing, as text (bit for bit, NaN included): all but
/// the publication stamps.
fn timeless(e: &Estimate) -> String {
    format!("{:?}", Estimate { last_raw_origin_ns: 0, published_ns: 0, ..*e })
}

/// A command without its time stamp.
fn timeless_command(c: &ModeCommand) -> ModeCommand {
    ModeCommand { decided_ns: 0, ..*c }
}

/// Runs the short scenario through sensor, estimator and supervisor; with `restart_after = Some(k)` the
/// supervisor is stopped as soon as it answered cycle k and started again once the estimate of cycle k + 1
/// is out. Returns the estimates, the
/// commands and the estimator's stats file; nothing may be left in shared memory.
fn run(name: &str, restart_after: Option<u64>) -> (Vec<Estimate>, Vec<ModeCommand>, serde_json::Value) {
    let prefix = format!("lockstep-{name}-{}", std::process::id());
    let run_dir = std::env::temp_dir().join(&prefix);
    let _ = std::fs::remove_dir_all(&run_dir);
    let cycles = scenario().cycle_count();
    let result = {
        let bus = Bus::open(BusConfig::new(&prefix), "test-watch").unwrap();
        let mut watch = Watch::new(&bus);
        let (estimator_stop, mut supervisor_stop, sensor_stop) = (Stop::new(), Stop::new(), Stop::new());
        let estimator = start_estimator(&prefix, &run_dir, &estimator_stop);
        let mut supervisor = start_supervisor(&prefix, &run_dir, &supervisor_stop);
        let sensor = start_sensor(&prefix, &run_dir, &sensor_stop);
        if let Some(k) = restart_after {
            watch.until(&format!("the decision on cycle {k}"), |w| w.decided(k));
            stop_and_join("the supervisor", &supervisor_stop, supervisor);
            assert!(!bus.stop_requested(), "the supervisor's stop stopped the test's bus too");
            watch.until(&format!("cycle {}'s estimate with the supervisor down", k + 1), |w| {
                w.got_estimates.iter().any(|e| e.cycle == k + 1)
            });
            assert!(!watch.decided(k + 1), "a decision on cycle {} with the supervisor down", k + 1);
            supervisor_stop = Stop::new();
            supervisor = start_supervisor(&prefix, &run_dir, &supervisor_stop);
        }
        watch.until("every cycle's estimate and decision", |w| {
            w.got_estimates.len() as u64 >= cycles && (0..cycles).all(|c| w.decided(c))
        });
        stop_and_join("sensor-sim", &sensor_stop, sensor);
        stop_and_join("the estimator", &estimator_stop, estimator);
        stop_and_join("the supervisor", &supervisor_stop, supervisor);
        let stats: serde_json::Value =
            serde_json::from_slice(&std::fs::read(RunDir::new(&run_dir).stats("estimator")).unwrap()).unwrap();
        assert_eq!(stats["mode_commands"], watch.got_commands.len(), "the estimator took every command sent: {stats}");
        (watch.estimates_by_cycle(), watch.decisions(), stats)
    };
    let left = protocol::shm_entries_for_prefix(&prefix);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    // And iceoryx2's node counter of the throwaway prefix, which outlives every node by design.
    assert!(protocol::release_prefix(&prefix).unwrap(), "no node counter to release for {prefix}");
    std::fs::remove_dir_all(&run_dir).unwrap();
    result
}

/// Every cycle answered, in order, by one decision each; the next estimate carries it; the estimator never
/// timed out waiting.
fn check_lockstep(estimates: &[Estimate], commands: &[ModeCommand], stats: &serde_json::Value) {
    let cycles = scenario().cycle_count();
    assert_eq!(estimates.len() as u64, cycles);
    let decided: Vec<u64> = commands.iter().map(|c| c.decided_at_cycle).collect();
    assert_eq!(decided, (0..cycles).collect::<Vec<_>>(), "one decision per cycle, in order");
    for (e, next) in estimates.iter().zip(&estimates[1..]) {
        let command = &commands[e.cycle as usize];
        assert_eq!(
            next.mode_command_seq, command.seq,
            "cycle {} did not use the decision on cycle {}",
            next.cycle, e.cycle
        );
        assert_eq!(next.mode, command.mode, "cycle {}'s mode is not the one decided on cycle {}", next.cycle, e.cycle);
    }
    assert_eq!(stats["mode_commands_refused"], 0, "{stats}");
}

#[test]
fn every_cycle_waits_for_its_decision_and_a_restarted_supervisor_changes_nothing() {
    let (estimates, commands, stats) = run("steady", None);
    check_lockstep(&estimates, &commands, &stats);
    assert!(
        commands.iter().any(|c| c.mode != commands[0].mode),
        "the short scenario switches modes (its gyro step): a lockstep that never switched proves little"
    );

    let (restarted, restarted_commands, restarted_stats) = run("restart", Some(3));
    check_lockstep(&restarted, &restarted_commands, &restarted_stats);
    for (a, b) in estimates.iter().zip(&restarted) {
        assert!(timeless(a) == timeless(b), "cycle {}: the estimate differs after the supervisor's restart", a.cycle);
    }
    let text =
        |commands: &[ModeCommand]| commands.iter().map(|c| format!("{:?}", timeless_command(c))).collect::<Vec<_>>();
    assert_eq!(text(&commands), text(&restarted_commands), "the decisions differ after the supervisor's restart");
}
