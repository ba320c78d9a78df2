//! `recorder run`: the IPC loop around a [`Recorder`].
//!
//! It subscribes to `raw`, `truth`, `estimate`, `mode` and `nav`, blocks in one [`Waiter`](protocol::Waiter)
//! (spins only with `--busy-poll`), and after every wake-up drains every receiver until it is empty, in the order
//! mode, estimate, truth, raw, nav (truth before nav, so most nav samples find their truth waiting).
//!
//! # When it ends
//! - **complete**: nav for every sample `0..sample_count` and an estimate for every cycle `0..cycle_count`;
//! - **grace timeout**: the scenario's last sample has arrived (as raw or as nav), or the source says it has
//!   sent the run to its end (`runtime::SensorStatus`, looked at on the interval ticks: the last samples were
//!   lost to a full buffer), and then nothing at all arrived for `grace` of wall time (the final estimate or
//!   late nav samples never came);
//! - **idle timeout**: before that, nothing at all arrived for `idle_timeout` of wall time (default 120 s; the
//!   source is gone for good, or never came);
//! - **stopped**: SIGINT / SIGTERM (or [`protocol::request_stop`]).
//!
//! A recorder that finds the checkpoint of an incomplete run of its scenario continues its records (see
//! [`resume`]).
//!
//! Each way it drains what is pending once more (at most one round of [`DRAIN_MAX`] per receiver after a stop,
//! so a stop under full load ends within a moment), writes the nav samples still waiting for truth, finishes the
//! records (an Arrow file gets its footer), saves its latency histograms, writes `summary.json`,
//! `records/decimation.json`, the pictures (from the decimation, without reading the records back) and
//! `stats/recorder.json`, and returns `Ok`. Records are flushed and histograms saved at every estimate (cycle
//! end) and records also every `flush_every` of wall time; `progress.json` is rewritten every 250 ms while data
//! flows ([`progress`](crate::progress)).

use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::{Bus, BusConfig, Receiver, WaitOutcome, Waiter, monotonic_ns, services};
use runtime::{ProcessArgs, RunDir};
use scenario::Scenario;

use crate::error::RecorderError;
use crate::progress::{PROGRESS_EVERY, PROGRESS_JSON, Progress, ProgressWriter};
use crate::recorder::Recorder;
use crate::resume::{self, RecorderCheckpoint};
use crate::sink::{RecordSink, Sink};
use crate::summary::{self, EndReason, Summary, SummaryContext};
use crate::usage::RecorderStats;
use analysis::plot::{self, FaultMark};
use records::DECIMATION_JSON;
use records::cycles::mode_name;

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
    let mut start = Start::open(args, options)?;
    let bus = Bus::open(BusConfig::new(&args.prefix).with_busy_poll(args.busy_poll), PROCESS)?;
    let ports = Ports::subscribe(&bus, options.truth)?;
    let waiter = bus.waiter(&ports.inputs())?.with_interval(options.flush_every)?;
    start.log_recording(args, options);
    let progress = ProgressWriter::start(start.run_dir.file(PROGRESS_JSON));
    let mut meter = ProgressMeter::new(started, start.recorder.nav_distinct());
    let mut intake = Intake {
        bus: &bus,
        ports: &ports,
        waiter,
        run_dir: &start.run_dir,
        options,
        meter: &mut meter,
        progress: &progress,
        last_data: Instant::now(),
        pending: false,
        source_ended: false,
    };
    let end = intake.record(&mut start.recorder)?;
    intake.settle(end, &mut start.recorder)?;
    // Releases the waiter.
    drop(intake);
    // The loop is over: the summary, records and pictures are bounded work, not a stall (`runtime::heartbeat`).
    runtime::heartbeat::finishing();

    start.recorder.finish()?;
    // The queued saves first (they write the same files), then the final histograms.
    let Ports { saver, .. } = ports;
    saver.finish();
    let decimation_path = start.save_measurements();
    let summary = start.write_summary(args, started.elapsed().as_secs_f64(), end)?;
    log_end(end, &summary);
    let mut files = vec![start.run_dir.summary(), decimation_path];
    if options.plots {
        files.extend(start.draw_pictures());
    }
    progress.finish(&Progress { finished: true, ..meter.progress(&start.recorder) });
    start.save_stats(&meter, bus.tick_found_data());
    files.push(start.run_dir.stats(PROCESS));
    Ok(RunReport { summary, files })
}

