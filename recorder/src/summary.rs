//! `DIR/summary.json`: the run in one file — completeness, whether the estimation loop closed, cycles, mode
//! switches with their reasons, navigation error against truth, sample counts, latency per hop, wall time,
//! restarts and faults.
//!
//! Built by [`build`] from a [`Recorder`] and the files other processes left in the run directory:
//! `records/decisions.jsonl` (the supervisor's reasons), `latency/*.hdr` (every hop's histogram),
//! `restarts.json` and `faults.json` (the launcher's). A file that is absent gives the documented default; a file
//! that cannot be read or parsed gives the default too and a line in `warnings`, so a summary is always written.
//! `warnings` begins with a line per kind of loop warning ([`crate::loop_check`]).

use std::collections::BTreeMap;
use std::path::Path;

use model::{Mode, Param};
use protocol::payloads::{Estimate, ModeCommand, PARAM_COUNT};
pub use records::summary::{
    CycleSummary, EndReason, HopLatency, NavErrorSection, Quantiles, Samples, ScenarioFault, Summary, Switch,
};
use records::{DECISIONS_JSONL, DecisionRecord, Hop, Keyed};
use runtime::{LatencyHistogram, RunDir};
use serde_json::Value;

use crate::error::RecorderError;
use crate::recorder::Recorder;
use crate::sink::Sink;
use records::cycles::mode_name;
use records::modes::monitored_param_name;

