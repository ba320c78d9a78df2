//! `recorder run`: the IPC loop around a [`Recorder`].
//!
//! It subscribes to `raw`, `truth`, `estimate`, `mode` and `nav`, blocks in one [`Waiter`](protocol::Waiter)
//! (spins only with `--busy-poll`), and after every wake-up drains every receiver until it is empty, in the order
//! mode, estimate, truth, raw, nav (truth before nav, so most nav samples find their truth waiting).
//!
//! # When it ends
//! - **complete**: nav for every sample `0..sample_count` and an estimate for every cycle `0..cycle_count`;
//! - **grace timeout**: the scenario's last sample has arrived (as raw or as nav) and then nothing at all arrived
//!   for `grace` of wall time (the final estimate or late nav samples never came);
//! - **idle timeout**: before that, nothing at all arrived for `idle_timeout` of wall time (default 120 s; the
//!   source is gone for good, or never came);
//! - **stopped**: SIGINT / SIGTERM (or [`protocol::request_stop`]).
//!
//! A recorder that finds an unfinished checkpoint of the same pipeline continues its records (see
//! [`resume`]).
//!
//! Each way it drains what is pending once more (at most one round of [`DRAIN_MAX`] per receiver after a stop,
//! so a stop under full load ends within a moment), writes the nav samples still waiting for truth, finishes the
//! records (an Arrow file gets its footer), saves its latency histograms, writes `summary.json`,
//! `records/decimation.json`, the pictures (from the decimation, without reading the records back) and
//! `stats/recorder.json`, and returns `Ok`. Records are flushed and histograms saved at every estimate (cycle
//! end) and records also every `flush_every` of wall time; `progress.json` is rewritten every 250 ms while data
//! flows ([`progress`](crate::progress)).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::{Bus, BusConfig, Receiver, WaitOutcome, monotonic_ns, services};
use runtime::{ProcessArgs, RunDir};
use scenario::Scenario;

use crate::decimate::DECIMATION_JSON;
use crate::error::RecorderError;
use crate::plot::{self, FaultMark};
use crate::progress::{PROGRESS_EVERY, PROGRESS_JSON, Progress, ProgressWriter};
use crate::recorder::Recorder;
use crate::resume::{self, RecorderCheckpoint};
use crate::sink::{RecordSink, Sink, mode_name};
use crate::summary::{self, EndReason, Summary, SummaryContext};
use crate::usage::{RecorderStats, Usage};

/// Process name on the bus and in log lines.
pub const PROCESS: &str = "recorder";

/// How long a complete run waits for the truth of its last nav samples and the decision on its last cycle
/// (see [`run`]).
pub const TRUTH_GRACE: Duration = Duration::from_millis(500);

/// Most samples taken from one receiver in one drain: a drain under full load ends, so a stop request is seen
/// within ≈ 5 × 4096 samples (a few ms); what is left is drained next without waiting.
pub const DRAIN_MAX: usize = 4096;

/// How `recorder run` behaves beyond the common [`ProcessArgs`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Wall time without any new data, after the last sample arrived, before giving up on the rest.
    pub grace: Duration,
    /// Wall time without any data at all (before the last sample) after which the run is given up, e.g. when
    /// sensor-sim died for good; `None`: wait until stopped.
    pub idle_timeout: Option<Duration>,
    /// Wall time between two flushes of the records while data flows without estimates.
    pub flush_every: Duration,
    /// Draw the SVG pictures at the end.
    pub plots: bool,
    /// Overrides the scenario's `[record] nav` (which nav samples get a row).
    pub record_nav: Option<scenario::NavSelection>,
    /// Overrides the scenario's `[record] format`.
    pub record_format: Option<scenario::RecordFormat>,
    /// Overrides the scenario's `[record] raw`.
    pub record_raw: Option<scenario::RawSelection>,
    /// Whether the run has truth (`false`, `recorder run --no-truth`: a replayed record or real data; `truth`
    /// is not subscribed, nav rows are written without it and the summary has no errors against truth).
    pub truth: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            grace: Duration::from_secs(2),
            idle_timeout: Some(Duration::from_secs(120)),
            flush_every: Duration::from_secs(1),
            plots: true,
            record_nav: None,
            record_format: None,
            record_raw: None,
            truth: true,
        }
    }
}

