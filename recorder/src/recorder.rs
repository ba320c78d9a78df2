//! [`Recorder`]: the recorder's state without IPC. `run.rs` feeds it every sample it drains (`on_raw`,
//! `on_truth`, `on_nav`, `on_estimate`, `on_mode`); the tests feed it by hand. It joins nav with truth, writes
//! the records to a [`Sink`], counts, measures latency, accumulates the error statistics, and knows when the run
//! is complete.

use std::collections::BTreeMap;

use protocol::payloads::{Estimate, ModeCommand, NavSample, RawSample, TruthSample};
use runtime::LatencyHistogram;
use scenario::Scenario;

use crate::error::RecorderError;
pub use records::summary::{Expected, SampleCounts};
use records::{Decimation, Hop, NavRow};

use crate::join::Join;
use crate::sink::Sink;
use crate::stats::{NavErrorStats, SeqSet};
use records::CycleRow;

/// What a complete run of `scenario` delivers.
pub fn expected_of(scenario: &Scenario) -> Expected {
    Expected { samples: scenario.sample_count(), cycles: scenario.cycle_count(), duration_s: scenario.run().duration_s }
}

/// The histograms the recorder measures itself (ns inside, reported in µs).
#[derive(Default)]
pub struct Latencies {
    /// [`Hop::RawToNav`]: `nav.origin_ns` to the recorder's reception.
    pub raw_to_nav: LatencyHistogram,
    /// [`Hop::RawToNavIntended`]: from the raw sample's intended send time (`raw.intended_ns`, set by a paced
    /// sensor-sim) to the recorder's reception of its nav sample, so a late sender counts too (no coordinated
    /// omission). A nav sample may arrive before its own raw sample (the compensator was served first): its
    /// reception time waits for the raw sample then. Nav samples whose raw sample never arrives are left out.
    pub raw_to_nav_intended: LatencyHistogram,
    /// [`Hop::RawToRecorder`]: `raw.origin_ns` to the recorder's reception of the raw sample.
    pub raw_to_recorder: LatencyHistogram,
    /// [`Hop::NavToRecorder`]: `nav.published_ns` to the recorder's reception.
    pub nav_to_recorder: LatencyHistogram,
}

impl Latencies {
    /// (hop, histogram) of each.
    pub fn named(&self) -> [(Hop, &LatencyHistogram); 4] {
        [
            (Hop::RawToNav, &self.raw_to_nav),
            (Hop::RawToNavIntended, &self.raw_to_nav_intended),
            (Hop::RawToRecorder, &self.raw_to_recorder),
            (Hop::NavToRecorder, &self.nav_to_recorder),
        ]
    }
}

impl std::fmt::Debug for Latencies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Latencies")
            .field("raw_to_nav", &self.raw_to_nav.count())
            .field("raw_to_nav_intended", &self.raw_to_nav_intended.count())
            .field("raw_to_recorder", &self.raw_to_recorder.count())
            .field("nav_to_recorder", &self.nav_to_recorder.count())
            .finish()
    }
}

/// The recorder's state (see the module docs). `S` is where the records go.
pub struct Recorder<S: Sink> {
    expected: Expected,
    sink: S,
    raw: SeqSet,
    nav: SeqSet,
    raw_received: u64,
    truth_received: u64,
    nav_received: u64,
    degraded: u64,
    join: Join,
    rows: Vec<NavRow>,
    uncompensated: NavErrorStats,
    compensated: NavErrorStats,
    compensated_nominal: NavErrorStats,
    decimation: Decimation,
    estimates: BTreeMap<u64, Estimate>,
    estimates_received: u64,
    estimate_duplicates: u64,
    commands: BTreeMap<u64, ModeCommand>,
    commands_received: u64,
    latency: Latencies,
    /// For [`Hop::RawToNavIntended`], at `seq % INTENDED_SLOTS`: whichever of a sample's raw and nav arrived first.
    intended: Box<[(u64, FirstStamp)]>,
    restored_without_truth: u64,
    newest_t_s: Option<f64>,
    /// Whether the run has truth (`false`: a replayed or real source; nav rows are written at once, without it).
    truth: bool,
}

/// Samples whose first stamp (raw or nav) is remembered until the other one arrives.
const INTENDED_SLOTS: usize = 1 << 16;