/// This start of the recorder apart from the bus: its run directory, the records it writes (continued after a
/// restart, see [`resume`]), the [`Recorder`] and its checkpoint.
struct Start {
    scenario: Scenario,
    run_dir: RunDir,
    /// The scenario's `[record]` with the command line's overrides.
    record: scenario::Record,
    /// The nav record file of this start, if any.
    nav_record: Option<String>,
    /// The raw record file of this start, if any.
    raw_record: Option<String>,
    recorder: Recorder<RecordSink>,
    checkpoint: RecorderCheckpoint,
}

impl Start {
    /// Creates the run directory, continues the checkpoint of an incomplete run (repairs and reads
    /// back the earlier starts' records) or starts the records anew, and saves this start's checkpoint.
    fn open(args: &ProcessArgs, options: &RunOptions) -> Result<Start, RecorderError> {
        let scenario = Scenario::from_file(&args.scenario)?;
        let run_dir = RunDir::new(&args.run_dir);
        run_dir.create().map_err(RecorderError::io(run_dir.root()))?;
        let expected = crate::recorder::expected_of(&scenario);
        let scenario_name = args.scenario.display().to_string();
        let previous = resume::load(&run_dir).unwrap_or_else(|e| {
            runtime::log!(PROCESS, "warning: {e}; starting the records anew");
            None
        });
        let resuming = previous.as_ref().filter(|c| c.continues(&scenario_name, expected));
        let records = run_dir.root().join("records");
        let record = record_selection(&scenario, options);
        // A restart reads the earlier starts' nav record back: repair it before this start adds its own file.
        let nav_files = match resuming {
            Some(_) => repair_earlier_nav(&records)?,
            None => Vec::new(),
        };
        let sink = if resuming.is_some() {
            RecordSink::append(&records, record)?
        } else {
            RecordSink::create(&records, record)?
        };
        let nav_record = sink.nav_path().map(|p| p.display().to_string());
        let raw_record = sink.raw_path().map(|p| p.display().to_string());
        let mut recorder = Recorder::new(expected, sink);
        if !options.truth {
            recorder = recorder.without_truth();
        }
        let starts = match resuming {
            Some(previous) => restore(&mut recorder, &run_dir, &nav_files, previous)?,
            None => 1,
        };
        let checkpoint = RecorderCheckpoint {
            prefix: args.prefix.clone(),
            scenario: scenario_name,
            samples: expected.samples,
            cycles: expected.cycles,
            starts,
            finished: false,
            complete: false,
        };
        resume::save(&run_dir, &checkpoint)?;
        Ok(Start { scenario, run_dir, record, nav_record, raw_record, recorder, checkpoint })
    }

    /// The log line saying what this start records where.
    fn log_recording(&self, args: &ProcessArgs, options: &RunOptions) {
        runtime::log!(
            PROCESS,
            "recording {} samples and {} cycles of {} under prefix '{}' into {} (nav record: {}, {}; raw record: {}){}{}",
            self.recorder.expected().samples,
            self.recorder.expected().cycles,
            args.scenario.display(),
            args.prefix,
            self.run_dir.root().display(),
            self.record.nav,
            self.nav_record.as_deref().unwrap_or("none"),
            self.raw_record.as_deref().unwrap_or("none"),
            if options.truth { "" } else { " (no truth: errors against truth are not computed)" },
            if args.busy_poll { " (busy-poll)" } else { "" }
        );
    }

