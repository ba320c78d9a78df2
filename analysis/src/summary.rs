//! `DIR/summary.json`: the run in one file — completeness, whether the estimation loop closed, cycles, mode
//! switches with their reasons, navigation error against truth, sample counts, latency per hop, wall time,
//! restarts and faults.
//!
//! Built by [`build`] from what the recorder kept ([`Recorded`]) and the files other processes left in the run
//! directory:
//! `records/decisions.jsonl` (the supervisor's reasons), `latency/*.hdr` (every hop's histogram),
//! `restarts.json` and `faults.json` (the launcher's). A file that is absent gives the documented default; a file
//! that cannot be read or parsed gives the default too and a line in `warnings`, so a summary is always written.
//! `warnings` begins with a line per kind of loop warning ([`crate::loop_check`]). The recorder writes the
//! summary at the end of a run ([`write`]).

use std::collections::BTreeMap;
use std::path::Path;

use model::{Mode, Param};
use protocol::payloads::{Estimate, ModeCommand, PARAM_COUNT};
pub use records::summary::{
    CycleSummary, EndReason, HopLatency, NavErrorSection, Quantiles, Samples, ScenarioFault, Summary, Switch,
};
use records::{DECISIONS_JSONL, DecisionRecord, Hop, Keyed};
use runtime::{LatencyHistogram, RunDir};

use records::cycles::mode_name;
use records::modes::monitored_param_name;
use records::summary::{Expected, SampleCounts};
use records::{RecordError, launcher, read_decisions};

/// What the recorder kept of a run, for [`build`]: its expectations, counts, every estimate and mode command,
/// the error statistics against truth and its own latency histograms.
#[derive(Clone, Copy)]
pub struct Recorded<'a> {
    /// What a complete run delivers.
    pub expected: Expected,
    /// Whether the run is complete.
    pub complete: bool,
    /// The sample counts.
    pub counts: SampleCounts,
    /// The estimates, by cycle.
    pub estimates: &'a BTreeMap<u64, Estimate>,
    /// The mode commands, by `seq`.
    pub commands: &'a BTreeMap<u64, ModeCommand>,
    /// The navigation error against truth; `None` for a run without truth.
    pub nav_error: Option<NavErrorSection>,
    /// The recorder's own hops.
    pub latencies: [(Hop, &'a LatencyHistogram); 4],
}

impl Recorded<'_> {
    /// How many samples, estimates or commands cross hop `stem` in a complete run, for `latency_us.STEM.
    /// expected_count` beside its `count` (the recorder's own hops also give `negative`: stamps after the
    /// reception time, counted, not recorded, so `count + negative` is what crossed): what
    /// [`Hop::expected_count`] says, with the mode commands the recorder received; `None` for a stem that is no
    /// [`Hop`].
    pub fn expected_count(&self, stem: &str) -> Option<u64> {
        let hop = Hop::from_stem(stem)?;
        Some(hop.expected_count(self.expected.samples, self.expected.cycles, self.commands.len() as u64))
    }
}

/// The switches of a run: every pair of consecutive estimates (by cycle) whose mode differs, with the command
/// that caused it and the reason (see [`Switch::reason`]). The reason is that of the latest switch decision of
/// `decisions` taken in the stretch of cycles before the switch, no later than the command's `decided_at_cycle`
/// (preferring one whose target is the new mode): a supervisor may repeat a pending command on later
/// cycles whose own decision is `stay`.
pub fn switches(
    estimates: &BTreeMap<u64, Estimate>,
    commands: &BTreeMap<u64, ModeCommand>,
    decisions: &[DecisionRecord],
) -> Vec<Switch> {
    let ordered: Vec<&Estimate> = estimates.values().collect();
    (1..ordered.len())
        .filter(|&i| ordered[i - 1].mode != ordered[i].mode)
        .map(|i| {
            let (before, after) = (ordered[i - 1], ordered[i]);
            // First cycle of the stretch in `before`'s mode: the decision to leave it was taken in it.
            let stretch_start =
                ordered[..i].iter().rev().take_while(|e| e.mode == before.mode).last().map_or(0, |e| e.cycle);
            let command = (after.mode_command_seq != 0).then(|| commands.get(&after.mode_command_seq)).flatten();
            let decided_at = command.map(|c| c.decided_at_cycle);
            // The decision behind the switch: the latest switch decision taken on or before the command's cycle
            // (a supervisor may repeat a pending command on later cycles whose own decision is "stay"), or
            // before this cycle when the command is unknown; one that names the new mode is preferred.
            let last_cycle = decided_at.unwrap_or(after.cycle.saturating_sub(1));
            let to = Mode::from_wire(after.mode).ok();
            let candidates = || {
                decisions
                    .iter()
                    .rev()
                    .filter(|d| d.decision.is_switch() && (stretch_start..=last_cycle).contains(&d.cycle))
            };
            let decision = candidates().find(|d| d.decision.target() == to).or_else(|| candidates().next());
            let reason = match (decision, command) {
                (Some(d), _) if !d.reason.is_empty() => d.reason.clone(),
                (_, Some(c)) => command_reason(c),
                (Some(d), None) => format!("supervisor decision '{}' at cycle {}", d.decision, d.cycle),
                (None, None) if after.mode_command_seq != 0 => {
                    format!("mode command {} (not received by the recorder)", after.mode_command_seq)
                }
                (None, None) => "no mode command known".to_string(),
            };
            Switch {
                cycle: after.cycle,
                t_s: after.t0_s,
                from: mode_name(before.mode),
                to: mode_name(after.mode),
                command_seq: (after.mode_command_seq != 0).then_some(after.mode_command_seq),
                decided_at_cycle: decided_at,
                reason,
            }
        })
        .collect()
}