/// What a run produced.
#[derive(Debug)]
pub struct RunReport {
    /// The summary as written to `summary.json`.
    pub summary: Summary,
    /// The files written at the end (summary, pictures).
    pub files: Vec<PathBuf>,
}

/// Records one run of the pipeline under `args.prefix` into `args.run_dir` (see the module docs). Wall time
/// (`wall_s`) counts from this start of the recorder.
pub fn run(args: &ProcessArgs, options: &RunOptions) -> Result<RunReport, RecorderError> {
    let started = Instant::now();
    let scenario = Scenario::from_file(&args.scenario)?;
    let run_dir = RunDir::new(&args.run_dir);
    run_dir.create().map_err(RecorderError::io(run_dir.root()))?;
    let expected = crate::recorder::expected_of(&scenario);
    let scenario_name = args.scenario.display().to_string();
    let previous = resume::load(&run_dir).unwrap_or_else(|e| {
        runtime::log!(PROCESS, "warning: {e}; starting the records anew");
        None
    });
    let resuming = previous.as_ref().filter(|c| c.continues(&args.prefix, &scenario_name, expected));
    let records = run_dir.root().join("records");
    let mut record = *scenario.record();
    record.nav = options.record_nav.unwrap_or(record.nav);
    record.format = options.record_format.unwrap_or(record.format);
    record.raw = options.record_raw.unwrap_or(record.raw);
    // A restart reads the earlier starts' nav record back: repair it before this start adds its own file.
    let nav_files = match resuming {
        Some(_) => {
            let resume::EarlierNav { files, repaired } = resume::repair_nav(&records)?;
            for (path, rows) in repaired {
                runtime::log!(
                    PROCESS,
                    "{}: no footer (its recorder was killed): rewritten with its {rows} complete rows",
                    path.display()
                );
            }
            files
        }
        None => Vec::new(),
    };
    let sink =
        if resuming.is_some() { RecordSink::append(&records, record)? } else { RecordSink::create(&records, record)? };
    let nav_record = sink.nav_path().map(|p| p.display().to_string());
    let raw_record = sink.raw_path().map(|p| p.display().to_string());
    let mut recorder = Recorder::new(expected, sink);
    if !options.truth {
        recorder = recorder.without_truth();
    }
    let starts = match resuming {
        Some(previous) => {
            let restored = resume::restore(&mut recorder, &run_dir, &nav_files)?;
            runtime::log!(
                PROCESS,
                "restarted (start {}): continuing the records of this run: {} nav rows, {} cycles, {} mode commands",
                previous.starts + 1,
                restored.nav,
                restored.cycles,
                restored.modes
            );
            previous.starts + 1
        }
        None => 1,
    };
    let mut checkpoint = RecorderCheckpoint {
        prefix: args.prefix.clone(),
        scenario: scenario_name,
        samples: expected.samples,
        cycles: expected.cycles,
        starts,
        finished: false,
    };
    resume::save(&run_dir, &checkpoint)?;

    let bus = Bus::open(BusConfig::new(&args.prefix).with_busy_poll(args.busy_poll), PROCESS)?;
    // `raw` last: sensor-sim starts publishing once it counts its raw subscribers, and `nav`, `truth` have no
    // history, so a nav subscriber created after that would miss the first samples for good.
    // `raw` and `truth` wake it once per batch (`protocol::Wake`): it is off their latency path. `nav` wakes
    // it on every sample: its receipt is the end of the raw → nav path it measures (`raw_to_nav`).
    // Without truth (a replay: no process publishes it) `truth` is not subscribed at all.
    let nav = bus.subscriber(services::NAV)?;
    let truth = options.truth.then(|| bus.subscriber_with(services::TRUTH, protocol::Wake::Batch)).transpose()?;
    let estimate = bus.subscriber(services::ESTIMATE)?;
    let mode = bus.subscriber(services::MODE)?;
    let raw = bus.subscriber_with(services::RAW, protocol::Wake::Batch)?;
    let ports = Ports { raw, truth, estimate, mode, nav, saver: runtime::latency::HistogramSaver::start(PROCESS) };
    let mut inputs: Vec<&dyn protocol::Wakeable> = vec![&ports.raw, &ports.estimate, &ports.mode, &ports.nav];
    if let Some(truth) = &ports.truth {
        inputs.push(truth);
    }
    let mut waiter = bus.waiter(&inputs)?.with_interval(options.flush_every)?;
    runtime::log!(
        PROCESS,
        "recording {} samples and {} cycles of {} under prefix '{}' into {} (nav record: {}, {}; raw record: {}){}{}",
        recorder.expected().samples,
        recorder.expected().cycles,
        args.scenario.display(),
        args.prefix,
        run_dir.root().display(),
        record.nav,
        nav_record.as_deref().unwrap_or("none"),
        raw_record.as_deref().unwrap_or("none"),
        if options.truth { "" } else { " (no truth: errors against truth are not computed)" },
        if args.busy_poll { " (busy-poll)" } else { "" }
    );
    let progress = ProgressWriter::start(run_dir.file(PROGRESS_JSON));
    let mut meter = ProgressMeter::new(started, recorder.nav_distinct());

    let mut last_data = Instant::now();
    // Whether the last drain left samples behind (it took DRAIN_MAX from a receiver): drain again before waiting.
    let mut pending = false;
    let end = loop {
        // Samples left behind are drained without waiting (`None`: no wait, so no tick either).
        let outcome = if pending {
            if bus.stop_requested() {
                break EndReason::Stopped;
            }
            None
        } else {
            // The one deadline in force: the grace period once the last sample is in, else the idle timeout.
            let deadline = if recorder.input_ended() {
                Some((last_data + options.grace, EndReason::GraceTimeout))
            } else {
                options.idle_timeout.map(|idle| (last_data + idle, EndReason::IdleTimeout))
            };
            let outcome = match deadline {
                Some((at, reason)) => match at.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => waiter.wait_timeout(left)?,
                    _ => break reason,
                },
                None => waiter.wait()?,
            };
            if outcome == WaitOutcome::Stop {
                break EndReason::Stopped;
            }
            Some(outcome)
        };
        let drained = ports.drain(&mut recorder, &run_dir)?;
        pending = drained.more;
        if drained.any() {
            last_data = Instant::now();
            meter.offer(&recorder, &progress);
        }
        if recorder.is_complete() {
            break EndReason::Complete;
        }
        if outcome == Some(WaitOutcome::Tick) {
            recorder.flush()?;
            meter.offer(&recorder, &progress);
        }
    };
    // Whatever is still pending (a stop may land between a wake-up and the drain).
    ports.drain(&mut recorder, &run_dir)?;
    // sensor-sim publishes a sample's truth just after its raw sample, so the last nav samples can be complete
    // before their truth is in, and the supervisor decides on the last cycle after its estimate: give both a
    // moment rather than write nav without truth or a summary one mode command short.
    if end == EndReason::Complete {
        let deadline = Instant::now() + TRUTH_GRACE;
        while recorder.navs_waiting_for_truth() > 0 || !recorder.has_last_decision() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() || waiter.wait_timeout(left)? == WaitOutcome::Stop {
                break;
            }
            ports.drain(&mut recorder, &run_dir)?;
        }
    }
    drop(waiter);
    // The loop is over: the summary, records and pictures are bounded work, not a stall (`runtime::heartbeat`).
    runtime::heartbeat::finishing();

    recorder.finish()?;
    // The queued saves first (they write the same files), then the final histograms.
    let Ports { saver, .. } = ports;
    saver.finish();
    save_latencies(&recorder, &run_dir);
    let decimation_path = run_dir.record(DECIMATION_JSON);
    if let Err(e) = recorder.decimation().save(&decimation_path) {
        runtime::log!(PROCESS, "warning: {e}");
    }
    let cx = SummaryContext {
        scenario_path: &args.scenario,
        scenario_faults: scenario.faults(),
        run_dir: &run_dir,
        wall_s: started.elapsed().as_secs_f64(),
        end,
        recorder_starts: starts,
    };
    let summary = summary::build(&recorder, &cx);
    summary::write(&summary, &run_dir.summary())?;
    checkpoint.finished = true;
    resume::save(&run_dir, &checkpoint)?;
    let mut files = vec![run_dir.summary(), decimation_path];
    let s = &summary.samples;
    runtime::log!(
        PROCESS,
        "{}: complete {}, {} cycles, {} switches, nav {} of {}, lost {}, degraded {}, nav without truth {}",
        match end {
            EndReason::Complete => "run complete",
            EndReason::GraceTimeout => "no new data within the grace period",
            EndReason::IdleTimeout => "no data at all within the idle timeout",
            EndReason::Stopped => "stop requested",
        },
        summary.complete,
        summary.cycles.len(),
        summary.switches.len(),
        s.nav - s.nav_duplicates,
        summary.expected.samples,
        s.lost,
        s.degraded,
        s.nav_without_truth
    );
    if options.plots {
        let faults = FaultMark::of(scenario.faults());
        match plot::plot_run(&run_dir, Some(recorder.decimation()), &faults, Some(scenario.run().duration_s)) {
            Ok(pictures) => files.extend(pictures),
            // The summary is written; a picture that cannot be drawn is reported, not fatal.
            Err(e) => runtime::log!(PROCESS, "warning: {e}"),
        }
    }
    progress.finish(&Progress { finished: true, ..meter.progress(&recorder) });
    let usage = Usage::now();
    let nav_received = recorder.counts().nav;
    let (seq_ranges_raw, seq_ranges_nav) = recorder.seq_ranges();
    let stats = RecorderStats {
        max_rss_kib: usage.max_rss_kib,
        cpu_s: usage.cpu_s(),
        cpu_ns_per_sample: (meter.received(&recorder) > 0)
            .then(|| usage.cpu_s() * 1e9 / meter.received(&recorder) as f64),
        nav_received,
        nav_rows_written: recorder.sink().nav_rows(),
        nav_record,
        raw_rows_written: recorder.sink().raw_rows(),
        raw_record,
        tick_found_data: bus.tick_found_data(),
        seq_ranges_raw,
        seq_ranges_nav,
    };
    if let Err(e) = runtime::save_checkpoint(&run_dir.stats(PROCESS), &stats) {
        runtime::log!(PROCESS, "warning: {}: {e}", run_dir.stats(PROCESS).display());
    }
    files.push(run_dir.stats(PROCESS));
    Ok(RunReport { summary, files })
}