    /// Saves the final latency histograms and the decimation (a failure is logged); returns the decimation's
    /// path.
    fn save_measurements(&self) -> PathBuf {
        save_latencies(&self.recorder, &self.run_dir);
        let decimation_path = self.run_dir.record(DECIMATION_JSON);
        if let Err(e) = self.recorder.decimation().save(&decimation_path) {
            runtime::log!(PROCESS, "warning: {e}");
        }
        decimation_path
    }

    /// Builds and writes `summary.json`, then marks the checkpoint finished.
    fn write_summary(&mut self, args: &ProcessArgs, wall_s: f64, end: EndReason) -> Result<Summary, RecorderError> {
        let cx = SummaryContext {
            scenario_path: &args.scenario,
            scenario_faults: self.scenario.faults(),
            run_dir: &self.run_dir,
            wall_s,
            end,
            recorder_starts: self.checkpoint.starts,
        };
        let summary = summary::build(&self.recorder, &cx);
        summary::write(&summary, &self.run_dir.summary())?;
        self.checkpoint.finished = true;
        self.checkpoint.complete = summary.complete;
        resume::save(&self.run_dir, &self.checkpoint)?;
        Ok(summary)
    }

    /// Draws the pictures from the decimation; returns their paths. The summary is written by then: a picture
    /// that cannot be drawn is reported, not fatal.
    fn draw_pictures(&self) -> Vec<PathBuf> {
        let faults = FaultMark::of(self.scenario.faults());
        match plot::plot_run(
            &self.run_dir,
            Some(self.recorder.decimation()),
            &faults,
            Some(self.scenario.run().duration_s),
        ) {
            Ok(pictures) => pictures,
            Err(e) => {
                runtime::log!(PROCESS, "warning: {e}");
                Vec::new()
            }
        }
    }

    /// Writes `stats/recorder.json` (a failure is logged).
    fn save_stats(&self, meter: &ProgressMeter, tick_found_data: u64) {
        let figures = runtime::ProcessFigures::now(tick_found_data);
        let recorder = &self.recorder;
        let nav_received = recorder.counts().nav;
        let (seq_ranges_raw, seq_ranges_nav) = recorder.seq_ranges();
        let stats = RecorderStats {
            cpu_ns_per_sample: (meter.received(recorder) > 0)
                .then(|| figures.cpu_s() * 1e9 / meter.received(recorder) as f64),
            nav_received,
            nav_rows_written: recorder.sink().nav_rows(),
            nav_record: self.nav_record.clone(),
            raw_rows_written: recorder.sink().raw_rows(),
            raw_record: self.raw_record.clone(),
            seq_ranges_raw,
            seq_ranges_nav,
            figures,
        };
        if let Err(e) = runtime::save_checkpoint(&self.run_dir.stats(PROCESS), &stats) {
            runtime::log!(PROCESS, "warning: {}: {e}", self.run_dir.stats(PROCESS).display());
        }
    }
}

/// The scenario's `[record]` with `--record-nav`, `--record-format`, `--record-raw` applied.
fn record_selection(scenario: &Scenario, options: &RunOptions) -> scenario::Record {
    let mut record = *scenario.record();
    record.nav = options.record_nav.unwrap_or(record.nav);
    record.format = options.record_format.unwrap_or(record.format);
    record.raw = options.record_raw.unwrap_or(record.raw);
    record
}

/// Rewrites the earlier starts' Arrow files that have no footer (logging each); returns their nav record files.
fn repair_earlier_nav(records: &std::path::Path) -> Result<Vec<PathBuf>, RecorderError> {
    let resume::EarlierNav { files, repaired } = resume::repair_nav(records)?;
    for (path, rows) in repaired {
        runtime::log!(
            PROCESS,
            "{}: no footer (its recorder was killed): rewritten with its {rows} complete rows",
            path.display()
        );
    }
    Ok(files)
}

