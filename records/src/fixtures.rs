//! Rows for unit tests, here and in the crates that write or read the records (feature `fixtures`): a nav
//! sample and a truth sample per `seq` whose errors are known, a raw sample per `seq` with every field set.

use protocol::payloads::{NavSample, RawSample, TruthSample};

/// Truth with an INS position error of 100 m·(−1)^seq and velocity error 1 m/s; the vehicle stands still.
pub fn truth(seq: u64) -> TruthSample {
    let sign = if seq.is_multiple_of(2) { 1.0 } else { -1.0 };
    TruthSample {
        seq,
        t_s: seq as f64,
        error_position_m: 100.0 * sign,
        error_velocity_mps: 1.0,
        ..TruthSample::zeroed()
    }
}

/// Nav with a compensated position error of 3 m (first two degraded with 50 m) and velocity error 0.
pub fn nav(seq: u64) -> NavSample {
    let degraded = seq < 2;
    NavSample {
        seq,
        t_s: seq as f64,
        position_m: if degraded { 50.0 } else { 3.0 },
        degraded: u8::from(degraded),
        origin_ns: 1_000_000 * seq,
        published_ns: 1_000_000 * seq + 100_000,
        ..NavSample::zeroed()
    }
}

/// A raw sample with every field set, each a different function of `seq`.
pub fn raw(seq: u64) -> RawSample {
    let x = seq as f64;
    let mut r = RawSample::zeroed();
    r.seq = seq;
    r.t_s = x * 0.01;
    [r.ins_velocity_mps, r.ins_angle_rad, r.ins_position_m] = [x.sin(), 1e-7 * x, 1e3 + x];
    [r.meter_velocity_mps, r.meter_angle_rad, r.meter_position_m] = [0.1 / (x + 1.0), -x, x * x];
    [r.sigma_velocity_mps, r.sigma_angle_rad, r.sigma_position_m] = [0.05, 1e-5, 30.0];
    r.meters_present = (seq % 8) as u8;
    r.sensor_instance = 0xDEAD_BEEF_0000 + seq / 1000;
    r.origin_ns = 1_000_000_007 * seq;
    r.intended_ns = 1_000_000_000 * seq;
    r
}