/// The recorder's five receivers.
struct Ports {
    raw: Receiver<protocol::payloads::RawSample>,
    /// `None` in a run without truth.
    truth: Option<Receiver<protocol::payloads::TruthSample>>,
    estimate: Receiver<protocol::payloads::Estimate>,
    mode: Receiver<protocol::payloads::ModeCommand>,
    nav: Receiver<protocol::payloads::NavSample>,
    /// Writes the latency histograms off the nav path.
    saver: runtime::latency::HistogramSaver,
}

/// How many samples one drain took from each receiver, and whether one still had more.
#[derive(Debug, Default, Clone, Copy)]
struct Drained {
    raw: usize,
    truth: usize,
    estimate: usize,
    mode: usize,
    nav: usize,
    /// A receiver gave [`DRAIN_MAX`] samples: it may hold more.
    more: bool,
}

impl Drained {
    fn any(&self) -> bool {
        self.raw + self.truth + self.estimate + self.mode + self.nav > 0
    }
}

/// Builds the [`Progress`] snapshots and hands one to the writer at most every [`PROGRESS_EVERY`].
struct ProgressMeter {
    started: Instant,
    last: Instant,
    last_samples: u64,
    rate: f64,
    restored: u64,
}

impl ProgressMeter {
    fn new(started: Instant, restored: u64) -> ProgressMeter {
        ProgressMeter { started, last: Instant::now(), last_samples: restored, rate: 0.0, restored }
    }