/// Reads the earlier starts' records back into `recorder`; returns the number of this start.
fn restore(
    recorder: &mut Recorder<RecordSink>,
    run_dir: &RunDir,
    nav_files: &[PathBuf],
    previous: &RecorderCheckpoint,
) -> Result<u32, RecorderError> {
    let restored = resume::restore(recorder, run_dir, nav_files)?;
    runtime::log!(
        PROCESS,
        "restarted (start {}): continuing the records of this run: {} nav rows, {} cycles, {} mode commands",
        previous.starts + 1,
        restored.nav,
        restored.cycles,
        restored.modes
    );
    Ok(previous.starts + 1)
}

/// The log line saying how the run ended and what it got.
fn log_end(end: EndReason, summary: &Summary) {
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
}

/// The listening loop of a start: the receivers, the one waiter over them, the progress, and what decides when
/// the run ends (the time of the last data, samples left behind by a bounded drain).
struct Intake<'a, 'p> {
    bus: &'a Bus,
    ports: &'a Ports,
    waiter: Waiter<'a>,
    run_dir: &'a RunDir,
    options: &'a RunOptions,
    meter: &'p mut ProgressMeter,
    progress: &'p ProgressWriter,
    /// When a drain last took anything.
    last_data: Instant,
    /// Whether the last drain left samples behind (it took DRAIN_MAX from a receiver): drain again before waiting.
    pending: bool,
    /// The source has sent the run to its end, whether or not its last sample arrived here.
    source_ended: bool,
}

impl Intake<'_, '_> {
    /// Waits and drains until the run is complete, a timeout passes or a stop is requested; says which.
    /// Records are flushed at every interval tick.
    fn record(&mut self, recorder: &mut Recorder<RecordSink>) -> Result<EndReason, RecorderError> {
        loop {
            let outcome = match self.wake(recorder)? {
                ControlFlow::Break(end) => return Ok(end),
                ControlFlow::Continue(outcome) => outcome,
            };
            let drained = self.ports.drain(recorder, self.run_dir)?;
            self.pending = drained.more;
            if drained.any() {
                self.last_data = Instant::now();
                self.meter.offer(recorder, self.progress);
                // The recorder publishes nothing: its status file says when it records again after a (re)start,
                // which is what a launcher times its recovery by.
                if drained.raw + drained.nav > 0 {
                    runtime::status::first_publication();
                }
            }
            if recorder.is_complete() {
                return Ok(EndReason::Complete);
            }
            if outcome == Some(WaitOutcome::Tick) {
                recorder.flush()?;
                self.meter.offer(recorder, self.progress);
                self.look_for_source_end(recorder);
            }
        }
    }

    /// Blocks until data, a tick, the deadline in force or a stop: `Continue` with how the wait ended (`None`:
    /// samples left behind are drained without waiting, so no tick either), `Break` with why the run ends.
    fn wake(
        &mut self,
        recorder: &Recorder<RecordSink>,
    ) -> Result<ControlFlow<EndReason, Option<WaitOutcome>>, RecorderError> {
        if self.pending {
            return Ok(if self.bus.stop_requested() {
                ControlFlow::Break(EndReason::Stopped)
            } else {
                ControlFlow::Continue(None)
            });
        }
        let outcome = match self.deadline(recorder) {
            Some((at, reason)) => match at.checked_duration_since(Instant::now()) {
                Some(left) if !left.is_zero() => self.waiter.wait_timeout(left)?,
                _ => return Ok(ControlFlow::Break(reason)),
            },
            None => self.waiter.wait()?,
        };
        if outcome == WaitOutcome::Stop {
            return Ok(ControlFlow::Break(EndReason::Stopped));
        }
        Ok(ControlFlow::Continue(Some(outcome)))
    }