/// A reason text from a command's own fields.
pub fn command_reason(c: &ModeCommand) -> String {
    let param = monitored_param_name(c.monitored_param).unwrap_or("no single parameter");
    format!(
        "mode command {} decided at cycle {}: {} to {}, statistic {} against thresholds [{}, {}] (reason code {})",
        c.seq,
        c.decided_at_cycle,
        param,
        mode_name(c.mode),
        c.statistic,
        c.threshold_low,
        c.threshold_high,
        c.reason_code
    )
}

/// The summary entry of one estimate.
pub fn cycle_summary(e: &Estimate) -> CycleSummary {
    let by_name = |values: &[f64; PARAM_COUNT], only_active: bool| -> Keyed<Option<f64>> {
        Param::ALL
            .iter()
            .filter(|p| !only_active || e.is_active(p.index()))
            .map(|p| (p.name().to_string(), Some(values[p.index()]).filter(|v| v.is_finite())))
            .collect()
    };
    CycleSummary {
        index: e.cycle,
        t0_s: e.t0_s,
        t1_s: e.t1_s,
        mode: mode_name(e.mode),
        estimate: by_name(&e.delta, true),
        sigma: by_name(&e.sigma, true),
        compensation: by_name(&e.compensation, false),
        rank: e.rank,
        n_measurements: e.n_measurements,
        residual_chi2: e.residual_chi2,
        dof: e.dof,
        compensation_id: e.compensation_id,
        mode_command_seq: e.mode_command_seq,
        meters: crate::meters::cycle_meters(e),
    }
}

/// `nav_error_absent` of a run without truth.
pub const NO_TRUTH: &str = "no truth in this run (recorder run --no-truth: a replayed record or real data): \
                            errors against truth cannot be computed";

/// What [`build`] needs besides the recorder.
#[derive(Debug, Clone, Copy)]
pub struct SummaryContext<'a> {
    /// The scenario file, as given on the command line.
    pub scenario_path: &'a Path,
    /// The scenario's faults.
    pub scenario_faults: &'a [scenario::Fault],
    /// The run directory (for decisions, latency files, restarts, faults).
    pub run_dir: &'a RunDir,
    /// Wall time since the recorder started \[s\].
    pub wall_s: f64,
    /// Why the recorder stopped.
    pub end: EndReason,
    /// Starts of the recorder in this run (1 = it was never restarted).
    pub recorder_starts: u32,
}

/// The summary of `recorder` in the context `cx` (reads the other processes' files, see the module docs).
pub fn build(recorder: &Recorded<'_>, cx: &SummaryContext<'_>) -> Summary {
    let loop_warnings = crate::loop_check::loop_warnings(recorder.estimates, recorder.commands);
    let mut warnings = loop_warnings.lines();
    let (decisions, w) = read_decisions(&cx.run_dir.record(DECISIONS_JSONL));
    warnings.extend(w);
    let latency_us = latency_section(recorder, cx.run_dir, &mut warnings);
    if cx.recorder_starts > 1 {
        warnings.push(format!(
            "the recorder was restarted ({} starts): raw and truth samples of the nav rows recorded before a restart \
             count as received, latency after the last cycle end before a crash is lost, a mode command sent while \
             no recorder ran counts as not received (its cycle as not answered)",
            cx.recorder_starts
        ));
    }
    let restarts = launcher_file(&cx.run_dir.file(launcher::RESTARTS_JSON), launcher::read_restarts, &mut warnings);
    let faults = launcher_file(&cx.run_dir.file(launcher::FAULTS_JSON), launcher::read_faults, &mut warnings);
    let injected_faults =
        launcher_file(&cx.run_dir.file(launcher::FAULTS_JSONL), launcher::read_injected, &mut warnings);
    Summary {
        scenario: cx.scenario_path.display().to_string(),
        complete: recorder.complete,
        end: cx.end,
        expected: recorder.expected,
        wall_s: cx.wall_s,
        recorder_starts: cx.recorder_starts,
        loop_warnings,
        prior_resets: crate::loop_check::prior_resets(recorder.estimates),
        cycles: recorder.estimates.values().map(cycle_summary).collect(),
        switches: switches(recorder.estimates, recorder.commands, &decisions),
        meter_events: crate::meters::meter_events(recorder.estimates),
        nav_error: recorder.nav_error,
        nav_error_absent: recorder.nav_error.is_none().then(|| NO_TRUTH.to_string()),
        samples: Samples { counts: recorder.counts, gated: crate::meters::gated(recorder.estimates) },
        latency_us,
        restarts,
        faults,
        injected_faults,
        scenario_faults: cx
            .scenario_faults
            .iter()
            .map(|f| ScenarioFault {
                at_s: f.at_s,
                param: f.param.name().to_string(),
                step: f.step,
                ramp_per_s: f.ramp_per_s,
                until_s: f.until_s,
            })
            .collect(),
        warnings,
        bridge: None,
    }
}