    /// Offers a snapshot if the last one is older than [`PROGRESS_EVERY`] (one clock read otherwise).
    fn offer<S: Sink>(&mut self, recorder: &Recorder<S>, writer: &ProgressWriter) {
        let now = Instant::now();
        let dt = now.duration_since(self.last);
        if dt < PROGRESS_EVERY {
            return;
        }
        let samples = recorder.nav_distinct();
        self.rate = (samples - self.last_samples.min(samples)) as f64 / dt.as_secs_f64();
        (self.last, self.last_samples) = (now, samples);
        writer.offer(self.progress(recorder));
    }

    fn progress<S: Sink>(&self, recorder: &Recorder<S>) -> Progress {
        let expected = recorder.expected();
        let samples = recorder.nav_distinct();
        let (sim_t_s, newest) = recorder.newest();
        Progress {
            wall_s: self.started.elapsed().as_secs_f64(),
            samples,
            samples_expected: expected.samples,
            samples_per_s: self.rate,
            sim_t_s,
            duration_s: expected.duration_s,
            cycles: newest.map_or(0, |e| e.cycle + 1),
            cycles_expected: expected.cycles,
            mode: newest.map(|e| mode_name(e.mode)),
            lost: recorder.lost_so_far(),
            eta_s: (self.rate > 0.0).then(|| expected.samples.saturating_sub(samples) as f64 / self.rate),
            finished: false,
        }
    }

