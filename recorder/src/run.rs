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
//! Each way it drains what is pending once more, writes the nav samples still waiting for truth, flushes the
//! records, saves its latency histograms, writes `summary.json`, draws the plots, and returns `Ok`. Records are
//! flushed and histograms saved at every estimate (cycle end) and records also every `flush_every` of wall time.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::{Bus, BusConfig, Receiver, WaitOutcome, monotonic_ns, services};
use runtime::{ProcessArgs, RunDir};
use scenario::Scenario;

use crate::error::RecorderError;
use crate::plot::{self, FaultMark};
use crate::recorder::{Expected, Recorder};
use crate::records::{CsvSink, Sink};
use crate::resume::{self, RecorderCheckpoint};
use crate::summary::{self, EndReason, Summary, SummaryContext};

/// Process name on the bus and in log lines.
pub const PROCESS: &str = "recorder";

/// How long a complete run waits for the truth of its last nav samples (see [`run`]).
pub const TRUTH_GRACE: Duration = Duration::from_millis(500);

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
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            grace: Duration::from_secs(2),
            idle_timeout: Some(Duration::from_secs(120)),
            flush_every: Duration::from_secs(1),
            plots: true,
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
    let expected = Expected::of(&scenario);
    let scenario_name = args.scenario.display().to_string();
    let previous = resume::load(&run_dir).unwrap_or_else(|e| {
        runtime::log!(PROCESS, "warning: {e}; starting the records anew");
        None
    });
    let resuming = previous.as_ref().filter(|c| c.continues(&args.prefix, &scenario_name, expected));
    let records = run_dir.root().join("records");
    let sink = if resuming.is_some() { CsvSink::append(&records)? } else { CsvSink::create(&records)? };
    let mut recorder = Recorder::new(expected, sink);
    let starts = match resuming {
        Some(previous) => {
            let restored = resume::restore(&mut recorder, &run_dir)?;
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
    let nav = bus.subscriber(services::NAV)?;
    let truth = bus.subscriber(services::TRUTH)?;
    let estimate = bus.subscriber(services::ESTIMATE)?;
    let mode = bus.subscriber(services::MODE)?;
    let raw = bus.subscriber(services::RAW)?;
    let ports = Ports { raw, truth, estimate, mode, nav, saver: runtime::latency::HistogramSaver::start(PROCESS) };
    let mut waiter = bus
        .waiter(&[&ports.raw, &ports.truth, &ports.estimate, &ports.mode, &ports.nav])?
        .with_interval(options.flush_every)?;
    runtime::log!(
        PROCESS,
        "recording {} samples and {} cycles of {} under prefix '{}' into {}{}",
        recorder.expected().samples,
        recorder.expected().cycles,
        args.scenario.display(),
        args.prefix,
        run_dir.root().display(),
        if args.busy_poll { " (busy-poll)" } else { "" }
    );

    let mut last_data = Instant::now();
    let end = loop {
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
        let drained = ports.drain(&mut recorder, &run_dir)?;
        if drained.any() {
            last_data = Instant::now();
        }
        if recorder.is_complete() {
            break EndReason::Complete;
        }
        if outcome == WaitOutcome::Tick {
            recorder.flush()?;
        }
    };
    // Whatever is still pending (a stop may land between a wake-up and the drain).
    ports.drain(&mut recorder, &run_dir)?;
    // sensor-sim publishes a sample's truth just after its raw sample, so the last nav samples can be complete
    // before their truth is in: give it a moment rather than write them without truth.
    if end == EndReason::Complete {
        let deadline = Instant::now() + TRUTH_GRACE;
        while recorder.navs_waiting_for_truth() > 0 {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() || waiter.wait_timeout(left)? == WaitOutcome::Stop {
                break;
            }
            ports.drain(&mut recorder, &run_dir)?;
        }
    }
    drop(waiter);

    recorder.finish()?;
    // The queued saves first (they write the same files), then the final histograms.
    let Ports { saver, .. } = ports;
    saver.finish();
    save_latencies(&recorder, &run_dir);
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
    let mut files = vec![run_dir.summary()];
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
        match plot::plot_run(&run_dir, &FaultMark::of(scenario.faults()), Some(scenario.run().duration_s)) {
            Ok(pictures) => files.extend(pictures),
            // The summary is written; a picture that cannot be drawn is reported, not fatal.
            Err(e) => runtime::log!(PROCESS, "warning: {e}"),
        }
    }
    Ok(RunReport { summary, files })
}

/// The recorder's five receivers.
struct Ports {
    raw: Receiver<protocol::payloads::RawSample>,
    truth: Receiver<protocol::payloads::TruthSample>,
    estimate: Receiver<protocol::payloads::Estimate>,
    mode: Receiver<protocol::payloads::ModeCommand>,
    nav: Receiver<protocol::payloads::NavSample>,
    /// Writes the latency histograms off the nav path.
    saver: runtime::latency::HistogramSaver,
}

/// How many samples one drain took from each receiver.
#[derive(Debug, Default, Clone, Copy)]
struct Drained {
    raw: usize,
    truth: usize,
    estimate: usize,
    mode: usize,
    nav: usize,
}

impl Drained {
    fn any(&self) -> bool {
        self.raw + self.truth + self.estimate + self.mode + self.nav > 0
    }
}

impl Ports {
    /// Empties every receiver into `recorder`; queues the latency histograms for saving when an estimate (a
    /// cycle end) arrived (written by the saver thread, off the nav path: ≈ 0.5 ms per histogram).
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
        while let Some(truth) = self.truth.try_recv()? {
            recorder.on_truth(&truth)?;
            n.truth += 1;
        }
        while let Some(raw) = self.raw.try_recv()? {
            recorder.on_raw(&raw, monotonic_ns());
            n.raw += 1;
        }
        while let Some(nav) = self.nav.try_recv()? {
            recorder.on_nav(&nav, monotonic_ns())?;
            n.nav += 1;
        }
        if n.estimate > 0 {
            for (stem, histogram) in recorder.latencies().named() {
                self.saver.save(&run_dir.latency(stem), histogram);
            }
        }
        Ok(n)
    }
}

/// Saves the recorder's histograms to `DIR/latency/STEM.hdr`; a failure is logged (latency files are
/// measurements, not state: the run goes on).
pub fn save_latencies<S: Sink>(recorder: &Recorder<S>, run_dir: &RunDir) {
    for (stem, histogram) in recorder.latencies().named() {
        let path = run_dir.latency(stem);
        if let Err(e) = histogram.save(&path) {
            runtime::log!(PROCESS, "warning: {}: {e}", path.display());
        }
    }
}
