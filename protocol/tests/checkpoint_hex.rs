//! The hex text of the write-ahead checkpoints (`payloads::to_hex`) is a file format: a restarted estimator
//! or supervisor reads the checkpoint an earlier build wrote. The fixtures in `tests/data/` were written by the
//! first codec (hand-written, before `bytemuck`); today's must read them back and write them byte for byte.

use protocol::payloads::{Estimate, HexError, ModeCommand, from_hex, to_hex};

/// An estimate with every field set to a value of its own (no two equal, signs and fractions mixed).
fn estimate() -> Estimate {
    let mut e = Estimate {
        cycle: 41,
        mode: 1,
        active_mask: 0b0001_1100,
        rank: 3,
        n_unobservable: 2,
        t0_s: 1200.0,
        t1_s: 1500.25,
        n_measurements: 90_001,
        residual_chi2: 87.125,
        dof: 86.0,
        compensation_origin_s: -0.5,
        compensation_id: 7,
        mode_command_seq: 3,
        last_raw_seq: 150_024,
        last_raw_origin_ns: 81_234_000_123,
        published_ns: 81_262_000_456,
        meters_in_use: 0b101,
        reformed_dropped_mask: 0b10,
        meters_degraded: 0b1,
        ..Estimate::zeroed()
    };
    for i in 0..8 {
        let x = i as f64;
        e.delta[i] = 1e-3 * (x - 3.5);
        e.sigma[i] = 1e-4 * (x + 1.0);
        e.consider_sigma[i] = -2e-5 * (x + 0.25);
        e.compensation[i] = 3.0e-6 * x - 1.0;
    }
    for k in 0..64 {
        let x = k as f64;
        e.covariance[k] = (x - 31.5) * 1e-9;
        e.compensation_covariance[k] = x.sqrt() * 1e-7;
    }
    for k in 0..16 {
        e.unobservable[k] = (k as f64 - 7.0) / 8.0;
    }
    e
}

fn mode_command() -> ModeCommand {
    ModeCommand {
        seq: 12,
        mode: 1,
        active_mask: 0b0001_1100,
        forget_prior: 1,
        decided_at_cycle: 40,
        monitored_param: 5,
        reason_code: 2,
        statistic: -4.75,
        threshold_low: -2.9444389791664403,
        threshold_high: 2.251291798606495,
        decided_ns: 81_300_000_789,
        ..ModeCommand::zeroed()
    }
}

fn fixture(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).trim_end().to_string()
}

#[test]
fn an_estimate_checkpoint_of_the_first_codec_reads_back_and_writes_byte_for_byte() {
    let old = fixture("estimate.v2.hex");
    assert_eq!(from_hex::<Estimate>(&old).expect("reads"), estimate());
    assert_eq!(to_hex(&estimate()), old);
}

#[test]
fn a_mode_command_checkpoint_of_the_first_codec_reads_back_and_writes_byte_for_byte() {
    let old = fixture("mode_command.v1.hex");
    assert_eq!(from_hex::<ModeCommand>(&old).expect("reads"), mode_command());
    assert_eq!(to_hex(&mode_command()), old);
}

#[test]
fn a_bad_checkpoint_says_what_is_wrong() {
    assert_eq!(from_hex::<ModeCommand>("00ff"), Err(HexError::Length { expected: 128, found: 4 }));
    assert_eq!(from_hex::<ModeCommand>("é").unwrap_err().to_string(), "expected 128 hex digits, found 2 characters");
    let mut text = to_hex(&mode_command());
    text.replace_range(6..8, "zz");
    assert_eq!(from_hex::<ModeCommand>(&text), Err(HexError::Digit { offset: 6 }));
    assert_eq!(HexError::Digit { offset: 6 }.to_string(), "not hex at 6");
}
