//! `rogue-sensor`: a fault program for the bad-input tests. It stands in for sensor-sim as the one publisher
//! of `raw` (and `truth`) under a prefix and publishes the scenario's samples exactly as sensor-sim would
//! (same `Simulator`, same payloads, as fast as the consumers allow, nothing lost), but after every `--every`-th
//! valid sample it also publishes one bad sample, cycling through the kinds of [`KINDS`]. Every bad sample
//! carries the `seq` of an earlier valid sample (the one just before it, or for `old` its own), so consumers
//! that count by `seq` see a duplicate.
//!
//! ```text
//! rogue-sensor --prefix P --scenario FILE [--every N]     (N = 0: no bad samples; default 97)
//! ```
//!
//! At the end it prints one JSON object on stdout: `{"valid": n, "bad": {kind: count, ...}}`.

use protocol::payloads::RawSample;
use protocol::{Backpressure, Bus, BusConfig, services};
use scenario::Scenario;
use sensor_sim::Simulator;
use sensor_sim::publish::{raw_payload, truth_payload};
use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::Duration;

/// The kinds of bad sample, in the order they are sent.
const KINDS: [&str; 8] = [
    "nan_time",            // t = NaN
    "inf_ins",             // an INS indication +inf (t half a period later)
    "nan_meter",           // a meter reading NaN
    "inf_sigma",           // a meter σ +inf
    "zero_sigma",          // a meter σ 0
    "duplicate",           // the last valid sample again, bit for bit
    "old",                 // a sample five periods old again (its own seq)
    "same_seq_later_time", // valid values, the last seq, t half a period later
];

fn bad_sample(kind: &str, last: &RawSample, old: &RawSample, period_s: f64) -> RawSample {
    let mut s = *last;
    let later = last.t_s + 0.5 * period_s;
    match kind {
        "nan_time" => s.t_s = f64::NAN,
        "inf_ins" => (s.t_s, s.ins_position_m) = (later, f64::INFINITY),
        "nan_meter" => (s.t_s, s.meter_velocity_mps) = (later, f64::NAN),
        "inf_sigma" => (s.t_s, s.sigma_angle_rad) = (later, f64::INFINITY),
        "zero_sigma" => (s.t_s, s.sigma_position_m) = (later, 0.0),
        "duplicate" => {}
        "old" => s = *old,
        "same_seq_later_time" => s.t_s = later,
        other => unreachable!("kind {other}"),
    }
    s
}

fn run() -> Result<String, Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (mut prefix, mut scenario, mut every) = (None, None, 97u64);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--prefix" => prefix = Some(value()?),
            "--scenario" => scenario = Some(value()?),
            "--every" => every = value()?.parse()?,
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    let scenario = Scenario::from_file(scenario.ok_or("--scenario is required")?)?;
    let bus = Bus::open(BusConfig::new(prefix.ok_or("--prefix is required")?), "rogue-sensor")?;
    let raw = bus.publisher(services::RAW, Backpressure::Block)?;
    let truth = bus.publisher(services::TRUTH, Backpressure::Block)?;
    if !raw.wait_for_subscribers(3, Duration::from_secs(30))? {
        return Err("the estimator, compensator and recorder did not subscribe within 30 s".into());
    }
    let instance = 0x0bad_5eed_u64 ^ u64::from(std::process::id());
    let period_s = 1.0 / scenario.run().rate_hz;
    let mut sim = Simulator::new(&scenario);
    let mut history: Vec<RawSample> = Vec::new();
    let mut bad: BTreeMap<&str, u64> = BTreeMap::new();
    let mut valid = 0u64;
    let mut next_kind = 0;
    while let Some(sample) = sim.next_sample() {
        if bus.stop_requested() {
            break;
        }
        truth.send(truth_payload(&sample))?;
        let mut payload = raw_payload(&sample, instance);
        payload.origin_ns = protocol::monotonic_ns();
        payload.intended_ns = payload.origin_ns;
        raw.send(payload)?;
        valid += 1;
        history.push(payload);
        if every > 0 && sample.seq % every == every - 1 && history.len() > 5 {
            let kind = KINDS[next_kind % KINDS.len()];
            next_kind += 1;
            let mut b = bad_sample(kind, &payload, &history[history.len() - 6], period_s);
            b.origin_ns = protocol::monotonic_ns();
            b.intended_ns = b.origin_ns;
            raw.send(b)?;
            *bad.entry(kind).or_default() += 1;
        }
    }
    Ok(serde_json::json!({ "valid": valid, "bad": bad }).to_string())
}

fn main() -> ExitCode {
    match run() {
        Ok(report) => {
            println!("{report}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("rogue-sensor: {e}");
            ExitCode::from(2)
        }
    }
}
