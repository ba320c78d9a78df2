//! The recorder's memory does not grow with the run: a [`Recorder`] fed 10 million synthetic samples in this
//! process (raw, truth and nav per sample, an estimate every 100 000), writing its nav record as Arrow batches
//! (to `io::sink()`, so the test writes nothing to disk), has the same peak RSS after 10 M samples as after 1 M.
//!
//! This is a memory test, not a timing test: it prints the CPU time per sample it measured but asserts nothing
//! about time. Tolerance: the peak may grow by at most 16 MiB from 1 M to 10 M samples (allocator noise and one
//! more Arrow batch in flight; everything that grew with the run — a per-sample set, the parsed record — would
//! add hundreds of MiB here).

use std::io::Sink as Nowhere;
use std::path::Path;

use protocol::payloads::{Estimate, ModeCommand, NavSample, RawSample, TruthSample};
use recorder::recorder::{Expected, Recorder};
use recorder::usage::Usage;
use recorder::{RecorderError, Sink};
use records::NavRow;
use records::arrow_nav::{ArrowNavWriter, BATCH_ROWS};

/// The Arrow writer of the real record, writing into nothing.
struct ArrowToNowhere(ArrowNavWriter<Nowhere>);

impl Sink for ArrowToNowhere {
    fn nav(&mut self, row: &NavRow) -> Result<(), RecorderError> {
        Ok(self.0.push(row)?)
    }
    fn cycle(&mut self, _: &Estimate) -> Result<(), RecorderError> {
        Ok(())
    }
    fn mode(&mut self, _: &ModeCommand) -> Result<(), RecorderError> {
        Ok(())
    }
    fn flush(&mut self) -> Result<(), RecorderError> {
        Ok(self.0.flush()?)
    }
    fn end_cycle(&mut self) -> Result<(), RecorderError> {
        Ok(self.0.write_waiting()?)
    }
    fn finish(&mut self) -> Result<(), RecorderError> {
        Ok(self.0.finish()?)
    }
}

const RATE_HZ: f64 = 100.0;
const CYCLE: u64 = 100_000;

fn feed(r: &mut Recorder<ArrowToNowhere>, seqs: std::ops::Range<u64>) {
    for seq in seqs {
        let t_s = seq as f64 / RATE_HZ;
        let ns = 1_000 * seq;
        let ins_error_m = 300.0 * (t_s / 5000.0).sin();
        let raw = RawSample { seq, t_s, origin_ns: ns, intended_ns: ns, ..RawSample::zeroed() };
        let truth = TruthSample {
            seq,
            t_s,
            error_position_m: ins_error_m,
            vehicle_position_m: 10.0 * t_s,
            ..TruthSample::zeroed()
        };
        let nav = NavSample {
            seq,
            t_s,
            position_m: 10.0 * t_s + 5.0 * (t_s / 900.0).sin(),
            sigma_position_m: 8.0,
            origin_ns: ns,
            published_ns: ns + 100,
            degraded: u8::from(seq < CYCLE),
            ..NavSample::zeroed()
        };
        r.on_truth(&truth).unwrap();
        r.on_raw(&raw, ns + 200).unwrap();
        r.on_nav(&nav, ns + 300).unwrap();
        if (seq + 1) % CYCLE == 0 {
            let cycle = seq / CYCLE;
            let e = Estimate {
                cycle,
                mode: model::Mode::Reduced.wire(),
                t0_s: (cycle * CYCLE) as f64 / RATE_HZ,
                ..Estimate::zeroed()
            };
            r.on_estimate(&e).unwrap();
        }
    }
}

#[test]
fn peak_memory_is_the_same_at_1m_and_10m_samples() {
    let n: u64 = 10_000_000;
    let expected = Expected { samples: n, cycles: n / CYCLE, duration_s: n as f64 / RATE_HZ };
    let writer = ArrowNavWriter::new(Path::new("nowhere.arrow"), std::io::sink(), BATCH_ROWS).unwrap();
    let mut r = Recorder::new(expected, ArrowToNowhere(writer));

    let before = Usage::now();
    feed(&mut r, 0..1_000_000);
    let at_1m = Usage::now();
    feed(&mut r, 1_000_000..n);
    r.finish().unwrap();
    let at_10m = Usage::now();

    let c = r.counts();
    assert!(r.is_complete());
    assert_eq!((c.nav, c.lost, c.nav_without_truth), (n, 0, 0));
    assert_eq!(r.seq_ranges(), (1, 1), "a stream without gaps is one range");
    assert_eq!(r.decimation().samples(), n);
    assert_eq!(r.latencies().raw_to_nav.count(), n);
    let ns_per_sample = (at_10m.cpu_s() - before.cpu_s()) * 1e9 / n as f64;
    eprintln!(
        "peak RSS: {} KiB at start, {} KiB after 1 M samples, {} KiB after 10 M; CPU {ns_per_sample:.0} ns per sample \
         (raw + truth + nav + Arrow batch)",
        before.max_rss_kib, at_1m.max_rss_kib, at_10m.max_rss_kib
    );
    let growth_kib = at_10m.max_rss_kib.saturating_sub(at_1m.max_rss_kib);
    assert!(growth_kib <= 16 * 1024, "peak RSS grew by {growth_kib} KiB from 1 M to 10 M samples");
    assert!(at_10m.max_rss_kib < 100 * 1024, "peak RSS {} KiB", at_10m.max_rss_kib);
}