/// What arrived first of a sample's raw and nav, for the open-loop latency.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FirstStamp {
    None,
    /// The raw sample, with its intended send time \[ns\].
    Intended(u64),
    /// The nav sample, with its reception time \[ns\].
    NavReceived(u64),
}

impl<S: Sink> Recorder<S> {
    /// A recorder expecting `expected`, writing its records to `sink`.
    pub fn new(expected: Expected, sink: S) -> Recorder<S> {
        Recorder::with_join(expected, sink, Join::default())
    }

    /// Like [`Recorder::new`] with a join of another capacity.
    pub fn with_join(expected: Expected, sink: S, join: Join) -> Recorder<S> {
        Recorder {
            expected,
            sink,
            raw: SeqSet::new(),
            nav: SeqSet::new(),
            raw_received: 0,
            truth_received: 0,
            nav_received: 0,
            degraded: 0,
            join,
            rows: Vec::new(),
            uncompensated: NavErrorStats::default(),
            compensated: NavErrorStats::default(),
            compensated_nominal: NavErrorStats::default(),
            decimation: Decimation::new(expected.duration_s),
            estimates: BTreeMap::new(),
            estimates_received: 0,
            estimate_duplicates: 0,
            commands: BTreeMap::new(),
            commands_received: 0,
            latency: Latencies::default(),
            intended: vec![(u64::MAX, FirstStamp::None); INTENDED_SLOTS].into_boxed_slice(),
            restored_without_truth: 0,
            newest_t_s: None,
            truth: true,
        }
    }

    /// The same recorder for a run without truth (a replayed record or real data): a nav sample is written at
    /// once without a truth sample and is not counted in `nav_without_truth`; there are no errors against truth.
    pub fn without_truth(mut self) -> Recorder<S> {
        self.truth = false;
        self
    }

    /// Whether the run has truth (see [`Recorder::without_truth`]).
    pub fn has_truth(&self) -> bool {
        self.truth
    }

    /// A raw sample received at `now_ns` (`CLOCK_MONOTONIC`): counted, its seq tracked, raw → recorder latency;
    /// the first one of its `seq` goes to the raw record ([`Sink::raw`]).
    pub fn on_raw(&mut self, raw: &RawSample, now_ns: u64) -> Result<(), RecorderError> {
        self.raw_received += 1;
        if self.raw.insert(raw.seq) {
            self.latency.raw_to_recorder.record_since(raw.origin_ns, now_ns);
            self.sink.raw(raw)?;
        }
        let slot = &mut self.intended[raw.seq as usize % INTENDED_SLOTS];
        match *slot {
            (seq, FirstStamp::NavReceived(nav_ns)) if seq == raw.seq => {
                self.latency.raw_to_nav_intended.record_since(raw.intended_ns, nav_ns);
                *slot = (seq, FirstStamp::None);
            }
            _ => *slot = (raw.seq, FirstStamp::Intended(raw.intended_ns)),
        }
        Ok(())
    }

    /// A truth sample: joined with its nav sample.
    pub fn on_truth(&mut self, truth: &TruthSample) -> Result<(), RecorderError> {
        self.truth_received += 1;
        let rows = &mut self.rows;
        self.join.truth(*truth, &mut |row| rows.push(row));
        self.write_rows()
    }

    /// A nav sample received at `now_ns`: duplicates are counted and ignored; otherwise raw → nav and nav →
    /// recorder latency are recorded and the sample is joined with its truth.
    pub fn on_nav(&mut self, nav: &NavSample, now_ns: u64) -> Result<(), RecorderError> {
        self.nav_received += 1;
        if !self.nav.insert(nav.seq) {
            return Ok(());
        }
        if nav.degraded != 0 {
            self.degraded += 1;
        }
        self.latency.raw_to_nav.record_since(nav.origin_ns, now_ns);
        let slot = &mut self.intended[nav.seq as usize % INTENDED_SLOTS];
        match *slot {
            (seq, FirstStamp::Intended(intended_ns)) if seq == nav.seq => {
                self.latency.raw_to_nav_intended.record_since(intended_ns, now_ns);
                *slot = (seq, FirstStamp::None);
            }
            _ => *slot = (nav.seq, FirstStamp::NavReceived(now_ns)),
        }
        self.latency.nav_to_recorder.record_since(nav.published_ns, now_ns);
        let latency_us = now_ns.saturating_sub(nav.origin_ns) as f64 / 1000.0;
        if !self.truth {
            self.rows.push(NavRow { nav: *nav, truth: None, latency_us });
            return self.write_rows();
        }
        let rows = &mut self.rows;
        self.join.nav(*nav, latency_us, &mut |row| rows.push(row));
        self.write_rows()
    }