    /// On a tick while the run's last sample has not arrived: whether the source has sent the run to its end
    /// (then the last samples were lost to a full buffer, and the grace period applies from now on).
    fn look_for_source_end(&mut self, recorder: &Recorder<RecordSink>) {
        if self.source_ended || recorder.input_ended() {
            return;
        }
        let Some(end) = runtime::SensorStatus::source_finished(self.run_dir) else { return };
        self.source_ended = true;
        runtime::log!(
            PROCESS,
            "the source has sent the run to its end but its last sample (seq {}) never arrived here: the rest is waited for {:?} after the last data",
            end.last_seq,
            self.options.grace
        );
    }

    /// The one deadline in force and how the run ends at it: the grace period once the last sample is in (or
    /// the source has ended without it arriving), else the idle timeout (`None`: none).
    fn deadline(&self, recorder: &Recorder<RecordSink>) -> Option<(Instant, EndReason)> {
        if recorder.input_ended() || self.source_ended {
            Some((self.last_data + self.options.grace, EndReason::GraceTimeout))
        } else {
            self.options.idle_timeout.map(|idle| (self.last_data + idle, EndReason::IdleTimeout))
        }
    }

    /// Drains whatever is still pending (a stop may land between a wake-up and the drain). sensor-sim publishes
    /// a sample's truth just after its raw sample, so the last nav samples can be complete before their truth is
    /// in, and the supervisor decides on the last cycle after its estimate: a complete run gives both up to
    /// [`TRUTH_GRACE`] rather than write nav without truth or a summary one mode command short.
    fn settle(&mut self, end: EndReason, recorder: &mut Recorder<RecordSink>) -> Result<(), RecorderError> {
        self.ports.drain(recorder, self.run_dir)?;
        if end != EndReason::Complete {
            return Ok(());
        }
        let deadline = Instant::now() + TRUTH_GRACE;
        let (ports, run_dir) = (self.ports, self.run_dir);
        // The drain above is the first look; every later one drains what the wake-up brought.
        let mut first = true;
        runtime::wait_until(&mut self.waiter, deadline, || {
            if !std::mem::replace(&mut first, false) {
                ports.drain(recorder, run_dir)?;
            }
            Ok::<_, RecorderError>(recorder.navs_waiting_for_truth() == 0 && recorder.has_last_decision())
        })?;
        Ok(())
    }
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
    /// Subscribes to the five services (`truth` only with `truth`) and starts the histogram saver.
    fn subscribe(bus: &Bus, truth: bool) -> Result<Ports, RecorderError> {
        // `raw` last: sensor-sim starts publishing once it counts its raw subscribers, and `nav`, `truth` have no
        // history, so a nav subscriber created after that would miss the first samples for good.
        // `raw` and `truth` wake it once per batch (`protocol::Wake`): it is off their latency path. `nav` wakes
        // it on every sample: its receipt is the end of the raw → nav path it measures (`raw_to_nav`).
        // Without truth (a replay: no process publishes it) `truth` is not subscribed at all.
        let nav = bus.subscriber(services::NAV)?;
        let truth = truth.then(|| bus.subscriber_with(services::TRUTH, protocol::Wake::Batch)).transpose()?;
        let estimate = bus.subscriber(services::ESTIMATE)?;
        let mode = bus.subscriber(services::MODE)?;
        let raw = bus.subscriber_with(services::RAW, protocol::Wake::Batch)?;
        Ok(Ports { raw, truth, estimate, mode, nav, saver: runtime::latency::HistogramSaver::start(PROCESS) })
    }

    /// The receivers the waiter blocks on.
    fn inputs(&self) -> Vec<&dyn protocol::Wakeable> {
        let mut inputs: Vec<&dyn protocol::Wakeable> = vec![&self.raw, &self.estimate, &self.mode, &self.nav];
        if let Some(truth) = &self.truth {
            inputs.push(truth);
        }
        inputs
    }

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