/// `latency_us`: the recorder's own histograms from memory, then `raw_to_estimator` (count 0 if its file is
/// absent), then every other `DIR/latency/*.hdr` by file stem, in name order.
fn latency_section(recorder: &Recorded<'_>, run_dir: &RunDir, warnings: &mut Vec<String>) -> Keyed<HopLatency> {
    let hop = |stem: &str, h: &LatencyHistogram| HopLatency {
        quantiles: Quantiles::of(h.histogram()),
        expected_count: recorder.expected_count(stem),
        negative: None,
        host: None,
    };
    let mut out = Keyed::default();
    let own = recorder.latencies;
    for (own_hop, histogram) in own {
        let stem = own_hop.stem();
        out.insert(stem, HopLatency { negative: Some(histogram.negative), ..hop(stem, histogram) });
    }
    let estimator = Hop::RawToEstimator.stem();
    let mut files = peer_histogram_files(run_dir, warnings);
    // raw_to_estimator first among the others, so it is always next to raw_to_nav.
    files.sort_by(|a, b| (a.0 != estimator, &a.0).cmp(&(b.0 != estimator, &b.0)));
    if !files.iter().any(|(stem, _)| stem == estimator) {
        out.insert(estimator, hop(estimator, &LatencyHistogram::new()));
    }
    // Only a complete run waits for the others' last saves (one deadline for all files); a stopped run's hops are
    // short by nature and its summary must not delay the stop.
    let wait_until =
        std::time::Instant::now() + if recorder.complete { PEER_HISTOGRAM_WAIT } else { std::time::Duration::ZERO };
    for (stem, path) in files {
        if own.iter().any(|(h, _)| h.stem() == stem) {
            continue;
        }
        match load_peer_histogram(&path, recorder.expected_count(&stem), wait_until) {
            Ok(Some(h)) => out.insert(stem.clone(), hop(&stem, &h)),
            Ok(None) => {}
            Err(e) => {
                warnings.push(format!("{}: {e}", path.display()));
                if stem == estimator {
                    out.insert(stem.clone(), hop(&stem, &LatencyHistogram::new()));
                }
            }
        }
    }
    debug_assert!(out.contains_key(Hop::RawToNav.stem()));
    out
}

/// (file stem, path) of every `DIR/latency/*.hdr`, unordered; none (and a warning) when the directory cannot
/// be listed.
fn peer_histogram_files(run_dir: &RunDir, warnings: &mut Vec<String>) -> Vec<(String, std::path::PathBuf)> {
    let dir = run_dir.root().join("latency");
    match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "hdr"))
            .filter_map(|p| Some((p.file_stem()?.to_str()?.to_string(), p)))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => {
            warnings.push(format!("{}: {e}", dir.display()));
            Vec::new()
        }
    }
}

/// How long the summary waits for another process's histogram file to count what crossed its hop: each process
/// saves its file just before (or as) the last sample, estimate or command of the run reaches it, a moment
/// after the recorder may have everything.
pub const PEER_HISTOGRAM_WAIT: std::time::Duration = std::time::Duration::from_millis(500);

/// `path` loaded, again every 10 ms while it counts fewer than `expected`, until `deadline`; the last load is
/// returned whatever it counts (the summary shows `count` beside `expected_count`).
fn load_peer_histogram(
    path: &Path,
    expected: Option<u64>,
    deadline: std::time::Instant,
) -> std::io::Result<Option<LatencyHistogram>> {
    loop {
        let loaded = LatencyHistogram::load(path)?;
        let short = match (&loaded, expected) {
            (Some(h), Some(expected)) => h.count() < expected,
            _ => false,
        };
        if !short || std::time::Instant::now() >= deadline {
            return Ok(loaded);
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// One of the launcher's files through its reader; empty when the file is absent (a run without the launcher),
/// and with a warning naming the file and the error when it cannot be read.
fn launcher_file<T: Default>(
    path: &Path,
    read: impl FnOnce(&Path) -> Result<T, RecordError>,
    warnings: &mut Vec<String>,
) -> T {
    if !path.exists() {
        return T::default();
    }
    read(path).unwrap_or_else(|e| {
        warnings.push(e.to_string());
        T::default()
    })
}

/// Writes `summary` as pretty JSON to `path` atomically (temporary file, then rename).
pub fn write(summary: &Summary, path: &Path) -> Result<(), RecordError> {
    let bytes = records::summary::summary_bytes(summary);
    runtime::write_atomic(path, &bytes).map_err(|e| match e {
        runtime::CheckpointError::Io { path, source } => RecordError::Io { path, source },
        other => RecordError::Io { path: path.to_path_buf(), source: std::io::Error::other(other.to_string()) },
    })
}