    /// An estimate: kept per cycle (a later one for the same cycle replaces it) and written to the cycle record
    /// unless it is the same estimate again (as the service history delivers after a restart: same
    /// `cycles.csv` line); the records are written out (an estimate ends a cycle: [`Sink::end_cycle`]).
    pub fn on_estimate(&mut self, estimate: &Estimate) -> Result<(), RecorderError> {
        self.estimates_received += 1;
        let again = match self.estimates.insert(estimate.cycle, *estimate) {
            Some(previous) => {
                self.estimate_duplicates += 1;
                CycleRow::of(&previous) == CycleRow::of(estimate)
            }
            None => false,
        };
        if !again {
            self.sink.cycle(estimate)?;
        }
        self.sink.end_cycle()
    }

    /// A mode command: kept by `seq`; written to the mode record the first time its `seq` is seen.
    pub fn on_mode(&mut self, command: &ModeCommand) -> Result<(), RecorderError> {
        self.commands_received += 1;
        if self.commands.insert(command.seq, *command).is_none() {
            self.sink.mode(command)?;
        }
        Ok(())
    }

    /// Flushes the records.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        self.sink.flush()
    }

    /// Ends the run: nav samples still waiting for truth are written without it; the records are finished
    /// (an Arrow file gets its footer).
    pub fn finish(&mut self) -> Result<(), RecorderError> {
        let rows = &mut self.rows;
        self.join.finish(&mut |row| rows.push(row));
        self.write_rows()?;
        self.sink.finish()
    }

    /// Whether the run is complete: nav for every sample `0..expected.samples` and an estimate for every cycle
    /// `0..expected.cycles`.
    pub fn is_complete(&self) -> bool {
        self.nav.covers(self.expected.samples) && self.has_all_cycles()
    }

    /// Whether the supervisor's decision on the last cycle (`decided_at_cycle` = cycles − 1) has arrived: it
    /// crosses the `mode_*` hops after the last estimate, so a complete run waits a moment for it too.
    pub fn has_last_decision(&self) -> bool {
        let c = self.expected.cycles;
        c == 0 || self.commands.values().any(|m| m.decided_at_cycle + 1 >= c)
    }

    /// Nav samples waiting in the join for their truth sample.
    pub fn navs_waiting_for_truth(&self) -> usize {
        self.join.waiting().1
    }

    /// Whether an estimate arrived for every cycle `0..expected.cycles`.
    pub fn has_all_cycles(&self) -> bool {
        let c = self.expected.cycles;
        c == 0 || self.estimates.range(..c).count() as u64 == c
    }

    /// Whether the last sample of the scenario (`seq` = samples − 1) has arrived as raw or as nav: from then
    /// on, only late nav samples and the final estimate are still to come.
    pub fn input_ended(&self) -> bool {
        let last = self.expected.samples.saturating_sub(1);
        self.raw.max().is_some_and(|m| m >= last) || self.nav.max().is_some_and(|m| m >= last)
    }

    /// What the run expects.
    pub fn expected(&self) -> Expected {
        self.expected
    }

    /// The counts of the `samples` object of `summary.json`.
    pub fn counts(&self) -> SampleCounts {
        let raw_gaps = self.raw.gaps();
        let raw_without_nav = self.raw.count_not_in(&self.nav);
        let negative = self.latency.named().iter().map(|(_, h)| h.negative).sum();
        SampleCounts {
            raw: self.raw_received,
            truth: self.truth_received,
            nav: self.nav_received,
            estimates: self.estimates_received,
            mode_commands: self.commands_received,
            lost: raw_gaps + raw_without_nav,
            raw_gaps,
            raw_without_nav,
            nav_missing: self.expected.samples - self.nav.count_below(self.expected.samples),
            degraded: self.degraded,
            nav_without_truth: self.join.nav_without_truth() + self.restored_without_truth,
            truth_without_nav: self.join.unmatched_truth(),
            raw_duplicates: self.raw.duplicates(),
            nav_duplicates: self.nav.duplicates(),
            estimate_duplicates: self.estimate_duplicates,
            negative_latency: negative,
        }
    }

    /// Uncompensated (INS) error against truth over all joined samples.
    pub fn uncompensated(&self) -> &NavErrorStats {
        &self.uncompensated
    }

    /// Compensated error against truth over all joined samples.
    pub fn compensated(&self) -> &NavErrorStats {
        &self.compensated
    }

    /// Compensated error over the joined samples not flagged degraded.
    pub fn compensated_nominal(&self) -> &NavErrorStats {
        &self.compensated_nominal
    }

    /// The latest estimate of each cycle, by cycle.
    pub fn estimates(&self) -> &BTreeMap<u64, Estimate> {
        &self.estimates
    }

    /// What the analysis needs of this recorder for the summary (`analysis::summary::build`).
    pub fn recorded(&self) -> analysis::Recorded<'_> {
        analysis::Recorded {
            expected: self.expected(),
            complete: self.is_complete(),
            counts: self.counts(),
            estimates: self.estimates(),
            commands: self.commands(),
            nav_error: self.has_truth().then(|| records::summary::NavErrorSection {
                uncompensated: self.uncompensated().report(),
                compensated: self.compensated().report(),
                compensated_nominal: self.compensated_nominal().report(),
            }),
            latencies: self.latencies().named(),
        }
    }

    /// The mode commands received, by `seq`.
    pub fn commands(&self) -> &BTreeMap<u64, ModeCommand> {
        &self.commands
    }

    /// The decimated series the position picture draws (every joined nav sample so far).
    pub fn decimation(&self) -> &Decimation {
        &self.decimation
    }

    /// Distinct nav samples received (restored ones included).
    pub fn nav_distinct(&self) -> u64 {
        self.nav.distinct()
    }

    /// The latest nav sample's simulated time \[s\] and the newest estimate (the highest cycle), for progress.
    pub fn newest(&self) -> (Option<f64>, Option<&Estimate>) {
        (self.newest_t_s, self.estimates.values().next_back())
    }

    /// Raw samples never received so far (gaps in `seq` below the largest seen): the progress file's `lost`.
    pub fn lost_so_far(&self) -> u64 {
        self.raw.gaps()
    }

    /// Ranges held by the sequence sets of raw and nav (what their memory grows with: gaps).
    pub fn seq_ranges(&self) -> (usize, usize) {
        (self.raw.ranges(), self.nav.ranges())
    }

    /// The latency histograms measured by the recorder.
    pub fn latencies(&self) -> &Latencies {
        &self.latency
    }

    /// The sink (e.g. to inspect what a test recorder wrote).
    pub fn sink(&self) -> &S {
        &self.sink
    }

    /// A nav row recorded by an earlier start of the recorder in this run (read back from `nav.csv`): counted
    /// as if received now, without writing it again. Its raw sample is taken as received too (the records do
    /// not keep raw samples), and its truth sample if the row has one; a duplicate `seq` is ignored.
    pub fn restore_nav(&mut self, row: &NavRow) {
        if !self.nav.insert(row.nav.seq) {
            return;
        }
        self.nav_received += 1;
        self.raw_received += 1;
        self.raw.insert(row.nav.seq);
        if row.truth.is_some() {
            self.truth_received += 1;
        } else if self.truth {
            self.restored_without_truth += 1;
        }
        if row.nav.degraded != 0 {
            self.degraded += 1;
        }
        self.account(row);
    }

    /// An estimate recorded by an earlier start (read back from `cycles.csv`), without writing it again.
    pub fn restore_estimate(&mut self, estimate: &Estimate) {
        self.estimates_received += 1;
        if self.estimates.insert(estimate.cycle, *estimate).is_some() {
            self.estimate_duplicates += 1;
        }
    }

    /// A mode command recorded by an earlier start (read back from `modes.csv`), without writing it again.
    pub fn restore_mode(&mut self, command: &ModeCommand) {
        self.commands_received += 1;
        self.commands.insert(command.seq, *command);
    }

    /// The latency histograms, to merge those an earlier start saved.
    pub fn latencies_mut(&mut self) -> &mut Latencies {
        &mut self.latency
    }

    fn account(&mut self, row: &NavRow) {
        self.decimation.add(row);
        if row.nav.t_s.is_finite() && self.newest_t_s.is_none_or(|t| row.nav.t_s > t) {
            self.newest_t_s = Some(row.nav.t_s);
        }
        if row.truth.is_some() {
            self.uncompensated.add(row.uncompensated_error_position_m(), row.uncompensated_error_velocity_mps());
            let (p, v) = (row.compensated_error_position_m(), row.compensated_error_velocity_mps());
            self.compensated.add(p, v);
            if row.nav.degraded == 0 {
                self.compensated_nominal.add(p, v);
            }
        }
    }

    fn write_rows(&mut self) -> Result<(), RecorderError> {
        let rows = std::mem::take(&mut self.rows);
        for row in &rows {
            self.account(row);
            self.sink.nav(row)?;
        }
        self.rows = rows;
        self.rows.clear();
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::sink::NullSink;
    use model::Mode;

    /// A sink that keeps what it is given.
    #[derive(Default)]
    pub(crate) struct MemorySink {
        pub navs: Vec<NavRow>,
        pub cycles: Vec<u64>,
        pub modes: Vec<u64>,
        pub flushes: usize,
    }

    impl Sink for MemorySink {
        fn nav(&mut self, row: &NavRow) -> Result<(), RecorderError> {
            self.navs.push(*row);
            Ok(())
        }
        fn cycle(&mut self, e: &Estimate) -> Result<(), RecorderError> {
            self.cycles.push(e.cycle);
            Ok(())
        }
        fn mode(&mut self, c: &ModeCommand) -> Result<(), RecorderError> {
            self.modes.push(c.seq);
            Ok(())
        }
        fn flush(&mut self) -> Result<(), RecorderError> {
            self.flushes += 1;
            Ok(())
        }
    }

    pub(crate) fn raw(seq: u64) -> RawSample {
        RawSample { seq, t_s: seq as f64, origin_ns: 1_000_000 * seq, ..RawSample::zeroed() }
    }

    /// The nav and truth samples of the records' unit tests (compensated position error 3 m, the first two
    /// degraded with 50 m; INS position error 100 m·(−1)^seq).
    pub(crate) use records_fixtures::{estimate, nav, truth};

    #[test]
    fn joins_counts_and_errors() {
        let mut r = Recorder::new(Expected { samples: 10, cycles: 1, duration_s: 10.0 }, MemorySink::default());
        for seq in 0..10 {
            if seq == 4 {
                continue; // raw 4 lost to the recorder, but its nav arrives
            }
            r.on_raw(&raw(seq), 1_000_000 * seq + 20_000).unwrap();
        }
        for seq in 0..10 {
            if seq != 6 {
                r.on_truth(&truth(seq)).unwrap(); // truth 6 lost
            }
            if seq != 8 {
                r.on_nav(&nav(seq), 1_000_000 * seq + 500_000).unwrap(); // nav 8 lost
            }
        }
        r.on_nav(&nav(3), 99_000_000).unwrap(); // a duplicate, ignored
        assert!(!r.is_complete());
        assert!(r.input_ended());
        r.finish().unwrap();

        let c = r.counts();
        assert_eq!((c.raw, c.truth, c.nav), (9, 9, 10));
        assert_eq!(c.raw_gaps, 1, "raw 4");
        assert_eq!(c.raw_without_nav, 1, "raw 8");
        assert_eq!(c.lost, 2);
        assert_eq!(c.nav_missing, 1, "nav 8");
        assert_eq!(c.nav_duplicates, 1);
        assert_eq!(c.degraded, 2);
        assert_eq!(c.nav_without_truth, 1, "nav 6");
        assert_eq!(c.truth_without_nav, 1, "truth 8");

        let seqs: Vec<(u64, bool)> = r.sink().navs.iter().map(|n| (n.nav.seq, n.truth.is_some())).collect();
        assert_eq!(
            seqs,
            [(0, true), (1, true), (2, true), (3, true), (4, true), (5, true), (6, false), (7, true), (9, true)]
        );
        assert!(r.sink().navs.iter().all(|n| (n.latency_us - 500.0).abs() < 1e-9));

        // Joined: 0,1,2,3,4,5,7,9 → 8 samples. Uncompensated |e| = 100 m each, compensated 50, 50, then 3 m.
        let u = r.uncompensated().report();
        assert_eq!(u.samples, 8);
        assert!((u.position_rms_m - 100.0).abs() < 1e-12);
        assert_eq!(u.position_max_m, 100.0);
        assert!((u.velocity_rms_mps - 1.0).abs() < 1e-12);
        let k = r.compensated().report();
        let expect = ((2.0 * 2500.0 + 6.0 * 9.0) / 8.0f64).sqrt();
        assert!((k.position_rms_m - expect).abs() < 1e-12, "{k:?}");
        assert_eq!(k.position_max_m, 50.0);
        let n = r.compensated_nominal().report();
        assert_eq!(n.samples, 6);
        assert!((n.position_rms_m - 3.0).abs() < 1e-12);
        assert_eq!(r.latencies().raw_to_nav.count(), 9);
        assert_eq!(r.latencies().raw_to_recorder.count(), 9);
    }

    #[test]
    fn complete_needs_every_nav_and_every_cycle() {
        let mut r = Recorder::new(Expected { samples: 3, cycles: 2, duration_s: 3.0 }, NullSink);
        assert!(!r.input_ended());
        for seq in 0..3 {
            r.on_nav(&nav(seq), 0).unwrap();
        }
        assert!(r.input_ended());
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        assert!(!r.is_complete());
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        assert!(!r.is_complete(), "a repeated estimate is not a new cycle");
        r.on_estimate(&estimate(1, Mode::Reduced, 1)).unwrap();
        assert!(r.is_complete());
        assert_eq!(r.counts().estimate_duplicates, 1);
        assert_eq!(r.counts().negative_latency, 5, "stamps after the reception time are counted, not recorded");
    }

    #[test]
    fn open_loop_latency_counts_from_the_intended_send_time() {
        let mut r = Recorder::new(Expected { samples: 4, cycles: 1, duration_s: 4.0 }, NullSink);
        for seq in 0..2 {
            // Sent 30 µs late; its nav arrives 100 µs after it was sent.
            let intended_ns = 1_000_000 * seq;
            r.on_raw(&RawSample { intended_ns, origin_ns: intended_ns + 30_000, ..raw(seq) }, intended_ns + 50_000)
                .unwrap();
            let nav = NavSample { origin_ns: intended_ns + 30_000, ..nav(seq) };
            r.on_nav(&nav, intended_ns + 130_000).unwrap();
        }
        r.on_nav(&nav(2), 2_100_000).unwrap(); // its raw sample never arrives: left out of the open-loop histogram
        // Nav before its raw sample: counted when the raw sample comes, from the nav's reception time.
        r.on_nav(&NavSample { origin_ns: 3_000_000, ..nav(3) }, 3_120_000).unwrap();
        r.on_raw(&RawSample { intended_ns: 3_000_000, origin_ns: 3_000_000, ..raw(3) }, 3_150_000).unwrap();
        let l = r.latencies();
        assert_eq!((l.raw_to_nav.count(), l.raw_to_nav_intended.count()), (4, 3));
        assert!((l.raw_to_nav_intended.histogram().min() as f64 - 120_000.0).abs() < 200.0);
        assert!((l.raw_to_nav_intended.histogram().max() as f64 - 130_000.0).abs() < 200.0);
        assert!((l.raw_to_nav.histogram().max() as f64 - 120_000.0).abs() < 200.0);
    }

    #[test]
    fn mode_commands_are_written_once_per_seq() {
        let mut r = Recorder::new(Expected { samples: 1, cycles: 1, duration_s: 1.0 }, MemorySink::default());
        let c = ModeCommand { seq: 1, ..ModeCommand::default() };
        r.on_mode(&c).unwrap();
        r.on_mode(&c).unwrap();
        r.on_mode(&ModeCommand { seq: 2, ..c }).unwrap();
        assert_eq!(r.sink().modes, [1, 2]);
        assert_eq!(r.counts().mode_commands, 3);
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        assert_eq!(r.sink().cycles, [0]);
        assert!(r.sink().flushes >= 1, "an estimate flushes the records");
    }
}