    /// Nav samples received by this start (not restored).
    fn received<S: Sink>(&self, recorder: &Recorder<S>) -> u64 {
        recorder.nav_distinct() - self.restored.min(recorder.nav_distinct())
    }
}

impl Ports {
    /// Empties every receiver into `recorder`, at most [`DRAIN_MAX`] samples from each (`more` says one had
    /// that many); queues the latency histograms for saving when an estimate (a cycle end) arrived (written by
    /// the saver thread, off the nav path: ≈ 0.5 ms per histogram).
    fn drain<S: Sink>(&self, recorder: &mut Recorder<S>, run_dir: &RunDir) -> Result<Drained, RecorderError> {
        let mut n = Drained::default();
        while let Some(command) = self.mode.try_recv()? {
            recorder.on_mode(&command)?;
            n.mode += 1;
        }
        while let Some(estimate) = self.estimate.try_recv()? {
            recorder.on_estimate(&estimate)?;
            n.estimate += 1;
        }
        while let Some(receiver) = &self.truth
            && n.truth < DRAIN_MAX
            && let Some(truth) = receiver.try_recv()?
        {
            recorder.on_truth(&truth)?;
            n.truth += 1;
        }
        while n.raw < DRAIN_MAX
            && let Some(raw) = self.raw.try_recv()?
        {
            recorder.on_raw(&raw, monotonic_ns())?;
            n.raw += 1;
        }
        while n.nav < DRAIN_MAX
            && let Some(nav) = self.nav.try_recv()?
        {
            recorder.on_nav(&nav, monotonic_ns())?;
            n.nav += 1;
        }
        n.more = n.truth == DRAIN_MAX || n.raw == DRAIN_MAX || n.nav == DRAIN_MAX;
        if n.estimate > 0 {
            for (hop, histogram) in recorder.latencies().named() {
                self.saver.save(&run_dir.latency(hop.stem()), histogram);
            }
        }
        Ok(n)
    }
}

/// Saves the recorder's histograms to `DIR/latency/STEM.hdr`; a failure is logged (latency files are
/// measurements, not state: the run goes on).
pub fn save_latencies<S: Sink>(recorder: &Recorder<S>, run_dir: &RunDir) {
    for (hop, histogram) in recorder.latencies().named() {
        let path = run_dir.latency(hop.stem());
        if let Err(e) = histogram.save(&path) {
            runtime::log!(PROCESS, "warning: {}: {e}", path.display());
        }
    }
}