/// Reads `decisions.jsonl`: one [`DecisionRecord`] per line (keys the record does not have are ignored). Returns
/// the records and a warning per line that is not such a record. An absent file gives no records.
pub fn read_decisions(path: &Path) -> (Vec<DecisionRecord>, Vec<String>) {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return (Vec::new(), Vec::new()),
        Err(e) => return (Vec::new(), vec![format!("{}: {e}", path.display())]),
    };
    let mut records = Vec::new();
    let mut warnings = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<DecisionRecord>(line) {
            Ok(record) => records.push(record),
            Err(e) => warnings.push(format!("{}:{}: not a decision record: {e}", path.display(), i + 1)),
        }
    }
    (records, warnings)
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
pub fn build<S: Sink>(recorder: &Recorder<S>, cx: &SummaryContext<'_>) -> Summary {
    let loop_warnings = crate::loop_check::loop_warnings(recorder.estimates(), recorder.commands());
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
    let restarts = read_json_or(&cx.run_dir.file("restarts.json"), Value::Array(Vec::new()), &mut warnings);
    let faults = read_json_or(&cx.run_dir.file("faults.json"), Value::Object(serde_json::Map::new()), &mut warnings);
    let injected_faults = read_json_lines(&cx.run_dir.file("faults.jsonl"), &mut warnings);
    Summary {
        scenario: cx.scenario_path.display().to_string(),
        complete: recorder.is_complete(),
        end: cx.end,
        expected: recorder.expected(),
        wall_s: cx.wall_s,
        recorder_starts: cx.recorder_starts,
        loop_warnings,
        prior_resets: crate::loop_check::prior_resets(recorder.estimates()),
        cycles: recorder.estimates().values().map(cycle_summary).collect(),
        switches: switches(recorder.estimates(), recorder.commands(), &decisions),
        meter_events: crate::meters::meter_events(recorder.estimates()),
        nav_error: recorder.has_truth().then(|| NavErrorSection {
            uncompensated: recorder.uncompensated().report(),
            compensated: recorder.compensated().report(),
            compensated_nominal: recorder.compensated_nominal().report(),
        }),
        nav_error_absent: (!recorder.has_truth()).then(|| NO_TRUTH.to_string()),
        samples: Samples { counts: recorder.counts(), gated: crate::meters::gated(recorder.estimates()) },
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
fn latency_section<S: Sink>(recorder: &Recorder<S>, run_dir: &RunDir, warnings: &mut Vec<String>) -> Keyed<HopLatency> {
    let hop = |stem: &str, h: &LatencyHistogram| HopLatency {
        quantiles: Quantiles::of(h.histogram()),
        expected_count: expected_count(stem, recorder),
        negative: None,
        host: None,
    };
    let mut out = Keyed::default();
    let own = recorder.latencies().named();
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
    let wait_until = std::time::Instant::now()
        + if recorder.is_complete() { PEER_HISTOGRAM_WAIT } else { std::time::Duration::ZERO };
    for (stem, path) in files {
        if own.iter().any(|(h, _)| h.stem() == stem) {
            continue;
        }
        match load_peer_histogram(&path, expected_count(&stem, recorder), wait_until) {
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

/// How many samples, estimates or commands cross hop `stem` in a complete run, for `latency_us.STEM.
/// expected_count` beside its `count` (the recorder's own hops also give `negative`: stamps after the reception
/// time, counted, not recorded, so `count + negative` is what crossed): what [`Hop::expected_count`] says, with
/// the mode commands the recorder received; `None` for a stem that is no [`Hop`].
pub fn expected_count<S: Sink>(stem: &str, recorder: &Recorder<S>) -> Option<u64> {
    let expected = recorder.expected();
    let hop = Hop::from_stem(stem)?;
    Some(hop.expected_count(expected.samples, expected.cycles, recorder.commands().len() as u64))
}

/// The JSON in `path`, or `default` when the file is absent (or unreadable: then with a warning).
fn read_json_or(path: &Path, default: Value, warnings: &mut Vec<String>) -> Value {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes).unwrap_or_else(|e| {
            warnings.push(format!("{}: not JSON: {e}", path.display()));
            default
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => default,
        Err(e) => {
            warnings.push(format!("{}: {e}", path.display()));
            default
        }
    }
}

/// The JSON objects of a JSON-lines file (blank lines skipped); `[]` when absent; a bad line is a warning.
fn read_json_lines(path: &Path, warnings: &mut Vec<String>) -> Vec<Value> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Vec::new(),
        Err(e) => {
            warnings.push(format!("{}: {e}", path.display()));
            return Vec::new();
        }
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        match serde_json::from_str(line) {
            Ok(value) => out.push(value),
            Err(e) => warnings.push(format!("{}:{}: not JSON: {e}", path.display(), i + 1)),
        }
    }
    out
}

/// Writes `summary` as pretty JSON to `path` atomically (temporary file, then rename).
pub fn write(summary: &Summary, path: &Path) -> Result<(), RecorderError> {
    let bytes = records::summary::summary_bytes(summary);
    runtime::write_atomic(path, &bytes).map_err(RecorderError::checkpoint(path, std::io::ErrorKind::Other))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::Expected;
    use crate::recorder::tests::{estimate, nav, raw, truth};
    use crate::sink::NullSink;
    use records::Decision;

    fn temp_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("recorder-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("records")).unwrap();
        std::fs::create_dir_all(dir.join("latency")).unwrap();
        dir
    }

    /// A decision record with only the fields the summary reads set.
    fn decision(cycle: u64, decision: Decision, reason: &str) -> DecisionRecord {
        DecisionRecord {
            cycle,
            mode_used: Mode::Full,
            decision,
            command: decision.target().unwrap_or(Mode::Full),
            forget_carried_prior: false,
            parameter: None,
            statistic: None,
            lower_threshold: None,
            upper_threshold: None,
            reason: reason.to_string(),
        }
    }

    fn command(seq: u64, mode: Mode, decided_at_cycle: u64) -> ModeCommand {
        ModeCommand {
            seq,
            mode: mode.wire(),
            decided_at_cycle,
            monitored_param: 1,
            statistic: 5.2,
            threshold_low: -4.6,
            threshold_high: 4.6,
            ..ModeCommand::default()
        }
    }

    #[test]
    fn switches_from_consecutive_estimates_with_reasons() {
        let estimates: BTreeMap<u64, Estimate> = [
            estimate(0, Mode::Full, 0),
            estimate(1, Mode::Reduced, 1),
            estimate(2, Mode::Reduced, 1),
            estimate(3, Mode::Full, 2),
            estimate(4, Mode::Reduced, 3),
        ]
        .into_iter()
        .map(|e| (e.cycle, e))
        .collect();
        let commands: BTreeMap<u64, ModeCommand> =
            [command(1, Mode::Reduced, 0), command(2, Mode::Full, 2)].into_iter().map(|c| (c.seq, c)).collect();
        let decisions = vec![
            decision(0, Decision::SwitchToReduced, "all |f/σ| < 3"),
            decision(1, Decision::Stay, "Λ inside"),
            decision(2, Decision::Stay, "a stay on the same cycle"),
            decision(2, Decision::SwitchToFull, "Λ above ln A for f2"),
        ];
        let s = switches(&estimates, &commands, &decisions);
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].cycle, s[0].from.as_str(), s[0].to.as_str()), (1, "full", "reduced"));
        assert_eq!(s[0].reason, "all |f/σ| < 3");
        assert_eq!(s[0].decided_at_cycle, Some(0));
        assert_eq!(s[0].t_s, 10.0);
        assert_eq!((s[1].cycle, s[1].to.as_str()), (3, "full"));
        assert_eq!(s[1].reason, "Λ above ln A for f2");
        // Command 3 was never received and no decision names cycle 3 or later.
        assert_eq!(s[2].command_seq, Some(3));
        assert_eq!(s[2].reason, "mode command 3 (not received by the recorder)");

        // A pending command repeated on "stay" cycles: the reason is the switch decision that started it.
        let pending_estimates: BTreeMap<u64, Estimate> = [
            estimate(0, Mode::Full, 0),
            estimate(1, Mode::Full, 1),
            estimate(2, Mode::Full, 1),
            estimate(3, Mode::Reduced, 3),
        ]
        .into_iter()
        .map(|e| (e.cycle, e))
        .collect();
        let pending_commands: BTreeMap<u64, ModeCommand> =
            [command(1, Mode::Reduced, 0), command(2, Mode::Reduced, 1), command(3, Mode::Reduced, 2)]
                .into_iter()
                .map(|c| (c.seq, c))
                .collect();
        let pending = vec![
            decision(0, Decision::SwitchToReduced, "compensated"),
            decision(1, Decision::Stay, "pending"),
            decision(2, Decision::Stay, "pending"),
        ];
        let s = switches(&pending_estimates, &pending_commands, &pending);
        assert_eq!((s.len(), s[0].cycle, s[0].decided_at_cycle), (1, 3, Some(2)));
        assert_eq!(s[0].reason, "compensated");

        // Without decisions.jsonl the command's fields give the reason.
        let s = switches(&estimates, &commands, &[]);
        assert!(
            s[1].reason.starts_with("mode command 2 decided at cycle 2: gyro_drift_radps to full"),
            "{}",
            s[1].reason
        );
    }

    #[test]
    fn decisions_file_is_read_tolerantly() {
        let dir = temp_dir("decisions");
        let path = dir.join("records").join(DECISIONS_JSONL);
        // A record with the extra keys the supervisor appends, a blank line, then three lines that are not records:
        // not JSON, a record cut short, a decision the format does not have.
        let record = serde_json::to_string(&decision(3, Decision::SwitchToFull, "r")).unwrap();
        let with_extra =
            format!("{},\"t1_s\":40.0,\"from\":\"reduced\",\"to\":\"full\"}}", record.trim_end_matches('}'));
        let unknown = record.replace("switch_to_full", "switch_to_sideways");
        std::fs::write(&path, format!("{with_extra}\n\nnot json\n{{\"cycle\":4}}\n{unknown}\n")).unwrap();
        let (entries, warnings) = read_decisions(&path);
        assert_eq!(entries, [decision(3, Decision::SwitchToFull, "r")]);
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[0].contains(":3: not a decision record"), "{warnings:?}");
        assert!(warnings[2].contains(":5:") && warnings[2].contains("switch_to_sideways"), "{warnings:?}");
        assert_eq!(read_decisions(&dir.join("absent.jsonl")), (vec![], vec![]));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn summary_has_every_documented_key() {
        let dir = temp_dir("summary");
        let run_dir = RunDir::new(&dir);
        let mut estimator = LatencyHistogram::new();
        estimator.record_since(0, 250_000);
        estimator.save(&run_dir.latency(Hop::RawToEstimator.stem())).unwrap();
        let mut other = LatencyHistogram::new();
        other.record_since(0, 1_000);
        other.save(&run_dir.latency("estimate_to_compensator")).unwrap();
        std::fs::write(run_dir.file("restarts.json"), r#"[{"process":"estimator","at_wall_s":3.5}]"#).unwrap();
        std::fs::write(run_dir.file("faults.jsonl"), "{\"kind\": \"kill\", \"process\": \"estimator\"}\n").unwrap();

        let mut r = Recorder::new(Expected { samples: 4, cycles: 2, duration_s: 4.0 }, NullSink);
        for seq in 0..4 {
            r.on_raw(&raw(seq), 1_000_000 * seq + 10_000).unwrap();
            r.on_truth(&truth(seq)).unwrap();
            r.on_nav(&nav(seq), 1_000_000 * seq + 400_000).unwrap();
        }
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        r.on_mode(&command(1, Mode::Reduced, 0)).unwrap();
        r.on_estimate(&estimate(1, Mode::Reduced, 1)).unwrap();
        r.finish().unwrap();

        let scenario_path = Path::new("scenarios/short.toml");
        let faults =
            [scenario::Fault { at_s: 3600.0, param: Param::GyroDrift, step: 5e-8, ramp_per_s: 0.0, until_s: None }];
        let cx = SummaryContext {
            scenario_path,
            scenario_faults: &faults,
            run_dir: &run_dir,
            wall_s: 1.25,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let summary = build(&r, &cx);
        write(&summary, &run_dir.summary()).unwrap();
        let json: Value = serde_json::from_slice(&std::fs::read(run_dir.summary()).unwrap()).unwrap();

        let keys: Vec<&str> = json.as_object().unwrap().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            [
                "scenario",
                "complete",
                "end",
                "expected",
                "wall_s",
                "recorder_starts",
                "loop_warnings",
                "prior_resets",
                "cycles",
                "switches",
                "meter_events",
                "nav_error",
                "samples",
                "latency_us",
                "restarts",
                "faults",
                "injected_faults",
                "scenario_faults",
                "warnings"
            ]
        );
        assert_eq!(json["scenario"], "scenarios/short.toml");
        assert_eq!(json["complete"], true);
        assert_eq!(json["end"], "complete");
        let cycle = &json["cycles"][1];
        for key in [
            "index",
            "t0_s",
            "t1_s",
            "mode",
            "estimate",
            "sigma",
            "compensation",
            "rank",
            "n_measurements",
            "residual_chi2",
            "dof",
            "compensation_id",
            "mode_command_seq",
        ] {
            assert!(cycle.get(key).is_some(), "cycles[1].{key} missing: {cycle}");
        }
        assert_eq!(cycle["mode"], "reduced");
        let names: Vec<&String> = cycle["estimate"].as_object().unwrap().keys().collect();
        assert_eq!(names, ["initial_velocity_mps", "initial_tilt_rad", "initial_position_m"]);
        assert_eq!(json["cycles"][0]["estimate"].as_object().unwrap().len(), 8);
        assert_eq!(cycle["compensation"].as_object().unwrap().len(), 8);

        let switch = &json["switches"][0];
        for key in ["cycle", "t_s", "from", "to", "command_seq", "decided_at_cycle", "reason"] {
            assert!(switch.get(key).is_some(), "switches[0].{key} missing: {switch}");
        }
        assert_eq!((switch["from"].as_str(), switch["to"].as_str()), (Some("full"), Some("reduced")));

        for side in ["uncompensated", "compensated", "compensated_nominal"] {
            for key in ["position_rms_m", "position_max_m", "velocity_rms_mps", "velocity_max_mps", "samples"] {
                assert!(json["nav_error"][side].get(key).is_some(), "nav_error.{side}.{key}");
            }
        }
        assert_eq!(json["nav_error"]["uncompensated"]["position_max_m"], 100.0);
        for key in ["raw", "truth", "nav", "lost", "degraded", "nav_without_truth", "estimates", "mode_commands"] {
            assert!(json["samples"].get(key).is_some(), "samples.{key}");
        }
        assert_eq!(json["samples"]["raw"], 4);
        assert_eq!(json["samples"]["lost"], 0);
        assert_eq!(json["samples"]["degraded"], 2);

        let latency = json["latency_us"].as_object().unwrap();
        let stems: Vec<&str> = latency.keys().map(String::as_str).collect();
        assert_eq!(
            stems,
            [
                "raw_to_nav",
                "raw_to_nav_intended",
                "raw_to_recorder",
                "nav_to_recorder",
                "raw_to_estimator",
                "estimate_to_compensator"
            ]
        );
        for (stem, value) in latency {
            for key in ["p50", "p90", "p99", "p999", "max", "count"] {
                assert!(value.get(key).is_some(), "latency_us.{stem}.{key}");
            }
        }
        assert_eq!(latency["raw_to_nav"]["count"], 4);
        assert_eq!(latency["raw_to_nav"]["expected_count"], 4);
        assert_eq!(latency["raw_to_nav"]["negative"], 0);
        assert_eq!(latency["estimate_to_compensator"]["expected_count"], 2);
        assert!((latency["raw_to_nav"]["p50"].as_f64().unwrap() - 400.0).abs() < 1.0);
        assert_eq!(latency["raw_to_estimator"]["count"], 1);
        assert!((latency["raw_to_estimator"]["max"].as_f64().unwrap() - 250.0).abs() < 0.5);

        assert_eq!(json["restarts"][0]["process"], "estimator");
        assert_eq!(json["faults"], serde_json::json!({}));
        assert_eq!(json["injected_faults"][0]["kind"], "kill");
        assert_eq!(json["scenario_faults"][0]["param"], "gyro_drift_radps");
        assert_eq!(json["wall_s"], 1.25);
        assert_eq!(json["warnings"], serde_json::json!([]));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A run whose estimator solved no cycle: `loop_warnings` counts them with the first one's reason, the
    /// lines open `warnings`, and the terminal report says the loop did not close and prints each line.
    #[test]
    fn a_run_without_solutions_has_loop_warnings_and_warning_lines() {
        let dir = temp_dir("loop-warnings");
        let run_dir = RunDir::new(&dir);
        let mut r = Recorder::new(Expected { samples: 1, cycles: 3, duration_s: 30.0 }, NullSink);
        for cycle in 0..3 {
            let e = Estimate {
                solve_status: protocol::payloads::SOLVE_STATUS_NO_MEASUREMENTS,
                sigma: [f64::INFINITY; PARAM_COUNT],
                prior_reset: u8::from(cycle == 1),
                ..estimate(cycle, Mode::Full, cycle)
            };
            r.on_estimate(&e).unwrap();
            if cycle != 1 {
                r.on_mode(&ModeCommand { seq: cycle + 1, decided_at_cycle: cycle, ..ModeCommand::default() }).unwrap();
            }
        }
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.5,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let summary = build(&r, &cx);
        assert!(summary.loop_warnings.never_closed());
        let json = serde_json::to_value(&summary).unwrap();
        let w = &json["loop_warnings"];
        assert_eq!((w["cycles"].as_u64(), w["cycles_solved"].as_u64()), (Some(3), Some(0)));
        assert_eq!(w["without_solution"]["count"], 3);
        assert_eq!(w["without_solution"]["first"]["cycle"], 0);
        assert_eq!(w["without_solution"]["first"]["reason"], "no measurement was accepted in the cycle");
        assert_eq!((w["unanswered"]["count"].as_u64(), w["unanswered"]["first"]["cycle"].as_u64()), (Some(1), Some(1)));
        assert_eq!(w["decided_without_solution"]["count"], 2);
        assert_eq!((w["mode_refused"]["count"].as_u64(), w["mode_refused"]["first"].is_null()), (Some(0), true));
        assert_eq!(json["prior_resets"], serde_json::json!({"count": 1, "first_cycle": 1}));
        let warnings: Vec<&str> = json["warnings"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
        assert_eq!(warnings.len(), 3, "{warnings:?}");
        assert!(warnings[0].starts_with("3 of 3 cycles without a solution, compensation unchanged (first: cycle 0: "));
        let report = crate::report::report(&summary);
        assert!(report.contains("warnings: 3"), "{report}");
        assert!(report.contains("loop: NOT CLOSED: 0 of 3 cycles solved"), "{report}");
        assert!(report.contains("warning: 3 of 3 cycles without a solution"), "{report}");
        assert!(report.contains("prior resets: 1 (first cycle 1)"), "{report}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn raw_to_estimator_is_reported_with_count_zero_when_absent() {
        let dir = temp_dir("latency-absent");
        let run_dir = RunDir::new(&dir);
        std::fs::write(run_dir.file("faults.json"), "{not json").unwrap();
        let r = Recorder::new(Expected { samples: 1, cycles: 1, duration_s: 1.0 }, NullSink);
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.0,
            end: EndReason::Stopped,
            recorder_starts: 1,
        };
        let s = build(&r, &cx);
        assert_eq!(s.latency_us.get(Hop::RawToEstimator.stem()).unwrap().quantiles.count, 0);
        assert!(!s.complete);
        assert_eq!(s.faults, serde_json::json!({}));
        assert_eq!(s.restarts, serde_json::json!([]));
        assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["end"], "stopped");
        assert!(json["nav_error"]["compensated"]["position_rms_m"].is_null(), "no sample: null, not NaN");
        assert!(json.get("nav_error_absent").is_none(), "only without truth");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Without truth: `nav_error` is null with its reason, every nav sample is recorded and none counts as
    /// "without truth", nothing is lost.
    #[test]
    fn a_run_without_truth_has_no_nav_error() {
        let dir = temp_dir("no-truth");
        let run_dir = RunDir::new(&dir);
        let mut r = Recorder::new(
            Expected { samples: 4, cycles: 1, duration_s: 4.0 },
            crate::recorder::tests::MemorySink::default(),
        )
        .without_truth();
        for seq in 0..4 {
            r.on_raw(&raw(seq), 1_000_000 * seq + 10_000).unwrap();
            r.on_nav(&nav(seq), 1_000_000 * seq + 400_000).unwrap();
            assert_eq!(r.sink().navs.len() as u64, seq + 1, "written at once, not parked for a truth sample");
        }
        r.on_estimate(&estimate(0, Mode::Full, 0)).unwrap();
        assert!(r.is_complete());
        assert_eq!(r.navs_waiting_for_truth(), 0);
        r.finish().unwrap();
        let cx = SummaryContext {
            scenario_path: Path::new("s.toml"),
            scenario_faults: &[],
            run_dir: &run_dir,
            wall_s: 0.5,
            end: EndReason::Complete,
            recorder_starts: 1,
        };
        let json = serde_json::to_value(build(&r, &cx)).unwrap();
        assert!(json["nav_error"].is_null(), "{}", json["nav_error"]);
        assert!(json["nav_error_absent"].as_str().unwrap().contains("no truth"));
        let samples = &json["samples"];
        assert_eq!(
            (samples["raw"].as_u64(), samples["nav"].as_u64(), samples["truth"].as_u64()),
            (Some(4), Some(4), Some(0))
        );
        assert_eq!((samples["lost"].as_u64(), samples["nav_without_truth"].as_u64()), (Some(0), Some(0)));
        assert_eq!(json["latency_us"]["raw_to_nav"]["count"], 4);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
